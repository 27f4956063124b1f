#pragma once
/// \file
/// The frame driver: sorts surfaces into buckets by their bounds, and
/// renders the buckets on a oneTBB pool in raster order. A surface is split
/// the first time a bucket cannot cull it; a grid is diced and shaded once,
/// the first time a bucket needs it, hidden into every bucket it touches and
/// freed when the last is done with it. Each bucket owns its A-buffer and
/// works front to back, culling surfaces and grids behind what it holds;
/// the image is bit-identical for any thread count and bucket size.

#include "core/error.h"
#include "core/hider.h"
#include "io/scene.h"
#include "core/stats.h"

#include <atomic>
#include <functional>

namespace spangle {

class ShadingHost;

struct RenderSettings {
  int threads = 0;  ///< 0: all cores
  /// Services for shaders (textures, ...). Null: a default one (built-in
  /// colour config, missing textures are errors).
  ShadingHost* host = nullptr;
  /// Called (from any thread, serialised) as buckets finish.
  std::function<void(int done, int total)> progress;
  /// If set, each finished bucket's pixels (a tile, in the frame's
  /// coordinates) go here, serialised, and the frame's own FrameBuffer
  /// stays empty: the image streams out and is never held whole.
  std::function<void(const FrameBuffer& tile)> onBucket;
  /// If set and true, the frame stops at the next bucket and renderFrame
  /// throws RenderError("interrupted") (an interrupt, a signal).
  const std::atomic<bool>* cancel = nullptr;
};

FrameResult renderFrame(const Scene& scene, const RenderSettings& settings, Diagnostics& diag);

/// A FrameBuffer for pixels [x0, x1) x [y0, y1) with `aovs` output variables
/// (and, with `deep`, a zero sample count per pixel for deep output).
void allocate(FrameBuffer& fb, int x0, int y0, int x1, int y1, const std::vector<AovSpec>& aovs, bool deep = false);

}  // namespace spangle
