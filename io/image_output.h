#pragma once
/// \file
/// Writing files safely: to a temporary name beside the target, then a
/// rename, so a crash never leaves a truncated image and a failure never
/// clobbers an existing one.

#include <functional>
#include <string>

namespace spangle {

enum class Channels { RGB, RGBA, RGBAZ, RGBZ, Z };
/// "rgb", "rgba", "rgbaz", "rgbz", "z" (unknown: rgba).
Channels channelsFromMode(const std::string& mode);

/// A fresh temporary name in the directory of `path` (hidden, unique to the
/// process and call).
std::string temporaryBeside(const std::string& path);

/// Writes through `write(tmpPath)` then renames onto `path`. Removes the
/// temporary on failure. Throws what `write` throws, or RenderError.
void writeAtomically(const std::string& path, const std::function<void(const std::string&)>& write);

}  // namespace spangle
