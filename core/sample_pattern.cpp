#include "core/sample_pattern.h"

#include <algorithm>
#include <cmath>

namespace spangle {

namespace {

/// Shirley and Chiu's concentric map of the square [-1, 1]^2 onto the disk
/// of radius R (equal areas to equal areas).
inline void concentric(float a, float b, float R, float& x, float& y) {
  float r, phi;
  if (a == 0.f && b == 0.f) r = 0.f, phi = 0.f;
  else if (std::abs(a) > std::abs(b)) r = a, phi = float(M_PI / 4) * (b / a);
  else r = b, phi = float(M_PI / 2) - float(M_PI / 4) * (a / b);
  x = R * r * std::cos(phi), y = R * r * std::sin(phi);
}

/// perm becomes a permutation of 0..n-1 shuffled by the hash h (Fisher and
/// Yates); returns the hash where it left off.
uint32_t shuffle(std::vector<int>& perm, uint32_t h) {
  const int n = int(perm.size());
  for (int k = 0; k < n; ++k) perm[size_t(k)] = k;
  for (int k = n - 1; k > 0; --k) {
    h = mix32(h + 0x9e3779b9u);
    std::swap(perm[size_t(k)], perm[size_t(h % uint32_t(k + 1))]);
  }
  return h;
}

}  // namespace

V2f sampleJitter(int px, int py, int i, int j, uint32_t seed) {
  uint32_t h = mix32(uint32_t(px) * 0x9e3779b1u ^ mix32(uint32_t(py) + 0x7f4a7c15u));
  h = mix32(h ^ (uint32_t(i) * 0x632be5abu) ^ (uint32_t(j) << 16) ^ seed * 0x85157af5u);
  uint32_t h2 = mix32(h + 0x68e31da4u);
  return V2f(float(h >> 8) * (1.f / 16777216.f), float(h2 >> 8) * (1.f / 16777216.f));
}

SamplePattern::SamplePattern(const Options& o) : opts_(o), nx_(o.pixelSamplesX), ny_(o.pixelSamplesY), ns_(nx_ * ny_) {
  slotEdge.resize(size_t(ns_) + 1);
  for (int k = 0; k <= ns_; ++k) slotEdge[size_t(k)] = shutterTime(o, double(k) / ns_);
}

double SamplePattern::shutterTime(const Options& o, double u) {
  // The opening's weight: rising linearly to 1 over [0, a], 1 to b, falling
  // to 0 at 1; its area A = (1 + b - a) / 2. The inverse of its integral.
  const double a = o.shutterOpening[0], b = o.shutterOpening[1];
  if (a == 0 && b == 1) return u;
  const double A = 0.5 * (1 + b - a), U = std::clamp(u, 0.0, 1.0) * A;
  if (U <= 0.5 * a) return std::sqrt(2 * a * U);
  if (U <= 0.5 * a + (b - a)) return a + (U - 0.5 * a);
  return 1 - std::sqrt(std::max(0.0, 2 * (1 - b) * (A - U)));
}

void SamplePattern::make(int rx0, int ry0, int rw, int rh) {
  const size_t n = size_t(rw) * size_t(rh) * size_t(ns_);
  sx.resize(n);
  sy.resize(n);
  const uint32_t seed = opts_.seed * 7919u + uint32_t(opts_.frame);
  size_t s = 0;
  for (int py = ry0; py < ry0 + rh; ++py)
    for (int px = rx0; px < rx0 + rw; ++px)
      for (int j = 0; j < ny_; ++j)
        for (int i = 0; i < nx_; ++i, ++s) {
          V2f jt = opts_.jitter ? sampleJitter(px, py, i, j, seed) : V2f(0.5f, 0.5f);
          int ox = std::min(int((float(i) + jt.x) * float(kSub) / float(nx_)), kSub - 1);
          int oy = std::min(int((float(j) + jt.y) * float(kSub) / float(ny_)), kSub - 1);
          sx[s] = px * kSub + ox;
          sy[s] = py * kSub + oy;
        }
  offx.resize(n);
  offy.resize(n);
  for (size_t k = 0; k < n; ++k) offx[k] = float(sx[k] & (kSub - 1)), offy[k] = float(sy[k] & (kSub - 1));
  if (opts_.motionBlur() || opts_.depthOfField()) slotSample.resize(n);
  if (opts_.depthOfField() && cellBox.empty()) {
    // Each lens cell's bound on the disk: the concentric map of the cell's
    // outline, sampled, padded by a hundredth of a cell.
    const float R = float(opts_.lensRadius());
    cellBox.resize(size_t(ns_) * 4);
    for (int cell = 0; cell < ns_; ++cell) {
      const int ci = cell % nx_, cj = cell / nx_;
      float b[4] = {1e30f, -1e30f, 1e30f, -1e30f};
      for (int e = 0; e <= 16; ++e)
        for (int side = 0; side < 4; ++side) {
          const float fe = float(e) / 16.f;
          const float u = side < 2 ? fe : float(side - 2), v = side < 2 ? float(side) : fe;
          float x, y;
          concentric(2.f * (float(ci) + u) / float(nx_) - 1.f, 2.f * (float(cj) + v) / float(ny_) - 1.f, R, x, y);
          b[0] = std::min(b[0], x), b[1] = std::max(b[1], x), b[2] = std::min(b[2], y), b[3] = std::max(b[3], y);
        }
      // (The outline's arcs bulge between 17 samples by under 1e-4 of the
      // radius; the pad, 1% of a cell, covers that and float rounding.)
      const float pad = 0.01f * 2.f * R / float(std::min(nx_, ny_));
      cellBox[size_t(cell) * 4] = b[0] - pad, cellBox[size_t(cell) * 4 + 1] = b[1] + pad;
      cellBox[size_t(cell) * 4 + 2] = b[2] - pad, cellBox[size_t(cell) * 4 + 3] = b[3] + pad;
    }
  }
  if (opts_.depthOfField()) {
    // Lens positions: the pixel's samples take the strata of the lens
    // square in their own shuffled order (apart from position and time),
    // jittered, mapped onto the lens disk by the concentric map (equal areas
    // to equal areas, strata stay strata).
    lx.resize(n), ly.resize(n);
    const float R = float(opts_.lensRadius());
    std::vector<int> perm(static_cast<size_t>(ns_));
    size_t q = 0;
    for (int py = ry0; py < ry0 + rh; ++py)
      for (int px = rx0; px < rx0 + rw; ++px, q += size_t(ns_)) {
        uint32_t h = shuffle(perm, mix32(uint32_t(px) * 0x1b873593u ^ mix32(uint32_t(py) * 0xcc9e2d51u ^ (seed + 0x2545f491u))));
        for (int k = 0; k < ns_; ++k) {
          const int cell = perm[size_t(k)], ci = cell % nx_, cj = cell / nx_;
          h = mix32(h + 0x3c6ef372u);
          const uint32_t h2 = mix32(h ^ 0xa54ff53au);
          const float ju = opts_.jitter ? float(h >> 8) * (1.f / 16777216.f) : 0.5f;
          const float jv = opts_.jitter ? float(h2 >> 8) * (1.f / 16777216.f) : 0.5f;
          concentric(2.f * (float(ci) + ju) / float(nx_) - 1.f, 2.f * (float(cj) + jv) / float(ny_) - 1.f, R,
                     lx[q + size_t(k)], ly[q + size_t(k)]);
          if (!opts_.motionBlur()) slotSample[q + size_t(cell)] = uint16_t(k);
        }
      }
  }
  if (opts_.motionBlur()) {
    // Times: the pixel's samples take the ns strata of the shutter in an
    // order shuffled per pixel (decorrelated from their positions), each
    // jittered inside its stratum; a function of the pixel and the seed only.
    tm.resize(n);
    const bool opened = !(opts_.shutterOpening[0] == 0 && opts_.shutterOpening[1] == 1);
    std::vector<int> perm(static_cast<size_t>(ns_));
    size_t q = 0;
    for (int py = ry0; py < ry0 + rh; ++py)
      for (int px = rx0; px < rx0 + rw; ++px, q += size_t(ns_)) {
        uint32_t h = shuffle(perm, mix32(uint32_t(px) * 0x27d4eb2du ^ mix32(uint32_t(py) * 0x165667b1u ^ (seed + 0x51ed270bu))));
        for (int k = 0; k < ns_; ++k) {
          h = mix32(h + 0x7feb352du);
          const float j = opts_.jitter ? float(h >> 8) * (1.f / 16777216.f) : 0.5f;
          tm[q + size_t(k)] = (float(perm[size_t(k)]) + j) / float(ns_);
          if (opened) tm[q + size_t(k)] = float(shutterTime(opts_, double(tm[q + size_t(k)])));
          slotSample[q + size_t(perm[size_t(k)])] = uint16_t(k);
        }
      }
  }
}

size_t SamplePattern::bytes() const {
  size_t n = 0;
  auto add = [&n](const auto& v) { n += v.capacity() * sizeof(v[0]); };
  add(sx), add(sy), add(offx), add(offy), add(tm), add(lx), add(ly), add(slotSample), add(cellBox);
  return n;
}

}  // namespace spangle
