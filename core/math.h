#pragma once
/// \file
/// Math types of spangle: Imath's, with a few helpers. Transforms are composed
/// in double (M44d) and geometry is moved to camera space before dicing.

#include <Imath/ImathBox.h>
#include <Imath/ImathColor.h>
#include <Imath/ImathMatrix.h>
#include <Imath/ImathVec.h>

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace spangle {

using V2f = Imath::V2f;
using V3f = Imath::V3f;
using V3d = Imath::V3d;
using V2d = Imath::V2d;
using M44d = Imath::M44d;
using M44f = Imath::M44f;
using Box2f = Imath::Box2f;
using Box3f = Imath::Box3f;
using C3f = Imath::C3f;

constexpr double kPi = 3.14159265358979323846;

inline double radians(double deg) { return deg * (kPi / 180.0); }
inline double degrees(double rad) { return rad * (180.0 / kPi); }

/// Point transform (row vectors, as RIB and Imath).
inline V3f xformPoint(const M44d& m, const V3f& p) {
  V3d q;
  m.multVecMatrix(V3d(p.x, p.y, p.z), q);
  return V3f(float(q.x), float(q.y), float(q.z));
}
/// Direction transform (no translation).
inline V3f xformVector(const M44d& m, const V3f& v) {
  V3d q;
  m.multDirMatrix(V3d(v.x, v.y, v.z), q);
  return V3f(float(q.x), float(q.y), float(q.z));
}
/// Point transform in double (RIB numbers stay double until camera space).
inline V3d xformPointD(const M44d& m, const V3d& p) {
  V3d q;
  m.multVecMatrix(p, q);
  return q;
}
inline V3d xformVectorD(const M44d& m, const V3d& v) {
  V3d q;
  m.multDirMatrix(v, q);
  return q;
}
inline V3f toFloat(const V3d& p) { return V3f(float(p.x), float(p.y), float(p.z)); }
/// Normal transform: by the inverse transpose, given the inverse.
inline V3f xformNormal(const M44d& inverse, const V3d& n) {
  const M44d& m = inverse;
  double x = m[0][0] * n.x + m[0][1] * n.y + m[0][2] * n.z;
  double y = m[1][0] * n.x + m[1][1] * n.y + m[1][2] * n.z;
  double z = m[2][0] * n.x + m[2][1] * n.y + m[2][2] * n.z;
  return V3f(float(x), float(y), float(z));
}

/// A transform's scale, two ways for two jobs: maxStretch bounds how far a
/// length can grow (a displacement bound must hold in every direction);
/// meanStretch is the typical growth (the geometric mean of the singular
/// values, the cube root of the volume scale), for widths given in object
/// space (points, curves), which have one size whatever the direction.
///
/// The largest singular value of the 3x3 (linear) part of m: how much it
/// can stretch a length. From the largest eigenvalue of A^T A (symmetric,
/// closed form after Smith, "Eigenvalues of a symmetric 3x3 matrix", 1961).
inline double maxStretch(const M44d& m) {
  double a[3][3];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      a[i][j] = 0;
      for (int k = 0; k < 3; ++k) a[i][j] += m[i][k] * m[j][k];  // rows are the images of the axes
    }
  const double p1 = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
  const double q = (a[0][0] + a[1][1] + a[2][2]) / 3;
  if (p1 <= 1e-300 * (q * q + 1e-300)) return std::sqrt(std::max({a[0][0], a[1][1], a[2][2], 0.0}));
  const double p2 = (a[0][0] - q) * (a[0][0] - q) + (a[1][1] - q) * (a[1][1] - q) + (a[2][2] - q) * (a[2][2] - q) + 2 * p1;
  const double p = std::sqrt(p2 / 6);
  double b[3][3];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) b[i][j] = (a[i][j] - (i == j ? q : 0)) / p;
  const double detB = b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1]) - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0]) +
                      b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]);
  const double r = std::clamp(detB / 2, -1.0, 1.0);
  const double phi = std::acos(r) / 3;
  return std::sqrt(std::max(0.0, q + 2 * p * std::cos(phi)));
}

/// The cube root of |det| of the 3x3 (linear) part of m (see maxStretch).
inline double meanStretch(const M44d& m) {
  const double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                     m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                     m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  return std::cbrt(std::abs(det));
}

inline bool isFinite(const V3f& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}
inline bool isFinite(const C3f& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

/// Unit vector, or `fallback` when v is (nearly) zero or not finite.
inline V3f normalizeOr(const V3f& v, const V3f& fallback) {
  float l2 = v.length2();
  if (!(l2 > 1e-30f) || !std::isfinite(l2)) return fallback;
  return v / std::sqrt(l2);
}

/// A 32-bit finalizer (after Murmur3's fmix32): the hash behind jitter,
/// so patterns depend on what they are for, never on timing.
inline uint32_t mix32(uint32_t h) {
  h ^= h >> 16;
  h *= 0x85ebca6bu;
  h ^= h >> 13;
  h *= 0xc2b2ae35u;
  h ^= h >> 16;
  return h;
}

/// A coordinate system against camera space, as the plugin ABI hands it to
/// shaders: 16 floats each way, row-major, a point p maps to p * M.
struct SpaceXform {
  float toCamera[16];
  float fromCamera[16];
  SpaceXform() : SpaceXform(M44d()) {}
  explicit SpaceXform(const M44d& toCam) {
    const M44d from = toCam.inverse();
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) {
        toCamera[r * 4 + c] = float(toCam[r][c]);
        fromCamera[r * 4 + c] = float(from[r][c]);
      }
  }
};

}  // namespace spangle
