// Motion blur: transform motion over the shutter through a hider that gives
// each sample its own time. References are closed forms, sharing no code
// with the renderer's camera or hider.
#include "test_util.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

using namespace spangle;
using namespace spangle::test;

namespace {

constexpr int kW = 96, kH = 64;
constexpr double kFov = 40, kDepth = 5, kRadius = 0.5;

std::string movingDisk(int samples, double from, double to, const char* extra = "") {
  char buf[1024];
  std::snprintf(buf, sizeof buf,
                "Format %d %d 1\nPixelSamples %d %d\nPixelFilter \"box\" 1 1\nShutter 0 1\n%s"
                "Projection \"perspective\" \"fov\" [%g]\nTranslate 0 0 %g\nWorldBegin\n"
                "LightSource \"ambientlight\" 1 \"intensity\" [1]\nSurface \"constant\"\n"
                "AttributeBegin\nMotionBegin [0 1]\nTranslate %g 0 0\nTranslate %g 0 0\nMotionEnd\n"
                "Disk 0 %g 360\nAttributeEnd\nWorldEnd\n",
                kW, kH, samples, samples, extra, kFov, kDepth, from, to, kRadius);
  return buf;
}

/// The fraction of the shutter during which the disk, moving from x = a to
/// x = b at constant speed, covers the point (X, Y) of its plane.
double timeCovered(double X, double Y, double a, double b) {
  const double h2 = kRadius * kRadius - Y * Y;
  if (h2 <= 0) return 0;
  const double h = std::sqrt(h2);
  // Centres c with |X - c| <= h, within the path [a, b].
  const double lo = std::max(std::min(a, b), X - h), hi = std::min(std::max(a, b), X + h);
  return hi > lo ? (hi - lo) / std::abs(b - a) : 0;
}

/// Where the ray through point (i + 0.5, j + 0.5) / m of pixel (px, py)
/// meets the plane at depth z: the pinhole projection, its screen window
/// [-aspect, aspect] x [-1, 1] at the fov (independent of the renderer's).
void onPlane(int px, int py, int i, int j, int m, double z, double& X, double& Y) {
  const double aspect = double(kW) / kH, t = std::tan(kFov * M_PI / 360);
  const double rx = px + (i + 0.5) / m, ry = py + (j + 0.5) / m;
  X = ((rx / kW) * 2 * aspect - aspect) * t * z;
  Y = (1 - (ry / kH) * 2) * t * z;
}

/// Each pixel's time-averaged coverage: the closed form over a 32x32
/// lattice of points in the pixel, through the pinhole projection (the
/// screen window spans [-aspect, aspect] x [-1, 1] at the fov).
std::vector<double> referenceCoverage(double a, double b) {
  std::vector<double> cov(size_t(kW) * kH, 0.0);
  constexpr int m = 32;
  for (int py = 0; py < kH; ++py)
    for (int px = 0; px < kW; ++px) {
      double sum = 0;
      for (int j = 0; j < m; ++j)
        for (int i = 0; i < m; ++i) {
          double X, Y;
          onPlane(px, py, i, j, m, kDepth, X, Y);
          sum += timeCovered(X, Y, a, b);
        }
      cov[size_t(py) * kW + size_t(px)] = sum / (m * m);
    }
  return cov;
}

}  // namespace

TEST(MotionBlur, MovingDiskCoversEachPixelForItsExactFractionOfTheShutter) {
  const double a = -1, b = 1;
  Rendered r = renderRib(movingDisk(8, a, b), 2);
  const std::vector<double> ref = referenceCoverage(a, b);
  double se = 0, sum = 0, refSum = 0, maxErr = 0;
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      const double got = r.px(x, y)[3], want = ref[size_t(y) * kW + size_t(x)];
      se += (got - want) * (got - want);
      maxErr = std::max(maxErr, std::abs(got - want));
      sum += got, refSum += want;
    }
  const double rmse = std::sqrt(se / (kW * kH));
  std::printf("moving disk, 8x8 samples: RMSE %.4f, max %.3f, coverage %.2f vs %.2f pixels (%.3f%%)\n", rmse, maxErr,
              sum, refSum, 100 * (sum - refSum) / refSum);
  EXPECT_LT(rmse, 0.03);
  EXPECT_NEAR(sum, refSum, 0.01 * refSum);
  // It is blurred: no pixel is covered for more than the disk's share of
  // the path (diameter / path length, about half) plus sampling noise.
  double peak = 0;
  for (float v : r.result.image.rgba) peak = std::max(peak, double(v));
  EXPECT_LT(peak, 0.75);
  EXPECT_GT(peak, 0.35);
}

// A motion block with many times inside one sample slot (PixelSamples 1 1:
// the slot is the whole shutter): the slot's bound takes every one of them.
// A square (half-width 6) waits off screen at x = -12, sweeps to x = 0 at
// t = 0.8 and back by 0.9, in a screen of x in [-1, 1]: the times it is
// anywhere near the screen are the 8th and 9th of 11, which a bound keeping
// at most 6 motion times a slot left out (nothing was drawn). A pixel at x
// is covered while the square's centre is within 6 of it: (6 - x) / 60 of
// the shutter, 0.1 on average over the screen.
TEST(MotionBlur, ASlotWithManyMotionTimesKeepsThemAll) {
  std::string rib = "Format 64 64 1\nPixelSamples 1 1\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n"
                    "ScreenWindow -1 1 -1 1\nShutter 0 1\nWorldBegin\nTranslate 0 0 5\n"
                    "MotionBegin [0 0.1 0.2 0.3 0.4 0.5 0.6 0.7 0.8 0.9 1]\n";
  for (int k = 0; k <= 10; ++k) rib += k == 8 ? "Translate 0 0 0\n" : "Translate -12 0 0\n";
  rib += "MotionEnd\nPolygon \"P\" [-6 -10 0  6 -10 0  6 10 0  -6 10 0]\nWorldEnd\n";
  Rendered r = renderRib(rib, 2);
  double sum = 0, left = 0, right = 0;
  for (int y = 0; y < r.height(); ++y)
    for (int x = 0; x < r.width(); ++x) {
      const double a = r.px(x, y)[3];
      sum += a;
      (x < r.width() / 2 ? left : right) += a;
    }
  const double mean = sum / (r.width() * r.height());
  // 4096 samples of a Bernoulli(0.1): a standard deviation of 0.005.
  EXPECT_NEAR(mean, 0.1, 0.025);
  EXPECT_GT(left, right * 0.9);  // (6 - x) / 60: more on the left
}

// A surface flying into the frame: out of view at the first time, where it
// is diced. Its pieces beyond the guard band were cut to be culled, and never
// were (the shutter's bound holds the screen): split to the depth limit,
// millions of pieces and minutes for one square. The square (half-width 6)
// moves from x = -12 to 0 over the shutter, in a screen of x in [-1, 1]: a
// pixel at x is covered (6 - x) / 12 of the time, 0.5 on average.
TEST(MotionBlur, ASurfaceFlyingIntoTheFrameIsDicedNotSplitForEver) {
  const std::string rib = "Format 64 64 1\nPixelSamples 2 2\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n"
                          "ScreenWindow -1 1 -1 1\nShutter 0 1\nWorldBegin\nTranslate 0 0 5\n"
                          "MotionBegin [0 1]\nTranslate -12 0 0\nTranslate 0 0 0\nMotionEnd\n"
                          "Polygon \"P\" [-6 -10 0  6 -10 0  6 10 0  -6 10 0]\nWorldEnd\n";
  Rendered r = renderRib(rib, 2);
  EXPECT_EQ(r.result.stats.culled_split_limit, 0u);
  EXPECT_LT(r.result.stats.splits, 5000u);
  double sum = 0;
  for (int y = 0; y < r.height(); ++y)
    for (int x = 0; x < r.width(); ++x) sum += r.px(x, y)[3];
  EXPECT_NEAR(sum / (r.width() * r.height()), 0.5, 0.03);
}

TEST(MotionBlur, AWrongPathIsCaught) {
  // The same comparison fails for a disk that does not move as the
  // reference says (half the path): the test can fail.
  Rendered r = renderRib(movingDisk(8, -0.5, 0.5), 1);
  const std::vector<double> ref = referenceCoverage(-1, 1);
  double se = 0;
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      const double d = r.px(x, y)[3] - ref[size_t(y) * kW + size_t(x)];
      se += d * d;
    }
  EXPECT_GT(std::sqrt(se / (kW * kH)), 0.03);
}

TEST(MotionBlur, SameImageAtAnyThreadCountAndStaticScenesUnchanged) {
  Rendered a = renderRib(movingDisk(4, -1, 1), 1), b = renderRib(movingDisk(4, -1, 1), 2);
  EXPECT_EQ(a.result.image.rgba, b.result.image.rgba);
  // A motion block whose transforms are equal is no motion: the image is
  // the static one, bit for bit, shutter or not.
  Rendered s0 = renderRib(movingDisk(4, 0.3, 0.3), 2);
  std::string noShutter = movingDisk(4, 0.3, 0.3);
  noShutter.replace(noShutter.find("Shutter 0 1\n"), 12, "");
  Rendered s1 = renderRib(noShutter, 2);
  EXPECT_EQ(s0.result.image.rgba, s1.result.image.rgba);
}

TEST(MotionBlur, ConcatenatedMotionAndTransformsAfterTheBlock) {
  // A rotation after the motion block applies at every time: the disk's
  // path turns with it (here by 90 degrees: it moves along y).
  std::string rib = movingDisk(4, -1, 1);
  rib.replace(rib.find("Disk"), 4, "Rotate 0 0 0 1\nDisk");
  Rendered plain = renderRib(movingDisk(4, -1, 1), 1), same = renderRib(rib, 1);
  EXPECT_EQ(plain.result.image.rgba, same.result.image.rgba);
  std::string turned = "Format 64 96 1\nPixelSamples 4 4\nShutter 0 1\nProjection \"perspective\" \"fov\" [40]\n"
                       "Translate 0 0 5\nRotate 90 0 0 1\nWorldBegin\nSurface \"constant\"\nAttributeBegin\n"
                       "MotionBegin [0 1]\nTranslate -1 0 0\nTranslate 1 0 0\nMotionEnd\nDisk 0 0.5 360\n"
                       "AttributeEnd\nWorldEnd\n";
  Rendered t = renderRib(turned, 1);
  // Along the image's long axis (y) the smear spans ~35 pixels; across, 18.
  auto extent = [&](bool alongY) {
    int lo = 1 << 30, hi = -1;
    for (int y = 0; y < t.height(); ++y)
      for (int x = 0; x < t.width(); ++x)
        if (t.px(x, y)[3] > 0.02f) {
          const int c = alongY ? y : x;
          lo = std::min(lo, c), hi = std::max(hi, c);
        }
    return hi - lo + 1;
  };
  EXPECT_GT(extent(true), 30);
  EXPECT_LT(extent(false), 22);
}

TEST(MotionBlur, DeformationMatchesTheSameMotionAsATransform) {
  // A square whose points move by +2 in x over the shutter, written as two
  // shapes, against the same square moved by a transform motion.
  const std::string head = "Format 96 64 1\nPixelSamples 4 4\nShutter 0 1\nProjection \"perspective\" \"fov\" [40]\n"
                           "Translate 0 0 5\nWorldBegin\nSurface \"constant\"\n";
  const std::string deform = head +
                             "MotionBegin [0 1]\nPolygon \"P\" [-1.5 -0.5 0  -0.5 -0.5 0  -0.5 0.5 0  -1.5 0.5 0]\n"
                             "Polygon \"P\" [0.5 -0.5 0  1.5 -0.5 0  1.5 0.5 0  0.5 0.5 0]\nMotionEnd\nWorldEnd\n";
  const std::string rigid = head +
                            "MotionBegin [0 1]\nTranslate 0 0 0\nTranslate 2 0 0\nMotionEnd\n"
                            "Polygon \"P\" [-1.5 -0.5 0  -0.5 -0.5 0  -0.5 0.5 0  -1.5 0.5 0]\nWorldEnd\n";
  Rendered a = renderRib(deform, 2), b = renderRib(rigid, 2);
  EXPECT_EQ(a.result.stats.primitives, 1u);
  ASSERT_EQ(a.result.image.rgba.size(), b.result.image.rgba.size());
  double se = 0, sum = 0;
  for (size_t i = 0; i < a.result.image.rgba.size(); ++i) {
    const double d = a.result.image.rgba[i] - b.result.image.rgba[i];
    se += d * d, sum += a.result.image.rgba[i];
  }
  EXPECT_LT(std::sqrt(se / double(a.result.image.rgba.size())), 1e-3);
  EXPECT_GT(sum, 0);
  // A static render of the first shape differs: it did move.
  const std::string still = head + "Polygon \"P\" [-1.5 -0.5 0  -0.5 -0.5 0  -0.5 0.5 0  -1.5 0.5 0]\nWorldEnd\n";
  Rendered c = renderRib(still, 2);
  double sc = 0;
  for (size_t i = 0; i < a.result.image.rgba.size(); ++i)
    sc += std::abs(double(a.result.image.rgba[i]) - c.result.image.rgba[i]);
  EXPECT_GT(sc, 10);
}

TEST(MotionBlur, DeformationNeedsTheSamePrimitiveAtEachTime) {
  const std::string head = "Format 32 32 1\nShutter 0 1\nProjection \"perspective\" \"fov\" [40]\nTranslate 0 0 5\n"
                           "WorldBegin\nMotionBegin [0 1]\n";
  EXPECT_THROW(renderRib(head + "Sphere 1 -1 1 360\nCylinder 1 -1 1 360\nMotionEnd\nWorldEnd\n"), SceneError);
  EXPECT_THROW(renderRib(head + "Sphere 1 -1 1 360\nMotionEnd\nWorldEnd\n").result.stats.primitives, SceneError);
  try {
    renderRib(head + "Sphere 1 -1 1 360\nCylinder 1 -1 1 360\nMotionEnd\nWorldEnd\n");
  } catch (const SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("test.rib:8:"), std::string::npos) << e.what();
  }
}

namespace {

std::string lensDisk(double fstop, double focal, double focusAt, int samples) {
  char buf[1024];
  std::snprintf(buf, sizeof buf,
                "Format %d %d 1\nPixelSamples %d %d\nPixelFilter \"box\" 1 1\nDepthOfField %g %g %g\n"
                "Projection \"perspective\" \"fov\" [%g]\nTranslate 0 0 %g\nWorldBegin\nSurface \"constant\"\n"
                "Disk 0 %g 360\nWorldEnd\n",
                kW, kH, samples, samples, fstop, focal, focusAt, kFov, kDepth, kRadius);
  return buf;
}

/// Each pixel's coverage through a thin lens of radius R focused at fd, by
/// rays: from a lens point L through the point of the focal plane that the
/// pixel point sees, to the disk's plane (an 8x8 lattice per pixel, 256
/// lens points on a polar lattice of equal areas).
std::vector<double> lensReference(double R, double fd) {
  std::vector<std::pair<double, double>> lens;
  for (int i = 0; i < 16; ++i)
    for (int j = 0; j < 16; ++j) {
      const double r = R * std::sqrt((i + 0.5) / 16), phi = 2 * M_PI * (j + 0.5) / 16;
      lens.push_back({r * std::cos(phi), r * std::sin(phi)});
    }
  std::vector<double> cov(size_t(kW) * kH, 0.0);
  constexpr int m = 8;
  for (int py = 0; py < kH; ++py)
    for (int px = 0; px < kW; ++px) {
      double sum = 0;
      for (int j = 0; j < m; ++j)
        for (int i = 0; i < m; ++i) {
          double fx, fy;  // on the focal plane z = fd
          onPlane(px, py, i, j, m, fd, fx, fy);
          for (auto [lx, ly] : lens) {
            const double k = kDepth / fd;
            const double X = lx + (fx - lx) * k, Y = ly + (fy - ly) * k;
            sum += X * X + Y * Y <= kRadius * kRadius ? 1 : 0;
          }
        }
      cov[size_t(py) * kW + size_t(px)] = sum / (m * m * double(lens.size()));
    }
  return cov;
}

}  // namespace

TEST(DepthOfField, OutOfFocusDiskKeepsItsCoverageAndSpreadsByTheCircleOfConfusion) {
  const double fstop = 1, focal = 1, fd = 3, R = focal / (2 * fstop);
  Rendered r = renderRib(lensDisk(fstop, focal, fd, 8), 2);
  const std::vector<double> ref = lensReference(R, fd);
  double se = 0, sum = 0, refSum = 0;
  int lo = kW, hi = -1;
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      const double got = r.px(x, y)[3], want = ref[size_t(y) * kW + size_t(x)];
      se += (got - want) * (got - want), sum += got, refSum += want;
      if (y == kH / 2 && got > 0.01) lo = std::min(lo, x), hi = std::max(hi, x);
    }
  const double rmse = std::sqrt(se / (kW * kH));
  // The in-focus disk's area in pixels, and the circle of confusion's
  // radius: R |1/fd - 1/z| in screen units at the raster scale.
  const double scale = (kH / 2.0) / std::tan(kFov * M_PI / 360);
  const double rPix = kRadius / kDepth * scale, coc = R * std::abs(1 / fd - 1 / kDepth) * scale;
  std::printf("defocused disk: RMSE %.4f against the ray reference; coverage %.2f (reference %.2f, in focus %.2f); "
              "width %d px (disk %.1f + circle of confusion %.1f each side)\n",
              rmse, sum, refSum, M_PI * rPix * rPix, hi - lo + 1, 2 * rPix, coc);
  EXPECT_LT(rmse, 0.03);
  EXPECT_NEAR(sum, M_PI * rPix * rPix, 0.02 * M_PI * rPix * rPix);
  // Spread: wider than the sharp disk by most of the circle of confusion
  // each side (the blur's tails are thin), no wider than all of it.
  EXPECT_GT(hi - lo + 1, 2 * rPix + 1.2 * coc);
  EXPECT_LE(hi - lo + 1, 2 * (rPix + coc) + 2);
  // And the same disk in focus (focal plane at its depth) is sharp: its
  // width is the disk's.
  Rendered sharp = renderRib(lensDisk(fstop, focal, kDepth, 8), 1);
  int slo = kW, shi = -1;
  for (int x = 0; x < kW; ++x)
    if (sharp.px(x, kH / 2)[3] > 0.01) slo = std::min(slo, x), shi = std::max(shi, x);
  EXPECT_LE(shi - slo + 1, 2 * rPix + 2);
}

TEST(DepthOfField, DeterministicWithMotionAcrossThreadCounts) {
  std::string rib = movingDisk(4, -1, 1, "DepthOfField 1 1 3\n");
  Rendered a = renderRib(rib, 1), b = renderRib(rib, 2);
  EXPECT_EQ(a.result.image.rgba, b.result.image.rgba);
  double sum = 0;
  for (size_t i = 3; i < a.result.image.rgba.size(); i += 4) sum += a.result.image.rgba[i];
  const double scale = (kH / 2.0) / std::tan(kFov * M_PI / 360), rPix = kRadius / kDepth * scale;
  EXPECT_NEAR(sum, M_PI * rPix * rPix, 0.02 * M_PI * rPix * rPix);  // blurred both ways, the same coverage
}

TEST(MotionBlur, AMovingCameraBlursLikeTheWorldMovingTheOtherWay) {
  // The camera slides from x = -1 to x = 1 (the world, seen from it, from +1
  // to -1): the same image as the disk moving from +1 to -1 past a still
  // camera, and the closed form of that.
  const std::string cam = "Format 96 64 1\nPixelSamples 8 8\nPixelFilter \"box\" 1 1\nShutter 0 1\n"
                          "Projection \"perspective\" \"fov\" [40]\nMotionBegin [0 1]\nTranslate 1 0 5\n"
                          "Translate -1 0 5\nMotionEnd\nWorldBegin\n"
                          "LightSource \"ambientlight\" 1 \"intensity\" [1]\nSurface \"constant\"\n"
                          "Disk 0 0.5 360\nWorldEnd\n";
  Rendered a = renderRib(cam, 2), b = renderRib(movingDisk(8, 1, -1), 2);
  ASSERT_EQ(a.result.image.rgba.size(), b.result.image.rgba.size());
  double maxd = 0;
  for (size_t i = 0; i < a.result.image.rgba.size(); ++i)
    maxd = std::max(maxd, double(std::abs(a.result.image.rgba[i] - b.result.image.rgba[i])));
  EXPECT_LT(maxd, 1e-4);
  const std::vector<double> ref = referenceCoverage(1, -1);
  double se = 0;
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      const double d = a.px(x, y)[3] - ref[size_t(y) * kW + size_t(x)];
      se += d * d;
    }
  EXPECT_LT(std::sqrt(se / (kW * kH)), 0.03);
}

namespace {

/// A square [cx - h, cx + h] x [-h, h] (object space, z = 0, at depth kDepth)
/// under M(t) = (1 - t) M0 + t M1, a 2x2 linear map: the motion model
/// (vertices move linearly between the motion's times). Each pixel's
/// coverage by point-in-square tests over 12x12 points and 48 instants.
std::vector<double> squareReference(const double M0[4], const double M1[4], double cx, double h) {
  std::vector<double> cov(size_t(kW) * kH, 0.0);
  constexpr int m = 12, nt = 48;
  for (int k = 0; k < nt; ++k) {
    const double f = (k + 0.5) / nt;
    double a[4];
    for (int i = 0; i < 4; ++i) a[i] = (1 - f) * M0[i] + f * M1[i];
    // Row vectors: (x, y) -> (x a0 + y a2, x a1 + y a3).
    const double det = a[0] * a[3] - a[1] * a[2];
    for (int py = 0; py < kH; ++py)
      for (int px = 0; px < kW; ++px) {
        int in = 0;
        for (int j = 0; j < m; ++j)
          for (int i = 0; i < m; ++i) {
            double X, Y;
            onPlane(px, py, i, j, m, kDepth, X, Y);
            const double x = (X * a[3] - Y * a[2]) / det, y = (Y * a[0] - X * a[1]) / det;
            in += std::abs(x - cx) <= h && std::abs(y) <= h;
          }
        cov[size_t(py) * kW + size_t(px)] += double(in) / (m * m * nt);
      }
  }
  return cov;
}

double alphaRmse(const Rendered& r, const std::vector<double>& ref) {
  double se = 0;
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      const double d = r.px(x, y)[3] - ref[size_t(y) * kW + size_t(x)];
      se += d * d;
    }
  return std::sqrt(se / (kW * kH));
}

std::string movingSquare(const char* m0, const char* m1) {
  return std::string("Format 96 64 1\nPixelSamples 8 8\nPixelFilter \"box\" 1 1\nShutter 0 1\n"
                     "Projection \"perspective\" \"fov\" [40]\nTranslate 0 0 5\nWorldBegin\nSurface \"constant\"\n"
                     "MotionBegin [0 1]\n") +
         m0 + "\n" + m1 + "\nMotionEnd\nPolygon \"P\" [0.3 -0.3 0  0.9 -0.3 0  0.9 0.3 0  0.3 0.3 0]\nWorldEnd\n";
}

}  // namespace

TEST(MotionBlur, RotatingAndScalingSquaresAgainstTheirMotionAveragedOverTime) {
  const double c = std::cos(M_PI / 3), s = std::sin(M_PI / 3);
  const double I[4] = {1, 0, 0, 1}, Rot[4] = {c, s, -s, c}, Sc[4] = {1.8, 0, 0, 1.8};
  const double rotErr = alphaRmse(renderRib(movingSquare("Rotate 0 0 0 1", "Rotate 60 0 0 1"), 2),
                                  squareReference(I, Rot, 0.6, 0.3));
  const double scaleErr = alphaRmse(renderRib(movingSquare("Scale 1 1 1", "Scale 1.8 1.8 1"), 2),
                                    squareReference(I, Sc, 0.6, 0.3));
  std::printf("rotating square RMSE %.4f, scaling square RMSE %.4f\n", rotErr, scaleErr);
  EXPECT_LT(rotErr, 0.03);
  EXPECT_LT(scaleErr, 0.03);
  // Against the other's reference they fail: the comparison can tell them apart.
  EXPECT_GT(alphaRmse(renderRib(movingSquare("Rotate 0 0 0 1", "Rotate 60 0 0 1"), 1),
                      squareReference(I, Sc, 0.6, 0.3)),
            0.03);
}

TEST(MotionBlur, TheAqsisMotionBlurSceneRendersWhole) {
  // Every primitive of Aqsis's motionblur/deformation scene (quadrics,
  // polygons, patches, points, linear and cubic curves, each deforming over
  // the shutter) is drawn: no request or option of it is skipped.
  namespace fs = std::filesystem;
  const std::string scene = sharedScenes() + "/rib/aqsis/motionblur/deformation.rib";
  if (!fs::exists(scene)) GTEST_SKIP() << "../shared/scenes is not beside this checkout (CI always has it)";
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  RiPolicy lenient;
  lenient.missingShadersAreErrors = false;
  double sum = 0;
  uint64_t prims = 0;
  RiBuilder ri(diag, PluginRegistry::standard(), [&](Scene& s) {
    s.options.xres /= 4, s.options.yres /= 4;
    RenderSettings rs;
    rs.threads = 2;
    FrameResult r = renderFrame(s, rs, diag);
    prims += r.stats.primitives;
    for (float v : r.image.rgba) sum += v;
  }, lenient);
  ASSERT_NO_THROW(RibParser(ri).parseFile(scene));
  for (auto& [key, n] : diag.counts()) {
    EXPECT_EQ(key.rfind("unsupported", 0), std::string::npos) << key;
    EXPECT_EQ(key.rfind("unknown", 0), std::string::npos) << key;
    EXPECT_EQ(key.rfind("deformation", 0), std::string::npos) << key;
  }
  EXPECT_GE(prims, 20u);
  EXPECT_GT(sum, 1.0);
}

namespace {

/// Whether (x, y) lies in the triangle (a, b, c), either orientation.
bool inTriangle(double x, double y, const double* a, const double* b, const double* c) {
  auto e = [&](const double* p, const double* q) { return (q[0] - p[0]) * (y - p[1]) - (q[1] - p[1]) * (x - p[0]); };
  const double e0 = e(a, b), e1 = e(b, c), e2 = e(c, a);
  return (e0 >= 0 && e1 >= 0 && e2 >= 0) || (e0 <= 0 && e1 <= 0 && e2 <= 0);
}

}  // namespace

TEST(MotionBlur, ADeformingSquareSweepsWhereItsCornersMove) {
  // A square of two triangles sliding right by 0.25 while the corner they
  // share, (-0.7, -0.7), moves on to (0.25, 0). The later shape's sides
  // were evaluated by their canonical parameter from the first shape, but
  // a side whose corners' order the motion reverses runs the other way
  // there: its points went to the mirrored points (before the fix, the
  // corner moving alone: a pixel covered 0.2 of the shutter was covered
  // 0.39, RMSE 0.035). Reference: the time each pixel is covered, by
  // point-in-triangle tests at 64 times at 8x8 points a pixel
  // (orthographic: raster to plane is linear); with motionfactor
  // coarsening off and at its default (the slide coarsens it 8 times).
  constexpr int W = 64;
  for (const bool coarse : {false, true}) {
    const std::string rib = "Format 64 64 1\nPixelSamples 8 8\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n"
                            "ScreenWindow -1 1 -1 1\nShutter 0 1\nWorldBegin\nTranslate 0 0 5\nSurface \"constant\"\n" +
                            std::string(coarse ? "" : "GeometricApproximation \"motionfactor\" 0\n") +
                            "MotionBegin [0 1]\n"
                            "PointsPolygons [3 3] [0 1 2 0 2 3] \"P\" [-0.7 -0.7 0  -0.7 0.7 0  0.7 0.7 0  0.7 -0.7 0]\n"
                            "PointsPolygons [3 3] [0 1 2 0 2 3] \"P\" [0.25 0 0  -0.45 0.7 0  0.95 0.7 0  0.95 -0.7 0]\n"
                            "MotionEnd\nWorldEnd\n";
    Rendered r = renderRib(rib, 2);
    double se = 0, sum = 0, refSum = 0;
    for (int py = 0; py < W; ++py)
      for (int px = 0; px < W; ++px) {
        int in = 0, all = 0;
        for (int j = 0; j < 8; ++j)
          for (int i = 0; i < 8; ++i) {
            const double x = (px + (i + 0.5) / 8) / W * 2 - 1, y = 1 - (py + (j + 0.5) / 8) / W * 2;
            for (int k = 0; k < 64; ++k, ++all) {
              const double t = (k + 0.5) / 64, sx = 0.25 * t;
              const double v0[2] = {-0.7 + 0.95 * t, -0.7 + 0.7 * t}, v1[2] = {-0.7 + sx, 0.7},
                           v2[2] = {0.7 + sx, 0.7}, v3[2] = {0.7 + sx, -0.7};
              in += inTriangle(x, y, v0, v1, v2) || inTriangle(x, y, v0, v2, v3);
            }
          }
        const double want = double(in) / all, got = r.px(px, py)[3];
        se += (got - want) * (got - want), sum += got, refSum += want;
      }
    const double rmse = std::sqrt(se / (W * W));
    std::printf("deforming square, motionfactor %s: RMSE %.4f against the swept reference, coverage %.1f vs %.1f, "
                "%llu micropolygons\n",
                coarse ? "1" : "0", rmse, sum, refSum, (unsigned long long)r.result.stats.micropolygons);
    EXPECT_LT(rmse, 0.02) << coarse;
    EXPECT_NEAR(sum, refSum, 0.01 * refSum) << coarse;
  }
}

TEST(MotionBlur, ACameraDollyingOverAGroundPlaneKeepsItsBottomRows) {
  // The camera moves 3 units forward, or backward, over a ground plane
  // (y = -1, from 10 units behind it to 100 ahead): every ray below the
  // horizon meets the plane at every time, so the rows more than a tenth
  // of the screen below it are covered for the whole shutter. Forward,
  // micropolygons near the bottom pass behind the eye during the shutter:
  // they were dropped for all of it (a sixteenth of the samples in some
  // pixels, min alpha 0.9375) and their pieces split at the eye-split
  // limit. Backward, what comes into view was behind the eye where the
  // plane is diced (the first time): it was split to the limit and dropped
  // (min 0.9375 too). Now each edge behind the eye then is measured, or
  // cut, where it is at a later time, and each sample sees a micropolygon
  // where all its vertices are in front at its time.
  for (const char* move : {"-3", "3"}) {
    const std::string rib = std::string("Format 96 64 1\nPixelSamples 4 4\nPixelFilter \"box\" 1 1\nShutter 0 1\n"
                                        "Projection \"perspective\" \"fov\" [60]\nClipping 0.1 1000\n"
                                        "MotionBegin [0 1]\nTranslate 0 0 0\nTranslate 0 0 ") +
                            move +
                            "\nMotionEnd\nWorldBegin\nSurface \"constant\"\n"
                            "Polygon \"P\" [-50 -1 -10  50 -1 -10  50 -1 100  -50 -1 100]\nWorldEnd\n";
    Rendered r = renderRib(rib, 2);
    double minBelow = 1;
    for (int y = 0; y < r.height(); ++y) {
      const double ndc = 1 - (y + 0.5) / r.height() * 2;  // +1 at the top
      for (int x = 0; x < r.width(); ++x) {
        if (ndc < -0.1) minBelow = std::min(minBelow, double(r.px(x, y)[3]));
        if (ndc > 0.05) {
          EXPECT_EQ(r.px(x, y)[3], 0.f) << x << " " << y << " " << move;
        }
      }
    }
    EXPECT_EQ(minBelow, 1.0) << move;
    EXPECT_EQ(r.result.stats.culled_eye_split_limit, 0u) << move;
  }
}

namespace {
/// An image's alpha summed (sum) and weighted by each pixel's x in [-1, 1] (sx).
void coverageAndMeanX(const Rendered& r, double& sum, double& sx) {
  sum = 0, sx = 0;
  for (int y = 0; y < r.height(); ++y)
    for (int x = 0; x < r.width(); ++x) {
      const double al = r.px(x, y)[3], X = (x + 0.5) / r.width() * 2 - 1;
      sum += al, sx += al * X;
    }
}
}  // namespace

TEST(MotionBlur, TheShutterOffsetMovesTheShutterAlongTheMotionsTimes) {
  // Option "shutter" "offset" [t] (PRMan's) adds t to both shutter times
  // where they meet the motion blocks' times. A thin bar moving from
  // x = -0.6 to 0.6 over MotionBegin [1 2]: its blurred image's mean x is
  // -0.6 + 1.2 (the shutter's middle - 1), clamped to the motion's ends.
  struct Case {
    double open, close, offset, meanX;
  };
  for (const Case& c : {Case{0, 1, 1, 0.0}, Case{0, 0.5, 1, -0.3}, Case{1, 1.5, 0, -0.3}, Case{0, 1, 0, -0.6},
                        Case{0.5, 1, 1, 0.3}}) {
    char rib[1024];
    std::snprintf(rib, sizeof rib,
                  "Format 64 64 1\nPixelSamples 8 8\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n"
                  "ScreenWindow -1 1 -1 1\nShutter %g %g\nOption \"shutter\" \"float offset\" [%g]\nWorldBegin\n"
                  "Translate 0 0 5\nMotionBegin [1 2]\nTranslate -0.6 0 0\nTranslate 0.6 0 0\nMotionEnd\n"
                  "Polygon \"P\" [-0.03 0.5 0  0.03 0.5 0  0.03 -0.5 0  -0.03 -0.5 0]\nWorldEnd\n",
                  c.open, c.close, c.offset);
    Rendered r = renderRib(rib, 2);
    double sum = 0, sx = 0;
    coverageAndMeanX(r, sum, sx);
    EXPECT_NEAR(sx / sum, c.meanX, 0.01) << "shutter " << c.open << " " << c.close << " offset " << c.offset;
    EXPECT_NEAR(sum, 0.06 * 1.0 * 32 * 32, 0.02 * 0.06 * 32 * 32);
  }
}

TEST(MotionBlur, TheShutterOpeningWeighsTimes) {
  // Option "shutter" "opening" [a b] (PRMan's): the shutter opens over
  // [0, a], is fully open to b and closes by 1, each time weighing as the
  // shutter is open. A thin bar moving from x = -0.6 to 0.6: its blurred
  // image's mean x is -0.6 + 1.2 E[t], E[t] under that weight, here by a
  // quadrature of the weight itself.
  for (const auto& [a, b] : {std::pair<double, double>{0, 1}, {0, 0}, {1, 1}, {0.2, 0.6}}) {
    char rib[1024];
    std::snprintf(rib, sizeof rib,
                  "Format 64 64 1\nPixelSamples 8 8\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n"
                  "ScreenWindow -1 1 -1 1\nShutter 0 1\nOption \"shutter\" \"opening\" [%g %g]\nWorldBegin\n"
                  "Translate 0 0 5\nMotionBegin [0 1]\nTranslate -0.6 0 0\nTranslate 0.6 0 0\nMotionEnd\n"
                  "Polygon \"P\" [-0.03 0.5 0  0.03 0.5 0  0.03 -0.5 0  -0.03 -0.5 0]\nWorldEnd\n",
                  a, b);
    Rendered r = renderRib(rib, 2);
    double sum = 0, sx = 0;
    coverageAndMeanX(r, sum, sx);
    double wsum = 0, wt = 0;
    for (int k = 0; k < 100000; ++k) {
      const double t = (k + 0.5) / 100000;
      const double w = t < a ? t / a : t <= b ? 1.0 : (1 - t) / (1 - b);
      wsum += w, wt += w * t;
    }
    const double want = -0.6 + 1.2 * wt / wsum;
    EXPECT_NEAR(sx / sum, want, 0.01) << "opening [" << a << " " << b << "]";
    EXPECT_NEAR(sum, 0.06 * 1.0 * 32 * 32, 0.02 * 0.06 * 32 * 32);  // the bar's area in pixels: no time is lost
  }
}
