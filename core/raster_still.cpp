// The still rasterizer: a grid's micropolygons as pairs of triangles on the
// fixed-point raster, exact integer edge tests (a float path while exact)
// with the top-left tie rule (core/rasterizers.h).
#include "core/rasterizers.h"

#include "core/filter.h"
#include "core/hider_internal.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace spangle {

using namespace hider_detail;

void StillRasterizer::hide(const ShadedGrid& g, bool smooth, Stats& st) {
  src_.solid = g.solid;
  const size_t n = size_t(g.verts());
  fx_.resize(n);
  rz_.resize(n);
  bad_.resize(n);
  // Raster positions beyond +-2^20 pixels (far outside any guard band) would
  // overflow the exact edge functions: such vertices are not projected.
  constexpr float lim = float(1 << 20);
  const bool perspective = v_.cam.perspective();
  bool anyBad = false;
  for (size_t k = 0; k < n; ++k) {
    const V3f& P = g.P[k];
    bool bad = !isFinite(P) || (perspective && !(P.z > 0.f));
    V3f r = bad ? V3f(0.f) : v_.cam.toRaster(P);
    if (!bad && !(std::abs(r.x) <= lim && std::abs(r.y) <= lim)) bad = true;
    bad_[k] = bad;
    anyBad |= bad;
    fx_[k] = bad ? FxVert{{0, 0}} : FxVert{{int64_t(std::llround(double(r.x) * kSub)), int64_t(std::llround(double(r.y) * kSub))}};
    rz_[k] = bad ? 0.f : perspective ? 1.f / P.z : P.z;
  }
  const int64_t rX0 = int64_t(v_.rx0) * kSub, rX1 = int64_t(v_.rx0 + v_.rw) * kSub;
  const int64_t rY0 = int64_t(v_.ry0) * kSub, rY1 = int64_t(v_.ry0 + v_.rh) * kSub;
  for (int j = 0; j < g.nv; ++j)
    for (int i = 0; i < g.nu; ++i) {
      int a = g.idx(i, j), b = g.idx(i + 1, j), c = g.idx(i + 1, j + 1), d = g.idx(i, j + 1);
      if (anyBad && (bad_[size_t(a)] || bad_[size_t(b)] || bad_[size_t(c)] || bad_[size_t(d)])) {
        ++st.culled_micropolygons;  // cannot be projected (the dicer keeps grids in front of the eye)
        continue;
      }
      // Most micropolygons of a grid that straddles the bucket lie outside it.
      const int64_t *pa = fx_[size_t(a)].p, *pb = fx_[size_t(b)].p, *pc = fx_[size_t(c)].p, *pd = fx_[size_t(d)].p;
      if (std::max({pa[0], pb[0], pc[0], pd[0]}) < rX0 || std::min({pa[0], pb[0], pc[0], pd[0]}) >= rX1 ||
          std::max({pa[1], pb[1], pc[1], pd[1]}) < rY0 || std::min({pa[1], pb[1], pc[1], pd[1]}) >= rY1)
        continue;
      C3f fc, fo;
      if (!smooth) {
        fc = (g.Ci[size_t(a)] + g.Ci[size_t(b)] + g.Ci[size_t(c)] + g.Ci[size_t(d)]) * 0.25f;
        fo = g.opaque() ? C3f(1.f) : (g.Oi[size_t(a)] + g.Oi[size_t(b)] + g.Oi[size_t(c)] + g.Oi[size_t(d)]) * 0.25f;
      }
      quad(g, a, b, c, d, smooth ? nullptr : &fc, smooth ? nullptr : &fo, st);
    }
}

int StillRasterizer::setup(const ShadedGrid& g, int ia, int ib, int ic, Tri& t, Stats& st) const {
  const int64_t* A = fx_[size_t(ia)].p;
  const int64_t* B = fx_[size_t(ib)].p;
  const int64_t* C = fx_[size_t(ic)].p;
  int64_t area = edge(A, B, C[0], C[1]);
  if (area == 0) return 0;  // degenerate: covers no sample
  // Front-facing micropolygons have positive raster area (y down) unless the
  // surface's normals are flipped.
  const bool front = (area > 0) != (g.flipFacing != v_.cam.mirrored());
  if (!g.twoSided && !front) {
    ++st.culled_backface_micropolygons;
    return 0;
  }
  if (area < 0) {
    std::swap(B, C);
    std::swap(ib, ic);
    area = -area;
  }
  t.ia = ia, t.ib = ib, t.ic = ic, t.area = area, t.front = front;
  t.minX = std::min({A[0], B[0], C[0]}), t.maxX = std::max({A[0], B[0], C[0]});
  t.minY = std::min({A[1], B[1], C[1]}), t.maxY = std::max({A[1], B[1], C[1]});
  const int64_t rX0 = int64_t(v_.rx0) * kSub, rX1 = int64_t(v_.rx0 + v_.rw) * kSub;
  const int64_t rY0 = int64_t(v_.ry0) * kSub, rY1 = int64_t(v_.ry0 + v_.rh) * kSub;
  if (t.maxX < rX0 || t.minX >= rX1 || t.maxY < rY0 || t.minY >= rY1) return 0;
  // The float path is exact while every edge value and partial sum is an
  // integer below 2^24: with extents E < 6 pixels (1536 units) they stay
  // under 4E^2 + 2 * 256 E < 2^24.
  constexpr int64_t kFast = 6 * kSub;
  return (t.maxX - t.minX >= kFast || t.maxY - t.minY >= kFast || v_.ns > 64) ? 2 : 1;
}

void StillRasterizer::edges(Tri& t, int64_t ox, int64_t oy) const {
  // Edge functions relative to (ox, oy): w_e(X, Y) = ex_e (X - ox) + ey_e
  // (Y - oy) + ec_e, in integers; edge e runs V[e] -> V[e+1]: w0 =
  // edge(B, C), w1 = edge(C, A), w2 = edge(A, B).
  const int64_t* V[3] = {fx_[size_t(t.ib)].p, fx_[size_t(t.ic)].p, fx_[size_t(t.ia)].p};
  for (int e = 0; e < 3; ++e) {
    const int64_t *p = V[e], *q = V[(e + 1) % 3];
    // edge(p, q, X, Y) = (q.x - p.x)(Y - p.y) - (q.y - p.y)(X - p.x)
    const int64_t dx = q[0] - p[0], dy = q[1] - p[1];
    t.ex[e] = float(-dy);
    t.ey[e] = float(dx);
    t.ec[e] = float(dx * (oy - p[1]) - dy * (ox - p[0]));
    // Tie rule: a sample exactly on an edge belongs to the triangle that
    // owns the edge; values are integers, so "> -0.5" is ">= 0".
    t.bias[e] = owns(p, q) ? -0.5f : 0.5f;
    // The most the edge function gains from a pixel's corner to its samples
    // (offsets 0..kSub-1).
    t.reach[e] = float(kSub - 1) * (std::max(t.ex[e], 0.f) + std::max(t.ey[e], 0.f));
  }
  t.invArea = float(1.0 / double(t.area));
}

void StillRasterizer::quad(const ShadedGrid& g, int a, int b, int c, int d, const C3f* flatC, const C3f* flatO,
                       Stats& st) {
  Tri t[2];
  const int k0 = setup(g, a, b, c, t[0], st), k1 = setup(g, a, c, d, t[1], st);
  // Both triangles over their common box, each pixel's samples once, where
  // both are drawn and that box suits the float path.
  if (k0 == 1 && k1 == 1) {
    const int64_t minX = std::min(t[0].minX, t[1].minX), maxX = std::max(t[0].maxX, t[1].maxX);
    const int64_t minY = std::min(t[0].minY, t[1].minY), maxY = std::max(t[0].maxY, t[1].maxY);
    constexpr int64_t kFast = 6 * kSub;
    if (maxX - minX < kFast && maxY - minY < kFast) {
      edges(t[0], minX, minY), edges(t[1], minX, minY);
      rasterFloat(g, t, 2, minX, maxX, minY, maxY, flatC, flatO, st);
      return;
    }
  }
  draw(g, t[0], k0, flatC, flatO, st);
  draw(g, t[1], k1, flatC, flatO, st);
}

void StillRasterizer::draw(const ShadedGrid& g, Tri& t, int kind, const C3f* flatC, const C3f* flatO, Stats& st) {
  if (kind == 0) return;
  src_.front = t.front;
  if (kind == 2) {
    triangleWide(g, t.ia, t.ib, t.ic, fx_[size_t(t.ia)].p, fx_[size_t(t.ib)].p, fx_[size_t(t.ic)].p, t.area, flatC,
                 flatO, st);
    return;
  }
  edges(t, t.minX, t.minY);
  rasterFloat(g, &t, 1, t.minX, t.maxX, t.minY, t.maxY, flatC, flatO, st);
}

void StillRasterizer::rasterFloat(const ShadedGrid& g, const Tri* t, int nt, int64_t minX, int64_t maxX, int64_t minY,
                              int64_t maxY, const C3f* flatC, const C3f* flatO, Stats& st) {
  const int64_t rX0 = int64_t(v_.rx0) * kSub, rX1 = int64_t(v_.rx0 + v_.rw) * kSub;
  const int64_t rY0 = int64_t(v_.ry0) * kSub, rY1 = int64_t(v_.ry0 + v_.rh) * kSub;
  const int px0 = int(std::max(minX, rX0) >> kSubBits), px1 = int(std::min(maxX, rX1 - 1) >> kSubBits);
  const int py0 = int(std::max(minY, rY0) >> kSubBits), py1 = int(std::min(maxY, rY1 - 1) >> kSubBits);
  const int ns = v_.ns;
  uint64_t tested = 0, hit = 0;
  alignas(32) float w[2][2][64];
  alignas(32) int32_t in[2][64];
  for (int py = py0; py <= py1; ++py) {
    const float by = float(int64_t(py) * kSub - minY);
    for (int px = px0; px <= px1; ++px) {
      const float bx = float(int64_t(px) * kSub - minX);
      const int base = (((py - v_.ry0) * v_.rw) + (px - v_.rx0)) * ns;
      const float* __restrict sxo = &v_.pat.offx[size_t(base)];
      const float* __restrict syo = &v_.pat.offy[size_t(base)];
      int32_t any[2] = {0, 0};
      for (int q = 0; q < nt; ++q) {
        const Tri& r = t[q];
        const float c0 = r.ex[0] * bx + r.ey[0] * by + r.ec[0];
        const float c1 = r.ex[1] * bx + r.ey[1] * by + r.ec[1];
        const float c2 = r.ex[2] * bx + r.ey[2] * by + r.ec[2];
        // The pixel wholly outside an edge: none of its samples can be in.
        if (c0 + r.reach[0] <= r.bias[0] || c1 + r.reach[1] <= r.bias[1] || c2 + r.reach[2] <= r.bias[2]) continue;
        tested += uint64_t(ns);
        const float ex0 = r.ex[0], ey0 = r.ey[0], ex1 = r.ex[1], ey1 = r.ey[1], ex2 = r.ex[2], ey2 = r.ey[2];
        const float b0 = r.bias[0], b1 = r.bias[1], b2 = r.bias[2];
        float* __restrict w0s = w[q][0];
        float* __restrict w1s = w[q][1];
        int32_t* __restrict ins = in[q];
        int32_t an = 0;
        // Vectorisable: three edge functions for every sample of the pixel.
        for (int k = 0; k < ns; ++k) {
          const float w0 = c0 + ex0 * sxo[k] + ey0 * syo[k];
          const float w1 = c1 + ex1 * sxo[k] + ey1 * syo[k];
          const float w2 = c2 + ex2 * sxo[k] + ey2 * syo[k];
          w0s[k] = w0;
          w1s[k] = w1;
          const int32_t inside = -((w0 > b0) & (w1 > b1) & (w2 > b2));  // 0 or all ones
          ins[k] = inside;
          an |= inside;
        }
        any[q] = an;
      }
      for (int q = 0; q < nt; ++q) {
        if (!any[q]) continue;
        const Tri& r = t[q];
        src_.front = r.front;
        // The hits as a bit mask, visited in sample order without a branch
        // per sample.
        for (uint64_t bits = maskOf(in[q], ns); bits; bits &= bits - 1) {
          const int k = __builtin_ctzll(bits);
          shadeSample(g, base + k, r.ia, r.ib, r.ic, w[q][0][k] * r.invArea, w[q][1][k] * r.invArea, flatC, flatO, hit,
                      st);
        }
      }
    }
  }
  st.samples_tested += tested;
  st.samples_hit += hit;
}

void StillRasterizer::triangleWide(const ShadedGrid& g, int ia, int ib, int ic, const int64_t* A, const int64_t* B,
                               const int64_t* C, int64_t area, const C3f* flatC, const C3f* flatO, Stats& st) {
  const int64_t minY = std::min({A[1], B[1], C[1]}), maxY = std::max({A[1], B[1], C[1]});
  const int64_t rX0 = int64_t(v_.rx0) * kSub, rX1 = int64_t(v_.rx0 + v_.rw) * kSub;
  const int64_t rY0 = int64_t(v_.ry0) * kSub, rY1 = int64_t(v_.ry0 + v_.rh) * kSub;
  const bool ownA = owns(B, C), ownB = owns(C, A), ownC = owns(A, B);  // edge opposite each vertex
  const double invArea = 1.0 / double(area);
  const int64_t* V[3] = {A, B, C};
  // Per-edge slope dx/dy for the span computation (0 for horizontal edges).
  double slope[3];
  for (int e = 0; e < 3; ++e) {
    const int64_t *p = V[e], *q = V[(e + 1) % 3];
    slope[e] = p[1] != q[1] ? double(q[0] - p[0]) / double(q[1] - p[1]) : 0.0;
  }
  // Counters in registers, added to the stats once.
  uint64_t tested = 0, hit = 0;
  int py0 = int(std::max(minY, rY0) >> kSubBits), py1 = int(std::min(maxY, rY1 - 1) >> kSubBits);
  for (int py = py0; py <= py1; ++py) {
    for (int j = 0; j < v_.ny; ++j) {
      // Stratum band of this sample row, fixed point [yb0, yb1).
      int64_t yb0 = int64_t(py) * kSub + (int64_t(j) * kSub) / v_.ny;
      int64_t yb1 = int64_t(py) * kSub + (int64_t(j + 1) * kSub) / v_.ny;
      if (yb1 <= minY || yb0 > maxY) continue;
      // Span of the triangle within the band: from vertices inside it and
      // edge crossings of its top and bottom.
      double xl = 1e300, xr = -1e300;
      for (int e = 0; e < 3; ++e) {
        const int64_t* p = V[e];
        const int64_t* q = V[(e + 1) % 3];
        if (p[1] >= yb0 && p[1] <= yb1) xl = std::min(xl, double(p[0])), xr = std::max(xr, double(p[0]));
        if (p[1] != q[1]) {
          for (int64_t yy : {yb0, yb1}) {
            if ((p[1] - yy) * (q[1] - yy) <= 0) {
              double x = double(p[0]) + double(yy - p[1]) * slope[e];
              xl = std::min(xl, x);
              xr = std::max(xr, x);
            }
          }
        }
      }
      if (xl > xr) continue;
      int64_t sx0 = std::max(int64_t(std::floor(xl)) - 1, rX0);
      int64_t sx1 = std::min(int64_t(std::ceil(xr)) + 1, rX1 - 1);
      if (sx0 > sx1) continue;
      int px0 = int(sx0 >> kSubBits), px1 = int(sx1 >> kSubBits);
      for (int px = px0; px <= px1; ++px) {
        int base = (((py - v_.ry0) * v_.rw) + (px - v_.rx0)) * v_.ns + j * v_.nx;
        for (int i = 0; i < v_.nx; ++i) {
          int s = base + i;
          int64_t X = v_.pat.sx[size_t(s)], Y = v_.pat.sy[size_t(s)];
          if (X < sx0 || X > sx1) continue;
          ++tested;
          int64_t w0 = edge(B, C, X, Y);
          if (w0 < 0 || (w0 == 0 && !ownA)) continue;
          int64_t w1 = edge(C, A, X, Y);
          if (w1 < 0 || (w1 == 0 && !ownB)) continue;
          int64_t w2 = edge(A, B, X, Y);
          if (w2 < 0 || (w2 == 0 && !ownC)) continue;
          shadeSample(g, s, ia, ib, ic, float(double(w0) * invArea), float(double(w1) * invArea), flatC, flatO, hit, st);
        }
      }
    }
  }
  st.samples_tested += tested;
  st.samples_hit += hit;
}

void StillRasterizer::shadeSample(const ShadedGrid& g, int s, int ia, int ib, int ic, float l0, float l1, const C3f* flatC,
                              const C3f* flatO, uint64_t& hit, Stats& st) {
  const float l2 = 1.f - l0 - l1;
  const float zi = rz_[size_t(ia)] * l0 + rz_[size_t(ib)] * l1 + rz_[size_t(ic)] * l2;  // 1/z or z: linear in screen space
  const float z = v_.cam.perspective() ? 1.f / zi : zi;
  if (src_.solid >= 0) {
    // A solid's faces meet others at equal depths (coincident faces), but
    // its vertices were snapped to the 1/kSub raster grid, which moves the
    // triangle's plane: by at most half a unit along each axis times the
    // depth's slope (1/z's, in perspective). What the CSG tie rule allows.
    const int64_t *A = fx_[size_t(ia)].p, *B = fx_[size_t(ib)].p, *C = fx_[size_t(ic)].p;
    const double area = double(edge(A, B, C[0], C[1]));
    const double za = rz_[size_t(ia)], zb = double(rz_[size_t(ib)]) - za, zc = double(rz_[size_t(ic)]) - za;
    const double gx = (zb * double(C[1] - A[1]) - zc * double(B[1] - A[1])) / area;
    const double gy = (zc * double(B[0] - A[0]) - zb * double(C[0] - A[0])) / area;
    const double e = 0.5 * (std::abs(gx) + std::abs(gy));
    src_.tie = float(v_.cam.perspective() ? e * double(z) * double(z) : e);
  }
  store_.put(g, s, z, ia, ib, ic, l0, l1, flatC, flatO, src_, hit, st);
  src_.tie = 0.f;
}

}  // namespace spangle
