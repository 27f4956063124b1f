// Image tests against analytic references: coverage of a sphere against its
// projected area, a matte sphere against Kd * N.L, and determinism across
// thread counts. Each check is also run on a deliberately wrong image to show
// that it fails.

#include "test_util.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <tbb/global_control.h>

using namespace spangle;
using namespace spangle::test;

namespace {

constexpr double kFov = 30.0;

std::string sphereScene(double radius, const std::string& extra, int res, const std::string& body) {
  char buf[2048];
  std::snprintf(buf, sizeof buf,
                "Format %d %d 1\nPixelSamples 8 8\nPixelFilter \"box\" 1 1\nShadingRate 0.5\n"
                "Projection \"perspective\" \"fov\" %g\n%s\nWorldBegin\n%s\nTranslate 0 0 5\n"
                "Sphere %g %g %g 360\nWorldEnd\n",
                res, res, kFov, extra.c_str(), body.c_str(), radius, -radius, radius);
  return buf;
}

double alphaSum(const Rendered& r) {
  double s = 0;
  for (int y = 0; y < r.height(); ++y)
    for (int x = 0; x < r.width(); ++x) s += r.px(x, y)[3];
  return s;
}

/// Area in pixels of a sphere of radius r at distance d on the optical axis:
/// a disc of screen radius tan(asin(r/d)).
double analyticArea(double r, double d, int res) {
  double screenR = std::tan(std::asin(r / d));
  double pixR = screenR * (res * 0.5) / std::tan(radians(kFov) * 0.5);
  return kPi * pixR * pixR;
}

double relativeAreaError(const Rendered& r) {
  double expect = analyticArea(1.0, 5.0, r.width());
  return std::abs(alphaSum(r) - expect) / expect;
}

}  // namespace

TEST(ImageCoverage, ConstantSphereAlphaMatchesProjectedArea) {
  // Metric: |sum(alpha) - analytic area| / analytic area. Tolerance 0.5%.
  Rendered r = renderRib(sphereScene(1.0, "", 128, "Surface \"constant\""));
  double err = relativeAreaError(r);
  std::printf("coverage: relative area error %.5f%%\n", err * 100);
  EXPECT_LT(err, 0.005) << "alpha sum " << alphaSum(r) << " vs " << analyticArea(1, 5, 128);
  // The same check on a wrong image (radius 1% too large) must fail.
  Rendered wrong = renderRib(sphereScene(1.01, "", 128, "Surface \"constant\""));
  std::printf("coverage: wrong image error %.3f%%\n", relativeAreaError(wrong) * 100);
  EXPECT_GT(relativeAreaError(wrong), 0.005);
}

TEST(ImageCoverage, OrthographicDiskAreaAndSidesOne) {
  // Orthographic: a sphere of radius 0.5 in a [-1,1] screen window covers
  // pi * (0.5 * res/2)^2 pixels; Sides 1 keeps the front half, so the same area.
  for (int sides : {1, 2}) {
    std::string rib = "Format 100 100 1\nPixelSamples 8 8\nPixelFilter \"box\" 1 1\n"
                      "Projection \"orthographic\"\nWorldBegin\nSides " +
                      std::to_string(sides) +
                      "\nSurface \"constant\"\nTranslate 0 0 5\nSphere 0.5 -0.5 0.5 360\nWorldEnd\n";
    Rendered r = renderRib(rib);
    double expect = kPi * 25.0 * 25.0;
    EXPECT_NEAR(alphaSum(r), expect, expect * 0.005) << "Sides " << sides;
    // Depth at the centre is the near side of the sphere (4.5), never the far one.
    EXPECT_NEAR(r.result.image.z[size_t(50 * 100 + 50)], 4.5f, 0.01f) << "Sides " << sides;
  }
}

namespace {

/// Expected matte value at raster (x, y): Kd * max(0, N.L) for a unit sphere
/// at (0,0,5), a distant light along `dir`; -1 where the ray misses.
double matteAt(double x, double y, int res, const V3d& lightDir, double Kd) {
  double t = std::tan(radians(kFov) * 0.5);
  double sx = (x / res * 2 - 1) * t, sy = (1 - y / res * 2) * t;
  V3d d = V3d(sx, sy, 1).normalized(), c(0, 0, 5);
  double b = d.dot(c), disc = b * b - (c.length2() - 1);
  if (disc < 0) return -1;
  V3d P = d * (b - std::sqrt(disc)), N = (P - c).normalized();
  V3d L = -lightDir.normalized();
  return Kd * std::max(0.0, N.dot(L));
}

/// Largest relative error at interior pixels (every one of 8x8 analytic
/// sub-samples hits the sphere and N.L > 0.1 throughout), against the mean of
/// those sub-samples (the box-filtered value).
double matteError(const Rendered& r, const V3d& lightDir, double Kd, int* count) {
  int res = r.width(), n = 0;
  double worst = 0;
  for (int y = 0; y < res; ++y)
    for (int x = 0; x < res; ++x) {
      double sum = 0, lo = 1e9;
      for (int j = 0; j < 8; ++j)
        for (int i = 0; i < 8; ++i) {
          double v = matteAt(x + (i + 0.5) / 8, y + (j + 0.5) / 8, res, lightDir, Kd);
          lo = std::min(lo, v);
          sum += v;
        }
      if (lo < 0.1 * Kd) continue;
      double expect = sum / 64;
      double e = std::abs(r.px(x, y)[0] - expect) / expect;
      if (e > worst && getenv("SPANGLE_TEST_VERBOSE")) std::printf("  worse at %d %d: %g (expect %g)\n", x, y, e, expect);
      worst = std::max(worst, e);
      ++n;
    }
  *count = n;
  return worst;
}

std::string matteScene(double Kd, const V3d& to) {
  char light[512];
  std::snprintf(light, sizeof light,
                "LightSource \"distantlight\" 1 \"intensity\" 1 \"from\" [0 0 0] \"to\" [%g %g %g]\n"
                "ShadingInterpolation \"smooth\"\nSurface \"matte\" \"Ka\" 0 \"Kd\" %g",
                to.x, to.y, to.z, Kd);
  return sphereScene(1.0, "", 96, light);
}

}  // namespace

TEST(ImageShading, MatteSphereMatchesKdNdotL) {
  // Metric: max relative error |pixel - Kd N.L| / (Kd N.L) over interior
  // pixels. Tolerance 1%.
  const V3d dir(1, -1, 2);
  Rendered r = renderRib(matteScene(0.8, dir));
  int n = 0;
  double err = matteError(r, dir, 0.8, &n);
  std::printf("matte: max relative error %.4f%% over %d interior pixels\n", err * 100, n);
  EXPECT_GT(n, 2000);
  EXPECT_LT(err, 0.01);
  // A wrong image (light turned by about 3 degrees) fails the same check.
  Rendered wrong = renderRib(matteScene(0.8, V3d(1.1, -1, 2)));
  double wrongErr = matteError(wrong, dir, 0.8, &n);
  std::printf("matte: wrong image error %.3f%%\n", wrongErr * 100);
  EXPECT_GT(wrongErr, 0.01);
}

TEST(Determinism, ThreadCountsGiveIdenticalPixels) {
  // Bit-identical images with 1, 2 and 4 threads (more threads than cores).
  std::string rib;
  {
    std::ifstream in(sourceDir() + "/scenes/default.rib");
    std::stringstream ss;
    ss << in.rdbuf();
    rib = ss.str();
  }
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 4);
  Rendered a = renderRib(rib, 1), b = renderRib(rib, 2), c = renderRib(rib, 4);
  ASSERT_EQ(a.result.image.rgba.size(), b.result.image.rgba.size());
  auto firstDiff = [](const std::vector<float>& x, const std::vector<float>& y) {
    for (size_t i = 0; i < x.size(); ++i)
      if (std::memcmp(&x[i], &y[i], sizeof(float)) != 0)
        return "pixel " + std::to_string(i / 4) + " channel " + std::to_string(i % 4) + ": " +
               std::to_string(x[i]) + " vs " + std::to_string(y[i]);
    return std::string("none");
  };
  EXPECT_TRUE(a.result.image.rgba == b.result.image.rgba) << firstDiff(a.result.image.rgba, b.result.image.rgba);
  EXPECT_TRUE(a.result.image.rgba == c.result.image.rgba) << firstDiff(a.result.image.rgba, c.result.image.rgba);
  EXPECT_TRUE(a.result.image.z == b.result.image.z);
  // And the counters agree too.
  EXPECT_EQ(a.result.stats.micropolygons, c.result.stats.micropolygons);
  EXPECT_EQ(a.result.stats.samples_hit, c.result.stats.samples_hit);
}

TEST(Determinism, BucketSizeDoesNotChangeThePixels) {
  // Dicing depends on the primitive and the camera only, jitter on the pixel:
  // any bucket size (and so any bucket order) gives the same image.
  std::ifstream in(sourceDir() + "/scenes/default.rib");
  std::stringstream ss;
  ss << in.rdbuf();
  std::vector<float> first;
  for (int bs : {7, 16, 32, 64}) {
    Rendered r = renderRib("Option \"limits\" \"bucketsize\" [" + std::to_string(bs) + " " + std::to_string(bs) +
                           "]\n" + ss.str());
    if (first.empty()) first = r.result.image.rgba;
    else EXPECT_TRUE(r.result.image.rgba == first) << "bucket size " << bs;
  }
}

TEST(ShadeOnce, EveryGridIsShadedOnceWhateverTheBucketSize) {
  // A grid is diced and shaded once and shared by every bucket it touches:
  // shaded points hardly change from 8-pixel buckets to 128-pixel ones
  // (within 5%: occlusion culling sees different bucket boundaries), and
  // the pixels do not change at all.
  std::string rib = "Format 200 150 1\nPixelSamples 2 2\nProjection \"perspective\" \"fov\" 40\nTranslate 0 0 12\n"
                    "Rotate -25 1 0 0\nRotate 35 0 1 0\nWorldBegin\nLightSource \"distantlight\" 1\n"
                    "Surface \"plastic\"\n";
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      for (int k = 0; k < 4; ++k)
        rib += "AttributeBegin\nTranslate " + std::to_string(i * 1.5 - 2.25) + " " + std::to_string(j * 1.5 - 2.25) + " " +
               std::to_string(k * 1.5 - 2.25) + "\nSphere 0.6 -0.6 0.6 360\nAttributeEnd\n";
  rib += "WorldEnd\n";
  Rendered small = renderRib("Option \"limits\" \"bucketsize\" [8 8]\n" + rib);
  Rendered large = renderRib("Option \"limits\" \"bucketsize\" [128 128]\n" + rib);
  const double a = double(small.result.stats.shaded_points), b = double(large.result.stats.shaded_points);
  std::printf("shaded points: %.0f at bucket size 8, %.0f at 128 (%.2f%%); grids hidden %llu vs %llu times\n", a, b,
              100 * (a / b - 1), (unsigned long long)small.result.stats.grid_uses,
              (unsigned long long)large.result.stats.grid_uses);
  EXPECT_GT(b, 10000.0);
  EXPECT_NEAR(a / b, 1.0, 0.05);
  EXPECT_GT(small.result.stats.grid_uses, small.result.stats.grids);  // shared by several buckets
  EXPECT_TRUE(small.result.image.rgba == large.result.image.rgba);
}

// The xpm driver: the same 8-bit display-referred pixels as the png driver,
// read back by a parser of the format written here (nothing on this
// machine reads XPM), transparent pixels as "None".
#include <OpenImageIO/imageio.h>

#include <cstdlib>
#include <filesystem>
#include <map>

TEST(DisplayDrivers, XpmHoldsThePngsPixels) {
  namespace fs = std::filesystem;
  const fs::path d = fs::path(::testing::TempDir()) / "spangle_xpm";
  fs::remove_all(d);
  fs::create_directories(d);
  std::ofstream(d / "s.rib") << "Format 24 16 1\nDisplay \"s.xpm\" \"xpm\" \"rgba\"\nDisplay \"+s.png\" \"png\" \"rgba\"\n"
                                "Projection \"perspective\" \"fov\" 40\nWorldBegin\nLightSource \"distantlight\" 1\n"
                                "Surface \"matte\"\nColor [0.9 0.5 0.2]\nTranslate 0 0 5\nSphere 1.2 -1.2 1.2 360\n"
                                "WorldEnd\n";
  ASSERT_EQ(std::system(("cd '" + d.string() + "' && " + SPANGLE_BINARY + " render s.rib -q").c_str()), 0);
  // Parse the XPM: "w h ncolors cpp", the colours, then the rows.
  std::ifstream in(d / "s.xpm");
  std::vector<std::string> strs;
  for (std::string line; std::getline(in, line);) {
    const size_t a = line.find('"'), b = line.rfind('"');
    if (a != std::string::npos && b > a) strs.push_back(line.substr(a + 1, b - a - 1));
  }
  ASSERT_FALSE(strs.empty());
  int w = 0, h = 0, nc = 0, cpp = 0;
  ASSERT_EQ(std::sscanf(strs[0].c_str(), "%d %d %d %d", &w, &h, &nc, &cpp), 4);
  ASSERT_EQ(w, 24);
  ASSERT_EQ(h, 16);
  ASSERT_EQ(int(strs.size()), 1 + nc + h);
  std::map<std::string, int> colour;  // code -> 0xRRGGBB, or -1 for None
  for (int i = 0; i < nc; ++i) {
    const std::string& s = strs[size_t(1 + i)];
    const std::string rest = s.substr(size_t(cpp));
    colour[s.substr(0, size_t(cpp))] = rest == " c None" ? -1 : int(std::strtol(rest.c_str() + 4, nullptr, 16));
  }
  OIIO::ImageSpec config;
  config.attribute("oiio:UnassociatedAlpha", 1);  // the file's own (unpremultiplied) values
  auto png = OIIO::ImageInput::open((d / "s.png").string(), &config);
  ASSERT_TRUE(png);
  std::vector<unsigned char> px(size_t(w) * size_t(h) * 4);
  ASSERT_TRUE(png->read_image(0, 0, 0, 4, OIIO::TypeDesc::UINT8, px.data()));
  int none = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const std::string code = strs[size_t(1 + nc + y)].substr(size_t(x * cpp), size_t(cpp));
      ASSERT_TRUE(colour.count(code)) << x << "," << y;
      const unsigned char* p = &px[(size_t(y) * size_t(w) + size_t(x)) * 4];
      const int c = colour[code];
      if (c < 0) {
        ++none;
        EXPECT_LT(p[3], 128) << x << "," << y;
        continue;
      }
      EXPECT_GE(p[3], 127) << x << "," << y;
      EXPECT_EQ(c, (p[0] << 16) | (p[1] << 8) | p[2]) << x << "," << y;
    }
  EXPECT_GT(none, 20);  // the corners are empty
}
