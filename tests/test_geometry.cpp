// Transforms, camera projection, and each quadric's bound, split and dice.

#include "dicing/dicer.h"
#include "dicing/polygons.h"
#include "dicing/quadrics.h"
#include "surface_util.h"

#include <gtest/gtest.h>

#include <array>
#include <map>
#include <random>
#include <sstream>
#include <tuple>

using namespace spangle;
using namespace spangle::test;

namespace {

/// The object->camera transform of the first surface of `rib`'s world.
struct Captured {
  std::unique_ptr<Scene> scene;
};

Captured capture(const std::string& rib) {
  Captured c;
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  RiBuilder ri(diag, PluginRegistry::standard(), [&](Scene& s) {
    c.scene = std::make_unique<Scene>();
    c.scene->options = s.options;
    c.scene->surfaces = std::move(s.surfaces);
  });
  RibParser(ri).parseString(rib, "t.rib");
  return c;
}

V3f centreOf(const Surface& s) {
  Box3f b = s.bound(0, 1, 0, 1);
  return b.center();
}

}  // namespace

TEST(Transforms, RibConventions) {
  // Rotate 90 about z maps +x to +y; Translate after Rotate moves in the
  // rotated frame (transforms apply to the object, innermost first).
  Captured c = capture("WorldBegin\nRotate 90 0 0 1\nTranslate 2 0 0\nSphere 0.5 -0.5 0.5 360\nWorldEnd\n");
  V3f p = centreOf(*c.scene->surfaces[0]);
  EXPECT_NEAR(p.x, 0, 1e-4);
  EXPECT_NEAR(p.y, 2, 1e-4);
  // The camera transform before WorldBegin; Identity in the world returns to it.
  c = capture("Translate 0 0 5\nWorldBegin\nScale 3 3 3\nIdentity\nTranslate 1 0 0\nSphere 0.5 -0.5 0.5 360\nWorldEnd\n");
  p = centreOf(*c.scene->surfaces[0]);
  EXPECT_NEAR(p.x, 1, 1e-4);
  EXPECT_NEAR(p.z, 5, 1e-4);
  // Transform replaces the object-to-world part; ConcatTransform composes.
  c = capture("Translate 0 0 5\nWorldBegin\nTranslate 9 9 9\nTransform [1 0 0 0 0 1 0 0 0 0 1 0 0 1 0 1]\n"
              "ConcatTransform [2 0 0 0 0 2 0 0 0 0 2 0 1 0 0 1]\nSphere 0.5 -0.5 0.5 360\nWorldEnd\n");
  p = centreOf(*c.scene->surfaces[0]);
  EXPECT_NEAR(p.x, 1, 1e-4);
  EXPECT_NEAR(p.y, 1, 1e-4);
  EXPECT_NEAR(p.z, 5, 1e-4);
  // TransformBegin/End and AttributeBegin/End restore the transform.
  c = capture("WorldBegin\nTransformBegin\nTranslate 4 0 0\nTransformEnd\nAttributeBegin\nTranslate 0 4 0\n"
              "AttributeEnd\nSphere 0.5 -0.5 0.5 360\nWorldEnd\n");
  p = centreOf(*c.scene->surfaces[0]);
  EXPECT_NEAR(p.length(), 0, 1e-4);
  // CoordinateSystem / CoordSysTransform.
  c = capture("WorldBegin\nTranslate 0 0 3\nCoordinateSystem \"here\"\nIdentity\nCoordSysTransform \"here\"\n"
              "Sphere 0.5 -0.5 0.5 360\nWorldEnd\n");
  EXPECT_NEAR(centreOf(*c.scene->surfaces[0]).z, 3, 1e-4);
}

TEST(Camera, PerspectiveProjection) {
  Options o;
  o.xres = 200;
  o.yres = 100;
  o.projection = Projection::Perspective;
  o.fov = 90;
  Camera cam(o);
  // Frame aspect 2: screen window [-2,2]x[-1,1]; fov spans the short side.
  V3f c = cam.toRaster(V3f(0, 0, 3));
  EXPECT_FLOAT_EQ(c.x, 100);
  EXPECT_FLOAT_EQ(c.y, 50);
  V3f top = cam.toRaster(V3f(0, 3, 3));  // 45 degrees up: top edge
  EXPECT_NEAR(top.y, 0, 1e-4);
  V3f right = cam.toRaster(V3f(6, 0, 3));  // x/z = 2: right edge
  EXPECT_NEAR(right.x, 200, 1e-3);
  EXPECT_FLOAT_EQ(right.z, 3);
  // Frustum culling of camera-space boxes, including boxes across the eye plane.
  EXPECT_FALSE(cam.boxOutside(Box3f(V3f(-1, -1, 2), V3f(1, 1, 3)), 0, 0, 200, 100));
  EXPECT_TRUE(cam.boxOutside(Box3f(V3f(10, -1, 2), V3f(11, 1, 3)), 0, 0, 200, 100));
  EXPECT_TRUE(cam.boxOutside(Box3f(V3f(-1, -1, -3), V3f(1, 1, -2)), 0, 0, 200, 100));
  EXPECT_FALSE(cam.boxOutside(Box3f(V3f(-1, -1, -1), V3f(1, 1, 1)), 0, 0, 200, 100));
}

TEST(Camera, ScreenWindowAndOrthographic) {
  Options o;
  o.xres = o.yres = 64;
  o.screenWindow = Box2f(V2f(0, 0), V2f(2, 2));
  Camera cam(o);
  EXPECT_FLOAT_EQ(cam.toRaster(V3f(1, 1, 7)).x, 32);
  EXPECT_FLOAT_EQ(cam.toRaster(V3f(0, 2, 7)).y, 0);
}

// RISpec: the transformation current at Projection becomes part of
// camera-to-screen, after the projection. The reference is the formula: a
// rectangle whose edges lie on pixel boundaries, moved by the screen
// transform, covers exactly the pixels whose centres it holds.
TEST(Camera, TransformBeforeProjectionActsInScreenSpace) {
  struct Case {
    const char* name;
    const char* before;     // transform requests before Projection
    bool perspective;
    double x0, x1, y0, y1;  // the rectangle's screen bound after them
  };
  const Case cases[] = {
      {"none", "", false, 0.25, 0.75, 0, 0.5},
      {"mirror", "Scale -1 1 1\n", false, -0.75, -0.25, 0, 0.5},
      {"shift", "Translate 0.5 -0.25 0\n", false, 0.75, 1.25, -0.25, 0.25},
      {"zoom", "Scale 2 2 1\n", false, 0.5, 1.5, 0, 1},
      {"rotate", "Rotate 90 0 0 1\n", false, -0.5, 0, 0.25, 0.75},
      {"perspective shift", "Translate 0.5 0 0\n", true, 0.75, 1.25, 0, 0.5},
      {"perspective mirror", "Scale 1 -1 1\n", true, 0.25, 0.75, -0.5, 0},
      // In focus (at the focal distance) a lens blurs nothing, whatever the
      // screen transform does to the lens offsets.
      {"lens, rotated", "Rotate 90 0 0 1\nDepthOfField 2 1 2\n", true, -0.5, 0, 0.25, 0.75},
  };
  for (const Case& c : cases) {
    // The rectangle [0.25, 0.75] x [0, 0.5] on screen: at depth 2 under a
    // 90-degree perspective (screen = camera / z), or at any depth ortho.
    const double k = c.perspective ? 2 : 1;
    std::ostringstream rib;
    rib << "Format 32 32 1\nPixelSamples 3 3\nPixelFilter \"box\" 1 1\n" << c.before
        << (c.perspective ? "Projection \"perspective\" \"fov\" 90\n" : "Projection \"orthographic\"\n")
        << "WorldBegin\nSides 1\nSurface \"constant\"\nPolygon \"P\" [" << 0.25 * k << " 0 " << k << " "
        << 0.25 * k << " " << 0.5 * k << " " << k << " " << 0.75 * k << " " << 0.5 * k << " " << k << " " << 0.75 * k
        << " 0 " << k << "]\nWorldEnd\n";
    const Rendered r = renderRib(rib.str());
    ASSERT_EQ(r.width(), 32) << c.name;
    int wrong = 0, covered = 0, edge = 0;
    for (int j = 0; j < 32; ++j)
      for (int i = 0; i < 32; ++i) {
        const double x = -1 + (i + 0.5) / 16, y = 1 - (j + 0.5) / 16;
        const bool in = x > c.x0 && x < c.x1 && y > c.y0 && y < c.y1;
        covered += in;
        const float e = std::abs(r.px(i, j)[3] - (in ? 1.f : 0.f));
        // A sample exactly on a pixel boundary (the jitter's grid holds
        // them) lies on the rectangle's edge: either side is right.
        wrong += e > 1.f / 9 + 1e-6f;
        edge += e > 1e-6f;
      }
    EXPECT_GT(covered, 0) << c.name;
    EXPECT_EQ(wrong, 0) << c.name << ": pixels whose coverage is not the formula's";
    EXPECT_LE(edge, 4) << c.name << ": pixels a sample on an edge went the other way";
  }
}

namespace {

struct QuadricCase {
  QuadricParams q;
  /// Implicit test of a point on the surface (object space): ~0 on it.
  std::function<double(const V3d&)> implicit;
};

std::vector<QuadricCase> quadricCases() {
  auto mk = [](QuadricKind k, std::initializer_list<double> a) {
    QuadricParams q;
    q.kind = k;
    int i = 0;
    for (double x : a) q.a[i++] = x;
    return q;
  };
  return {
      {mk(QuadricKind::Sphere, {1.5, -1, 1.2, 300}), [](const V3d& p) { return p.length() - 1.5; }},
      {mk(QuadricKind::Cylinder, {0.7, -1, 2, 360}), [](const V3d& p) { return std::hypot(p.x, p.y) - 0.7; }},
      {mk(QuadricKind::Cone, {2, 0.5, 270}),
       [](const V3d& p) { return std::hypot(p.x, p.y) - 0.5 * (1 - p.z / 2); }},
      {mk(QuadricKind::Disk, {0.3, 1, 360}), [](const V3d& p) { return p.z - 0.3; }},
      {mk(QuadricKind::Paraboloid, {1, 0.2, 2, 360}),
       [](const V3d& p) { return p.x * p.x + p.y * p.y - p.z / 2; }},
      {mk(QuadricKind::Hyperboloid, {1, 0, -1, 0, 1, 1, 360}),
       [](const V3d& p) {  // ruled line (1,0,-1)-(0,1,1) swept: x^2+y^2 = (1+z^2)/2
         return p.x * p.x + p.y * p.y - (1 + p.z * p.z) / 2;
       }},
      {mk(QuadricKind::Torus, {1, 0.25, 0, 360, 360}),
       [](const V3d& p) { return std::hypot(std::hypot(p.x, p.y) - 1, p.z) - 0.25; }},
  };
}

}  // namespace

TEST(Quadrics, PointsLieOnTheSurfaceAndDerivativesMatch) {
  for (auto& c : quadricCases()) {
    Quadric s(c.q, M44d(), std::make_shared<Attributes>(), false);
    for (int j = 0; j <= 10; ++j)
      for (int i = 0; i <= 10; ++i) {
        double u = i / 10.0, v = j / 10.0;
        V3d P, du, dv;
        s.evalObject(u, v, P, du, dv);
        EXPECT_NEAR(c.implicit(P), 0, 1e-9) << s.typeName() << " at " << u << "," << v;
        // Derivatives against central differences (away from the ends).
        if (i > 0 && i < 10 && j > 0 && j < 10) {
          V3d a, b, x, y;
          const double h = 1e-6;
          s.evalObject(u + h, v, a, x, y);
          s.evalObject(u - h, v, b, x, y);
          EXPECT_NEAR(((a - b) / (2 * h) - du).length(), 0, 1e-4 * (1 + du.length())) << s.typeName();
          s.evalObject(u, v + h, a, x, y);
          s.evalObject(u, v - h, b, x, y);
          EXPECT_NEAR(((a - b) / (2 * h) - dv).length(), 0, 1e-4 * (1 + dv.length())) << s.typeName();
        }
      }
  }
}

TEST(Quadrics, NormalsPointOutward) {
  // dPdu x dPdv points away from the axis for sphere, cylinder, torus.
  for (int k : {0, 1, 6}) {
    auto c = quadricCases()[size_t(k)];
    Quadric s(c.q, M44d(), std::make_shared<Attributes>(), false);
    V3d P, du, dv;
    s.evalObject(0.3, 0.5, P, du, dv);
    V3d n = du.cross(dv);
    V3d radial(P.x, P.y, k == 0 ? P.z : 0);
    if (k == 6) radial = P - V3d(P.x, P.y, 0).normalized();
    EXPECT_GT(n.dot(radial), 0) << s.typeName();
  }
}

TEST(Quadrics, BoundsContainDenseSamplesOfEverySubrange) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> U(0, 1);
  M44d xf;
  xf.setAxisAngle(V3d(1, 2, 3).normalized(), 0.7);
  xf *= M44d().setTranslation(V3d(0.5, -1, 6));
  for (auto& c : quadricCases()) {
    Quadric s(c.q, xf, std::make_shared<Attributes>(), false);
    for (int trial = 0; trial < 20; ++trial) {
      float u0 = U(rng), u1 = U(rng), v0 = U(rng), v1 = U(rng);
      if (u0 > u1) std::swap(u0, u1);
      if (v0 > v1) std::swap(v0, v1);
      Box3f b = s.bound(u0, u1, v0, v1), dense;
      for (int j = 0; j <= 40; ++j)
        for (int i = 0; i <= 40; ++i) {
          V3f P, du, dv;
          s.eval(u0 + (u1 - u0) * i / 40.f, v0 + (v1 - v0) * j / 40.f, P, du, dv);
          EXPECT_TRUE(b.intersects(P)) << s.typeName() << " trial " << trial;
          dense.extendBy(P);
        }
      // And tight: the extremes themselves (in camera space), not the box
      // of a rotated object-space box. Within 1% of the size plus what the
      // 41 x 41 samples miss between them.
      if (c.q.kind != QuadricKind::Hyperboloid) {
        const float tol = 0.01f * (dense.max - dense.min).length() + 1e-5f;
        for (int k = 0; k < 3; ++k) {
          EXPECT_LT(dense.min[k] - b.min[k], tol) << s.typeName() << " trial " << trial << " axis " << k;
          EXPECT_LT(b.max[k] - dense.max[k], tol) << s.typeName() << " trial " << trial << " axis " << k;
        }
      }
    }
  }
}

TEST(Dicer, GridsRespectGridSizeAndShadingRate) {
  Options o;
  o.xres = o.yres = 256;
  o.projection = Projection::Perspective;
  o.fov = 40;
  o.limits.gridSize = 64;
  Camera cam(o);
  Dicer dicer(cam, o, Box2f(V2f(-1, -1), V2f(257, 257)));
  auto attrs = std::make_shared<Attributes>();
  for (auto& c : quadricCases()) {
    Quadric s(c.q, M44d().setTranslation(V3d(0, 0, 8)), attrs, false);
    std::vector<GridDesc> grids;
    Stats st;
    splitForRegion(dicer, s, grids, st);
    ASSERT_FALSE(grids.empty()) << s.typeName();
    for (const GridDesc& t : grids) {
      EXPECT_LE(t.nu * t.nv, 64) << s.typeName();
      Grid g;
      dicer.dice(t, g);
      ASSERT_EQ(g.verts(), (t.nu + 1) * (t.nv + 1));
      for (size_t k = 0; k < size_t(g.verts()); ++k) {
        ASSERT_TRUE(isFinite(g.N[k]));
        EXPECT_NEAR(g.N[k].length(), 1.f, 1e-4f) << s.typeName();
        V3f r = cam.toRaster(g.P[k]);
        EXPECT_TRUE(t.raster.intersects(V2f(r.x, r.y))) << s.typeName();
      }
      // Micropolygons are at most about ShadingRate (1 pixel) on a side:
      // the edges of the grid's lattice, in raster space.
      for (int j = 0; j <= g.nv; ++j)
        for (int i = 0; i < g.nu; ++i) {
          V3f a = cam.toRaster(g.P[size_t(g.idx(i, j))]), b = cam.toRaster(g.P[size_t(g.idx(i + 1, j))]);
          EXPECT_LT(std::hypot(a.x - b.x, a.y - b.y), 2.5f) << s.typeName();
        }
    }
  }
}

namespace {

/// Every boundary segment of every grid of a closed surface, as exact bits:
/// crack-free means each appears in exactly two grids (or twice within the
/// seams of one).
std::map<std::array<float, 6>, int> boundarySegments(const Dicer& dicer, const std::vector<GridDesc>& grids) {
  std::map<std::array<float, 6>, int> seg;
  for (const GridDesc& t : grids) {
    Grid g;
    dicer.dice(t, g);
    addBoundarySegments(g, seg);
  }
  return seg;
}

}  // namespace

TEST(Dicer, SplitPiecesShareEveryEdgeVertex) {
  // A sphere close to the camera, split into many pieces of different rates
  // under strong perspective: every boundary segment of every grid is
  // shared by exactly two grids, bit for bit. A T-junction or a rounding
  // difference would leave a segment seen once.
  for (int gs : {16, 256}) {
    for (float rate : {0.25f, 4.f, 16.f}) {
      Options o;
      o.xres = o.yres = 240;
      o.projection = Projection::Perspective;
      o.fov = 70;
      o.limits.gridSize = gs;
      Camera cam(o);
      Dicer dicer(cam, o, Box2f(V2f(-2, -2), V2f(242, 242)));
      QuadricParams q;
      q.kind = QuadricKind::Sphere;
      q.a[0] = 1, q.a[1] = -1, q.a[2] = 1, q.a[3] = 360;
      auto attrs = std::make_shared<Attributes>();
      attrs->shadingRate = rate;
      M44d xf;
      xf.setAxisAngle(V3d(1, 0.3, 0.2).normalized(), 0.7);
      xf *= M44d().setTranslation(V3d(0.1, 0.05, 2.1));  // close, but wholly in view (a closed surface)
      Quadric s(q, xf, attrs, false);
      std::vector<GridDesc> grids;
      Stats st;
      splitForRegion(dicer, s, grids, st);
      ASSERT_GT(grids.size(), 4u);
      auto seg = boundarySegments(dicer, grids);
      int bad = 0;
      for (auto& [k, n] : seg) {
        if (n != 2 && bad < 3)
          ADD_FAILURE() << n << "x segment (" << k[0] << " " << k[1] << " " << k[2] << ") - (" << k[3] << " " << k[4] << " " << k[5] << ")";
        bad += n != 2;
      }
      EXPECT_EQ(bad, 0) << "gridsize " << gs << " rate " << rate << ": " << seg.size() << " segments, " << grids.size()
                        << " grids";
    }
  }
}

TEST(Dicer, EyeSplitsAndCulling) {
  // A big disk through the eye plane: one eye split where it crosses 3/4 of
  // the near plane, then ordinary splits; never projected through z <= 0.
  Options o;
  o.xres = o.yres = 64;
  o.projection = Projection::Perspective;
  Camera cam(o);
  Dicer dicer(cam, o, Box2f(V2f(-1, -1), V2f(65, 65)));
  QuadricParams q;
  q.kind = QuadricKind::Disk;
  q.a[0] = 0, q.a[1] = 50, q.a[2] = 360;
  M44d xf;
  xf.setAxisAngle(V3d(1, 0, 0), radians(-90));  // lying flat, 1 below the eye
  xf *= M44d().setTranslation(V3d(0, -1, 0));
  Quadric s(q, xf, std::make_shared<Attributes>(), false);
  std::vector<GridDesc> grids;
  Stats st;
  splitForRegion(dicer, s, grids, st);
  EXPECT_GT(st.eye_splits, 0u);
  EXPECT_EQ(st.culled_split_limit + st.culled_eye_split_limit, 0u);  // every piece diced or culled as invisible
  EXPECT_GT(st.culled_behind_eye + st.culled_frustum, 0u);
  EXPECT_FALSE(grids.empty());
  for (const GridDesc& t : grids) {
    Grid g;
    dicer.dice(t, g);
    for (auto& P : g.P) EXPECT_GT(P.z, cam.nearClip() * 0.49f);
  }
  // Behind the camera entirely: culled, no grids.
  Quadric behind(q, M44d().setTranslation(V3d(0, 0, -5)), std::make_shared<Attributes>(), false);
  grids.clear();
  Stats st2;
  splitForRegion(dicer, behind, grids, st2);
  EXPECT_TRUE(grids.empty());
  EXPECT_GE(st2.culled_behind_eye, 1u);
  EXPECT_EQ(st2.culled_split_limit + st2.culled_eye_split_limit, 0u);
}

TEST(Polygons, ConcaveAndHoledFillByEvenOdd) {
  // A square with a square hole: covered area = outer - hole.
  std::string rib =
      "Format 100 100 1\nPixelSamples 6 6\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n"
      "WorldBegin\nSurface \"constant\"\nTranslate 0 0 5\n"
      "GeneralPolygon [4 4] \"P\" [-0.8 -0.8 0  0.8 -0.8 0  0.8 0.8 0  -0.8 0.8 0"
      "  -0.4 -0.4 0  0.4 -0.4 0  0.4 0.4 0  -0.4 0.4 0]\n"
      // A concave L-shaped polygon elsewhere is not needed: the holed one already
      // takes the trimmed path.
      "WorldEnd\n";
  Rendered r = renderRib(rib);
  double sum = 0;
  for (int y = 0; y < 100; ++y)
    for (int x = 0; x < 100; ++x) sum += r.px(x, y)[3];
  double expect = (80.0 * 80.0) - (40.0 * 40.0);  // pixels: 0.8 -> 40 px half width
  EXPECT_NEAR(sum, expect, expect * 0.002);
  EXPECT_LT(r.px(50, 50)[3], 1e-6);  // the hole
  EXPECT_GT(r.px(15, 50)[3], 0.999f);
  // Concave: an L covering 3 of 4 quadrants of a square.
  Rendered l = renderRib(
      "Format 100 100 1\nPixelSamples 6 6\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n"
      "WorldBegin\nSurface \"constant\"\nTranslate 0 0 5\n"
      "Polygon \"P\" [-0.8 -0.8 0  0.8 -0.8 0  0.8 0 0  0 0 0  0 0.8 0  -0.8 0.8 0]\nWorldEnd\n");
  double ls = 0;
  for (int y = 0; y < 100; ++y)
    for (int x = 0; x < 100; ++x) ls += l.px(x, y)[3];
  EXPECT_NEAR(ls, 3 * 40.0 * 40.0, 3 * 40.0 * 40.0 * 0.002);
}

TEST(Polygons, ATinyDentKeepsVertexColoursAndSharedEdges) {
  // Two quads sharing an edge, one with a corner dented inwards by 1e-5 of
  // its size (concave, so it is triangulated): translucent, every sample
  // inside sees exactly one layer (no crack along the shared edge), and the
  // vertex colours interpolate as they do without the dent (nothing averaged).
  auto rib = [](double dent) {
    char buf[1024];
    std::snprintf(buf, sizeof buf,
                  "Format 64 32 1\nPixelSamples 4 4\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n"
                  "ScreenWindow -2 2 -1 1\nWorldBegin\nSurface \"constant\"\nTranslate 0 0 5\nOpacity [0.5 0.5 0.5]\n"
                  "PointsPolygons [5 4] [0 1 2 4 3  1 5 6 2] \"P\" [-1.5 -0.8 0  0 -0.8 0  0 0.8 0  -1.5 0.8 0  "
                  "-0.75 %.17g 0   1.5 -0.8 0  1.5 0.8 0] \"Cs\" [1 0 0  0 1 0  0 0 1  1 1 0  1 0.5 0   0 1 1  1 0 1]\n"
                  "WorldEnd\n",
                  0.8 - dent);
    return std::string(buf);
  };
  Rendered r = renderRib(rib(1.6e-5));
  // The quads span pixels x 8..56, y 3.2..28.8; the shared edge is x = 32.
  for (int y = 4; y < 28; ++y)
    for (int x = 9; x < 55; ++x) EXPECT_NEAR(r.px(x, y)[3], 0.5f, 1e-5f) << x << "," << y;
  // Both sides of the shared edge interpolate its two vertices' colours,
  // green (bottom) to blue (top), premultiplied by the opacity 0.5.
  for (int y = 4; y < 28; ++y) {
    const float t = (28.8f - (y + 0.5f)) / 25.6f;  // 0 at the bottom vertex, 1 at the top one
    for (int x : {31, 32}) {
      EXPECT_NEAR(r.px(x, y)[1], 0.5f * (1 - t), 0.05f) << x << "," << y;
      EXPECT_NEAR(r.px(x, y)[2], 0.5f * t, 0.05f) << x << "," << y;
    }
  }
  // Near the dented face's red corner the colour is red, not the average of
  // its corners (what the old trimmed path gave: (0.8, 0.5, 0.2) / 2).
  EXPECT_GT(r.px(9, 27)[0], 0.4f);
  EXPECT_LT(r.px(9, 27)[1], 0.1f);
}

TEST(Polygons, MeshSharedEdgesLeaveNoGaps) {
  // A tessellated square made of many triangles and quads (PointsPolygons):
  // full coverage inside, exactly like one big quad.
  std::string pts, idx, nv;
  const int n = 7;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) {
      double x = -0.8 + 1.6 * i / n + ((i > 0 && i < n && j > 0 && j < n) ? 0.05 * std::sin(i * 3.1 + j) : 0);
      double y = -0.8 + 1.6 * j / n + ((i > 0 && i < n && j > 0 && j < n) ? 0.05 * std::cos(i + j * 2.3) : 0);
      pts += std::to_string(x) + " " + std::to_string(y) + " " + std::to_string(0.1 * x * y) + " ";
    }
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      int a = j * (n + 1) + i, b = a + 1, c = a + n + 2, d = a + n + 1;
      if ((i + j) % 2) {
        nv += "4 ";
        idx += std::to_string(a) + " " + std::to_string(b) + " " + std::to_string(c) + " " + std::to_string(d) + " ";
      } else {
        nv += "3 3 ";
        idx += std::to_string(a) + " " + std::to_string(b) + " " + std::to_string(c) + " " + std::to_string(a) + " " +
               std::to_string(c) + " " + std::to_string(d) + " ";
      }
    }
  std::string rib = "Format 64 64 1\nPixelSamples 5 5\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n"
                    "WorldBegin\nSurface \"constant\"\nTranslate 0 0 5\nOpacity [0.5 0.5 0.5]\nPointsPolygons [" +
                    nv + "] [" + idx + "] \"P\" [" + pts + "]\nWorldEnd\n";
  Rendered r = renderRib(rib);
  // Every sample inside sees exactly one translucent layer: alpha 0.5.
  int inside = 0;
  for (int y = 8; y < 56; ++y)
    for (int x = 8; x < 56; ++x) {
      EXPECT_NEAR(r.px(x, y)[3], 0.5f, 1e-5f) << x << "," << y;
      ++inside;
    }
  EXPECT_EQ(inside, 48 * 48);
}

TEST(PrimitiveVariables, TypedPointsReachShadersInCameraSpaceAsPDoes) {
  // "vertex point Pref" given equal to P in object space equals P in
  // camera space on every grid (it was left in object space: a sticky
  // texture slid as the camera moved), whatever the primitive; a vector
  // turns with the object and a normal as normals do.
  const char* objects[] = {
      "Polygon \"P\" [0 0 0 1 0 0 1 1 0 0 1 0] \"vertex point Pref\" [0 0 0 1 0 0 1 1 0 0 1 0]",
      "PointsPolygons [4] [0 1 2 3] \"P\" [0 0 0 1 0 0 1 1 0 0 1 0] \"vertex point Pref\" [0 0 0 1 0 0 1 1 0 0 1 0]",
      "Patch \"bilinear\" \"P\" [0 0 0 1 0 0 0 1 0 1 1 0] \"vertex point Pref\" [0 0 0 1 0 0 0 1 0 1 1 0]",
      "SubdivisionMesh \"catmull-clark\" [4] [0 1 2 3] [\"interpolateboundary\"] [0 0] [] [] \"P\" [0 0 0 1 0 0 1 1 0 0 1 "
      "0] \"vertex point Pref\" [0 0 0 1 0 0 1 1 0 0 1 0]",
  };
  for (const char* obj : objects) {
    auto sc = test::captureSurfaces(std::string("Format 64 64 1\nProjection \"perspective\" \"fov\" [40]\n"
                                                "Rotate 20 0 1 0\nTranslate -0.5 -0.5 4\nWorldBegin\nRotate 30 1 0 0\n") +
                                    obj + "\nWorldEnd\n");
    ASSERT_TRUE(sc) << obj;
    int grids = 0;
    double worst = 0;
    test::forEachGrid(*sc, sc->options, [&](const Grid& g) {
      const GridVar* pref = g.var("Pref");
      ASSERT_TRUE(pref) << obj;
      ASSERT_EQ(pref->comps, 3);
      ++grids;
      for (size_t k = 0; k < g.P.size(); ++k)
        worst = std::max(worst, double((V3f(pref->data[3 * k], pref->data[3 * k + 1], pref->data[3 * k + 2]) - g.P[k]).length()));
    });
    EXPECT_GT(grids, 0) << obj;
    EXPECT_LT(worst, 1e-4) << obj;
  }
  // A vector and a normal: the plane z = 0 turned by 90 degrees about x.
  auto sc = test::captureSurfaces(
      "Format 64 64 1\nProjection \"perspective\" \"fov\" [40]\nTranslate 0 0 4\nWorldBegin\nRotate 90 1 0 0\n"
      "Polygon \"P\" [-1 -1 0 1 -1 0 1 1 0 -1 1 0] \"constant vector dir\" [0 0 1] \"constant normal nrm\" [0 0 2]\n"
      "WorldEnd\n");
  ASSERT_TRUE(sc);
  test::forEachGrid(*sc, sc->options, [&](const Grid& g) {
    const GridVar* dir = g.var("dir");
    const GridVar* nrm = g.var("nrm");
    ASSERT_TRUE(dir && nrm);
    EXPECT_NEAR(dir->data[0], 0.f, 1e-6f);
    EXPECT_NEAR(dir->data[1], -1.f, 1e-6f);
    EXPECT_NEAR(dir->data[2], 0.f, 1e-6f);
    EXPECT_NEAR(nrm->data[1], -2.f, 1e-5f);
    EXPECT_NEAR(nrm->data[2], 0.f, 1e-5f);
  });
}

TEST(PrimitiveVariables, EveryMeshLikePrimitiveSizesThemByTheSameRules) {
  // Polygons, patch meshes, subdivision meshes and curves check their
  // primitive variables in one place (dicing/primvars.h): a variable whose
  // size is not what its class asks on that primitive is said once, with
  // the count it needs, and left out; an undeclared user name too; a
  // right-sized one is used without a word; a standard name (Cs) is typed
  // by its name. The counts: two quads on 6 points (varying 6, uniform 2,
  // facevarying 8), a bicubic 4 x 4 patch mesh (one patch: varying 4,
  // vertex 16), the quads as a subdivision mesh, two cubic curves of 4
  // points (varying 4: two segment ends each, vertex 8, uniform 2).
  struct Case {
    std::string request;  // with %v: the variables
    int varying, vertex, uniform;
  };
  const std::string p6 = "\"P\" [0 0 0 1 0 0 2 0 0 0 1 0 1 1 0 2 1 0]";
  std::string p16, p8;
  for (int j = 0; j < 4; ++j)
    for (int i = 0; i < 4; ++i) p16 += std::to_string(i) + " " + std::to_string(j) + " 0 ";
  for (int k = 0; k < 8; ++k) p8 += std::to_string(k % 4) + " " + std::to_string(k / 4) + " 0 ";
  const std::vector<Case> cases = {
      {"PointsPolygons [4 4] [0 1 4 3 1 2 5 4] " + p6 + " %v", 6, 6, 2},
      {"Basis \"b-spline\" 1 \"b-spline\" 1 PatchMesh \"bicubic\" 4 \"nonperiodic\" 4 \"nonperiodic\" \"P\" [" + p16 +
           "] %v",
       4, 16, 1},
      {"SubdivisionMesh \"catmull-clark\" [4 4] [0 1 4 3 1 2 5 4] [\"interpolateboundary\"] [0 0] [] [] " + p6 + " %v", 6,
       6, 2},
      {"Basis \"b-spline\" 1 \"b-spline\" 1 Curves \"cubic\" [4 4] \"nonperiodic\" \"P\" [" + p8 +
           "] \"constantwidth\" [0.1] %v",
       4, 8, 2}};
  for (const Case& c : cases) {
    auto vals = [](int n) {
      std::string s;
      for (int i = 0; i < n; ++i) s += "0.5 ";
      return "[" + s + "]";
    };
    std::string vars = "\"varying float ok\" " + vals(c.varying) + " \"vertex float okv\" " + vals(c.vertex) +
                       " \"uniform float oku\" " + vals(c.uniform) + " \"varying float k\" " + vals(c.varying + 1) +
                       " \"vertex color kc\" " + vals(c.vertex) + " \"q\" [1] \"Cs\" " + vals(3 * c.varying);
    std::string req = c.request;
    req.replace(req.find("%v"), 2, vars);
    Diagnostics diag;
    diag.setLevel(Diagnostics::Level::Quiet);
    renderRib("Format 16 16 1\nProjection \"perspective\" \"fov\" 60\nTranslate -1 -0.5 4\nWorldBegin\n" + req +
                  "\nWorldEnd\n",
              1, &diag);
    SCOPED_TRACE(c.request.substr(0, 30));
    EXPECT_EQ(diag.count("primvar size k"), 1);
    EXPECT_EQ(diag.count("primvar size kc"), 1);  // a colour needs three values a vertex
    EXPECT_EQ(diag.count("primvar undeclared q"), 1);
    for (const char* fine : {"ok", "okv", "oku", "Cs"}) {
      EXPECT_EQ(diag.count(std::string("primvar size ") + fine), 0) << fine;
      EXPECT_EQ(diag.count(std::string("primvar undeclared ") + fine), 0) << fine;
    }
    bool said = false;
    for (const std::string& m : diag.messages())
      said |= m.find("\"k\" (varying) needs " + std::to_string(c.varying) + " values") != std::string::npos;
    EXPECT_TRUE(said) << "the varying count of this primitive is not in the warning";
  }
}
