// Points and Curves: disks and ribbons facing the camera, against their
// analytic areas on the screen (a formula, not the renderer's camera).
#include "test_util.h"

#include <gtest/gtest.h>

#include <cmath>

using namespace spangle;
using namespace spangle::test;

namespace {

constexpr int kW = 128, kH = 96;
constexpr double kDepth = 5;
// Raster pixels per camera-space unit at depth kDepth (fov 40 spans the
// smaller side, the height: 2 tan(20 deg) kDepth units = kH pixels).
const double kPx = (kH / 2.0) / (std::tan(20 * M_PI / 180) * kDepth);

std::string scene(const std::string& body) {
  return "Format 128 96 1\nPixelSamples 4 4\nProjection \"perspective\" \"fov\" [40]\nTranslate 0 0 5\nWorldBegin\n"
         "Surface \"constant\"\n" +
         body + "WorldEnd\n";
}

double coverage(const Rendered& r) {
  double a = 0;
  for (size_t i = 3; i < r.result.image.rgba.size(); i += 4) a += r.result.image.rgba[i];
  return a;
}

}  // namespace

TEST(Points, EachPointIsADiskOfItsWidthFacingTheCamera) {
  Rendered r = renderRib(scene("Points \"P\" [-1 0 0  1 0.5 0] \"width\" [0.6 0.3]\n"));
  // A small disk facing the eye at angle a off the axis covers its frontal
  // area / cos(a) on the image plane (solid angle pi r^2 cos^2 a / z^2, and
  // image area f^2 / cos^3 a per unit of solid angle).
  const double c1 = kDepth / std::sqrt(1 + kDepth * kDepth), c2 = kDepth / std::sqrt(1.25 + kDepth * kDepth);
  const double want = M_PI * std::pow(0.3 * kPx, 2) / c1 + M_PI * std::pow(0.15 * kPx, 2) / c2;
  std::printf("points: %.2f pixels covered, analytic %.2f\n", coverage(r), want);
  EXPECT_NEAR(coverage(r), want, 0.01 * want);
  // constantwidth, and a Scale in the transform scales the width.
  Rendered c = renderRib(scene("Scale 2 2 2\nPoints \"P\" [0 0 0] \"constantwidth\" [0.3]\n"));
  const double wc = M_PI * std::pow(0.3 * kPx, 2);
  EXPECT_NEAR(coverage(c), wc, 0.01 * wc);
}

TEST(Curves, LinearAndCubicRibbonsCoverTheirAreas) {
  // A straight linear curve in the plane z = 0 (depth 5): a rectangle.
  Rendered l = renderRib(scene("Curves \"linear\" [2] \"nonperiodic\" \"P\" [-1 0 0  1 0 0] \"constantwidth\" [0.2]\n"));
  const double rect = 2 * kPx * 0.2 * kPx;
  std::printf("linear curve: %.2f pixels, analytic %.2f\n", coverage(l), rect);
  EXPECT_NEAR(coverage(l), rect, 0.01 * rect);
  // A cubic Bezier in the same plane with widths 0.1 -> 0.3: its area is
  // the integral of the width along its length (small curvature).
  const double P[4][2] = {{-1.5, -0.3}, {-0.5, 0.6}, {0.5, -0.6}, {1.5, 0.3}};
  double area = 0;
  const int m = 4000;
  for (int i = 0; i < m; ++i) {
    const double t = (i + 0.5) / m, s = 1 - t;
    const double dx = 3 * s * s * (P[1][0] - P[0][0]) + 6 * s * t * (P[2][0] - P[1][0]) + 3 * t * t * (P[3][0] - P[2][0]);
    const double dy = 3 * s * s * (P[1][1] - P[0][1]) + 6 * s * t * (P[2][1] - P[1][1]) + 3 * t * t * (P[3][1] - P[2][1]);
    area += (0.1 + 0.2 * t) * std::hypot(dx, dy) / m;
  }
  area *= kPx * kPx;
  Rendered c = renderRib(scene("Basis \"bezier\" 3 \"bezier\" 3\nCurves \"cubic\" [4] \"nonperiodic\" \"P\" "
                               "[-1.5 -0.3 0  -0.5 0.6 0  0.5 -0.6 0  1.5 0.3 0] \"width\" [0.1 0.3]\n"));
  std::printf("cubic curve: %.2f pixels, integral %.2f\n", coverage(c), area);
  EXPECT_NEAR(coverage(c), area, 0.02 * area);
  // Two curves in one request, one of them periodic in another.
  Rendered two = renderRib(scene("Curves \"linear\" [2 2] \"nonperiodic\" \"P\" [-1 0 0  1 0 0  -1 0.5 0  1 0.5 0] "
                                 "\"constantwidth\" [0.2]\n"));
  EXPECT_NEAR(coverage(two), 2 * rect, 0.02 * rect);
}

TEST(Curves, MalformedCurvesAreLocatedErrors) {
  EXPECT_THROW(renderRib(scene("Curves \"linear\" [3] \"nonperiodic\" \"P\" [0 0 0  1 0 0]\n")), SceneError);
  EXPECT_THROW(renderRib(scene("Curves \"cubic\" [5] \"nonperiodic\" \"P\" [0 0 0 1 0 0 2 0 0 3 0 0 4 0 0]\n")),
               SceneError);
  EXPECT_THROW(renderRib(scene("Curves \"quadratic\" [2] \"nonperiodic\" \"P\" [0 0 0 1 0 0]\n")), SceneError);
  EXPECT_THROW(renderRib(scene("Points \"P\" [0 0 0 1 1 1] \"width\" [1]\n")), SceneError);
}

// ---- particles: shaded once each, their disks sampled (as PRMan does), not
// diced into micropolygons. Orthographic, so a disk of width w covers
// pi (w/2)^2 (32 pixels a unit)^2 pixels whatever its place.
namespace {

std::string particles(int n, double width, const std::string& extra = "") {
  std::string p;
  for (int i = 0; i < n; ++i) {
    // A jittered lattice over the screen (-2..2 x -1..1), kept apart.
    const int cols = int(std::ceil(std::sqrt(2.0 * n)));
    const double x = -2 + 4.0 * (i % cols + 0.5) / cols, y = -1 + 2.0 * ((i / cols) + 0.5) / std::ceil(double(n) / cols);
    p += std::to_string(x + 0.01 * std::sin(i * 1.7)) + " " + std::to_string(y + 0.01 * std::cos(i * 2.3)) + " 1  ";
  }
  return "Format 128 64 1\nPixelSamples 8 8\nPixelFilter \"box\" 1 1\n" + extra +
         "Projection \"orthographic\"\nScreenWindow -2 2 -1 1\nWorldBegin\nSurface \"constant\"\nPoints \"P\" [" + p +
         "] \"constantwidth\" [" + std::to_string(width) + "]\n" + "WorldEnd\n";
}

}  // namespace

TEST(Particles, EachIsShadedOnceAndItsDiskSampled) {
  for (double width : {0.05, 0.5}) {  // 1.6 and 16 pixels across
    const int n = width < 0.1 ? 400 : 12;
    const Rendered r = renderRib(particles(n, width));
    const double want = n * M_PI * std::pow(width / 2 * 32, 2);
    std::printf("%d particles %.2f px wide: %.2f pixels covered, analytic %.2f; %llu shaded, %llu micropolygons\n", n,
                width * 32, coverage(r), want, (unsigned long long)r.result.stats.shaded_points,
                (unsigned long long)r.result.stats.micropolygons);
    EXPECT_NEAR(coverage(r), want, 0.01 * want) << width;
    EXPECT_EQ(r.result.stats.shaded_points, uint64_t(n));  // once each (a 16-pixel point was 841)
    EXPECT_EQ(r.result.stats.particles, uint64_t(n));
    EXPECT_EQ(r.result.stats.micropolygons, 0u);
  }
}

TEST(Particles, MotionBlurAndDepthOfFieldSpreadTheDiskKeepingItsArea) {
  // A point moving 2 units (64 pixels) over the shutter: its coverage is
  // its area, spread along the path from x = -1 to 1, at y = 0 only.
  const Rendered m = renderRib(
      "Format 128 64 1\nPixelSamples 8 8\nPixelFilter \"box\" 1 1\nShutter 0 1\nProjection \"orthographic\"\n"
      "ScreenWindow -2 2 -1 1\nWorldBegin\nSurface \"constant\"\nMotionBegin [0 1]\nPoints \"P\" [-1 0 1] "
      "\"constantwidth\" [0.25]\nPoints \"P\" [1 0 1] \"constantwidth\" [0.25]\nMotionEnd\nWorldEnd\n");
  const double area = M_PI * 4 * 4;  // radius 0.125 units = 4 pixels
  EXPECT_NEAR(coverage(m), area, 0.02 * area);
  // Raster x of the path: 32..96 (centre), the disk 4 pixels either side.
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 128; ++x) {
      const bool reach = x >= 32 - 5 && x <= 96 + 4 && y >= 32 - 5 && y <= 32 + 4;
      if (!reach) {
        EXPECT_EQ(m.px(x, y)[3], 0.f) << x << " " << y;
      }
    }
  EXPECT_GT(m.px(33, 32)[3], 0.f);
  EXPECT_GT(m.px(95, 31)[3], 0.f);
  EXPECT_GT(m.px(64, 32)[3], 0.02f);
  // Depth of field: a point out of focus covers its area spread over its
  // circle of confusion; one in focus stays sharp. Thin lens: lens radius
  // focallength / (2 fstop) = 0.25; a point at depth z seen from lens
  // offset L moves by L (1/focaldistance - 1/z) on the screen (z = 1), and
  // a screen unit is (48 / tan 20 deg) pixels.
  const Rendered d = renderRib(
      "Format 128 96 1\nPixelSamples 8 8\nPixelFilter \"box\" 1 1\nProjection \"perspective\" \"fov\" [40]\n"
      "DepthOfField 2 1 3\nWorldBegin\nSurface \"constant\"\nPoints \"P\" [-0.6 0 5  0.6 0 3] \"constantwidth\" [0.2]\n"
      "WorldEnd\n");
  const double f = 48 / std::tan(20 * M_PI / 180);
  const double r5 = 0.1 * f / 5, r3 = 0.1 * f / 3, coc = 0.25 * std::abs(1.0 / 3 - 1.0 / 5) * f;
  const double areas = M_PI * (r5 * r5 + r3 * r3);
  EXPECT_NEAR(coverage(d), areas, 0.02 * areas);
  // The blurred one's footprint: within r5 + coc of its centre, not within
  // r5 alone; the sharp one: within r3 (and a pixel).
  const double cx5 = 64 + (-0.6 / 5) * f, cx3 = 64 + (0.6 / 3) * f, cy = 48;
  double far5 = 0, sharp3 = 0;
  for (int y = 0; y < 96; ++y)
    for (int x = 0; x < 128; ++x) {
      const double a = d.px(x, y)[3], d5 = std::hypot(x + 0.5 - cx5, y + 0.5 - cy), d3 = std::hypot(x + 0.5 - cx3, y + 0.5 - cy);
      if (d5 < d3) {
        EXPECT_TRUE(a == 0.f || d5 < r5 + coc + 1) << x << " " << y;
        if (d5 > r5 + 1) far5 += a;
      } else {
        EXPECT_TRUE(a == 0.f || d3 < r3 + 1) << x << " " << y;
        if (d3 < r3 - 1) sharp3 += a < 0.999f;
      }
    }
  EXPECT_GT(far5, 2.0);       // blurred beyond its own radius
  EXPECT_EQ(sharp3, 0.0);     // in focus: solid inside
}

// Each particle carries its own primitive variables: Cs per point (it was
// dropped without a word), one Cs for all, and a malformed one said.
TEST(Particles, PerPointColoursAreTheirs) {
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  const Rendered r = renderRib(
      "Format 64 32 1\nPixelSamples 4 4\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\nScreenWindow -2 2 -1 1\n"
      "WorldBegin\nSurface \"constant\"\nTranslate 0 0 5\nPoints \"P\" [-1 0 0  1 0 0] \"Cs\" [1 0 0  0 1 0] "
      "\"constantwidth\" [0.5]\nPoints \"P\" [0 0.5 0] \"Cs\" [0 0 1] \"constantwidth\" [0.5]\n"
      "Points \"P\" [0 -0.5 0] \"varying float k\" [1 2 3] \"constantwidth\" [0.2]\nWorldEnd\n",
      1, &diag);
  const float* a = r.px(16, 16);  // x = -1
  const float* b = r.px(48, 16);  // x = 1
  const float* c = r.px(32, 8);   // y = 0.5
  EXPECT_NEAR(a[0], 1.f, 1e-4f);
  EXPECT_NEAR(a[1], 0.f, 1e-4f);
  EXPECT_NEAR(b[0], 0.f, 1e-4f);
  EXPECT_NEAR(b[1], 1.f, 1e-4f);
  EXPECT_NEAR(c[2], 1.f, 1e-4f);
  EXPECT_NEAR(c[0], 0.f, 1e-4f);
  EXPECT_EQ(diag.count("points primvar k"), 1);
}

// Curves carry their primitive variables by storage class (issue 25, item
// 4): vertex values blend as P does (the basis), varying ones linearly
// between segment ends, uniform ones a curve each; before, every curve took
// the attribute colour whatever it said.
TEST(Curves, PrimitiveVariablesFollowTheirStorageClass) {
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  // Orthographic, 32 pixels a unit: pixel (i, j) is at x = -2 + (i + 0.5) / 32, y = 1.5 - (j + 0.5) / 32.
  const Rendered r = renderRib(
      "Format 128 96 1\nPixelSamples 4 4\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n"
      "ScreenWindow -2 2 -1.5 1.5\nWorldBegin\nSurface \"constant\"\nTranslate 0 0 5\n"
      // vertex, linear: red to blue along x in [-1.5, 1.5]; opacity 1 to 0.
      "Curves \"linear\" [2] \"nonperiodic\" \"P\" [-1.5 1 0  1.5 1 0] \"vertex color Cs\" [1 0 0  0 0 1] "
      "\"vertex color Os\" [1 1 1  0 0 0] \"constantwidth\" [0.4]\n"
      // varying, three segment ends of a linear curve of two segments.
      "Curves \"linear\" [3] \"nonperiodic\" \"P\" [-1.5 0.4 0  0 0.4 0  1.5 0.4 0] "
      "\"varying color Cs\" [0 1 0  1 1 1  0 0 0] \"constantwidth\" [0.3]\n"
      // vertex, cubic B-spline: equally spaced points on a line (x from -0.5 to 0.5).
      "Basis \"b-spline\" 1 \"b-spline\" 1\n"
      "Curves \"cubic\" [4] \"nonperiodic\" \"P\" [-1.5 -0.2 0  -0.5 -0.2 0  0.5 -0.2 0  1.5 -0.2 0] "
      "\"vertex color Cs\" [0 0 0  1 0 0  0 0 0  0 0 0] \"constantwidth\" [0.3]\n"
      // uniform: one colour a curve; and a count that fits no class.
      "Curves \"linear\" [2 2] \"nonperiodic\" \"P\" [-1.5 -0.8 0  -0.5 -0.8 0  0.5 -0.8 0  1.5 -0.8 0] "
      "\"uniform color Cs\" [1 1 0  0 1 1] \"varying float k\" [1 2 3] \"constantwidth\" [0.3]\n"
      "WorldEnd\n",
      1, &diag);
  auto col = [](double x) { return int(std::lround((x + 2) * 32 - 0.5)); };
  auto row = [](double y) { return int(std::lround((1.5 - y) * 32 - 0.5)); };
  double worst = 0;
  for (int i = col(-1.3); i <= col(1.3); ++i) {
    const double x = -2 + (i + 0.5) / 32, v = (x + 1.5) / 3;
    const float* p = r.px(i, row(1));
    // Premultiplied: colour (1 - v, 0, v) at opacity 1 - v.
    worst = std::max({worst, std::abs(p[0] - (1 - v) * (1 - v)), std::abs(p[2] - v * (1 - v)),
                      std::abs(p[3] - (1 - v))});
    const float* q = r.px(i, row(0.4));
    const double w = x < 0 ? (x + 1.5) / 1.5 : 1 - x / 1.5;  // 0 -> 1 -> 0 in red and blue, green 1 -> 1 -> 0
    const double g = x < 0 ? 1 : 1 - x / 1.5;
    worst = std::max({worst, std::abs(q[0] - w), std::abs(q[1] - g), std::abs(q[2] - w)});
  }
  EXPECT_LT(worst, 2e-3) << "vertex or varying colours are not where their class puts them";
  // The B-spline's middle (t = 0.5 of its one segment) blends the second
  // point by 23/48; x = 0 lies between pixels 63 and 64.
  const double mid = 0.5 * (r.px(63, row(-0.2))[0] + r.px(64, row(-0.2))[0]);
  EXPECT_NEAR(mid, 23.0 / 48.0, 3e-3);
  EXPECT_NEAR(r.px(col(-0.45), row(-0.2))[0], (3 * 0.05 * 0.05 * 0.05 - 6 * 0.05 * 0.05 + 4) / 6, 0.02);
  const float* a = r.px(col(-1), row(-0.8));
  const float* b = r.px(col(1), row(-0.8));
  EXPECT_NEAR(a[0], 1.f, 1e-4f);
  EXPECT_NEAR(a[2], 0.f, 1e-4f);
  EXPECT_NEAR(b[0], 0.f, 1e-4f);
  EXPECT_NEAR(b[2], 1.f, 1e-4f);
  EXPECT_EQ(diag.count("primvar size k"), 1);
}
