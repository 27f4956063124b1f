#pragma once
/// \file
/// Writing images: scene-linear OpenEXR with chromaticities and metadata, and
/// display-referred PNG previews through an OCIO view. Every file is written
/// to a temporary name beside the target and renamed, so a crash never leaves
/// a truncated image.

#include "core/hider.h"
#include "core/math.h"

#include <functional>
#include <string>

namespace spangle {

class ColorManager;

struct ImageMetadata {
  M44d worldToCamera;
  M44d worldToScreen;
  double renderSeconds = 0;
  int frame = 0;
  std::string scene;
  std::string colorSpace;  ///< the working space the pixels are in
};

enum class Channels { RGB, RGBA, RGBAZ, RGBZ, Z };
/// "rgb", "rgba", "rgbaz", "rgbz", "z" (unknown: rgba).
Channels channelsFromMode(const std::string& mode);

/// Throws RenderError (naming the file) on failure; `path` is untouched then.
void writeExr(const std::string& path, const FrameBuffer& fb, Channels ch, bool halfFloat, const ImageMetadata& md);
void writePng(const std::string& path, const FrameBuffer& fb, const ColorManager& cm);

/// Writes through `write(tmpPath)` then renames onto `path`. Removes the
/// temporary on failure.
void writeAtomically(const std::string& path, const std::function<void(const std::string&)>& write);

}  // namespace spangle
