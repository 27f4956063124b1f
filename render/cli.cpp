#include "render/cli.h"

#include "core/checkpoint.h"
#include "core/error.h"
#include "core/filter.h"
#include "render/frame.h"
#include "render/frames.h"
#include "render/make_files.h"
#include "io/ri.h"
#include "shading/color.h"
#include "io/frame_output.h"
#include "io/image_output.h"
#include "io/rib_parser.h"
#include "rsl/compiler.h"
#include "rsl/shaders.h"
#include "shading/host.h"
#include "shading/registry.h"
#include "shading/shader.h"
#include "spangle_version.h"

#include <spangle/sdk.hpp>

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <atomic>
#include <cctype>
#include <charconv>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <sys/resource.h>
#include <unistd.h>

namespace spangle {

namespace {

namespace fs = std::filesystem;

struct RenderArgs {
  std::string scene, output, stats, preview;
  int threads = 0;
  bool quiet = false, progress = false;
  std::vector<float> crop;
  std::vector<std::string> pluginPath;
  std::vector<std::string> shaderPath;  ///< --shader-path: RSL sources and compiled shaders
  bool allowScenePluginPaths = false, allowRunProgram = false;
  std::string missingShaders = "error", missingTextures = "error";
  int64_t maxTextureMB = 2048;  ///< a texture read whole may take this much as float
  int64_t maxMemoryMB = 0;      ///< the process's memory limit (0: the default, 90% of the machine's)
  int maxProceduralDepth = 100;
  bool overwriteAny = false;  ///< outputs may replace files that are not images
  // Overrides for benchmark sweeps and debugging.
  float shadingRate = 0;
  int pixelSamples = 0, gridSize = 0, bucketSize = 0, width = 0;
  std::string filter, hider;
  int64_t seed = -1;  ///< >= 0: the sample pattern's seed
  // Sequences.
  std::string frames;       ///< --frames: which FrameBegin numbers (or files of a pattern)
  std::string chunk;        ///< --chunk K/N: this task's share (else SLURM_ARRAY_TASK_*)
  bool skipExisting = false, keepGoing = false, listMissing = false;
};

// Signals: every checkpoint (core/checkpoint.h) throws Interrupted: the
// parse stops, the frame at its next bucket, the sequence after it.
extern "C" void onStopSignal(int sig) { requestInterruptBySignal(sig); }

/// SIGINT and SIGTERM interrupt the render for as long as this lives.
struct StopSignals {
  struct sigaction oldInt {}, oldTerm {};
  StopSignals() {
    struct sigaction sa {};
    sa.sa_handler = onStopSignal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, &oldInt);
    sigaction(SIGTERM, &sa, &oldTerm);
  }
  ~StopSignals() {
    sigaction(SIGINT, &oldInt, nullptr);
    sigaction(SIGTERM, &oldTerm, nullptr);
  }
};

/// Thrown out of the builder's frame callback to end the parse early.
struct StopSequence {};

/// A scene name with a frame pattern (#### or %04d): one file per frame.
/// (The pattern is whatever frameFileName would number.)
bool isFilePattern(const std::string& scene) {
  const std::string name = fs::path(scene).filename().string();
  return frameFileName(name, 0, 1) != name;
}

/// This process's share of the frames: --chunk K/N (K from 1), else a Slurm
/// job array's task (SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN of
/// SLURM_ARRAY_TASK_COUNT), else all.
std::vector<int> myShare(const std::vector<int>& frames, const std::string& chunk, std::string* who) {
  int task = -1, count = 0;
  if (!chunk.empty()) {
    // Exactly K/N: two whole numbers and one slash ("1/3/4" is not 1/3).
    const size_t slash = chunk.find('/');
    auto whole = [](const std::string& t, int& v) {
      const auto r = std::from_chars(t.data(), t.data() + t.size(), v);
      return !t.empty() && r.ec == std::errc() && r.ptr == t.data() + t.size();
    };
    if (slash == std::string::npos || !whole(chunk.substr(0, slash), task) || !whole(chunk.substr(slash + 1), count))
      throw SceneError(FileLoc{}, "--chunk \"" + escapeForMessage(chunk) + "\": expected K/N, 1 <= K <= N");
    --task;
    if (count < 1 || task < 0 || task >= count)
      throw SceneError(FileLoc{}, "--chunk \"" + escapeForMessage(chunk) + "\": expected K/N, 1 <= K <= N");
    *who = fmt::format("chunk {}/{}", task + 1, count);
  } else if (const char* c = std::getenv("SLURM_ARRAY_TASK_COUNT"); c && *c) {
    const char* id = std::getenv("SLURM_ARRAY_TASK_ID");
    const char* mn = std::getenv("SLURM_ARRAY_TASK_MIN");
    count = std::atoi(c);
    task = (id ? std::atoi(id) : 0) - (mn ? std::atoi(mn) : 0);
    if (count < 1 || task < 0 || task >= count)
      throw SceneError(FileLoc{}, fmt::format("SLURM_ARRAY_TASK_ID {} is not within the array of {} tasks", id ? id : "?", count));
    *who = fmt::format("Slurm array task {} of {}", task, count);
  } else {
    return frames;
  }
  return chunkOf(frames, task, count);
}

FilterSpec filterOption(const std::string& arg);

/// Applies the command line's overrides to a parsed frame.
void applyOverrides(const RenderArgs& a, Options& o) {
  if (a.gridSize > 0) o.limits.gridSize = a.gridSize;
  if (a.bucketSize > 0) o.limits.bucketSize = a.bucketSize;
  if (a.hider == "abuffer") o.limits.forceFragmentLists = true;
  if (a.seed >= 0) o.seed = uint32_t(a.seed);
  // A shadow pass keeps its own resolution, samples and filter: its map is
  // looked up by later frames, whatever size the image is rendered at.
  if (o.depthPass()) return;
  if (a.pixelSamples > 0) o.pixelSamplesX = o.pixelSamplesY = a.pixelSamples;
  if (a.width > 0) {
    o.yres = std::max(1, int(std::lround(double(o.yres) * a.width / o.xres)));
    o.xres = a.width;
  }
  if (!a.filter.empty()) o.filter = filterOption(a.filter);
}

/// --filter NAME[:WIDTH]: a known filter, a width in (0, 16] (PixelFilter's
/// own bounds).
FilterSpec filterOption(const std::string& arg) {
  const auto colon = arg.find(':');
  const std::string name = arg.substr(0, colon);
  const auto t = filterFromName(name);
  if (!t) throw SceneError(FileLoc{}, "--filter: unknown filter \"" + escapeForMessage(name) + "\"");
  float w = 2.f;
  if (colon != std::string::npos) {
    const std::string ws = arg.substr(colon + 1);
    const auto r = std::from_chars(ws.data(), ws.data() + ws.size(), w);
    if (ws.empty() || r.ec != std::errc() || r.ptr != ws.data() + ws.size() || !(w > 0.f && w <= 16.f))
      throw SceneError(FileLoc{}, "--filter " + escapeForMessage(arg) + ": the width must be a number in (0, 16]");
  }
  return FilterSpec{*t, w, w};
}

/// --shader-path (colon lists allowed), then $SPANGLE_SHADER_PATH.
std::vector<std::string> shaderSearchPath(const std::vector<std::string>& cli) {
  std::vector<std::string> out;
  for (const std::string& c : cli) {
    std::stringstream ss(c);
    for (std::string d; std::getline(ss, d, ':');)
      if (!d.empty()) out.push_back(d);
  }
  for (const std::string& d : rsl::environmentShaderPath()) out.push_back(d);
  return out;
}

RiPolicy policyOf(const RenderArgs& a) {
  RiPolicy p;
  p.missingShadersAreErrors = a.missingShaders != "warn";
  p.allowScenePluginPaths = a.allowScenePluginPaths;
  p.forceShadingRate = a.shadingRate > 0 ? std::max(a.shadingRate, 1.f / 64.f) : 0.f;  // ShadingRate's own floor
  p.allowRunProgram = a.allowRunProgram;
  p.maxProceduralDepth = a.maxProceduralDepth;
  p.overwriteAny = a.overwriteAny;
  p.shaderPath = shaderSearchPath(a.shaderPath);
  return p;
}

std::string formatSeconds(double s) {
  if (s < 60) return fmt::format("{:.1f}s", s);
  int m = int(s / 60);
  return fmt::format("{}m{:02d}s", m, int(s - 60 * m));
}

/// Progress on a terminal: a bar for the sequence and the current frame,
/// with the frame's and the sequence's remaining time.
struct Progress {
  bool enabled = false;
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point seqStart = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point last{};
  int frame = 0, index = 0, count = 1;  // the frame, its place in the sequence, the sequence's length
  void operator()(int done, int total) {
    if (!enabled) return;
    auto now = std::chrono::steady_clock::now();
    if (done != total && now - last < std::chrono::milliseconds(100)) return;
    last = now;
    const double el = std::chrono::duration<double>(now - start).count();
    const double f = total ? double(done) / total : 1.0;
    const double eta = done > 0 ? el * (1 - f) / f : 0.0;
    // The sequence: frames before this one, and this one's fraction.
    const double seqEl = std::chrono::duration<double>(now - seqStart).count();
    const double seqF = (double(index) + f) / std::max(1, count);
    const double seqEta = seqF > 0 ? seqEl * (1 - seqF) / seqF : 0.0;
    char bar[21];
    for (int i = 0; i < 20; ++i) bar[i] = i < int(f * 20) ? '#' : '.';
    bar[20] = 0;
    if (count > 1)
      std::fprintf(stderr, "\rsequence %d/%d (ETA %s)  frame %d [%s] %5.1f%%  ETA %s   ", index + 1, count,
                   formatSeconds(seqEta).c_str(), frame, bar, 100.0 * f, formatSeconds(eta).c_str());
    else
      std::fprintf(stderr, "\rframe %d [%s] %5.1f%%  [%d/%d buckets]  elapsed %s  ETA %s   ", frame, bar, 100.0 * f,
                   done, total, formatSeconds(el).c_str(), formatSeconds(eta).c_str());
    if (done == total) std::fprintf(stderr, "\n");
    std::fflush(stderr);
  }
};

/// Peak resident memory of this process so far, MB.
double peakRssMB() {
  struct rusage ru {};
  getrusage(RUSAGE_SELF, &ru);
  return double(ru.ru_maxrss) / 1024.0;
}

/// A file's one frame as the check built it, to render without parsing the
/// file again: with the warnings its parse gave, to issue then.
struct KeptFrame {
  std::unique_ptr<Scene> scene;
  Diagnostics warnings;
};

/// Parses the whole file once without rendering, so a malformed file fails
/// before any image is written; returns the frame numbers. With `keep`, a
/// file of exactly one frame (that makes no shadow map) keeps its Scene
/// there, built with `registry`.
std::vector<int> validate(const RenderArgs& a, const std::string& file, const PluginRegistry& registry,
                          std::map<std::string, int>* nameFrames = nullptr, KeptFrame* keep = nullptr) {
  Diagnostics own;
  Diagnostics& quiet = keep ? keep->warnings : own;  // kept: the warnings are issued when it renders
  quiet.setLevel(Diagnostics::Level::Quiet);
  if (keep) quiet.record(100000);
  std::vector<int> frames;
  RiPolicy policy = policyOf(a);
  RiBuilder ri(quiet, registry, [&](Scene& s) {
    frames.push_back(s.options.frame);
    if (nameFrames) {
      std::set<std::string> names;
      for (const Display& d : s.options.displays) names.insert(d.name);
      for (const std::string& n : names) ++(*nameFrames)[n];
      // -o and --preview name the image of every frame but the shadow passes.
      for (const std::string& n : {a.output, a.preview})
        if (!n.empty() && !names.count(n) && !s.options.depthPass()) ++(*nameFrames)[n];
    }
    if (keep) {
      if (frames.size() == 1) keep->scene = std::make_unique<Scene>(std::move(s));
      else keep->scene.reset();  // several frames: each is parsed again when its turn comes
    }
  }, policy);  // no file callback: checking the file writes nothing
  RibParser(ri).parseFile(file);
  if (keep && keep->scene && (ri.filesNotMade() > 0 || !quiet.recordComplete())) keep->scene.reset();
  return frames;
}

int doRender(const RenderArgs& a) {
  StopSignals signals;  // from the start: the check of the whole file may be long too
  if (a.maxMemoryMB > 0) setMemoryLimit(size_t(a.maxMemoryMB) << 20);
  Diagnostics diag;
  if (a.quiet) diag.setLevel(Diagnostics::Level::Error);
  auto cm = ColorManager::fromEnvironment();
  // The frames: FrameBegin numbers of the file (all of it checked first, so
  // a malformed file writes nothing), or the files of a pattern.
  const bool pattern = isFilePattern(a.scene);
  std::vector<int> all;
  PluginRegistry registry(PluginRegistry::defaultSearchPath(a.pluginPath));
  KeptFrame kept;                          // a one-frame file's frame, built by the check
  std::map<std::string, int> nameFrames;  // frames displaying to each name
  std::vector<std::string> files;  // per frame for a pattern; one file otherwise
  if (pattern) {
    if (a.frames.empty())
      throw SceneError(FileLoc{a.scene, 0, 0}, "a scene name with a frame pattern needs --frames");
    for (int f : parseFrameList(a.frames)) {
      const std::string file = frameFileName(a.scene, f, 2);
      if (!fs::exists(file)) throw SceneError(FileLoc{file, 0, 0}, fmt::format("frame {}: no such scene file", f));
      if (validate(a, file, registry).empty())
        throw SceneError(FileLoc{file, 0, 0}, fmt::format("frame {}: no frame to render: the file has no WorldBegin "
                                                          "... WorldEnd", f));
      all.push_back(f);
      files.push_back(file);
    }
  } else {
    all = validate(a, a.scene, registry, &nameFrames, &kept);
    // Nothing to render is not a success: an empty file, one cut before
    // its world, or an archive that scenes read.
    if (all.empty())
      throw SceneError(FileLoc{a.scene, 0, 0},
                       "no frame to render: the file has no WorldBegin ... WorldEnd (is it empty, cut short, or an "
                       "archive that a scene reads with ReadArchive?)");
  }
  std::vector<int> selected = a.frames.empty() || pattern ? all : selectFrames(all, parseFrameList(a.frames));
  std::string share;
  selected = myShare(selected, a.chunk, &share);
  if (!share.empty() && !a.quiet)
    std::fprintf(stderr, "%s: %zu frame%s\n", share.c_str(), selected.size(), selected.size() == 1 ? "" : "s");
  const int frames = pattern ? 1 : int(all.size());
  ShadingHost::Settings hs;
  hs.missingTextureIsError = a.missingTextures != "warn";
  hs.maxWholeTextureBytes = size_t(a.maxTextureMB) << 20;
  hs.textureDirs.push_back(fs::path(a.scene).parent_path().string());
  ShadingHost host(cm, diag, hs);
  OutputSettings os;
  os.outputOverride = a.output;
  os.preview = a.preview;
  os.sceneFile = a.scene;
  os.frameCount = frames;
  os.nameFrames = nameFrames;
  os.overwriteAny = a.overwriteAny;
  nlohmann::json statsFrames = nlohmann::json::array();
  Progress progress;
  progress.enabled = a.progress || (!a.quiet && isatty(STDERR_FILENO));
  RenderSettings rs;
  rs.threads = a.threads;
  rs.host = &host;
  rs.progress = [&](int d, int t) { progress(d, t); };

  // One frame: rendered and streamed to its files.
  bool imageRendered = false;  // some frame was not a depth pass (-o and --preview are an image's)
  auto renderOne = [&](Scene& scene) {
    imageRendered |= !scene.options.depthPass();
    if (a.crop.size() == 4 && !scene.options.depthPass())
      for (int i = 0; i < 4; ++i) scene.options.crop[i] = std::clamp(a.crop[size_t(i)], 0.f, 1.f);
    if (scene.options.croppedEmpty())
      throw SceneError(scene.options.cropLoc, "the crop window (" + fmt::format("{} {} {} {}", scene.options.crop[0],
                                                  scene.options.crop[1], scene.options.crop[2], scene.options.crop[3]) +
                                                  ") holds no pixel of the " + std::to_string(scene.options.xres) + "x" +
                                                  std::to_string(scene.options.yres) + " image");
    applyOverrides(a, scene.options);
    progress.frame = scene.options.frame;
    progress.start = std::chrono::steady_clock::now();
    host.beginFrame();
    // The image streams to its files as buckets finish.
    FrameWriter writer(scene, os, registry, host, diag);
    RenderSettings frs = rs;
    frs.onBucket = [&](const FrameBuffer& tile) { writer.write(tile); };
    FrameResult r = renderFrame(scene, frs, diag);
    auto files = writer.finish();
    if (!a.quiet) {
      for (auto& f : files) std::fprintf(stderr, "wrote %s (%.2fs)\n", f.c_str(), r.seconds_total);
      if (!progress.enabled)
        std::fprintf(stderr, "frame %d: %.2fs, %llu micropolygons, peak %.0f MB\n", scene.options.frame,
                     r.seconds_total, (unsigned long long)r.stats.micropolygons, peakRssMB());
    }
    statsFrames.push_back(frameStatsJson(scene, r));
    if (scene.options.statsEndOfFrame > 0) {
      // Option "statistics" "endofframe": the frame's figures on stderr.
      const Stats& st = r.stats;
      std::fprintf(stderr,
                   "statistics, frame %d: %.2fs; %llu surfaces, %llu grids (%llu micropolygons, %llu points "
                   "shaded), %llu samples tested, %llu hit, %llu fragments; peak grid memory %.1f MB\n",
                   scene.options.frame, r.seconds_total, (unsigned long long)st.primitives,
                   (unsigned long long)st.grids, (unsigned long long)st.micropolygons,
                   (unsigned long long)st.shaded_points, (unsigned long long)st.samples_tested,
                   (unsigned long long)st.samples_hit, (unsigned long long)st.fragments,
                   double(st.peak_grid_bytes) / (1 << 20));
      if (scene.options.statsEndOfFrame > 1)
        std::fprintf(stderr, "  times (CPU s): dice %.2f, shade %.2f, hide %.2f, filter %.2f\n", st.t_dice,
                     st.t_shade, st.t_hide, st.t_filter);
    }
  };
  std::vector<int> done, skipped, failed, missing;
  std::string firstFailure;
  auto wanted = [&](int f) { return std::find(selected.begin(), selected.end(), f) != selected.end(); };
  int patternFrame = 0;
  auto onFrame = [&](Scene& scene) {
    if (interruptRequested()) throw StopSequence{};
    if (pattern) scene.options.frame = patternFrame;  // the file's number
    const int fnum = scene.options.frame;
    if (!wanted(fnum)) return;
    if (a.listMissing) {
      const auto planned = plannedImageFiles(scene, os, registry);
      if (planned.empty() || !std::all_of(planned.begin(), planned.end(), imageFileComplete)) missing.push_back(fnum);
      return;
    }
    if (a.skipExisting) {
      const auto planned = plannedImageFiles(scene, os, registry);
      if (!planned.empty() && std::all_of(planned.begin(), planned.end(), imageFileComplete)) {
        skipped.push_back(fnum);
        if (!a.quiet) std::fprintf(stderr, "frame %d: skipped (its images exist and are complete)\n", fnum);
        return;
      }
    }
    try {
      progress.count = int(selected.size());
      renderOne(scene);
      ++progress.index;
      done.push_back(fnum);
    } catch (const RenderError& e) {
      if (interruptRequested()) throw StopSequence{};
      failed.push_back(fnum);
      if (firstFailure.empty()) firstFailure = e.what();
      std::fprintf(stderr, "frame %d failed: %s\n", fnum, e.what());
      if (!a.keepGoing) throw StopSequence{};
    }
  };
  // MakeShadow between frames, in their order (not when only listing).
  RiBuilder::FileCallback onFile;
  if (!a.listMissing) onFile = makeFile;
  // Signals stop the frame at its next bucket (its temporary files go) and
  // the sequence after it.
  try {
    if (pattern) {
      for (size_t i = 0; i < files.size() && !interruptRequested(); ++i) {
        if (!wanted(all[i])) continue;
        patternFrame = all[i];
        RiBuilder one(diag, registry, onFrame, policyOf(a), onFile);
        RibParser(one).parseFile(files[i]);
      }
    } else if (kept.scene) {
      // One frame, built by the check: rendered as it is, its parse's
      // warnings issued now, the file not parsed again.
      kept.warnings.replay(diag);
      onFrame(*kept.scene);
    } else {
      RiBuilder ri(diag, registry, onFrame, policyOf(a), onFile);
      RibParser(ri).parseFile(a.scene);
    }
  } catch (const StopSequence&) {
  } catch (const Interrupted&) {  // while a later frame was being read
  }
  if (!imageRendered && !done.empty())
    for (const std::string* n : {&a.output, &a.preview})
      if (!n->empty())
        diag.warn(n == &a.output ? "unused -o" : "unused --preview",
                  fmt::format("{} {}: every frame rendered was a depth pass (zfile or shadow displays keep their "
                              "own names), so nothing was written to {}",
                              n == &a.output ? "-o" : "--preview", *n, *n));
  if (!a.stats.empty()) {
    nlohmann::json j;
    j["spangle"] = kVersion;
    j["scene"] = a.scene;
    j["threads"] = a.threads;
    // Which build of the shaders ran (the SDK's wide<F>: the same bits either way).
    j["shading_isa"] = sdk::wideShading() ? "avx2" : "baseline";
    j["frames"] = statsFrames;
    j["sequence"] = {{"selected", selected},
                     {"rendered", done},
                     {"skipped", skipped},
                     {"failed", failed},
                     {"interrupted", interruptRequested()},
                     {"seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - progress.seqStart).count()},
                     {"peak_rss_mb", peakRssMB()}};
    j["warnings"] = diag.counts();
    const rsl::CompileStats cs = rsl::compileStats();
    j["rsl"] = {{"compiled", cs.compiled}, {"from_cache", cs.cached}, {"compile_seconds", cs.seconds}};
    writeTextFile(a.stats, j.dump(2) + "\n");
  }
  diag.printSummary();
  auto list = [](const std::vector<int>& v) {
    std::string out;
    for (size_t i = 0; i < v.size(); ++i) out += (i ? "," : "") + std::to_string(v[i]);
    return out;
  };
  if (a.listMissing) {
    std::printf("%s\n", list(missing).c_str());
    return kExitOk;
  }
  if (interruptRequested()) {
    std::fprintf(stderr, "interrupted (signal %d): %zu frame%s finished%s%s; nothing partial was left\n",
                 interruptSignal(), done.size(), done.size() == 1 ? "" : "s", done.empty() ? "" : ": ",
                 list(done).c_str());
    return 128 + (interruptSignal() ? interruptSignal() : SIGINT);
  }
  if (!failed.empty()) {
    std::fprintf(stderr, "%zu frame%s failed: %s (first: %s)\n", failed.size(), failed.size() == 1 ? "" : "s",
                 list(failed).c_str(), firstFailure.c_str());
    return kExitRenderFailure;
  }
  return kExitOk;
}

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
    std::printf(" (%zu surfaces)\n  shaders:", f["surfaces"].get<size_t>());
    for (auto& sh : f["shaders"]) std::printf(" %s;", sh.get<std::string>().c_str());
    std::printf("\n");
  }
  return kExitOk;
}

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
    for (auto& d : registry.directories()) std::printf(" %s", d.c_str());
    std::printf("\n\n");
    for (const PluginDesc* d : all) {
      std::printf("%-13s %-16s %s  [%s]\n", kindName(d->kind), d->name.c_str(), d->description.c_str(),
                  d->source.c_str());
      for (auto& p : d->params)
        std::printf("    %-18s %-22s %s\n", p.name.c_str(), typeStr(p).c_str(), defaultStr(p).c_str());
    }
    for (auto& pr : problems) std::fprintf(stderr, "warning: %s\n", pr.c_str());
  }
  return kExitOk;
}

struct ShaderArgs {
  std::vector<std::string> files, includes, defines;
  std::string outDir = ".";
  bool info = false;
};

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

std::vector<CliSubcommandFactory>& subcommandFactories() {
  static std::vector<CliSubcommandFactory> f;
  return f;
}

}  // namespace

void registerCliSubcommand(CliSubcommandFactory f) { subcommandFactories().push_back(f); }

namespace {
/// What a command printed on stdout must have reached it (a closed pipe, a
/// full disk): else exit 1 with the reason.
int checkedStdout(int code) {
  if (std::fflush(stdout) != 0 || std::ferror(stdout)) {
    std::fprintf(stderr, "error: cannot write to standard output: %s\n", std::strerror(errno));
    return code == kExitOk ? kExitRenderFailure : code;
  }
  return code;
}
}  // namespace

int runCli(int argc, char** argv) {
  // A write to a closed pipe is an error to report, not a signal that kills
  // the process silently (a RunProgram helper that does not read, a reader
  // of `spangle info` that stops early).
  std::signal(SIGPIPE, SIG_IGN);
  std::signal(SIGXFSZ, SIG_IGN);  // a file past the size limit: a write error to report, like a full disk
  CLI::App app{"spangle: a REYES renderer for RIB scenes", "spangle"};
  app.set_version_flag("--version", std::string("spangle ") + kVersion);
  app.require_subcommand(1);

  RenderArgs ra;
  auto* render = app.add_subcommand("render", "Render a RIB scene to images");
  render->add_option("scene", ra.scene, "RIB scene file")->required();
  render->add_option("-o,--output", ra.output,
                     "Output image (replaces the first Display; '#' runs become the frame number)");
  render->add_option("--threads", ra.threads, "Worker threads (0: all cores)")->check(CLI::Range(0, 1024));
  render->add_option("--stats", ra.stats, "Write per-frame stats as JSON to this file");
  render->add_option("--preview", ra.preview, "Also write an sRGB PNG preview through the OCIO view");
  render->add_option("--crop", ra.crop, "Render only a crop window: xmin xmax ymin ymax (0..1)")
      ->expected(4)
      ->group("Debugging");
  render->add_flag("-q,--quiet", ra.quiet, "Only errors on stderr");
  render->add_option("--plugin-path", ra.pluginPath,
                     "Directories searched for shader and display plugins first (before $SPANGLE_PLUGIN_PATH "
                     "and the install directory); may repeat, or use ':'")
      ->group("Plugins");
  render->add_option("--shader-path", ra.shaderPath,
                     "Directories searched for RSL shader sources (NAME.sl, compiled on demand and cached) and "
                     "compiled shaders (NAME.spsl), after the scene's own folder; may repeat, or use ':'")
      ->group("Plugins");
  render->add_flag("--allow-scene-plugin-paths", ra.allowScenePluginPaths,
                   "Let Option \"searchpath\" \"shader\" in the scene add plugin directories (loads code named "
                   "by the scene file)")
      ->group("Plugins");
  render->add_flag("--allow-run-program", ra.allowRunProgram,
                   "Let Procedural \"RunProgram\" in the scene run the program it names")
      ->group("Plugins");
  render->add_option("--missing-shaders", ra.missingShaders, "A shader the scene names is not found: error or warn")
      ->check(CLI::IsMember({"error", "warn"}))
      ->group("Plugins");
  render->add_option("--missing-textures", ra.missingTextures,
                     "A texture is not found: error, or warn and use magenta")
      ->check(CLI::IsMember({"error", "warn"}))
      ->group("Plugins");
  render->add_option("--max-texture-mb", ra.maxTextureMB,
                     "A texture read whole (untiled, not mip-mapped, or converted to the working space) may take "
                     "at most this many MB as float pixels (default 2048); tiled, mip-mapped textures have no limit")
      ->check(CLI::Range(int64_t(1), int64_t(1) << 24))
      ->group("Plugins");
  const char* lim = "Limits (a runaway or hostile scene ends with the reason)";
  render->add_option("--max-memory-mb", ra.maxMemoryMB,
                     "Stop with an error when the process needs more memory than this (default: 90% of the "
                     "machine's, or of its container's limit)")
      ->check(CLI::Range(int64_t(16), int64_t(1) << 40))
      ->group(lim);
  render->add_option("--max-procedural-depth", ra.maxProceduralDepth,
                     "Delayed archives read from delayed archives at most this deep (default 100)")
      ->check(CLI::Range(1, 100000))
      ->group(lim);
  render->add_flag("--overwrite-any", ra.overwriteAny,
                   "Let the scene's displays and MakeShadow replace files that are not images (by default only "
                   "OpenEXR, PNG, TIFF and XPM files are replaced)")
      ->group(lim);
  render->add_flag("--progress", ra.progress, "Print progress even when stderr is not a terminal");
  const char* sq = "Sequences";
  render->add_option("--frames", ra.frames,
                     "Frames to render, by FrameBegin number (or of a shot.####.rib / shot.%04d.rib pattern): "
                     "1-240, 1-240x10, 1,5,9")
      ->group(sq);
  render->add_flag("--skip-existing", ra.skipExisting,
                   "Skip frames whose images all exist and are complete and readable")
      ->group(sq);
  render->add_flag("--keep-going", ra.keepGoing,
                   "Render the other frames when one fails (the exit code still says it failed)")
      ->group(sq);
  render->add_flag("--list-missing", ra.listMissing,
                   "Render nothing: print the selected frames whose images are not all there and complete")
      ->group(sq);
  render->add_option("--chunk", ra.chunk,
                     "Render only share K of N of the frames (K/N, from 1; default: SLURM_ARRAY_TASK_ID of "
                     "SLURM_ARRAY_TASK_COUNT when set)")
      ->group(sq);
  const char* ov = "Overrides (benchmarks, debugging)";
  render->add_option("--shading-rate", ra.shadingRate, "Force every primitive's ShadingRate")->group(ov);
  render->add_option("--seed", ra.seed,
                     "Seed of the sample pattern (positions, times, lens): another noise, the same for every thread "
                     "count (default: the scene's Hider \"hidden\" \"seed\", else 0)")
      ->check(CLI::Range(int64_t(0), int64_t(4294967295)))
      ->group(ov);
  render->add_option("--pixel-samples", ra.pixelSamples, "PixelSamples N N")->check(CLI::Range(1, 32))->group(ov);
  render->add_option("--filter", ra.filter, "Pixel filter NAME[:WIDTH]")->group(ov);
  render->add_option("--gridsize", ra.gridSize, "Micropolygons per grid")->check(CLI::Range(1, 65536))->group(ov);
  render->add_option("--bucket-size", ra.bucketSize, "Bucket side in pixels")->check(CLI::Range(1, 16384))->group(ov);
  render->add_option("--width", ra.width, "Image width (height keeps the aspect)")->check(CLI::Range(1, 16384))->group(ov);
  render->add_option("--hider", ra.hider, "zbuffer (opaque fast path, default) or abuffer (every fragment in lists)")
      ->check(CLI::IsMember({"zbuffer", "abuffer"}))
      ->group(ov);

  std::string infoScene;
  bool infoJson = false;
  auto* info = app.add_subcommand("info", "Summarize a RIB scene: frames, options, primitives, shaders");
  info->add_option("scene", infoScene, "RIB scene file")->required();
  info->add_flag("--json", infoJson, "Print JSON");
  std::vector<std::string> infoPlugins, infoShaders;
  info->add_option("--plugin-path", infoPlugins, "Plugin directories searched first");
  info->add_option("--shader-path", infoShaders, "Directories of RSL shaders (NAME.sl, NAME.spsl)");

  std::vector<std::string> listPath;
  bool listJson = false;
  auto* plugins = app.add_subcommand("plugins", "List every shader and display driver found, with parameters");
  plugins->add_option("--plugin-path", listPath, "Plugin directories searched first");
  plugins->add_flag("--json", listJson, "Print JSON");

  ShaderArgs sh;
  auto* shader = app.add_subcommand("shader", "Compile RenderMan Shading Language (.sl) into compiled shaders (.spsl)");
  shader->add_option("files", sh.files, "RSL source files (.sl), or compiled shaders (.spsl) with --info")
      ->required();
  shader->add_option("-I", sh.includes, "Folder searched by #include (after the source's own); may repeat");
  shader->add_option("-D", sh.defines, "Define a preprocessor name: NAME or NAME=VALUE; may repeat");
  shader->add_option("-o,--output", sh.outDir, "Folder for the compiled NAME.spsl files (default: the current one)");
  shader->add_flag("--info", sh.info, "Print each shader's kind, name and parameters (as sloinfo does); write nothing");

  std::vector<CliSubcommand> extra;
  for (CliSubcommandFactory f : subcommandFactories()) extra.push_back(f(app));

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    int code = app.exit(e);
    return code == 0 ? kExitOk : kExitSceneError;
  }
  try {
    if (*render) return checkedStdout(doRender(ra));
    if (*info) return checkedStdout(doInfo(infoScene, infoJson, infoPlugins, infoShaders));
    if (*shader) return checkedStdout(doShader(sh));
    if (*plugins) return checkedStdout(doPlugins(listPath, listJson));
    for (auto& sub : extra)
      if (sub.command && *sub.command) return checkedStdout(sub.run());
  } catch (const SceneError& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return kExitSceneError;
  } catch (const Interrupted&) {
    std::fprintf(stderr, "interrupted (signal %d) before any frame was rendered; nothing was written\n",
                 interruptSignal());
    return 128 + (interruptSignal() ? interruptSignal() : SIGINT);
  } catch (const RenderError& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return kExitRenderFailure;
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "error: out of memory\n");
    return kExitRenderFailure;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return kExitRenderFailure;
  }
  return kExitOk;
}

}  // namespace spangle
