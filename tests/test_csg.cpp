// CSG (SolidBegin/SolidEnd) against an exact ray cast written here: spheres
// as depth intervals along each orthographic ray, the CSG tree evaluated at
// every interval end, the surfaces where the ray crosses the whole solid's
// boundary composited front to back. Difference and intersection, nesting,
// transparent solids, and the cut face lit with its normal turned to the
// viewer.
#include "test_util.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

using namespace spangle;

namespace {

struct Ball {
  double x, y, z, r;
  float col[3], opacity;
};

/// A CSG tree over balls: a leaf is a ball's index; an operation "union",
/// "intersection" or "difference" over subtrees.
struct Tree {
  std::string op;  // "primitive", "union", "intersection", "difference"
  int ball = -1;
  std::vector<Tree> kids;
  bool inside(const std::vector<bool>& in) const {
    if (op == "primitive") return in[size_t(ball)];
    if (op == "union") return std::any_of(kids.begin(), kids.end(), [&](const Tree& k) { return k.inside(in); });
    if (op == "intersection") return std::all_of(kids.begin(), kids.end(), [&](const Tree& k) { return k.inside(in); });
    if (!kids[0].inside(in)) return false;
    for (size_t k = 1; k < kids.size(); ++k)
      if (kids[k].inside(in)) return false;
    return true;
  }
  std::string rib(const std::vector<Ball>& balls) const {
    std::ostringstream o;
    o << "SolidBegin \"" << op << "\"\n";
    if (op == "primitive") {
      const Ball& b = balls[size_t(ball)];
      o << "AttributeBegin\nColor [" << b.col[0] << " " << b.col[1] << " " << b.col[2] << "]\nOpacity [" << b.opacity
        << " " << b.opacity << " " << b.opacity << "]\nTranslate " << b.x << " " << b.y << " " << b.z << "\nSphere "
        << b.r << " " << -b.r << " " << b.r << " 360\nAttributeEnd\n";
    }
    for (const Tree& k : kids) o << k.rib(balls);
    o << "SolidEnd\n";
    return o.str();
  }
};

const int kRes = 64;
const double kHalf = 1.5;  // the screen window, -1.5..1.5 each way

/// The pixel's colour and alpha by the ray cast: 8 x 8 rays a pixel, each
/// compositing the solid's boundary crossings front to back (colour from
/// the ball whose surface it is).
void reference(const std::vector<Ball>& balls, const Tree& t, int px, int py, float out[4]) {
  for (int c = 0; c < 4; ++c) out[c] = 0;
  const int m = 8;
  for (int j = 0; j < m; ++j)
    for (int i = 0; i < m; ++i) {
      const double x = -kHalf + (px + (i + 0.5) / m) * 2 * kHalf / kRes;
      const double y = kHalf - (py + (j + 0.5) / m) * 2 * kHalf / kRes;
      struct Event {
        double z;
        int ball;
        bool enter;
      };
      std::vector<Event> ev;
      for (size_t b = 0; b < balls.size(); ++b) {
        const double dx = x - balls[b].x, dy = y - balls[b].y, h = balls[b].r * balls[b].r - dx * dx - dy * dy;
        if (h <= 0) continue;
        ev.push_back({balls[b].z - std::sqrt(h), int(b), true});
        ev.push_back({balls[b].z + std::sqrt(h), int(b), false});
      }
      std::sort(ev.begin(), ev.end(), [](const Event& a, const Event& b) { return a.z < b.z; });
      std::vector<bool> in(balls.size(), false);
      double T = 1;
      float c[3] = {0, 0, 0};
      for (const Event& e : ev) {
        const bool before = t.inside(in);
        in[size_t(e.ball)] = e.enter;
        if (t.inside(in) == before) continue;
        const Ball& b = balls[size_t(e.ball)];
        for (int k = 0; k < 3; ++k) c[k] += float(T * b.opacity * b.col[k]);
        T *= 1 - b.opacity;
      }
      for (int k = 0; k < 3; ++k) out[k] += c[k] / (m * m);
      out[3] += float((1 - T) / (m * m));
    }
}

std::string scene(const std::vector<Ball>& balls, const Tree& t, const std::string& shading = "Surface \"constant\"\n") {
  std::ostringstream o;
  o << "Format " << kRes << " " << kRes << " 1\nPixelSamples 4 4\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n"
    << "ScreenWindow " << -kHalf << " " << kHalf << " " << -kHalf << " " << kHalf << "\nWorldBegin\n"
    << shading << t.rib(balls) << "WorldEnd\n";
  return o.str();
}

struct Score {
  int edge = 0, wrong = 0, covered = 0;
};
/// Pixels where the render and the ray cast differ by more than 0.2 in any
/// channel (4 x 4 jittered samples against 8 x 8 rays: an edge pixel can
/// differ by 0.1 or so), and how many pixels are edges (the cast's pixel
/// is neither empty nor one surface alone).
Score compare(const std::vector<Ball>& balls, const Tree& t, const test::Rendered& r) {
  Score s;
  for (int y = 0; y < kRes; ++y)
    for (int x = 0; x < kRes; ++x) {
      float ref[4];
      reference(balls, t, x, y, ref);
      const float* p = r.px(x, y);
      float single[4];  // the cast at the pixel centre alone: is the pixel uniform?
      bool edge = ref[3] > 0.f && ref[3] < 0.999f;
      for (int c = 0; c < 3 && !edge; ++c) edge = std::abs(ref[c] - std::round(ref[c] * 4) / 4) > 1e-3f;
      (void)single;
      s.edge += edge;
      s.covered += ref[3] > 0.5f;
      bool bad = false;
      for (int c = 0; c < 4; ++c) bad |= std::abs(p[c] - ref[c]) > 0.2f;
      s.wrong += bad;
    }
  return s;
}

const std::vector<Ball> kBalls = {
    {0.0, 0.0, 5.0, 1.0, {1, 0, 0}, 1.f},   // 0: red
    {0.6, 0.3, 4.4, 0.7, {0, 1, 0}, 1.f},   // 1: green, poking out of red's front
    {-0.5, -0.4, 5.6, 0.6, {0, 0, 1}, 1.f}, // 2: blue, out of red's back and side
};
Tree leaf(int b) { return Tree{"primitive", b, {}}; }

void check(const char* what, const std::vector<Ball>& balls, const Tree& t) {
  const test::Rendered r = test::renderRib(scene(balls, t));
  const Score s = compare(balls, t, r);
  std::printf("csg %s: %d wrong pixels, %d edge pixels, %d covered\n", what, s.wrong, s.edge, s.covered);
  EXPECT_GT(s.covered, 200) << what;
  EXPECT_LE(s.wrong * 100, s.edge) << what;  // within 1% of the edge pixels
}

}  // namespace

TEST(Csg, DifferenceMatchesTheRayCast) {
  check("red - green", kBalls, Tree{"difference", -1, {leaf(0), leaf(1)}});
}

TEST(Csg, IntersectionMatchesTheRayCast) {
  check("red & green", kBalls, Tree{"intersection", -1, {leaf(0), leaf(1)}});
}

TEST(Csg, NestedSolidsMatchTheRayCast) {
  check("red - (green | blue)", kBalls, Tree{"difference", -1, {leaf(0), Tree{"union", -1, {leaf(1), leaf(2)}}}});
  check("(red & green) | blue", kBalls, Tree{"union", -1, {Tree{"intersection", -1, {leaf(0), leaf(1)}}, leaf(2)}});
}

TEST(Csg, TransparentSolidsCompositeTheirFacesInDepth) {
  // Coloured glass with a bite out of it: every face where the ray crosses
  // the solid's boundary, front and back, composited.
  std::vector<Ball> glass = kBalls;
  glass[0].opacity = 0.4f;
  glass[1].opacity = 0.6f;
  check("glass red - green", glass, Tree{"difference", -1, {leaf(0), leaf(1)}});
}

TEST(Csg, TheCheckFailsOnAPlainUnion) {
  // The same comparison on the scene without its solids (every surface
  // drawn: what spangle drew before CSG) finds many wrong pixels.
  const Tree diff{"difference", -1, {leaf(0), leaf(1)}};
  std::string rib = scene(kBalls, diff);
  for (const char* k : {"SolidBegin \"difference\"\n", "SolidBegin \"primitive\"\n", "SolidEnd\n"})
    for (size_t at; (at = rib.find(k)) != std::string::npos;) rib.erase(at, std::string(k).size());
  const Score s = compare(kBalls, diff, test::renderRib(rib));
  EXPECT_GT(s.wrong, 100);
}

TEST(Csg, TheCutFaceIsLitWithItsNormalTowardsTheViewer) {
  // red - green, matte, lit along the view: where the ray enters the hole
  // it sees green's far side from inside, its normal turned to the eye, so
  // its brightness is the cosine between that normal and the light, which
  // is (z - centre z) / r at the far intersection; unturned it would be
  // black.
  const Tree diff{"difference", -1, {leaf(0), leaf(1)}};
  const test::Rendered r = test::renderRib(scene(
      kBalls, diff, "LightSource \"distantlight\" 1 \"from\" [0 0 0] \"to\" [0 0 1]\nSurface \"matte\" \"Ka\" 0\n"));
  const Ball& g = kBalls[1];
  // Whether the ray at (wx, wy) sees green's far side (red's front inside
  // green, green's back inside red), and that side's brightness.
  auto seen = [&](double wx, double wy, double& want) {
    const double dx = wx - g.x, dy = wy - g.y, h = g.r * g.r - dx * dx - dy * dy;
    const double hr = 1.0 - wx * wx - wy * wy;  // red: centre (0, 0, 5), radius 1
    if (h <= 0 || hr <= 0) return false;
    const double zgNear = g.z - std::sqrt(h), zgFar = g.z + std::sqrt(h);
    const double zrNear = 5.0 - std::sqrt(hr), zrFar = 5.0 + std::sqrt(hr);
    want = (zgFar - g.z) / g.r;
    return zgNear < zrNear && zrNear < zgFar && zgFar < zrFar;
  };
  const double px = 2 * kHalf / kRes;
  int checked = 0;
  for (int y = 0; y < kRes; ++y)
    for (int x = 0; x < kRes; ++x) {
      const double wx = -kHalf + (x + 0.5) * px, wy = kHalf - (y + 0.5) * px;
      double want, w2;
      // The whole pixel (its centre and a margin around it) sees it.
      bool all = seen(wx, wy, want);
      for (int c = 0; c < 4 && all; ++c) all = seen(wx + ((c & 1) ? 0.75 : -0.75) * px, wy + ((c & 2) ? 0.75 : -0.75) * px, w2);
      if (!all) continue;
      ++checked;
      EXPECT_NEAR(r.px(x, y)[1], want, 0.03) << x << "," << y;
      EXPECT_NEAR(r.px(x, y)[0], 0.0, 1e-6) << x << "," << y;
    }
  EXPECT_GT(checked, 50);
}

TEST(Csg, OpenSolidsAreCountedAndWarned) {
  // A hemisphere is not closed: rays through it end inside.
  const std::string rib = std::string("Format 32 32 1\nProjection \"orthographic\"\nWorldBegin\n") +
                          "SolidBegin \"difference\"\nSolidBegin \"primitive\"\nTranslate 0 0 5\nSphere 0.8 -0.8 0 360\n"
                          "SolidEnd\nSolidBegin \"primitive\"\nTranslate 0 0 5\nSphere 0.3 -0.3 0.3 360\nSolidEnd\n"
                          "SolidEnd\nWorldEnd\n";
  // Said by the library (a program rendering through it sees it, not only
  // the command line).
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  const test::Rendered r = test::renderRib(rib, 2, &diag);
  EXPECT_GT(r.result.stats.csg_samples, 100u);
  EXPECT_GT(r.result.stats.csg_open_samples * 10, r.result.stats.csg_samples);
  EXPECT_EQ(diag.count("open solid"), 1);
  // A closed one: none.
  Diagnostics quiet;
  quiet.setLevel(Diagnostics::Level::Quiet);
  const test::Rendered c = test::renderRib(scene(kBalls, Tree{"difference", -1, {leaf(0), leaf(1)}}), 2, &quiet);
  EXPECT_GT(c.result.stats.csg_samples, 1000u);
  EXPECT_LT(c.result.stats.csg_open_samples * 1000, c.result.stats.csg_samples);
  EXPECT_EQ(quiet.count("open solid"), 0);
}

TEST(Csg, TheAqsisCsgSceneRendersItsSolids) {
  // Aqsis's example: a cube intersected with a sphere less three cylinders
  // (with Sides 1, which solids' own surfaces ignore: their back faces are
  // where rays leave them).
  const std::string file = test::sharedScenes() + "/rib/aqsis/solidmodeling/csg.rib";
  if (!std::ifstream(file)) GTEST_SKIP() << "../shared/scenes is not beside this checkout (CI always has it)";
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Error);
  // The scene's frame at 120 x 90.
  auto small = [&](FrameResult& out) {
    return [&out, &diag](Scene& s) {
      s.options.xres = 120, s.options.yres = 90;
      RenderSettings rs;
      rs.threads = 2;
      out = renderFrame(s, rs, diag);
    };
  };
  FrameResult res;
  RiBuilder ri(diag, PluginRegistry::standard(), small(res));
  RibParser(ri).parseFile(file);
  EXPECT_GT(res.stats.csg_samples, 5000u);
  EXPECT_EQ(res.stats.csg_open_samples, 0u);
  EXPECT_EQ(res.stats.fragments_dropped, 0u);
  EXPECT_EQ(diag.count("unsupported request SolidBegin"), 0);
  // Not the plain union of its pieces (what the scene drew before): the
  // same frame with the Solid requests taken out differs over much of the
  // picture.
  std::ifstream in(file);
  std::stringstream ss;
  ss << in.rdbuf();
  std::string plain;
  for (std::string line; std::getline(ss, line);)
    if (line.find("Solid") == std::string::npos) plain += line + "\n";
  FrameResult flat;
  RiBuilder ri2(diag, PluginRegistry::standard(), small(flat));
  RibParser(ri2).parseString(plain, "csg-plain.rib");
  int differ = 0;
  for (size_t i = 0; i < res.image.rgba.size(); i += 4)
    differ += std::abs(res.image.rgba[i] - flat.image.rgba[i]) + std::abs(res.image.rgba[i + 1] - flat.image.rgba[i + 1]) +
                  std::abs(res.image.rgba[i + 2] - flat.image.rgba[i + 2]) >
              0.1f;
  std::printf("csg scene: %d of %zu pixels differ from the plain union\n", differ, res.image.rgba.size() / 4);
  EXPECT_GT(differ, 1000);
}

// ---- Swept spheres (Geometry "sweptsphere"), seen orthographically: the
// union of the spheres along the segment, whose outline is the union of
// their discs, a radius varying linearly along the projected segment.

TEST(SweptSphere, CoverageIsItsAnalyticOutline) {
  const double c0[3] = {-0.8, -0.5, 5.0}, c1[3] = {0.7, 0.6, 5.8}, r0 = 0.35, r1 = 0.2;
  std::ostringstream rib;
  rib << "Format " << kRes << " " << kRes << " 1\nPixelSamples 4 4\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n"
      << "ScreenWindow " << -kHalf << " " << kHalf << " " << -kHalf << " " << kHalf << "\nWorldBegin\nSurface \"constant\"\n"
      << "Geometry \"sweptsphere\" \"P\" [" << c0[0] << " " << c0[1] << " " << c0[2] << " " << c1[0] << " " << c1[1] << " "
      << c1[2] << "] \"radius\" [" << r0 << " " << r1 << "]\nWorldEnd\n";
  const test::Rendered r = test::renderRib(rib.str());
  // Inside the outline: min over t of |q - c(t)| - r(t) <= 0 (convex in t).
  auto inside = [&](double x, double y) {
    auto f = [&](double t) {
      const double cx = c0[0] + t * (c1[0] - c0[0]), cy = c0[1] + t * (c1[1] - c0[1]);
      return std::hypot(x - cx, y - cy) - (r0 + t * (r1 - r0));
    };
    double lo = 0, hi = 1;
    for (int k = 0; k < 40; ++k) {
      const double m1 = lo + (hi - lo) / 3, m2 = hi - (hi - lo) / 3;
      (f(m1) < f(m2) ? hi : lo) = (f(m1) < f(m2) ? m2 : m1);
    }
    return f(0.5 * (lo + hi)) <= 0;
  };
  double area = 0, refArea = 0;
  int wrong = 0, edge = 0;
  const double px = 2 * kHalf / kRes;
  for (int y = 0; y < kRes; ++y)
    for (int x = 0; x < kRes; ++x) {
      double cov = 0;
      for (int j = 0; j < 8; ++j)
        for (int i = 0; i < 8; ++i) cov += inside(-kHalf + (x + (i + 0.5) / 8) * px, kHalf - (y + (j + 0.5) / 8) * px);
      cov /= 64;
      const float a = r.px(x, y)[3];
      area += a * px * px, refArea += cov * px * px;
      edge += cov > 0 && cov < 1;
      wrong += std::abs(a - cov) > 0.15;
    }
  std::printf("swept sphere: area %.5f against %.5f, %d wrong of %d edge pixels\n", area, refArea, wrong, edge);
  EXPECT_GT(edge, 50);
  EXPECT_LE(wrong * 100, edge);
  EXPECT_NEAR(area, refArea, 0.005 * refArea);
  // Its ends are the spheres: a bad request is a located error.
  EXPECT_THROW(test::renderRib("WorldBegin\nGeometry \"sweptsphere\" \"P\" [0 0 0 1 1 1] \"radius\" [0]\nWorldEnd\n"),
               SceneError);
}

TEST(SweptSphere, TheShippedScenesRenderClean) {
  // scenes/molecule.rib (ball and stick) and scenes/glass.rib (coloured
  // glass with holes: CSG over swept spheres), small: no warning, no open
  // solid, something drawn.
  for (const char* name : {"molecule.rib", "glass.rib"}) {
    Diagnostics diag;
    diag.setLevel(Diagnostics::Level::Quiet);
    FrameResult res;
    RiBuilder ri(diag, PluginRegistry::standard(), [&](Scene& s) {
      s.options.xres = 80, s.options.yres = 60;
      RenderSettings rs;
      rs.threads = 2;
      res = renderFrame(s, rs, diag);
    });
    RibParser(ri).parseFile(test::sourceDir() + "/scenes/" + name);
    EXPECT_TRUE(diag.counts().empty()) << name << ": " << (diag.counts().empty() ? "" : diag.counts().begin()->first);
    EXPECT_EQ(res.stats.csg_open_samples, 0u) << name;
    double alpha = 0;
    for (size_t i = 3; i < res.image.rgba.size(); i += 4) alpha += res.image.rgba[i];
    EXPECT_GT(alpha, 400.0) << name;
  }
}

TEST(Csg, MalformedSolidsAreLocatedErrors) {
  auto err = [](const std::string& body) {
    try {
      test::renderRib("WorldBegin\n" + body + "WorldEnd\n");
    } catch (const SceneError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(err("SolidBegin \"xor\"\nSolidEnd\n").find("test.rib:2:"), std::string::npos);
  EXPECT_NE(err("SolidEnd\n").find("SolidEnd without SolidBegin"), std::string::npos);
  EXPECT_NE(err("SolidBegin \"union\"\nSphere 1 -1 1 360\n").find("inside the SolidBegin at test.rib:2"),
            std::string::npos);
  EXPECT_NE(err("SolidBegin \"primitive\"\nSolidBegin \"union\"\nSolidEnd\nSolidEnd\n").find("primitive"),
            std::string::npos);
  // Geometry in an operation but no primitive: drawn, and said.
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  test::renderRib("WorldBegin\nSolidBegin \"union\"\nSphere 1 -1 1 360\nSolidEnd\nWorldEnd\n", 2, &diag);
  EXPECT_EQ(diag.count("geometry outside a primitive solid"), 1);
}

// ---- coincident faces: a slab minus a cylinder whose caps lie exactly on
// the slab's faces. Where a ray enters (or leaves) both at one depth, the
// two boundaries are one event: the hole is clean, not speckled by the
// order the fragments happen to be sorted in. Against a ray cast of the
// same solid (slab |x|,|y| <= 1.5, |z| <= 0.25; hole x^2 + y^2 <= 0.5^2),
// seen orthographically straight on and tilted.
namespace {

/// A box of half sizes (x, y, z) about the origin as six polygons: the
/// square template at distance h on +z, turned onto each axis (so every
/// face's normal points out).
std::string box(double x, double y, double z) {
  std::ostringstream o;
  auto face = [&o](const char* turn, double a, double b, double h) {
    o << "TransformBegin\n" << turn << "Polygon \"P\" [" << -a << " " << -b << " " << h << " " << a << " " << -b << " "
      << h << " " << a << " " << b << " " << h << " " << -a << " " << b << " " << h << "]\nTransformEnd\n";
  };
  face("", x, y, z), face("Rotate 180 1 0 0\n", x, y, z);
  face("Rotate 90 0 1 0\n", z, y, x), face("Rotate -90 0 1 0\n", z, y, x);
  face("Rotate -90 1 0 0\n", x, z, y), face("Rotate 90 1 0 0\n", x, z, y);
  return o.str();
}

std::string slabMinusHole(double tilt, bool withHole) {
  std::ostringstream o;
  o << "Format 64 64 1\nPixelSamples 4 4\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n"
    << "ScreenWindow -2 2 -2 2\nWorldBegin\nSurface \"constant\"\nTranslate 0 0 5\nRotate " << tilt << " 1 0 0\n"
    << "SolidBegin \"difference\"\nSolidBegin \"primitive\"\n"
    << box(1.5, 1.5, 0.25) << "SolidEnd\n";
  if (withHole)
    o << "SolidBegin \"primitive\"\nCylinder 0.5 -0.25 0.25 360\nDisk 0.25 0.5 360\n"
      << "TransformBegin\nRotate 180 1 0 0\nDisk 0.25 0.5 360\nTransformEnd\nSolidEnd\n";
  o << "SolidEnd\nWorldEnd\n";
  return o.str();
}

/// Whether the orthographic ray through screen (x, y) meets the solid.
bool slabRay(double tilt, bool withHole, double x, double y) {
  // Camera (x, y, z) -> object: undo the translation, then the rotation
  // about x (Rotate turns y towards z for a positive angle).
  const double c = std::cos(tilt * 3.14159265358979323846 / 180), s = std::sin(tilt * 3.14159265358979323846 / 180);
  // o = R^-1 (x, y, -5), d = R^-1 (0, 0, 1); R^-1 about x: (x, cy + sz, -sy + cz).
  const double oy = c * y + s * -5, oz = -s * y + c * -5, dy = s, dz = c;
  double t0 = -1e30, t1 = 1e30;
  auto clip = [&](double o, double d, double lo, double hi) {
    if (std::abs(d) < 1e-15) {
      if (o < lo || o > hi) t0 = 1e30;
      return;
    }
    double a = (lo - o) / d, b = (hi - o) / d;
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a), t1 = std::min(t1, b);
  };
  clip(x, 0, -1.5, 1.5), clip(oy, dy, -1.5, 1.5), clip(oz, dz, -0.25, 0.25);
  if (!(t0 < t1)) return false;
  if (!withHole) return true;
  // The hole: x^2 + (oy + t dy)^2 <= r^2 within the slab's z range.
  double c0 = t0, c1 = t1;
  const double r2 = 0.25 - x * x;
  if (r2 < 0) return true;
  if (std::abs(dy) < 1e-15) {
    if (oy * oy > r2) return true;
  } else {
    const double r = std::sqrt(r2);
    double a = (-r - oy) / dy, b = (r - oy) / dy;
    if (a > b) std::swap(a, b);
    c0 = std::max(c0, a), c1 = std::min(c1, b);
    if (!(c0 < c1)) return true;
  }
  // The slab's interval less the hole's: empty only if the hole covers it.
  return !(c0 <= t0 && c1 >= t1);
}

/// Pixels whose neighbourhood (1.5 pixels across) the cast finds uniform,
/// and of those, how many the render gets wrong (alpha off by > 1e-3).
std::pair<int, int> slabScore(double tilt, bool withHole) {
  const test::Rendered r = test::renderRib(slabMinusHole(tilt, withHole));
  int uniform = 0, wrong = 0, holes = 0;
  for (int py = 0; py < 64; ++py)
    for (int px = 0; px < 64; ++px) {
      int hits = 0;
      const int m = 6;
      for (int j = 0; j < m; ++j)
        for (int i = 0; i < m; ++i) {
          const double x = -2 + (px - 0.25 + 1.5 * (i + 0.5) / m) * 4 / 64.0;
          const double y = 2 - (py - 0.25 + 1.5 * (j + 0.5) / m) * 4 / 64.0;
          hits += slabRay(tilt, withHole, x, y);
        }
      if (hits != 0 && hits != m * m) continue;
      ++uniform;
      const float want = hits ? 1.f : 0.f;
      holes += hits == 0;
      if (std::abs(r.px(px, py)[3] - want) > 1e-3f) ++wrong;
    }
  std::printf("slab tilt %g%s: %d uniform pixels (%d empty), %d wrong\n", tilt, withHole ? " minus hole" : "", uniform,
              holes, wrong);
  EXPECT_GT(holes, withHole ? 100 : 50);  // the hole (and the corners beyond the slab) are seen
  return {uniform, wrong};
}

}  // namespace

TEST(Csg, CoincidentFacesCutACleanHole) {
  for (double tilt : {0.0, 30.0, 55.0}) {
    auto [uniform, wrong] = slabScore(tilt, /*withHole=*/false);
    EXPECT_GT(uniform, 3000);
    EXPECT_EQ(wrong, 0) << "the slab alone, tilt " << tilt;
    std::tie(uniform, wrong) = slabScore(tilt, /*withHole=*/true);
    EXPECT_GT(uniform, 3000);
    EXPECT_EQ(wrong, 0) << "the slab minus the hole, tilt " << tilt;
  }
}

// Two translucent boxes sharing a face, as a union: where a ray leaves one
// and enters the other at the same depth it stays inside the union, so it
// meets two boundary faces (alpha 1 - 0.5^2), not four.
TEST(Csg, AUnionsSharedFaceIsNotSeen) {
  for (double tilt : {0.0, 20.0}) {
    std::ostringstream o;
    o << "Format 32 32 1\nPixelSamples 2 2\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n"
      << "ScreenWindow -2 2 -2 2\nWorldBegin\nSurface \"constant\"\nOpacity [0.5 0.5 0.5]\nTranslate 0 0 5\nRotate "
      << tilt << " 0 1 0\nSolidBegin \"union\"\n";
    for (double z : {-0.5, 0.5})
      o << "SolidBegin \"primitive\"\nTransformBegin\nTranslate 0 0 " << z << "\n" << box(1, 1, 0.5)
        << "TransformEnd\nSolidEnd\n";
    o << "SolidEnd\nWorldEnd\n";
    const test::Rendered r = test::renderRib(o.str());
    // The centre 8 x 8 pixels (screen |x|, |y| < 0.5) see through both
    // boxes whatever the tilt.
    for (int y = 12; y < 20; ++y)
      for (int x = 12; x < 20; ++x) EXPECT_NEAR(r.px(x, y)[3], 0.75f, 1e-3f) << x << " " << y << " tilt " << tilt;
  }
}
