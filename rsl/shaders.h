#pragma once
/// \file
/// Shaders from RSL source, as the rest of spangle sees them: a scene names
/// a shader that no plugin has, and NAME.sl on the shader search path is
/// compiled (once per process, and cached on disk by content, so the next
/// run does not compile it again), or a compiled NAME.spsl is read; each
/// shader becomes a plugin descriptor whose entry point runs its program on
/// the grid machine. Descriptors live for the process, like loaded plugins.

#include "rsl/program.h"
#include "rsl/source.h"
#include "shading/shader.h"

#include <string>
#include <vector>

namespace spangle::rsl {

struct ShaderSearch {
  /// Searched in order for NAME.sl and NAME.spsl: the scene's folder, the
  /// command line's --shader-path, $SPANGLE_SHADER_PATH, the scene's
  /// Option "searchpath" "shader".
  std::vector<std::string> dirs;
  /// Which of `dirs` may hold compiled shaders (NAME.spsl): the user's
  /// folders, not the scene's (a program file is checked as it is read,
  /// but only the user's own are taken). Missing entries: not allowed.
  std::vector<bool> compiledAllowed;
  PreprocessOptions pp;
  /// Where compiled shaders are kept between runs ("" = the default:
  /// $SPANGLE_SHADER_CACHE, else $XDG_CACHE_HOME/spangle/shaders, else
  /// ~/.cache/spangle/shaders); `cache` false: none.
  std::string cacheDir;
  bool cache = true;
};

/// The search path of the environment: $SPANGLE_SHADER_PATH's folders.
std::vector<std::string> environmentShaderPath();

/// The shader `name` of `kind` from RSL: nullptr if no NAME.sl or
/// NAME.spsl is on the path (then `searched` lists where it looked).
/// Throws SceneError if the source does not compile (file.sl:line:col).
const PluginDesc* findShader(const std::string& name, PluginKind kind, const ShaderSearch& search,
                             std::string* searched);

/// Compiles (or takes from the cache) every shader of a .sl file. `fromCache`
/// says whether the cache had it. Throws SceneError.
struct Loaded {
  std::vector<const PluginDesc*> descs;
  std::vector<const Program*> programs;
  bool fromCache = false;
  double compileSeconds = 0;
};
Loaded loadSource(const std::string& path, const ShaderSearch& search);
/// A compiled NAME.spsl file (what `spangle shader -o` writes).
Loaded loadCompiled(const std::string& path);

/// What `spangle shader --info` prints of a program: kind, name and every
/// parameter with its type and default, as sloinfo does.
std::string describe(const Program& p);

/// What this process did with RSL: sources compiled, taken from the disk
/// cache, and the seconds compiling took.
struct CompileStats {
  int compiled = 0, cached = 0;
  double seconds = 0;
};
CompileStats compileStats();

/// The kind of plugin a shader kind is.
PluginKind pluginKind(ShaderKind k);

}  // namespace spangle::rsl
