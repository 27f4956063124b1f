#pragma once
/// \file
/// What a plugin file holds, read without running it. The SDK's descriptor
/// macros put one fixed-size record per descriptor (kind and name) into the
/// ELF section `spangle_names`; this reads that section from the file's
/// bytes, so finding which file holds a shader loads only that file: no
/// other library's constructors run.

#include <optional>
#include <string>
#include <vector>

namespace spangle {

struct PluginIndexEntry {
  int kind = 0;  ///< SpKind
  std::string name;
};

/// The descriptors a plugin file declares in its `spangle_names` section;
/// nullopt if it is not a 64-bit little-endian ELF file or has no such
/// section (a plugin built before the index existed: found only by its own
/// file name). Never executes anything; any malformed size or offset gives
/// nullopt.
std::optional<std::vector<PluginIndexEntry>> readPluginIndex(const std::string& path);

/// Whether the file at `path` is a whole 64-bit ELF shared library: every
/// segment it maps and its tables lie inside the file (the dynamic loader
/// maps a file cut short and faults on the missing pages). False with the
/// reason. Checked before a plugin is loaded.
bool wholeSharedLibrary(const std::string& path, std::string* why);

/// Whether `name` can name a plugin: a non-empty name of printable
/// characters with no '/' or '\\' and no "..". A scene names shaders and
/// drivers; it never gives a path to code.
bool isPluginName(const std::string& name);

}  // namespace spangle
