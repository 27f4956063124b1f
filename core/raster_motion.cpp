// The blurred rasterizer (motion blur, depth of field: each sample sees the
// micropolygons where they are at its own time and lens position, tested
// per sample slot), and particles (a disk a vertex, still or blurred).
#include "core/rasterizers.h"

#include "core/filter.h"
#include "core/hider_internal.h"

#ifdef __SSSE3__
#include <tmmintrin.h>
#endif

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace spangle {

using namespace hider_detail;

namespace {

/// A raster box.
struct Box {
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  void add(double x, double y) { x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y); }
};

/// A micropolygon's bound without the lens and its range of
/// 1/focaldistance - 1/z (cmin, cmax), from its vertices.
struct Reach {
  Box box;
  double cmin = 1e300, cmax = -1e300;
  void add(double x, double y, double rz, double ifd) {
    box.add(x, y);
    cmin = std::min(cmin, ifd - rz), cmax = std::max(cmax, ifd - rz);
  }
};

/// Grows b by a slot's lens box: d is its range of raster offsets per unit
/// of 1/focaldistance - 1/z (x min, x max, y min, y max over the box's
/// corners). The offsets are linear in that, so their extremes over its
/// range [cmin, cmax] are among the four products of the ends (rounding is
/// monotone: the same as the extremes over every corner).
void addLens(const double* d, double cmin, double cmax, Box& b) {
  const double x0 = d[0] * cmin, x1 = d[0] * cmax, x2 = d[1] * cmin, x3 = d[1] * cmax;
  const double y0 = d[2] * cmin, y1 = d[2] * cmax, y2 = d[3] * cmin, y3 = d[3] * cmax;
  b.x0 += std::min(std::min(x0, x1), std::min(x2, x3)), b.x1 += std::max(std::max(x0, x1), std::max(x2, x3));
  b.y0 += std::min(std::min(y0, y1), std::min(y2, y3)), b.y1 += std::max(std::max(y0, y1), std::max(y2, y3));
}

/// A micropolygon's bound without the lens (bucket-relative raster, padded)
/// and its range of 1/focaldistance - 1/z.
struct LensBound {
  float x0, x1, y0, y1, cl, ch;
};

/// Writes to out the pixels (pix0 + i) of the len samples (positions X, Y,
/// lens offsets LX, LY per unit of 1/focaldistance - 1/z) that can see the
/// micropolygon bounded by b through their own lens position, and returns
/// how many; out has room for len rounded up to 4, and the inputs can be
/// read that far. The same float tests as the scalar loop below, four at a
/// time: what is kept does not depend on which runs.
int packSeen(const float* X, const float* Y, const float* LX, const float* LY, int len, const LensBound& b, int pix0,
             int* out) {
  int m = 0;
  int i = 0;
#ifdef __SSSE3__
  // Shuffles moving the kept lanes of four to the front, by their mask.
  static const auto kPack = [] {
    struct Table {
      alignas(16) uint8_t c[16][16];
    } t{};
    for (int mask = 0; mask < 16; ++mask) {
      int k = 0;
      for (int lane = 0; lane < 4; ++lane)
        if (mask & (1 << lane)) {
          for (int byte = 0; byte < 4; ++byte) t.c[mask][4 * k + byte] = uint8_t(4 * lane + byte);
          ++k;
        }
      for (; k < 4; ++k)
        for (int byte = 0; byte < 4; ++byte) t.c[mask][4 * k + byte] = 0x80;
    }
    return t;
  }();
  const __m128 cl = _mm_set1_ps(b.cl), ch = _mm_set1_ps(b.ch);
  const __m128 x0 = _mm_set1_ps(b.x0), x1 = _mm_set1_ps(b.x1), y0 = _mm_set1_ps(b.y0), y1 = _mm_set1_ps(b.y1);
  const __m128i lane = _mm_setr_epi32(0, 1, 2, 3);
  for (; i < len; i += 4) {
    const __m128 lx = _mm_loadu_ps(LX + i), ly = _mm_loadu_ps(LY + i);
    const __m128 x = _mm_loadu_ps(X + i), y = _mm_loadu_ps(Y + i);
    const __m128 ax = _mm_mul_ps(lx, cl), bx = _mm_mul_ps(lx, ch), ay = _mm_mul_ps(ly, cl), by = _mm_mul_ps(ly, ch);
    __m128 in = _mm_and_ps(_mm_cmpge_ps(x, _mm_add_ps(x0, _mm_min_ps(ax, bx))),
                           _mm_cmple_ps(x, _mm_add_ps(x1, _mm_max_ps(ax, bx))));
    in = _mm_and_ps(in, _mm_and_ps(_mm_cmpge_ps(y, _mm_add_ps(y0, _mm_min_ps(ay, by))),
                                   _mm_cmple_ps(y, _mm_add_ps(y1, _mm_max_ps(ay, by)))));
    const __m128i idx = _mm_add_epi32(_mm_set1_epi32(i), lane);
    in = _mm_and_ps(in, _mm_castsi128_ps(_mm_cmplt_epi32(idx, _mm_set1_epi32(len))));
    const int mask = _mm_movemask_ps(in);
    const __m128i pix = _mm_shuffle_epi8(_mm_add_epi32(idx, _mm_set1_epi32(pix0)),
                                         _mm_load_si128(reinterpret_cast<const __m128i*>(kPack.c[mask])));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + m), pix);
    m += __builtin_popcount(unsigned(mask));
  }
#endif
  for (; i < len; ++i) {
    const float ax = LX[i] * b.cl, bx = LX[i] * b.ch, ay = LY[i] * b.cl, by = LY[i] * b.ch;
    out[m] = pix0 + i;
    m += (X[i] >= b.x0 + std::min(ax, bx)) & (X[i] <= b.x1 + std::max(ax, bx)) & (Y[i] >= b.y0 + std::min(ay, by)) &
         (Y[i] <= b.y1 + std::max(ay, by));
  }
  return m;
}

}  // namespace

template <class F>
void MotionRasterizer::forSlotSamples(int slot, double x0, double x1, double y0, double y1, F&& f) const {
  int px0, px1, py0, py1;
  pixelSpan(x0, x1, v_.rx0, v_.rx0 + v_.rw - 1, px0, px1);
  pixelSpan(y0, y1, v_.ry0, v_.ry0 + v_.rh - 1, py0, py1);
  for (int py = py0; py <= py1; ++py)
    for (int px = px0; px <= px1; ++px) {
      const int pix = ((py - v_.ry0) * v_.rw) + (px - v_.rx0);
      f(pix * v_.ns + int(v_.pat.slotSample[size_t(pix) * size_t(v_.ns) + size_t(slot)]));
    }
}

void MotionRasterizer::hide(const ShadedGrid& g, bool smooth, Stats& st) {
  src_.solid = g.solid;
  // Every vertex projected at every time of the grid's motion.
  // (Or a still grid seen through a lens: one time.)
  const size_t n = size_t(g.verts()), nt = (g.moving() && !v_.pat.tm.empty()) ? g.mt.size() : 1;
  mv_.resize(n * nt);
  const bool perspective = v_.cam.perspective();
  constexpr double lim = double(1 << 20);
  // A moving vertex nearer than the near plane at some time but not all
  // (a camera dollying over a ground plane) "crosses": its micropolygons
  // are drawn at the times all their vertices are in front (clippedQuad);
  // a vertex not finite at some time drops its micropolygons.
  cross_.assign(n, 0);
  const float zNear = v_.cam.nearClip();
  for (size_t k = 0; k < nt; ++k)
    for (size_t v = 0; v < n; ++v) {
      const V3f& P = k == 0 ? g.P[v] : g.Pm[(k - 1) * n + v];
      MovingVert& m = mv_[k * n + v];
      bool near = perspective && !(P.z > (nt > 1 ? zNear : 0.f));
      m.bad = !isFinite(P) || (near && nt == 1);
      const V3f r = m.bad || near ? V3f(0.f) : v_.cam.toRaster(P);
      near = near || !(std::abs(r.x) <= lim && std::abs(r.y) <= lim);
      if (nt == 1) m.bad = m.bad || near;
      else if (near) cross_[v] = 1;
      m.x = r.x, m.y = r.y;
      m.rz = m.bad || near ? 0.0 : perspective ? 1.0 / double(P.z) : double(P.z);
    }
  slotTables(g, n, nt);
  uint64_t tested = 0, hit = 0;
  const double lensPad = v_.pat.lx.empty() ? 0.0 : v_.opts.lensRadius(), ifd = v_.pat.lx.empty() ? 0.0 : 1.0 / v_.opts.focalDistance;
  const double ppx = v_.cam.pixelsPerUnit(), ppy = v_.cam.pixelsPerUnitY();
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
      const bool crosses = cross_[size_t(a)] | cross_[size_t(b)] | cross_[size_t(c)] | cross_[size_t(d)];
      // Most micropolygons of a grid lie outside a given bucket, blurred
      // or not: their bound over the shutter and the whole lens first.
      if (!crosses) {
        double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
        for (size_t k = 0; k < nt; ++k)
          for (int v : {a, b, c, d}) {
            const MovingVert& m = mv_[k * n + size_t(v)];
            const double r = lensPad * std::abs(ifd - m.rz);
            x0 = std::min(x0, m.x - r * ppx), x1 = std::max(x1, m.x + r * ppx);
            y0 = std::min(y0, m.y - r * ppy), y1 = std::max(y1, m.y + r * ppy);
          }
        if (x1 < v_.rx0 || x0 >= v_.rx0 + v_.rw || y1 < v_.ry0 || y0 >= v_.ry0 + v_.rh) continue;
      }
      C3f fc, fo;
      if (!smooth) {
        fc = (g.Ci[size_t(a)] + g.Ci[size_t(b)] + g.Ci[size_t(c)] + g.Ci[size_t(d)]) * 0.25f;
        fo = g.opaque() ? C3f(1.f)
                        : (g.Oi[size_t(a)] + g.Oi[size_t(b)] + g.Oi[size_t(c)] + g.Oi[size_t(d)]) * 0.25f;
      }
      if (crosses) clippedQuad(g, {a, b, c, d}, smooth ? nullptr : &fc, smooth ? nullptr : &fo, tested, hit, st);
      else movingQuad(g, {a, b, c, d}, smooth ? nullptr : &fc, smooth ? nullptr : &fo, tested, hit, st);
    }
  st.samples_tested += tested;
  st.samples_hit += hit;
}

void MotionRasterizer::motionSegment(const std::vector<float>& mt, size_t nt, double t, size_t& seg, double& f) {
  seg = 0, f = 0;
  if (nt < 2) return;
  while (seg + 2 < nt && t > mt[seg + 1]) ++seg;
  f = std::clamp((t - mt[seg]) / std::max(1e-12, double(mt[seg + 1]) - mt[seg]), 0.0, 1.0);
}

const std::vector<double>& MotionRasterizer::slotTimes(int slot, const std::vector<float>& mt, size_t nt) {
  // Times bounding the slot's stretch, with every motion time inside it:
  // motion is linear between motion times, so these bound it all.
  ts_.clear();
  if (nt > 1) {
    const double tA = v_.pat.slotEdge[size_t(slot)], tB = v_.pat.slotEdge[size_t(slot) + 1];
    ts_.push_back(tA);
    for (size_t k = 0; k < nt; ++k)
      if (mt[k] > tA && mt[k] < tB) ts_.push_back(mt[k]);
    ts_.push_back(tB);
  } else {
    ts_.push_back(0);
  }
  return ts_;
}

void MotionRasterizer::beginBucket() {
  // The samples slot by slot (for each slot, its sample in each pixel, in
  // raster order), as floats relative to the bucket's corner: what the
  // row kernel reads in a line. Positions are exact (1/256 pixel steps);
  // lens positions are their raster offsets per unit of 1/focaldistance - 1/z.
  const size_t P = size_t(v_.rw) * size_t(v_.rh), ns = size_t(v_.ns);
  const bool lens = !v_.pat.lx.empty(), byTime = !v_.pat.tm.empty();
  if (!v_.pat.slotSample.empty()) {
    // (Four more than the samples: packSeen reads runs four at a time.)
    slotX_.resize(P * ns + 4), slotY_.resize(P * ns + 4);
    slotLx_.resize(lens ? P * ns + 4 : 0), slotLy_.resize(lens ? P * ns + 4 : 0), slotT_.resize(byTime ? P * ns : 0);
    for (size_t pix = 0; pix < P; ++pix)
      for (size_t slot = 0; slot < ns; ++slot) {
        const size_t s = pix * ns + v_.pat.slotSample[pix * ns + slot], o = slot * P + pix;
        slotX_[o] = float(double(v_.pat.sx[s]) / kSub - v_.rx0), slotY_[o] = float(double(v_.pat.sy[s]) / kSub - v_.ry0);
        if (lens) {
          double dx, dy;
          v_.cam.lensRaster(double(v_.pat.lx[s]), double(v_.pat.ly[s]), dx, dy);
          slotLx_[o] = float(dx), slotLy_[o] = float(dy);
        }
        if (byTime) slotT_[o] = v_.pat.tm[s];
      }
  }
  // Each slot's lens box (its lens cell, or the whole lens under motion
  // blur) as the range of its corners' raster offsets per unit of
  // 1/focaldistance - 1/z: addLens scales it.
  lensRange_.resize(size_t(v_.ns) * 4);
  if (v_.pat.lx.empty()) return;
  const double R = v_.opts.lensRadius();
  for (int slot = 0; slot < v_.ns; ++slot) {
    double lx0 = -R, lx1 = R, ly0 = -R, ly1 = R;
    if (v_.pat.tm.empty()) {
      const float* cb = &v_.pat.cellBox[size_t(slot) * 4];
      lx0 = cb[0], lx1 = cb[1], ly0 = cb[2], ly1 = cb[3];
    }
    double* out = &lensRange_[size_t(slot) * 4];
    out[0] = out[2] = 1e300, out[1] = out[3] = -1e300;
    for (int k = 0; k < 4; ++k) {
      double dx, dy;
      v_.cam.lensRaster((k & 1) ? lx1 : lx0, (k & 2) ? ly1 : ly0, dx, dy);
      out[0] = std::min(out[0], dx), out[1] = std::max(out[1], dx);
      out[2] = std::min(out[2], dy), out[3] = std::max(out[3], dy);
    }
  }
}

void MotionRasterizer::hidePoints(const ShadedGrid& g, Stats& st) {
  src_.solid = g.solid;
  // Each particle a disk facing the eye, shaded once (its vertex): a sample
  // is covered where it lies within the disk's outline on screen, at the
  // sample's time and lens position; its depth is the centre's.
  const size_t n = size_t(g.verts());
  const bool perspective = v_.cam.perspective(), lens = !v_.pat.lx.empty();
  const size_t nt = (g.moving() && !v_.pat.tm.empty()) ? g.mt.size() : 1;
  const double ifd = lens ? 1.0 / v_.opts.focalDistance : 0.0;
  constexpr double lim = double(1 << 20);
  uint64_t tested = 0, hit = 0;
  src_.front = true;
  std::vector<MovingVert>& at = mv_;
  at.resize(nt);
  for (size_t v = 0; v < n; ++v) {
    bool bad = false;
    for (size_t k = 0; k < nt; ++k) {
      const V3f& P = k == 0 ? g.P[v] : g.Pm[(k - 1) * n + v];
      const bool b = !isFinite(P) || (perspective && !(P.z > 0.f));
      const V3f r = b ? V3f(0.f) : v_.cam.toRaster(P);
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
    const V3f q1 = v_.cam.toRaster(P0 + e1 * rad), q2 = v_.cam.toRaster(P0 + e2 * rad);
    const V3f q1m = v_.cam.toRaster(P0 - e1 * rad), q2m = v_.cam.toRaster(P0 - e2 * rad);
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
      const double X = double(v_.pat.sx[size_t(s)]) / kSub - m.x, Y = double(v_.pat.sy[size_t(s)]) / kSub - m.y, k = scaleAt(m.rz);
      const double u = i00 * X + i01 * Y, w = i10 * X + i11 * Y;
      ++tested;
      if (u * u + w * w >= k * k) return;
      store_.put(g, s, float(perspective ? 1.0 / m.rz : m.rz), int(v), int(v), int(v), 1.f, 0.f, &c, &o, src_, hit, st);
    };
    if (nt == 1 && !lens) {
      const MovingVert& m = at[0];
      int px0, px1, py0, py1;
      pixelSpan(m.x - hx, m.x + hx, v_.rx0, v_.rx0 + v_.rw - 1, px0, px1);
      pixelSpan(m.y - hy, m.y + hy, v_.ry0, v_.ry0 + v_.rh - 1, py0, py1);
      for (int py = py0; py <= py1; ++py)
        for (int px = px0; px <= px1; ++px) {
          const int base = (((py - v_.ry0) * v_.rw) + (px - v_.rx0)) * v_.ns;
          for (int k = 0; k < v_.ns; ++k) test(base + k, m);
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
    for (int slot = 0; slot < v_.ns; ++slot) {
      double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
      for (const double t : slotTimes(slot, g.mt, v_.pat.tm.empty() ? 1 : nt)) {
        size_t seg;
        double f;
        motionSegment(g.mt, nt, t, seg, f);
        const MovingVert m = centreAt(seg, f, 0, 0);
        const double k = scaleAt(m.rz);
        Box d{m.x - k * hx, m.x + k * hx, m.y - k * hy, m.y + k * hy};
        if (lens) addLens(&lensRange_[size_t(slot) * 4], ifd - m.rz, ifd - m.rz, d);
        x0 = std::min(x0, d.x0), x1 = std::max(x1, d.x1), y0 = std::min(y0, d.y0), y1 = std::max(y1, d.y1);
      }
      forSlotSamples(slot, x0, x1, y0, y1, [&](int s) {
        size_t seg;
        double f;
        motionSegment(g.mt, nt, nt > 1 ? double(v_.pat.tm[size_t(s)]) : 0.0, seg, f);
        double lxs = 0.0, lys = 0.0;
        if (lens) v_.cam.lensRaster(double(v_.pat.lx[size_t(s)]), double(v_.pat.ly[size_t(s)]), lxs, lys);
        test(s, centreAt(seg, f, lxs, lys));
      });
    }
  }
  st.samples_tested += tested;
  st.samples_hit += hit;
}

void MotionRasterizer::slotTables(const ShadedGrid& g, size_t n, size_t nt) {
  // Per slot: the motion segment its samples fall in (one, unless a motion
  // time lies inside the slot), and every vertex at each slot boundary
  // time (SamplePattern::slotEdge): what the slot bounds are made of.
  const int ns = v_.ns;
  const bool byTime = !v_.pat.tm.empty() && nt > 1;
  slots_.assign(size_t(ns), SlotSeg{});
  bpos_.clear();
  if (!byTime) return;
  for (int slot = 0; slot < ns; ++slot) {
    const std::vector<double>& ts = slotTimes(slot, g.mt, nt);
    SlotSeg& sl = slots_[size_t(slot)];
    double f;
    motionSegment(g.mt, nt, 0.5 * (ts.front() + ts.back()), sl.seg, f);
    sl.one = ts.size() == 2;
    sl.t0 = g.mt[sl.seg], sl.inv = 1.0 / std::max(1e-12, double(g.mt[sl.seg + 1]) - g.mt[sl.seg]);
  }
  const size_t nb = size_t(ns) + 1;
  bpos_.resize(n * nb);
  for (size_t k = 0; k < nb; ++k) {
    size_t seg;
    double f;
    motionSegment(g.mt, nt, v_.pat.slotEdge[k], seg, f);
    for (size_t v = 0; v < n; ++v) {
      const MovingVert& p = mv_[seg * n + v];
      const MovingVert& r = mv_[(seg + 1) * n + v];
      bpos_[v * nb + k] = MovingVert{p.x + (r.x - p.x) * f, p.y + (r.y - p.y) * f, p.rz + (r.rz - p.rz) * f, false};
    }
  }
}

void MotionRasterizer::movingQuad(const ShadedGrid& g, const int (&q)[4], const C3f* flatC, const C3f* flatO,
                                  uint64_t& tested, uint64_t& hit, Stats& st) {
  const size_t n = size_t(g.verts()), nt = mv_.size() / n;
  const bool lens = !v_.pat.lx.empty(), byTime = !v_.pat.tm.empty() && nt > 1;
  // Thin lens: a vertex at inverse depth rz seen from lens point (lx, ly)
  // moves by (lx, ly) (1/focaldistance - rz) in screen units.
  const double ifd = lens ? 1.0 / v_.opts.focalDistance : 0.0;
  const float ifdf = float(ifd);
  const std::vector<float>& mt = g.mt;
  // The bound's vertex v at time f of motion segment seg, with the lens at
  // the centre (its offsets are added as the lens box's).
  auto at = [&](int v, size_t seg, double f) {
    const MovingVert& p = mv_[seg * n + size_t(v)];
    const MovingVert& r = nt > 1 ? mv_[(seg + 1) * n + size_t(v)] : p;
    return MovingVert{p.x + (r.x - p.x) * f, p.y + (r.y - p.y) * f, p.rz + (r.rz - p.rz) * f, false};
  };
  const int P = v_.rw * v_.rh;
  // The micropolygon's reach over a slot's stretch of the shutter: its
  // vertices at the slot's ends and any motion time between.
  auto add = [&](Reach& r, const MovingVert& m) { r.add(m.x, m.y, m.rz, ifd); };
  Reach still;  // without motion: the same for every slot
  QuadVerts qv;
  if (!byTime) {
    for (int k = 0; k < 4; ++k) add(still, mv_[size_t(q[k])]);
    quadVerts(q, 0, n, nt, qv);
  }
  const size_t nb = size_t(v_.ns) + 1;
  for (int slot = 0; slot < v_.ns; ++slot) {
    const SlotSeg& sl = slots_[size_t(slot)];
    Reach r = still;
    if (byTime)
      for (int k = 0; k < 4; ++k) {
        add(r, bpos_[size_t(q[k]) * nb + size_t(slot)]);
        add(r, bpos_[size_t(q[k]) * nb + size_t(slot) + 1]);
        if (!sl.one)
          for (const double t : slotTimes(slot, mt, nt)) {
            size_t sg;
            double f;
            motionSegment(mt, nt, t, sg, f);
            add(r, at(q[k], sg, f));
          }
      }
    // The bound without the lens: each sample's own lens offset narrows it
    // to the micropolygon where that sample sees it (within cmin..cmax).
    Box all = r.box;
    const float nx0 = float(all.x0 - v_.rx0) - kPad, nx1 = float(all.x1 - v_.rx0) + kPad;
    const float ny0 = float(all.y0 - v_.ry0) - kPad, ny1 = float(all.y1 - v_.ry0) + kPad;
    const LensBound lb{nx0, nx1, ny0, ny1, float(r.cmin), float(r.cmax)};
    if (lens) addLens(&lensRange_[size_t(slot) * 4], r.cmin, r.cmax, all);
    int px0, px1, py0, py1;
    pixelSpan(all.x0, all.x1, v_.rx0, v_.rx0 + v_.rw - 1, px0, px1);
    pixelSpan(all.y0, all.y1, v_.ry0, v_.ry0 + v_.rh - 1, py0, py1);
    if (px0 > px1 || py0 > py1) continue;
    const double segT0 = sl.t0, segInv = sl.inv;
    const bool oneSeg = !byTime || sl.one;
    if (byTime) quadVerts(q, sl.seg, n, nt, qv);
    const size_t o = size_t(slot) * size_t(P);
    // The slot's samples in the bound, gathered kRow at a time (rows are
    // short: a micropolygon's bound is a few pixels wide).
    const float t0 = float(segT0), inv = float(segInv);
    SampleBatch b;
    // The run of len (<= kRow) of the slot's samples from pixel pix0: those
    // that can see the micropolygon into the batch.
    auto run = [&](int pix0, int len) {
      const float* X = &slotX_[o + size_t(pix0)];
      const float* Y = &slotY_[o + size_t(pix0)];
      const float* LX = lens ? &slotLx_[o + size_t(pix0)] : nullptr;
      const float* LY = lens ? &slotLy_[o + size_t(pix0)] : nullptr;
      if (oneSeg) {
        // The kept samples' pixels packed into the batch.
        if (b.len + len > kRow) kernel(q, qv, b, lens, ifdf, g, slot, flatC, flatO, tested, hit, st), b.len = 0;
        const int m = lens ? b.len + packSeen(X, Y, LX, LY, len, lb, pix0, b.pix + b.len) : b.len + len;
        if (!lens)
          for (int i = 0; i < len; ++i) b.pix[b.len + i] = pix0 + i;
        for (int j = b.len; j < m; ++j) {
          const size_t k = o + size_t(b.pix[j]);
          takeSample(b, j, k, lens);
          b.F[j] = byTime ? std::min(std::max((slotT_[k] - t0) * inv, 0.f), 1.f) : 0.f;
        }
        b.len = m;
        return;
      }
      int seen[kRow + 4];
      const int ns = lens ? packSeen(X, Y, LX, LY, len, lb, pix0, seen) : len;
      for (int i = 0; i < ns; ++i) {
        // A motion time inside the slot: each sample its own segment.
        const int pix = lens ? seen[i] : pix0 + i;
        const size_t k = o + size_t(pix);
        size_t sg;
        double f;
        motionSegment(mt, nt, double(slotT_[k]), sg, f);
        QuadVerts own;
        quadVerts(q, sg, n, nt, own);
        takeSample(b, 0, k, lens);
        b.pix[0] = pix, b.F[0] = float(f), b.len = 1;
        kernel(q, own, b, lens, ifdf, g, slot, flatC, flatO, tested, hit, st);
        b.len = 0;
      }
    };
    for (int py = py0; py <= py1; ++py)
      for (int c0 = px0; c0 <= px1; c0 += kRow)
        run((py - v_.ry0) * v_.rw + (c0 - v_.rx0), std::min(kRow, px1 - c0 + 1));
    if (b.len) kernel(q, qv, b, lens, ifdf, g, slot, flatC, flatO, tested, hit, st);
  }
}

void MotionRasterizer::takeSample(SampleBatch& b, int j, size_t k, bool lens) const {
  b.X[j] = slotX_[k], b.Y[j] = slotY_[k];
  b.LX[j] = lens ? slotLx_[k] : 0.f, b.LY[j] = lens ? slotLy_[k] : 0.f;
}

void MotionRasterizer::quadVerts(const int (&q)[4], size_t seg, size_t n, size_t nt, QuadVerts& qv) const {
  // Each vertex at the segment's start and its change over it, as floats
  // relative to the bucket's corner.
  for (int k = 0; k < 4; ++k) {
    const MovingVert& a = mv_[seg * n + size_t(q[k])];
    const MovingVert& b = nt > 1 ? mv_[(seg + 1) * n + size_t(q[k])] : a;
    qv.x0[k] = float(a.x - v_.rx0), qv.y0[k] = float(a.y - v_.ry0), qv.z0[k] = float(a.rz);
    qv.dx[k] = float(b.x - a.x), qv.dy[k] = float(b.y - a.y), qv.dz[k] = float(b.rz - a.rz);
  }
}

void MotionRasterizer::clippedQuad(const ShadedGrid& g, const int (&q)[4], const C3f* flatC, const C3f* flatO,
                                   uint64_t& tested, uint64_t& hit, Stats& st) {
  // A moving micropolygon with a vertex nearer than the near plane at some
  // time: drawn at each sample's time where all four are in front. Its
  // crossing vertices are placed by the camera-space motion projected at
  // that time (a raster position at a time behind the eye means nothing);
  // the others as movingQuad places them, bit for bit, so neighbours agree.
  const size_t n = size_t(g.verts()), nt = mv_.size() / n;
  const bool lens = !v_.pat.lx.empty(), perspective = v_.cam.perspective();
  const double ifd = lens ? 1.0 / v_.opts.focalDistance : 0.0, zNear = v_.cam.nearClip();
  const std::vector<float>& mt = g.mt;
  auto cameraAt = [&](int v, size_t seg, double f) {
    const V3f& a = seg == 0 ? g.P[size_t(v)] : g.Pm[(seg - 1) * n + size_t(v)];
    const V3f& b = g.Pm[seg * n + size_t(v)];
    return V3d(a) + (V3d(b) - V3d(a)) * f;
  };
  // Vertex k at (seg, f): raster position and 1/z; false if behind.
  auto placed = [&](int k, size_t seg, double f, MovingVert& m) {
    const int v = q[k];
    if (!cross_[size_t(v)]) {
      const MovingVert& a = mv_[seg * n + size_t(v)];
      const MovingVert& b = mv_[(seg + 1) * n + size_t(v)];
      m = MovingVert{a.x + (b.x - a.x) * f, a.y + (b.y - a.y) * f, a.rz + (b.rz - a.rz) * f, false};
      return true;
    }
    const V3d P = cameraAt(v, seg, f);
    if (!(P.z >= zNear)) return false;
    const V3f r = v_.cam.toRaster(V3f(P));
    m = MovingVert{r.x, r.y, perspective ? 1.0 / P.z : P.z, false};
    return std::abs(r.x) <= double(1 << 20) && std::abs(r.y) <= double(1 << 20);
  };
  const int P = v_.rw * v_.rh;
  std::vector<double>& ts = clipTimes_;
  for (int slot = 0; slot < v_.ns; ++slot) {
    const SlotSeg& sl = slots_[size_t(slot)];
    ts = slotTimes(slot, mt, nt);
    // The bound over the parts of each stretch between motion times where
    // every crossing vertex is in front: camera-space depth is linear in
    // time there, and a point moving on a line in front of the eye projects
    // onto a line, so the ends of each part bound it.
    Reach r;
    bool any = false;
    for (size_t i = 0; i + 1 < ts.size(); ++i) {
      size_t seg;
      double fA, fB, f;
      motionSegment(mt, nt, 0.5 * (ts[i] + ts[i + 1]), seg, f);
      const double inv = 1.0 / std::max(1e-12, double(mt[seg + 1]) - mt[seg]);
      fA = std::clamp((ts[i] - mt[seg]) * inv, 0.0, 1.0), fB = std::clamp((ts[i + 1] - mt[seg]) * inv, 0.0, 1.0);
      double lo = fA, hi = fB;
      for (int k = 0; k < 4; ++k) {
        if (!cross_[size_t(q[k])]) continue;
        const double za = cameraAt(q[k], seg, fA).z, zb = cameraAt(q[k], seg, fB).z;
        // (A margin of 1e-9 keeps the ends themselves in front.)
        if (za < zNear && zb < zNear) lo = 2, hi = -1;
        else if (za < zNear) lo = std::max(lo, fA + (fB - fA) * ((zNear - za) / (zb - za)) + 1e-9);
        else if (zb < zNear) hi = std::min(hi, fA + (fB - fA) * ((zNear - za) / (zb - za)) - 1e-9);
      }
      if (!(lo <= hi)) continue;
      for (const double ff : {lo, hi})
        for (int k = 0; k < 4; ++k) {
          MovingVert m{0, 0, 0, false};
          if (!placed(k, seg, ff, m)) continue;  // (at the raster range's edge: the test drops it too)
          any = true;
          r.add(m.x, m.y, m.rz, ifd);
        }
    }
    if (!any) continue;
    Box all = r.box;
    if (lens) addLens(&lensRange_[size_t(slot) * 4], r.cmin, r.cmax, all);
    int px0, px1, py0, py1;
    pixelSpan(all.x0, all.x1, v_.rx0, v_.rx0 + v_.rw - 1, px0, px1);
    pixelSpan(all.y0, all.y1, v_.ry0, v_.ry0 + v_.rh - 1, py0, py1);
    const size_t o = size_t(slot) * size_t(P);
    for (int py = py0; py <= py1; ++py)
      for (int px = px0; px <= px1; ++px) {
        const int pix = (py - v_.ry0) * v_.rw + (px - v_.rx0);
        const size_t k = o + size_t(pix);
        // The sample's segment and fraction, as movingQuad finds them.
        size_t seg = sl.seg;
        double f;
        float F;
        if (sl.one) {
          F = std::min(std::max((slotT_[k] - float(sl.t0)) * float(sl.inv), 0.f), 1.f);
          f = double(F);
        } else {
          motionSegment(mt, nt, double(slotT_[k]), seg, f);
          F = float(f);
        }
        QuadVerts qv;
        quadVerts(q, seg, n, nt, qv);  // the crossing vertices replaced:
        bool ok = true;
        for (int j = 0; j < 4 && ok; ++j) {
          if (!cross_[size_t(q[j])]) continue;
          MovingVert m{0, 0, 0, false};
          ok = placed(j, seg, f, m);
          qv.x0[j] = float(m.x - v_.rx0), qv.y0[j] = float(m.y - v_.ry0), qv.z0[j] = float(m.rz);
          qv.dx[j] = qv.dy[j] = qv.dz[j] = 0.f;
        }
        if (!ok) continue;  // a vertex behind the eye at this sample's time
        SampleBatch bt;
        takeSample(bt, 0, k, lens);
        bt.pix[0] = pix, bt.F[0] = F, bt.len = 1;
        kernel(q, qv, bt, lens, float(ifd), g, slot, flatC, flatO, tested, hit, st);
      }
  }
}

void MotionRasterizer::kernel(const int (&q)[4], const QuadVerts& v, SampleBatch& b, bool lens, float ifd,
                              const ShadedGrid& g, int slot, const C3f* flatC, const C3f* flatO, uint64_t& tested,
                              uint64_t& hit, Stats& st) {
  // Float, vectorised over the batch's samples: each vertex where the
  // sample sees it (its time, its lens position), relative to the sample,
  // so the edge functions are cross products of small numbers. Watertight
  // whatever the rounding: a vertex's position is computed the same way
  // for every triangle it is in, and an edge's function from its two ends
  // only (cross(p, q) = -cross(q, p) bit for bit).
  // (Whole fours of lanes: the lanes past the batch's end hold finite
  // values, and what they find is not read.)
  const int len = b.len, len4 = (len + 3) & ~3;
  for (int k = 0; k < 3; ++k) b.X[len + k] = b.Y[len + k] = b.LX[len + k] = b.LY[len + k] = b.F[len + k] = 0.f;
  alignas(16) float w[5][kRow + 4];  // edges ab, bc, ca (tri 1), cd, da (tri 2); ac is -ca
  alignas(16) float zr[4][kRow + 4];
  alignas(16) int in1[kRow + 4], in2[kRow + 4];
  const bool flip = g.flipFacing != v_.cam.mirrored(), two = g.twoSided;
  const int a = q[0], bb = q[1], c = q[2], d = q[3];
  // Tie rule per edge: a sample on edge (i, j) belongs to the triangle in
  // which the edge runs from its lower index, for that triangle's
  // orientation (area > 0 with the edge taken i -> j).
  const int ab = a < bb, bc = bb < c, ca = c < a, cd = c < d, da = d < a, ac = 1 - ca;
  const int flipI = flip, twoI = two;
  const float lensOn = lens ? 1.f : 0.f;
  // A sample on an edge whose function is e, in a triangle of area A (both
  // taken with the edge's direction in it), low: the edge runs from its
  // lower vertex index there.
  auto inside = [](float e, float A, int low) {
    const int pos = A > 0.f;
    return ((pos & (e > 0.f)) | ((1 - pos) & (e < 0.f)) | ((e == 0.f) & (low == pos)));
  };
  for (int i = 0; i < len4; ++i) {
    const float f = b.F[i], lx = b.LX[i], ly = b.LY[i], X = b.X[i], Y = b.Y[i];
    float px[4], py[4];
    for (int k = 0; k < 4; ++k) {
      const float rz = v.z0[k] + v.dz[k] * f, cc = (ifd - rz) * lensOn;
      px[k] = v.x0[k] + v.dx[k] * f + lx * cc - X;
      py[k] = v.y0[k] + v.dy[k] * f + ly * cc - Y;
      zr[k][i] = rz;
    }
    const float eab = px[0] * py[1] - py[0] * px[1], ebc = px[1] * py[2] - py[1] * px[2];
    const float eca = px[2] * py[0] - py[2] * px[0], ecd = px[2] * py[3] - py[2] * px[3];
    const float eda = px[3] * py[0] - py[3] * px[0];
    const float A1 = eab + ebc + eca, A2 = ecd + eda - eca;
    w[0][i] = eab, w[1][i] = ebc, w[2][i] = eca, w[3][i] = ecd, w[4][i] = eda;
    const int f1 = (A1 > 0.f) != flipI, f2 = (A2 > 0.f) != flipI;
    in1[i] = (A1 != 0.f) & (twoI | f1) & inside(eab, A1, ab) & inside(ebc, A1, bc) & inside(eca, A1, ca);
    in2[i] = (A2 != 0.f) & (twoI | f2) & inside(-eca, A2, ac) & inside(ecd, A2, cd) & inside(eda, A2, da);
  }
  tested += 2 * uint64_t(len);
  const bool perspective = v_.cam.perspective();
  for (int i = 0; i < len; ++i) {
    if (!(in1[i] | in2[i])) continue;
    const int pix = b.pix[i];
    const int s = pix * v_.ns + int(v_.pat.slotSample[size_t(pix) * size_t(v_.ns) + size_t(slot)]);
    auto put = [&](int ia, int ib, int ic, int ka, int kb, int kc, float wa, float wb, float area) {
      // Barycentrics: the weight of a vertex is the edge opposite it over the area.
      const float l0 = wa / area, l1 = wb / area, l2 = 1.f - l0 - l1;
      const float zi = zr[ka][i] * l0 + zr[kb][i] * l1 + zr[kc][i] * l2;
      src_.front = (area > 0.f) != flip;
      store_.put(g, s, perspective ? 1.f / zi : zi, ia, ib, ic, l0, l1, flatC, flatO, src_, hit, st);
    };
    if (in1[i]) put(a, bb, c, 0, 1, 2, w[1][i], w[2][i], w[0][i] + w[1][i] + w[2][i]);
    if (in2[i]) put(a, c, d, 0, 2, 3, w[3][i], w[4][i], w[3][i] + w[4][i] - w[2][i]);
  }
}

}  // namespace spangle
