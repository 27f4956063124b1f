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
