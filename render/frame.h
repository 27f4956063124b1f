#pragma once
/// \file
/// The frame driver: prepares grids for every surface, sorts them into
/// buckets, and renders the buckets in parallel on a oneTBB pool. Each
/// bucket owns its A-buffer; the image is bit-identical for any thread count
/// and bucket order.

#include "core/error.h"
#include "core/hider.h"
#include "io/scene.h"
#include "core/stats.h"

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
};

FrameResult renderFrame(const Scene& scene, const RenderSettings& settings, Diagnostics& diag);

}  // namespace spangle
