#include "dicing/quadrics.h"

#include <cmath>
#include <cstring>
#include <limits>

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
    case QuadricKind::Torus: {
      // The profile circle's arc, moved by whole turns near zero and at
      // most one turn long (the same surface; an angle of 1e9 degrees
      // made the bound's search for turning points loop for ever).
      double lo = radians(a[2]), hi = radians(a[3]);
      if (!std::isfinite(lo) || !std::isfinite(hi)) lo = 0, hi = 2 * kPi;
      const double m = std::min(lo, hi);
      const double shift = std::abs(m) > 4 * kPi ? 2 * kPi * std::floor(m / (2 * kPi)) : 0.0;
      lo -= shift, hi -= shift;
      if (std::abs(hi - lo) > 2 * kPi) hi = lo + (hi > lo ? 2 * kPi : -2 * kPi);
      p0_ = lo, p1_ = hi;
      thetamax_ = radians(a[4]);
      break;
    }
  }
  // A sweep of more than a turn is a turn (RISpec's angles are at most 360
  // degrees either way).
  if (!std::isfinite(thetamax_)) thetamax_ = 2 * kPi;
  thetamax_ = std::clamp(thetamax_, -2 * kPi, 2 * kPi);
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

namespace {

/// cos and sin of an angle, remembered per thread: a grid's rows share their
/// angles (every row of a quadric's grid has the same u, a row one v), so
/// most lookups hit and cost a hash instead of a sincos. The values are
/// those of std::cos/std::sin, bit for bit.
struct SinCosCache {
  struct Entry {
    double a = std::numeric_limits<double>::quiet_NaN(), c = 1, s = 0;
  };
  Entry e[128];
  void get(double a, double& c, double& s) {
    uint64_t b;
    std::memcpy(&b, &a, 8);
    Entry& x = e[(b * 0x9e3779b97f4a7c15ull) >> 57];
    if (!(x.a == a) || std::signbit(x.a) != std::signbit(a)) x.a = a, x.c = std::cos(a), x.s = std::sin(a);
    c = x.c, s = x.s;
  }
};

SinCosCache& sinCos() {
  thread_local SinCosCache cache;
  return cache;
}

}  // namespace

void Quadric::evalObject(double u, double v, V3d& P, V3d& du, V3d& dv) const {
  const double* a = q_.a;
  // On a full revolution the seam u = 1 is the same curve as u = 0: the same
  // bits, or the seam would leave pinholes.
  double th = (u >= 1.0 && std::abs(thetamax_) >= 2 * kPi - 1e-9) ? 0.0 : u * thetamax_;
  SinCosCache& sc = sinCos();
  double ct, st;
  sc.get(th, ct, st);
  double tm = thetamax_;
  switch (q_.kind) {
    case QuadricKind::Sphere: {
      double r = std::abs(a[0]), dphi = p1_ - p0_, ph = p0_ + v * dphi;
      double cp, sp;
      sc.get(ph, cp, sp);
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
      double cp, sp;
      sc.get(ph, cp, sp);
      const double w = R + r * cp;
      P = V3d(w * ct, w * st, r * sp);
      du = V3d(-w * st, w * ct, 0) * tm;
      dv = V3d(-r * sp * ct, -r * sp * st, r * cp) * dphi;
      break;
    }
  }
}

namespace {

/// Extremes of cos and sin over the angle interval [a, b].
void arcRange(double a, double b, double& cmin, double& cmax, double& smin, double& smax) {
  if (a > b) std::swap(a, b);
  cmin = std::min(std::cos(a), std::cos(b)), cmax = std::max(std::cos(a), std::cos(b));
  smin = std::min(std::sin(a), std::sin(b)), smax = std::max(std::sin(a), std::sin(b));
  if (!(b - a < 2 * kPi)) {
    cmin = smin = -1, cmax = smax = 1;
    return;
  }
  // Quarter turns k pi / 2 inside the interval (at most four).
  const double k0 = std::ceil(a / (kPi / 2));
  for (double k = k0; k * (kPi / 2) <= b && k < k0 + 5; k += 1) {
    const int q = ((int(k) % 4) + 4) % 4;
    if (q == 0) cmax = 1;
    if (q == 1) smax = 1;
    if (q == 2) cmin = -1;
    if (q == 3) smin = -1;
  }
}


}  // namespace

Box3f Quadric::bound(double u0, double u1, double v0, double v1) const {
  if (q_.kind == QuadricKind::Hyperboloid) return Surface::bound(u0, u1, v0, v1);
  const double* a = q_.a;
  const double th0 = std::min(u0, u1) * thetamax_, th1 = std::max(u0, u1) * thetamax_;
  const double ta = std::min(th0, th1), tb = std::max(th0, th1);
  // A camera coordinate is w = A x + B y + C z + D of the object-space
  // point (rho cos theta, rho sin theta, z), that is rho R cos(theta - alpha)
  // + C z + D. For each end of the range of cos(theta - alpha) over the
  // angles, the extremes over the profile are at its ends or where it turns.
  auto extremes = [&](double A, double B, double C, double D, double& lo, double& hi) {
    const double R = std::hypot(A, B), al = std::atan2(B, A);
    double cmin, cmax, smin, smax;
    arcRange(ta - al, tb - al, cmin, cmax, smin, smax);
    lo = 1e300, hi = -1e300;
    auto take = [&](double w) { lo = std::min(lo, w), hi = std::max(hi, w); };
    for (double cc : {cmin, cmax}) {
      const double k = R * cc;  // w = rho k + C z + D
      switch (q_.kind) {
        case QuadricKind::Sphere:
        case QuadricKind::Torus: {
          const bool sphere = q_.kind == QuadricKind::Sphere;
          const double R0 = sphere ? 0 : a[0], r = sphere ? std::abs(a[0]) : a[1];
          const double p0 = p0_ + v0 * (p1_ - p0_), p1 = p0_ + v1 * (p1_ - p0_);
          const double plo = std::min(p0, p1), phi = std::max(p0, p1);
          // rho = R0 + r cos(phi), z = r sin(phi): w = R0 k + r (k cos + C sin) + D.
          auto at = [&](double f) { take(R0 * k + r * (k * std::cos(f) + C * std::sin(f)) + D); };
          at(plo), at(phi);
          const double beta = std::atan2(C, k);
          const double f0 = beta + kPi * std::ceil((plo - beta) / kPi);
          for (int n = 0; n < 3 && f0 + n * kPi <= phi; ++n) at(f0 + n * kPi);  // the arc is at most a turn
          break;
        }
        case QuadricKind::Cylinder:
          for (double v : {v0, v1}) take(a[0] * k + C * (a[1] + v * (a[2] - a[1])) + D);
          break;
        case QuadricKind::Cone:
          for (double v : {v0, v1}) take(a[1] * (1 - v) * k + C * v * a[0] + D);
          break;
        case QuadricKind::Disk:
          for (double v : {v0, v1}) take(a[1] * (1 - v) * k + C * a[0] + D);
          break;
        case QuadricKind::Paraboloid: {
          // rho = m sqrt(z), z linear in v: w = m k sqrt(z) + C z + D.
          const double zmax = a[2], m = zmax != 0 ? a[0] / std::sqrt(std::abs(zmax)) : 0;
          auto at = [&](double z) { take(m * k * std::sqrt(std::max(z / (zmax < 0 ? -1 : 1), 0.0)) + C * z + D); };
          const double z0 = a[1] + v0 * (a[2] - a[1]), z1 = a[1] + v1 * (a[2] - a[1]);
          at(z0), at(z1);
          if (C != 0 && zmax > 0) {
            const double sq = -m * k / (2 * C);
            if (sq > 0 && sq * sq >= std::min(z0, z1) && sq * sq <= std::max(z0, z1)) at(sq * sq);
          }
          break;
        }
        case QuadricKind::Hyperboloid: break;
      }
    }
  };
  // Row-vector convention: camera = object * M.
  const M44d& M = toCamera_;
  double lo[3], hi[3];
  for (int c = 0; c < 3; ++c) extremes(M[0][c], M[1][c], M[2][c], M[3][c], lo[c], hi[c]);
  Box3f b;
  b.min = V3f(float(lo[0]), float(lo[1]), float(lo[2]));
  b.max = V3f(float(hi[0]), float(hi[1]), float(hi[2]));
  // Float rounding of the points diced later.
  const float pad = 1e-6f * std::max({std::abs(b.min.x), std::abs(b.max.x), std::abs(b.min.y), std::abs(b.max.y),
                                      std::abs(b.min.z), std::abs(b.max.z)}) + 1e-7f;
  b.min -= V3f(pad), b.max += V3f(pad);
  return b;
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

std::vector<QuadricPiece> sweptSphere(const V3d& c0, double r0, const V3d& c1, double r1) {
  r0 = std::abs(r0), r1 = std::abs(r1);
  const V3d d = c1 - c0;
  const double L = d.length();
  auto sphereAt = [](const V3d& c, double r) {
    QuadricPiece p;
    p.q.kind = QuadricKind::Sphere;
    p.q.a[0] = r, p.q.a[1] = -r, p.q.a[2] = r, p.q.a[3] = 360;
    p.frame.setTranslation(c);
    return std::vector<QuadricPiece>{p};
  };
  if (!(L > 1e-12 * std::max({r0, r1, 1.0})) || std::abs(r1 - r0) >= L)
    return r0 >= r1 ? sphereAt(c0, r0) : sphereAt(c1, r1);
  // A right-handed frame with z along the axis.
  const V3d a = d / L;
  const V3d helper = std::abs(a.x) < 0.9 ? V3d(1, 0, 0) : V3d(0, 1, 0);
  const V3d e1 = (helper - a * helper.dot(a)).normalized(), e2 = a.cross(e1);
  M44d frame(e1.x, e1.y, e1.z, 0, e2.x, e2.y, e2.z, 0, a.x, a.y, a.z, 0, c0.x, c0.y, c0.z, 1);
  // The cone touches both spheres where their normal makes the angle t with
  // the axis: cos t = (r0 - r1) / L.
  const double ct = (r0 - r1) / L, st = std::sqrt(std::max(0.0, 1 - ct * ct));
  std::vector<QuadricPiece> out(3);
  out[0].q.kind = QuadricKind::Sphere;
  out[0].q.a[0] = r0, out[0].q.a[1] = -r0, out[0].q.a[2] = r0 * ct, out[0].q.a[3] = 360;
  out[0].frame = frame;
  out[1].q.kind = QuadricKind::Hyperboloid;
  const double h[7] = {r0 * st, 0, r0 * ct, r1 * st, 0, L + r1 * ct, 360};
  std::copy(h, h + 7, out[1].q.a);
  out[1].frame = frame;
  out[2].q.kind = QuadricKind::Sphere;
  out[2].q.a[0] = r1, out[2].q.a[1] = r1 * ct, out[2].q.a[2] = r1, out[2].q.a[3] = 360;
  M44d up;
  up.setTranslation(V3d(0, 0, L));
  out[2].frame = up * frame;
  return out;
}

}  // namespace spangle
