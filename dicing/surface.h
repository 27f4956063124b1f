#pragma once
/// \file
/// The primitive interface: a parametric surface over (u, v) in [0,1]^2, in
/// camera space. It knows how to evaluate itself and its derivatives, bound a
/// parametric sub-rectangle, and fill the primitive variables of a grid. The
/// Dicer does the splitting and dicing on top of this.

#include "core/attributes.h"
#include "core/grid.h"
#include "core/math.h"

#include <memory>

namespace spangle {

class Surface {
 public:
  Surface(std::shared_ptr<const Attributes> attrs, bool flipNormals)
      : attrs_(std::move(attrs)), flip_(flipNormals) {}
  virtual ~Surface() = default;

  /// "sphere", "polygon", ...
  virtual const char* typeName() const = 0;
  /// Camera-space position and derivatives at (u, v).
  virtual void eval(float u, float v, V3f& P, V3f& dPdu, V3f& dPdv) const = 0;
  /// Conservative camera-space bound of the parametric rectangle. The default
  /// samples a 9x9 lattice and pads by a quarter of the largest step, which
  /// covers the sagitta of any arc of up to a full turn sampled 8 times.
  virtual Box3f bound(float u0, float u1, float v0, float v1) const;
  /// Given g.u, g.v, g.P, g.dPdu, g.dPdv: fills N, Ng, s, t, Cs, Os. The
  /// default: geometric normals from the derivatives, s=u, t=v, Cs/Os from the
  /// attributes.
  virtual void fillVariables(Grid& g) const;
  /// Per-sample trimming (concave and holed polygons), or null.
  virtual const Trim* trim() const { return nullptr; }
  /// Straight-edged (no curvature): bounds from corners are exact.
  virtual bool planar() const { return false; }

  const Attributes& attributes() const { return *attrs_; }
  /// Normals point along -(dPdu x dPdv) (Orientation inside, or a
  /// handedness-flipping transform).
  bool flipNormals() const { return flip_; }

 protected:
  void geometricNormals(Grid& g) const;

 private:
  std::shared_ptr<const Attributes> attrs_;
  bool flip_;
};

}  // namespace spangle
