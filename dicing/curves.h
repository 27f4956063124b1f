#pragma once
/// \file
/// Points and Curves, the REYES way: each point a disk and each curve a
/// ribbon, both facing the camera, diced like any other surface.

#include "dicing/face_source.h"
#include "dicing/patches.h"
#include "dicing/surface.h"

#include <memory>
#include <vector>

namespace spangle {

/// Points of a Points request, a few dozen of them near one another: each
/// a disk of its radius facing the eye. Not diced: a particle is shaded
/// once, at its centre, and the hider samples its disk (as PRMan does), so
/// a grid of particles has one vertex a point (Grid::radius).
class PointCloud final : public Surface {
 public:
  /// A primitive variable with a value for each point (Cs and Os among
  /// them): comps (1 or 3) floats a point.
  struct Var {
    std::string name;
    int comps = 1;
    std::vector<float> values;
  };
  /// Camera-space centres and radii (the same count, at least one), and
  /// the points' variables.
  PointCloud(std::vector<V3f> centres, std::vector<float> radii, std::vector<Var> vars,
             std::shared_ptr<const Attributes> attrs, bool flip);
  const char* typeName() const override { return "points"; }
  /// Every parameter is the first point's centre (a particle has no extent
  /// in parameters).
  void eval(double u, double v, V3f& P, V3f& dPdu, V3f& dPdv) const override;
  Box3f bound(double, double, double, double) const override { return box_; }
  bool quickBound(Box3f& b) const override {
    b = box_;
    return true;
  }
  bool straightEdged() const override { return true; }
  size_t particles() const override { return c_.size(); }
  void fillParticles(Grid& g) const override;

 private:
  std::vector<V3f> c_;
  std::vector<float> r_;
  std::vector<Var> vars_;
  Box3f box_;
};

/// One curve of a Curves request: a ribbon of the given widths facing the
/// eye, u across it (0..1), v along the whole curve (all its segments: no
/// seam between them).
class CurveRibbon final : public Surface {
 public:
  /// A primitive variable of the curve (Cs and Os among them): one value
  /// for the whole curve, one per varying point (the segments' ends, linear
  /// along the curve) or one per control point (interpolated by the curve's
  /// basis, as P is); comps (1 or 3) floats a value.
  struct Var {
    enum Kind { Constant, Varying, Vertex };
    std::string name;
    int comps = 1;
    Kind kind = Constant;
    std::vector<float> values;
  };
  /// Camera-space control points; cubic curves use `basis` (its step).
  /// widths: one per varying value (segments + 1, or 1 for a constant).
  CurveRibbon(std::vector<V3d> cps, bool cubic, const PatchBasis& basis, bool periodic, std::vector<double> widths,
              std::shared_ptr<const Attributes> attrs, bool flip, std::vector<Var> vars = {});
  const char* typeName() const override { return "curve"; }
  void eval(double u, double v, V3f& P, V3f& dPdu, V3f& dPdv) const override;
  /// eval's P without its differences (a fifth of the work).
  V3f position(double u, double v) const override { return V3f(at(u, v)); }
  bool quickBound(Box3f& b) const override;
  /// The surface's variables, then the curve's own at each vertex's v.
  void fillVariables(Grid& g) const override;
  int segments() const { return nseg_; }

 private:
  /// Which control points (idx, wrapped) the point at v blends and with
  /// what weights (w) and their derivatives in v (dw); 2 for a linear curve.
  int blend(double v, int idx[4], double w[4], double dw[4]) const;
  /// The curve's point and tangent at v.
  void curve(double v, V3d& C, V3d& dC) const;
  double width(double v) const;
  V3d at(double u, double v) const;
  std::vector<V3d> cps_;
  bool cubic_, periodic_;
  PatchBasis basis_;
  int nseg_ = 0;
  std::vector<double> widths_;
  std::vector<Var> vars_;
};

/// A Curves request held once (issue 24): its camera-space points, widths
/// and variables in shared arrays, each curve made into its CurveRibbon
/// where buckets need it, the curves in the Morton order of their first
/// points.
class CurveSet final : public FaceSource {
 public:
  /// A variable of the whole request: values for every curve (constant:
  /// one; perCurve: one a curve; varying: one a segment end; vertex: one a
  /// control point), comps floats each.
  struct Var {
    std::string name;
    int comps = 1;
    CurveRibbon::Var::Kind kind = CurveRibbon::Var::Constant;
    bool perCurve = false;
    std::vector<float> values;
  };
  /// cps: every curve's control points, camera space; nverts: each curve's
  /// count; widths: one per varying point of every curve (camera space).
  CurveSet(std::vector<V3d> cps, std::vector<int> nverts, bool cubic, const PatchBasis& basis, bool periodic,
           std::vector<double> widths, std::vector<Var> vars, std::shared_ptr<const Attributes> attrs, bool flip);
  size_t size() const override { return order_.size(); }
  const Attributes& attributes() const override { return *attrs_; }
  void make(size_t i0, size_t i1, Diagnostics& diag, std::vector<std::unique_ptr<Surface>>& out) const override;
  /// Curve c as its own ribbon.
  std::unique_ptr<CurveRibbon> ribbon(size_t c) const;

 private:
  Box3f piecesBound(size_t i0, size_t i1) const override;
  size_t segments(size_t c) const;
  std::vector<V3d> cps_;
  std::vector<int> nverts_;
  std::vector<size_t> cp0_, w0_;  // each curve's first control point and first varying point
  bool cubic_, periodic_;
  PatchBasis basis_;
  std::vector<double> widths_;
  std::vector<Var> vars_;
  std::shared_ptr<const Attributes> attrs_;
  bool flip_;
  std::vector<uint32_t> order_;
};

}  // namespace spangle
