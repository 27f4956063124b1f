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
#include <string>
#include <vector>

namespace spangle {

/// User primitive variables of a surface, as values at the four parametric
/// corners (00, 10, 01, 11), interpolated bilinearly over a grid.
struct CornerVar {
  std::string name;
  int comps = 1;        ///< 1 (float) or 3 (color, point, vector, normal)
  float corner[4][3] = {};
};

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
  /// True for surfaces whose four parametric edges are shared with
  /// neighbours (polygon meshes). The dicer then dices each edge at a rate
  /// that depends on the edge alone and snaps the grid boundary onto it, so
  /// both sides of a shared edge have bit-identical vertices (no cracks).
  virtual bool stitchEdges() const { return false; }
  /// Endpoints of edge e (0: v=0, 1: u=1, 2: v=1, 3: u=0), camera space.
  virtual void edgeEnds(int e, V3f& a, V3f& b) const {}
  /// Point j of k along edge e, computed from the edge's endpoints in a
  /// canonical order so that a neighbour gets the same bits.
  V3f edgePoint(int e, int j, int k) const;

  const Attributes& attributes() const { return *attrs_; }
  /// User primitive variables (bound to shader parameters by name).
  std::vector<CornerVar>& vars() { return vars_; }
  const std::vector<CornerVar>& vars() const { return vars_; }
  /// Normals point along -(dPdu x dPdv) (Orientation inside, or a
  /// handedness-flipping transform).
  bool flipNormals() const { return flip_; }

 protected:
  void geometricNormals(Grid& g) const;
  /// Fills g.vars from vars() at each vertex's (u, v), or at (cu, cv) for a
  /// patch-local parametrisation given per vertex by `local`.
  void fillVars(Grid& g, const float* lu = nullptr, const float* lv = nullptr) const;

 private:
  std::vector<CornerVar> vars_;
  std::shared_ptr<const Attributes> attrs_;
  bool flip_;
};

}  // namespace spangle
