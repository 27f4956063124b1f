#pragma once
/// \file
/// Finds shaders and display drivers by name: in the plugin search path
/// (a file NAME.so exporting spangle_plugin_query), then in the standard
/// library linked into the renderer. The search path is the command line's
/// --plugin-path, then $SPANGLE_PLUGIN_PATH, then the install directory. A
/// scene file cannot add directories unless the user allows it.

#include "shading/shader.h"

struct SpPluginInfo;

#include <deque>
#include <map>
#include <mutex>
#include <string>
#include <vector>

namespace spangle {

class PluginRegistry {
 public:
  /// The standard library only (no directories): for tests and tools.
  static const PluginRegistry& standard();
  /// The standard library plus plugins found in `dirs`, in order.
  explicit PluginRegistry(std::vector<std::string> dirs);
  PluginRegistry(const PluginRegistry&) = delete;

  /// The search path for a user: `cli` (colon-separated lists allowed), then
  /// $SPANGLE_PLUGIN_PATH, then the install directory.
  static std::vector<std::string> defaultSearchPath(const std::vector<std::string>& cli);

  /// The shader or driver called `name` of `kind`, or null. Throws
  /// SceneError at `loc` if a plugin file for it exists but cannot be used
  /// (not loadable, no entry point, another ABI version, malformed).
  const PluginDesc* find(const std::string& name, PluginKind kind, const FileLoc& loc = {}) const;
  /// Adds the descriptors of a plugin linked into the program (an
  /// embedding application's own shaders; tests). Searched before the
  /// standard library, after the directories. Throws std::invalid_argument
  /// if malformed or of another ABI version.
  void addStatic(const SpPluginInfo* info, const std::string& source);
  /// Human-readable list of what find() searched, for error messages.
  std::string searched(const std::string& name) const;
  /// Appends directories (a scene's searchpath, when allowed).
  void addDirectories(const std::vector<std::string>& dirs) const;
  std::vector<std::string> directories() const;

  /// Every descriptor available: plugins in the search path (each .so
  /// loaded) then the standard library. Unusable files are reported in
  /// `problems`.
  std::vector<const PluginDesc*> all(std::vector<std::string>* problems = nullptr) const;

 private:
  PluginRegistry();
  /// Loads (once) the plugin at `path`; returns its descriptors.
  const std::vector<const PluginDesc*>& load(const std::string& path, const FileLoc& loc) const;

  mutable std::vector<std::string> dirs_;
  std::vector<const PluginDesc*> builtin_, static_;
  mutable std::mutex mu_;
  mutable std::deque<PluginDesc> owned_;
  mutable std::map<std::string, std::vector<const PluginDesc*>> loaded_;  // by file path
};

}  // namespace spangle
