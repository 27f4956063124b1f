#include "io/frame_output.h"

#include "core/error.h"
#include "io/color.h"
#include "io/image_output.h"

#include <nlohmann/json.hpp>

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

std::vector<std::string> writeFrameImages(const Scene& scene, const FrameResult& r, const OutputSettings& s,
                                          const ColorManager& cm, Diagnostics& diag) {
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
  ImageMetadata md;
  md.worldToCamera = o.worldToCamera;
  md.worldToScreen = o.worldToCamera * Camera(o).cameraToScreen();
  md.renderSeconds = r.seconds_total;
  md.frame = o.frame;
  md.scene = s.sceneFile;
  md.colorSpace = cm.workingSpace();
  std::vector<std::string> written;
  for (const Display& d : displays) {
    std::string name = frameFileName(d.name, o.frame, s.frameCount);
    if (d.type == "png") {
      writePng(name, r.image, cm);
    } else {
      if (d.type != "openexr" && d.type != "exr" && d.type != "file" && d.type != "tiff" && d.type != "framebuffer")
        diag.warn("display type " + d.type, d.loc, "display type \"" + d.type + "\" is not supported; writing OpenEXR");
      if (fs::path(name).extension() != ".exr") {
        std::string fixed = (fs::path(name).parent_path() / (fs::path(name).stem().string() + ".exr")).string();
        diag.warn("display name not exr", d.loc,
                  "display \"" + name + "\" is written as OpenEXR to \"" + fixed + "\"");
        name = fixed;
      }
      writeExr(name, r.image, channelsFromMode(d.mode), d.halfFloat, md);
    }
    written.push_back(name);
  }
  if (!s.preview.empty()) {
    std::string name = frameFileName(s.preview, o.frame, s.frameCount);
    writePng(name, r.image, cm);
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
