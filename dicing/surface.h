#pragma once
/// \file
/// The primitive interface: a parametric surface over (u, v) in [0,1]^2, in
/// camera space. It evaluates itself and its derivatives (parameters in
/// double, so a piece a millionth of the domain wide still has exact
/// parameters), bounds a parametric rectangle, and fills the primitive
/// variables of a grid. The Dicer splits and dices on top of this.
///
/// The four sides of the domain (0: v=0, 1: u=1, 2: v=1, 3: u=0) may be
/// shared with a neighbouring surface (the faces of a polygon mesh, patches
/// of a patch mesh, separate patches that meet). A side has a canonical
/// parameter t in [0,1] that both neighbours agree on, and the surface
/// evaluates a side from the side's own data in that canonical direction, so
/// both produce the same bits at the same t: no cracks between surfaces.

#include "core/attributes.h"
#include "core/grid.h"
#include "core/math.h"

#include <memory>
#include <string>
#include <vector>

namespace spangle {

/// The domain's corners are numbered 00, 10, 01, 11 (0..3) and its sides
/// 0: v=0, 1: u=1, 2: v=1, 3: u=0; side s runs from corner kSideEnds[s][0]
/// to kSideEnds[s][1]. Corner c is at (u, v) = kCornerUV[c].
constexpr int kSideEnds[4][2] = {{0, 1}, {1, 3}, {2, 3}, {0, 2}};
constexpr double kCornerUV[4][2] = {{0, 0}, {1, 0}, {0, 1}, {1, 1}};

/// Lexicographic order of points (x, then y, then z, then w): which end of
/// a shared side is its canonical start, the same for both surfaces.
template <class V>
bool lessPos(const V& a, const V& b) {
  for (unsigned k = 0; k < V::dimensions(); ++k)
    if (a[k] != b[k]) return a[k] < b[k];
  return false;
}

/// User primitive variables of a surface, as values at the four parametric
/// corners (00, 10, 01, 11), interpolated bilinearly over a grid.
struct CornerVar {
  std::string name;
  int comps = 1;  ///< 1 (float) or 3 (color, point, vector, normal)
  float corner[4][3] = {};
};

/// Transform motion blur: the camera-space position of a surface point at
/// times[k] (fractions of the shutter, increasing) is P * deltas[k], P its
/// position at times[0] (deltas[0] is the identity); linear between.
/// Deformation: shapes[k] (k >= 1) is the same primitive at times[k], with
/// the same parameterisation and topology (empty: the surface's own shape at
/// every time). A point's position at times[k] is shapes[k] at the same
/// (u, v), then through deltas[k].
class Surface;
struct SurfaceMotion {
  std::vector<float> times;
  std::vector<M44d> deltas;
  std::vector<std::shared_ptr<const Surface>> shapes;
};

/// b grown by d on every side (a displacement bound; d <= 0: b).
Box3f grow(Box3f b, float d);
/// b and b through every time of motion m (null: b).
Box3f motionBound(const SurfaceMotion* m, const Box3f& b);

class Surface {
 public:
  Surface(std::shared_ptr<const Attributes> attrs, bool flipNormals)
      : attrs_(std::move(attrs)), flip_(flipNormals) {}
  virtual ~Surface() = default;

  /// "sphere", "polygon", ...
  virtual const char* typeName() const = 0;
  /// Camera-space position and derivatives at (u, v), computed in double.
  virtual void eval(double u, double v, V3f& P, V3f& dPdu, V3f& dPdv) const = 0;
  /// The position alone at (u, v), the same bits as eval's: for bounds and
  /// measuring, where a surface can skip its derivatives (a subdivision
  /// face's limit evaluation is a third of the work without them).
  virtual V3f position(double u, double v) const {
    V3f P, du, dv;
    eval(u, v, P, du, dv);
    return P;
  }
  /// Conservative camera-space bound of the parametric rectangle. The default
  /// samples a 9x9 lattice and pads by a quarter of the largest step, which
  /// covers the sagitta of any arc of up to a full turn sampled 8 times.
  virtual Box3f bound(double u0, double u1, double v0, double v1) const;
  /// A conservative bound of the whole surface that costs less than
  /// evaluating it (false if there is none): what the dicer culls with
  /// before anything else, so a surface out of view costs only this.
  virtual bool quickBound(Box3f& b) const { return false; }
  /// Conservative bound of the quadrilateral of the parameter domain with
  /// corners (u[k], v[k]), k = 00, 10, 01, 11 (pieces that DiagSplit cuts
  /// diagonally; the bound of their bounding rectangle would be far too
  /// large for thin ones). The default samples the quad 5x5 and pads by a
  /// quarter of the largest step: enough for arcs of a quarter turn a step.
  virtual Box3f boundQuad(const double u[4], const double v[4]) const;
  /// Given g.u, g.v, g.P, g.dPdu, g.dPdv: fills N, Ng, s, t, Cs, Os and the
  /// user variables. The default: geometric normals from the derivatives,
  /// s=u, t=v, Cs/Os from the attributes.
  virtual void fillVariables(Grid& g) const;
  /// Straight-edged (a bilinear patch, not necessarily planar; or points,
  /// which have no extent in parameters): the corners of a parametric
  /// rectangle bound it exactly and no piece of it folds.
  virtual bool straightEdged() const { return false; }
  /// Particles (Points): how many, each shaded once and its disk sampled
  /// by the hider, not diced; 0 for a surface.
  virtual size_t particles() const { return 0; }
  /// Fills a grid of particles() vertices (nu = count - 1, nv = 0): P,
  /// radius, dPdu, dPdv, u, v, s, t, Cs, Os; the dicer sets N.
  virtual void fillParticles(Grid&) const {}

  // ---- sides of the domain
  /// True if the canonical parameter of side s runs against the surface's own
  /// (t = 1 - u on sides 0 and 2, t = 1 - v on sides 1 and 3).
  virtual bool sideReversed(int s) const { return false; }
  /// The camera-space point of side s at canonical parameter t, from the
  /// side's own data. The default evaluates the surface. With N: the unit
  /// normal there too, computed as every surface sharing the side would
  /// (zero where it cannot be: a side evaluated from its own points only).
  virtual V3f sidePoint(int s, double t, V3f* N = nullptr) const;
  /// False if side s is joined to another surface's (a mesh's inner edge):
  /// no outline runs along it. The default: every side may be an outline.
  virtual bool sideOpen(int s) const { return true; }
  /// True if side s is shared with another surface, so that vertices on it
  /// must be evaluated by sideVertex, not by eval and fillVariables.
  virtual bool sharedSide(int s) const { return false; }
  /// Overwrites vertex k of g with side s at canonical t: P, and every
  /// variable that the neighbour shares (vertex normals, Cs, Os, s, t, user
  /// variables), computed from the side's own data in its canonical
  /// direction. Only called for shared sides.
  virtual void sideVertex(int s, double t, Grid& g, size_t k) const {}
  /// The surface parameter (u, v) of side s at canonical t.
  void sideParam(int s, double t, double& u, double& v) const;

  /// Transform motion over the shutter (null: the surface does not move).
  const SurfaceMotion* motion() const { return motion_.get(); }
  void setMotion(std::shared_ptr<const SurfaceMotion> m) { motion_ = std::move(m); }
  /// Object space (the primitive's transform to camera space), for
  /// shaders; the identity (camera space) unless set.
  const SpaceXform& objectSpace() const;
  void setObjectSpace(std::shared_ptr<const SpaceXform> s) { space_ = std::move(s); }
  /// The whole surface's camera-space bound over the shutter (every shape
  /// and time of its motion), grown by its displacement bound; with
  /// cheapOnly, only from quickBound (false where there is none).
  bool shutterBound(bool cheapOnly, Box3f& b) const;
  /// b and b through every time of the motion: a bound over the shutter.
  Box3f motionBound(const Box3f& b) const;
  const Attributes& attributes() const { return *attrs_; }
  std::shared_ptr<const Attributes> sharedAttributes() const { return attrs_; }
  /// User primitive variables (bound to shader parameters by name).
  std::vector<CornerVar>& vars() { return vars_; }
  const std::vector<CornerVar>& vars() const { return vars_; }
  /// Normals point along -(dPdu x dPdv) (Orientation inside, or a
  /// handedness-flipping transform).
  bool flipNormals() const { return flip_; }

 protected:
  void geometricNormals(Grid& g) const;
  /// The unit normal, up to sign, where the derivatives degenerate (a
  /// quadric's poles and apexes lie on its axis); zero if not known.
  virtual V3f degenerateNormal() const { return V3f(0.f); }
  /// Fills g.vars from vars() at each vertex's (u, v).
  void fillVars(Grid& g) const;

 private:
  std::vector<CornerVar> vars_;
  std::shared_ptr<const Attributes> attrs_;
  bool flip_;
  std::shared_ptr<const SurfaceMotion> motion_;
  std::shared_ptr<const SpaceXform> space_;
};

}  // namespace spangle
