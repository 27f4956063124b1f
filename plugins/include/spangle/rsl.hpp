// spangle shader SDK: the functions of RenderMan Shading Language (RISpec 3.2
// section 15) for C++ shaders. Shaders compiled from RSL call these very
// functions, so a C++ shader and an RSL one computing the same thing give
// the same numbers: one noise, one spline, one set of colour spaces.
//
//   #include <spangle/rsl.hpp>
//   using namespace spangle::sdk;
//   float n = rsl::noise(V3f(p));            // [0, 1], RSL's noise(point)
//   C3f c = rsl::mix(C3f(1, 0, 0), C3f(0, 0, 1), rsl::smoothstep(0.2f, 0.8f, n));
#pragma once

#include "spangle/sdk.hpp"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>

namespace spangle {
namespace sdk {
inline namespace v1 {
namespace rsl {

constexpr float kPi = 3.14159265358979323846f;

// ------------------------------------------------------------------ math

inline float radians(float d) { return d * (kPi / 180.f); }
inline float degrees(float r) { return r * (180.f / kPi); }
inline float sign(float x) { return x > 0.f ? 1.f : x < 0.f ? -1.f : 0.f; }
/// RSL's mod: a - b * floor(a / b) (the result has b's sign).
inline float mod(float a, float b) { return b != 0.f ? a - b * std::floor(a / b) : 0.f; }
inline float clamp(float x, float lo, float hi) { return x < lo ? lo : x > hi ? hi : x; }
template <class T>
inline T clamp3(const T& x, const T& lo, const T& hi) {
  return T(clamp(x[0], lo[0], hi[0]), clamp(x[1], lo[1], hi[1]), clamp(x[2], lo[2], hi[2]));
}
inline float mix(float a, float b, float t) { return a * (1.f - t) + b * t; }
template <class T>
inline T mix(const T& a, const T& b, float t) {
  return a * (1.f - t) + b * t;
}
inline float step(float edge, float x) { return x < edge ? 0.f : 1.f; }
using spangle::sdk::smoothstep;
/// RSL's round: to the nearest whole number, halves away from zero.
inline float round(float x) { return std::round(x); }
inline float inversesqrt(float x) { return 1.f / std::sqrt(x); }

/// filterstep(edge, s, width): step() box-filtered over [s - w/2, s + w/2].
inline float filterstep(float edge, float s, float width) {
  if (!(width > 0.f)) return step(edge, s);
  const float lo = s - 0.5f * width, hi = s + 0.5f * width;
  if (edge <= lo) return 1.f;
  if (edge >= hi) return 0.f;
  return (hi - edge) / width;
}
/// filterstep(edge, s1, s2): over the interval [s1, s2].
inline float filterstep2(float edge, float s1, float s2) {
  if (s2 < s1) std::swap(s1, s2);
  return filterstep(edge, 0.5f * (s1 + s2), s2 - s1);
}

// ----------------------------------------------------------------- noise

namespace detail {
inline uint32_t hash3(int i, int j, int k) {
  uint32_t h = uint32_t(i) * 0x8da6b343u ^ uint32_t(j) * 0xd8163841u ^ uint32_t(k) * 0xcb1ab31fu;
  h ^= h >> 16;
  h *= 0x7feb352du;
  h ^= h >> 15;
  h *= 0x846ca68bu;
  h ^= h >> 16;
  return h;
}
inline int wrap(int i, int period) {
  if (period <= 0) return i;
  const int r = i % period;
  return r < 0 ? r + period : r;
}
/// unitNoise's gradient noise with the lattice repeating every period
/// (0: not at all) along each axis.
inline float gradient(const V3f& p, int px, int py, int pz) {
  auto grad = [](uint32_t h, float x, float y, float z) {
    const uint32_t c = h & 15u;
    const float u = c < 8u ? x : y;
    const float v = c < 4u ? y : (c == 12u || c == 14u) ? x : z;
    return ((c & 1u) ? -u : u) + ((c & 2u) ? -v : v);
  };
  const float fx = std::floor(p.x), fy = std::floor(p.y), fz = std::floor(p.z);
  const int xi = int(fx), yi = int(fy), zi = int(fz);
  const float x = p.x - fx, y = p.y - fy, z = p.z - fz;
  auto fade = [](float t) { return t * t * t * (t * (t * 6.f - 15.f) + 10.f); };
  const float u = fade(x), v = fade(y), w = fade(z);
  auto lerp = [](float a, float b, float t) { return a + (b - a) * t; };
  auto h = [&](int i, int j, int k) { return hash3(wrap(i, px), wrap(j, py), wrap(k, pz)); };
  const float n000 = grad(h(xi, yi, zi), x, y, z), n100 = grad(h(xi + 1, yi, zi), x - 1, y, z);
  const float n010 = grad(h(xi, yi + 1, zi), x, y - 1, z), n110 = grad(h(xi + 1, yi + 1, zi), x - 1, y - 1, z);
  const float n001 = grad(h(xi, yi, zi + 1), x, y, z - 1), n101 = grad(h(xi + 1, yi, zi + 1), x - 1, y, z - 1);
  const float n011 = grad(h(xi, yi + 1, zi + 1), x, y - 1, z - 1);
  const float n111 = grad(h(xi + 1, yi + 1, zi + 1), x - 1, y - 1, z - 1);
  const float n =
      lerp(lerp(lerp(n000, n100, u), lerp(n010, n110, u), v), lerp(lerp(n001, n101, u), lerp(n011, n111, u), v), w);
  return std::min(1.f, std::max(0.f, 0.5f + 0.35355339f * n));
}
/// Offsets that decorrelate the components of a triple noise, and the
/// dimensions a lower-dimensional noise leaves unused.
const V3f kOffsets[3] = {V3f(0.f), V3f(31.416f, 17.3f, 5.1f), V3f(-12.7f, 43.1f, -8.9f)};
constexpr float kUnused = 0.5f;  // off the lattice: every corner contributes
/// A fourth dimension: two 3-D noises at whole steps of t, blended.
inline float gradient4(const V3f& p, float t, int px, int py, int pz, int pt) {
  const float ft = std::floor(t);
  const int k = int(ft);
  const float f = t - ft, s = f * f * f * (f * (f * 6.f - 15.f) + 10.f);
  auto slice = [&](int kk) {
    const uint32_t h = hash3(wrap(kk, pt), 7, 13);
    const V3f off(float(h & 1023u) * 0.1234f, float((h >> 10) & 1023u) * 0.0917f, float((h >> 20) & 1023u) * 0.1571f);
    // Whole offsets where the lattice repeats, so the period holds.
    const V3f o = (px || py || pz) ? V3f(std::floor(off.x), std::floor(off.y), std::floor(off.z)) : off;
    return gradient(p + o, px, py, pz);
  };
  return slice(k) * (1.f - s) + slice(k + 1) * s;
}
}  // namespace detail

/// RSL's noise: smooth, deterministic, in [0, 1] (mean 0.5). noise(point)
/// is the SDK's unitNoise, bit for bit.
inline float noise(const V3f& p) { return detail::gradient(p, 0, 0, 0); }
inline float noise(float x) { return noise(V3f(x, detail::kUnused, detail::kUnused)); }
inline float noise(float x, float y) { return noise(V3f(x, y, detail::kUnused)); }
inline float noise(const V3f& p, float t) { return detail::gradient4(p, t, 0, 0, 0, 0); }
/// Component c (0..2) of a triple-valued noise.
inline float noiseComp(const V3f& p, int c) { return noise(p + detail::kOffsets[c]); }
inline float noiseComp(const V3f& p, float t, int c) { return noise(p + detail::kOffsets[c], t); }

/// pnoise: noise repeating with the given periods (rounded to whole numbers;
/// a period below 1 does not repeat).
inline int period(float p) { return p >= 1.f ? int(std::lround(p)) : 0; }
inline float pnoise(const V3f& p, const V3f& per) {
  return detail::gradient(p, period(per.x), period(per.y), period(per.z));
}
inline float pnoise(float x, float per) {
  return detail::gradient(V3f(x, detail::kUnused, detail::kUnused), period(per), 0, 0);
}
inline float pnoise(float x, float y, float px, float py) {
  return detail::gradient(V3f(x, y, detail::kUnused), period(px), period(py), 0);
}
inline float pnoise(const V3f& p, float t, const V3f& per, float pt) {
  return detail::gradient4(p, t, period(per.x), period(per.y), period(per.z), period(pt));
}

/// cellnoise: constant over each unit cell of the lattice, in [0, 1).
inline float cellnoise(const V3f& p, float t = 0.f, int c = 0) {
  uint32_t h = detail::hash3(int(std::floor(p.x)), int(std::floor(p.y)), int(std::floor(p.z)));
  h ^= detail::hash3(int(std::floor(t)), c * 7919 + 1, 104729);
  h ^= h >> 16;
  h *= 0x7feb352du;
  h ^= h >> 15;
  return float(h >> 8) * (1.f / 16777216.f);
}

/// fBm (Perlin's turbulence without the absolute value): signed noise
/// summed over `octaves`, each `lacunarity` times finer and `gain` times
/// weaker; in about [-1, 1].
inline float fbm(V3f p, int octaves, float lacunarity = 2.f, float gain = 0.5f) {
  float sum = 0.f, amp = 1.f;
  for (int o = 0; o < octaves; ++o) {
    sum += amp * (2.f * noise(p) - 1.f);
    amp *= gain;
    p *= lacunarity;
  }
  return sum;
}
/// turbulence: the same with |signed noise|, in about [0, 2].
inline float turbulence(V3f p, int octaves, float lacunarity = 2.f, float gain = 0.5f) {
  float sum = 0.f, amp = 1.f;
  for (int o = 0; o < octaves; ++o) {
    sum += amp * std::abs(2.f * noise(p) - 1.f);
    amp *= gain;
    p *= lacunarity;
  }
  return sum;
}

// ---------------------------------------------------------------- spline

enum class Basis { CatmullRom, BSpline, Bezier, Hermite, Power, Linear };
/// The basis by its RSL name ("catmull-rom", "b-spline", "bezier",
/// "hermite", "power", "linear"); false if unknown.
inline bool basisFromName(const char* name, Basis& b) {
  struct {
    const char* n;
    Basis b;
  } names[] = {{"catmull-rom", Basis::CatmullRom}, {"catrom", Basis::CatmullRom}, {"b-spline", Basis::BSpline},
               {"bspline", Basis::BSpline},        {"bezier", Basis::Bezier},       {"hermite", Basis::Hermite},
               {"power", Basis::Power},            {"linear", Basis::Linear}};
  for (auto& e : names)
    if (std::strcmp(name, e.n) == 0) return b = e.b, true;
  return false;
}

/// spline(basis, t, knots): RSL's spline over `count` knots of `stride`
/// floats each (1 for floats, 3 for triples), into out[stride]. t in [0, 1]
/// spans the curve's segments (a cubic basis uses knots 1..count-2 as the
/// segment ends, as RSL does; linear interpolates every knot).
inline void spline(Basis basis, float t, const float* knots, int count, int stride, float* out) {
  t = clamp(t, 0.f, 1.f);
  if (basis == Basis::Linear) {
    if (count < 2) {
      for (int c = 0; c < stride; ++c) out[c] = count ? knots[c] : 0.f;
      return;
    }
    // RSL's linear spline, like the cubic ones, passes through knots
    // 1..count-2 (the end knots are not reached).
    const int segs = count - 3 > 0 ? count - 3 : 1;
    const int first = count - 3 > 0 ? 1 : 0;
    float x = t * float(segs);
    int s = int(x);
    if (s >= segs) s = segs - 1;
    const float f = x - float(s);
    const int k0 = first + s, k1 = std::min(k0 + 1, count - 1);
    for (int c = 0; c < stride; ++c) out[c] = knots[k0 * stride + c] * (1.f - f) + knots[k1 * stride + c] * f;
    return;
  }
  // Cubic bases: segments of 4 knots, stepping by the basis's step.
  float M[4][4];
  int stepBy = 1;
  switch (basis) {
    case Basis::CatmullRom: {
      const float m[4][4] = {{-0.5f, 1.5f, -1.5f, 0.5f}, {1.f, -2.5f, 2.f, -0.5f}, {-0.5f, 0.f, 0.5f, 0.f}, {0.f, 1.f, 0.f, 0.f}};
      std::memcpy(M, m, sizeof M);
      break;
    }
    case Basis::BSpline: {
      const float m[4][4] = {{-1.f / 6, 3.f / 6, -3.f / 6, 1.f / 6},
                             {3.f / 6, -6.f / 6, 3.f / 6, 0.f},
                             {-3.f / 6, 0.f, 3.f / 6, 0.f},
                             {1.f / 6, 4.f / 6, 1.f / 6, 0.f}};
      std::memcpy(M, m, sizeof M);
      break;
    }
    case Basis::Bezier: {
      const float m[4][4] = {{-1.f, 3.f, -3.f, 1.f}, {3.f, -6.f, 3.f, 0.f}, {-3.f, 3.f, 0.f, 0.f}, {1.f, 0.f, 0.f, 0.f}};
      std::memcpy(M, m, sizeof M);
      stepBy = 3;
      break;
    }
    case Basis::Hermite: {
      const float m[4][4] = {{2.f, 1.f, -2.f, 1.f}, {-3.f, -2.f, 3.f, -1.f}, {0.f, 1.f, 0.f, 0.f}, {1.f, 0.f, 0.f, 0.f}};
      std::memcpy(M, m, sizeof M);
      stepBy = 2;
      break;
    }
    default: {
      const float m[4][4] = {{0.f, 0.f, 0.f, 1.f}, {0.f, 0.f, 1.f, 0.f}, {0.f, 1.f, 0.f, 0.f}, {1.f, 0.f, 0.f, 0.f}};
      std::memcpy(M, m, sizeof M);
      stepBy = 4;
      break;
    }
  }
  if (count < 4) {
    for (int c = 0; c < stride; ++c) out[c] = count ? knots[c] : 0.f;
    return;
  }
  const int segs = (count - 4) / stepBy + 1;
  float x = t * float(segs);
  int s = int(x);
  if (s >= segs) s = segs - 1;
  const float u = x - float(s);
  const float u2 = u * u, u3 = u2 * u;
  const float w[4] = {u3 * M[0][0] + u2 * M[1][0] + u * M[2][0] + M[3][0], u3 * M[0][1] + u2 * M[1][1] + u * M[2][1] + M[3][1],
                      u3 * M[0][2] + u2 * M[1][2] + u * M[2][2] + M[3][2], u3 * M[0][3] + u2 * M[1][3] + u * M[2][3] + M[3][3]};
  const int k = s * stepBy;
  for (int c = 0; c < stride; ++c) {
    float v = 0.f;
    for (int j = 0; j < 4; ++j) v += w[j] * knots[(k + j) * stride + c];
    out[c] = v;
  }
}

// ------------------------------------------------------------ geometry

inline V3f faceforward(const V3f& n, const V3f& i, const V3f& nref) { return i.dot(nref) < 0.f ? n : -n; }
inline V3f faceforward(const V3f& n, const V3f& i) { return faceforward(n, i, n); }
inline V3f reflect(const V3f& i, const V3f& n) { return i - 2.f * i.dot(n) * n; }
/// refract(I, N, eta): the refracted direction, or 0 at total internal
/// reflection (I and N unit, eta the ratio of indices).
inline V3f refract(const V3f& i, const V3f& n, float eta) {
  const float idotn = i.dot(n);
  const float k = 1.f - eta * eta * (1.f - idotn * idotn);
  return k < 0.f ? V3f(0.f) : eta * i - (eta * idotn + std::sqrt(k)) * n;
}
/// fresnel(I, N, eta, Kr, Kt[, R, T]): reflection and transmission
/// coefficients of a dielectric (I, N unit; eta = n1 / n2, as refract's).
inline void fresnel(const V3f& i, const V3f& n, float eta, float& kr, float& kt, V3f* r = nullptr, V3f* t = nullptr) {
  const float c = -i.dot(n);
  const float g2 = 1.f / (eta * eta) - 1.f + c * c;
  if (g2 < 0.f) {
    kr = 1.f, kt = 0.f;  // total internal reflection
  } else {
    const float g = std::sqrt(g2);
    const float a = (g - c) / (g + c), b = (c * (g + c) - 1.f) / (c * (g - c) + 1.f);
    kr = 0.5f * a * a * (1.f + b * b);
    kr = clamp(kr, 0.f, 1.f);
    kt = 1.f - kr;
  }
  if (r) *r = reflect(i, n);
  if (t) *t = refract(i, n, eta);
}
/// ptlined(p0, p1, q): the distance from q to the segment p0 p1.
inline float ptlined(const V3f& a, const V3f& b, const V3f& q) {
  const V3f d = b - a;
  const float l2 = d.length2();
  const float t = l2 > 0.f ? clamp((q - a).dot(d) / l2, 0.f, 1.f) : 0.f;
  return (a + t * d - q).length();
}
/// rotate(q, angle, p0, p1): q rotated by angle (radians) about the axis p0 p1.
inline V3f rotate(const V3f& q, float angle, const V3f& a, const V3f& b) {
  const V3f axis = unit(b - a, V3f(0, 0, 1));
  const V3f p = q - a;
  const float c = std::cos(angle), s = std::sin(angle);
  return a + p * c + axis.cross(p) * s + axis * (axis.dot(p) * (1.f - c));
}

// --------------------------------------------------------------- colour

/// RSL's colour spaces: "rgb", "hsv", "hsl", "xyz" (CIE, Rec.709 white),
/// "xyY", "YIQ". toRgb converts a colour given in `space`; fromRgb the
/// other way. False if the space is unknown.
inline bool toRgb(const char* space, const C3f& c, C3f& out) {
  const std::string s = space;
  if (s == "rgb" || s == "RGB" || s.empty()) return out = c, true;
  if (s == "hsv" || s == "hsl") {
    const float h = mod(c[0], 1.f) * 6.f, sat = c[1];
    float v;
    if (s == "hsv") v = c[2];
    else v = c[2] <= 0.5f ? c[2] * (1.f + sat) : c[2] + sat - c[2] * sat;  // hsl: the largest component
    const float m = s == "hsv" ? v * (1.f - sat) : 2.f * c[2] - v;
    const int i = int(std::floor(h)) % 6;
    const float f = h - std::floor(h);
    const float up = m + (v - m) * f, down = v - (v - m) * f;
    switch (i) {
      case 0: out = C3f(v, up, m); break;
      case 1: out = C3f(down, v, m); break;
      case 2: out = C3f(m, v, up); break;
      case 3: out = C3f(m, down, v); break;
      case 4: out = C3f(up, m, v); break;
      default: out = C3f(v, m, down); break;
    }
    if (sat <= 0.f) out = C3f(s == "hsv" ? c[2] : c[2]);
    return true;
  }
  if (s == "xyz" || s == "XYZ") {
    out = C3f(3.2404542f * c[0] - 1.5371385f * c[1] - 0.4985314f * c[2],
              -0.9692660f * c[0] + 1.8760108f * c[1] + 0.0415560f * c[2],
              0.0556434f * c[0] - 0.2040259f * c[1] + 1.0572252f * c[2]);
    return true;
  }
  if (s == "xyY") {
    const float y = c[1] > 0.f ? c[1] : 1e-12f;
    return toRgb("xyz", C3f(c[0] * c[2] / y, c[2], (1.f - c[0] - c[1]) * c[2] / y), out);
  }
  if (s == "YIQ") {
    out = C3f(c[0] + 0.9562f * c[1] + 0.6210f * c[2], c[0] - 0.2717f * c[1] - 0.6485f * c[2],
              c[0] - 1.1053f * c[1] + 1.7020f * c[2]);
    return true;
  }
  return false;
}
inline bool fromRgb(const char* space, const C3f& c, C3f& out) {
  const std::string s = space;
  if (s == "rgb" || s == "RGB" || s.empty()) return out = c, true;
  if (s == "hsv" || s == "hsl") {
    const float mx = std::max({c[0], c[1], c[2]}), mn = std::min({c[0], c[1], c[2]}), d = mx - mn;
    float h = 0.f;
    if (d > 0.f) {
      if (mx == c[0]) h = mod((c[1] - c[2]) / d, 6.f);
      else if (mx == c[1]) h = (c[2] - c[0]) / d + 2.f;
      else h = (c[0] - c[1]) / d + 4.f;
      h /= 6.f;
    }
    if (s == "hsv") return out = C3f(h, mx > 0.f ? d / mx : 0.f, mx), true;
    const float l = 0.5f * (mx + mn);
    const float sat = d > 0.f ? (l <= 0.5f ? d / (mx + mn) : d / (2.f - mx - mn)) : 0.f;
    return out = C3f(h, sat, l), true;
  }
  if (s == "xyz" || s == "XYZ") {
    out = C3f(0.4124564f * c[0] + 0.3575761f * c[1] + 0.1804375f * c[2],
              0.2126729f * c[0] + 0.7151522f * c[1] + 0.0721750f * c[2],
              0.0193339f * c[0] + 0.1191920f * c[1] + 0.9503041f * c[2]);
    return true;
  }
  if (s == "xyY") {
    C3f x;
    fromRgb("xyz", c, x);
    const float sum = x[0] + x[1] + x[2];
    out = sum > 0.f ? C3f(x[0] / sum, x[1] / sum, x[1]) : C3f(0.3127f, 0.329f, 0.f);
    return true;
  }
  if (s == "YIQ") {
    out = C3f(0.299f * c[0] + 0.587f * c[1] + 0.114f * c[2], 0.596f * c[0] - 0.274f * c[1] - 0.322f * c[2],
              0.211f * c[0] - 0.523f * c[1] + 0.312f * c[2]);
    return true;
  }
  return false;
}
/// The luminance of a linear Rec.709 colour.
inline float luminance(const C3f& c) { return 0.2126f * c[0] + 0.7152f * c[1] + 0.0722f * c[2]; }

}  // namespace rsl
}  // namespace v1
}  // namespace sdk
}  // namespace spangle
