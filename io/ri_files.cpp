// Files a scene asks to be made (MakeShadow, MakeTexture, the two
// environments): checked here, made by the
// frame driver (render/make_files.cpp) through the builder's file callback.
#include "io/image_output.h"
#include "io/ri.h"
#include "io/ri_internal.h"

#include <filesystem>

namespace spangle {

std::string ri_detail::besideScene(const std::string& picture, const FileLoc& loc) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::exists(picture, ec) && fs::path(picture).is_relative() && !loc.file.empty())
    if (const fs::path beside = fs::path(loc.file).parent_path() / picture; fs::exists(beside, ec))
      return beside.string();
  return picture;
}
using ri_detail::besideScene;

namespace {
FileRequest fileRequest(const char* request, std::string input, std::string output, const FileLoc& loc,
                        std::string filter) {
  FileRequest r;
  r.request = request;
  r.input = std::move(input);
  r.output = std::move(output);
  r.loc = loc;
  r.filter = std::move(filter);
  return r;
}
}  // namespace

bool RiBuilder::fileRequestTaken(const char* request, const std::string& texture, const ParamList& params) {
  for (const Param& p : params.items())
    diag_.warn(std::string(request) + " " + p.name, p.loc,
               std::string(request) + " has no parameter \"" + p.name + "\"; ignored");
  checkReplaceable(texture, policy_.overwriteAny, loc_, request);
  if (!onFile_ || procDepth_ > 0) {
    if (procDepth_ > 0)
      diag_.warn(std::string(request) + " in an archive", loc_,
                 std::string(request) + " in a delayed archive is not carried out (archives are read while the "
                 "frame renders); put it between frames");
    ++filesNotMade_;
    return false;
  }
  return true;
}

void RiBuilder::MakeTexture(const std::string& picture, const std::string& texture, const std::string& swrap,
                            const std::string& twrap, const std::string& filter, double, double,
                            const ParamList& params) {
  for (const std::string* w : {&swrap, &twrap})
    if (*w != "periodic")
      diag_.warn("MakeTexture wrap", loc_,
                 "MakeTexture \"" + texture + "\": wrap \"" + *w + "\" is not kept: spangle's texture lookups "
                 "wrap periodically");
  if (!fileRequestTaken("MakeTexture", texture, params)) return;
  onFile_(fileRequest("MakeTexture", besideScene(picture, loc_), texture, loc_, filter));
}

void RiBuilder::MakeLatLongEnvironment(const std::string& picture, const std::string& texture,
                                       const std::string& filter, double, double, const ParamList& params) {
  if (!fileRequestTaken("MakeLatLongEnvironment", texture, params)) return;
  FileRequest r = fileRequest("MakeLatLongEnvironment", besideScene(picture, loc_), texture, loc_, filter);
  r.textureColorSpace = options_.textureColorSpace;
  onFile_(r);
}

void RiBuilder::MakeCubeFaceEnvironment(const std::vector<std::string>& faces, const std::string& texture,
                                        double fov, const std::string& filter, double, double,
                                        const ParamList& params) {
  if (!fileRequestTaken("MakeCubeFaceEnvironment", texture, params)) return;
  FileRequest r = fileRequest("MakeCubeFaceEnvironment", besideScene(faces[0], loc_), texture, loc_, filter);
  for (size_t i = 1; i < faces.size(); ++i) r.faces.push_back(besideScene(faces[i], loc_));
  r.fov = fov;
  r.textureColorSpace = options_.textureColorSpace;
  onFile_(r);
}

void RiBuilder::MakeShadow(const std::string& picture, const std::string& texture, const ParamList& params) {
  for (const Param& p : params.items())
    diag_.warn("MakeShadow " + p.name, p.loc, "MakeShadow has no parameter \"" + p.name + "\"; ignored");
  checkReplaceable(texture, policy_.overwriteAny, loc_, "MakeShadow");
  if (procDepth_ > 0)
    diag_.warn("MakeShadow in an archive", loc_,
               "MakeShadow in a delayed archive is not carried out (archives are read while the frame renders); "
               "put it between frames");
  if (!onFile_ || procDepth_ > 0) {
    ++filesNotMade_;
    return;
  }
  onFile_(fileRequest("MakeShadow", picture, texture, loc_, ""));
}

}  // namespace spangle
