#include "render/cli.h"
#include "render/cli_internal.h"

#include "core/checkpoint.h"
#include "core/error.h"
#include "spangle_version.h"

#include <CLI/CLI.hpp>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>

namespace spangle {

using namespace cli_detail;

namespace {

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

/// `spangle render` and its options, into `ra`.
CLI::App* addRenderCommand(CLI::App& app, RenderArgs& ra) {
  auto* render = app.add_subcommand("render", "Render a RIB scene to images");
  render->add_option("scene", ra.scene, "RIB scene file (- or a pipe: read as a stream, each frame rendered as it ends)")->required();
  render->add_option("-o,--output", ra.output,
                     "Output image (replaces the first Display; '#' runs become the frame number)");
  render->add_option("--threads", ra.threads, "Worker threads (0: all cores)")->check(CLI::Range(0, 1024));
  render->add_option("--stats", ra.stats, "Write per-frame stats as JSON to this file");
  render->add_option("--preview", ra.preview, "Also write an sRGB PNG preview through the OCIO view");
  render->add_option("--crop", ra.crop, "Render only a crop window: xmin xmax ymin ymax (0..1)")
      ->expected(4)
      ->group("Debugging");
  render->add_flag("-q,--quiet", ra.quiet, "Only errors on stderr");
  render->add_flag("-v,--verbose", ra.verbose,
                   "Also say where each shader, texture and archive was found (once each)");
  render->add_flag("--view", ra.view,
                   "Watch the render in a browser: serves the running frame, buckets as they finish, as a web page "
                   "on 127.0.0.1 under a random token (the address is printed); after the last frame the page "
                   "stays until Ctrl-C");
  render->add_option("--view-port", ra.viewPort, "The port of --view's page (default: any free one)")
      ->check(CLI::Range(1, 65535));
  render->add_flag("--tiff-view", ra.tiffView,
                   "TIFF displays (\"tiff\", \"file\") write the OCIO display view in 8 bits, as the PNG preview, instead "
                   "of the rendered values quantized as PRMan's (Quantize); a display's \"string view\" says too");
  render->add_flag("--reproducible", ra.reproducible,
                   "Leave the date, host and render time out of OpenEXR headers, so the same scene gives the same "
                   "bytes on any machine (SOURCE_DATE_EPOCH: that date, without host or time)");
  render->add_flag("--strict", ra.strict,
                   "Every warning is an error: the first one (ignored requests, unknown or mistyped shader "
                   "parameters, a shader's own) stops the render with exit 2 and its place");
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
  return render;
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
  CLI::App* render = addRenderCommand(app, ra);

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
    // `spangle scene.rib`: a scene where the command goes. Say how to
    // render it rather than CLI11's "arguments were not expected".
    const CLI::App& top = app;
    const std::vector<const CLI::App*> commands = top.get_subcommands([](const CLI::App*) { return true; });
    const bool isCommand =
        argc >= 2 && std::any_of(commands.begin(), commands.end(),
                                 [&](const CLI::App* c) { return c->get_name() == std::string(argv[1]); });
    if (argc >= 2 && argv[1][0] != '-' && !isCommand) {
      std::string names;
      for (const CLI::App* c : commands) names += (names.empty() ? "" : ", ") + c->get_name();
      const std::string first = argv[1];
      std::error_code ec;
      const bool rib = first.size() > 4 && (first.compare(first.size() - 4, 4, ".rib") == 0 ||
                                            first.compare(first.size() - 4, 4, ".RIB") == 0);
      if (rib || std::filesystem::is_regular_file(first, ec)) {
        std::string rest;
        for (int i = 1; i < argc; ++i) rest += std::string(" ") + argv[i];
        std::fprintf(stderr, "spangle: \"%s\" is not a command; to render it: spangle render%s\n"
                             "(commands: %s; spangle --help)\n",
                     escapeForMessage(first).c_str(), escapeForMessage(rest).c_str(), names.c_str());
        return kExitSceneError;
      }
    }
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
