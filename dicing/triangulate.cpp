// Ear-clipping triangulation of a polygon with holes (after Eberly,
// "Triangulation by Ear Clipping"): each hole is bridged to the outline at a
// mutually visible pair of vertices, then ears are clipped from the single
// merged loop. O(n^2), in double.
#include "dicing/polygons.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace spangle {

namespace {

struct Pt {
  double x, y;
  int id;  // corner index into the concatenated loops
};

double cross(const Pt& a, const Pt& b, const Pt& c) { return (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x); }

double signedArea(const std::vector<Pt>& l) {
  double a = 0;
  for (size_t i = 0; i < l.size(); ++i) {
    const Pt &p = l[i], &q = l[(i + 1) % l.size()];
    a += p.x * q.y - q.x * p.y;
  }
  return 0.5 * a;
}

bool samePos(const Pt& a, const Pt& b) { return a.x == b.x && a.y == b.y; }

/// p inside or on triangle abc (counter-clockwise).
bool inTriangle(const Pt& a, const Pt& b, const Pt& c, const Pt& p) {
  return cross(a, b, p) >= 0 && cross(b, c, p) >= 0 && cross(c, a, p) >= 0;
}

/// Merges `hole` (clockwise) into `poly` (counter-clockwise) through a bridge
/// from the hole's rightmost vertex to a visible vertex of poly.
void bridge(std::vector<Pt>& poly, const std::vector<Pt>& hole) {
  size_t hm = 0;
  for (size_t i = 1; i < hole.size(); ++i)
    if (hole[i].x > hole[hm].x || (hole[i].x == hole[hm].x && hole[i].y < hole[hm].y)) hm = i;
  const Pt M = hole[hm];
  // Nearest edge crossing of the ray from M towards +x.
  double bestX = INFINITY;
  size_t bestI = poly.size();
  for (size_t i = 0; i < poly.size(); ++i) {
    const Pt &a = poly[i], &b = poly[(i + 1) % poly.size()];
    if ((a.y > M.y) == (b.y > M.y)) {
      if (a.y == M.y && a.x >= M.x && a.x < bestX) bestX = a.x, bestI = i;
      continue;
    }
    double x = a.x + (M.y - a.y) * (b.x - a.x) / (b.y - a.y);
    if (x >= M.x && x < bestX) {
      bestX = x;
      bestI = a.x > b.x ? i : (i + 1) % poly.size();
    }
  }
  if (bestI == poly.size()) {
    // No edge to the right (degenerate input): bridge to the nearest vertex.
    double d = INFINITY;
    for (size_t i = 0; i < poly.size(); ++i) {
      double e = std::hypot(poly[i].x - M.x, poly[i].y - M.y);
      if (e < d) d = e, bestI = i;
    }
  } else {
    // A reflex vertex inside the triangle (M, crossing, candidate) would block
    // the view: take the one closest in angle to the ray instead.
    const Pt I{bestX, M.y, -1}, P = poly[bestI];
    double bestAngle = INFINITY, bestDist = INFINITY;
    size_t pick = bestI;
    for (size_t i = 0; i < poly.size(); ++i) {
      const Pt &prev = poly[(i + poly.size() - 1) % poly.size()], &cur = poly[i], &next = poly[(i + 1) % poly.size()];
      if (i == bestI || cross(prev, cur, next) > 0) continue;  // convex
      bool inside = (P.y > M.y) ? inTriangle(M, I, P, cur) : inTriangle(M, P, I, cur);
      if (!inside || samePos(cur, M)) continue;
      double ang = std::atan2(std::abs(cur.y - M.y), cur.x - M.x), dist = std::hypot(cur.x - M.x, cur.y - M.y);
      if (ang < bestAngle || (ang == bestAngle && dist < bestDist)) bestAngle = ang, bestDist = dist, pick = i;
    }
    bestI = pick;
  }
  std::vector<Pt> out;
  out.reserve(poly.size() + hole.size() + 2);
  out.insert(out.end(), poly.begin(), poly.begin() + long(bestI) + 1);
  for (size_t k = 0; k <= hole.size(); ++k) out.push_back(hole[(hm + k) % hole.size()]);
  out.push_back(poly[bestI]);
  out.insert(out.end(), poly.begin() + long(bestI) + 1, poly.end());
  poly.swap(out);
}

}  // namespace

std::vector<int> triangulate(const std::vector<std::vector<Imath::V2d>>& loops2) {
  std::vector<int> tris;
  if (loops2.empty()) return tris;
  std::vector<std::vector<Pt>> loops;
  int id = 0;
  for (auto& l : loops2) {
    std::vector<Pt> v;
    for (auto& p : l) v.push_back(Pt{p.x, p.y, id++});
    loops.push_back(std::move(v));
  }
  std::vector<Pt> poly = loops[0];
  if (poly.size() < 3) return tris;
  if (signedArea(poly) < 0) std::reverse(poly.begin(), poly.end());
  // Holes, rightmost first, clockwise.
  std::vector<std::vector<Pt>> holes(loops.begin() + 1, loops.end());
  holes.erase(std::remove_if(holes.begin(), holes.end(), [](auto& h) { return h.size() < 3; }), holes.end());
  for (auto& h : holes)
    if (signedArea(h) > 0) std::reverse(h.begin(), h.end());
  auto maxX = [](const std::vector<Pt>& h) {
    double m = -INFINITY;
    for (auto& p : h) m = std::max(m, p.x);
    return m;
  };
  std::stable_sort(holes.begin(), holes.end(), [&](auto& a, auto& b) { return maxX(a) > maxX(b); });
  for (auto& h : holes) bridge(poly, h);

  // Ear clipping on the merged loop.
  std::vector<Pt> v = poly;
  while (v.size() > 3) {
    const size_t n = v.size();
    size_t ear = n, fallback = n;
    double fallbackArea = -INFINITY;
    for (size_t i = 0; i < n && ear == n; ++i) {
      const Pt &a = v[(i + n - 1) % n], &b = v[i], &c = v[(i + 1) % n];
      double ar = cross(a, b, c);
      if (ar > fallbackArea) fallbackArea = ar, fallback = i;
      if (ar <= 0) continue;  // reflex or degenerate
      bool blocked = false;
      for (size_t k = 0; k < n && !blocked; ++k) {
        const Pt& p = v[k];
        if (k == i || k == (i + n - 1) % n || k == (i + 1) % n) continue;
        if (samePos(p, a) || samePos(p, b) || samePos(p, c)) continue;
        blocked = inTriangle(a, b, c, p);
      }
      if (!blocked) ear = i;
    }
    if (ear == n) ear = fallback;  // no proper ear (self-touching input): clip the fullest corner
    const Pt &a = v[(ear + n - 1) % n], &b = v[ear], &c = v[(ear + 1) % n];
    if (cross(a, b, c) > 0) tris.insert(tris.end(), {a.id, b.id, c.id});
    v.erase(v.begin() + long(ear));
  }
  if (v.size() == 3 && cross(v[0], v[1], v[2]) > 0) tris.insert(tris.end(), {v[0].id, v[1].id, v[2].id});
  return tris;
}

}  // namespace spangle
