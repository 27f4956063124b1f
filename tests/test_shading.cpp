// Shading and colour: the NaN/Inf guard at the shader boundary, transparency
// composited in depth order whatever the scene order, matte, and the OCIO
// conversions of the shipped config.

#include "shading/color.h"
#include "shading/host.h"
#include "shading/shading_system.h"

#include <spangle/sdk.hpp>
#include "test_util.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>

using namespace spangle;
using namespace spangle::test;

namespace {

int nanSurface(SpGlobals* g) {
  spangle::sdk::Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    sh.Ci(i) = V3f(i % 2 ? std::numeric_limits<float>::quiet_NaN() : 0.5f, 0.f,
                   i % 3 ? 0.f : std::numeric_limits<float>::infinity());
    sh.Oi(i) = V3f(1.f);
  }
  return 0;
}
SPANGLE_SURFACE0(nanDesc, "nanmaker", "makes NaNs", nanSurface)

}  // namespace

TEST(ShadingSystem, NonFiniteOutputsAreReplacedAndCounted) {
  PluginDesc desc;
  ASSERT_EQ(descFromAbi(nanDesc, "test", desc), "");
  Diagnostics diag;
  auto inst = bindShader(desc, ParamList{}, M44d(), FileLoc{}, diag);
  Attributes a;
  a.surface = inst;
  Grid g;
  g.resize(3, 3);  // 16 vertices
  for (auto& p : g.P) p = V3f(0, 0, 1);
  ShadingHost host(ColorManager::fromFile(""), diag, {});
  ShadingSystem::Scratch scratch;
  Stats st;
  ShadingSystem::shade(g, a, inst.get(), host.abi(), scratch, st);
  int expectBad = 0;
  for (int i = 0; i < 16; ++i) expectBad += (i % 2 || i % 3 == 0) ? 1 : 0;  // points with a bad Ci
  EXPECT_EQ(st.nan_replaced, uint64_t(expectBad));
  EXPECT_EQ(st.nan_by_shader["nanmaker"], uint64_t(expectBad));
  for (const C3f& c : g.Ci) EXPECT_TRUE(isFinite(c));
}

namespace {

std::string layers(bool redFirst) {
  std::string red = "AttributeBegin\nColor [1 0 0]\nOpacity [0.5 0.5 0.5]\nTranslate 0 0 4\n"
                    "Polygon \"P\" [-1 -1 0  1 -1 0  1 1 0  -1 1 0]\nAttributeEnd\n";
  std::string green = "AttributeBegin\nColor [0 1 0]\nOpacity [0.5 0.5 0.5]\nTranslate 0 0 5\n"
                      "Polygon \"P\" [-1 -1 0  1 -1 0  1 1 0  -1 1 0]\nAttributeEnd\n";
  std::string blue = "AttributeBegin\nColor [0 0 1]\nTranslate 0 0 6\n"
                     "Polygon \"P\" [-2 -2 0  2 -2 0  2 2 0  -2 2 0]\nAttributeEnd\n";
  std::string body = redFirst ? red + green + blue : blue + green + red;
  return "Format 16 16 1\nPixelSamples 2 2\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\nWorldBegin\n"
         "Surface \"constant\"\n" +
         body + "WorldEnd\n";
}

}  // namespace

TEST(Transparency, CompositedFrontToBackInAnyOrder) {
  Rendered a = renderRib(layers(true)), b = renderRib(layers(false));
  const float* p = a.px(8, 8);
  // red 0.5 over green 0.5 over opaque blue: (0.5, 0.25, 0.25), alpha 1.
  EXPECT_NEAR(p[0], 0.5f, 1e-5f);
  EXPECT_NEAR(p[1], 0.25f, 1e-5f);
  EXPECT_NEAR(p[2], 0.25f, 1e-5f);
  EXPECT_NEAR(p[3], 1.f, 1e-5f);
  EXPECT_TRUE(a.result.image.rgba == b.result.image.rgba);
  EXPECT_GT(a.result.stats.fragments, 0u);
}

TEST(Transparency, OpaqueScenesStoreNoFragments) {
  Rendered r = renderRib("Format 16 16 1\nWorldBegin\nTranslate 0 0 5\nSphere 1 -1 1 360\nWorldEnd\n");
  EXPECT_EQ(r.result.stats.fragments, 0u);
  EXPECT_GT(r.result.stats.samples_hit, 0u);
}

TEST(Matte, HidesWhatIsBehindAndShowsNothing) {
  Rendered r = renderRib(
      "Format 16 16 1\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\nWorldBegin\nSurface \"constant\"\n"
      "AttributeBegin\nMatte 1\nTranslate 0 0 4\nPolygon \"P\" [-.5 -.5 0  .5 -.5 0  .5 .5 0  -.5 .5 0]\nAttributeEnd\n"
      "Translate 0 0 6\nPolygon \"P\" [-2 -2 0  2 -2 0  2 2 0  -2 2 0]\nWorldEnd\n");
  EXPECT_EQ(r.px(8, 8)[3], 0.f);
  EXPECT_EQ(r.px(8, 8)[0], 0.f);
  EXPECT_EQ(r.px(1, 1)[3], 1.f);  // outside the matte: the back polygon
}

TEST(Matte, TranslucentMatteHoldsOutByItsOpacity) {
  // PRMan's matte: a matte object with Opacity 0.5 in front of a red plane
  // holds out half of it and adds nothing: (0.5, 0, 0, 0.5).
  for (const char* hider : {"", "Option \"limits\" \"othreshold\" [0.5 0.5 0.5]\n"}) {
    Rendered r = renderRib(std::string("Format 16 16 1\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n") + hider +
                           "WorldBegin\nSurface \"constant\"\n"
                           "AttributeBegin\nMatte 1\nOpacity [0.5 0.5 0.5]\nColor [0 1 0]\nTranslate 0 0 4\n"
                           "Polygon \"P\" [-2 -2 0  2 -2 0  2 2 0  -2 2 0]\nAttributeEnd\n"
                           "Color [1 0 0]\nTranslate 0 0 6\nPolygon \"P\" [-2 -2 0  2 -2 0  2 2 0  -2 2 0]\nWorldEnd\n");
    const float* p = r.px(8, 8);
    // With othreshold 0.5 the matte is opaque: it holds out everything.
    const float expect = *hider ? 0.f : 0.5f;
    EXPECT_NEAR(p[0], expect, 1e-5f) << hider;
    EXPECT_NEAR(p[1], 0.f, 1e-6f);
    EXPECT_NEAR(p[3], expect, 1e-5f) << hider;
  }
}

TEST(OpacityThreshold, ReachingItMakesASampleOpaqueOnBothPaths) {
  // Option "limits" "othreshold": a surface of opacity 0.95 is opaque under a
  // threshold of 0.9 (the z-buffer path, no fragment stored) and not under
  // the default 0.996.
  auto scene = [](const char* opt, int layers) {
    std::string rib = std::string("Format 16 16 1\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n") + opt +
                      "WorldBegin\nSurface \"constant\"\nOpacity [0.95 0.95 0.95]\n";
    for (int k = 0; k < layers; ++k)
      rib += "AttributeBegin\nTranslate 0 0 " + std::to_string(4 + k) +
             "\nPolygon \"P\" [-2 -2 0  2 -2 0  2 2 0  -2 2 0]\nAttributeEnd\n";
    return rib + "WorldEnd\n";
  };
  Rendered one = renderRib(scene("Option \"limits\" \"othreshold\" [0.9 0.9 0.9]\n", 1));
  EXPECT_EQ(one.result.stats.fragments, 0u);
  EXPECT_NEAR(one.px(8, 8)[3], 1.f, 1e-6f);  // opaque
  Rendered oneDefault = renderRib(scene("", 1));
  EXPECT_GT(oneDefault.result.stats.fragments, 0u);
  EXPECT_NEAR(oneDefault.px(8, 8)[3], 0.95f, 1e-5f);
  // Accumulated: two layers of 0.95 reach 0.9975 >= 0.996, so the sample is
  // opaque at the second layer and a third layer behind adds nothing: not
  // composited, and not even stored.
  Rendered two = renderRib(scene("", 2)), three = renderRib(scene("", 3));
  EXPECT_EQ(two.result.image.rgba, three.result.image.rgba);
  EXPECT_NEAR(three.px(8, 8)[3], 0.9975f, 1e-5f);
  EXPECT_EQ(three.result.stats.fragments, two.result.stats.fragments);
}

TEST(Color, ShippedConfigConversions) {
  auto cm = ColorManager::fromFile("");
  EXPECT_EQ(cm->workingSpace(), "lin_rec709");
  float px[4] = {1, 0, 0, 1};
  cm->convert(px, 1, "acescg", "lin_rec709");
  EXPECT_NEAR(px[0], 1.70505f, 1e-4f);
  EXPECT_NEAR(px[1], -0.13026f, 1e-4f);
  EXPECT_NEAR(px[2], -0.02400f, 1e-4f);
  float grey[4] = {0.18f, 0.18f, 0.18f, 1.f};
  std::vector<uint8_t> out;
  cm->toDisplay(grey, 1, out);
  EXPECT_EQ(out[0], uint8_t(std::lround(0.46136 * 255)));
  float lin[4] = {0.18f, 0.18f, 0.18f, 1.f};
  cm->convert(lin, 1, "lin_rec709", "srgb_texture");
  EXPECT_NEAR(lin[0], 0.46136f, 1e-4f);
  EXPECT_THROW(cm->convert(lin, 1, "lin_rec709", "no-such-space"), RenderError);
}

TEST(Color, OcioEnvironmentOverridesTheShippedConfig) {
  std::string path = std::string(::testing::TempDir()) + "/spangle_test.ocio";
  std::ofstream(path) << "ocio_profile_version: 2\nroles:\n  scene_linear: mylinear\n  default: mylinear\n"
                         "displays:\n  d:\n    - !<View> {name: v, colorspace: mylinear}\n"
                         "colorspaces:\n  - !<ColorSpace>\n    name: mylinear\n";
  setenv("OCIO", path.c_str(), 1);
  auto cm = ColorManager::fromEnvironment();
  EXPECT_EQ(cm->workingSpace(), "mylinear");
  EXPECT_EQ(cm->source(), path);
  setenv("OCIO", "/no/such/config.ocio", 1);
  EXPECT_THROW(ColorManager::fromEnvironment(), RenderError);
  unsetenv("OCIO");
  EXPECT_EQ(ColorManager::fromEnvironment()->source(), "built-in");
}
