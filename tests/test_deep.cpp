// Deep output: a "deepexr" display writes deep scanline OpenEXR that
// OpenImageIO reads as deep, whose samples are depth-sorted, in range, carry
// opaque surfaces too at their depth, and flatten to the beauty the same
// frame writes to a flat float display.
#include <gtest/gtest.h>

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace fs = std::filesystem;

namespace {

// Two transparent layers (a sphere and a polygon) over an opaque sphere, a
// wide filter (gaussian 2: each pixel takes its neighbours' samples) and 3x3
// samples.
std::string scene(bool withPolygon) {
  std::string rib =
      "Format 48 32 1\nPixelSamples 3 3\nPixelFilter \"gaussian\" 2 2\n"
      "Display \"flat.exr\" \"openexr\" \"rgbaz\" \"string type\" \"float\"\n"
      "Display \"+deep.exr\" \"deepexr\" \"rgba\"\n"
      "Projection \"perspective\" \"fov\" 40\nWorldBegin\n"
      "LightSource \"distantlight\" 1 \"from\" [0 0 0] \"to\" [0.3 -0.5 1]\nSurface \"plastic\"\n"
      "AttributeBegin\nColor [1 0.2 0.1]\nOpacity [0.5 0.5 0.5]\nTranslate -0.4 0 4\nSphere 1 -1 1 360\nAttributeEnd\n"
      "AttributeBegin\nColor [0.1 0.3 1]\nTranslate 0.5 0.2 6\nSphere 1.3 -1.3 1.3 360\nAttributeEnd\n";
  if (withPolygon)
    rib += "AttributeBegin\nColor [0.2 1 0.2]\nOpacity [0.3 0.6 0.3]\nTranslate 0 0 3\n"
           "Polygon \"P\" [-0.8 -2 0  0.3 -2 0  0.3 0.3 0  -0.8 0.3 0]\nAttributeEnd\n";
  return rib + "WorldEnd\n";
}

fs::path render(const char* name, bool withPolygon) {
  const fs::path d = fs::path(::testing::TempDir()) / name;
  fs::remove_all(d);
  fs::create_directories(d);
  std::ofstream(d / "d.rib") << scene(withPolygon);
  EXPECT_EQ(std::system(("cd '" + d.string() + "' && " + SPANGLE_BINARY + " render d.rib -q").c_str()), 0);
  return d;
}

/// Largest RGBA difference between a flattened deep image and a flat one.
double maxDiff(const OIIO::ImageBuf& flatDeep, const OIIO::ImageBuf& flat) {
  double m = 0;
  for (int y = 0; y < flat.spec().height; ++y)
    for (int x = 0; x < flat.spec().width; ++x)
      for (int c = 0; c < 4; ++c)
        m = std::max(m, double(std::abs(flatDeep.getchannel(x, y, 0, c) - flat.getchannel(x, y, 0, c))));
  return m;
}

}  // namespace

TEST(DeepExr, FlattensToTheBeauty) {
  const fs::path d = render("spangle_deep", true);
  OIIO::ImageBuf deep((d / "deep.exr").string());
  ASSERT_TRUE(deep.read(0, 0, true, OIIO::TypeDesc::FLOAT)) << deep.geterror();
  ASSERT_TRUE(deep.deep());
  const OIIO::ImageSpec& spec = deep.spec();
  ASSERT_EQ(spec.width, 48);
  ASSERT_EQ(spec.nchannels, 6);
  EXPECT_EQ(spec.channelnames[4], "Z");
  EXPECT_EQ(spec.channelnames[5], "ZBack");
  int samples = 0, pixels = 0;
  for (int y = 0; y < spec.height; ++y)
    for (int x = 0; x < spec.width; ++x) {
      const int n = deep.deep_samples(x, y);
      samples += n;
      pixels += n > 0;
      float prev = -1;
      for (int s = 0; s < n; ++s) {
        const float z = deep.deep_value(x, y, 0, 4, s), zb = deep.deep_value(x, y, 0, 5, s);
        const float a = deep.deep_value(x, y, 0, 3, s);
        EXPECT_GE(z, prev) << x << "," << y;  // nearest first
        EXPECT_GE(zb, z);
        EXPECT_GE(a, 0.f);
        EXPECT_LE(a, 1.f);
        prev = zb;
      }
    }
  EXPECT_GT(pixels, 500);
  std::printf("deep: %d samples in %d pixels (%.1f a covered pixel)\n", samples, pixels, double(samples) / pixels);

  OIIO::ImageBuf flat((d / "flat.exr").string());
  ASSERT_TRUE(flat.read(0, 0, true, OIIO::TypeDesc::FLOAT));
  const OIIO::ImageBuf flattened = OIIO::ImageBufAlgo::flatten(deep);
  ASSERT_FALSE(flattened.has_error()) << flattened.geterror();
  const double diff = maxDiff(flattened, flat);
  std::printf("deep: flattened against the beauty, largest difference %.2g\n", diff);
  EXPECT_LT(diff, 1e-5);

  // OpenEXR's own tools read it as deep (exrinfo from Debian's openexr,
  // which .ci/setup installs).
  if (std::system("command -v exrinfo >/dev/null 2>&1") == 0) {
    const std::string info = (d / "exrinfo.txt").string();
    EXPECT_EQ(std::system(("exrinfo -v '" + (d / "deep.exr").string() + "' > '" + info + "' 2>&1").c_str()), 0);
    std::ifstream in(info);
    std::stringstream ss;
    ss << in.rdbuf();
    EXPECT_NE(ss.str().find("deep"), std::string::npos) << ss.str();
    EXPECT_NE(ss.str().find("'ZBack': float"), std::string::npos) << ss.str();
  } else {
    std::printf("deep: exrinfo not installed (apt install openexr): OpenEXR's own reading not checked\n");
  }

  // The comparison sees a wrong picture: the beauty of the scene without
  // its green layer.
  const fs::path d2 = render("spangle_deep_other", false);
  OIIO::ImageBuf other((d2 / "flat.exr").string());
  ASSERT_TRUE(other.read(0, 0, true, OIIO::TypeDesc::FLOAT));
  EXPECT_GT(maxDiff(flattened, other), 0.05);
}

TEST(DeepExr, OpaqueSurfacesAreSamplesAtTheirDepth) {
  // A pixel that sees only the opaque blue sphere: its last sample is fully
  // opaque, and its samples lie at the sphere's depth along the pixel's ray
  // (a ray cast).
  const fs::path d = render("spangle_deep_opaque", true);
  OIIO::ImageBuf deep((d / "deep.exr").string());
  ASSERT_TRUE(deep.read(0, 0, true, OIIO::TypeDesc::FLOAT));
  const int x = 34, y = 14;  // right of the red sphere, above the polygon
  const int n = deep.deep_samples(x, y);
  ASSERT_GE(n, 1);
  EXPECT_NEAR(deep.deep_value(x, y, 0, 3, n - 1), 1.f, 1e-5f);
  // The ray through the pixel centre: screen (sx, sy) at depth 1, fov 40 on
  // the shorter (vertical) side of the 48 x 32 frame.
  const double t = std::tan(20.0 * M_PI / 180.0), aspect = 48.0 / 32.0;
  const double sx = ((x + 0.5) / 48 * 2 - 1) * aspect * t, sy = (1 - (y + 0.5) / 32 * 2) * t;
  // |(sx, sy, 1) z - c|^2 = r^2, c = (0.5, 0.2, 6), r = 1.3: the nearer root.
  const double a = sx * sx + sy * sy + 1, b = -2 * (sx * 0.5 + sy * 0.2 + 6), c = 0.25 + 0.04 + 36 - 1.69;
  const double z = (-b - std::sqrt(b * b - 4 * a * c)) / (2 * a);
  // The pixel's samples span the depths its filter reaches around the
  // centre's: z lies within, and they are all the sphere (4.6 to 5.3 here).
  float zmin = 1e30f, zmax = -1e30f;
  for (int s = 0; s < n; ++s)
    zmin = std::min(zmin, deep.deep_value(x, y, 0, 4, s)), zmax = std::max(zmax, deep.deep_value(x, y, 0, 5, s));
  std::printf("deep: pixel (%d, %d): %d samples from %.4f to %.4f; the ray cast's depth %.4f\n", x, y, n, zmin, zmax, z);
  EXPECT_LE(zmin, z);
  EXPECT_GE(zmax, z);
  EXPECT_GT(zmin, z - 0.15);
  EXPECT_LT(zmax, z + 0.15);
}

// ---- Output variables through transparency: colour-like variables
// composite through a translucent layer as Ci does; object ids and z take
// the nearest opaque surface, never a blend, even under a wide filter.

#include "core/attributes.h"
#include "test_util.h"

TEST(OutputVariables, ColoursCompositeIdsAndDepthTakeTheNearest) {
  const std::string rib =
      "Format 32 16 1\nPixelSamples 3 3\nPixelFilter \"gaussian\" 2 2\nProjection \"orthographic\"\n"
      "ScreenWindow -2 2 -1 1\nDisplay \"rgba.exr\" \"openexr\" \"rgba\"\n"
      "DisplayChannel \"varying color Cs\"\nDisplay \"+cs.exr\" \"openexr\" \"Cs\"\n"
      "Display \"+id.exr\" \"openexr\" \"id\"\nWorldBegin\nSurface \"constant\"\n"
      // The ball: opaque blue, x from -1 to 2, behind.
      "AttributeBegin\nAttribute \"identifier\" \"name\" \"ball\"\nColor [0 0 1]\nTranslate 0 0 6\n"
      "Polygon \"P\" [-1 -1 0  2 -1 0  2 1 0  -1 1 0]\nAttributeEnd\n"
      // The glass: half-transparent red, x from -2 to 0, in front.
      "AttributeBegin\nAttribute \"identifier\" \"name\" \"glass\"\nColor [1 0 0]\nOpacity [0.5 0.5 0.5]\n"
      "Translate 0 0 4\nPolygon \"P\" [-2 -1 0  0 -1 0  0 1 0  -2 1 0]\nAttributeEnd\nWorldEnd\n";
  const spangle::test::Rendered r = spangle::test::renderRib(rib);
  const spangle::Options& o = r.options;
  ASSERT_EQ(o.aovs.size(), 2u);
  const int cs = o.aovs[0].name == "Cs" ? 0 : 1, id = 1 - cs;
  ASSERT_EQ(o.aovs[size_t(id)].name, "id");
  auto aov = [&](int k, int x, int y, int c) {
    const auto& a = r.result.image.aov[size_t(k)];
    const int comps = o.aovs[size_t(k)].comps;
    return a[(size_t(y) * 32 + size_t(x)) * size_t(comps) + size_t(c)];
  };
  const float ball = spangle::objectId("ball"), glass = spangle::objectId("glass");
  ASSERT_NE(ball, glass);
  // Pixel 8 (x = -1 + 1/16: glass over ball), 2 (glass over nothing), 24 (ball alone).
  const int y = 8;
  EXPECT_NEAR(aov(cs, 10, y, 0), 0.5f, 1e-4f);  // 0.5 red over blue
  EXPECT_NEAR(aov(cs, 10, y, 2), 0.5f, 1e-4f);
  EXPECT_NEAR(aov(cs, 2, y, 0), 0.5f, 1e-4f);  // 0.5 red over nothing
  EXPECT_NEAR(aov(cs, 2, y, 2), 0.0f, 1e-4f);
  EXPECT_NEAR(aov(cs, 24, y, 2), 1.0f, 1e-4f);  // blue
  // The colour variable composites exactly as Ci (constant: Ci = Os Cs).
  for (int x = 0; x < 32; ++x)
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(aov(cs, x, y, c), r.px(x, y)[c], 1e-5f) << x;
  // Ids: the nearest opaque surface's (the ball under the glass), 0 where
  // there is none; never anything else, even at the edges under the wide
  // filter.
  EXPECT_EQ(aov(id, 10, y, 0), ball);
  EXPECT_EQ(aov(id, 2, y, 0), 0.f);
  EXPECT_EQ(aov(id, 24, y, 0), ball);
  for (int yy = 0; yy < 16; ++yy)
    for (int x = 0; x < 32; ++x) {
      const float v = aov(id, x, yy, 0);
      EXPECT_TRUE(v == 0.f || v == ball) << x << "," << yy << ": " << v;
    }
  // Depth: the nearest opaque surface, 6 under the glass, +inf where none.
  EXPECT_FLOAT_EQ(r.result.image.z[size_t(y) * 32 + 10], 6.f);
  EXPECT_TRUE(std::isinf(r.result.image.z[size_t(y) * 32 + 2]));
}

TEST(OutputVariables, AChannelListIsOneFileWithLayerChannels) {
  // PRMan's channel list: the image and output variables in one OpenEXR,
  // named as compositors read them (Cs.R, Cs.G, Cs.B; id as float).
  namespace fs = std::filesystem;
  const fs::path d = fs::path(::testing::TempDir()) / "spangle_channel_list";
  fs::remove_all(d);
  fs::create_directories(d);
  std::ofstream(d / "c.rib") << "Format 16 8 1\nProjection \"orthographic\"\nScreenWindow -2 2 -1 1\n"
                                "Display \"all.exr\" \"openexr\" \"rgba,Cs,id\"\nWorldBegin\nSurface \"constant\"\n"
                                "Attribute \"identifier\" \"name\" \"card\"\nColor [0.2 0.4 0.6]\nTranslate 0 0 5\n"
                                "Polygon \"P\" [-1 -1 0  1 -1 0  1 1 0  -1 1 0]\nWorldEnd\n";
  ASSERT_EQ(std::system(("cd '" + d.string() + "' && " + SPANGLE_BINARY + " render c.rib -q").c_str()), 0);
  auto in = OIIO::ImageInput::open((d / "all.exr").string());
  ASSERT_TRUE(in);
  const OIIO::ImageSpec& spec = in->spec();
  const std::vector<std::string> want = {"R", "G", "B", "A", "Cs.R", "Cs.G", "Cs.B", "id"};
  ASSERT_EQ(spec.nchannels, int(want.size()));
  for (size_t c = 0; c < want.size(); ++c) EXPECT_NE(std::find(spec.channelnames.begin(), spec.channelnames.end(), want[c]), spec.channelnames.end()) << want[c];
  std::vector<float> px(size_t(spec.width) * size_t(spec.height) * size_t(spec.nchannels));
  ASSERT_TRUE(in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, px.data()));
  auto at = [&](int x, int y, const std::string& ch) {
    const int c = int(std::find(spec.channelnames.begin(), spec.channelnames.end(), ch) - spec.channelnames.begin());
    return px[(size_t(y) * size_t(spec.width) + size_t(x)) * size_t(spec.nchannels) + size_t(c)];
  };
  EXPECT_NEAR(at(8, 4, "Cs.G"), 0.4f, 1e-3f);
  EXPECT_EQ(at(8, 4, "id"), spangle::objectId("card"));  // exact: a float channel
  EXPECT_EQ(at(0, 0, "id"), 0.f);
}
