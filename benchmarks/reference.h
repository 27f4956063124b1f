#pragma once
// An independent reference renderer for scenes of analytic primitives. It
// reads the RIB requests itself (its own Ri handler: transforms, camera,
// attributes, lights), intersects rays exactly with quadrics and polygons,
// shades each hit with the standard shaders' formulas written here, and
// splats thousands of stratified samples a pixel through its own pixel
// filter, compositing every hit along a ray. It shares no camera, dicing,
// hiding, shading or filter code with the renderer: only the RIB parser and
// the frame buffer type.
#include "core/framebuffer.h"

#include <string>

namespace spangle::bench {

struct ReferenceResult {
  FrameBuffer image;
  bool supported = true;
  std::string unsupported;  ///< what the reference cannot render exactly
  double seconds = 0;
};

/// Ray casts the first frame of `ribPath` with spp x spp samples a pixel;
/// `width` > 0 overrides the Format width (the height keeps the aspect), as
/// `spangle render --width` does.
ReferenceResult renderReference(const std::string& ribPath, int width, int spp, int threads);

}  // namespace spangle::bench
