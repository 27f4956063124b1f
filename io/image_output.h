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
/// host, process and call: ".NAME.spangle-tmp.HOST.PID.N.EXT"). The first
/// call for a target removes the temporaries that processes of this host
/// which no longer run (a kill -9, a power cut) left beside it.
std::string temporaryBeside(const std::string& path);

/// Whether the file at `path` (which exists) is an image of a kind spangle
/// writes (OpenEXR, PNG, TIFF, XPM), by its first bytes: an output may
/// replace such a file, never another (a zfile named like a text file)
/// unless the user allows it (--overwrite-any).
bool isImageKindSpangleWrites(const std::string& path);

/// Throws SceneError at `loc` if writing `path` would replace a file that
/// is not such an image and `overwriteAny` is false.
struct FileLoc;
void checkReplaceable(const std::string& path, bool overwriteAny, const FileLoc& loc, const char* what);

/// Whether the image file at `path` is whole: an OpenEXR file whose every
/// chunk reads, a PNG or TIFF that OpenImageIO reads to its last row, an XPM
/// that ends its array. False with the reason in `why`. A file spangle just
/// wrote is checked so before it takes its name (a full disk once left a
/// PNG without its end that was reported written), and a frame is skipped
/// as done only when its images are whole.
bool imageFileWhole(const std::string& path, std::string* why = nullptr);

/// Writes `text` to `path`: atomically (a temporary and a rename) where
/// `path` is a regular file or new, else straight to it (a pipe, /dev/full);
/// every write checked. Throws RenderError with the reason.
void writeTextFile(const std::string& path, const std::string& text);

/// Writes through `write(tmpPath)` then renames onto `path`. Removes the
/// temporary on failure. Throws what `write` throws, or RenderError.
void writeAtomically(const std::string& path, const std::function<void(const std::string&)>& write);

}  // namespace spangle
