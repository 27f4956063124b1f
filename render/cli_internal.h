#pragma once
// What the command line's files share: the arguments of `spangle render`
// and `spangle shader`, and the commands (cli_render.cpp: render;
// cli_inspect.cpp: info, plugins, shader; cli.cpp: the options).

#include <cstdint>
#include <string>
#include <vector>

namespace spangle::cli_detail {

/// `spangle render`.
struct RenderArgs {
  std::string scene, output, stats, preview;
  int threads = 0;
  bool quiet = false, progress = false;
  bool verbose = false;  ///< -v: where textures, shaders and archives came from
  bool strict = false;   ///< --strict: every warning is an error (exit 2)
  bool tiffView = false;      ///< --tiff-view: TIFF displays through the display view
  bool reproducible = false;
  bool view = false;          ///< --view: serve the running frame as a local web page
  int viewPort = 0;           ///< --view-port (0: any free one)  ///< --reproducible: no date, host or render time in headers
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

/// `spangle shader`.
struct ShaderArgs {
  std::vector<std::string> files, includes, defines;
  std::string outDir = ".";
  bool info = false;
};

/// Renders the frames `a` selects; returns the exit code.
int doRender(const RenderArgs& a);
/// Summarizes a scene (frames, options, primitives, shaders).
int doInfo(const std::string& path, bool json, const std::vector<std::string>& pluginPath,
           const std::vector<std::string>& shaderPath);
/// Lists the plugins found, with their parameters.
int doPlugins(const std::vector<std::string>& pluginPath, bool json);
/// Compiles (or describes) RSL shaders.
int doShader(const ShaderArgs& a);
/// --shader-path (colon lists allowed), then $SPANGLE_SHADER_PATH.
std::vector<std::string> shaderSearchPath(const std::vector<std::string>& cli);

}  // namespace spangle::cli_detail
