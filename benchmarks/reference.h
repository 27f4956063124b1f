#pragma once
// An independent reference renderer for scenes of analytic primitives: exact
// ray-quadric and ray-polygon hits (no dicing, no micropolygons, no
// scanline hider), shaded by the same shaders at each hit, thousands of
// stratified samples per pixel splatted through the same pixel filter, and
// transparency composited from every hit along a ray.
#include "render/frame.h"

#include <string>

namespace spangle::bench {

struct ReferenceResult {
  FrameBuffer image;
  bool supported = true;
  std::string unsupported;  ///< which primitive had no exact intersection
  double seconds = 0;
};

/// `spp`: samples per pixel per axis.
ReferenceResult renderReference(const Scene& scene, int spp, int threads, Diagnostics& diag);

}  // namespace spangle::bench
