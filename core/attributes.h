#pragma once
/// \file
/// The attribute state a primitive is bound to: shared and immutable once the
/// primitive is made (copy-on-write in the RI builder).

#include "core/math.h"

#include <memory>
#include <string>
#include <vector>

namespace spangle {

struct ShaderInstance;

struct Attributes {
  C3f Cs{1.f, 1.f, 1.f};
  C3f Os{1.f, 1.f, 1.f};
  float shadingRate = 1.f;      ///< area of a micropolygon, in pixels
  bool smoothShading = false;   ///< ShadingInterpolation "smooth"
  int sides = 2;
  bool orientationInside = false;  ///< Orientation "inside" / ReverseOrientation
  bool matte = false;
  float displacementBound = 0.f;   ///< camera-space units
  std::string name;                ///< Attribute "identifier" "name"
  int solid = -1;                  ///< the CSG primitive solid (Options::csg node) of SolidBegin "primitive", or -1
  /// Basis of bicubic patches (RenderMan's matrices) and steps: Bezier.
  double ubasis[16] = {-1, 3, -3, 1, 3, -6, 3, 0, -3, 3, 0, 0, 1, 0, 0, 0};
  double vbasis[16] = {-1, 3, -3, 1, 3, -6, 3, 0, -3, 3, 0, 0, 1, 0, 0, 0};
  int ustep = 3, vstep = 3;
  std::shared_ptr<const ShaderInstance> surface;       ///< null: defaultsurface
  std::shared_ptr<const ShaderInstance> displacement;  ///< may be null
  std::shared_ptr<const ShaderInstance> atmosphere;    ///< Atmosphere (a volume shader), may be null
  std::vector<std::shared_ptr<const ShaderInstance>> lights;  ///< lights on
};

}  // namespace spangle
