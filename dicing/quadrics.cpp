#include "dicing/quadrics.h"

namespace spangle {

Quadric::Quadric(const QuadricParams& q, const M44d& objectToCamera, std::shared_ptr<const Attributes> attrs,
                 bool flipNormals)
    : Surface(std::move(attrs), flipNormals), q_(q), toCamera_(objectToCamera) {
  const double* a = q_.a;
  switch (q_.kind) {
    case QuadricKind::Sphere: {
      double r = std::abs(a[0]);
      double zmin = std::clamp(std::min(a[1], a[2]), -r, r), zmax = std::clamp(std::max(a[1], a[2]), -r, r);
      p0_ = r > 0 ? std::asin(zmin / r) : 0;
      p1_ = r > 0 ? std::asin(zmax / r) : 0;
      thetamax_ = radians(a[3]);
      break;
    }
    case QuadricKind::Cylinder:
    case QuadricKind::Paraboloid: thetamax_ = radians(a[3]); break;
    case QuadricKind::Cone:
    case QuadricKind::Disk: thetamax_ = radians(a[2]); break;
    case QuadricKind::Hyperboloid: thetamax_ = radians(a[6]); break;
    case QuadricKind::Torus:
      p0_ = radians(a[2]);
      p1_ = radians(a[3]);
      thetamax_ = radians(a[4]);
      break;
  }
  // Normals transform by the inverse transpose (row vectors: n M^-T).
  V3d axis;
  toCamera_.inverse().transposed().multDirMatrix(V3d(0, 0, 1), axis);
  axisNormal_ = axis.length2() > 0 ? V3f(axis.normalized()) : V3f(0.f);
}

const char* Quadric::typeName() const {
  switch (q_.kind) {
    case QuadricKind::Sphere: return "sphere";
    case QuadricKind::Cylinder: return "cylinder";
    case QuadricKind::Cone: return "cone";
    case QuadricKind::Disk: return "disk";
    case QuadricKind::Paraboloid: return "paraboloid";
    case QuadricKind::Hyperboloid: return "hyperboloid";
    case QuadricKind::Torus: return "torus";
  }
  return "quadric";
}

void Quadric::evalObject(double u, double v, V3d& P, V3d& du, V3d& dv) const {
  const double* a = q_.a;
  // On a full revolution the seam u = 1 is the same curve as u = 0: the same
  // bits, or the seam would leave pinholes.
  double th = (u >= 1.0 && std::abs(thetamax_) >= 2 * kPi - 1e-9) ? 0.0 : u * thetamax_;
  double ct = std::cos(th), st = std::sin(th);
  double tm = thetamax_;
  switch (q_.kind) {
    case QuadricKind::Sphere: {
      double r = std::abs(a[0]), dphi = p1_ - p0_, ph = p0_ + v * dphi;
      double cp = std::cos(ph), sp = std::sin(ph);
      P = V3d(r * ct * cp, r * st * cp, r * sp);
      du = V3d(-r * st * cp, r * ct * cp, 0) * tm;
      dv = V3d(-r * ct * sp, -r * st * sp, r * cp) * dphi;
      break;
    }
    case QuadricKind::Cylinder: {
      double r = a[0], z = a[1] + v * (a[2] - a[1]);
      P = V3d(r * ct, r * st, z);
      du = V3d(-r * st, r * ct, 0) * tm;
      dv = V3d(0, 0, a[2] - a[1]);
      break;
    }
    case QuadricKind::Cone: {
      double h = a[0], r = a[1], rr = r * (1 - v);
      P = V3d(rr * ct, rr * st, v * h);
      du = V3d(-rr * st, rr * ct, 0) * tm;
      dv = V3d(-r * ct, -r * st, h);
      break;
    }
    case QuadricKind::Disk: {
      double h = a[0], r = a[1], rr = r * (1 - v);
      P = V3d(rr * ct, rr * st, h);
      du = V3d(-rr * st, rr * ct, 0) * tm;
      dv = V3d(-r * ct, -r * st, 0);
      break;
    }
    case QuadricKind::Paraboloid: {
      double rmax = a[0], zmin = a[1], zmax = a[2], dz = zmax - zmin;
      double z = zmin + v * dz;
      double k = zmax != 0 ? z / zmax : 0;
      double r = rmax * std::sqrt(std::max(k, 0.0));
      double drdz = (zmax != 0 && k > 1e-12) ? rmax / (2 * std::sqrt(k) * zmax) : 0;
      P = V3d(r * ct, r * st, z);
      du = V3d(-r * st, r * ct, 0) * tm;
      dv = V3d(drdz * ct, drdz * st, 1) * dz;
      break;
    }
    case QuadricKind::Hyperboloid: {
      V3d p1(a[0], a[1], a[2]), p2(a[3], a[4], a[5]), d = p2 - p1, p = p1 + d * v;
      P = V3d(p.x * ct - p.y * st, p.x * st + p.y * ct, p.z);
      du = V3d(-p.x * st - p.y * ct, p.x * ct - p.y * st, 0) * tm;
      dv = V3d(d.x * ct - d.y * st, d.x * st + d.y * ct, d.z);
      break;
    }
    case QuadricKind::Torus: {
      // A full turn of the tube closes on itself too.
      double R = a[0], r = a[1], dphi = p1_ - p0_;
      double ph = (v >= 1.0 && std::abs(dphi) >= 2 * kPi - 1e-9) ? p0_ : p0_ + v * dphi;
      double cp = std::cos(ph), sp = std::sin(ph), w = R + r * cp;
      P = V3d(w * ct, w * st, r * sp);
      du = V3d(-w * st, w * ct, 0) * tm;
      dv = V3d(-r * sp * ct, -r * sp * st, r * cp) * dphi;
      break;
    }
  }
}

void Quadric::eval(double u, double v, V3f& P, V3f& dPdu, V3f& dPdv) const {
  V3d p, du, dv, q;
  evalObject(u, v, p, du, dv);
  toCamera_.multVecMatrix(p, q);
  P = V3f(float(q.x), float(q.y), float(q.z));
  toCamera_.multDirMatrix(du, q);
  dPdu = V3f(float(q.x), float(q.y), float(q.z));
  toCamera_.multDirMatrix(dv, q);
  dPdv = V3f(float(q.x), float(q.y), float(q.z));
}

}  // namespace spangle
