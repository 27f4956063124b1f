#pragma once
/// \file
/// Runs the shaders of an attribute state on a diced grid: displacement,
/// normals, lights, surface; then guards the outputs against NaN and Inf.

#include "core/attributes.h"
#include "core/grid.h"
#include "core/stats.h"
#include "shading/shader.h"

#include <vector>

namespace spangle {

class ShadingSystem {
 public:
  /// Shades `g` in place: fills I, Ci, Oi. `scratch` holds per-thread light
  /// buffers so nothing is allocated per grid in the steady state.
  struct Scratch {
    std::vector<LightOutput> lights;
  };
  static void shade(Grid& g, const Attributes& a, const ShaderInstance* fallbackSurface, Scratch& s,
                    Stats& stats);
};

}  // namespace spangle
