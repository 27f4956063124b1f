#pragma once
/// \file
/// Whether an OpenEXR file is whole: every chunk (scanline block or tile, of
/// every part and mip level, flat or deep) is read from the file to its last
/// byte. A file cut anywhere after its offset table, which OpenEXR's own
/// isComplete() accepts, is not whole. Used before a file is trusted: a
/// frame skipped as done, a texture cache entry.

#include <string>

namespace spangle {

/// True if every chunk of the file at `path` reads; otherwise false with
/// the reason in `why` (if given).
bool exrFileWhole(const std::string& path, std::string* why = nullptr);

}  // namespace spangle
