// Files a scene asks to be made (MakeShadow): checked here, made by the
// frame driver (render/make_files.cpp) through the builder's file callback.
#include "io/image_output.h"
#include "io/ri.h"

#include <filesystem>

namespace spangle {

void RiBuilder::MakeTexture(const std::string& picture, const std::string& texture, const std::string& swrap,
                            const std::string& twrap, const std::string& filter, double, double,
                            const ParamList& params) {
  for (const Param& p : params.items())
    diag_.warn("MakeTexture " + p.name, p.loc, "MakeTexture has no parameter \"" + p.name + "\"; ignored");
  for (const std::string* w : {&swrap, &twrap})
    if (*w != "periodic")
      diag_.warn("MakeTexture wrap", loc_,
                 "MakeTexture \"" + texture + "\": wrap \"" + *w + "\" is not kept: spangle's texture lookups "
                 "wrap periodically");
  checkReplaceable(texture, policy_.overwriteAny, loc_, "MakeTexture");
  if (!onFile_ || procDepth_ > 0) {
    if (procDepth_ > 0)
      diag_.warn("MakeTexture in an archive", loc_,
                 "MakeTexture in a delayed archive is not carried out (archives are read while the frame renders); "
                 "put it between frames");
    ++filesNotMade_;
    return;
  }
  // The picture as given, else beside the scene file that names it.
  std::string input = picture;
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::exists(input, ec) && fs::path(picture).is_relative() && !loc_.file.empty())
    if (const fs::path beside = fs::path(loc_.file).parent_path() / picture; fs::exists(beside, ec))
      input = beside.string();
  onFile_(FileRequest{"MakeTexture", input, texture, loc_, filter});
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
  onFile_(FileRequest{"MakeShadow", picture, texture, loc_, ""});
}

}  // namespace spangle
