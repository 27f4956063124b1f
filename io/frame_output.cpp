#include "io/frame_output.h"

#include "core/error.h"
#include "shading/color.h"
#include "io/image_output.h"
#include "shading/host.h"
#include "shading/registry.h"
#include "spangle_version.h"

#include <spangle/plugin.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <filesystem>

namespace spangle {

namespace fs = std::filesystem;

std::string frameFileName(const std::string& pattern, int frame, int frameCount) {
  auto h = pattern.find('#');
  if (h != std::string::npos) {
    size_t e = h;
    while (e < pattern.size() && pattern[e] == '#') ++e;
    std::string num = std::to_string(frame);
    while (num.size() < e - h) num = "0" + num;
    return pattern.substr(0, h) + num + pattern.substr(e);
  }
  if (frameCount <= 1) return pattern;
  fs::path p(pattern);
  char buf[16];
  std::snprintf(buf, sizeof buf, ".%04d", frame);
  return (p.parent_path() / (p.stem().string() + buf + p.extension().string())).string();
}

namespace {

/// Channels of the frame's data window [x0,x1) x [y0,y1) for a display mode.
void gather(const FrameBuffer& fb, Channels ch, int x0, int y0, int x1, int y1, std::vector<float>& px,
            std::vector<const char*>& names) {
  const bool color = ch != Channels::Z;
  const bool alpha = ch == Channels::RGBA || ch == Channels::RGBAZ;
  const bool z = ch == Channels::RGBAZ || ch == Channels::RGBZ || ch == Channels::Z;
  names.clear();
  if (color) names = {"R", "G", "B"};
  if (alpha) names.push_back("A");
  if (z) names.push_back("Z");
  const size_t nch = names.size();
  px.resize(size_t(x1 - x0) * size_t(y1 - y0) * nch);
  float* o = px.data();
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) {
      const size_t i = size_t(y) * size_t(fb.width) + size_t(x);
      if (color)
        for (int c = 0; c < 3; ++c) *o++ = fb.rgba[i * 4 + size_t(c)];
      if (alpha) *o++ = fb.rgba[i * 4 + 3];
      if (z) *o++ = fb.z[i];
    }
}

std::string driverFor(const std::string& type) {
  if (type == "openexr" || type == "exr" || type == "file" || type == "tiff" ||
      type.empty())
    return "openexr";
  return type;
}

}  // namespace

std::vector<std::string> writeFrameImages(const Scene& scene, const FrameResult& r, const OutputSettings& s,
                                          const PluginRegistry& drivers, const ShadingHost& host,
                                          Diagnostics& diag) {
  const Options& o = scene.options;
  std::vector<Display> displays = o.displays;
  if (displays.empty()) {
    Display d;
    d.name = fs::path(s.sceneFile).stem().string() + ".exr";
    d.type = "openexr";
    d.mode = "rgba";
    displays.push_back(d);
  }
  if (!s.outputOverride.empty()) {
    displays[0].name = s.outputOverride;
    std::string ext = fs::path(s.outputOverride).extension().string();
    displays[0].type = (ext == ".png") ? "png" : "openexr";
  }
  // Only windows asked for: the image still goes to a file, named after the scene.
  if (std::all_of(displays.begin(), displays.end(), [](const Display& d) { return d.type == "framebuffer"; })) {
    Display d = displays[0];
    d.name = fs::path(s.sceneFile).stem().string() + ".exr";
    d.type = "openexr";
    diag.warn("framebuffer only", d.loc, "the scene only displays to a framebuffer: writing \"" + d.name + "\"");
    displays.insert(displays.begin(), d);
  }
  if (!s.preview.empty()) {
    Display d;
    d.name = s.preview;
    d.type = "png";
    d.mode = "rgba";
    displays.push_back(d);
  }
  // Metadata every driver receives.
  const Camera cam(o);
  M44d w2s = o.worldToCamera * cam.cameraToScreen();
  float chroma[8];
  std::string how;
  const bool hasChroma = host.color().chromaticities(chroma, &how);
  if (!hasChroma)
    diag.warn("chromaticities", "cannot tell the chromaticities of the working space \"" + host.color().workingSpace() +
                                    "\" (not a known space, and the colour config has no linear Rec.709 space to "
                                    "measure it through); images are written without them");
  float w2c16[16], w2s16[16];
  for (int i = 0; i < 16; ++i) {
    w2c16[i] = float(o.worldToCamera[i / 4][i % 4]);
    w2s16[i] = float(w2s[i / 4][i % 4]);
  }
  const std::string software = std::string("spangle ") + kVersion;
  const std::string seconds = std::to_string(r.seconds_total), frame = std::to_string(o.frame);
  const char* attrNames[] = {"Software", "spangle:version", "spangle:renderTime", "spangle:frame", "spangle:scene",
                             "spangle:colorSpace"};
  const char* attrValues[] = {software.c_str(), kVersion, seconds.c_str(), frame.c_str(), s.sceneFile.c_str(),
                              host.color().workingSpace().c_str()};

  std::vector<std::string> written;
  std::vector<float> px;
  std::vector<const char*> names;
  for (const Display& d : displays) {
    if (d.type == "framebuffer") {
      // A window on the screen: a batch renderer has none (use --preview).
      diag.warn("framebuffer display", d.loc, "display \"" + d.name + "\" is a framebuffer (a window): not written");
      continue;
    }
    std::string name = frameFileName(d.name, o.frame, s.frameCount);
    std::string driverName = driverFor(d.type);
    const PluginDesc* drv = drivers.find(driverName, PluginKind::Display, d.loc);
    if (!drv) {
      diag.warn("display type " + d.type, d.loc,
                "display driver \"" + d.type + "\" not found (searched: " + drivers.searched(driverName) +
                    "); writing OpenEXR");
      driverName = "openexr";
      drv = drivers.find(driverName, PluginKind::Display);
    }
    if (driverName == "openexr" && fs::path(name).extension() != ".exr") {
      std::string fixed = (fs::path(name).parent_path() / (fs::path(name).stem().string() + ".exr")).string();
      diag.warn("display name not exr", d.loc, "display \"" + name + "\" is written as OpenEXR to \"" + fixed + "\"");
      name = fixed;
    }
    std::vector<std::string> aovNames;
    if (d.aov >= 0 && size_t(d.aov) < r.image.aov.size() && driverName != "png") {
      // An output variable: its own channels (name, or name.R/G/B, name.x/y/z).
      const AovSpec& spec = o.aovs[size_t(d.aov)];
      const std::vector<float>& src = r.image.aov[size_t(d.aov)];
      const size_t c = size_t(spec.comps);
      px.clear();
      for (int y = cam.cropY0; y < cam.cropY1; ++y)
        for (int x = cam.cropX0; x < cam.cropX1; ++x) {
          const size_t i = (size_t(y) * size_t(r.image.width) + size_t(x)) * c;
          px.insert(px.end(), src.begin() + long(i), src.begin() + long(i + c));
        }
      names.clear();
      if (spec.comps == 1) {
        aovNames = {spec.name};
      } else {
        const char* sfx = spec.color ? "RGB" : "xyz";
        for (int k = 0; k < 3; ++k) aovNames.push_back(spec.name + "." + sfx[k]);
      }
      for (auto& n : aovNames) names.push_back(n.c_str());
    } else {
      gather(r.image, driverName == "png" ? Channels::RGBA : channelsFromMode(d.mode), cam.cropX0, cam.cropY0,
             cam.cropX1, cam.cropY1, px, names);
    }
    SpImageSpec img{};
    img.width = cam.cropX1 - cam.cropX0;
    img.height = cam.cropY1 - cam.cropY0;
    img.x_origin = cam.cropX0;
    img.y_origin = cam.cropY0;
    img.full_width = r.image.width;
    img.full_height = r.image.height;
    img.nchannels = int(names.size());
    img.channel_names = names.data();
    img.half_float = d.halfFloat ? 1 : 0;
    img.nattribs = int(std::size(attrNames));
    img.attrib_names = attrNames;
    img.attrib_values = attrValues;
    img.world_to_camera = w2c16;
    img.world_to_screen = w2s16;
    img.chromaticities = hasChroma ? chroma : nullptr;
    // Driver parameters: the Display's values by name, else the defaults.
    std::vector<SpParamValue> params(drv->params.size());
    std::vector<std::vector<float>> nums(drv->params.size());
    for (size_t i = 0; i < params.size(); ++i) {
      const PluginParamDecl& pd = drv->params[i];
      params[i].str = pd.defString.c_str();
      nums[i] = pd.def;
      if (const Param* p = d.params.find(pd.name)) {
        if (pd.type == PType::String && p->strs.size() == 1) params[i].str = p->strs[0].c_str();
        else if (pd.type != PType::String && p->nums.size() == size_t(pd.components()))
          nums[i].assign(p->nums.begin(), p->nums.end());
        else
          diag.warn("display param " + pd.name, p->loc, "display parameter \"" + pd.name + "\" has the wrong type; default used");
      }
      params[i].data = nums[i].empty() ? nullptr : nums[i].data();
    }
    for (const Param& p : d.params.items())
      if (drv->findParam(p.name) < 0 && p.name != "type")
        diag.warn("display param unknown " + p.name, p.loc,
                  "display driver \"" + drv->name + "\" has no parameter \"" + p.name + "\"; ignored");
    writeAtomically(name, [&](const std::string& tmp) {
      const SpDisplayFns& fn = *drv->abi->display;
      char err[1024] = {0};
      auto failed = [&](const char* what) {
        throw RenderError("cannot write " + name + " (display driver \"" + drv->name + "\", " + what + "): " + err);
      };
      void* handle = nullptr;
      if (fn.open(host.abi(), &img, tmp.c_str(), params.data(), &handle, err, int(sizeof err)) != 0) failed("open");
      if (fn.write(handle, 0, 0, img.width, img.height, px.data(), err, int(sizeof err)) != 0) {
        char ignored[16];
        fn.close(handle, 1, ignored, int(sizeof ignored));
        failed("write");
      }
      if (fn.close(handle, 0, err, int(sizeof err)) != 0) failed("close");
    });
    written.push_back(name);
  }
  return written;
}

nlohmann::json frameStatsJson(const Scene& scene, const FrameResult& r) {
  nlohmann::json j;
  j["frame"] = scene.options.frame;
  j["resolution"] = {scene.options.xres, scene.options.yres};
  j["pixel_samples"] = {scene.options.pixelSamplesX, scene.options.pixelSamplesY};
  nlohmann::json c;
  r.stats.forEach([&](const char* name, const char*, uint64_t v) { c[name] = v; });
  j["counters"] = c;
  nlohmann::json desc;
  r.stats.forEach([&](const char* name, const char* d, uint64_t) { desc[name] = d; });
  j["counter_descriptions"] = desc;
  j["peak_bucket_bytes"] = r.stats.peak_bucket_bytes;
  j["peak_grid_bytes"] = r.stats.peak_grid_bytes;
  j["buckets"] = r.buckets;
  j["times"] = {{"prepare_wall", r.seconds_prepare},
                {"buckets_wall", r.seconds_buckets},
                {"total_wall", r.seconds_total},
                {"dice_cpu", r.stats.t_dice},
                {"shade_cpu", r.stats.t_shade},
                {"hide_cpu", r.stats.t_hide},
                {"filter_cpu", r.stats.t_filter}};
  j["nan_by_shader"] = r.stats.nan_by_shader;
  j["primitive_requests"] = scene.requestCounts;
  return j;
}

}  // namespace spangle
