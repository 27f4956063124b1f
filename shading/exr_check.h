#pragma once
/// \file
/// Whether an OpenEXR file is whole: every chunk (scanline block or tile, of
/// every part and mip level, flat or deep) is read from the file to its last
/// byte. A file cut anywhere after its offset table, which OpenEXR's own
/// isComplete() accepts, is not whole. Used before a file is trusted: a
/// frame skipped as done, a texture cache entry.

#include <string>
#include <utility>
#include <vector>

namespace spangle {

/// True if every chunk of the file at `path` reads; otherwise false with
/// the reason in `why` (if given).
bool exrFileWhole(const std::string& path, std::string* why = nullptr);

}  // namespace spangle

namespace spangle {

/// Writes the single-part OpenEXR file `from` again as `to` with float
/// attributes added to its header, its pixel data copied as it is (its
/// chunks not decoded): what is known only when an image streamed out is
/// done (the render's time) goes into its header. False, with why, if it
/// cannot (a multi-part file, an unreadable one).
bool copyExrAddingFloats(const std::string& from, const std::string& to,
                         const std::vector<std::pair<std::string, float>>& attributes, std::string* why = nullptr);

}  // namespace spangle
