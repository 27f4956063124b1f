#pragma once
/// \file
/// What the hider's files share (internal to core/hider*.cpp, raster_*.cpp,
/// sample_store.cpp): constants and the exact integer edge functions.

#include <cmath>
#include <cstdint>
#include <cstring>
#ifdef __SSE2__
#include <emmintrin.h>
#endif
#include <limits>

namespace spangle::hider_detail {

constexpr float kInf = std::numeric_limits<float>::infinity();
/// CSG: crossings of one solid closer in depth than their fragments' own
/// error bounds (Frag::tie) and this fraction of the depth (float rounding)
/// are one event: coincident faces.
constexpr float kCsgTie = 2e-6f;

inline bool owns(const int64_t* a, const int64_t* b) {
  // Tie rule for a sample exactly on edge a->b: antisymmetric, so exactly one
  // of two triangles sharing the edge (in opposite directions) takes it.
  int64_t dy = b[1] - a[1], dx = b[0] - a[0];
  return dy > 0 || (dy == 0 && dx < 0);
}

/// Bit k set where in[k] is all ones (n <= 64; in is 16-byte aligned).
inline uint64_t maskOf(const int32_t* in, int n) {
  uint64_t bits = 0;
  int k = 0;
#ifdef __SSE2__
  for (; k + 4 <= n; k += 4)
    bits |= uint64_t(_mm_movemask_ps(_mm_castsi128_ps(_mm_load_si128(reinterpret_cast<const __m128i*>(in + k))))) << k;
#endif
  for (; k < n; ++k) bits |= uint64_t(in[k] & 1) << k;
  return bits;
}

/// The pixels [p0, p1] of [lo, hi] that the raster interval [x0, x1]
/// touches (p0 > p1: none). Only values inside [lo, hi] are cast: a bound
/// may lie far beyond int's range (a point near the eye seen through a
/// large lens) or be NaN, and such a cast is undefined (on x86 it gave
/// INT_MIN, and a bound reaching past 2^31 pixels drew nothing).
inline void pixelSpan(double x0, double x1, int lo, int hi, int& p0, int& p1) {
  if (!(x0 <= x1) || x1 < lo || x0 >= double(hi) + 1) {
    p0 = lo, p1 = lo - 1;
    return;
  }
  p0 = x0 >= lo ? int(std::floor(x0)) : lo;
  p1 = x1 <= hi ? int(std::floor(x1)) : hi;
}

inline int64_t edge(const int64_t* a, const int64_t* b, int64_t px, int64_t py) {
  return (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0]);
}

}  // namespace spangle::hider_detail
