#pragma once
/// \file
/// The RenderMan quadrics, parametrised as in the RI Specification 3.2
/// (section 5.3): u sweeps theta over [0, thetamax], v runs along the profile.

#include "dicing/surface.h"

#include <vector>

namespace spangle {

enum class QuadricKind { Sphere, Cylinder, Cone, Disk, Paraboloid, Hyperboloid, Torus };

struct QuadricParams {
  QuadricKind kind = QuadricKind::Sphere;
  /// Arguments as in the RIB request, angles in degrees:
  /// Sphere r zmin zmax thetamax; Cylinder r zmin zmax thetamax;
  /// Cone height radius thetamax; Disk height radius thetamax;
  /// Paraboloid rmax zmin zmax thetamax; Hyperboloid x1 y1 z1 x2 y2 z2 thetamax;
  /// Torus rmajor rminor phimin phimax thetamax.
  double a[7] = {0, 0, 0, 0, 0, 0, 0};
};

class Quadric final : public Surface {
 public:
  Quadric(const QuadricParams& q, const M44d& objectToCamera, std::shared_ptr<const Attributes> attrs,
          bool flipNormals);
  const char* typeName() const override;
  void eval(double u, double v, V3f& P, V3f& dPdu, V3f& dPdv) const override;
  /// Exact extremes of the surface of revolution over the parameter
  /// rectangle, in object space, then its box in camera space (the
  /// hyperboloid is sampled).
  Box3f bound(double u0, double u1, double v0, double v1) const override;
  /// Object-space evaluation (double).
  void evalObject(double u, double v, V3d& P, V3d& dPdu, V3d& dPdv) const;
  const QuadricParams& params() const { return q_; }
  const M44d& objectToCamera() const { return toCamera_; }
  V3f degenerateNormal() const override { return axisNormal_; }

 private:
  QuadricParams q_;
  M44d toCamera_;
  double thetamax_;
  double p0_ = 0, p1_ = 0;  // profile range (phi for sphere and torus)
  V3f axisNormal_;          // the z axis as a camera-space normal
};

/// Patel and Hubbold's swept sphere: a sphere of radius r0 at c0 swept to
/// radius r1 at c1 (a capsule when r0 = r1), as the quadrics that make it,
/// each with its object-space frame (a point p of the quadric is at
/// p * frame): the cap of the first sphere, the cone tangent to both (a
/// hyperboloid through two circles), the cap of the second. One sphere when
/// one contains the other. Their circles meet where the cone touches the
/// spheres, tangent planes continuous.
struct QuadricPiece {
  QuadricParams q;
  M44d frame;
};
std::vector<QuadricPiece> sweptSphere(const V3d& c0, double r0, const V3d& c1, double r1);

}  // namespace spangle
