// The blurred rasterizer (motion blur, depth of field: each sample sees the
// micropolygons where they are at its own time and lens position, tested
// per sample slot), and particles (a disk a vertex, still or blurred).
#include "core/rasterizers.h"

#include "core/filter.h"
#include "core/hider_internal.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace spangle {

using namespace hider_detail;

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
  for (size_t k = 0; k < nt; ++k)
    for (size_t v = 0; v < n; ++v) {
      const V3f& P = k == 0 ? g.P[v] : g.Pm[(k - 1) * n + v];
      MovingVert& m = mv_[k * n + v];
      m.bad = !isFinite(P) || (perspective && !(P.z > 0.f));
      const V3f r = m.bad ? V3f(0.f) : v_.cam.toRaster(P);
      m.bad = m.bad || !(std::abs(r.x) <= lim && std::abs(r.y) <= lim);
      m.x = r.x, m.y = r.y;
      m.rz = m.bad ? 0.0 : perspective ? 1.0 / double(P.z) : double(P.z);
    }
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
        if (x1 < v_.rx0 || x0 >= v_.rx0 + v_.rw || y1 < v_.ry0 || y0 >= v_.ry0 + v_.rh) continue;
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
    const double tA = double(slot) / v_.ns, tB = double(slot + 1) / v_.ns;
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
  // Each slot's lens box in raster offsets per unit of 1/focaldistance - 1/z,
  // at its four corners (the box is the slot's lens cell, or the whole lens
  // under motion blur): lensOffsets scales them.
  corners_.resize(size_t(v_.ns) * 8);
  if (v_.pat.lx.empty()) return;
  const double R = v_.opts.lensRadius();
  for (int slot = 0; slot < v_.ns; ++slot) {
    double lx0 = -R, lx1 = R, ly0 = -R, ly1 = R;
    if (v_.pat.tm.empty()) {
      const float* cb = &v_.pat.cellBox[size_t(slot) * 4];
      lx0 = cb[0], lx1 = cb[1], ly0 = cb[2], ly1 = cb[3];
    }
    double* out = &corners_[size_t(slot) * 8];
    for (int k = 0; k < 4; ++k) v_.cam.lensRaster((k & 1) ? lx1 : lx0, (k & 2) ? ly1 : ly0, out[2 * k], out[2 * k + 1]);
  }
}

void MotionRasterizer::lensOffsets(int slot, double c, double& cx0, double& cx1, double& cy0, double& cy1) const {
  // The raster offsets over the lens box: a linear map of it, so bounded by
  // its corners' (lx ppx c, -ly ppy c without a screen transform).
  const double* d = &corners_[size_t(slot) * 8];
  cx0 = 1e300, cx1 = -1e300, cy0 = 1e300, cy1 = -1e300;
  for (int k = 0; k < 4; ++k) {
    const double dx = d[2 * k], dy = d[2 * k + 1];
    cx0 = std::min(cx0, dx * c), cx1 = std::max(cx1, dx * c), cy0 = std::min(cy0, dy * c), cy1 = std::max(cy1, dy * c);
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
        double cx0 = 0, cx1 = 0, cy0 = 0, cy1 = 0;
        if (lens) lensOffsets(slot, ifd - m.rz, cx0, cx1, cy0, cy1);
        const double k = scaleAt(m.rz);
        x0 = std::min(x0, m.x + cx0 - k * hx), x1 = std::max(x1, m.x + cx1 + k * hx);
        y0 = std::min(y0, m.y + cy0 - k * hy), y1 = std::max(y1, m.y + cy1 + k * hy);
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

void MotionRasterizer::movingTriangle(const ShadedGrid& g, int ia, int ib, int ic, const C3f* flatC, const C3f* flatO,
                                 uint64_t& tested, uint64_t& hit, Stats& st) {
  const size_t n = size_t(g.verts()), nt = mv_.size() / n;
  const bool lens = !v_.pat.lx.empty();
  // Thin lens: a vertex at inverse depth rz seen from lens point (lx, ly)
  // moves by (lx, ly) (1/focaldistance - rz) in screen units.
  const double ifd = lens ? 1.0 / v_.opts.focalDistance : 0.0;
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
    segmentOf(nt > 1 ? double(v_.pat.tm[size_t(s)]) : 0.0, seg, f);
    double lxs = 0.0, lys = 0.0;
    if (lens) v_.cam.lensRaster(double(v_.pat.lx[size_t(s)]), double(v_.pat.ly[size_t(s)]), lxs, lys);
    const MovingVert A = at(ia, seg, f, lxs, lys), B = at(ib, seg, f, lxs, lys), C = at(ic, seg, f, lxs, lys);
    const double area = edgeFn(A, ia, B, ib, C.x, C.y);
    if (area == 0) return;
    const bool front = (area > 0) != (g.flipFacing != v_.cam.mirrored());
    if (!g.twoSided && !front) return;
    src_.front = front;
    const double X = double(v_.pat.sx[size_t(s)]) / kSub, Y = double(v_.pat.sy[size_t(s)]) / kSub;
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
    const float z = float(v_.cam.perspective() ? 1.0 / zi : zi);
    store_.put(g, s, z, ia, ib, ic, float(l0), float(l1), flatC, flatO, src_, hit, st);
  };
  // Slot by slot: the triangle's bound over the slot's stretch of the
  // shutter (or its lens cell), then the slot's one sample in each pixel.
  const bool byTime = !v_.pat.tm.empty();
  for (int slot = 0; slot < v_.ns; ++slot) {
    double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
    auto extend = [&](const MovingVert& m, double cx0, double cx1, double cy0, double cy1) {
      x0 = std::min(x0, m.x + cx0), x1 = std::max(x1, m.x + cx1), y0 = std::min(y0, m.y + cy0), y1 = std::max(y1, m.y + cy1);
    };
    const std::vector<double>& ts = slotTimes(slot, mt, byTime ? nt : 1);
    for (int v : {ia, ib, ic}) {
      for (const double t : ts) {
        size_t seg;
        double f;
        segmentOf(t, seg, f);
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
    forSlotSamples(slot, x0, x1, y0, y1, test);
  }
}

}  // namespace spangle
