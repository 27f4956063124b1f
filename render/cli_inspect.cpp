// The commands that look without rendering: `spangle info` (a scene),
// `spangle plugins` (what is installed), `spangle shader` (RSL compiled or
// described).
#include "core/error.h"
#include "core/filter.h"
#include "io/image_output.h"
#include "io/ri.h"
#include "io/rib_parser.h"
#include "render/cli.h"
#include "render/cli_internal.h"
#include "rsl/compiler.h"
#include "rsl/shaders.h"
#include "shading/registry.h"
#include "shading/shader.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace spangle::cli_detail {

namespace fs = std::filesystem;

int doInfo(const std::string& path, bool json, const std::vector<std::string>& pluginPath,
           const std::vector<std::string>& shaderPath) {
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Error);
  nlohmann::json frames = nlohmann::json::array();
  PluginRegistry registry(PluginRegistry::defaultSearchPath(pluginPath));
  RiPolicy policy;
  policy.missingShadersAreErrors = false;  // info lists what a scene names, found or not
  // and makes nothing: no file callback
  policy.shaderPath = shaderSearchPath(shaderPath);
  RiBuilder ri(diag, registry, [&](Scene& s) {
    const Options& o = s.options;
    nlohmann::json f;
    f["frame"] = o.frame;
    f["format"] = {o.xres, o.yres};
    f["projection"] = o.projection == Projection::Perspective ? "perspective" : "orthographic";
    if (o.projection == Projection::Perspective) f["fov"] = o.fov;
    f["pixel_samples"] = {o.pixelSamplesX, o.pixelSamplesY};
    f["filter"] = {{"type", filterName(o.filter.type)}, {"width", {o.filter.xwidth, o.filter.ywidth}}};
    nlohmann::json d = nlohmann::json::array();
    for (auto& x : o.displays) d.push_back({{"name", x.name}, {"type", x.type}, {"mode", x.mode}});
    f["displays"] = d;
    f["primitives"] = s.requestCounts;
    f["surfaces"] = s.surfaces.size();
    f["deferred"] = s.delayed.size();  // instances and delayed archives, made when a bucket needs them
    f["shaders"] = s.shadersNamed;
    frames.push_back(f);
  }, policy);
  RibParser(ri).parseFile(path);
  if (json) {
    std::printf("%s\n", nlohmann::json{{"scene", path}, {"frames", frames}}.dump(2).c_str());
    return kExitOk;
  }
  std::printf("scene: %s\nframes: %zu\n", path.c_str(), frames.size());
  for (auto& f : frames) {
    std::printf("frame %d: %dx%d %s", f["frame"].get<int>(), f["format"][0].get<int>(), f["format"][1].get<int>(),
                f["projection"].get<std::string>().c_str());
    if (f.contains("fov")) std::printf(" fov %g", f["fov"].get<double>());
    std::printf(", pixel samples %dx%d, filter %s %gx%g\n", f["pixel_samples"][0].get<int>(),
                f["pixel_samples"][1].get<int>(), f["filter"]["type"].get<std::string>().c_str(),
                f["filter"]["width"][0].get<double>(), f["filter"]["width"][1].get<double>());
    for (auto& d : f["displays"])
      std::printf("  display %s (%s, %s)\n", d["name"].get<std::string>().c_str(),
                  d["type"].get<std::string>().c_str(), d["mode"].get<std::string>().c_str());
    std::printf("  primitives:");
    for (auto& [k, v] : f["primitives"].items()) std::printf(" %s %d", k.c_str(), v.get<int>());
    std::printf(" (%zu surfaces", f["surfaces"].get<size_t>());
    if (const size_t n = f["deferred"].get<size_t>()) std::printf(", %zu instances or archives deferred", n);
    std::printf(")\n  shaders:");
    for (auto& sh : f["shaders"]) std::printf(" %s;", sh.get<std::string>().c_str());
    std::printf("\n");
  }
  return kExitOk;
}

namespace {

std::string typeStr(const PluginParamDecl& p) {
  std::string s = p.output ? "output " : "";
  s += p.varying ? "varying " : "uniform ";
  return s + typeName(p.type);
}

std::string defaultStr(const PluginParamDecl& p) {
  if (p.type == PType::String) return "\"" + p.defString + "\"";
  if (p.def.size() == 1) return fmt::format("{:g}", p.def[0]);
  return fmt::format("[{:g} {:g} {:g}]", p.def[0], p.def[1], p.def[2]);
}

}  // namespace

int doPlugins(const std::vector<std::string>& pluginPath, bool json) {
  PluginRegistry registry(PluginRegistry::defaultSearchPath(pluginPath));
  std::vector<std::string> problems;
  auto all = registry.all(&problems);
  nlohmann::json j = nlohmann::json::array();
  for (const PluginDesc* d : all) {
    nlohmann::json params = nlohmann::json::array();
    for (auto& p : d->params)
      params.push_back({{"name", p.name}, {"type", typeStr(p)}, {"default", defaultStr(p)}});
    j.push_back({{"name", d->name}, {"kind", kindName(d->kind)}, {"source", d->source},
                 {"description", d->description}, {"parameters", params}});
  }
  if (json) {
    std::printf("%s\n", nlohmann::json{{"search_path", registry.directories()}, {"plugins", j}, {"problems", problems}}
                             .dump(2)
                             .c_str());
  } else {
    std::printf("search path:");
    for (auto& d : registry.directories()) {
      std::error_code ec;
      std::printf(" %s%s", d.c_str(), fs::is_directory(d, ec) ? "" : " (not there)");
    }
    std::printf("\n\n");
    for (const PluginDesc* d : all) {
      std::printf("%-13s %-16s %s  [%s]\n", kindName(d->kind), d->name.c_str(), d->description.c_str(),
                  d->source.c_str());
      for (auto& p : d->params)
        std::printf("    %-18s %-22s %s\n", p.name.c_str(), typeStr(p).c_str(), defaultStr(p).c_str());
    }
    // Every library in the path that is not listed above, with why.
    if (!problems.empty()) {
      std::printf("\nnot loaded (%zu):\n", problems.size());
      for (auto& pr : problems) std::printf("  %s\n", pr.c_str());
    }
  }
  return kExitOk;
}


/// spangle shader: compile each .sl, write its shaders as NAME.spsl (or
/// describe them). Compile errors name file.sl:line:column.
int doShader(const ShaderArgs& a) {
  rsl::PreprocessOptions pp;
  pp.includeDirs = a.includes;
  for (const std::string& d : a.defines) {
    const size_t eq = d.find('=');
    pp.defines.emplace_back(d.substr(0, eq), eq == std::string::npos ? "1" : d.substr(eq + 1));
  }
  for (const std::string& f : a.files) {
    std::vector<rsl::Program> programs;
    double seconds = 0;
    if (fs::path(f).extension() == ".spsl") {
      std::ifstream in(f, std::ios::binary);
      if (!in) throw SceneError(FileLoc{f, 0, 0}, "cannot read " + f);
      std::stringstream ss;
      ss << in.rdbuf();
      rsl::Program p;
      if (!p.deserialize(ss.str())) throw SceneError(FileLoc{f, 0, 0}, "not a compiled shader of this spangle: " + f);
      programs.push_back(std::move(p));
    } else {
      const auto t0 = std::chrono::steady_clock::now();
      programs = rsl::compileFile(f, pp).shaders;
      seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    }
    for (const rsl::Program& p : programs) {
      for (const std::string& w : p.warnings) std::fprintf(stderr, "%s: warning: %s\n", f.c_str(), w.c_str());
      if (a.info) {
        std::printf("%s", rsl::describe(p).c_str());
        continue;
      }
      std::error_code ec;
      fs::create_directories(a.outDir, ec);
      const std::string out = (fs::path(a.outDir) / (p.name + ".spsl")).string();
      writeTextFile(out, p.serialize());
      std::fprintf(stderr, "compiled %s %s from %s into %s (%.3fs)\n", rsl::shaderKindName(p.kind), p.name.c_str(),
                   f.c_str(), out.c_str(), seconds);
    }
  }
  return kExitOk;
}

}  // namespace spangle::cli_detail
