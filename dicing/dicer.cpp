#include "dicing/dicer.h"

#include "core/error.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace spangle {

namespace {

constexpr int kSamples = 8;  // segments an edge is measured with
constexpr double kFlatness = 1.0 / 128;  // pixels a micropolygon edge may depart from the surface
constexpr double kAspect = 1;  // raster elongation a curved surface's micropolygons may have
/// Blurred edges facing the eye by at least this |N.V| at every sample, with
/// neighbouring samples' normals within kNormalStep (a cosine: 10 degrees,
/// so |N.V| moves by under 0.18 between samples), have no outline along
/// them (Dicer::flatnessLoosening).
constexpr double kFacing = 0.2, kNormalStep = 0.985;
/// The share of motionfactor and focusfactor a displaced surface coarsens by
/// (Dicer::blurCoarsening).
constexpr double kDisplacedBlur = 0.25;

bool isDomainCorner(const ParamPoint& p) {
  return p.side < 0 && (p.u == 0.0 || p.u == 1.0) && (p.v == 0.0 || p.v == 1.0);
}

bool onSide(const ParamPoint& p, int s) {
  if (p.side == s) return true;
  if (!isDomainCorner(p)) return false;
  switch (s) {
    case 0: return p.v == 0.0;
    case 1: return p.u == 1.0;
    case 2: return p.v == 1.0;
    default: return p.u == 0.0;
  }
}

/// The canonical parameter of a point that lies on side s.
double sideT(const Surface& surf, const ParamPoint& p, int s) {
  if (p.side == s) return p.t;
  double x = (s == 0 || s == 2) ? p.u : p.v;  // a domain corner: 0 or 1, exact
  return surf.sideReversed(s) ? 1.0 - x : x;
}

int commonSide(const ParamPoint& a, const ParamPoint& b) {
  for (int s = 0; s < 4; ++s)
    if (onSide(a, s) && onSide(b, s)) return s;
  return -1;
}

/// The canonical order of an edge's endpoints: by t along a side, else by
/// (u, v). Both pieces sharing the edge see the same order.
bool canonicalSwap(const Surface& surf, const ParamPoint& a, const ParamPoint& b) {
  int s = commonSide(a, b);
  if (s >= 0) return sideT(surf, b, s) < sideT(surf, a, s);
  return b.u < a.u || (b.u == a.u && b.v < a.v);
}

/// The vertices of one edge, a to b (canonical order): edgeVertex's
/// points, the same numbers, with the side they share found once.
class EdgeWalk {
 public:
  EdgeWalk(const Surface& surf, const ParamPoint& a, const ParamPoint& b) : surf_(surf), a_(a), b_(b) {
    side_ = commonSide(a, b);
    if (side_ >= 0) ta_ = sideT(surf, a, side_), tb_ = sideT(surf, b, side_);
  }
  /// Vertex k of n.
  ParamPoint vertex(int k, int n) const {
    if (k <= 0) return a_;
    if (k >= n) return b_;
    return at(double(k) / double(n));
  }
  /// The point at fraction f in (0,1) from a to b.
  ParamPoint at(double f) const {
    ParamPoint p;
    if (side_ >= 0) {
      p.side = int8_t(side_);
      p.t = ta_ + (tb_ - ta_) * f;
      surf_.sideParam(side_, p.t, p.u, p.v);
    } else {
      p.u = a_.u + (b_.u - a_.u) * f;
      p.v = a_.v + (b_.v - a_.v) * f;
    }
    return p;
  }
  /// Its camera-space point (pointAt's), without the parameters a side
  /// point does not need.
  V3f point(int k, int n, V3f* N) const;

 private:
  const Surface& surf_;
  const ParamPoint &a_, &b_;
  int side_;
  double ta_ = 0, tb_ = 0;
};

/// The point at fraction f in (0,1) from a to b (canonical order).
ParamPoint lerpPoint(const Surface& surf, const ParamPoint& a, const ParamPoint& b, double f) {
  return EdgeWalk(surf, a, b).at(f);
}

/// Vertex k of n of the edge from a to b (canonical order).
ParamPoint edgeVertex(const Surface& surf, const ParamPoint& a, const ParamPoint& b, int k, int n) {
  return EdgeWalk(surf, a, b).vertex(k, n);
}

ParamPoint runVertex(const Surface& surf, const EdgeRun& r, int j) {
  return edgeVertex(surf, r.a, r.b, r.k1 >= r.k0 ? r.k0 + j : r.k0 - j, r.n);
}

/// The camera-space point of a parameter: points on a side come from the
/// side's canonical evaluation. With N, the unit normal there, as every
/// piece sharing the point computes it (zero where that is not known).
V3f pointAt(const Surface& surf, const ParamPoint& p, V3f* N = nullptr) {
  if (p.side >= 0) return surf.sidePoint(p.side, p.t, N);
  if (isDomainCorner(p)) {
    int s = p.v == 0.0 ? 0 : 2;
    return surf.sidePoint(s, sideT(surf, p, s), N);
  }
  if (!N) return surf.position(p.u, p.v);
  V3f P, du, dv;
  surf.eval(p.u, p.v, P, du, dv);
  *N = normalizeOr(du.cross(dv), V3f(0.f));
  return P;
}

V3f EdgeWalk::point(int k, int n, V3f* N) const {
  if (k > 0 && k < n && side_ >= 0) return surf_.sidePoint(side_, ta_ + (tb_ - ta_) * (double(k) / double(n)), N);
  return pointAt(surf_, vertex(k, n), N);
}

/// Whether the edge from a to b runs along a side of the domain that may be
/// an outline (Surface::sideOpen).
bool onOpenSide(const Surface& surf, const ParamPoint& a, const ParamPoint& b) {
  const bool v0 = a.v == 0.0 && b.v == 0.0, u1 = a.u == 1.0 && b.u == 1.0;
  const bool v1 = a.v == 1.0 && b.v == 1.0, u0 = a.u == 0.0 && b.u == 0.0;
  return (v0 && surf.sideOpen(0)) || (u1 && surf.sideOpen(1)) || (v1 && surf.sideOpen(2)) || (u0 && surf.sideOpen(3));
}

}  // namespace

ParamPoint onShape(const Surface& from, const Surface& to, ParamPoint p) {
  if (p.side >= 0 && from.sideReversed(p.side) != to.sideReversed(p.side)) p.t = 1.0 - p.t;
  return p;
}

GridDesc onShape(const GridDesc& d, const Surface& to) {
  GridDesc g = d;
  g.surf = &to;
  for (ParamPoint& c : g.c) c = onShape(*d.surf, to, c);
  for (EdgeRun& e : g.edge) e.a = onShape(*d.surf, to, e.a), e.b = onShape(*d.surf, to, e.b);
  return g;
}

namespace {

/// Surface point q (at p0 at the first time) at motion time j of m: its
/// later shape's point if it deforms, through that time's transform.
V3f atMotionTime(const Surface& s, const SurfaceMotion& m, size_t j, const ParamPoint& q, const V3f& p0) {
  const V3f base = j < m.shapes.size() && m.shapes[j] ? pointAt(*m.shapes[j], onShape(s, *m.shapes[j], q)) : p0;
  return V3f(V3d(base) * m.deltas[j]);
}

}  // namespace

/// What is known of one edge of a piece.
namespace {
constexpr const int (&kEnds)[4][2] = kSideEnds;
}

Dicer::Dicer(const Camera& cam, const Options& opts, const Box2f& region)
    : cam_(cam), opts_(opts), region_(region) {
  zEye_ = std::max(cam.nearClip() * 0.5f, 1e-9f);
  zCut_ = std::max(cam.nearClip() * 0.75f, 1.5e-9f);
  // Pieces whose edges reach further than this beyond the region are cut, so
  // grids stay in a range the hider's fixed point represents exactly.
  guard_ = 2.f * float(std::max(cam.xres(), cam.yres())) + 256.f;
  maxRate_ = std::max(1, int(std::sqrt(double(std::max(opts.limits.gridSize, 1)))));
}

Dicer::Edge Dicer::measure(const Surface& s, const ParamPoint& a0, const ParamPoint& b0, float side) const {
  const bool swap = canonicalSwap(s, a0, b0);
  const ParamPoint& a = swap ? b0 : a0;
  const ParamPoint& b = swap ? a0 : b0;
  Edge e;
  e.known = true;
  // (Normals only where blur may coarsen: flatnessLoosening's.)
  const bool blurs = opts_.motionBlur() || opts_.depthOfField();
  V3f P[kSamples + 1], N[kSamples + 1];
  const EdgeWalk walk(s, a, b);
  for (int k = 0; k <= kSamples; ++k) P[k] = walk.point(k, kSamples, blurs ? &N[k] : nullptr);
  bool cut = false;
  for (int k = 0; k <= kSamples; ++k) {
    if (!isFinite(P[k])) e.eye = true;
    else if (cam_.perspective() && P[k].z < zEye_) e.eye = true;
    if (k) e.length += double((P[k] - P[k - 1]).length());
  }
  if (!std::isfinite(e.length)) e.length = 1e30;
  // Behind the eye where it is diced (the first time) but moving: measured
  // where it is at the first motion time at which all of it is in front (a
  // camera dollying backwards over a ground plane brings into view what was
  // behind it). The hider draws its micropolygons at the times their
  // vertices are in front; this only gives them rates.
  bool later = false;
  // (Else, if its ends lie either side of the eye plane's cut at a later
  // time and not at the first, it is cut where they cross then.)
  float laterA = 0, laterB = 0;
  bool laterCrossing = false;
  if (e.eye && opts_.motionBlur() && s.motion() && cam_.perspective()) {
    const SurfaceMotion& m = *s.motion();
    V3f Q[kSamples + 1];
    for (size_t j = 1; j < m.times.size() && !later; ++j) {
      bool front = true;
      for (int k = 0; k <= kSamples && front; ++k) {
        const ParamPoint q = edgeVertex(s, a, b, k, kSamples);
        Q[k] = atMotionTime(s, m, j, q, P[k]);
        front = isFinite(Q[k]) && Q[k].z >= zEye_;
      }
      if (front) {
        later = true;
        e.eye = false;
        for (int k = 0; k <= kSamples; ++k) P[k] = Q[k];
      } else if (!laterCrossing) {
        const ParamPoint qa = edgeVertex(s, a, b, 0, kSamples), qb = edgeVertex(s, a, b, kSamples, kSamples);
        const V3f A = atMotionTime(s, m, j, qa, P[0]), B = atMotionTime(s, m, j, qb, P[kSamples]);
        if (isFinite(A) && isFinite(B) && ((A.z < zCut_) != (B.z < zCut_))) laterCrossing = true, laterA = A.z, laterB = B.z;
      }
    }
  }
  if (e.eye) {
    e.crossing = isFinite(P[0]) && isFinite(P[kSamples]) && ((P[0].z < zCut_) != (P[kSamples].z < zCut_));
    e.zA = P[0].z, e.zB = P[kSamples].z;
    if (!e.crossing && laterCrossing) e.crossing = true, e.zA = laterA, e.zB = laterB;
    return e;
  }
  // A curved surface's micropolygons stay within kAspect:1 in raster space:
  // each segment counts at least its camera-space length at its depth over
  // kAspect. Near a silhouette, where raster lengths vanish, the normal
  // still turns; flat surfaces (a ground plane at a grazing angle) do not
  // need it.
  double iso = 0;
  if (!s.straightEdged()) {
    const double ppu = cam_.pixelsPerUnit();
    for (int k = 1; k <= kSamples; ++k) {
      double zm = cam_.perspective() ? 0.5 * (double(P[k].z) + P[k - 1].z) : 1.0;
      iso = std::max(iso, double((P[k] - P[k - 1]).length()) * ppu / std::max(zm, 1e-30) / kAspect);
    }
  }
  // Where blur hides detail, larger micropolygons, and a looser flatness
  // (flatnessLoosening).
  const double coarse = later ? 1.0 : blurCoarsening(s, a, b, P);
  side = float(side * coarse);
  double L = 0, maxSeg = iso;
  const bool moving = s.motion() != nullptr;
  V2f prev;
  V2f R[kSamples + 1];
  for (int k = 0; k <= kSamples; ++k) {
    V3f r = cam_.toRaster(P[k]);
    R[k] = V2f(r.x, r.y);
    // Beyond the guard band: cut, so that what is out of view is culled.
    // Not for a moving surface: it is diced where it is at the first time,
    // but seen over the whole shutter, so a piece out of view then may not
    // be later (it would be cut and never culled: one flying into the frame
    // was split to the depth limit, millions of pieces).
    if (!moving && (r.x < region_.min.x - guard_ || r.x > region_.max.x + guard_ || r.y < region_.min.y - guard_ ||
                    r.y > region_.max.y + guard_))
      cut = true;
    V2f q(r.x, r.y);
    if (k) {
      double seg = double((q - prev).length());
      L += seg;
      maxSeg = std::max(maxSeg, seg);
    }
    prev = q;
  }
  // The rate keeps the largest micropolygon along the edge within the size
  // ShadingRate asks for (not just the average: smooth shading's error grows
  // with the square of the size, and foreshortened edges vary).
  double T = std::max(1.0, std::ceil(maxSeg * kSamples / double(side)));
  // Flat enough in raster space: point k departs from the segment between
  // its neighbours by d = |P''| h^2 / 2 (h = 1/8 of the edge), and a chord of
  // T segments from the curve by |P''| / (8 T^2) = 16 d / T^2; keep that
  // under kFlatness. The distance is to the segment, not its line: a
  // silhouette folds back along one line (the extreme lies between
  // samples), while a straight edge seen at a grazing angle (a ground plane)
  // only spaces its points unevenly along its line and needs nothing more.
  // A fold between samples is another matter: where a curved surface turns
  // from the eye (a silhouette) its raster curve runs out and back along
  // one line, and two samples either side of the extreme can be nearly
  // equal, each on the other's segment, so the segment distance misses the
  // overshoot (a sphere at ShadingRate 1000 lost 4% of its coverage). The
  // parabola through three samples, R(t) = R[k] + t ab / 2 + t^2 sd / 2 on
  // t in [-1, 1], turns back along its chord where its speed along it,
  // |ab| / 2 + t (sd . ab) / |ab|, vanishes: there the deviation is its
  // whole second difference, |P''| h^2 = |sd|. A plane's projection never
  // folds (and its foreshortening would look like one).
  const bool mayFold = !s.straightEdged();
  double d = 0;
  for (int k = 1; k < kSamples; ++k) {
    V2f ab = R[k + 1] - R[k - 1], ap = R[k] - R[k - 1];
    float l2 = ab.length2();
    float f = l2 > 0.f ? std::clamp(ab.dot(ap) / l2, 0.f, 1.f) : 0.f;
    d = std::max(d, double((ap - ab * f).length()));
    if (mayFold) {
      const V2f sd = R[k + 1] - R[k] * 2.f + R[k - 1];
      const double l = std::sqrt(double(l2)), along = l > 0 ? double(sd.dot(ab)) / l : double(sd.length());
      if (std::abs(along) >= 0.5 * l) d = std::max(d, 0.5 * double(sd.length()));
    }
  }
  T = std::max(T, std::ceil(std::sqrt(16.0 * d / (kFlatness * flatnessLoosening(s, a, b, P, N, coarse)))));
  if (!(T <= double(maxRate_))) cut = true;
  // Foreshortening along the edge is not a reason to cut: the rate already
  // follows its largest segment, and cutting where the spacing varies (a
  // sphere seen down its pole: every meridian) made grids of 2 rows,
  // 28 micropolygons a grid instead of ~180, for no fewer micropolygons.
  if (cut) return e;
  e.uniform = true;
  e.degenerate = L < 1e-4;
  e.run.a = a;
  e.run.b = b;
  e.run.n = int(T);
  e.run.k0 = swap ? e.run.n : 0;
  e.run.k1 = swap ? 0 : e.run.n;
  return e;
}

double Dicer::flatnessLoosening(const Surface& s, const ParamPoint& a, const ParamPoint& b, const V3f* P, const V3f* N,
                                 double coarse) const {
  // A chord of an outline cuts off area, which no blur hides: there the
  // flatness loosens by only the square root of the coarsening (a disk
  // blurred over 35 pixels lost 3.6% of its coverage with the flatness as
  // loose as the size, 0.75% with its root). Elsewhere a chord only moves
  // the surface within the blur, and the flatness loosens as the size does:
  // where the edge faces the eye at every sample (|N.V| >= kFacing, more by
  // the lens's angular radius, so no outline seen from any point of the
  // lens runs along it), its normal turns less than kNormalStep between
  // samples (so it cannot turn away between them), it lies on no open side
  // of the domain, and it is still (a moving outline sweeps). From this
  // edge's points and normals alone, so both pieces sharing it agree.
  if (!(coarse > 1)) return 1.0;
  if (s.motion() || onOpenSide(s, a, b)) return std::sqrt(coarse);
  const double lens = opts_.depthOfField() ? opts_.lensRadius() : 0.0;
  for (int k = 0; k <= kSamples; ++k) {
    const V3f V = cam_.perspective() ? normalizeOr(P[k], V3f(0, 0, 1)) : V3f(0, 0, 1);
    const double facing = std::abs(double(N[k].dot(V))), z = std::max(double(P[k].z), double(zEye_));
    if (!(facing >= kFacing + lens / z)) return std::sqrt(coarse);
    if (k && !(double(N[k].dot(N[k - 1])) >= kNormalStep)) return std::sqrt(coarse);
  }
  return coarse;
}

double Dicer::blurCoarsening(const Surface& s, const ParamPoint& a, const ParamPoint& b, const V3f* P) const {
  const Attributes& at = s.attributes();
  const bool dof = opts_.depthOfField() && at.focusFactor > 0.f;
  const SurfaceMotion* m = opts_.motionBlur() && at.motionFactor > 0.f ? s.motion() : nullptr;
  if (!dof && !m) return 1.0;
  // Motion blurs only along the motion: what counts is the path's extent
  // along the edge (its raster direction at the first time).
  const V3f r0 = cam_.toRaster(P[0]), r1 = cam_.toRaster(P[kSamples]);
  V2f dir(r1.x - r0.x, r1.y - r0.y);
  const float dl = dir.length();
  if (m && !(dl > 1e-6f)) m = nullptr;
  if (m) dir /= dl;
  if (!dof && !m) return 1.0;
  double coc = 1e300, path = 1e300;
  for (int k : {0, kSamples / 2, kSamples}) {
    const V3f& p = P[k];
    if (dof) {
      const double z = std::max(double(p.z), double(zEye_));
      coc = std::min(coc, 2 * opts_.lensRadius() * std::abs(1 / opts_.focalDistance - 1 / z) * cam_.pixelsPerUnit());
    }
    if (m) {
      // The point through every time of the motion, its raster path along
      // the edge summed.
      const ParamPoint q = edgeVertex(s, a, b, k, kSamples);
      double len = 0;
      V3f prev = cam_.toRaster(p);
      for (size_t j = 1; j < m->times.size(); ++j) {
        const V3f pj = atMotionTime(s, *m, j, q, p);
        if (cam_.perspective() && !(pj.z > zEye_)) {
          len = 0;  // through the eye plane: not coarsened
          break;
        }
        const V3f r = cam_.toRaster(pj);
        len += std::abs(double(dir.x) * (r.x - prev.x) + double(dir.y) * (r.y - prev.y));
        prev = r;
      }
      path = std::min(path, len);
    }
  }
  // A displaced surface by a quarter of that: a coarse grid samples its
  // displacement sparsely, and its shading, which follows the displaced
  // normals, then differs in its local mean, which no blur hides (the
  // microbe at 640x480: +23% RMSE at focusfactor 1 displaced, +0.8% with
  // its displacement removed; a quarter, +8.5%, keeps the 10% budget).
  const double k = at.displacement ? kDisplacedBlur : 1.0;
  double f = 1.0;
  if (dof) f = std::max(f, k * double(at.focusFactor) * coc);
  if (m) f = std::max(f, k * double(at.motionFactor) * path);
  return std::isfinite(f) ? std::min(f, 1e4) : 1.0;
}

ParamPoint Dicer::cutPoint(const Surface& s, const Edge& e, const ParamPoint& a0, const ParamPoint& b0) const {
  if (e.uniform && e.degenerate) {
    // Degenerate (every point the same): any cut is consistent.
    const bool swap = canonicalSwap(s, a0, b0);
    return lerpPoint(s, swap ? b0 : a0, swap ? a0 : b0, 0.5);
  }
  if (e.uniform) {
    // The middle vertex of the run (counted in the ancestor's canonical
    // direction): both halves keep the ancestor's vertices. A run of one
    // segment is cut at its first vertex: one half is a single point.
    int lo = std::min(e.run.k0, e.run.k1);
    return edgeVertex(s, e.run.a, e.run.b, lo + e.run.rate() / 2, e.run.n);
  }
  const bool swap = canonicalSwap(s, a0, b0);
  const ParamPoint& a = swap ? b0 : a0;
  const ParamPoint& b = swap ? a0 : b0;
  if (!e.crossing) return lerpPoint(s, a, b, 0.5);
  // Towards where the edge crosses z = zCut (from its endpoints' depths, so
  // from the edge alone), within [1/8, 7/8] so pieces keep their shape: the
  // part that straddles the eye plane shrinks eightfold a split, not twofold.
  double f = (double(zCut_) - e.zA) / (double(e.zB) - e.zA);
  return lerpPoint(s, a, b, std::clamp(std::isfinite(f) ? f : 0.5, 0.125, 0.875));
}

V2f Dicer::cocPad(const Box3f& b) const {
  if (!opts_.depthOfField()) return V2f(0.f);
  const double fd = opts_.focalDistance, R = opts_.lensRadius();
  const double zlo = std::max(double(b.min.z), double(zEye_)), zhi = std::max(double(b.max.z), zlo);
  const double c = R * std::max(std::abs(1 / fd - 1 / zlo), std::abs(1 / fd - 1 / zhi));
  return V2f(float(c * cam_.pixelsPerUnit()) + 1e-3f, float(c * cam_.pixelsPerUnitY()) + 1e-3f);
}

bool Dicer::outside(const Box3f& b) const {
  // Out of the region, and out of it by more than its circle of confusion.
  const V2f pad = cocPad(b);
  return cam_.boxOutside(b, region_.min.x - pad.x, region_.min.y - pad.y, region_.max.x + pad.x,
                         region_.max.y + pad.y);
}

Box2f Dicer::rasterOf(const Box3f& b) const {
  if (cam_.perspective() && b.min.z < zEye_) return Box2f(region_.min - V2f(guard_), region_.max + V2f(guard_));
  Box2f rb;
  const float zlo = std::max(b.min.z, zEye_);
  for (int c = 0; c < 8; ++c) {
    V3f q((c & 1) ? b.max.x : b.min.x, (c & 2) ? b.max.y : b.min.y, (c & 4) ? b.max.z : zlo);
    V3f r = cam_.toRaster(q);
    rb.extendBy(V2f(r.x, r.y));
  }
  // Grown by the largest circle of confusion over the box's depths.
  const V2f pad = cocPad(b);
  rb.min -= pad, rb.max += pad;
  return rb;
}

bool Dicer::wholeBound(const Surface& s, bool cheapOnly, Box3f& b) const { return s.shutterBound(cheapOnly, b); }

bool Dicer::surfaceBound(const Surface& s, Box2f& raster, float& zmin, Stats& st) const {
  Box3f b;
  wholeBound(s, false, b);
  return boxBound(b, raster, zmin, st);
}

bool Dicer::boxBound(const Box3f& b, Box2f& raster, float& zmin, Stats& st) const {
  if (!isFinite(b.min) || !isFinite(b.max)) {
    // Left to split(), which warns and counts.
    raster = Box2f(region_.min, region_.max);
    zmin = -std::numeric_limits<float>::infinity();
    return true;
  }
  if (!inView(b, st)) return false;
  raster = rasterOf(b);
  zmin = b.min.z;
  return true;
}

bool Dicer::inView(const Box3f& b, Stats& st) const {
  if (b.max.z < cam_.nearClip() || b.min.z > cam_.farClip()) {
    ++st.culled_behind_eye;
    return false;
  }
  if (outside(b)) {
    ++st.culled_frustum;
    return false;
  }
  return true;
}

void Dicer::split(const Surface& s, const Deferred* from, const Box2f& keep, std::vector<GridDesc>& grids,
                  std::vector<Deferred>& deferred, Stats& st, Diagnostics* diag) const {
  if (!from) {
    ++st.primitives;
    std::vector<Piece> stack(1);
    Piece& root = stack[0];
    root.c[0].u = 0, root.c[0].v = 0;
    root.c[1].u = 1, root.c[1].v = 0;
    root.c[2].u = 0, root.c[2].v = 1;
    root.c[3].u = 1, root.c[3].v = 1;
    splitStack(s, stack, &keep, grids, &deferred, st, diag);
    return;
  }
  std::vector<Piece> stack(1, from->piece);
  // The piece itself is split now (a bucket it touches needs it).
  splitStack(s, stack, nullptr, grids, &deferred, st, diag, &keep);
}

void Dicer::particleGrid(const Surface& s, std::vector<GridDesc>& grids, Stats& st) const {
  Box3f b;
  if (!wholeBound(s, false, b)) {
    ++st.culled_frustum;
    return;
  }
  if (!inView(b, st)) return;
  GridDesc g;
  g.surf = &s;
  g.nu = int(s.particles()) - 1, g.nv = 0;
  g.raster = rasterOf(b);
  g.zmin = b.min.z;
  ++st.pieces;
  grids.push_back(g);
}

bool Dicer::pieceBound(const Surface& s, const Piece& p, Box3f& b, float& z0, Stats& st, Diagnostics* diag) const {
  double u0 = std::min({p.c[0].u, p.c[1].u, p.c[2].u, p.c[3].u});
  double u1 = std::max({p.c[0].u, p.c[1].u, p.c[2].u, p.c[3].u});
  double v0 = std::min({p.c[0].v, p.c[1].v, p.c[2].v, p.c[3].v});
  double v1 = std::max({p.c[0].v, p.c[1].v, p.c[2].v, p.c[3].v});
  // Rectangles (in the parameter domain) have the surface's own bound;
  // pieces cut diagonally are sampled, or thin ones would keep the bound
  // of their whole bounding rectangle.
  const bool rect = p.c[0].u == p.c[2].u && p.c[1].u == p.c[3].u && p.c[0].v == p.c[1].v && p.c[2].v == p.c[3].v;
  const double qu[4] = {p.c[0].u, p.c[1].u, p.c[2].u, p.c[3].u}, qv[4] = {p.c[0].v, p.c[1].v, p.c[2].v, p.c[3].v};
  // Over the shutter where the surface moves (diced where it is at the
  // first time).
  auto boundOf = [&](const Surface& x) { return rect ? x.bound(u0, u1, v0, v1) : x.boundQuad(qu, qv); };
  b = boundOf(s);
  const float pad = std::max(s.attributes().displacementBound, 0.f);
  z0 = b.min.z - pad;
  if (const SurfaceMotion* m = opts_.motionBlur() ? s.motion() : nullptr)
    for (size_t k = 1; k < m->deltas.size(); ++k) {
      // Its nearest depth at each motion time; z0 the largest of them.
      const Box3f bk = k < m->shapes.size() && m->shapes[k] ? boundOf(*m->shapes[k]) : b;
      float zk = 1e30f;
      for (int c = 0; c < 8; ++c) {
        const V3d q((c & 1) ? bk.max.x : bk.min.x, (c & 2) ? bk.max.y : bk.min.y, (c & 4) ? bk.max.z : bk.min.z);
        zk = std::min(zk, float((q * m->deltas[k]).z));
      }
      z0 = std::max(z0, zk - pad);
    }
  if (const SurfaceMotion* m = s.motion())
    for (size_t k = 1; k < m->shapes.size(); ++k)
      if (m->shapes[k]) b.extendBy(boundOf(*m->shapes[k]));
  b = s.motionBound(grow(b, s.attributes().displacementBound));
  if (!isFinite(b.min) || !isFinite(b.max)) {
    ++st.culled_frustum;
    if (diag)
      diag->warn("non-finite bound", std::string("a ") + s.typeName() +
                                         " has a non-finite bound (coordinates overflow float); culled");
    return false;
  }
  return inView(b, st);
}

int Dicer::cutDirection(const Surface& s, const Piece& p, float side, bool straddles, int& midU, int& midV) const {
  // 0 cuts edges 0 and 2 (across u), 1 cuts edges 1 and 3 (across v).
  auto needs = [&](int e) { return !p.e[e].uniform; };
  auto crossingPair = [&](int e0, int e1) { return p.e[e0].crossing || p.e[e1].crossing; };
  auto pairLength = [&](int e0, int e1) { return p.e[e0].length + p.e[e1].length; };
  const bool cu = needs(0) || needs(2), cv = needs(1) || needs(3);
  if (cu && cv) {
    if (crossingPair(0, 2) != crossingPair(1, 3)) return crossingPair(0, 2) ? 0 : 1;
    return pairLength(0, 2) >= pairLength(1, 3) ? 0 : 1;
  }
  if (cu) return 0;
  if (cv) return 1;
  // Every edge is uniform. The interior may still be too long (a sphere
  // whose edges are its poles and seam) or the bound may reach behind the
  // eye (curvature): measure the midlines, which only this piece sees.
  auto mid = [&](int e) {
    ParamPoint q;
    q.u = 0.5 * (p.c[kEnds[e][0]].u + p.c[kEnds[e][1]].u);
    q.v = 0.5 * (p.c[kEnds[e][0]].v + p.c[kEnds[e][1]].v);
    return q;
  };
  Edge mu = measure(s, mid(3), mid(1), side), mv = measure(s, mid(0), mid(2), side);
  midU = mu.uniform ? mu.run.rate() : maxRate_ + 1;
  midV = mv.uniform ? mv.run.rate() : maxRate_ + 1;
  const bool wantU = midU > maxRate_ || (straddles && std::max(p.e[0].run.rate(), p.e[2].run.rate()) >= 2);
  const bool wantV = midV > maxRate_ || (straddles && std::max(p.e[1].run.rate(), p.e[3].run.rate()) >= 2);
  const bool okU = p.e[0].cuttable() && p.e[2].cuttable(), okV = p.e[1].cuttable() && p.e[3].cuttable();
  if (wantU && okU && (!(wantV && okV) || midU >= midV)) return 0;
  if (wantV && okV) return 1;
  return -1;
}

void Dicer::cut(const Surface& s, const Piece& p, int dir, bool eyeCut, float side, Piece& c0, Piece& c1) const {
  const int ea = dir == 0 ? 0 : 3, eb = dir == 0 ? 2 : 1;  // the two edges cut (ea: 0 or 3, eb: 2 or 1)
  c0 = p, c1 = p;  // c0: the low side (u or v), c1: the high side
  c0.depth = c1.depth = p.depth + 1;
  if (eyeCut) c0.eyeDepth = c1.eyeDepth = p.eyeDepth + 1;
  // Cut points and the halves of each cut edge.
  ParamPoint m[2];
  Edge half[2][2];
  const int cutEdges[2] = {ea, eb};
  for (int k = 0; k < 2; ++k) {
    const int e = cutEdges[k];
    const ParamPoint &a = p.c[kEnds[e][0]], &bb = p.c[kEnds[e][1]];
    m[k] = cutPoint(s, p.e[e], a, bb);
    if (p.e[e].uniform && !p.e[e].degenerate) {
      const EdgeRun& r = p.e[e].run;
      int lo = std::min(r.k0, r.k1), mid = lo + r.rate() / 2;
      half[k][0] = half[k][1] = p.e[e];
      half[k][0].run.k1 = mid;  // from the edge's first corner to the cut
      half[k][1].run.k0 = mid;  // from the cut to its second corner
      for (Edge& h : half[k]) h.length = r.rate() ? p.e[e].length * h.run.rate() / r.rate() : 0.0;
    } else {
      half[k][0] = half[k][1] = Edge{};  // measured when the child is visited
    }
  }
  // The new edge through both cut points, shared by both children.
  Edge mid = measure(s, m[0], m[1], side);
  if (dir == 0) {
    // Left child {c0, m0, c2, m2}, right child {m0, c1, m2, c3}.
    c0.c[1] = m[0], c0.c[3] = m[1];
    c0.e[0] = half[0][0], c0.e[2] = half[1][0], c0.e[1] = mid;
    c1.c[0] = m[0], c1.c[2] = m[1];
    c1.e[0] = half[0][1], c1.e[2] = half[1][1], c1.e[3] = mid;
  } else {
    // Cut edges 3 (c0-c2, m[0]) and 1 (c1-c3, m[1]): bottom {c0, c1, m3, m1},
    // top {m3, m1, c2, c3}.
    c0.c[2] = m[0], c0.c[3] = m[1];
    c0.e[3] = half[0][0], c0.e[1] = half[1][0], c0.e[2] = mid;
    c1.c[0] = m[0], c1.c[1] = m[1];
    c1.e[3] = half[0][1], c1.e[1] = half[1][1], c1.e[0] = mid;
  }
}

void Dicer::splitStack(const Surface& s, std::vector<Piece>& stack, const Box2f* keep, std::vector<GridDesc>& grids,
                       std::vector<Deferred>* deferred, Stats& st, Diagnostics* diag, const Box2f* keepAfterFirst) const {
  if (s.particles()) {
    // Particles are not split or diced: one grid of them, a vertex a point.
    stack.clear();
    particleGrid(s, grids, st);
    return;
  }
  const Limits& lim = opts_.limits;
  const float side = std::sqrt(std::max(s.attributes().shadingRate, 1e-4f));
  size_t made = 1;  // pieces this split has made so far (bounded: Limits::maxPieces)
  bool first = true;
  while (!stack.empty()) {
    if (!first && keepAfterFirst) keep = keepAfterFirst;
    first = false;
    Piece p = stack.back();
    stack.pop_back();
    Box3f b;
    float z0;  // nearest depth at the first time
    if (!pieceBound(s, p, b, z0, st, diag)) continue;
    for (int e = 0; e < 4; ++e)
      if (!p.e[e].known) p.e[e] = measure(s, p.c[kEnds[e][0]], p.c[kEnds[e][1]], side);
    // Straddling the eye plane at every motion time (z0: the nearest depth
    // where it is furthest in front): a moving piece wholly in front at some
    // time is a grid, and the hider draws it only at the times its vertices
    // are in front (it was split towards the eye plane at the first time's
    // positions, which need not cross it, until the eye-split limit dropped
    // it whole).
    const bool straddles = cam_.perspective() && z0 < zEye_;
    int midU = 0, midV = 0;  // interior rates (along u at mid v, along v at mid u)
    const int dir = cutDirection(s, p, side, straddles, midU, midV);
    if (dir < 0) {
      // A grid: every edge uniform. Lattice: the larger of opposite rates.
      GridDesc g;
      g.surf = &s;
      for (int k = 0; k < 4; ++k) g.c[k] = p.c[k], g.edge[k] = p.e[k].run;
      g.nu = std::min(maxRate_, std::max({1, p.e[0].run.rate(), p.e[2].run.rate(), midU}));
      g.nv = std::min(maxRate_, std::max({1, p.e[1].run.rate(), p.e[3].run.rate(), midV}));
      g.raster = rasterOf(b);
      g.zmin = b.min.z;
      ++st.pieces;
      grids.push_back(g);
      continue;
    }
    if (keep && deferred) {
      // Left for later if it cannot touch what the caller needs now.
      const Box2f rb = rasterOf(b);
      if (rb.max.x < keep->min.x || rb.min.x > keep->max.x || rb.max.y < keep->min.y || rb.min.y > keep->max.y) {
        deferred->push_back(Deferred{p, rb, b.min.z});
        continue;
      }
    }
    const bool cu = !p.e[0].uniform || !p.e[2].uniform, cv = !p.e[1].uniform || !p.e[3].uniform;
    const int ea = dir == 0 ? 0 : 3, eb = dir == 0 ? 2 : 1;
    const bool eyeCut = p.e[ea].eye || p.e[eb].eye || (straddles && !cu && !cv && midU <= maxRate_ && midV <= maxRate_);
    if (made + 2 > size_t(lim.maxPieces)) {
      ++st.culled_piece_limit;
      continue;
    }
    if (p.depth >= lim.maxSplitDepth || (eyeCut && p.eyeDepth >= lim.eyeSplits)) {
      if (eyeCut) ++st.culled_eye_split_limit;
      else ++st.culled_split_limit;
      continue;
    }
    Piece c0, c1;
    cut(s, p, dir, eyeCut, side, c0, c1);
    ++st.splits;
    made += 2;
    if (eyeCut) ++st.eye_splits;
    stack.push_back(c1);
    stack.push_back(c0);
  }
}

void Dicer::dice(const GridDesc& t, Grid& g) const {
  const Surface& s = *t.surf;
  const Attributes& a = s.attributes();
  if (s.particles()) {
    s.fillParticles(g);
    // Each disk faces the eye, and so does its normal.
    for (size_t k = 0; k < g.P.size(); ++k)
      g.N[k] = g.Ng[k] = cam_.perspective() ? normalizeOr(-g.P[k], V3f(0, 0, -1)) : V3f(0, 0, -1);
    g.flipFacing = false;
    g.twoSided = true;
    g.matte = a.matte;
    g.solid = a.solid;
    return;
  }
  const int nu = t.nu, nv = t.nv;
  g.resize(nu, nv);
  g.radius.clear();
  // Lattice index i of n onto run vertex round(i * rate / n).
  auto snap = [](int i, int n, int rate) { return int((int64_t(2) * i * rate + n) / (int64_t(2) * n)); };
  thread_local std::vector<ParamPoint> params;
  params.resize(size_t(g.verts()));
  double umin = 1, umax = 0, vmin = 1, vmax = 0;
  for (int j = 0; j <= nv; ++j)
    for (int i = 0; i <= nu; ++i) {
      ParamPoint q;
      if (j == 0) q = runVertex(s, t.edge[0], snap(i, nu, t.edge[0].rate()));
      else if (j == nv) q = runVertex(s, t.edge[2], snap(i, nu, t.edge[2].rate()));
      else if (i == 0) q = runVertex(s, t.edge[3], snap(j, nv, t.edge[3].rate()));
      else if (i == nu) q = runVertex(s, t.edge[1], snap(j, nv, t.edge[1].rate()));
      else {
        const double x = double(i) / nu, y = double(j) / nv;
        q.u = (t.c[0].u * (1 - x) + t.c[1].u * x) * (1 - y) + (t.c[2].u * (1 - x) + t.c[3].u * x) * y;
        q.v = (t.c[0].v * (1 - x) + t.c[1].v * x) * (1 - y) + (t.c[2].v * (1 - x) + t.c[3].v * x) * y;
      }
      const size_t k = size_t(g.idx(i, j));
      params[k] = q;
      V3f P;
      s.eval(q.u, q.v, P, g.dPdu[k], g.dPdv[k]);
      g.P[k] = (q.side >= 0 || isDomainCorner(q)) ? pointAt(s, q) : P;
      g.u[k] = float(q.u);
      g.v[k] = float(q.v);
      umin = std::min(umin, q.u), umax = std::max(umax, q.u);
      vmin = std::min(vmin, q.v), vmax = std::max(vmax, q.v);
    }
  g.du = float((umax - umin) / nu);
  g.dv = float((vmax - vmin) / nv);
  s.fillVariables(g);
  // Vertices on shared sides: every shared variable from the side itself.
  // The side's normal is what displacement moves the vertex along (one
  // direction for every grid sharing it: no cracks); shading keeps the
  // face's own, so a crease or a C0 join is not smeared across the edge.
  g.sharedN.clear();
  for (size_t k = 0; k < params.size(); ++k) {
    const ParamPoint& q = params[k];
    int sd = q.side;
    if (sd < 0 && isDomainCorner(q)) sd = q.v == 0.0 ? 0 : 2;
    if (sd >= 0 && s.sharedSide(sd)) {
      const V3f ownN = g.N[k], ownNg = g.Ng[k];
      s.sideVertex(sd, sideT(s, q, sd), g, k);
      if (g.N[k] != ownN) {
        g.sharedN.emplace_back(uint32_t(k), g.N[k]);
        g.N[k] = ownN, g.Ng[k] = ownNg;
      }
    }
  }
  g.flipFacing = s.flipNormals();
  // A solid's surfaces are seen from both sides whatever Sides says: where
  // a ray leaves a primitive (its back faces) is where CSG cuts.
  g.twoSided = a.sides != 1 || a.solid >= 0;
  g.matte = a.matte;
  g.solid = a.solid;
}

}  // namespace spangle
