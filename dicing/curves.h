#pragma once
/// \file
/// Points and Curves, the REYES way: each point a disk and each curve a
/// ribbon, both facing the camera, diced like any other surface.

#include "dicing/patches.h"
#include "dicing/surface.h"

#include <memory>
#include <vector>

namespace spangle {

/// A point of a Points request: a disk of `radius` facing the eye (its
/// plane perpendicular to the ray to its centre). Parameterised by the
/// concentric map of the unit square, so no side collapses to a pole.
class PointDisk final : public Surface {
 public:
  PointDisk(const V3d& centre, double radius, std::shared_ptr<const Attributes> attrs, bool flip);
  const char* typeName() const override { return "point"; }
  void eval(double u, double v, V3f& P, V3f& dPdu, V3f& dPdv) const override;
  bool quickBound(Box3f& b) const override;
  bool planar() const override { return true; }

 private:
  V3d at(double u, double v) const;
  V3d c_, e1_, e2_;
  double r_;
};

/// One curve of a Curves request: a ribbon of the given widths facing the
/// eye, u across it (0..1), v along the whole curve (all its segments: no
/// seam between them).
class CurveRibbon final : public Surface {
 public:
  /// Camera-space control points; cubic curves use `basis` (its step).
  /// widths: one per varying value (segments + 1, or 1 for a constant).
  CurveRibbon(std::vector<V3d> cps, bool cubic, const PatchBasis& basis, bool periodic, std::vector<double> widths,
              std::shared_ptr<const Attributes> attrs, bool flip);
  const char* typeName() const override { return "curve"; }
  void eval(double u, double v, V3f& P, V3f& dPdu, V3f& dPdv) const override;
  bool quickBound(Box3f& b) const override;
  int segments() const { return nseg_; }

 private:
  /// The curve's point and tangent at v.
  void curve(double v, V3d& C, V3d& dC) const;
  double width(double v) const;
  V3d at(double u, double v) const;
  std::vector<V3d> cps_;
  bool cubic_, periodic_;
  PatchBasis basis_;
  int nseg_ = 0;
  std::vector<double> widths_;
};

}  // namespace spangle
