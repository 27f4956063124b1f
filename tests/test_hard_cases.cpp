// Hard cases where production scenes go: ground planes through the eye
// plane, geometry far from the origin. The expected images come from an
// exact ray cast written here from the RIB numbers (its own camera: no code
// shared with the renderer's camera, dicer or hider).

#include "core/once.h"
#include "test_util.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <thread>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

using namespace spangle;
using namespace spangle::test;

namespace {

/// Coverage of each pixel by the rectangle |x| <= halfX, z <= zFar of the
/// plane y = h < 0 (camera space), for a perspective camera at the origin
/// looking along +z with the given fov (RenderMan: the fov spans the shorter
/// image side, here the height). Exact in y: along a column of rays through
/// screen x = sx, the ray (sx, sy, 1) meets the plane at z = h / sy, inside
/// the rectangle iff sy <= min(h / zFar, |sx| h / halfX); the pixel's covered
/// fraction is then a length. `sub` columns of rays a pixel.
std::vector<double> groundCoverage(int w, int hgt, double fovDeg, double h, double halfX, double zFar, int sub) {
  std::vector<double> cov(size_t(w) * size_t(hgt), 0.0);
  const double t = std::tan(fovDeg * 3.14159265358979323846 / 360.0);
  const double aspect = double(w) / double(hgt);
  for (int x = 0; x < w; ++x)
    for (int i = 0; i < sub; ++i) {
      const double sx = (-aspect + 2 * aspect * (x + (i + 0.5) / sub) / w) * t;
      const double limit = std::min(h / zFar, std::abs(sx) * h / halfX);  // sy at or below this is covered
      for (int y = 0; y < hgt; ++y) {
        const double top = (1 - 2.0 * y / hgt) * t, bottom = (1 - 2.0 * (y + 1) / hgt) * t;
        const double f = std::clamp((limit - bottom) / (top - bottom), 0.0, 1.0);
        cov[size_t(y) * size_t(w) + size_t(x)] += f / sub;
      }
    }
  return cov;
}

std::string groundRib(int w, int h, double fov, double size, double height) {
  char buf[1024];
  const double s = size / 2;
  std::snprintf(buf, sizeof buf,
                "Format %d %d 1\nPixelSamples 8 8\nPixelFilter \"box\" 1 1\nProjection \"perspective\" \"fov\" %.17g\n"
                "WorldBegin\nSurface \"constant\"\n"
                "Polygon \"P\" [%.17g %.17g %.17g  %.17g %.17g %.17g  %.17g %.17g %.17g  %.17g %.17g %.17g]\nWorldEnd\n",
                w, h, fov, -s, height, -s, s, height, -s, s, height, s, -s, height, s);
  return buf;
}

struct CoverageError {
  double total = 0;     // relative error of the summed alpha
  double worstRow = 0;  // worst row: |rendered - expected| in pixels
  int worstRowAt = -1;
  double worstRowExpected = 0;
  int rowsCovered = 0, rowsExpected = 0;
};

CoverageError compareCoverage(const Rendered& r, const std::vector<double>& expect) {
  CoverageError e;
  double sum = 0, sumE = 0;
  for (int y = 0; y < r.height(); ++y) {
    double row = 0, rowE = 0;
    for (int x = 0; x < r.width(); ++x) {
      row += r.px(x, y)[3];
      rowE += expect[size_t(y) * size_t(r.width()) + size_t(x)];
    }
    sum += row, sumE += rowE;
    if (std::abs(row - rowE) > e.worstRow) e.worstRow = std::abs(row - rowE), e.worstRowAt = y, e.worstRowExpected = rowE;
    e.rowsCovered += row > 0.5;
    e.rowsExpected += rowE > 0.5;
  }
  e.total = sumE > 0 ? std::abs(sum - sumE) / sumE : sum;
  return e;
}

}  // namespace

TEST(EyePlane, GroundPlanesOfEverySizeMatchARayCast) {
  // The case: 160 x 120, fov 60, a square 1.7 below the eye centred
  // under the camera, from 10 to 10^6 units, and other fields of view.
  // Metric: summed alpha within 1% of the ray cast, every row within 1% of
  // its width (plus one pixel for the sampling of the far edge).
  const int w = 160, h = 120;
  for (double fov : {60.0, 20.0, 120.0, 170.0})
    for (double size : {10.0, 200.0, 2000.0, 1e6}) {
      Diagnostics diag;
      diag.setLevel(Diagnostics::Level::Quiet);
      Rendered r = renderRib(groundRib(w, h, fov, size, -1.7), 2, &diag);
      auto expect = groundCoverage(w, h, fov, -1.7, size / 2, size / 2, 64);
      CoverageError e = compareCoverage(r, expect);
      std::printf("ground fov %g size %g: total error %.4f%%, worst row %.2f px (row %d, %.1f px covered), rows %d of %d\n",
                  fov, size, e.total * 100, e.worstRow, e.worstRowAt, e.worstRowExpected, e.rowsCovered, e.rowsExpected);
      EXPECT_LT(e.total, 0.01) << "fov " << fov << " size " << size;
      EXPECT_LT(e.worstRow, 0.01 * w + 1) << "fov " << fov << " size " << size;
      EXPECT_EQ(e.rowsCovered, e.rowsExpected) << "fov " << fov << " size " << size;
      EXPECT_EQ(r.result.stats.culled_eye_split_limit, 0u) << "fov " << fov << " size " << size;
    }
}

TEST(EyePlane, TheCoverageMetricFailsAWrongImage) {
  // The same metric on a plane 5% lower than the reference assumes: its far
  // edge moves by two rows.
  Rendered r = renderRib(groundRib(160, 120, 60, 10, -1.7 * 1.05));
  CoverageError e = compareCoverage(r, groundCoverage(160, 120, 60, -1.7, 5, 5, 64));
  EXPECT_TRUE(e.total > 0.01 || e.worstRow > 0.01 * 160 + 1) << e.total << " " << e.worstRow;
  // And the old failure, the ground's straddling piece dropped (as when eye
  // splits ran out): the metric fails it too.
  std::string rib = groundRib(160, 120, 60, 200, -1.7);
  rib.insert(rib.find("WorldBegin"), "Option \"limits\" \"eyesplits\" [0]\n");
  Diagnostics quiet;
  quiet.setLevel(Diagnostics::Level::Quiet);
  Rendered dropped = renderRib(rib, 2, &quiet);
  CoverageError d = compareCoverage(dropped, groundCoverage(160, 120, 60, -1.7, 100, 100, 64));
  EXPECT_GT(d.total, 0.01);
  EXPECT_LT(d.rowsCovered, d.rowsExpected);
}

TEST(EyePlane, TheEyeSplitLimitWarnsWithACount) {
  // With no eye splits allowed, the plane's straddling piece is dropped: the
  // stats count it and the warning says how many.
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  std::string rib = groundRib(80, 60, 60, 200, -1.7);
  rib.insert(rib.find("WorldBegin"), "Option \"limits\" \"eyesplits\" [0]\n");
  Rendered r = renderRib(rib, 2, &diag);
  EXPECT_GT(r.result.stats.culled_eye_split_limit, 0u);
  bool warned = false;
  for (auto& m : diag.messages())
    warned |= m.find("eye-split limit") != std::string::npos &&
              m.find(std::to_string(r.result.stats.culled_eye_split_limit)) != std::string::npos;
  EXPECT_TRUE(warned);
}

TEST(Precision, AQuadAMillionUnitsFromTheOriginKeepsItsArea) {
  // A 0.52 x 0.52 quad at (10^6, 0, 10^6 + 1) in the world, the camera moved
  // there: in float object space its corners would snap to 1/16 units.
  // Expected: the analytic projected area (fov 60 at distance 1).
  const int res = 200;
  std::string rib =
      "Format 200 200 1\nPixelSamples 8 8\nPixelFilter \"box\" 1 1\nProjection \"perspective\" \"fov\" 60\n"
      "Translate -1000000 0 -1000000\nWorldBegin\nSurface \"constant\"\n"
      "Polygon \"P\" [999999.74 -0.26 1000001  1000000.26 -0.26 1000001  1000000.26 0.26 1000001  999999.74 0.26 "
      "1000001]\nWorldEnd\n";
  Rendered r = renderRib(rib);
  double sum = 0;
  for (int y = 0; y < res; ++y)
    for (int x = 0; x < res; ++x) sum += r.px(x, y)[3];
  const double side = 0.52 / (2 * std::tan(3.14159265358979323846 / 6)) * res;
  EXPECT_NEAR(sum, side * side, side * side * 0.005);
}

TEST(Precision, ShaderPointsFarFromTheOriginAreExactInCameraSpace) {
  // A point light 10^6 units from the origin, 2 units above a matte quad the
  // camera looks at from 10^6 away too: lit as if everything were at the
  // origin (N.L = 1 under the light; intensity / distance^2 = 1/4).
  std::string rib =
      "Format 32 32 1\nPixelSamples 2 2\nPixelFilter \"box\" 1 1\nProjection \"perspective\" \"fov\" 30\n"
      "Translate -1000000 -1000000 -1000000\nWorldBegin\n"
      "LightSource \"pointlight\" 1 \"intensity\" 1 \"from\" [1000000 1000000 1000001]\n"
      "Surface \"matte\" \"Ka\" 0 \"Kd\" 1\n"
      "Polygon \"P\" [999999 999999 1000003  1000001 999999 1000003  1000001 1000001 1000003  999999 1000001 1000003]\n"
      "WorldEnd\n";
  Rendered r = renderRib(rib);
  EXPECT_NEAR(r.px(16, 16)[0], 0.25f, 0.25f * 0.005f);
}

TEST(Depth, InterpolatedAsOneOverZAcrossLargeMicropolygons) {
  // Two planes crossing at a shallow angle, each diced into one
  // micropolygon (ShadingRate 10^6) spanning depths 2 to 14 and 11 to 7:
  // where each sample sees red or green must follow the true surfaces (a ray
  // cast), which depth interpolated linearly in screen space moves by five
  // pixels.
  const int w = 96, h = 16;
  std::string rib =
      "Format 96 16 1\nPixelSamples 4 4\nPixelFilter \"box\" 1 1\nProjection \"perspective\" \"fov\" 60\n"
      "ShadingRate 1000000\nWorldBegin\nSurface \"constant\"\n"
      // A: from (-4, y, 2) to (4, y, 14); B: from (-4, y, 11) to (4, y, 7).
      "Color [1 0 0]\nPolygon \"P\" [-4 -2 2  4 -2 14  4 2 14  -4 2 2]\n"
      "Color [0 1 0]\nPolygon \"P\" [-4 -2 11  4 -2 7  4 2 7  -4 2 11]\nWorldEnd\n";
  Rendered r = renderRib(rib);
  // Ray cast: A is z = 8 + 1.5 x, B is z = 9 - 0.5 x; along the ray x = sx z,
  // z_A = 8 / (1 - 1.5 sx), z_B = 9 / (1 + 0.5 sx).
  const double t = std::tan(3.14159265358979323846 / 6), aspect = double(w) / h;
  int wrong = 0;
  for (int x = 0; x < w; ++x) {
    int red = 0;
    for (int i = 0; i < 16; ++i) {
      double sx = (-aspect + 2 * aspect * (x + (i + 0.5) / 16) / w) * t;
      double zA = 8 / (1 - 1.5 * sx), zB = 9 / (1 + 0.5 * sx);
      bool aOk = zA > 0 && std::abs(sx * zA) <= 4, bOk = zB > 0 && std::abs(sx * zB) <= 4;
      red += aOk && (!bOk || zA < zB);
    }
    const double expectRed = red / 16.0;  // (green columns: 0)
    const float* p = r.px(x, h / 2);
    if (std::abs(p[0] - expectRed) > 0.2) ++wrong;
  }
  EXPECT_LE(wrong, 1) << "columns where the nearer plane is wrong";
}

// A coarse ShadingRate makes large micropolygons, but the silhouette must
// still meet the flatness (1/128 pixel): a sphere's coverage against its
// exact projected disk, in orientations where its silhouette runs along a
// parametric line (pole towards the eye: a meridian folds back between two
// samples, which lost 4% at ShadingRate 1000) and across them.
TEST(Silhouette, CoarseShadingRatesKeepTheSphereOutline) {
  const double pi = 3.14159265358979323846, d = 5, fov = 40;
  // The projected disk's radius in screen units (1 = half the image):
  // tan(asin(r / d)) over tan(fov / 2).
  const double rho = std::tan(std::asin(1 / d)) / std::tan(fov * pi / 360);
  const double exact = pi * rho * rho / 4;
  for (const char* orient : {"", "Rotate 90 1 0 0\n", "Rotate 37 1 1 0\n"})
    for (const char* rate : {"1", "256", "1000", "100000"}) {
      const std::string rib = std::string("Format 128 128 1\nPixelSamples 4 4\nPixelFilter \"box\" 1 1\n") +
                              "Projection \"perspective\" \"fov\" 40\nTranslate 0 0 5\nWorldBegin\nShadingRate " + rate +
                              "\nSurface \"constant\"\n" + orient + "Sphere 1 -1 1 360\nWorldEnd\n";
      const Rendered r = renderRib(rib);
      ASSERT_EQ(r.width(), 128);
      double cov = 0;
      for (int y = 0; y < 128; ++y)
        for (int x = 0; x < 128; ++x) cov += r.px(x, y)[3];
      cov /= 128.0 * 128.0;
      EXPECT_NEAR(cov / exact, 1.0, 0.0015) << "ShadingRate " << rate << " " << orient;
    }
}

// PixelSamples beyond the hider's 32 a side is clamped, and said once for
// the request with what it became (it was said once for each axis).
TEST(Requests, PixelSamplesClampedIsSaidOnceWithWhatItBecame) {
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  const Rendered r = renderRib("Format 4 4 1\nPixelSamples 40 0\nWorldBegin\nSphere 1 -1 1 360\nWorldEnd\n", 1, &diag);
  EXPECT_EQ(r.options.pixelSamplesX, 32);
  EXPECT_EQ(r.options.pixelSamplesY, 1);
  int said = 0;
  for (auto& m : diag.messages())
    if (m.find("PixelSamples") != std::string::npos) {
      ++said;
      EXPECT_NE(m.find("clamped to 32 1"), std::string::npos) << m;
    }
  EXPECT_EQ(said, 1);
}

// peak_bucket_bytes is what a bucket holds: at least, for each of its
// samples, the fixed-point position (8 bytes), the nearest depth and
// occlusion (8), colour and alpha (16), and the composited colour and alpha
// in both of the hider's forms (32): 64 bytes (it used to count 48).
TEST(Requests, PeakBucketBytesCountsThePerSampleArrays) {
  const Rendered r = renderRib(
      "Format 64 64 1\nPixelSamples 4 4\nOption \"limits\" \"bucketsize\" [16 16]\nProjection \"perspective\" \"fov\" 40\n"
      "Translate 0 0 5\nWorldBegin\nSurface \"constant\"\nSphere 1 -1 1 360\nWorldEnd\n",
      1);
  const uint64_t samples = 16 * 16 * 16;
  EXPECT_GE(r.result.stats.peak_bucket_bytes, samples * 64);
  EXPECT_LT(r.result.stats.peak_bucket_bytes, samples * 1024);  // and not everything else
}

// A displacement bound's coordinate system is used (the bound in world
// units under a scaled object), so it is not said to be ignored.
TEST(Requests, DisplacementBoundCoordinateSystemIsUsedNotWarned) {
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  renderRib("Format 8 8 1\nProjection \"perspective\"\nTranslate 0 0 5\nWorldBegin\nScale 2 2 2\n"
            "Attribute \"displacementbound\" \"sphere\" [0.5] \"coordinatesystem\" [\"world\"]\nSphere 1 -1 1 360\n"
            "WorldEnd\n",
            1, &diag);
  for (auto& m : diag.messages()) EXPECT_EQ(m.find("coordinatesystem"), std::string::npos) << m;
  EXPECT_TRUE(diag.messages().empty());
}

// ---- shading normals at creases: a surface whose limit normal jumps at an
// edge (a subdivision cube creased at 10, a C0 bicubic join, a NuPatch knot
// of multiplicity order - 1, pieces a knot of full multiplicity
// disconnects) is shaded on each side with that side's own normal. The
// reference is the same shape as flat polygons (every piece is flat), lit
// the same way: the pictures agree but for rounding at the silhouettes.
namespace {

std::string litScene(const std::string& geometry) {
  return "Format 96 96 1\nPixelSamples 4 4\nPixelFilter \"box\" 1 1\nProjection \"perspective\" \"fov\" 40\n"
         "Translate 0 0 6\nRotate -30 1 0 0\nRotate 35 0 1 0\nWorldBegin\n"
         "LightSource \"distantlight\" 1 \"from\" [2 3 -1] \"to\" [0 0 0] \"intensity\" 1\n"
         "Surface \"matte\"\n" +
         geometry + "WorldEnd\n";
}

/// Pixels where any channel of a and b differs by more than 0.05.
int pixelsOff(const Rendered& a, const Rendered& b) {
  int off = 0;
  for (int y = 0; y < a.height(); ++y)
    for (int x = 0; x < a.width(); ++x) {
      bool bad = false;
      for (int c = 0; c < 4; ++c) bad |= std::abs(a.px(x, y)[c] - b.px(x, y)[c]) > 0.05f;
      off += bad;
    }
  return off;
}

const char* kCubeP = "\"P\" [-1 -1 -1  1 -1 -1  1 1 -1  -1 1 -1  -1 -1 1  1 -1 1  1 1 1  -1 1 1]\n";
const char* kCubeFaces = "[0 3 2 1  4 5 6 7  0 1 5 4  1 2 6 5  2 3 7 6  3 0 4 7]";

/// Two flat panels meeting at x = 0 with a fold (z = |x| k): as pieces
/// of one surface sampled at x0..x6 (the fold at x3), or as two polygons.
double foldZ(double x) { return std::abs(x) * 0.8; }

}  // namespace

TEST(Creases, ASubdivisionCubeCreasedSharpShadesLikeItsPolygons) {
  std::string tags, nargs, ints, floats;
  const int edges[12][2] = {{0, 1}, {1, 2}, {2, 3}, {3, 0}, {4, 5}, {5, 6}, {6, 7}, {7, 4}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
  for (auto& e : edges) {
    tags += "\"crease\" ", nargs += "2 1 ", floats += "10 ";
    ints += std::to_string(e[0]) + " " + std::to_string(e[1]) + " ";
  }
  const Rendered poly = renderRib(litScene(std::string("PointsPolygons [4 4 4 4 4 4] ") + kCubeFaces + " " + kCubeP));
  const Rendered sub = renderRib(litScene(std::string("SubdivisionMesh \"catmull-clark\" [4 4 4 4 4 4] ") + kCubeFaces +
                                          " [" + tags + "] [" + nargs + "] [" + ints + "] [" + floats + "] " + kCubeP));
  double lit = 0;
  for (int y = 0; y < 96; ++y)
    for (int x = 0; x < 96; ++x) lit += poly.px(x, y)[0];
  EXPECT_GT(lit, 300.0);  // the scene shows lit faces
  EXPECT_LE(pixelsOff(poly, sub), 4);
}

TEST(Creases, AC0BicubicJoinAndNuPatchKnotsShadeLikeTheirPolygons) {
  // Seven columns x0..x6 over [-1.2, 1.2] (fold at x3 = 0), two rows in y.
  auto columnX = [](int i) { return -1.2 + 0.4 * i; };
  std::string P7x4, P8x4;  // 7 x 4 (bezier, step 3) and 8 x 4 (two disconnected pieces)
  for (int j = 0; j < 4; ++j) {
    const double y = -1 + 2.0 * j / 3;
    for (int i = 0; i < 7; ++i) {
      const double x = columnX(i);
      P7x4 += std::to_string(x) + " " + std::to_string(y) + " " + std::to_string(foldZ(x)) + "  ";
    }
    // Pieces: [-1.2, -0.1] and [0.1, 1.2], each a flat panel of the fold.
    for (int i = 0; i < 8; ++i) {
      const double x = i < 4 ? -1.2 + 1.1 * i / 3 : 0.1 + 1.1 * (i - 4) / 3;
      P8x4 += std::to_string(x) + " " + std::to_string(y) + " " + std::to_string(foldZ(x)) + "  ";
    }
  }
  auto polygons = [](double a0, double a1, double b0, double b1) {
    auto corner = [](double x, double y) {
      return std::to_string(x) + " " + std::to_string(y) + " " + std::to_string(foldZ(x)) + " ";
    };
    return "Polygon \"P\" [" + corner(a0, -1) + corner(a1, -1) + corner(a1, 1) + corner(a0, 1) + "]\nPolygon \"P\" [" +
           corner(b0, -1) + corner(b1, -1) + corner(b1, 1) + corner(b0, 1) + "]\n";
  };
  const Rendered joinedRef = renderRib(litScene(polygons(-1.2, 0, 0, 1.2)));
  const Rendered gapRef = renderRib(litScene(polygons(-1.2, -0.1, 0.1, 1.2)));
  const Rendered patch =
      renderRib(litScene("Basis \"bezier\" 3 \"bezier\" 3\nPatchMesh \"bicubic\" 7 \"nonperiodic\" 4 \"nonperiodic\" \"P\" [" +
                         P7x4 + "]\n"));
  // Order 4: an interior knot of multiplicity 3 is a C0 join; of 4, a gap.
  const Rendered nuC0 = renderRib(litScene("NuPatch 7 4 [0 0 0 0 1 1 1 2 2 2 2] 0 2 4 4 [0 0 0 0 1 1 1 1] 0 1 \"P\" [" +
                                           P7x4 + "]\n"));
  const Rendered nuGap = renderRib(litScene("NuPatch 8 4 [0 0 0 0 1 1 1 1 2 2 2 2] 0 2 4 4 [0 0 0 0 1 1 1 1] 0 1 \"P\" [" +
                                            P8x4 + "]\n"));
  double lit = 0;
  for (int y = 0; y < 96; ++y)
    for (int x = 0; x < 96; ++x) lit += joinedRef.px(x, y)[0];
  EXPECT_GT(lit, 300.0);
  EXPECT_LE(pixelsOff(joinedRef, patch), 4) << "bicubic mesh, C0 join";
  EXPECT_LE(pixelsOff(joinedRef, nuC0), 4) << "NuPatch, knot of multiplicity 3";
  EXPECT_LE(pixelsOff(gapRef, nuGap), 4) << "NuPatch, knot of multiplicity 4";
}

// The frame's once (a node split, a grid shaded) is done by one thread
// while any other that needs it waits for it, and then sees what it made.
TEST(OnceFlag, WorkIsDoneOnceAndWaitersSeeItsResult) {
  constexpr int kFlags = 400;
  std::vector<OnceFlag> flags(kFlags);
  std::vector<std::atomic<int>> runs(kFlags);
  std::vector<int> made(kFlags, -1);
  std::atomic<int> unseen{0};
  auto worker = [&](int t) {
    for (int i = 0; i < kFlags; ++i) {
      const int k = (i * 7 + t * 13) % kFlags;  // the threads meet on flags in different orders
      flags[k].call([&] {
        runs[k]++;
        if (k % 20 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(2));  // others arrive meanwhile
        made[k] = k;
      });
      if (made[k] != k || !flags[k].done()) unseen++;
    }
  };
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) threads.emplace_back(worker, t);
  for (auto& th : threads) th.join();
  for (int k = 0; k < kFlags; ++k) ASSERT_EQ(runs[k].load(), 1) << k;
  EXPECT_EQ(unseen.load(), 0);
}
