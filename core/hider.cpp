#include "core/hider.h"

#include "core/filter.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#ifdef __SSE2__
#include <emmintrin.h>
#endif
#include <limits>

namespace spangle {

namespace {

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

/// Shirley and Chiu's concentric map of the square [-1, 1]^2 onto the disk
/// of radius R (equal areas to equal areas).
inline void concentric(float a, float b, float R, float& x, float& y) {
  float r, phi;
  if (a == 0.f && b == 0.f) r = 0.f, phi = 0.f;
  else if (std::abs(a) > std::abs(b)) r = a, phi = float(M_PI / 4) * (b / a);
  else r = b, phi = float(M_PI / 2) - float(M_PI / 4) * (a / b);
  x = R * r * std::cos(phi), y = R * r * std::sin(phi);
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

inline int64_t edge(const int64_t* a, const int64_t* b, int64_t px, int64_t py) {
  return (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0]);
}

}  // namespace

V2f sampleJitter(int px, int py, int i, int j, uint32_t seed) {
  uint32_t h = mix32(uint32_t(px) * 0x9e3779b1u ^ mix32(uint32_t(py) + 0x7f4a7c15u));
  h = mix32(h ^ (uint32_t(i) * 0x632be5abu) ^ (uint32_t(j) << 16) ^ seed * 0x85157af5u);
  uint32_t h2 = mix32(h + 0x68e31da4u);
  return V2f(float(h >> 8) * (1.f / 16777216.f), float(h2 >> 8) * (1.f / 16777216.f));
}

BucketHider::BucketHider(const Options& o, const Camera& cam)
    : opts_(o), cam_(cam), filter_(o.filter, kSub) {
  nx_ = o.pixelSamplesX;
  ny_ = o.pixelSamplesY;
  ns_ = nx_ * ny_;
  margin_x_ = filterMargin(o.filter.xwidth);
  margin_y_ = filterMargin(o.filter.ywidth);
  for (const AovSpec& a : o.aovs) {
    aovComps_ += a.comps;
    for (int q = 0; q < a.comps; ++q) aovComposite_.push_back(a.rule == AovSpec::Rule::Composite ? 1 : 0);
  }
}

void BucketHider::begin(int x0, int y0, int x1, int y1) {
  bx0_ = x0, by0_ = y0, bx1_ = x1, by1_ = y1;
  rx0_ = x0 - margin_x_;
  ry0_ = y0 - margin_y_;
  rw_ = (x1 - x0) + 2 * margin_x_;
  rh_ = (y1 - y0) + 2 * margin_y_;
  tw_ = (rw_ + kTile - 1) / kTile;
  th_ = (rh_ + kTile - 1) / kTile;
  // The samples are made when the first grid arrives: a bucket that sees
  // nothing costs nothing.
  ready_ = false;
}

void BucketHider::ready() {
  if (ready_) return;
  ready_ = true;
  const size_t n = size_t(rw_) * size_t(rh_) * size_t(ns_);
  sx_.resize(n);
  sy_.resize(n);
  z_.assign(n, kInf);
  if (opts_.depthFilter == Options::DepthFilter::Midpoint) z2_.assign(n, kInf);
  else z2_.clear();
  occ_.assign(n, kInf);
  col_.assign(n, C3f(0.f));
  alpha_.assign(n, 0.f);
  touched_.assign(size_t(rw_) * size_t(rh_), 0);
  head_.clear();
  frags_.clear();
  fragAov_.clear();
  if (aovComps_) aovSamples_.assign(n * size_t(aovComps_), 0.f);
  tileMax_.assign(size_t(tw_) * size_t(th_), kInf);
  tileDirty_.assign(size_t(tw_) * size_t(th_), 0);
  const uint32_t seed = opts_.seed * 7919u + uint32_t(opts_.frame);
  size_t s = 0;
  for (int py = ry0_; py < ry0_ + rh_; ++py)
    for (int px = rx0_; px < rx0_ + rw_; ++px)
      for (int j = 0; j < ny_; ++j)
        for (int i = 0; i < nx_; ++i, ++s) {
          V2f jt = opts_.jitter ? sampleJitter(px, py, i, j, seed) : V2f(0.5f, 0.5f);
          int ox = std::min(int((float(i) + jt.x) * float(kSub) / float(nx_)), kSub - 1);
          int oy = std::min(int((float(j) + jt.y) * float(kSub) / float(ny_)), kSub - 1);
          sx_[s] = px * kSub + ox;
          sy_[s] = py * kSub + oy;
        }
  offx_.resize(n);
  offy_.resize(n);
  for (size_t k = 0; k < n; ++k) offx_[k] = float(sx_[k] & (kSub - 1)), offy_[k] = float(sy_[k] & (kSub - 1));
  if (opts_.motionBlur() || opts_.depthOfField()) slotSample_.resize(n);
  if (opts_.depthOfField() && cellBox_.empty()) {
    // Each lens cell's bound on the disk: the concentric map of the cell's
    // outline, sampled, padded by a fifth of a cell.
    const float R = float(opts_.lensRadius());
    cellBox_.resize(size_t(ns_) * 4);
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
      const float pad = 0.4f * R / float(std::min(nx_, ny_));
      cellBox_[size_t(cell) * 4] = b[0] - pad, cellBox_[size_t(cell) * 4 + 1] = b[1] + pad;
      cellBox_[size_t(cell) * 4 + 2] = b[2] - pad, cellBox_[size_t(cell) * 4 + 3] = b[3] + pad;
    }
  }
  if (opts_.depthOfField()) {
    // Lens positions: the pixel's samples take the strata of the lens
    // square in their own shuffled order (apart from position and time),
    // jittered, mapped onto the lens disk by the concentric map (equal areas
    // to equal areas, strata stay strata).
    lx_.resize(n), ly_.resize(n);
    const float R = float(opts_.lensRadius());
    std::vector<int> perm(static_cast<size_t>(ns_));
    size_t q = 0;
    for (int py = ry0_; py < ry0_ + rh_; ++py)
      for (int px = rx0_; px < rx0_ + rw_; ++px, q += size_t(ns_)) {
        for (int k = 0; k < ns_; ++k) perm[size_t(k)] = k;
        uint32_t h = mix32(uint32_t(px) * 0x1b873593u ^ mix32(uint32_t(py) * 0xcc9e2d51u ^ (seed + 0x2545f491u)));
        for (int k = ns_ - 1; k > 0; --k) {
          h = mix32(h + 0x9e3779b9u);
          std::swap(perm[size_t(k)], perm[size_t(h % uint32_t(k + 1))]);
        }
        for (int k = 0; k < ns_; ++k) {
          const int cell = perm[size_t(k)], ci = cell % nx_, cj = cell / nx_;
          h = mix32(h + 0x3c6ef372u);
          const uint32_t h2 = mix32(h ^ 0xa54ff53au);
          const float ju = opts_.jitter ? float(h >> 8) * (1.f / 16777216.f) : 0.5f;
          const float jv = opts_.jitter ? float(h2 >> 8) * (1.f / 16777216.f) : 0.5f;
          concentric(2.f * (float(ci) + ju) / float(nx_) - 1.f, 2.f * (float(cj) + jv) / float(ny_) - 1.f, R,
                     lx_[q + size_t(k)], ly_[q + size_t(k)]);
          if (!opts_.motionBlur()) slotSample_[q + size_t(cell)] = uint16_t(k);
        }
      }
  }
  if (opts_.motionBlur()) {
    // Times: the pixel's samples take the ns strata of the shutter in an
    // order shuffled per pixel (decorrelated from their positions), each
    // jittered inside its stratum; a function of the pixel and the seed only.
    tm_.resize(n);
    std::vector<int> perm(static_cast<size_t>(ns_));
    size_t q = 0;
    for (int py = ry0_; py < ry0_ + rh_; ++py)
      for (int px = rx0_; px < rx0_ + rw_; ++px, q += size_t(ns_)) {
        for (int k = 0; k < ns_; ++k) perm[size_t(k)] = k;
        uint32_t h = mix32(uint32_t(px) * 0x27d4eb2du ^ mix32(uint32_t(py) * 0x165667b1u ^ (seed + 0x51ed270bu)));
        for (int k = ns_ - 1; k > 0; --k) {  // Fisher-Yates
          h = mix32(h + 0x9e3779b9u);
          std::swap(perm[size_t(k)], perm[size_t(h % uint32_t(k + 1))]);
        }
        for (int k = 0; k < ns_; ++k) {
          h = mix32(h + 0x7feb352du);
          const float j = opts_.jitter ? float(h >> 8) * (1.f / 16777216.f) : 0.5f;
          tm_[q + size_t(k)] = (float(perm[size_t(k)]) + j) / float(ns_);
          slotSample_[q + size_t(perm[size_t(k)])] = uint16_t(k);
        }
      }
  }
}

Box2f BucketHider::sampleRegion() const {
  return Box2f(V2f(float(rx0_), float(ry0_)), V2f(float(rx0_ + rw_), float(ry0_ + rh_)));
}

float BucketHider::tileDepth(int t) {
  if (tileDirty_[size_t(t)]) {
    const int tx = t % tw_, ty = t / tw_;
    float m = 0.f;
    for (int py = ty * kTile; py < std::min((ty + 1) * kTile, rh_); ++py)
      for (int px = tx * kTile; px < std::min((tx + 1) * kTile, rw_); ++px) {
        const float* o = &occ_[size_t((py * rw_ + px) * ns_)];
        for (int k = 0; k < ns_; ++k) m = std::max(m, o[k]);
      }
    tileMax_[size_t(t)] = m;
    tileDirty_[size_t(t)] = 0;
  }
  return tileMax_[size_t(t)];
}

bool BucketHider::occluded(const Box2f& r, float z) {
  if (!ready_) {
    // Nothing hidden yet: nothing hides; but outside the samples is culled.
    const int x0 = std::max(0, int(std::floor(r.min.x)) - rx0_), x1 = std::min(rw_ - 1, int(std::floor(r.max.x)) - rx0_);
    const int y0 = std::max(0, int(std::floor(r.min.y)) - ry0_), y1 = std::min(rh_ - 1, int(std::floor(r.max.y)) - ry0_);
    return x0 > x1 || y0 > y1;
  }
  // Tiles of the sample region that the rectangle touches.
  const int x0 = std::max(0, int(std::floor(r.min.x)) - rx0_), x1 = std::min(rw_ - 1, int(std::floor(r.max.x)) - rx0_);
  const int y0 = std::max(0, int(std::floor(r.min.y)) - ry0_), y1 = std::min(rh_ - 1, int(std::floor(r.max.y)) - ry0_);
  if (x0 > x1 || y0 > y1) return true;  // touches none of the bucket's samples
  if (!z2_.empty()) return false;  // midpoint depth: the second surface counts too
  for (int ty = y0 / kTile; ty <= y1 / kTile; ++ty)
    for (int tx = x0 / kTile; tx <= x1 / kTile; ++tx) {
      const int t = ty * tw_ + tx;
      if (!(tileMax_[size_t(t)] < z) && !(tileDepth(t) < z)) return false;
    }
  return true;
}

size_t BucketHider::bytes() const {
  // Every array the bucket holds, per sample or not (what a bucket costs).
  size_t n = 0;
  auto add = [&n](const auto& v) { n += v.capacity() * sizeof(v[0]); };
  add(mv_), add(tm_), add(lx_), add(ly_), add(slotSample_), add(cellBox_), add(csgCount_), add(csgTouched_);
  add(sx_), add(sy_), add(offx_), add(offy_), add(touched_), add(z_), add(z2_), add(occ_), add(col_), add(alpha_);
  add(head_), add(frags_), add(tileMax_), add(tileDirty_), add(fx_), add(bad_), add(rz_), add(resolved_);
  for (const auto& r : res_) add(r);
  add(wxs_), add(wys_), add(aovComposite_), add(aovSamples_), add(fragAov_), add(resolvedAov_), add(resolvedA_);
  return n;
}

int BucketHider::fragmentCount(int s) const {
  if (head_.empty()) return 0;
  int n = 0;
  for (int32_t f = head_[size_t(s)]; f >= 0; f = frags_[size_t(f)].next) ++n;
  return n;
}

bool BucketHider::allBackFacing(const Grid& g) const {
  const bool persp = cam_.perspective();
  auto r = [&](int k) {
    const V3f& P = g.P[size_t(k)];
    return (persp && P.z <= 0.f) ? V3f(0.f) : cam_.toRaster(P);
  };
  for (int j = 0; j < g.nv; ++j)
    for (int i = 0; i < g.nu; ++i) {
      V3f a = r(g.idx(i, j)), b = r(g.idx(i + 1, j)), c = r(g.idx(i + 1, j + 1)), d = r(g.idx(i, j + 1));
      float a1 = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
      float a2 = (c.x - a.x) * (d.y - a.y) - (c.y - a.y) * (d.x - a.x);
      // Conservative: anything not clearly back-facing keeps the grid.
      bool back1 = (g.flipFacing != cam_.mirrored()) ? a1 > 0.f : a1 < 0.f;
      bool back2 = (g.flipFacing != cam_.mirrored()) ? a2 > 0.f : a2 < 0.f;
      if (!(back1 && back2)) return false;
    }
  return true;
}

void BucketHider::hide(const Grid& grid, bool smooth, Stats& st) {
  ShadedGrid g;
  Grid copy = grid;
  g.take(copy);
  hide(g, smooth, st);
}

void BucketHider::hide(const ShadedGrid& g, bool smooth, Stats& st) {
  ready();
  solid_ = g.solid;
  if (g.particles()) {
    hidePoints(g, st);
    return;
  }
  if ((g.moving() && !tm_.empty()) || !lx_.empty()) {
    hideMoving(g, smooth, st);
    return;
  }
  smooth_ = smooth;
  const size_t n = size_t(g.verts());
  fx_.resize(n);
  rz_.resize(n);
  bad_.resize(n);
  // Raster positions beyond +-2^20 pixels (far outside any guard band) would
  // overflow the exact edge functions: such vertices are not projected.
  constexpr float lim = float(1 << 20);
  const bool perspective = cam_.perspective();
  bool anyBad = false;
  for (size_t k = 0; k < n; ++k) {
    const V3f& P = g.P[k];
    bool bad = !isFinite(P) || (perspective && !(P.z > 0.f));
    V3f r = bad ? V3f(0.f) : cam_.toRaster(P);
    if (!bad && !(std::abs(r.x) <= lim && std::abs(r.y) <= lim)) bad = true;
    bad_[k] = bad;
    anyBad |= bad;
    fx_[k] = bad ? FxVert{{0, 0}} : FxVert{{int64_t(std::llround(double(r.x) * kSub)), int64_t(std::llround(double(r.y) * kSub))}};
    rz_[k] = bad ? 0.f : perspective ? 1.f / P.z : P.z;
  }
  const int64_t rX0 = int64_t(rx0_) * kSub, rX1 = int64_t(rx0_ + rw_) * kSub;
  const int64_t rY0 = int64_t(ry0_) * kSub, rY1 = int64_t(ry0_ + rh_) * kSub;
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

int BucketHider::setup(const ShadedGrid& g, int ia, int ib, int ic, Tri& t, Stats& st) const {
  const int64_t* A = fx_[size_t(ia)].p;
  const int64_t* B = fx_[size_t(ib)].p;
  const int64_t* C = fx_[size_t(ic)].p;
  int64_t area = edge(A, B, C[0], C[1]);
  if (area == 0) return 0;  // degenerate: covers no sample
  // Front-facing micropolygons have positive raster area (y down) unless the
  // surface's normals are flipped.
  const bool front = (area > 0) != (g.flipFacing != cam_.mirrored());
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
  const int64_t rX0 = int64_t(rx0_) * kSub, rX1 = int64_t(rx0_ + rw_) * kSub;
  const int64_t rY0 = int64_t(ry0_) * kSub, rY1 = int64_t(ry0_ + rh_) * kSub;
  if (t.maxX < rX0 || t.minX >= rX1 || t.maxY < rY0 || t.minY >= rY1) return 0;
  // The float path is exact while every edge value and partial sum is an
  // integer below 2^24: with extents E < 6 pixels (1536 units) they stay
  // under 4E^2 + 2 * 256 E < 2^24.
  constexpr int64_t kFast = 6 * kSub;
  return (t.maxX - t.minX >= kFast || t.maxY - t.minY >= kFast || ns_ > 64) ? 2 : 1;
}

void BucketHider::edges(Tri& t, int64_t ox, int64_t oy) const {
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

void BucketHider::quad(const ShadedGrid& g, int a, int b, int c, int d, const C3f* flatC, const C3f* flatO,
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

void BucketHider::draw(const ShadedGrid& g, Tri& t, int kind, const C3f* flatC, const C3f* flatO, Stats& st) {
  if (kind == 0) return;
  front_ = t.front;
  if (kind == 2) {
    triangleWide(g, t.ia, t.ib, t.ic, fx_[size_t(t.ia)].p, fx_[size_t(t.ib)].p, fx_[size_t(t.ic)].p, t.area, flatC,
                 flatO, st);
    return;
  }
  edges(t, t.minX, t.minY);
  rasterFloat(g, &t, 1, t.minX, t.maxX, t.minY, t.maxY, flatC, flatO, st);
}

void BucketHider::rasterFloat(const ShadedGrid& g, const Tri* t, int nt, int64_t minX, int64_t maxX, int64_t minY,
                              int64_t maxY, const C3f* flatC, const C3f* flatO, Stats& st) {
  const int64_t rX0 = int64_t(rx0_) * kSub, rX1 = int64_t(rx0_ + rw_) * kSub;
  const int64_t rY0 = int64_t(ry0_) * kSub, rY1 = int64_t(ry0_ + rh_) * kSub;
  const int px0 = int(std::max(minX, rX0) >> kSubBits), px1 = int(std::min(maxX, rX1 - 1) >> kSubBits);
  const int py0 = int(std::max(minY, rY0) >> kSubBits), py1 = int(std::min(maxY, rY1 - 1) >> kSubBits);
  const int ns = ns_;
  uint64_t tested = 0, hit = 0;
  alignas(32) float w[2][2][64];
  alignas(32) int32_t in[2][64];
  for (int py = py0; py <= py1; ++py) {
    const float by = float(int64_t(py) * kSub - minY);
    for (int px = px0; px <= px1; ++px) {
      const float bx = float(int64_t(px) * kSub - minX);
      const int base = (((py - ry0_) * rw_) + (px - rx0_)) * ns;
      const float* __restrict sxo = &offx_[size_t(base)];
      const float* __restrict syo = &offy_[size_t(base)];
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
        front_ = r.front;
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

void BucketHider::shadeSample(const ShadedGrid& g, int s, int ia, int ib, int ic, float l0, float l1, const C3f* flatC,
                              const C3f* flatO, uint64_t& hit, Stats& st) {
  const float l2 = 1.f - l0 - l1;
  const float zi = rz_[size_t(ia)] * l0 + rz_[size_t(ib)] * l1 + rz_[size_t(ic)] * l2;  // 1/z or z: linear in screen space
  const float z = cam_.perspective() ? 1.f / zi : zi;
  if (solid_ >= 0) {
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
    tie_ = float(cam_.perspective() ? e * double(z) * double(z) : e);
  }
  storeSample(g, s, z, ia, ib, ic, l0, l1, flatC, flatO, hit, st);
  tie_ = 0.f;
}

void BucketHider::storeSample(const ShadedGrid& g, int s, float z, int ia, int ib, int ic, float l0, float l1,
                              const C3f* flatC, const C3f* flatO, uint64_t& hit, Stats& st) {
  if (!(z >= cam_.nearClip() && z <= cam_.farClip())) return;
  const float l2 = 1.f - l0 - l1;
  ++hit;
  bool won;
  if (flatC) {
    won = store(s, z, *flatC, *flatO, g.matte, st);
  } else {
    C3f c = g.Ci[size_t(ia)] * l0 + g.Ci[size_t(ib)] * l1 + g.Ci[size_t(ic)] * l2;
    C3f o = g.opaque() ? C3f(1.f) : g.Oi[size_t(ia)] * l0 + g.Oi[size_t(ib)] * l1 + g.Oi[size_t(ic)] * l2;
    won = store(s, z, c, o, g.matte, st);
  }
  const int32_t frag = lastFrag_;
  lastFrag_ = -1;
  if ((won || frag >= 0) && aovComps_ && g.aov.size() == opts_.aovs.size()) {
    // The opaque sample's values, or the new fragment's.
    if (frag >= 0 && fragAov_.size() < frags_.size() * size_t(aovComps_)) fragAov_.resize(frags_.size() * size_t(aovComps_));
    float* dst = won ? &aovSamples_[size_t(s) * size_t(aovComps_)] : &fragAov_[size_t(frag) * size_t(aovComps_)];
    for (size_t k = 0; k < g.aov.size(); ++k) {
      const int c = opts_.aovs[k].comps;
      const float* src = g.aov[k].data();
      if (opts_.aovs[k].rule == AovSpec::Rule::Nearest) {
        // Not interpolated: an id is one vertex's value, bit for bit.
        for (int q = 0; q < c; ++q) *dst++ = src[size_t(ia) * size_t(c) + size_t(q)];
        continue;
      }
      for (int q = 0; q < c; ++q)
        *dst++ = src[size_t(ia) * size_t(c) + size_t(q)] * l0 + src[size_t(ib) * size_t(c) + size_t(q)] * l1 +
                 src[size_t(ic) * size_t(c) + size_t(q)] * l2;
    }
  }
}

void BucketHider::triangleWide(const ShadedGrid& g, int ia, int ib, int ic, const int64_t* A, const int64_t* B,
                               const int64_t* C, int64_t area, const C3f* flatC, const C3f* flatO, Stats& st) {
  const int64_t minY = std::min({A[1], B[1], C[1]}), maxY = std::max({A[1], B[1], C[1]});
  const int64_t rX0 = int64_t(rx0_) * kSub, rX1 = int64_t(rx0_ + rw_) * kSub;
  const int64_t rY0 = int64_t(ry0_) * kSub, rY1 = int64_t(ry0_ + rh_) * kSub;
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
    for (int j = 0; j < ny_; ++j) {
      // Stratum band of this sample row, fixed point [yb0, yb1).
      int64_t yb0 = int64_t(py) * kSub + (int64_t(j) * kSub) / ny_;
      int64_t yb1 = int64_t(py) * kSub + (int64_t(j + 1) * kSub) / ny_;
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
        int base = (((py - ry0_) * rw_) + (px - rx0_)) * ns_ + j * nx_;
        for (int i = 0; i < nx_; ++i) {
          int s = base + i;
          int64_t X = sx_[size_t(s)], Y = sy_[size_t(s)];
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


float BucketHider::pixelDepth(size_t own) const {
  using DF = Options::DepthFilter;
  const DF f = opts_.depthFilter;
  float m = f == DF::Max ? -kInf : kInf;
  double sum = 0;
  int count = 0;
  for (int k = 0; k < ns_; ++k) {
    float z = z_[own + size_t(k)];
    if (f == DF::Midpoint) {
      const float z2 = z2_[own + size_t(k)];
      z = z2 < kInf ? 0.5f * (z + z2) : kInf;
    }
    if (f == DF::Max) m = std::max(m, z);
    else if (f == DF::Average) {
      if (z < kInf) sum += z, ++count;
    } else {
      m = std::min(m, z);
    }
  }
  if (f == DF::Average) return count ? float(sum / count) : kInf;
  return m;
}

bool BucketHider::store(int s, float z, const C3f& c, const C3f& o, bool matte, Stats& st) {
  float& occ = occ_[size_t(s)];
  const Limits& lim = opts_.limits;
  const float thr = lim.opacityThreshold;
  const bool opaque = std::min({o.x, o.y, o.z}) >= thr && !lim.forceFragmentLists && solid_ < 0;
  if (opaque && !z2_.empty()) {
    // Midpoint depth: the second nearest opaque surface too.
    float& z2 = z2_[size_t(s)];
    if (z < z_[size_t(s)]) z2 = z_[size_t(s)];
    else if (z < z2) z2 = z;
  }
  if (!(z < occ)) return false;  // behind what already hides the sample
  touched_[size_t(s / ns_)] = 1;
  if (opaque) {
    z_[size_t(s)] = z;
    occ = z;
    col_[size_t(s)] = c;
    alpha_[size_t(s)] = matte ? 0.f : 1.f;
    markTile(s);
    return true;
  }
  if (head_.empty()) head_.assign(z_.size(), -1);
  // Insert sorted by depth (stable: after equal depths), bounded length.
  // Links are indices: frags_ may reallocate below.
  int32_t prev = -1, cur = head_[size_t(s)];
  int len = 0;
  while (cur >= 0 && frags_[size_t(cur)].z <= z) {
    prev = cur;
    cur = frags_[size_t(cur)].next;
    ++len;
  }
  if (len >= lim.maxFragments) {
    ++st.fragments_dropped;
    return false;
  }
  frags_.push_back(Frag{z, c, o, cur, matte, !front_, solid_, tie_});
  const int32_t added = int32_t(frags_.size() - 1);
  lastFrag_ = added;
  if (prev < 0) head_[size_t(s)] = added;
  else frags_[size_t(prev)].next = added;
  ++st.fragments;
  // Where the accumulated opacity reaches the threshold the sample is opaque:
  // end the list there. Past the length bound, drop the farthest.
  C3f acc(0.f);
  int count = 0;
  for (int32_t f = head_[size_t(s)]; f >= 0; f = frags_[size_t(f)].next) {
    Frag& fr = frags_[size_t(f)];
    if (fr.solid < 0) acc += (C3f(1.f) - acc) * fr.o;  // a solid's may be cut away: it hides nothing yet
    if (++count >= lim.maxFragments || std::min({acc.x, acc.y, acc.z}) >= thr) {
      if (fr.next >= 0 && count >= lim.maxFragments && std::min({acc.x, acc.y, acc.z}) < thr) ++st.fragments_dropped;
      fr.next = -1;
      if (std::min({acc.x, acc.y, acc.z}) >= thr && fr.z < occ) {
        occ = fr.z;
        markTile(s);
      }
      break;
    }
  }
  return false;
}

void BucketHider::hideMoving(const ShadedGrid& g, bool smooth, Stats& st) {
  // Every vertex projected at every time of the grid's motion.
  // (Or a still grid seen through a lens: one time.)
  const size_t n = size_t(g.verts()), nt = (g.moving() && !tm_.empty()) ? g.mt.size() : 1;
  mv_.resize(n * nt);
  const bool perspective = cam_.perspective();
  constexpr double lim = double(1 << 20);
  for (size_t k = 0; k < nt; ++k)
    for (size_t v = 0; v < n; ++v) {
      const V3f& P = k == 0 ? g.P[v] : g.Pm[(k - 1) * n + v];
      MovingVert& m = mv_[k * n + v];
      m.bad = !isFinite(P) || (perspective && !(P.z > 0.f));
      const V3f r = m.bad ? V3f(0.f) : cam_.toRaster(P);
      m.bad = m.bad || !(std::abs(r.x) <= lim && std::abs(r.y) <= lim);
      m.x = r.x, m.y = r.y;
      m.rz = m.bad ? 0.0 : perspective ? 1.0 / double(P.z) : double(P.z);
    }
  uint64_t tested = 0, hit = 0;
  const double lensPad = lx_.empty() ? 0.0 : opts_.lensRadius(), ifd = lx_.empty() ? 0.0 : 1.0 / opts_.focalDistance;
  const double ppx = cam_.pixelsPerUnit(), ppy = cam_.pixelsPerUnitY();
  for (int j = 0; j < g.nv; ++j)
    for (int i = 0; i < g.nu; ++i) {
      const int a = g.idx(i, j), b = g.idx(i + 1, j), c = g.idx(i + 1, j + 1), d = g.idx(i, j + 1);
      bool bad = false;
      for (size_t k = 0; k < nt; ++k)
        bad |= mv_[k * n + size_t(a)].bad || mv_[k * n + size_t(b)].bad || mv_[k * n + size_t(c)].bad ||
               mv_[k * n + size_t(d)].bad;
      if (bad) {
        ++st.culled_micropolygons;
        continue;
      }
      // Most micropolygons of a grid lie outside a given bucket, blurred
      // or not: their bound over the shutter and the whole lens first.
      {
        double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
        for (size_t k = 0; k < nt; ++k)
          for (int v : {a, b, c, d}) {
            const MovingVert& m = mv_[k * n + size_t(v)];
            const double r = lensPad * std::abs(ifd - m.rz);
            x0 = std::min(x0, m.x - r * ppx), x1 = std::max(x1, m.x + r * ppx);
            y0 = std::min(y0, m.y - r * ppy), y1 = std::max(y1, m.y + r * ppy);
          }
        if (x1 < rx0_ || x0 >= rx0_ + rw_ || y1 < ry0_ || y0 >= ry0_ + rh_) continue;
      }
      C3f fc, fo;
      if (!smooth) {
        fc = (g.Ci[size_t(a)] + g.Ci[size_t(b)] + g.Ci[size_t(c)] + g.Ci[size_t(d)]) * 0.25f;
        fo = g.opaque() ? C3f(1.f)
                        : (g.Oi[size_t(a)] + g.Oi[size_t(b)] + g.Oi[size_t(c)] + g.Oi[size_t(d)]) * 0.25f;
      }
      movingTriangle(g, a, b, c, smooth ? nullptr : &fc, smooth ? nullptr : &fo, tested, hit, st);
      movingTriangle(g, a, c, d, smooth ? nullptr : &fc, smooth ? nullptr : &fo, tested, hit, st);
    }
  st.samples_tested += tested;
  st.samples_hit += hit;
}

void BucketHider::motionSegment(const std::vector<float>& mt, size_t nt, double t, size_t& seg, double& f) {
  seg = 0, f = 0;
  if (nt < 2) return;
  while (seg + 2 < nt && t > mt[seg + 1]) ++seg;
  f = std::clamp((t - mt[seg]) / std::max(1e-12, double(mt[seg + 1]) - mt[seg]), 0.0, 1.0);
}

int BucketHider::slotTimes(int slot, const std::vector<float>& mt, size_t nt, double ts[8]) const {
  // Times bounding the slot's stretch (with every motion time inside it).
  int nts = 0;
  if (nt > 1) {
    const double tA = double(slot) / ns_, tB = double(slot + 1) / ns_;
    ts[nts++] = tA;
    for (size_t k = 0; k < nt && nts < 7; ++k)
      if (mt[k] > tA && mt[k] < tB) ts[nts++] = mt[k];
    ts[nts++] = tB;
  } else {
    ts[nts++] = 0;
  }
  return nts;
}

void BucketHider::lensOffsets(int slot, double c, double& cx0, double& cx1, double& cy0, double& cy1) const {
  const double R = opts_.lensRadius();
  double lx0 = -R, lx1 = R, ly0 = -R, ly1 = R;
  if (tm_.empty()) {
    const float* cb = &cellBox_[size_t(slot) * 4];
    lx0 = cb[0], lx1 = cb[1], ly0 = cb[2], ly1 = cb[3];
  }
  // The raster offsets over the lens box: a linear map of it, so bounded by
  // its corners' (lx ppx c, -ly ppy c without a screen transform).
  cx0 = 1e300, cx1 = -1e300, cy0 = 1e300, cy1 = -1e300;
  for (int k = 0; k < 4; ++k) {
    double dx, dy;
    cam_.lensRaster((k & 1) ? lx1 : lx0, (k & 2) ? ly1 : ly0, dx, dy);
    cx0 = std::min(cx0, dx * c), cx1 = std::max(cx1, dx * c), cy0 = std::min(cy0, dy * c), cy1 = std::max(cy1, dy * c);
  }
}

void BucketHider::hidePoints(const ShadedGrid& g, Stats& st) {
  // Each particle a disk facing the eye, shaded once (its vertex): a sample
  // is covered where it lies within the disk's outline on screen, at the
  // sample's time and lens position; its depth is the centre's.
  const size_t n = size_t(g.verts());
  const bool perspective = cam_.perspective(), lens = !lx_.empty();
  const size_t nt = (g.moving() && !tm_.empty()) ? g.mt.size() : 1;
  const double ifd = lens ? 1.0 / opts_.focalDistance : 0.0;
  constexpr double lim = double(1 << 20);
  uint64_t tested = 0, hit = 0;
  front_ = true;
  std::vector<MovingVert>& at = mv_;
  at.resize(nt);
  for (size_t v = 0; v < n; ++v) {
    bool bad = false;
    for (size_t k = 0; k < nt; ++k) {
      const V3f& P = k == 0 ? g.P[v] : g.Pm[(k - 1) * n + v];
      const bool b = !isFinite(P) || (perspective && !(P.z > 0.f));
      const V3f r = b ? V3f(0.f) : cam_.toRaster(P);
      bad |= b || !(std::abs(r.x) <= lim && std::abs(r.y) <= lim);
      at[k] = MovingVert{r.x, r.y, b ? 0.0 : perspective ? 1.0 / double(P.z) : double(P.z), false};
    }
    if (bad) {
      ++st.culled_micropolygons;
      continue;
    }
    // The disk on screen where the point is at the first time: the ellipse
    // with conjugate semi-diameters d1, d2, the projections of two radii
    // across the view ray (in perspective it scales with 1/z after). A
    // sample at offset X from the centre is inside where |M^-1 X| < 1,
    // M = [d1 d2].
    const V3f& P0 = g.P[v];
    V3f e1(1, 0, 0), e2(0, 1, 0);
    if (perspective) {
      const V3f view = normalizeOr(P0, V3f(0, 0, 1));
      e1 = normalizeOr((std::abs(view.y) < 0.9f ? V3f(0, 1, 0) : V3f(1, 0, 0)).cross(view), V3f(1, 0, 0));
      e2 = view.cross(e1);
    }
    // (Half the difference across the disk: the near and far sides of an
    // off-axis disk project unequally.)
    const float rad = g.radius[v];
    const V3f q1 = cam_.toRaster(P0 + e1 * rad), q2 = cam_.toRaster(P0 + e2 * rad);
    const V3f q1m = cam_.toRaster(P0 - e1 * rad), q2m = cam_.toRaster(P0 - e2 * rad);
    const double ax = 0.5 * (double(q1.x) - q1m.x), ay = 0.5 * (double(q1.y) - q1m.y);
    const double bx = 0.5 * (double(q2.x) - q2m.x), by = 0.5 * (double(q2.y) - q2m.y);
    const double det = ax * by - bx * ay;
    if (!(std::abs(det) > 1e-18)) continue;  // no width
    const double i00 = by / det, i01 = -bx / det, i10 = -ay / det, i11 = ax / det;
    const double hx = std::sqrt(ax * ax + bx * bx), hy = std::sqrt(ay * ay + by * by);  // half extents
    auto scaleAt = [&](double rz) { return perspective ? rz / at[0].rz : 1.0; };
    const C3f& c = g.Ci[v];
    const C3f o = g.oi(v);
    auto test = [&](int s, const MovingVert& m) {
      const double X = double(sx_[size_t(s)]) / kSub - m.x, Y = double(sy_[size_t(s)]) / kSub - m.y, k = scaleAt(m.rz);
      const double u = i00 * X + i01 * Y, w = i10 * X + i11 * Y;
      ++tested;
      if (u * u + w * w >= k * k) return;
      storeSample(g, s, float(perspective ? 1.0 / m.rz : m.rz), int(v), int(v), int(v), 1.f, 0.f, &c, &o, hit, st);
    };
    if (nt == 1 && !lens) {
      const MovingVert& m = at[0];
      const int px0 = std::max(rx0_, int(std::floor(m.x - hx))), px1 = std::min(rx0_ + rw_ - 1, int(std::floor(m.x + hx)));
      const int py0 = std::max(ry0_, int(std::floor(m.y - hy))), py1 = std::min(ry0_ + rh_ - 1, int(std::floor(m.y + hy)));
      for (int py = py0; py <= py1; ++py)
        for (int px = px0; px <= px1; ++px) {
          const int base = (((py - ry0_) * rw_) + (px - rx0_)) * ns_;
          for (int k = 0; k < ns_; ++k) test(base + k, m);
        }
      continue;
    }
    // Blurred: slot by slot, the disk's bound over the slot's stretch of the
    // shutter (or its lens cell), then the slot's one sample in each pixel.
    auto centreAt = [&](size_t seg, double f, double lxs, double lys) {
      const MovingVert& p = at[seg];
      const MovingVert& q = nt > 1 ? at[seg + 1] : p;
      const double rz = p.rz + (q.rz - p.rz) * f, cc = lens ? ifd - rz : 0.0;
      return MovingVert{p.x + (q.x - p.x) * f + lxs * cc, p.y + (q.y - p.y) * f + lys * cc, rz, false};
    };
    for (int slot = 0; slot < ns_; ++slot) {
      double ts[8];
      const int nts = slotTimes(slot, g.mt, tm_.empty() ? 1 : nt, ts);
      double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
      for (int q = 0; q < nts; ++q) {
        size_t seg;
        double f;
        motionSegment(g.mt, nt, ts[q], seg, f);
        const MovingVert m = centreAt(seg, f, 0, 0);
        double cx0 = 0, cx1 = 0, cy0 = 0, cy1 = 0;
        if (lens) lensOffsets(slot, ifd - m.rz, cx0, cx1, cy0, cy1);
        const double k = scaleAt(m.rz);
        x0 = std::min(x0, m.x + cx0 - k * hx), x1 = std::max(x1, m.x + cx1 + k * hx);
        y0 = std::min(y0, m.y + cy0 - k * hy), y1 = std::max(y1, m.y + cy1 + k * hy);
      }
      const int px0 = std::max(rx0_, int(std::floor(x0))), px1 = std::min(rx0_ + rw_ - 1, int(std::floor(x1)));
      const int py0 = std::max(ry0_, int(std::floor(y0))), py1 = std::min(ry0_ + rh_ - 1, int(std::floor(y1)));
      for (int py = py0; py <= py1; ++py)
        for (int px = px0; px <= px1; ++px) {
          const int pix = ((py - ry0_) * rw_) + (px - rx0_);
          const int s = pix * ns_ + int(slotSample_[size_t(pix) * size_t(ns_) + size_t(slot)]);
          size_t seg;
          double f;
          motionSegment(g.mt, nt, nt > 1 ? double(tm_[size_t(s)]) : 0.0, seg, f);
          double lxs = 0.0, lys = 0.0;
          if (lens) cam_.lensRaster(double(lx_[size_t(s)]), double(ly_[size_t(s)]), lxs, lys);
          test(s, centreAt(seg, f, lxs, lys));
        }
    }
  }
  st.samples_tested += tested;
  st.samples_hit += hit;
}

void BucketHider::movingTriangle(const ShadedGrid& g, int ia, int ib, int ic, const C3f* flatC, const C3f* flatO,
                                 uint64_t& tested, uint64_t& hit, Stats& st) {
  const size_t n = size_t(g.verts()), nt = mv_.size() / n;
  const bool lens = !lx_.empty();
  // Thin lens: a vertex at inverse depth rz seen from lens point (lx, ly)
  // moves by (lx, ly) (1/focaldistance - rz) in screen units.
  const double ifd = lens ? 1.0 / opts_.focalDistance : 0.0;
  // Edge functions with their endpoints in vertex order, so that two
  // triangles sharing an edge compute exactly opposite values; a sample on
  // an edge goes to the triangle in which the edge runs from the lower
  // vertex index.
  auto edgeFn = [](const MovingVert& p, int ip, const MovingVert& q, int iq, double x, double y) {
    if (ip < iq) return (q.x - p.x) * (y - p.y) - (q.y - p.y) * (x - p.x);
    return -((p.x - q.x) * (y - q.y) - (p.y - q.y) * (x - q.x));
  };
  const std::vector<float>& mt = g.mt;
  // The vertex v at time f of motion segment seg, seen from the lens point
  // (raster offsets lxs, lys per unit of 1/focaldistance - rz).
  auto at = [&](int v, size_t seg, double f, double lxs, double lys) {
    const MovingVert& p = mv_[seg * n + size_t(v)];
    const MovingVert& q = nt > 1 ? mv_[(seg + 1) * n + size_t(v)] : p;
    const double rz = p.rz + (q.rz - p.rz) * f, c = lens ? ifd - rz : 0.0;
    return MovingVert{p.x + (q.x - p.x) * f + lxs * c, p.y + (q.y - p.y) * f + lys * c, rz, false};
  };
  auto segmentOf = [&](double t, size_t& seg, double& f) { motionSegment(mt, nt, t, seg, f); };
  auto test = [&](int s) {
    size_t seg;
    double f;
    segmentOf(nt > 1 ? double(tm_[size_t(s)]) : 0.0, seg, f);
    double lxs = 0.0, lys = 0.0;
    if (lens) cam_.lensRaster(double(lx_[size_t(s)]), double(ly_[size_t(s)]), lxs, lys);
    const MovingVert A = at(ia, seg, f, lxs, lys), B = at(ib, seg, f, lxs, lys), C = at(ic, seg, f, lxs, lys);
    const double area = edgeFn(A, ia, B, ib, C.x, C.y);
    if (area == 0) return;
    const bool front = (area > 0) != (g.flipFacing != cam_.mirrored());
    if (!g.twoSided && !front) return;
    front_ = front;
    const double X = double(sx_[size_t(s)]) / kSub, Y = double(sy_[size_t(s)]) / kSub;
    ++tested;
    const double sg = area > 0 ? 1.0 : -1.0;
    const double w0 = edgeFn(B, ib, C, ic, X, Y) * sg, w1 = edgeFn(C, ic, A, ia, X, Y) * sg,
                 w2 = edgeFn(A, ia, B, ib, X, Y) * sg;
    // On an edge: inside if this triangle runs it from its lower vertex
    // (for the orientation it has now).
    auto ok = [&](double w, int ip, int iq) { return w > 0 || (w == 0 && ((ip < iq) == (area > 0))); };
    if (!ok(w0, ib, ic) || !ok(w1, ic, ia) || !ok(w2, ia, ib)) return;
    const double l0 = w0 * sg / area, l1 = w1 * sg / area, l2 = 1.0 - l0 - l1;
    const double zi = A.rz * l0 + B.rz * l1 + C.rz * l2;
    const float z = float(cam_.perspective() ? 1.0 / zi : zi);
    storeSample(g, s, z, ia, ib, ic, float(l0), float(l1), flatC, flatO, hit, st);
  };
  // Slot by slot: the triangle's bound over the slot's stretch of the
  // shutter (or its lens cell), then the slot's one sample in each pixel.
  const bool byTime = !tm_.empty();
  for (int slot = 0; slot < ns_; ++slot) {
    double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
    auto extend = [&](const MovingVert& m, double cx0, double cx1, double cy0, double cy1) {
      x0 = std::min(x0, m.x + cx0), x1 = std::max(x1, m.x + cx1), y0 = std::min(y0, m.y + cy0), y1 = std::max(y1, m.y + cy1);
    };
    double ts[8];
    const int nts = slotTimes(slot, mt, byTime ? nt : 1, ts);
    for (int v : {ia, ib, ic}) {
      for (int q = 0; q < nts; ++q) {
        size_t seg;
        double f;
        segmentOf(ts[q], seg, f);
        const MovingVert m = at(v, seg, f, 0, 0);
        if (!lens) {
          extend(m, 0, 0, 0, 0);
        } else {
          double cx0, cx1, cy0, cy1;
          lensOffsets(slot, ifd - m.rz, cx0, cx1, cy0, cy1);
          extend(m, cx0, cx1, cy0, cy1);
        }
      }
    }
    const int px0 = std::max(rx0_, int(std::floor(x0))), px1 = std::min(rx0_ + rw_ - 1, int(std::floor(x1)));
    const int py0 = std::max(ry0_, int(std::floor(y0))), py1 = std::min(ry0_ + rh_ - 1, int(std::floor(y1)));
    for (int py = py0; py <= py1; ++py)
      for (int px = px0; px <= px1; ++px) {
        const int pix = ((py - ry0_) * rw_) + (px - rx0_);
        test(pix * ns_ + int(slotSample_[size_t(pix) * size_t(ns_) + size_t(slot)]));
      }
  }
}

size_t BucketHider::nearestSample(int px, int py) const {
  const int cx = px * kSub + kSub / 2, cy = py * kSub + kSub / 2;
  const size_t base = size_t((((py - ry0_) * rw_) + (px - rx0_)) * ns_);
  size_t best = base;
  int64_t bestD = INT64_MAX;
  for (int k = 0; k < ns_; ++k) {
    const int64_t dx = sx_[base + size_t(k)] - cx, dy = sy_[base + size_t(k)] - cy;
    if (dx * dx + dy * dy < bestD) bestD = dx * dx + dy * dy, best = base + size_t(k);
  }
  return best;
}

bool BucketHider::inside(int n) const {
  const CsgNode& node = opts_.csg[size_t(n)];
  switch (node.op) {
    case CsgNode::Op::Primitive: return csgCount_[size_t(n)] > 0;
    case CsgNode::Op::Union:
      for (int k : node.kids)
        if (inside(k)) return true;
      return false;
    case CsgNode::Op::Intersection:
      for (int k : node.kids)
        if (!inside(k)) return false;
      return !node.kids.empty();
    case CsgNode::Op::Difference:
      if (node.kids.empty() || !inside(node.kids[0])) return false;
      for (size_t k = 1; k < node.kids.size(); ++k)
        if (inside(node.kids[k])) return false;
      return true;
  }
  return false;
}

template <class F>
void BucketHider::visible(size_t s, F&& f) {
  const bool csg = !opts_.csg.empty();
  if (csg && csgCount_.size() != opts_.csg.size()) csgCount_.assign(opts_.csg.size(), 0);
  bool stopped = false;
  if (!head_.empty())
    for (int32_t i = head_[s]; i >= 0;) {
      const Frag& fr = frags_[size_t(i)];
      if (!(fr.z < z_[s])) break;
      int32_t shown = i, next = fr.next;
      if (csg && fr.solid >= 0) {
        // Seen only where the ray crosses the boundary of its whole solid.
        // Crossings of one solid at one depth (coincident faces: a cutter's
        // cap on the solid's face, two boxes sharing a face) are one event,
        // so the order they are sorted in cannot matter: every count of the
        // group changes, then the group is seen if the ray crossed the
        // solid's boundary, as the fragment whose crossing made it so.
        const int root = opts_.csg[size_t(fr.solid)].root;
        const bool before = inside(root);
        const float tie = fr.z + fr.tie + kCsgTie * std::abs(fr.z);
        int n = 0;
        for (int32_t j = i; j >= 0; j = frags_[size_t(j)].next, ++n) {
          const Frag& g = frags_[size_t(j)];
          if (g.solid < 0 || !(g.z <= tie + g.tie) || !(g.z < z_[s]) || opts_.csg[size_t(g.solid)].root != root) break;
          if (csgCount_[size_t(g.solid)] == 0) csgTouched_.push_back(g.solid);
          csgCount_[size_t(g.solid)] += g.back ? -1 : 1;
          next = g.next;
        }
        if (stopped || inside(root) == before) {  // (once stopped: only counting, for open solids)
          i = next;
          continue;
        }
        if (n > 1)
          for (int32_t j = i; j != next; j = frags_[size_t(j)].next) {
            const Frag& g = frags_[size_t(j)];
            const int d = g.back ? -1 : 1;
            csgCount_[size_t(g.solid)] -= d;
            const bool without = inside(root);
            csgCount_[size_t(g.solid)] += d;
            if (without == before) {
              shown = j;
              break;
            }
          }
      }
      i = next;
      if (stopped) continue;
      const Frag& sf = frags_[size_t(shown)];
      if (f(sf.z, sf.c, sf.o, sf.matte, shown)) {
        stopped = true;
        if (!countCsg_) break;
      }
    }
  if (!stopped && z_[s] < kInf) f(z_[s], col_[s], C3f(1.f), alpha_[s] == 0.f, -1);
  if (countCsg_ && !csgTouched_.empty()) {
    // A ray that went all the way through (nothing opaque but solids in
    // front of their far sides, every fragment kept) leaves every closed
    // solid it entered: else a solid is open.
    bool open = false;
    if (!(z_[s] < kInf))
      for (int n : csgTouched_) open |= csgCount_[size_t(n)] != 0;
    ++csgSamples_;
    csgOpen_ += open;
  }
  for (int n : csgTouched_) csgCount_[size_t(n)] = 0;
  csgTouched_.clear();
}

void BucketHider::resolveDeep(FrameBuffer& fb, Stats& st) {
  struct Entry {
    float z;
    float c[3], a;  // weighted contributions to the flat pixel
  };
  thread_local std::vector<Entry> entries;
  const float thr = opts_.limits.opacityThreshold;
  for (int py = by0_; py < by1_; ++py)
    for (int px = bx0_; px < bx1_; ++px) {
      const int cx = px * kSub + kSub / 2, cy = py * kSub + kSub / 2;
      entries.clear();
      double wsum = 0;
      for (int qy = py - margin_y_; qy <= py + margin_y_; ++qy)
        for (int qx = px - margin_x_; qx <= px + margin_x_; ++qx) {
          const size_t qpix = size_t(((qy - ry0_) * rw_) + (qx - rx0_));
          for (int k = 0; k < ns_; ++k) {
            const size_t s = qpix * size_t(ns_) + size_t(k);
            const float w = filter_(sx_[s] - cx, sy_[s] - cy);
            if (w == 0.f) continue;
            wsum += w;
            if (!touched_[qpix]) continue;
            // The sample's fragments front to back, as resolve composites them.
            C3f T(1.f);
            visible(s, [&](float z, const C3f& c, const C3f& o, bool matte, int32_t) {
              const C3f tc = T * c;
              const float ta = matte ? 0.f : (T.x * o.x + T.y * o.y + T.z * o.z) * (1.f / 3.f);
              entries.push_back(Entry{z, {w * tc.x, w * tc.y, w * tc.z}, w * ta});
              T *= C3f(1.f) - o;
              return std::max({T.x, T.y, T.z}) <= 1.f - thr;
            });
          }
        }
      const size_t pix = size_t(py - fb.y0) * size_t(fb.width) + size_t(px - fb.x0);
      if (entries.empty() || wsum == 0) continue;
      std::stable_sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return a.z < b.z; });
      const float k = float(1.0 / wsum);
      double A = 0;  // alpha so far (flat)
      int count = 0;
      for (size_t i = 0; i < entries.size();) {
        // Fragments within 0.5% of the first's depth: one deep sample.
        const float zf = entries[i].z;
        double c[3] = {0, 0, 0}, a = 0;
        float zb = zf;
        for (; i < entries.size() && entries[i].z <= zf + 5e-3f * std::abs(zf); ++i) {
          for (int q = 0; q < 3; ++q) c[q] += double(entries[i].c[q]) * k;
          a += double(entries[i].a) * k;
          zb = entries[i].z;
        }
        const double rest = 1.0 - A;  // what the samples in front leave
        if (rest <= 1e-7) {
          ++st.deep_dropped;
          continue;
        }
        const double alpha = std::clamp(a / rest, 0.0, 1.0);
        for (int q = 0; q < 3; ++q) fb.deepSamples.push_back(float(c[q] / rest));
        fb.deepSamples.push_back(float(alpha));
        fb.deepSamples.push_back(zf);
        fb.deepSamples.push_back(zb);
        A += a;
        ++count;
      }
      fb.deepCount[pix] = count;
      st.deep_samples += uint64_t(count);
    }
}

void BucketHider::resolve(FrameBuffer& fb, Stats& st) {
  if (!fb.deepCount.empty() && ready_) resolveDeep(fb, st);
  if (!ready_) {
    // Nothing was hidden in this bucket: empty pixels.
    for (int py = by0_; py < by1_; ++py)
      for (int px = bx0_; px < bx1_; ++px) {
        const size_t pix = size_t(py - fb.y0) * size_t(fb.width) + size_t(px - fb.x0);
        for (int c = 0; c < 4; ++c) fb.rgba[pix * 4 + size_t(c)] = 0.f;
        fb.z[pix] = kInf;
        for (size_t a = 0; a < opts_.aovs.size() && a < fb.aov.size(); ++a)
          for (int q = 0; q < opts_.aovs[a].comps; ++q) fb.aov[a][pix * size_t(opts_.aovs[a].comps) + size_t(q)] = 0.f;
      }
    ++st.buckets;
    return;
  }
  const size_t n = z_.size();
  resolved_.resize(n);
  resolvedA_.resize(n);
  if (aovComps_) resolvedAov_.assign(n * size_t(aovComps_), 0.f);
  for (auto& r : res_) r.resize(n);
  const float thr = opts_.limits.opacityThreshold;
  for (size_t s = 0; s < n; ++s) {
    if (!touched_[s / size_t(ns_)]) {
      // Nothing stored at this pixel: every sample is empty.
      const size_t end = (s / size_t(ns_) + 1) * size_t(ns_);
      for (; s < end; ++s) {
        resolved_[s] = C3f(0.f), resolvedA_[s] = 0.f;
        res_[0][s] = res_[1][s] = res_[2][s] = res_[3][s] = 0.f;
      }
      --s;
      continue;
    }
    // Front to back: colour and alpha through the transmittance T; a matte
    // fragment attenuates what lies behind it and adds neither.
    C3f c(0.f), a(0.f), T(1.f);
    // Output variables: colour-like ones composite through the fragments
    // as Ci does (each weighted by its opacity), the others take the
    // nearest opaque surface's.
    float* av = aovComps_ ? &resolvedAov_[s * size_t(aovComps_)] : nullptr;
    if (av) {
      const float* opaque = &aovSamples_[s * size_t(aovComps_)];
      for (int q = 0; q < aovComps_; ++q) av[q] = aovComposite_[size_t(q)] ? 0.f : opaque[q];
    }
    countCsg_ = !opts_.csg.empty();
    visible(s, [&](float, const C3f& fc, const C3f& fo, bool matte, int32_t fi) {
      if (av) {
        const float w = (T.x * fo.x + T.y * fo.y + T.z * fo.z) * (1.f / 3.f);
        const float* src = fi >= 0 ? &fragAov_[size_t(fi) * size_t(aovComps_)] : &aovSamples_[s * size_t(aovComps_)];
        for (int q = 0; q < aovComps_; ++q)
          if (aovComposite_[size_t(q)]) av[q] += w * src[q];
      }
      c += T * fc;
      if (!matte) a += T * fo;
      T *= C3f(1.f) - fo;
      return std::max({T.x, T.y, T.z}) <= 1.f - thr;
    });
    countCsg_ = false;
    resolved_[s] = c;
    resolvedA_[s] = (a.x + a.y + a.z) * (1.f / 3.f);
    res_[0][s] = c.x, res_[1][s] = c.y, res_[2][s] = c.z, res_[3][s] = resolvedA_[s];
  }
  st.csg_samples += csgSamples_, st.csg_open_samples += csgOpen_;
  csgSamples_ = csgOpen_ = 0;
  if (filter_.separable() && aovComps_ == 0) {
    // Separable: each sample's weights towards the pixels d = -m..m away,
    // once; then each pixel sums its neighbours' samples, contiguous.
    const int nxw = 2 * margin_x_ + 1, nyw = 2 * margin_y_ + 1;
    wxs_.resize(size_t(nxw) * n);
    wys_.resize(size_t(nyw) * n);
    for (size_t s = 0; s < n; ++s) {
      const int ox = int(offx_[s]) - kSub / 2, oy = int(offy_[s]) - kSub / 2;  // from its own pixel's centre
      for (int d = -margin_x_; d <= margin_x_; ++d) wxs_[size_t(d + margin_x_) * n + s] = filter_.wx(ox - d * kSub);
      for (int d = -margin_y_; d <= margin_y_; ++d) wys_[size_t(d + margin_y_) * n + s] = filter_.wy(oy - d * kSub);
    }
    const int ns = ns_;
    for (int py = by0_; py < by1_; ++py)
      for (int px = bx0_; px < bx1_; ++px) {
        float acc[4] = {0, 0, 0, 0}, wsum = 0;
        for (int qy = py - margin_y_; qy <= py + margin_y_; ++qy)
          for (int qx = px - margin_x_; qx <= px + margin_x_; ++qx) {
            const size_t qpix = size_t(((qy - ry0_) * rw_) + (qx - rx0_));
            if (!touched_[qpix]) {
              // Empty samples add weight only.
              const float* __restrict wx = &wxs_[size_t(px - qx + margin_x_) * n + qpix * size_t(ns)];
              const float* __restrict wy = &wys_[size_t(py - qy + margin_y_) * n + qpix * size_t(ns)];
              float sw = 0;
              for (int k = 0; k < ns; ++k) sw += wx[k] * wy[k];
              wsum += sw;
              continue;
            }
            const size_t base = qpix * size_t(ns);
            // Sample in pixel q, target pixel p: p = q + d.
            const float* __restrict wx = &wxs_[size_t(px - qx + margin_x_) * n + base];
            const float* __restrict wy = &wys_[size_t(py - qy + margin_y_) * n + base];
            const float *__restrict r = &res_[0][base], *__restrict gg = &res_[1][base], *__restrict bb = &res_[2][base],
                        *__restrict aa = &res_[3][base];
            float s0 = 0, s1 = 0, s2 = 0, s3 = 0, sw = 0;
            for (int k = 0; k < ns; ++k) {
              const float w = wx[k] * wy[k];
              s0 += w * r[k], s1 += w * gg[k], s2 += w * bb[k], s3 += w * aa[k], sw += w;
            }
            acc[0] += s0, acc[1] += s1, acc[2] += s2, acc[3] += s3, wsum += sw;
          }
        const float zmin = pixelDepth(size_t((((py - ry0_) * rw_) + (px - rx0_)) * ns));
        const size_t pix = size_t(py - fb.y0) * size_t(fb.width) + size_t(px - fb.x0);
        float* out = &fb.rgba[pix * 4];
        if (wsum == 0) {
          // No sample under a filter narrower than the samples' spacing:
          // the pixel's sample nearest its centre.
          const size_t s = nearestSample(px, py);
          for (int c = 0; c < 4; ++c) out[c] = res_[c][s];
        } else {
          const float k = 1.f / wsum;
          for (int c = 0; c < 4; ++c) out[c] = acc[c] * k;
        }
        fb.z[pix] = zmin;
      }
    ++st.buckets;
    return;
  }
  // Pixel filter over the samples around each pixel centre.
  for (int py = by0_; py < by1_; ++py)
    for (int px = bx0_; px < bx1_; ++px) {
      const int cx = px * kSub + kSub / 2, cy = py * kSub + kSub / 2;
      double acc[4] = {0, 0, 0, 0}, wsum = 0;
      double aacc[64] = {0};  // output variables (at most 64 floats a pixel)
      const int na = std::min(aovComps_, 64);
      const float zmin = pixelDepth(size_t((((py - ry0_) * rw_) + (px - rx0_)) * ns_));
      for (int qy = py - margin_y_; qy <= py + margin_y_; ++qy)
        for (int qx = px - margin_x_; qx <= px + margin_x_; ++qx) {
          int base = (((qy - ry0_) * rw_) + (qx - rx0_)) * ns_;
          for (int k = 0; k < ns_; ++k) {
            size_t s = size_t(base + k);
            float w = filter_(sx_[s] - cx, sy_[s] - cy);
            if (w == 0.f) continue;
            acc[0] += double(w) * resolved_[s].x;
            acc[1] += double(w) * resolved_[s].y;
            acc[2] += double(w) * resolved_[s].z;
            acc[3] += double(w) * resolvedA_[s];
            for (int q = 0; q < na; ++q) aacc[q] += double(w) * resolvedAov_[s * size_t(aovComps_) + size_t(q)];
            wsum += w;
          }
        }
      const size_t pix = size_t(py - fb.y0) * size_t(fb.width) + size_t(px - fb.x0);
      float* out = &fb.rgba[pix * 4];
      double k = wsum != 0 ? 1.0 / wsum : 0.0;
      if (wsum == 0) {
        // No sample under a filter narrower than the samples' spacing: the
        // pixel's sample nearest its centre, for the image and its variables.
        const size_t s = nearestSample(px, py);
        acc[0] = resolved_[s].x, acc[1] = resolved_[s].y, acc[2] = resolved_[s].z, acc[3] = resolvedA_[s];
        for (int q = 0; q < na; ++q) aacc[q] = resolvedAov_[s * size_t(aovComps_) + size_t(q)];
        k = 1.0;
      }
      for (int ch = 0; ch < 4; ++ch) out[ch] = float(acc[ch] * k);
      fb.z[pix] = zmin;
      // Nearest-rule variables (object ids): the pixel's own sample with
      // the nearest opaque surface, not a blend of neighbours.
      size_t nearest = SIZE_MAX;
      float zn = kInf;
      const size_t own = size_t((((py - ry0_) * rw_) + (px - rx0_)) * ns_);
      for (int q = 0; q < ns_; ++q)
        if (z_[own + size_t(q)] < zn) zn = z_[own + size_t(q)], nearest = own + size_t(q);
      for (size_t a = 0, off = 0; a < opts_.aovs.size() && a < fb.aov.size(); ++a) {
        const int c = opts_.aovs[a].comps;
        const bool near = opts_.aovs[a].rule == AovSpec::Rule::Nearest;
        for (int q = 0; q < c && int(off) + q < na; ++q)
          fb.aov[a][pix * size_t(c) + size_t(q)] =
              near ? (nearest == SIZE_MAX ? 0.f : aovSamples_[nearest * size_t(aovComps_) + off + size_t(q)])
                   : float(aacc[off + size_t(q)] * k);
        off += size_t(c);
      }
    }
  ++st.buckets;
}

}  // namespace spangle
