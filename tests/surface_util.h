#pragma once
// Helpers for the surface tests (patches, subdivision): capture a RIB's
// surfaces, write points into RIB, and the two crack checks (every grid
// boundary segment in exactly two grids; a half-transparent closed surface
// shows exactly one or two layers).

#include "dicing/dicer.h"
#include "test_util.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <functional>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

namespace spangle::test {


inline std::unique_ptr<Scene> captureSurfaces(const std::string& rib, Diagnostics* seen = nullptr) {
  Diagnostics own;
  Diagnostics& diag = seen ? *seen : own;
  diag.setLevel(Diagnostics::Level::Quiet);
  std::unique_ptr<Scene> out;
  RiBuilder ri(diag, PluginRegistry::standard(), [&](Scene& s) {
    out = std::make_unique<Scene>();
    out->options = s.options;
    out->surfaces = std::move(s.surfaces);
  });
  RibParser(ri).parseString(rib, "p.rib");
  return out;
}

inline std::string pts(const std::vector<V3d>& p) {
  std::ostringstream s;
  s.precision(17);
  for (auto& q : p) s << q.x << " " << q.y << " " << q.z << " ";
  return s.str();
}

/// Pixels of an image whose alpha differs from `expect` where an opaque
/// render of the same scene is fully covered (with its 8 neighbours).
inline int offLayers(const Rendered& translucent, const Rendered& opaque, float expect, int* interior) {
  int bad = 0;
  *interior = 0;
  for (int y = 1; y + 1 < opaque.height(); ++y)
    for (int x = 1; x + 1 < opaque.width(); ++x) {
      bool inside = true;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) inside &= opaque.px(x + dx, y + dy)[3] == 1.f;
      if (!inside) continue;
      ++*interior;
      if (std::abs(translucent.px(x, y)[3] - expect) > 1e-6f) ++bad;
    }
  return bad;
}

/// The crack test of one closed surface (RIB geometry in `body`, placed at
/// the origin) at shading rates 0.25 to 16 and two distances, Sides 1 and 2.
/// `plugins`: where the body's shaders come from (the standard library if
/// null).
inline void crackTest(const std::string& name, const std::string& body, double near, double far,
                      const PluginRegistry* plugins = nullptr) {
  for (double dist : {near, far})
    for (double rate : {0.25, 1.0, 4.0, 16.0})
      for (int sides : {2, 1}) {
        auto rib = [&](bool translucent) {
          std::ostringstream s;
          s << "Format 96 96 1\nPixelSamples 4 4\nPixelFilter \"box\" 1 1\nProjection \"perspective\" \"fov\" 45\n"
            << "ShadingRate " << rate << "\nTranslate 0 0 " << dist << "\nRotate 27 1 0.4 0.1\nWorldBegin\n"
            << "Surface \"constant\"\nSides " << sides << "\n"
            << (translucent ? "Opacity [0.5 0.5 0.5]\n" : "") << body << "WorldEnd\n";
          return s.str();
        };
        Rendered t = renderRib(rib(true), 2, nullptr, plugins), o = renderRib(rib(false), 2, nullptr, plugins);
        int interior = 0;
        const int bad = offLayers(t, o, sides == 2 ? 0.75f : 0.5f, &interior);
        EXPECT_GT(interior, 100) << name;
        EXPECT_EQ(bad, 0) << name << ": " << bad << " of " << interior << " interior pixels off their layers at distance "
                          << dist << ", ShadingRate " << rate << ", Sides " << sides;
      }
}

/// Adds each boundary segment of grid g, as exact bits in a canonical
/// order, to `seg` (collapsed segments, snapped or at a pole, left out).
inline void addBoundarySegments(const Grid& g, std::map<std::array<float, 6>, int>& seg) {
  std::vector<V3f> ring;
  for (int i = 0; i < g.nu; ++i) ring.push_back(g.P[size_t(g.idx(i, 0))]);
  for (int j = 0; j < g.nv; ++j) ring.push_back(g.P[size_t(g.idx(g.nu, j))]);
  for (int i = g.nu; i > 0; --i) ring.push_back(g.P[size_t(g.idx(i, g.nv))]);
  for (int j = g.nv; j > 0; --j) ring.push_back(g.P[size_t(g.idx(0, j))]);
  for (size_t k = 0; k < ring.size(); ++k) {
    V3f a = ring[k], b = ring[(k + 1) % ring.size()];
    if ((a - b).length() < 1e-6f) continue;
    if (std::tie(b.x, b.y, b.z) < std::tie(a.x, a.y, a.z)) std::swap(a, b);
    ++seg[{a.x, a.y, a.z, b.x, b.y, b.z}];
  }
}

/// The grids of `s` as a frame makes them: culled by its whole bound, then
/// split keeping the dicer's region. What is deferred cannot touch the
/// region, so no bucket would ever split it: dropped, as the frame drops it.
inline void splitForRegion(const Dicer& dicer, const Surface& s, std::vector<GridDesc>& grids, Stats& st) {
  Box2f raster;
  float zmin;
  if (!dicer.surfaceBound(s, raster, zmin, st)) return;
  std::vector<Dicer::Deferred> deferred;
  dicer.split(s, nullptr, dicer.region(), grids, deferred, st);
}

/// Splits and dices every surface of `sc` with options `o` (all of the
/// raster plus a 2-pixel margin), calling `fn` with each grid.
inline void forEachGrid(const Scene& sc, const Options& o, const std::function<void(const Grid&)>& fn) {
  Camera cam(o);
  Dicer dicer(cam, o, Box2f(V2f(-2, -2), V2f(float(o.xres + 2), float(o.yres + 2))));
  for (auto& surf : sc.surfaces) {
    std::vector<GridDesc> grids;
    Stats st;
    splitForRegion(dicer, *surf, grids, st);
    for (const GridDesc& t : grids) {
      Grid g;
      dicer.dice(t, g);
      fn(g);
    }
  }
}

/// Dices every surface of a closed scene and counts the boundary segments of
/// all its grids, as exact bits: crack-free means each is in exactly two
/// grids. Returns the segments seen a number of times other than two.
inline int unmatchedSegments(const Scene& sc, int* total) {
  Options o = sc.options;
  o.xres = o.yres = 200;
  o.projection = Projection::Perspective;
  o.fov = 50;
  std::map<std::array<float, 6>, int> seg;
  forEachGrid(sc, o, [&](const Grid& g) { addBoundarySegments(g, seg); });
  int bad = 0;
  for (auto& [k, n] : seg) bad += n != 2;
  *total = int(seg.size());
  return bad;
}


/// Dices every surface of a scene and counts the grid vertices whose
/// position (as bits) some other grid also has, but with another direction
/// of displacement (the side's normal, Grid::sharedN, where it is not the
/// face's own N): displacement would move them apart. `shared` gets the
/// number of positions seen in more than one grid.
inline int disagreeingNormals(const Scene& sc, int* shared) {
  Options o = sc.options;
  o.xres = o.yres = 200;
  o.projection = Projection::Perspective;
  o.fov = 50;
  std::map<std::array<float, 3>, std::pair<std::array<float, 3>, int>> seen;  // P -> (N, grids)
  int bad = 0;
  forEachGrid(sc, o, [&](const Grid& g) {
    std::map<std::array<float, 3>, bool> mine;
    std::map<size_t, V3f> along;
    for (const auto& [k, n] : g.sharedN) along[k] = n;
    for (int j = 0; j <= g.nv; ++j)
      for (int i = 0; i <= g.nu; ++i) {
        if (i > 0 && i < g.nu && j > 0 && j < g.nv) continue;
        const size_t k = size_t(g.idx(i, j));
        const V3f d = along.count(k) ? along[k] : g.N[k];
        const std::array<float, 3> p{g.P[k].x, g.P[k].y, g.P[k].z}, n{d.x, d.y, d.z};
        if (!mine.emplace(p, true).second) continue;  // a collapsed edge: the same point twice
        auto [it, fresh] = seen.emplace(p, std::make_pair(n, 1));
        if (fresh) continue;
        ++it->second.second;
        if (it->second.first != n) ++bad;
      }
  });
  *shared = 0;
  for (auto& [p, v] : seen) *shared += v.second > 1;
  return bad;
}

}  // namespace spangle::test
