// The benchmark suite: every render is a separate `spangle render` process,
// so wall time, CPU time and peak resident memory (wait4's ru_maxrss) are
// its own. Errors are measured against a reference with OpenImageIO.
#include "benchmarks/suite.h"
#include "benchmarks/suite_internal.h"

#include "benchmarks/reference.h"
#include "render/cli.h"
#include "io/ri.h"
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
#include <cstdio>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <random>
#include <sched.h>
#include <sstream>
#include <sys/resource.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

#ifndef SPANGLE_BUILD_TYPE
#define SPANGLE_BUILD_TYPE "unknown"
#endif

namespace spangle::bench {

namespace fs = std::filesystem;
using json = nlohmann::json;


/// Runs argv as a child with stdout and stderr discarded; measures it.
Proc runHere(const std::vector<std::string>& argv) {
  std::vector<char*> a;
  for (auto& s : argv) a.push_back(const_cast<char*>(s.c_str()));
  a.push_back(nullptr);
  auto t0 = std::chrono::steady_clock::now();
  pid_t pid = fork();
  if (pid == 0) {
    int devnull = open("/dev/null", O_WRONLY);
    dup2(devnull, 1);
    dup2(devnull, 2);
    execv(a[0], a.data());
    _exit(127);
  }
  Proc p;
  int status = 0;
  struct rusage ru {};
  wait4(pid, &status, 0, &ru);
  p.wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  p.code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  p.cpu = double(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) + 1e-6 * double(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
  p.rssMB = double(ru.ru_maxrss) / 1024.0;
  return p;
}

/// Renders are started by a small process forked when the suite begins:
/// a child's peak resident memory (ru_maxrss) includes what it inherited
/// from the process that forked it until its exec, and the suite itself
/// grows (OpenImageIO, references) far past a render's own size.
class Spawner {
 public:
  void start() {
    int down[2], up[2];
    if (pipe(down) != 0 || pipe(up) != 0) return;
    pid_ = fork();
    if (pid_ == 0) {
      close(down[1]), close(up[0]);
      for (;;) {
        uint32_t n = 0;
        if (!readAll(down[0], &n, sizeof n)) _exit(0);
        std::string buf(n, '\0');
        if (!readAll(down[0], buf.data(), n)) _exit(0);
        std::vector<std::string> argv;
        for (size_t a = 0, b; a < buf.size(); a = b + 1) argv.push_back(buf.substr(a, (b = buf.find('\0', a)) - a));
        const Proc p = runHere(argv);
        if (::write(up[1], &p, sizeof p) != ssize_t(sizeof p)) _exit(1);
      }
    }
    close(down[0]), close(up[1]);
    to_ = down[1], from_ = up[0];
  }
  bool running() const { return to_ >= 0; }
  Proc run(const std::vector<std::string>& argv) {
    std::string buf;
    for (const std::string& a : argv) buf += a, buf += '\0';
    const uint32_t n = uint32_t(buf.size());
    Proc p;
    if (::write(to_, &n, sizeof n) != ssize_t(sizeof n) || ::write(to_, buf.data(), n) != ssize_t(n) ||
        !readAll(from_, &p, sizeof p))
      return runHere(argv);
    return p;
  }
  ~Spawner() {
    if (to_ < 0) return;
    close(to_), close(from_);
    waitpid(pid_, nullptr, 0);
  }

 private:
  static bool readAll(int fd, void* dst, size_t n) {
    auto* d = static_cast<char*>(dst);
    while (n > 0) {
      const ssize_t r = ::read(fd, d, n);
      if (r <= 0) return false;
      d += r, n -= size_t(r);
    }
    return true;
  }
  pid_t pid_ = -1;
  int to_ = -1, from_ = -1;
};

Spawner& spawner() {
  static Spawner s;
  return s;
}

namespace {
int gThreads = 2;
Busy gBusy;
const auto gStart = std::chrono::steady_clock::now();

/// The threads a render asks for (its --threads), else every core.
int threadsOf(const std::vector<std::string>& argv) {
  for (size_t i = 0; i + 1 < argv.size(); ++i)
    if (argv[i] == "--threads") return std::max(1, std::atoi(argv[i + 1].c_str()));
  return int(std::max(1u, std::thread::hardware_concurrency()));
}
}  // namespace

std::string threadsArg() { return std::to_string(gThreads); }
const Busy& busyRenders() { return gBusy; }

Proc run(const std::vector<std::string>& argv) {
  Proc p = spawner().running() ? spawner().run(argv) : runHere(argv);
  // Progress: the suite runs for minutes; a line per render, with its time.
  ++gBusy.renders;
  std::string what;
  for (size_t i = 1; i < argv.size() && what.size() < 100; ++i)
    what += (i > 1 ? " " : "") + (i == 2 ? fs::path(argv[i]).filename().string() : argv[i]);
  const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - gStart).count();
  // A render of a second or more whose CPU time is well under what its
  // threads ask for (capped at the CPUs it may use) waited for the machine.
  cpu_set_t set;
  CPU_ZERO(&set);
  const int allowed = sched_getaffinity(0, sizeof set, &set) == 0 ? CPU_COUNT(&set) : 1;
  const double want = double(std::min(threadsOf(argv), allowed));
  const bool busy = p.wall >= 1.0 && p.cpu < 0.7 * want * p.wall;
  if (busy) {
    ++gBusy.busy;
    if (gBusy.examples.size() < 5)
      gBusy.examples.push_back(fmt::format("{} ({:.2f} s wall, {:.2f} s CPU)", what, p.wall, p.cpu));
  }
  std::fprintf(stderr, "bench: [%dm%02ds] render %d: %s: %.2f s%s\n", int(el / 60), int(el) % 60, gBusy.renders,
               what.c_str(), p.wall, busy ? " (busy: CPU well under wall)" : "");
  return p;
}

/// Runs argv `runs` times; each wall time goes to `walls`; the last run's
/// measures are returned.
Proc runRepeated(const std::vector<std::string>& argv, int runs, std::vector<double>& walls) {
  Proc last;
  for (int r = 0; r < runs; ++r) {
    last = run(argv);
    walls.push_back(last.wall);
  }
  return last;
}

struct Config {
  std::string sweep, label;
  std::vector<std::string> flags;
  bool isDefault = false;
  int threads = 2;
};


Metrics compare(const std::string& img, const std::string& ref) {
  Metrics m;
  const SpOiio* oiio = oiioModule();
  if (!oiio) return m;
  char err[512];
  m.ok = oiio->compare(img.c_str(), ref.c_str(), 0.01f, &m.rmse, &m.maxerr, &m.psnr, &m.over, err, int(sizeof err)) == 0;
  return m;
}

void writeExr(const std::string& path, const FrameBuffer& fb) {
  std::vector<Imf::Rgba> px(size_t(fb.width) * size_t(fb.height));
  for (size_t i = 0; i < px.size(); ++i)
    px[i] = Imf::Rgba(fb.rgba[i * 4], fb.rgba[i * 4 + 1], fb.rgba[i * 4 + 2], fb.rgba[i * 4 + 3]);
  Imf::RgbaOutputFile out(path.c_str(), fb.width, fb.height, Imf::WRITE_RGBA);
  out.setFrameBuffer(px.data(), 1, size_t(fb.width));
  out.writePixels(fb.height);
}

/// A large scene: many small spheres over a plane (generated, fixed seed).
std::string writeLargeScene(const fs::path& dir, int count) {
  fs::path p = dir / fmt::format("large_{}.rib", count);
  std::ofstream f(p);
  f << "# Generated by spangle bench: " << count << " spheres, seed 7\n"
    << "Format 320 180 1\nPixelSamples 4 4\nPixelFilter \"gaussian\" 2 2\nShadingRate 1\n"
    << "Projection \"perspective\" \"fov\" 40\nTranslate 0 -0.5 8\nRotate -30 1 0 0\nWorldBegin\n"
    << "LightSource \"ambientlight\" 1 \"intensity\" 0.1\n"
    << "LightSource \"distantlight\" 2 \"from\" [-1 2 -2] \"to\" [0 0 0]\nSurface \"plastic\"\n";
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> U(-1, 1);
  for (int i = 0; i < count; ++i)
    f << fmt::format("AttributeBegin\nColor [{:.3f} {:.3f} {:.3f}]\nTranslate {:.4f} {:.4f} {:.4f}\nSphere 0.02 -0.02 0.02 360\nAttributeEnd\n",
                     0.5f + 0.5f * U(rng), 0.5f + 0.5f * U(rng), 0.5f + 0.5f * U(rng), 5 * U(rng), 0.3f * U(rng) + 0.3f,
                     5 * U(rng));
  f << "WorldEnd\n";
  return p.string();
}

/// The bunny scene of issue 9: the Stanford bunny OBJ as one PointsPolygons,
/// plastic, two distant lights, framed at `w` x `h`.
std::string writeBunnyScene(const fs::path& dir, const std::string& obj, int w, int h) {
  std::ifstream in(obj);
  if (!in) return "";
  std::vector<float> P;
  std::vector<int> nverts, verts;
  for (std::string line; std::getline(in, line);) {
    std::istringstream ls(line);
    std::string tag;
    ls >> tag;
    if (tag == "v") {
      float x, y, z;
      ls >> x >> y >> z;
      P.insert(P.end(), {x, y, z});
    } else if (tag == "f") {
      int n = 0;
      for (std::string v; ls >> v; ++n) verts.push_back(std::stoi(v.substr(0, v.find('/'))) - 1);
      nverts.push_back(n);
    }
  }
  if (P.empty() || nverts.empty()) return "";
  V3f lo(1e30f), hi(-1e30f);
  for (size_t i = 0; i < P.size(); i += 3)
    for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], P[i + size_t(k)]), hi[k] = std::max(hi[k], P[i + size_t(k)]);
  const V3f c = (lo + hi) * 0.5f;
  const float size = (hi - lo).length();
  fs::path p = dir / "bunny.rib";
  std::ofstream f(p);
  f << "# Generated by spangle bench from " << fs::path(obj).filename().string()
    << ": PointsPolygons, plastic, two distant lights\n"
    << fmt::format("Format {} {} 1\nPixelSamples 4 4\nShadingRate 1\nProjection \"perspective\" \"fov\" [30]\n", w, h)
    << fmt::format("Translate 0 0 {:.6f}\nRotate 180 0 1 0\nTranslate {:.6f} {:.6f} {:.6f}\n", 2.2f * size, -c.x, -c.y,
                   -c.z)
    << "WorldBegin\nLightSource \"distantlight\" 1 \"intensity\" [0.9] \"from\" [-1 2 3] \"to\" [0 0 0]\n"
    << "LightSource \"distantlight\" 2 \"intensity\" [0.4] \"from\" [2 1 1] \"to\" [0 0 0]\n"
    << "Color [0.8 0.7 0.6]\nSurface \"plastic\" \"Ks\" [0.4] \"roughness\" [0.15]\nPointsPolygons [";
  for (int n : nverts) f << n << ' ';
  f << "] [";
  for (int v : verts) f << v << ' ';
  f << "] \"P\" [";
  for (float x : P) f << fmt::format("{:g} ", x);
  f << "]\nWorldEnd\n";
  return p.string();
}

/// A counter or time from a stats file's first frame (0 where the binary
/// that wrote it did not have it).
double statOf(const json& st, const char* group, const char* key) {
  try {
    const json& f = st.at("frames").at(0).at(group);
    return f.contains(key) ? f.at(key).get<double>() : 0.0;
  } catch (...) {
    return 0.0;
  }
}

json readStats(const std::string& path) {
  try {
    std::ifstream in(path);
    return json::parse(in);
  } catch (...) {
    return json::object();
  }
}

double loadAverage() {
  std::ifstream in("/proc/loadavg");
  double l = 0;
  in >> l;
  return l;
}

std::string machine() {
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown";
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

/// Where a plot's axes sit (fractions of the picture, 900 x 560 pixels) and
/// the decades they span (log10).
struct PlotFrame {
  double left = 0.12, right = 0.97, bottom = 0.11, top = 0.92;
  double lx0 = 0, lx1 = 1, ly0 = 0, ly1 = 1;
  static constexpr double kW = 900, kH = 560;
  /// Picture pixels (y down) of a data point.
  std::pair<double, double> px(double x, double y) const {
    const double gx = (std::log10(x) - lx0) / (lx1 - lx0), gy = (std::log10(y) - ly0) / (ly1 - ly0);
    return {kW * (left + gx * (right - left)), kH * (1 - (bottom + gy * (top - bottom)))};
  }
};
struct PlotLabel {
  double x, y;
  std::string text, colour;
};

/// gnuplot `set label` commands for each label beside its point, at the
/// first of a ring of places (right, left, above, below, then further out)
/// where its box overlaps no other label, no point, the default's circle,
/// the key or the edge of the axes.
std::string placeLabels(const PlotFrame& fr, const std::vector<PlotLabel>& labels,
                        const std::vector<std::pair<double, double>>& points, std::pair<double, double> def) {
  struct Box {
    double x0, y0, x1, y1;
    bool hits(const Box& o) const { return x0 < o.x1 && o.x0 < x1 && y0 < o.y1 && o.y0 < y1; }
  };
  std::vector<Box> taken;
  for (const auto& [x, y] : points) {
    const auto [u, v] = fr.px(x, y);
    taken.push_back({u - 5, v - 5, u + 5, v + 5});
  }
  if (def.first > 0) {
    const auto [u, v] = fr.px(def.first, def.second);
    taken.push_back({u - 14, v - 14, u + 14, v + 14});
  }
  const double axL = fr.left * PlotFrame::kW, axR = fr.right * PlotFrame::kW;
  const double axT = (1 - fr.top) * PlotFrame::kH, axB = (1 - fr.bottom) * PlotFrame::kH;
  taken.push_back({axR - 270, axT, axR, axT + 95});  // the key, top right
  constexpr double kCharW = 8.0, kCharH = 16.0;       // pngcairo's default font
  std::string cmds;
  int n = 0;
  for (const PlotLabel& l : labels) {
    const auto [u, v] = fr.px(l.x, l.y);
    const double w = kCharW * double(l.text.size()), h = kCharH;
    Box best{u + 8, v - h / 2, u + 8 + w, v + h / 2};
    bool found = false;
    for (double d = 8; d <= 64 && !found; d *= 2)
      for (int side = 0; side < 8 && !found; ++side) {
        // right, left, above, below, and the four diagonals
        const double dx[8] = {d, -d - w, -w / 2, -w / 2, d, -d - w, d, -d - w};
        const double dy[8] = {-h / 2, -h / 2, -d - h, d, -d - h, -d - h, d, d};
        const Box b{u + dx[side], v + dy[side], u + dx[side] + w, v + dy[side] + h};
        if (b.x0 < axL + 2 || b.x1 > axR - 2 || b.y0 < axT + 2 || b.y1 > axB - 2) continue;
        if (std::any_of(taken.begin(), taken.end(), [&](const Box& t) { return t.hits(b); })) continue;
        best = b;
        found = true;
      }
    taken.push_back(best);
    // Back to graph coordinates (0..1 over the axes), the label's left end
    // at its box's left and vertical centre.
    const double gx = (best.x0 - axL) / (axR - axL), gy = (axB - (best.y0 + best.y1) / 2) / (axB - axT);
    cmds += fmt::format("set label {} \"{}\" at graph {:.4f}, graph {:.4f} left tc rgb '{}' front\n", ++n, l.text, gx,
                        gy, l.colour);
  }
  return cmds;
}

std::string writeScene(const fs::path& out, const std::string& name, const std::string& text) {
  const fs::path p = out / name;
  std::ofstream(p) << text;
  return p.string();
}



int runSuite(const SuiteArgs& args) {
  spawner().start();  // first, while this process is small
  const bool quick = args.quick;
  const int runs = args.runs > 0 ? args.runs : (quick ? 1 : 3);
  const int width = quick ? 160 : 320;
  const int refSpp = quick ? 12 : 32;
  fs::path out(args.out);
  fs::create_directories(out / "images");
  fs::create_directories(out / "plots");
  const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
  // What the machine gives the suite: the CPUs this process may run on
  // (taskset, a cpuset) and how loaded it is.
  cpu_set_t cpuSet;
  CPU_ZERO(&cpuSet);
  const int allowed = sched_getaffinity(0, sizeof cpuSet, &cpuSet) == 0 ? CPU_COUNT(&cpuSet) : int(cores);
  const double loadStart = loadAverage();
  if (allowed < args.threads)
    std::fprintf(stderr, "bench: warning: --threads %d but this process may use %d CPU%s (taskset, a cpuset): the "
                         "thread figures will say so\n",
                 args.threads, allowed, allowed == 1 ? "" : "s");
  if (loadStart > 0.5 * allowed)
    std::fprintf(stderr, "bench: warning: the machine is busy (load average %.2f on %d CPUs): times will be slow "
                         "and noisy\n",
                 loadStart, allowed);

  struct SceneDef {
    std::string name, path;
    bool sweeps = true;
  };
  std::vector<SceneDef> scenes = {{"quadrics", args.scenes + "/quadrics.rib"},
                                  {"polygons", args.scenes + "/polygons.rib"},
                                  {"transparent", args.scenes + "/transparent.rib"}};
  scenes.push_back({"large", writeLargeScene(out, quick ? 5000 : 200000), false});
  if (args.productionOnly) scenes.clear();  // only the production section

  std::vector<double> srs = quick ? std::vector<double>{4, 2, 1, 0.5} : std::vector<double>{8, 4, 2, 1, 0.5, 0.25};
  std::vector<int> pss = quick ? std::vector<int>{1, 2, 4} : std::vector<int>{1, 2, 4, 8};
  std::vector<std::string> filters = {"box:1", "gaussian:2", "catmull-rom:4"};
  if (!quick) filters.insert(filters.end(), {"triangle:2", "sinc:4", "blackman-harris:3"});
  std::vector<int> grids = quick ? std::vector<int>{16, 256, 1024} : std::vector<int>{16, 64, 256, 1024};
  std::vector<int> buckets = quick ? std::vector<int>{8, 32, 64} : std::vector<int>{8, 16, 32, 64};
  std::vector<int> widths = quick ? std::vector<int>{128, 256, 512} : std::vector<int>{512, 1024, 2048, 4096};
  gThreads = args.threads;
  std::vector<int> threads = {1, args.threads};
  if (args.threads == 1) threads = {1};
  if (!quick && cores >= 4 && args.threads < 4) threads.push_back(4);

  json report;
  report["spangle"] = kVersion;
  report["profile"] = quick ? "quick" : "full";
  report["machine"] = {{"cpu", machine()}, {"cores", cores}, {"cpus_allowed", allowed}, {"load_average_start", loadStart}};
  report["threads"] = args.threads;
  report["build_type"] = SPANGLE_BUILD_TYPE;
  report["runs_per_setting"] = runs;
  report["default_settings"] = {{"ShadingRate", 1}, {"PixelSamples", 4}, {"filter", "gaussian:2"},
                                {"gridsize", 256}, {"bucketsize", 32}};
  json all = json::array();
  std::ofstream csv(out / "report.csv");
  csv << "scene,sweep,setting,threads,width,runs,wall_median_s,wall_min_s,wall_max_s,cpu_s,peak_rss_mb,"
         "micropolygons,samples_tested,fragments,rmse,max_abs_error,psnr,fraction_over_0.01,reference\n";

  for (const SceneDef& sc : scenes) {
    std::fprintf(stderr, "bench: %s\n", sc.name.c_str());
    // The reference: ray cast for analytic primitives, else spangle's own
    // highest settings.
    std::string refPath = (out / "images" / ("ref_" + sc.name + ".exr")).string();
    std::string refKind;
    if (sc.sweeps) {
      ReferenceResult ref = renderReference(sc.path, width, refSpp, 0);
      if (ref.supported) {
        writeExr(refPath, ref.image);
        // The reference's own noise: against one with a quarter of the
        // samples, whose error is twice as large, so noise ~ RMSE / 2.
        ReferenceResult half = renderReference(sc.path, width, refSpp / 2, 0);
        std::string halfPath = (out / "images" / ("refhalf_" + sc.name + ".exr")).string();
        writeExr(halfPath, half.image);
        Metrics nm = compare(halfPath, refPath);
        report["reference_noise_rmse"][sc.name] = nm.rmse / 2;
        refKind = fmt::format("ray cast, {}x{} samples per pixel ({:.1f}s; noise ~{:.5f} RMSE)", refSpp, refSpp,
                              ref.seconds, nm.rmse / 2);
      } else {
        run({args.spangle, "render", sc.path, "-o", refPath, "-q", "--width", std::to_string(width), "--shading-rate",
             "0.125", "--pixel-samples", "16"});
        refKind = "spangle at ShadingRate 0.125, PixelSamples 16 (no exact intersection for " + ref.unsupported + ")";
      }
    } else {
      // Too large to ray cast by brute force here: spangle's own highest
      // settings are the reference, and the report says so.
      run({args.spangle, "render", sc.path, "-o", refPath, "-q", "--width", std::to_string(width), "--shading-rate",
           "0.25", "--pixel-samples", "8"});
      refKind = "spangle's own highest settings (ShadingRate 0.25, PixelSamples 8): no analytic reference";
    }
    std::vector<Config> configs;
    auto add = [&](const std::string& sweep, const std::string& label, std::vector<std::string> flags, bool def,
                   int t = 2) { configs.push_back(Config{sweep, label, std::move(flags), def, t}); };
    if (sc.sweeps) {
      for (double s : srs) add("ShadingRate", fmt::format("{:g}", s), {"--shading-rate", fmt::format("{:g}", s)}, s == 1);
      for (int p : pss) add("PixelSamples", std::to_string(p), {"--pixel-samples", std::to_string(p)}, p == 4);
      for (auto& f : filters) add("filter", f, {"--filter", f}, f == "gaussian:2");
      for (int g : grids) add("gridsize", std::to_string(g), {"--gridsize", std::to_string(g)}, g == 256);
      for (int b : buckets) add("bucketsize", std::to_string(b), {"--bucket-size", std::to_string(b)}, b == 32);
      add("quality", "highest", {"--shading-rate", "0.25", "--pixel-samples", "8"}, false);
      add("hider", "zbuffer", {}, true);
      add("hider", "abuffer", {"--hider", "abuffer"}, false);
    } else {
      add("default", "default", {}, true);
      add("ShadingRate", "2", {"--shading-rate", "2"}, false);
    }
    for (int t : threads) add("threads", std::to_string(t), {}, t == 2, t);
    if (sc.name == "quadrics")
      for (int w : widths) {
        add("resolution-bucketed", std::to_string(w), {"--width", std::to_string(w)}, false);
        add("resolution-fullframe", std::to_string(w), {"--width", std::to_string(w), "--bucket-size", "16384"}, false);
      }
    for (const Config& c : configs) {
      std::string img = (out / "images" / fmt::format("{}_{}_{}.exr", sc.name, c.sweep, c.label)).string();
      std::replace(img.begin() + long(out.string().size()), img.end(), ':', '-');
      std::string stats = img.substr(0, img.size() - 4) + ".json";
      std::vector<std::string> argv = {args.spangle, "render", sc.path, "-o", img, "--stats", stats, "-q",
                                       "--threads", std::to_string(c.threads)};
      bool hasWidth = std::find(c.flags.begin(), c.flags.end(), "--width") != c.flags.end();
      if (!hasWidth) argv.insert(argv.end(), {"--width", std::to_string(width)});
      argv.insert(argv.end(), c.flags.begin(), c.flags.end());
      std::vector<double> walls;
      const Proc last = runRepeated(argv, runs, walls);
      json j;
      j["scene"] = sc.name;
      j["sweep"] = c.sweep;
      j["setting"] = c.label;
      j["default"] = c.isDefault;
      j["threads"] = c.threads;
      j["exit_code"] = last.code;
      j["wall_s"] = {{"median", median(walls)},
                     {"min", *std::min_element(walls.begin(), walls.end())},
                     {"max", *std::max_element(walls.begin(), walls.end())},
                     {"all", walls}};
      j["cpu_s"] = last.cpu;
      j["peak_rss_mb"] = last.rssMB;
      int w = width;
      uint64_t mps = 0, samples = 0, frags = 0;
      double renderWall = 0;
      try {
        std::ifstream in(stats);
        json st = json::parse(in);
        const json& f = st["frames"][0];
        mps = f["counters"]["micropolygons"];
        samples = f["counters"]["samples_tested"];
        frags = f["counters"]["fragments"];
        w = f["resolution"][0];
        renderWall = f["times"]["total_wall"];
      } catch (...) {
      }
      j["width"] = w;
      j["micropolygons"] = mps;
      j["samples_tested"] = samples;
      j["fragments"] = frags;
      j["render_wall_s"] = renderWall;
      j["micropolygons_per_s"] = renderWall > 0 ? double(mps) / renderWall : 0.0;
      Metrics m = w == width ? compare(img, refPath) : Metrics{};
      if (m.ok) j["error"] = {{"rmse", m.rmse}, {"max_abs", m.maxerr}, {"psnr", m.psnr}, {"fraction_over_0.01", m.over}};
      j["reference"] = m.ok ? refKind : "none";
      all.push_back(j);
      csv << fmt::format("{},{},{},{},{},{},{:.4f},{:.4f},{:.4f},{:.4f},{:.1f},{},{},{},{},{},{},{},\"{}\"\n", sc.name,
                         c.sweep, c.label, c.threads, w, runs, median(walls),
                         *std::min_element(walls.begin(), walls.end()), *std::max_element(walls.begin(), walls.end()),
                         last.cpu, last.rssMB, mps, samples, frags, m.ok ? fmt::format("{:.6f}", m.rmse) : "",
                         m.ok ? fmt::format("{:.5f}", m.maxerr) : "", m.ok ? fmt::format("{:.2f}", m.psnr) : "",
                         m.ok ? fmt::format("{:.5f}", m.over) : "", m.ok ? refKind : "none");
      fs::remove(img);
    }
    report["references"][sc.name] = refKind;
  }
  report["runs"] = all;
  std::string prodMd;
  report["production"] = production(args, out, quick, runs, prodMd);
  report["blur"] = blurSection(args, out, quick, runs, prodMd);
  report["abuffer"] = abufferSection(args, out, quick, runs, prodMd);
  report["particles"] = particlesSection(args, out, quick, runs, prodMd);
  report["scale"] = scaleSection(args, out, quick, runs, prodMd);
  report["parser"] = parserSection(out, quick, std::max(runs, 3), prodMd);
  // How the machine behaved while the suite ran: its load at the end, and
  // the renders that had well under the CPU time their threads ask for.
  const double loadEnd = loadAverage();
  const Busy& busy = busyRenders();
  report["machine"]["load_average_end"] = loadEnd;
  report["renders"] = {{"count", busy.renders}, {"busy", busy.busy}, {"busy_examples", busy.examples}};
  std::string busyNote;
  if (busy.busy > 0) {
    busyNote = fmt::format("**WARNING**: {} of {} renders had under 70% of the CPU time their threads ask for (a "
                           "loaded machine, or fewer CPUs than threads): their times are slower and noisier than "
                           "this machine's, and ratios with them are not comparable. For example: ",
                           busy.busy, busy.renders);
    for (size_t i = 0; i < busy.examples.size(); ++i) busyNote += (i ? "; " : "") + busy.examples[i];
    busyNote += ".\n\n";
    std::fprintf(stderr, "bench: warning: %d of %d renders were busy (CPU time well under wall time): see report.md\n",
                 busy.busy, busy.renders);
  }
  std::ofstream(out / "report.json") << report.dump(2) << "\n";

  // ----------------------------------------------------------- plots
  auto dat = [&](const std::string& name, const std::function<bool(const json&)>& pick,
                 const std::function<std::string(const json&)>& row) {
    std::ofstream f(out / "plots" / name);
    for (const json& r : all)
      if (pick(r)) f << row(r) << "\n";
  };
  bool gnuplot = run({"/bin/sh", "-c", "command -v gnuplot"}).code == 0;
  std::string plotScript;
  for (const SceneDef& sc : scenes) {
    if (!sc.sweeps) continue;
    // One series per knob, the default once (its own marker and key entry,
    // not a label in either series), the Pareto front as a line, labels
    // placed where they overlap nothing (placeLabels).
    std::vector<const json*> pts;
    for (const json& r : all)
      if (r["scene"] == sc.name && r.contains("error") &&
          (r["sweep"] == "ShadingRate" || r["sweep"] == "PixelSamples" || r["sweep"] == "quality"))
        pts.push_back(&r);
    auto tm = [](const json* r) { return (*r)["render_wall_s"].get<double>(); };
    auto er = [](const json* r) { return std::max((*r)["error"]["rmse"].get<double>(), 1e-7); };
    // The default settings are one point: each sweep renders them, and
    // both series pass through the first of those measurements.
    double defT = 0, defE = 0;
    {
      std::ofstream f(out / "plots" / fmt::format("pareto_{}_default.dat", sc.name));
      for (const json* r : pts)
        if ((*r)["default"].get<bool>()) {
          defT = tm(r), defE = er(r);
          f << fmt::format("{} {}\n", tm(r), er(r));
          break;
        }
    }
    std::vector<PlotLabel> labels;
    for (const char* knob : {"ShadingRate", "PixelSamples"}) {
      std::ofstream f(out / "plots" / fmt::format("pareto_{}_{}.dat", sc.name, knob));
      for (const json* r : pts)
        if ((*r)["sweep"] == knob) {
          if ((*r)["default"].get<bool>() && defT > 0) {
            f << fmt::format("{} {}\n", defT, defE);
            continue;
          }
          f << fmt::format("{} {}\n", tm(r), er(r));
          labels.push_back({tm(r), er(r),
                            fmt::format("{}={}", knob[0] == 'S' ? "SR" : "PS", (*r)["setting"].get<std::string>()),
                            knob[0] == 'S' ? "#1f77b4" : "#d62728"});
        }
    }
    {
      std::vector<const json*> front;
      for (const json* r : pts) {
        bool dominated = false;
        for (const json* q : pts)
          if (q != r && tm(q) <= tm(r) && er(q) <= er(r) && (tm(q) < tm(r) || er(q) < er(r))) dominated = true;
        if (!dominated) front.push_back(r);
      }
      std::sort(front.begin(), front.end(), [&](const json* a, const json* b) { return tm(a) < tm(b); });
      std::ofstream f(out / "plots" / fmt::format("pareto_{}_front.dat", sc.name));
      for (const json* r : front) f << fmt::format("{} {}\n", tm(r), er(r));
    }
    // Whole decades around every point, so that label placement knows where
    // each point lands.
    double t0 = 1e30, t1 = 0, e0 = 1e30, e1 = 0;
    for (const json* r : pts) t0 = std::min(t0, tm(r)), t1 = std::max(t1, tm(r)), e0 = std::min(e0, er(r)), e1 = std::max(e1, er(r));
    PlotFrame fr;
    fr.lx0 = std::floor(std::log10(t0)), fr.lx1 = std::max(fr.lx0 + 1, std::ceil(std::log10(t1)));
    fr.ly0 = std::floor(std::log10(e0)), fr.ly1 = std::max(fr.ly0 + 1, std::ceil(std::log10(e1)));
    std::vector<std::pair<double, double>> marks;
    for (const json* r : pts) marks.push_back({tm(r), er(r)});
    const std::string placed = placeLabels(fr, labels, marks, {defT, defE});
    plotScript += fmt::format(
        "set terminal pngcairo size 900,560\nset output '{0}/plots/pareto_{1}.png'\nset title 'speed against error: {1}'\n"
        "set xlabel 'render time (s, wall, without process start-up)'\nset ylabel 'RMSE against the reference'\n"
        "set logscale xy\nset grid\nset key top right box opaque\n"
        "set lmargin at screen {2}\nset rmargin at screen {3}\nset bmargin at screen {4}\nset tmargin at screen {5}\n"
        "set xrange [1e{6}:1e{7}]\nset yrange [1e{8}:1e{9}]\n{10}"
        "plot '{0}/plots/pareto_{1}_front.dat' using 1:2 with lines lw 2 lc rgb '#999999' title 'Pareto front', "
        "'{0}/plots/pareto_{1}_ShadingRate.dat' using 1:2 with linespoints pt 7 lc rgb '#1f77b4' title 'ShadingRate', "
        "'{0}/plots/pareto_{1}_PixelSamples.dat' using 1:2 with linespoints pt 5 lc rgb '#d62728' title 'PixelSamples', "
        "'{0}/plots/pareto_{1}_default.dat' using 1:2 with points pt 6 ps 3 lw 2 lc rgb 'black' title 'default (SR 1, PS 4)'\n"
        "unset label\nunset logscale xy\nunset xrange\nunset yrange\nset key default\n"
        "unset lmargin\nunset rmargin\nunset bmargin\nunset tmargin\n",
        out.string(), sc.name, fr.left, fr.right, fr.bottom, fr.top, fr.lx0, fr.lx1, fr.ly0, fr.ly1, placed);
  }
  dat("memory.dat", [](const json& r) { return r["sweep"] == "resolution-bucketed"; },
      [](const json& r) { return fmt::format("{} {}", r["width"].get<int>(), r["peak_rss_mb"].get<double>()); });
  dat("memory_full.dat", [](const json& r) { return r["sweep"] == "resolution-fullframe"; },
      [](const json& r) { return fmt::format("{} {}", r["width"].get<int>(), r["peak_rss_mb"].get<double>()); });
  // Speed-up against one thread, per scene (their times differ a
  // hundredfold: as times, the small scenes would lie flat on the axis).
  dat("threads.dat", [](const json& r) { return r["sweep"] == "threads"; },
      [&](const json& r) {
        double one = 0;
        for (const json& q : all)
          if (q["sweep"] == "threads" && q["scene"] == r["scene"] && q["threads"].get<int>() == 1)
            one = q["render_wall_s"].get<double>();
        const double t = r["render_wall_s"].get<double>();
        return fmt::format("{} {} {}", r["threads"].get<int>(), t > 0 ? one / t : 0.0, r["scene"].get<std::string>());
      });
  dat("mps.dat", [](const json& r) { return r["default"].get<bool>() && r["sweep"] == "threads"; },
      [](const json& r) {
        return fmt::format("{} {}", r["scene"].get<std::string>(), r["micropolygons_per_s"].get<double>() / 1e6);
      });
  plotScript += fmt::format(
      "set terminal pngcairo size 800,500\nset output '{0}/plots/memory.png'\nset title 'peak memory against image width'\n"
      "set xlabel 'image width (pixels)'\nset ylabel 'peak resident memory (MB, log scale)'\nset logscale x 2\n"
      "set logscale y 10\nset grid\nset key top left\n"
      "plot '{0}/plots/memory.dat' using 1:2 with linespoints lw 2 title 'bucketed (32x32)', "
      "'{0}/plots/memory_full.dat' using 1:2 with linespoints lw 2 title 'one full-frame bucket'\n"
      "unset logscale x\nunset logscale y\nset key default\n"
      "set output '{0}/plots/threads.png'\nset title 'speed-up against one thread (2 cores)'\nset xlabel 'threads'\n"
      "set ylabel 'speed-up'\nset xtics 1\nset yrange [0:*]\nset key top left\n"
      "plot x with lines dt 2 lc rgb '#999999' title 'ideal', "
      "for [s in 'quadrics polygons transparent large'] '{0}/plots/threads.dat' "
      "using 1:($3 eq s ? $2 : 1/0) with linespoints lw 2 title s\n"
      "unset xtics\nset xtics\nset key default\n"
      "set output '{0}/plots/mps.png'\nset title 'micropolygons per second (default settings, 2 threads)'\n"
      "set style data histograms\nset style fill solid\nset ylabel 'millions per second'\nunset xlabel\n"
      "set yrange [0:*]\nplot '{0}/plots/mps.dat' using 2:xtic(1) notitle\n",
      out.string());
  // gnuplot's `eq` inside using needs strcol; keep it simple and robust.
  std::string fixed = plotScript;
  for (size_t p = 0; (p = fixed.find("$3 eq s", p)) != std::string::npos;) fixed.replace(p, 7, "strcol(3) eq s");
  std::ofstream(out / "plots" / "plots.gp") << fixed;
  bool plotted = gnuplot && run({"/bin/sh", "-c", "gnuplot '" + (out / "plots" / "plots.gp").string() + "'"}).code == 0;

  // ---------------------------------------------------------- report.md
  std::ofstream md(out / "report.md");
  md << "# spangle benchmark report ("
     << (args.productionOnly ? "production scenes only" : quick ? "quick profile" : "full profile") << ")\n\n"
     << "spangle " << kVersion << ", " << SPANGLE_BUILD_TYPE << " build, " << machine() << ", " << cores
     << " cores; " << runs << " run(s) per setting (median, min-max). Every render is its own process: wall, CPU "
     << "and peak resident memory are its own.";
  if (!args.productionOnly)
    md << " Errors against the reference over RGBA: RMSE, max abs, PSNR, "
       << "fraction of pixels differing by more than 0.01. 'render s' is the frame's own wall time from its stats "
       << "(no process start-up), used for the ratios and plots. Sweeps at " << width << " pixels wide; the default "
       << "settings are ShadingRate 1, PixelSamples 4, gaussian 2, gridsize 256, bucket 32 (marked *).";
  md << fmt::format(" Renders ran on {} thread{} ({} CPU{} allowed of {}; load average {:.2f} at the start, {:.2f} at "
                    "the end).",
                    args.threads, args.threads == 1 ? "" : "s", allowed, allowed == 1 ? "" : "s", cores, loadStart,
                    loadEnd);
  md << "\n\n" << busyNote;
  for (const SceneDef& sc : scenes) {
    md << "## " << sc.name << "\n\nReference: " << report["references"][sc.name].get<std::string>() << "\n\n";
    if (plotted && sc.sweeps)
      md << "![speed against error](plots/pareto_" << sc.name << ".png)\n\nThe default settings are the point "
         << "labelled (default). Filter rows compare against the reference made with the scene's own filter "
         << "(gaussian 2): they show how far another filter moves the image, not an error of that filter.\n\n";
    md << "| sweep | setting | render s | process wall s (median, min-max) | CPU s | peak MB | micropolygons | samples | fragments | RMSE | max | PSNR | >0.01 |\n"
       << "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const json& r : all) {
      if (r["scene"] != sc.name || r["sweep"].get<std::string>().rfind("resolution", 0) == 0) continue;
      bool e = r.contains("error");
      md << fmt::format("| {} | {}{} | {:.3f} | {:.3f} ({:.3f}-{:.3f}) | {:.2f} | {:.0f} | {} | {} | {} | {} | {} | {} | {} |\n",
                        r["sweep"].get<std::string>(), r["setting"].get<std::string>(), r["default"].get<bool>() ? "*" : "",
                        r["render_wall_s"].get<double>(), r["wall_s"]["median"].get<double>(), r["wall_s"]["min"].get<double>(),
                        r["wall_s"]["max"].get<double>(), r["cpu_s"].get<double>(), r["peak_rss_mb"].get<double>(),
                        r["micropolygons"].get<uint64_t>(), r["samples_tested"].get<uint64_t>(),
                        r["fragments"].get<uint64_t>(), e ? fmt::format("{:.5f}", r["error"]["rmse"].get<double>()) : "-",
                        e ? fmt::format("{:.4f}", r["error"]["max_abs"].get<double>()) : "-",
                        e ? fmt::format("{:.1f}", r["error"]["psnr"].get<double>()) : "-",
                        e ? fmt::format("{:.4f}", r["error"]["fraction_over_0.01"].get<double>()) : "-");
    }
    // Ratios measured in the same run.
    auto wallOf = [&](const std::string& sweep, const std::string& setting) {
      for (const json& r : all)
        if (r["scene"] == sc.name && r["sweep"] == sweep && r["setting"] == setting) return r["render_wall_s"].get<double>();
      return 0.0;
    };
    double z = wallOf("hider", "zbuffer"), a = wallOf("hider", "abuffer");
    if (z > 0 && a > 0) md << fmt::format("\nA-buffer (every fragment in lists) / z-buffer fast path: {:.2f}x the render time.\n", a / z);
    for (const json& r : all)
      if (r["scene"] == sc.name && r["sweep"] == "quality" && r.contains("error") &&
          report["reference_noise_rmse"].contains(sc.name))
        md << fmt::format("\nspangle at its highest settings (ShadingRate 0.25, PixelSamples 8) against the "
                          "reference: RMSE {:.5f}; the reference's own noise is about {:.5f}.\n",
                          r["error"]["rmse"].get<double>(), report["reference_noise_rmse"][sc.name].get<double>());
    double t1 = wallOf("threads", "1"), t2 = wallOf("threads", std::to_string(args.threads));
    if (t1 > 0 && t2 > 0 && args.threads > 1) {
      md << fmt::format("Threads: 1 -> {} is a {:.2f}x speed-up", args.threads, t1 / t2);
      // A speed-up the machine did not allow is not the renderer's.
      if (allowed < args.threads)
        md << fmt::format(" (WARNING: this process may run on {} CPU{} only: taskset or a container's cpuset)",
                          allowed, allowed == 1 ? "" : "s");
      else if (t1 / t2 < 1.2)
        md << fmt::format(" (WARNING: little speed-up; the load average was {:.2f} at the start on {} CPUs: see "
                          "the busy renders above)", loadStart, allowed);
      md << ".\n";
    }
    md << "\n";
  }
  if (!args.productionOnly) {
    md << "## Memory against resolution (quadrics)\n\n";
    if (plotted) md << "![memory](plots/memory.png)\n\n";
    md << "| width | pixels | bucketed peak MB | full-frame peak MB |\n|---|---|---|---|\n";
    for (const json& r : all)
      if (r["sweep"] == "resolution-bucketed") {
        double full = 0;
        for (const json& q : all)
          if (q["sweep"] == "resolution-fullframe" && q["setting"] == r["setting"]) full = q["peak_rss_mb"];
        int w = r["width"];
        md << fmt::format("| {} | {} | {:.1f} | {:.1f} |\n", w, w * w * 9 / 16, r["peak_rss_mb"].get<double>(), full);
      }
    if (plotted) md << "\n![threads](plots/threads.png)\n\n![micropolygons per second](plots/mps.png)\n";
    else md << "\n(gnuplot not found: no plots; the data are in plots/*.dat)\n";
  }
  md << "\n" << prodMd;
  std::fprintf(stderr, "bench: wrote %s/report.{json,csv,md}%s\n", out.c_str(), plotted ? " and plots/*.png" : "");
  return 0;
}

namespace {

/// `spangle bench`, registered with the CLI when this library is linked in.
CliSubcommand benchSubcommand(CLI::App& app) {
  static SuiteArgs ba;
  auto* cmd = app.add_subcommand("bench", "Run the benchmark suite: speed against error, memory, threads");
  cmd->add_flag("--quick", ba.quick,
                "CI-sized profile (about half a minute on 2 cores; the full profile takes about 8 minutes)");
  cmd->add_option("--out", ba.out, "Output directory for report.json/csv/md and plots")->required();
  cmd->add_option("--runs", ba.runs, "Runs per setting (default 1 quick, 3 full)")->check(CLI::Range(1, 20));
  cmd->add_option("--scenes", ba.scenes, "Directory of the benchmark scenes");
  cmd->add_option("--baseline", ba.baseline,
                  "An older spangle binary (e.g. a build of commit 31992b6) timed beside this one on the production scenes");
  cmd->add_flag("--production-only", ba.productionOnly,
               "Only the production scenes (sphere grid, bunny) against --baseline: no quality sweeps");
  cmd->add_option("--shared", ba.shared, "The shared scenes directory (the sphere grid and the bunny model)");
  cmd->add_option("--threads", ba.threads,
                  "Threads of each render (default 2; the thread sweep also runs 1): the figures of a run are "
                  "comparable with another's at the same --threads")
      ->check(CLI::Range(1, 1024));
  return CliSubcommand{cmd, [] {
                         ba.spangle = fs::read_symlink("/proc/self/exe").string();
                         if (ba.scenes.empty()) {
                           fs::path installed =
                               fs::path(ba.spangle).parent_path().parent_path() / "share/spangle/benchmarks/scenes";
                           ba.scenes = fs::is_directory(SPANGLE_BENCH_SCENES) ? SPANGLE_BENCH_SCENES : installed.string();
                         }
                         return runSuite(ba);
                       }};
}

const bool registered = (registerCliSubcommand(&benchSubcommand), true);

}  // namespace

}  // namespace spangle::bench
