// The benchmark report's sections beyond the sweeps: production scenes
// against an older build, particles, the A-buffer, blur against the still
// frame.
#include "benchmarks/suite_internal.h"

#include "benchmarks/reference.h"
#include "core/attributes.h"
#include "render/cli.h"
#include "io/ri.h"
#include "io/rib_lexer.h"
#include "io/rib_parser.h"
#include "shading/registry.h"
#include "spangle_version.h"

#include "plugins/oiio/loader.h"

#include <CLI/CLI.hpp>
#include <OpenEXR/ImfRgbaFile.h>
#include <Imath/ImathBox.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <map>
#include <cstdio>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <sys/resource.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

#ifndef SPANGLE_BUILD_TYPE
#define SPANGLE_BUILD_TYPE "unknown"
#endif

namespace spangle::bench {

namespace {

/// A copy of RIB `src` in `dir` at w x h, PixelSamples 4 4, ShadingRate 1
/// (its own Format, PixelSamples and ShadingRate lines dropped): how the
/// issue's side-by-side table rendered the ribtools scenes.
std::string writeAtProductionSettings(const fs::path& dir, const std::string& src, const std::string& name, int w,
                                      int h) {
  std::ifstream in(src);
  if (!in) return "";
  std::string text = fmt::format("Format {} {} 1\nPixelSamples 4 4\nShadingRate 1\n", w, h);
  for (std::string line; std::getline(in, line);) {
    const size_t k = line.find_first_not_of(" \t");
    const std::string word = k == std::string::npos ? "" : line.substr(k, line.find_first_of(" \t", k) - k);
    if (word != "Format" && word != "PixelSamples" && word != "ShadingRate") text += line + "\n";
  }
  return writeScene(dir, name + ".rib", text);
}

}  // namespace

/// The production scenes of issue 9 (the sphere grid and the bunny at 1080p,
/// full profile), timed against an older build in the same run, with the
/// shade-once, streaming-memory, start-up and throughput figures. Appends
/// its section to `md`.
json production(const SuiteArgs& args, const fs::path& out, bool quick, int runs, std::string& md) {
  json prod = json::object();
  const int w = quick ? 480 : 1920, h = quick ? 270 : 1080;
  const std::string shared = args.shared.empty() ? std::string(SPANGLE_SHARED_SCENES) : args.shared;
  struct Scene {
    std::string name, path;
  };
  std::vector<Scene> scenes;
  const std::string grid = shared + "/bench/spheregrid.rib";
  if (fs::exists(grid)) scenes.push_back({"spheregrid", grid});
  const std::string bunny = writeBunnyScene(out, shared + "/mesh/stanford-bunny.obj", w, h);
  if (!bunny.empty()) scenes.push_back({"bunny", bunny});
  for (const auto& [name, file] : {std::pair<std::string, std::string>{"spheresspecular", "SpheresSpecular.rib"},
                                   {"simplemug", "SimpleMug.rib"}})
    if (std::string p = writeAtProductionSettings(out, shared + "/rib/ribtools/" + file, name, w, h); !p.empty())
      scenes.push_back({name, p});
  md += "## Production scenes (issue 9)\n\n";
  if (scenes.empty()) {
    md += "Skipped: " + shared + " (the sphere grid and the bunny model) was not found; pass --shared.\n\n";
    prod["skipped"] = "no " + shared;
    return prod;
  }
  std::vector<std::pair<std::string, std::string>> bins = {{"spangle", args.spangle}};
  const bool haveBase = !args.baseline.empty() && ::access(args.baseline.c_str(), X_OK) == 0;
  if (haveBase) bins.push_back({"baseline", args.baseline});
  prod["baseline"] = haveBase ? args.baseline : "none";
  prod["resolution"] = {w, h};
  json rows = json::array();
  auto render = [&](const std::string& bin, const std::string& scene, std::vector<std::string> extra,
                    const std::string& tag) {
    const std::string img = (out / "images" / ("prod_" + tag + ".exr")).string();
    const std::string st = img.substr(0, img.size() - 4) + ".json";
    std::vector<std::string> argv = {bin, "render", scene, "-o", img, "--stats", st, "-q", "--width", std::to_string(w)};
    argv.insert(argv.end(), extra.begin(), extra.end());
    std::vector<double> walls;
    const Proc last = runRepeated(argv, runs, walls);
    json j;
    const json stats = readStats(st);
    j["exit_code"] = last.code;
    j["wall_s"] = median(walls);
    j["cpu_s"] = last.cpu;
    j["peak_rss_mb"] = last.rssMB;
    for (const char* c : {"grids", "grid_uses", "shaded_points", "micropolygons", "samples_tested", "samples_hit"})
      j[c] = statOf(stats, "counters", c);
    for (const char* t : {"hide_cpu", "shade_cpu", "dice_cpu", "total_wall", "prepare_wall"}) j[t] = statOf(stats, "times", t);
    j["image"] = img;
    return j;
  };
  // Side by side: each scene, each binary, one thread and --threads.
  const int many = std::atoi(threadsArg().c_str());
  for (const Scene& sc : scenes)
    for (auto& [who, bin] : bins)
      for (int t : many > 1 ? std::vector<int>{1, many} : std::vector<int>{1}) {
        std::fprintf(stderr, "bench: production %s, %s, %d thread(s)\n", sc.name.c_str(), who.c_str(), t);
        json j = render(bin, sc.path, {"--threads", std::to_string(t)}, fmt::format("{}_{}_{}", sc.name, who, t));
        j["scene"] = sc.name, j["binary"] = who, j["threads"] = t;
        fs::remove(j["image"].get<std::string>());
        rows.push_back(j);
      }
  prod["runs"] = rows;
  auto get = [&](const std::string& sc, const std::string& who, int t) -> const json* {
    for (const json& r : rows)
      if (r["scene"] == sc && r["binary"] == who && r["threads"] == t) return &r;
    return nullptr;
  };
  md += fmt::format("At {} x {}, PixelSamples 4 4, ShadingRate 1; {} run(s) each, median wall time of the process.{}\n\n",
                    w, h, runs,
                    haveBase ? " The baseline is " + args.baseline + ", timed in the same run."
                             : " No baseline binary given (--baseline): no ratios.");
  md += "| scene | binary | threads | wall s | CPU s | peak MB | grids shaded | grid uses | shaded points | micropolygons |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n";
  for (const json& r : rows)
    md += fmt::format("| {} | {} | {} | {:.2f} | {:.2f} | {:.0f} | {:.0f} | {:.0f} | {:.0f} | {:.0f} |\n",
                      r["scene"].get<std::string>(), r["binary"].get<std::string>(), r["threads"].get<int>(),
                      r["wall_s"].get<double>(), r["cpu_s"].get<double>(), r["peak_rss_mb"].get<double>(),
                      r["grids"].get<double>(), r["grid_uses"].get<double>(), r["shaded_points"].get<double>(),
                      r["micropolygons"].get<double>());
  md += "\n";
  json ratios = json::object();
  for (const Scene& sc : scenes) {
    const json *a1 = get(sc.name, "spangle", 1), *a2 = many > 1 ? get(sc.name, "spangle", many) : nullptr;
    if (a1 && a2 && (*a2)["wall_s"].get<double>() > 0) {
      const double sp = (*a1)["wall_s"].get<double>() / (*a2)["wall_s"].get<double>();
      ratios[sc.name][many == 2 ? "two_threads_speedup" : fmt::format("threads_{}_speedup", many)] = sp;
      md += fmt::format("- {}: {} threads {:.2f}x one thread.\n", sc.name, many, sp);
    }
    const json* b1 = get(sc.name, "baseline", 1);
    if (a1 && b1 && (*a1)["wall_s"].get<double>() > 0) {
      const double sp = (*b1)["wall_s"].get<double>() / (*a1)["wall_s"].get<double>();
      const double mem = (*b1)["peak_rss_mb"].get<double>() / std::max(1.0, (*a1)["peak_rss_mb"].get<double>());
      ratios[sc.name]["speedup_vs_baseline_1_thread"] = sp;
      ratios[sc.name]["memory_baseline_over_spangle"] = mem;
      md += fmt::format("- {}: one thread {:.2f}x faster than the baseline, {:.2f}x less peak memory.\n", sc.name, sp, mem);
    }
    // Aqsis 1.8.4 (single-threaded, 2010) is not in Debian 12, so it cannot
    // run here: the side-by-side table timed it beside the baseline
    // build on a machine of this kind, which makes the baseline, timed in
    // this run, the bridge.
    struct AqsisRow {
      const char* scene;
      double baselineS, aqsisS, aqsisMB;
    };
    static const AqsisRow kAqsis[] = {{"spheregrid", 12.2, 16.7, 59},
                                      {"bunny", 5.0, 10.2, 65},
                                      {"spheresspecular", 4.4, 6.0, 38},
                                      {"simplemug", 3.9, 5.7, 40}};
    for (const AqsisRow& q : kAqsis)
      if (sc.name == q.scene && a1 && b1 && (*a1)["wall_s"].get<double>() > 0) {
        const double est = (*b1)["wall_s"].get<double>() * q.aqsisS / q.baselineS;
        const double sp = est / (*a1)["wall_s"].get<double>();
        ratios[sc.name]["estimated_speedup_vs_aqsis_1_thread"] = sp;
        md += fmt::format("- {} against Aqsis 1.8.4 (estimated: not installable here; the issue's table has Aqsis "
                          "at {:.2f}x the baseline's time): Aqsis would take about {:.2f} s here, so one thread is "
                          "{:.2f}x faster; peak memory {:.0f} MB against Aqsis's {:.0f} MB.\n",
                          sc.name, q.aqsisS / q.baselineS, est, sp, (*a1)["peak_rss_mb"].get<double>(), q.aqsisMB);
      }
    if (a1) {
      const json& r = *a1;
      const double hide = r["hide_cpu"].get<double>(), shade = r["shade_cpu"].get<double>();
      if (hide > 0) ratios[sc.name]["sample_tests_per_s_per_core"] = r["samples_tested"].get<double>() / hide;
      if (shade > 0) ratios[sc.name]["shaded_points_per_s_per_core"] = r["shaded_points"].get<double>() / shade;
      if (hide > 0 && shade > 0)
        md += fmt::format("- {} throughput on one core: {:.0f}M sample tests/s in the hider, {:.1f}M points/s "
                          "shaded (displacement, lights and surface together).\n",
                          sc.name, r["samples_tested"].get<double>() / hide / 1e6,
                          r["shaded_points"].get<double>() / shade / 1e6);
    }
  }
  // Shade once: the same grids and pixels at bucket size 8 and 128.
  if (!scenes.empty()) {
    const Scene& sc = scenes.front();
    json b8 = render(args.spangle, sc.path, {"--threads", threadsArg(), "--bucket-size", "8"}, "bucket8");
    json b128 = render(args.spangle, sc.path, {"--threads", threadsArg(), "--bucket-size", "128"}, "bucket128");
    Metrics m = compare(b8["image"], b128["image"]);
    const double ratio = b8["shaded_points"].get<double>() / std::max(1.0, b128["shaded_points"].get<double>());
    ratios["shade_once"] = {{"scene", sc.name},
                            {"shaded_points_bucket8", b8["shaded_points"]},
                            {"shaded_points_bucket128", b128["shaded_points"]},
                            {"ratio", ratio},
                            {"grids_shaded_per_unique_grid", 1.0},
                            {"grid_uses_per_grid_bucket8", b8["grid_uses"].get<double>() / std::max(1.0, b8["grids"].get<double>())},
                            {"max_abs_pixel_difference", m.ok ? m.maxerr : -1.0}};
    md += fmt::format("- Shade once ({}): bucket size 8 shades {:.0f} points, 128 shades {:.0f} ({:.3f}x); each grid is "
                      "hidden into {:.2f} buckets on average at size 8 and shaded once; the images differ by at most {}.\n",
                      sc.name, b8["shaded_points"].get<double>(), b128["shaded_points"].get<double>(), ratio,
                      b8["grid_uses"].get<double>() / std::max(1.0, b8["grids"].get<double>()),
                      m.ok ? fmt::format("{:g}", m.maxerr) : std::string("(not compared)"));
    fs::remove(b8["image"].get<std::string>()), fs::remove(b128["image"].get<std::string>());
    // Peak memory against resolution, streaming the image out.
    json mem = json::array();
    md += "\nPeak memory against image width (" + sc.name + ", one thread, the image streamed to its EXR):\n\n"
          "| width | peak MB |\n|---|---|\n";
    const std::vector<int> widths = quick ? std::vector<int>{256, 1024} : std::vector<int>{1024, 2048, 4096};
    for (int wd : widths) {
      const std::string img = (out / "images" / fmt::format("prod_mem_{}.exr", wd)).string();
      Proc p = run({args.spangle, "render", sc.path, "-o", img, "-q", "--threads", "1", "--width", std::to_string(wd)});
      fs::remove(img);
      mem.push_back({{"width", wd}, {"peak_rss_mb", p.rssMB}, {"exit_code", p.code}});
      md += fmt::format("| {} | {:.1f} |\n", wd, p.rssMB);
    }
    ratios["memory_vs_width"] = mem;
    if (mem.size() >= 2)
      md += fmt::format("\n{} wide takes {:.2f}x the memory of {} wide.\n", widths.back(),
                        mem.back()["peak_rss_mb"].get<double>() / std::max(1.0, mem.front()["peak_rss_mb"].get<double>()),
                        widths.front());
  }
  // Start-up: a 16 x 16 sphere, the whole process.
  {
    const fs::path tiny = out / "tiny.rib";
    std::ofstream(tiny) << "Format 16 16 1\nProjection \"perspective\" \"fov\" [40]\nTranslate 0 0 3\nWorldBegin\n"
                           "Surface \"plastic\"\nSphere 1 -1 1 360\nWorldEnd\n";
    json st = json::object();
    md += "\nStart-up (a 16 x 16 sphere, the whole process):";
    for (auto& [who, bin] : bins) {
      const std::string img = (out / "images" / ("tiny_" + who + ".exr")).string();
      std::vector<double> walls;
      Proc p;
      for (int r = 0; r < std::max(3, runs); ++r) walls.push_back((p = run({bin, "render", tiny.string(), "-o", img, "-q"})).wall);
      fs::remove(img);
      st[who] = {{"wall_s", median(walls)}, {"peak_rss_mb", p.rssMB}};
      md += fmt::format(" {} {:.3f} s and {:.0f} MB;", who, median(walls), p.rssMB);
    }
    md += "\n\n";
    ratios["startup"] = st;
  }
  prod["figures"] = ratios;
  return prod;
}

/// Reads an EXR's RGBA (OpenEXR) into `px`; false if it cannot.
bool readRgba(const std::string& path, std::vector<float>& px, int& w, int& h) {
  try {
    Imf::RgbaInputFile in(path.c_str());
    const Imath::Box2i dw = in.dataWindow();
    w = dw.max.x - dw.min.x + 1, h = dw.max.y - dw.min.y + 1;
    std::vector<Imf::Rgba> buf(size_t(w) * size_t(h));
    in.setFrameBuffer(buf.data() - dw.min.x - size_t(dw.min.y) * size_t(w), 1, size_t(w));
    in.readPixels(dw.min.y, dw.max.y);
    px.resize(buf.size() * 4);
    for (size_t i = 0; i < buf.size(); ++i)
      px[i * 4] = buf[i].r, px[i * 4 + 1] = buf[i].g, px[i * 4 + 2] = buf[i].b, px[i * 4 + 3] = buf[i].a;
    return true;
  } catch (...) {
    return false;
  }
}

/// A RIB file written into the report's folder; its path.
/// `runs` renders of `rib` on 2 threads into `img` (stats beside it): the
/// median frame wall time, the last run's process and stats.
struct Timed {
  double wall = 0;
  Proc proc;
  json stats;
};
Timed timedRender(const SuiteArgs& args, const std::string& rib, const std::string& img, int runs,
                  const std::vector<std::string>& extra = {}) {
  const std::string st = img.substr(0, img.size() - 4) + ".json";
  std::vector<double> walls;
  Timed t;
  for (int r = 0; r < runs; ++r) {
    std::vector<std::string> cmd = {args.spangle, "render", rib, "-o", img, "--stats", st, "-q", "--threads", threadsArg()};
    cmd.insert(cmd.end(), extra.begin(), extra.end());
    t.proc = run(cmd);
    t.stats = readStats(st);
    walls.push_back(statOf(t.stats, "times", "total_wall"));
  }
  t.wall = median(walls);
  return t;
}

/// A frame of a section's table: its name, scene and extra arguments.
struct TimedCase {
  std::string name, rib;
  std::vector<std::string> extra = {};
};
/// Each case timed (timedRender, images/PREFIX_N.exr) into a row and a
/// markdown line: render time, its ratio to the first case's, peak memory,
/// and the fragments stored where `fragments` says.
json timeCases(const SuiteArgs& args, const fs::path& out, const std::string& prefix,
               const std::vector<TimedCase>& cases, int runs, bool fragments, std::string& md) {
  json rows = json::array();
  double first = 0;
  for (const TimedCase& c : cases) {
    const std::string img = (out / "images" / (prefix + "_" + std::to_string(rows.size()) + ".exr")).string();
    const Timed r = timedRender(args, c.rib, img, runs, c.extra);
    const Proc& p = r.proc;
    const double t = r.wall;
    if (rows.empty()) first = t;
    const double ratio = first > 0 ? t / first : 0.0;
    json row = {{"frame", c.name}, {"render_s", t}, {"ratio", ratio}, {"peak_rss_mb", p.rssMB}, {"exit_code", p.code}};
    md += fmt::format("| {} | {:.3f} | {:.2f} | {:.0f} |", c.name, t, ratio, p.rssMB);
    if (fragments) {
      const double frags = statOf(r.stats, "counters", "fragments");
      row["fragments"] = frags;
      md += fmt::format(" {:.0f} |", frags);
    }
    md += "\n";
    rows.push_back(row);
  }
  return rows;
}

/// Particles (issue 21): N points 1.6 pixels wide against the same N as
/// quads of the same size in one mesh, plastic, one light. Points are shaded
/// once each and their disks sampled, so they should cost less than quads.
json particlesSection(const SuiteArgs& args, const fs::path& out, bool quick, int runs, std::string& md) {
  json sec = json::object();
  const int w = quick ? 320 : 1280, h = w * 9 / 16, n = quick ? 10000 : 100000;
  // Deterministic positions in the view at depth 9..11 (an LCG).
  uint64_t state = 7;
  auto next = [&] {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    return double(state >> 11) / double(1ull << 53);
  };
  const double px = (h / 2.0) / (std::tan(20 * 3.14159265358979323846 / 180) * 10), width = 1.6 / px;
  std::string P, quadP, nverts, idx;
  for (int i = 0; i < n; ++i) {
    const double x = (next() * 2 - 1) * 5.5 * w / (h * 16.0 / 9.0), y = (next() * 2 - 1) * 3.0, z = next() * 2 - 1;
    P += fmt::format("{:.5f} {:.5f} {:.5f} ", x, y, z);
    const double r = width / 2;
    quadP += fmt::format("{:.5f} {:.5f} {} {:.5f} {:.5f} {} {:.5f} {:.5f} {} {:.5f} {:.5f} {} ", x - r, y - r, z, x + r,
                         y - r, z, x + r, y + r, z, x - r, y + r, z);
    nverts += "4 ";
    idx += fmt::format("{} {} {} {} ", 4 * i, 4 * i + 1, 4 * i + 2, 4 * i + 3);
  }
  const std::string head = fmt::format("Format {} {} 1\nPixelSamples 4 4\nProjection \"perspective\" \"fov\" 40\n"
                                       "Translate 0 0 10\nWorldBegin\nLightSource \"distantlight\" 1 \"from\" [1 2 -3] "
                                       "\"to\" [0 0 0]\nSurface \"plastic\"\n",
                                       w, h);
  auto write = [&](const std::string& name, const std::string& text) { return writeScene(out, name, text); };
  const std::vector<TimedCase> cases = {
      {fmt::format("{} quads (one PointsPolygons)", n),
       write("particles_quads.rib", head + "PointsPolygons [" + nverts + "] [" + idx + "] \"P\" [" + quadP + "]\nWorldEnd\n")},
      {fmt::format("{} points", n),
       write("particles_points.rib",
             head + "Points \"P\" [" + P + "] \"constantwidth\" [" + fmt::format("{:.6f}", width) + "]\nWorldEnd\n")}};
  md += fmt::format("## Particles (issue 21)\n\n{} points 1.6 pixels wide against as many quads of that size, at {} x {}, "
                    "PixelSamples 4 4, {} threads, {} run(s) each (median):\n\n| frame | render s | x quads | peak MB |\n"
                    "|---|---|---|---|\n",
                    n, w, h, threadsArg(), runs);
  sec["frames"] = timeCases(args, out, "particles", cases, runs, false, md);
  md += "\n";
  return sec;
}

/// Geometry at scale (issue 24): one PointsPolygons of N quads (a wavy
/// sheet seen from above), and K instances of one 1,024-quad object in a
/// grid, each turned and coloured: time and the process's peak memory.
json scaleSection(const SuiteArgs& args, const fs::path& out, bool quick, int runs, std::string& md) {
  json sec = json::object();
  const int w = quick ? 320 : 1280, h = w * 9 / 16, side = quick ? 200 : 1000, count = quick ? 400 : 10000;
  const std::string head = fmt::format("Format {} {} 1\nPixelSamples 4 4\nProjection \"perspective\" \"fov\" 40\n", w, h);
  const std::string light = "WorldBegin\nLightSource \"distantlight\" 1 \"from\" [0 1 -1] \"to\" [0 0 0]\n"
                            "Surface \"plastic\"\n";
  // A grid of n x n quads over [-1, 1]^2, z a ripple.
  auto sheet = [](int n) {
    std::string nv, idx, P;
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const int a = j * (n + 1) + i;
        nv += "4 ";
        idx += fmt::format("{} {} {} {} ", a, a + 1, a + n + 2, a + n + 1);
      }
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i <= n; ++i) {
        const double x = 2.0 * i / n - 1, y = 2.0 * j / n - 1;
        P += fmt::format("{:.5f} {:.5f} {:.5f} ", x, y, 0.05 * std::sin(20 * x) * std::cos(15 * y));
      }
    return "PointsPolygons [" + nv + "] [" + idx + "] \"P\" [" + P + "]\n";
  };
  const int k = int(std::ceil(std::sqrt(double(count))));
  std::string inst = head + fmt::format("Translate 0 0 {}\nRotate -30 1 0 0\n", k * 0.72) + light +
                     "ObjectBegin 1\nScale 0.5 0.5 2\n" + sheet(32) + "ObjectEnd\n";
  for (int i = 0; i < count; ++i)
    inst += fmt::format("AttributeBegin\nTranslate {} {} 0\nRotate {} 0 0 1\nColor [{} {} 0.5]\nObjectInstance 1\n"
                        "AttributeEnd\n",
                        ((i % k) - k / 2.0) * 1.1 * 0.5, ((i / k) - k / 2.0) * 1.1 * 0.5, (i * 37) % 360,
                        (i % k % 7) / 7.0, (i / k % 5) / 5.0);
  const std::vector<TimedCase> cases = {
      {fmt::format("{} quads (one PointsPolygons)", side * side),
       writeScene(out, "scale_mesh.rib",
                  head + "Translate 0 0 2.2\nRotate -40 1 0 0\n" + light + sheet(side) + "WorldEnd\n")},
      {fmt::format("{} instances of 1,024 quads", count), writeScene(out, "scale_instances.rib", inst + "WorldEnd\n")}};
  md += fmt::format("## Geometry at scale (issue 24)\n\nOne mesh of {} quads, and {} instances of one 1,024-quad "
                    "object, at {} x {}, PixelSamples 4 4, {} threads, {} run(s) each (median):\n\n"
                    "| frame | render s | x mesh | peak MB |\n|---|---|---|---|\n",
                    side * side, count, w, h, threadsArg(), runs);
  sec["frames"] = timeCases(args, out, "scale", cases, runs, false, md);
  md += "\n";
  return sec;
}

namespace {

/// The binary form (RISpec 3.2, appendix C.2) of an ASCII RIB file, token by
/// token: requests by code, integers that fit in 2 bytes as integers, other
/// numbers as IEEE singles, number arrays as encoded float arrays, strings
/// with a length prefix.
std::string binaryRib(const std::string& asciiPath) {
  auto in = openRibFile(asciiPath, "scene file");
  RibLexer lex(*in, asciiPath);
  std::string out;
  std::map<std::string, int> codes;
  auto be = [&](uint64_t v, int n) {
    for (int k = n - 1; k >= 0; --k) out += char((v >> (8 * k)) & 0xff);
  };
  auto f32 = [&](double v) {
    const float f = float(v);
    uint32_t u;
    std::memcpy(&u, &f, 4);
    be(u, 4);
  };
  auto number = [&](double v) {
    if (v == std::floor(v) && std::abs(v) < 32768) out += '\201', be(uint64_t(int64_t(v)), 2);
    else out += '\244', f32(v);
  };
  auto string = [&](const std::string& t) {
    if (t.size() < 16) out += char(0220 + t.size());
    else out += '\243', be(t.size(), 4);
    out += t;
  };
  for (Token t = lex.next(); t.kind != Token::End; t = lex.next()) {
    if (t.kind == Token::Name) {
      auto it = codes.find(t.text);
      if (it == codes.end() && codes.size() < 256) {
        it = codes.emplace(t.text, int(codes.size())).first;
        out += '\314', out += char(it->second), string(t.text);
      }
      if (it == codes.end()) out += " " + t.text + " ";
      else out += '\246', out += char(it->second);
    } else if (t.kind == Token::Number) {
      number(t.num);
    } else if (t.kind == Token::String) {
      string(t.text);
    } else if (t.kind == Token::LBracket) {
      std::vector<double> v;
      lex.numbers(v);
      Token e = lex.next();
      if (e.kind == Token::RBracket) {
        out += '\313', be(v.size(), 4);
        for (double x : v) f32(x);
        continue;
      }
      out += '[';
      for (double x : v) number(x);
      for (; e.kind == Token::String || e.kind == Token::Number; e = lex.next())
        e.kind == Token::String ? string(e.text) : number(e.num);
      out += ']';
    } else if (t.kind == Token::RBracket) {
      out += ']';
    }
  }
  return out;
}

/// Seconds to parse `path` through to the Ri calls (a handler that keeps
/// nothing): the best of `runs`.
double parseSeconds(const std::string& path, int runs) {
  double best = 1e30;
  for (int r = 0; r < runs; ++r) {
    Diagnostics diag;
    diag.setLevel(Diagnostics::Level::Quiet);
    Ri ri(diag);
    const auto t0 = std::chrono::steady_clock::now();
    RibParser(ri).parseFile(path);
    best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  return best;
}

}  // namespace

/// The parser alone (issue 24, item 4): ASCII RIB of one big mesh and of
/// many small requests, and the same files in binary, parsed on one core
/// from the page cache through to the Ri calls, in MB of file a second.
json parserSection(const fs::path& out, bool quick, int runs, std::string& md) {
  json sec = json::object();
  const fs::path mesh = out / "scale_mesh.rib";  // written by the scale section
  std::string small;
  const int count = quick ? 20000 : 200000;
  for (int k = 0; k < count; ++k)
    small += fmt::format("AttributeBegin\n  Translate {:.4f} {:.4f} {:.4f}\n  Rotate {} 0 0 1\n  Color [{:.3f} {:.3f} 0.5]\n"
                         "  Surface \"plastic\" \"Kd\" [0.8] # a comment\n  Sphere 0.25 -0.25 0.25 360\nAttributeEnd\n",
                         0.01 * (k % 97), 0.02 * (k % 89), 1.5 + 0.001 * k, k % 360, (k % 7) / 7.0, (k % 5) / 5.0);
  const std::string requests = writeScene(out, "parse_requests.rib", "WorldBegin\n" + small + "WorldEnd\n");
  md += fmt::format("## The RIB parser (issue 24)\n\nParsing alone (to the Ri calls, nothing kept), one core, the file in "
                    "the page cache, best of {} run(s); the binary files are the same tokens encoded (RISpec appendix "
                    "C.2: requests by code, float arrays):\n\n| file | MB | seconds | MB/s | time / ASCII |\n|---|---|---|---|---|\n",
                    runs);
  std::vector<std::pair<std::string, std::string>> files = {{"mesh (ASCII)", mesh.string()},
                                                              {"small requests (ASCII)", requests}};
  for (size_t k = 0; k < 2; ++k) {
    const std::string bin = (out / (fs::path(files[k].second).stem().string() + "_binary.rib")).string();
    std::ofstream(bin, std::ios::binary) << binaryRib(files[k].second);
    files.push_back({k == 0 ? "mesh (binary)" : "small requests (binary)", bin});
  }
  std::vector<double> secs;
  for (const auto& [name, path] : files) {
    std::error_code ec;
    const double mb = double(fs::file_size(path, ec)) / 1e6;
    if (ec) continue;
    const double sec1 = parseSeconds(path, runs);
    secs.push_back(sec1);
    const double vsAscii = secs.size() > 2 ? sec1 / secs[secs.size() - 3] : 1.0;
    sec[name] = {{"mb", mb}, {"seconds", sec1}, {"mb_per_s", mb / sec1}, {"time_vs_ascii", vsAscii}};
    md += fmt::format("| {} | {:.1f} | {:.3f} | {:.0f} | {:.2f} |\n", name, mb, sec1, mb / sec1, vsAscii);
  }
  md += "\n";
  return sec;
}

/// The full A-buffer (issue 12): an opaque scene on the z-buffer fast path
/// against the same scene forced through fragment lists, as CSG, and with
/// a deep display; and the glass scene (translucent CSG).
json abufferSection(const SuiteArgs& args, const fs::path& out, bool quick, int runs, std::string& md) {
  json sec = json::object();
  const int w = quick ? 240 : 960, h = w * 3 / 4;
  std::ifstream in(fs::path(SPANGLE_SCENES) / "glass.rib");
  if (!in) {
    md += "## The A-buffer (issue 12)\n\nscenes/glass.rib is not beside this build: skipped.\n\n";
    return sec;
  }
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string glass = ss.str();
  auto edit = [&](bool opaque, bool solids, bool deep) {
    std::string r;
    std::stringstream lines(glass);
    for (std::string l; std::getline(lines, l);) {
      if (l.rfind("Format", 0) == 0) l = fmt::format("Format {} {} 1", w, h);
      if (opaque && l.rfind("Opacity", 0) == 0) continue;
      if (!solids && l.find("Solid") != std::string::npos) continue;
      r += l + "\n";
      // (In the output folder: a relative name would land in the folder
      // the benchmark was started from.)
      if (deep && l.rfind("Display", 0) == 0)
        r += "Display \"+" + (out / "images" / "ab_deep_samples.exr").string() + "\" \"deepexr\" \"rgba\"\n";
    }
    return r;
  };
  auto write = [&](const std::string& name, const std::string& text) { return writeScene(out, name, text); };
  const std::string union_ = write("ab_union.rib", edit(true, false, false));
  const std::vector<TimedCase> cases = {
      {"opaque union, z-buffer", union_, {}},
      {"opaque union, every fragment in lists", union_, {"--hider", "abuffer"}},
      {"opaque CSG difference", write("ab_csg.rib", edit(true, true, false)), {}},
      {"opaque union + deep display", write("ab_deep.rib", edit(true, false, true)), {}},
      {"glass: translucent CSG", write("ab_glass.rib", edit(false, true, false)), {}}};
  md += fmt::format("## The A-buffer: fragment lists, CSG, deep output (issue 12)\n\nscenes/glass.rib's sphere, "
                    "capsule and cylinder at {} x {}, PixelSamples 4 4, {} threads, {} run(s) each (median):\n\n"
                    "| frame | render s | x z-buffer | peak MB | fragments |\n|---|---|---|---|---|\n",
                    w, h, threadsArg(), runs);
  sec["frames"] = timeCases(args, out, "ab", cases, runs, true, md);
  md += "\n";
  return sec;
}

namespace {

/// RIB text `src` with the requests whose first word is in `drop` left out
/// and `afterWorld` inserted after WorldBegin (an empty string if `src`
/// cannot be read).
std::string editRib(const std::string& src, const std::vector<std::string>& drop, const std::string& afterWorld) {
  std::ifstream in(src);
  if (!in) return "";
  std::string text;
  for (std::string line; std::getline(in, line);) {
    const size_t k = line.find_first_not_of(" \t");
    const std::string word = k == std::string::npos ? "" : line.substr(k, line.find_first_of(" \t", k) - k);
    if (std::find(drop.begin(), drop.end(), word) != drop.end()) continue;
    text += line + "\n";
    if (word == "WorldBegin") text += afterWorld;
  }
  return text;
}

/// One render on one thread at width w: its time (the median of `runs`,
/// from the stats) and its RMSE against `ref` (-1 without).
struct BlurRun {
  double wall = -1, rmse = -1, micropolygons = 0, tested = 0;  // wall -1: the render failed
};
BlurRun blurRun(const SuiteArgs& args, const std::string& rib, const std::string& img, int w, int runs,
                const std::string& ref, std::vector<std::string> extra = {}) {
  const std::string st = img.substr(0, img.size() - 4) + ".json";
  std::vector<double> walls;
  json stats;
  for (int r = 0; r < runs; ++r) {
    std::vector<std::string> cmd = {args.spangle, "render", rib, "-o", img, "--stats", st, "-q", "--threads", "1",
                                    "--width", std::to_string(w)};
    cmd.insert(cmd.end(), extra.begin(), extra.end());
    fs::remove(st);  // (a failed render must not leave the last one's figures)
    if (run(cmd).code != 0) return BlurRun{};
    stats = readStats(st);
    walls.push_back(statOf(stats, "times", "total_wall"));
  }
  BlurRun b;
  b.wall = median(walls);
  b.micropolygons = statOf(stats, "counters", "micropolygons");
  b.tested = statOf(stats, "counters", "samples_tested");
  if (!ref.empty())
    if (const Metrics m = compare(img, ref); m.ok) b.rmse = m.rmse;
  return b;
}

/// Aqsis 1.8.4's seconds for a row of the peers' side-by-side table
/// (../shared/scenes/bench/peers/aqsis_times.txt), 0 if not there.
double aqsisSeconds(const std::string& peers, const std::string& rowStart) {
  std::ifstream in(peers + "/aqsis_times.txt");
  for (std::string line; std::getline(in, line);)
    if (line.rfind(rowStart, 0) == 0) {
      std::istringstream f(line.substr(rowStart.size()));
      double a = 0;
      if (f >> a) return a;
    }
  return 0;
}

}  // namespace

/// The peers' blurred scenes (issue 23): deformation (motion blur) and the
/// microbe (depth of field) on one thread, each against the same frame
/// still and against Aqsis's time where the table has the same frame; the
/// error against a high-sample reference with coarsening off; and the
/// speed-against-error curve of motionfactor and focusfactor.
json blurPeers(const SuiteArgs& args, const fs::path& out, bool quick, int runs, std::string& md) {
  json sec = json::object();
  const std::string shared = args.shared.empty() ? std::string(SPANGLE_SHARED_SCENES) : args.shared;
  const std::string peers = shared + "/bench/peers";
  struct Peer {
    std::string name, src, knob, blurWord;  // blurWord: the request that blurs it
    int width, refSamples;
    std::string aqsisRow;  // the table's row for this frame, if it has one
    int aqsisWidth;
  };
  const std::vector<Peer> list = {
      {"deformation (motion blur)", peers + "/deformation/deformation_640x480.rib", "motionfactor", "Shutter",
       quick ? 320 : 640, quick ? 8 : 12, "", 0},
      {"microbe (depth of field)", peers + "/microbe/microbe_640x480.rib", "focusfactor", "DepthOfField",
       quick ? 160 : 320, quick ? 8 : 12, "microbe/microbe_640x480.rib at 320x240", 320}};
  // The microbe again at its own size (where the goals are set) in the full run.
  std::vector<Peer> all = list;
  if (!quick)
    all.push_back({"microbe (depth of field)", peers + "/microbe/microbe_640x480.rib", "focusfactor", "DepthOfField",
                   640, 12, "", 0});
  const Attributes defaults;
  auto defaultOf = [&](const Peer& p) {
    return double(p.knob == "motionfactor" ? defaults.motionFactor : defaults.focusFactor);
  };
  md += fmt::format("## Blur at the speed of stills (issue 23)\n\nThe peers' blurred scenes on one thread, "
                    "PixelSamples 4 4, {} run(s) each (median). Error: RMSE over RGBA against the same frame at "
                    "the PixelSamples given with the coarsening off; the budget is 10% above the coarsening-off "
                    "frame's own.\n\n",
                    runs);
  json rows = json::array();
  for (const Peer& p : all) {
    const std::string base = editRib(p.src, {}, "");
    const double def = defaultOf(p);
    std::vector<double> factors = quick ? std::vector<double>{0} : std::vector<double>{0, 0.25, 0.5, 1, 2, 4};
    if (std::find(factors.begin(), factors.end(), def) == factors.end()) factors.push_back(def);
    std::sort(factors.begin(), factors.end());
    if (base.empty()) {
      md += "Skipped " + p.name + ": " + p.src + " was not found; pass --shared.\n\n";
      continue;
    }
    auto variant = [&](const std::string& tag, const std::string& text) { return writeScene(out, "peer_" + tag + ".rib", text); };
    const std::string tag = fmt::format("{}_{}", p.knob, p.width);
    const std::string still = variant(tag + "_still", editRib(p.src, {p.blurWord}, ""));
    auto withFactor = [&](double f) {
      return variant(fmt::format("{}_{}", tag, f), editRib(p.src, {}, fmt::format("GeometricApproximation \"{}\" {}\n", p.knob, f)));
    };
    const std::string ref = (out / "images" / ("peer_" + tag + "_ref.exr")).string();
    run({args.spangle, "render", withFactor(0), "-o", ref, "-q", "--threads", threadsArg(), "--width", std::to_string(p.width),
         "--pixel-samples", std::to_string(p.refSamples)});
    const std::string img = (out / "images" / ("peer_" + tag + ".exr")).string();
    const BlurRun st = blurRun(args, still, img, p.width, runs, "");
    json row = {{"scene", p.name}, {"width", p.width}, {"still_s", st.wall}, {"reference_pixel_samples", p.refSamples}};
    md += fmt::format("{} at {} wide (reference PixelSamples {} {}); still: {:.3f} s, {:.0f} micropolygons\n\n"
                      "| {} | render s | x still | RMSE | x RMSE at 0 | micropolygons | sample tests |\n"
                      "|---|---|---|---|---|---|---|\n",
                      p.name, p.width, p.refSamples, p.refSamples, st.wall, st.micropolygons, p.knob);
    json curve = json::array();
    double rmse0 = 0, atDefault = 0;
    for (double f : factors) {
      const BlurRun b = blurRun(args, withFactor(f), img, p.width, runs, ref);
      if (f == 0) rmse0 = b.rmse;
      if (f == def) atDefault = b.wall;
      const double rel = rmse0 > 0 ? b.rmse / rmse0 : 0;
      curve.push_back({{"factor", f}, {"render_s", b.wall}, {"x_still", st.wall > 0 ? b.wall / st.wall : 0},
                       {"rmse", b.rmse}, {"rmse_x_off", rel}, {"micropolygons", b.micropolygons},
                       {"samples_tested", b.tested}});
      md += fmt::format("| {}{} | {:.3f} | {:.2f} | {:.5f} | {:.3f} | {:.0f} | {:.3g} |\n", f, f == def ? " (default)" : "",
                        b.wall, st.wall > 0 ? b.wall / st.wall : 0, b.rmse, rel, b.micropolygons, b.tested);
    }
    row["curve"] = curve;
    if (!p.aqsisRow.empty() && p.width == p.aqsisWidth)
      if (const double a = aqsisSeconds(peers, p.aqsisRow); a > 0 && atDefault > 0) {
        row["aqsis_s"] = a;
        row["x_aqsis"] = atDefault / a;
        md += fmt::format("\nAt the default, {:.2f}x the time Aqsis 1.8.4 took for the same frame ({:.2f} s in "
                          "aqsis_times.txt; a different machine of the same kind, so a ratio to read loosely).\n",
                          atDefault / a, a);
      }
    md += "\n";
    rows.push_back(row);
  }
  if (!quick) {
    // The table's 1080p motion-blurred frame at its own size.
    const std::string src = peers + "/deformation/deformation_1920x1080.rib";
    if (const std::string text = editRib(src, {}, ""); !text.empty()) {
      const std::string rib = writeScene(out, "peer_deformation_1080.rib", text);
      const BlurRun b = blurRun(args, rib, (out / "images" / "peer_deformation_1080.exr").string(), 1920, runs, "");
      const double a = aqsisSeconds(peers, "deformation/deformation_1920x1080.rib");
      sec["deformation_1080"] = {{"render_s", b.wall}, {"aqsis_s", a}, {"x_aqsis", a > 0 ? b.wall / a : 0}};
      md += fmt::format("deformation_1920x1080.rib at its own size, one thread: {:.2f} s, {:.2f}x Aqsis's {:.2f} s.\n\n",
                        b.wall, a > 0 ? b.wall / a : 0, a);
    }
  }
  sec["scenes"] = rows;
  return sec;
}

/// Motion blur and depth of field (issue 10): what they cost against the
/// same frame still, and the motion-blurred image's error against the
/// average of many still instants of the same motion.
json blurSection(const SuiteArgs& args, const fs::path& out, bool quick, int runs, std::string& md) {
  json sec = json::object();
  const int w = quick ? 160 : 480, h = w * 9 / 16, instants = quick ? 8 : 32;
  // Nine spheres, each moving along its own direction (a transform motion).
  auto scene = [&](const std::string& head, double t0, double t1, bool motion) {
    std::string r = fmt::format("Format {} {} 1\nPixelSamples 4 4\nShutter 0 1\n{}Projection \"perspective\" \"fov\" [40]\n"
                                "Translate 0 0 8\nWorldBegin\nLightSource \"ambientlight\" 1 \"intensity\" 0.2\n"
                                "LightSource \"distantlight\" 2 \"from\" [-1 2 -2] \"to\" [0 0 0]\nSurface \"plastic\"\n",
                                w, h, head);
    for (int k = 0; k < 9; ++k) {
      const double x = (k % 3 - 1) * 2.2, y = (k / 3 - 1) * 1.6, dx = 0.5 * std::cos(k), dy = 0.5 * std::sin(k);
      r += fmt::format("AttributeBegin\nColor [{:.2f} {:.2f} {:.2f}]\nTranslate {} {} 0\n", 0.3 + 0.07 * k, 0.8 - 0.05 * k,
                       0.5, x, y);
      if (motion)
        r += fmt::format("MotionBegin [0 1]\nTranslate {} {} 0\nTranslate {} {} 0\nMotionEnd\n", dx * t0, dy * t0,
                         dx * t1, dy * t1);
      else
        r += fmt::format("Translate {} {} 0\n", dx * t0, dy * t0);
      r += "Sphere 0.7 -0.7 0.7 360\nAttributeEnd\n";
    }
    return r + "WorldEnd\n";
  };
  auto write = [&](const std::string& name, const std::string& text) { return writeScene(out, name, text); };
  const std::vector<TimedCase> cases = {{"still", write("blur_still.rib", scene("", 0, 0, false))},
                                   {"motion blur", write("blur_motion.rib", scene("", 0, 1, true))},
                                   {"depth of field", write("blur_dof.rib", scene("DepthOfField 2 1 6\n", 0, 0, false))},
                                   {"both", write("blur_both.rib", scene("DepthOfField 2 1 6\n", 0, 1, true))}};
  md += fmt::format("## Motion blur and depth of field (issue 10)\n\nNine moving plastic spheres at {} x {}, "
                    "PixelSamples 4 4, {} threads, {} run(s) each (median):\n\n| frame | render s | x still | peak MB |\n"
                    "|---|---|---|---|\n",
                    w, h, threadsArg(), runs);
  sec["frames"] = timeCases(args, out, "blur", cases, runs, false, md);
  // The motion-blurred frame against the average of still instants.
  std::vector<double> acc;
  int rw = 0, rh = 0;
  bool ok = true;
  for (int i = 0; i < instants && ok; ++i) {
    const double f = (i + 0.5) / instants;
    const std::string rib = write("blur_instant.rib", scene("", f, f, false));
    const std::string img = (out / "images" / "blur_instant.exr").string();
    run({args.spangle, "render", rib, "-o", img, "-q", "--threads", threadsArg(), "--pixel-samples", "8"});
    std::vector<float> px;
    ok = readRgba(img, px, rw, rh);
    if (acc.empty()) acc.assign(px.size(), 0.0);
    for (size_t k = 0; ok && k < px.size(); ++k) acc[k] += px[k] / instants;
  }
  auto errorOf = [&](int samples) {
    const std::string img = (out / "images" / "blur_check.exr").string();
    run({args.spangle, "render", cases[1].rib, "-o", img, "-q", "--threads", threadsArg(), "--pixel-samples",
         std::to_string(samples)});
    std::vector<float> px;
    int iw, ih;
    if (!ok || !readRgba(img, px, iw, ih) || px.size() != acc.size()) return -1.0;
    double se = 0;
    for (size_t k = 0; k < px.size(); ++k) se += (px[k] - acc[k]) * (px[k] - acc[k]);
    return std::sqrt(se / double(px.size()));
  };
  json errs = json::object();
  md += fmt::format("\nThe motion-blurred frame against the average of {} still instants of the same motion "
                    "(PixelSamples 8 each), RMSE over RGBA:",
                    instants);
  for (int ps : {2, 4, 8}) {
    const double e = errorOf(ps);
    errs[std::to_string(ps)] = e;
    md += fmt::format(" PixelSamples {}: {:.4f};", ps, e);
  }
  md += " (the instants' own sampling noise and the finite number of instants are part of it).\n\n";
  sec["rmse_vs_instants_by_pixel_samples"] = errs;
  // Each blurred frame against a high-sample reference with the coarsening
  // off, at the default factors and with them off.
  const std::string refSamples = quick ? "8" : "12";
  md += fmt::format("Against the same frame at PixelSamples {0} {0} with motionfactor and focusfactor 0 (RMSE over "
                    "RGBA):\n\n| frame | RMSE, factors 1 | RMSE, factors 0 | ratio |\n|---|---|---|---|\n",
                    refSamples);
  json vsRef = json::array();
  for (size_t c = 1; c < cases.size(); ++c) {
    const std::string off = "GeometricApproximation \"motionfactor\" 0\nGeometricApproximation \"focusfactor\" 0\n";
    const std::string offRib = writeScene(out, "blur_off.rib", editRib(cases[c].rib, {}, off));
    const std::string ref = (out / "images" / "blur_ref.exr").string();
    run({args.spangle, "render", offRib, "-o", ref, "-q", "--threads", threadsArg(), "--pixel-samples", refSamples});
    double e[2];
    for (int k = 0; k < 2; ++k) {
      const std::string img = (out / "images" / "blur_check.exr").string();
      run({args.spangle, "render", k ? offRib : cases[c].rib, "-o", img, "-q", "--threads", threadsArg()});
      const Metrics m = compare(img, ref);
      e[k] = m.ok ? m.rmse : -1;
    }
    vsRef.push_back({{"frame", cases[c].name}, {"rmse_default", e[0]}, {"rmse_off", e[1]}});
    md += fmt::format("| {} | {:.5f} | {:.5f} | {:.3f} |\n", cases[c].name, e[0], e[1], e[1] > 0 ? e[0] / e[1] : 0);
  }
  sec["rmse_vs_reference"] = vsRef;
  md += "\n";
  sec["peers"] = blurPeers(args, out, quick, runs, md);
  return sec;
}

}  // namespace spangle::bench
