// The plugin layer: loading and its errors, parameter binding of every type,
// the scene's plugin search path, displacement bounds, textures, and the
// standard shaders against their formulas.

#include "shading/color.h"
#include "shading/host.h"
#include "test_util.h"

#include <spangle/sdk.hpp>

#include <gtest/gtest.h>

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>

#include <cmath>
#include <filesystem>
#include <mutex>

using namespace spangle;
using namespace spangle::test;
namespace fs = std::filesystem;

namespace {

const std::string kPlugins = SPANGLE_TEST_PLUGINS;

std::string errorOf(const PluginRegistry& reg, const std::string& rib, RiPolicy policy = {}) {
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  RiBuilder ri(diag, reg, nullptr, policy);
  try {
    RibParser(ri).parseString(rib, "p.rib");
  } catch (const SceneError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(PluginLoading, FindsPluginsInTheSearchPathBeforeBuiltins) {
  PluginRegistry reg({kPlugins});
  const PluginDesc* d = reg.find("testflat", PluginKind::Surface);
  ASSERT_NE(d, nullptr);
  EXPECT_EQ(d->source, kPlugins + "/testplugin.so");  // found by scanning: not named testflat.so
  EXPECT_NE(reg.find("plastic", PluginKind::Surface), nullptr);
  EXPECT_EQ(reg.find("plastic", PluginKind::Light), nullptr);
  // Rendering with it: the flat tint.
  Rendered r;
  Diagnostics diag;
  RiBuilder ri(diag, reg, [&](Scene& s) {
    RenderSettings rs;
    r.result = renderFrame(s, rs, diag);
  });
  RibParser(ri).parseString("Format 8 8 1\nPixelFilter \"box\" 1 1\nWorldBegin\nSurface \"testflat\"\n"
                            "Translate 0 0 5\nPolygon \"P\" [-9 -9 0 9 -9 0 9 9 0 -9 9 0]\nWorldEnd\n",
                            "p.rib");
  EXPECT_NEAR(r.px(4, 4)[1], 0.5f, 1e-6f);
}

TEST(PluginLoading, MissingShaderNamesEverythingSearchedAndTheRibLine) {
  PluginRegistry reg({kPlugins, "/nonexistent/dir"});
  std::string e = errorOf(reg, "WorldBegin\nSurface \"nosuchshader\"\nWorldEnd\n");
  EXPECT_NE(e.find("p.rib:2:1"), std::string::npos) << e;
  EXPECT_NE(e.find(kPlugins + "/nosuchshader.so"), std::string::npos) << e;
  EXPECT_NE(e.find("/nonexistent/dir/nosuchshader.so"), std::string::npos) << e;
  EXPECT_NE(e.find("built-in"), std::string::npos) << e;
  // With the lenient policy: a warning, and the scene goes on.
  RiPolicy lenient;
  lenient.missingShadersAreErrors = false;
  EXPECT_EQ(errorOf(reg, "WorldBegin\nSurface \"nosuchshader\"\nWorldEnd\n", lenient), "");
}

TEST(PluginLoading, AbiMismatchAndMissingEntryPointAreErrors) {
  PluginRegistry reg({kPlugins});
  std::string e = errorOf(reg, "WorldBegin\nSurface \"badabi\"\nWorldEnd\n");
  EXPECT_NE(e.find("p.rib:2:1"), std::string::npos) << e;
  EXPECT_NE(e.find("badabi.so"), std::string::npos) << e;
  EXPECT_NE(e.find("ABI version 999"), std::string::npos) << e;
  EXPECT_NE(e.find("ABI version " + std::to_string(SPANGLE_ABI_VERSION)), std::string::npos) << e;
  e = errorOf(reg, "WorldBegin\nSurface \"noentry\"\nWorldEnd\n");
  EXPECT_NE(e.find("no spangle_plugin_query"), std::string::npos) << e;
  // Listing reports the bad files (badabi, noentry, and evil, which is
  // not a plugin at all) but still lists the good ones.
  std::vector<std::string> problems;
  auto all = reg.all(&problems);
  EXPECT_EQ(problems.size(), 3u);
  EXPECT_TRUE(std::any_of(all.begin(), all.end(), [](auto* d) { return d->name == "testflat"; }));
}

TEST(PluginLoading, SceneCannotAddPluginDirectoriesUnlessAllowed) {
  std::string rib = "Option \"searchpath\" \"shader\" \"" + kPlugins +
                    "\"\nWorldBegin\nSurface \"testflat\"\nWorldEnd\n";
  PluginRegistry denied(std::vector<std::string>{});
  std::string e = errorOf(denied, rib);
  EXPECT_NE(e.find("testflat"), std::string::npos) << e;  // not found: the path was ignored
  PluginRegistry allowed(std::vector<std::string>{});
  RiPolicy allow;
  allow.allowScenePluginPaths = true;
  EXPECT_EQ(errorOf(allowed, rib, allow), "");
}

// ------------------------------------------------------------ binding

namespace {

struct Seen {
  std::mutex mu;
  float f = 0, fmin = 1e9, fmax = -1e9;
  V3f c, p, vec, nrm;
  std::string str;
  int calls = 0;
} seen;

enum { PF, PC, PP, PV, PN, PS, PK };
const SpParamDecl probeParams[] = {SPANGLE_FLOAT("f", 1.f),         SPANGLE_COLOR("c", 0, 0, 0),
                                   SPANGLE_POINT("p", 0, 0, 0),     SPANGLE_VECTOR("vec", 0, 0, 1),
                                   SPANGLE_NORMAL("nrm", 0, 1, 0),  SPANGLE_STRING("str", "none"),
                                   SPANGLE_FLOAT("k", 7.f)};
int probeShade(SpGlobals* g) {
  spangle::sdk::Shading sh(g);
  std::lock_guard<std::mutex> lock(seen.mu);
  ++seen.calls;
  for (int i = 0; i < sh.size(); ++i) {
    seen.fmin = std::min(seen.fmin, sh.f(PF, i));
    seen.fmax = std::max(seen.fmax, sh.f(PF, i));
    sh.Ci(i) = V3f(sh.f(PK, i));
    sh.Oi(i) = V3f(1.f);
  }
  seen.c = sh.c(PC, 0);
  seen.p = sh.p3(PP, 0);
  seen.vec = sh.p3(PV, 0);
  seen.nrm = sh.p3(PN, 0);
  seen.str = sh.str(PS);
  return 0;
}
SPANGLE_SURFACE(probeDesc, "probe", "records its parameters", probeParams, probeShade)
SPANGLE_PLUGIN_NAMED(probeQuery, "probe", &probeDesc)

Rendered renderWith(const PluginRegistry& reg, const std::string& rib, Diagnostics& diag) {
  Rendered r;
  RiBuilder ri(diag, reg, [&](Scene& s) {
    RenderSettings rs;
    r.result = renderFrame(s, rs, diag);
  });
  RibParser(ri).parseString(rib, "b.rib");
  return r;
}

}  // namespace

TEST(ParameterBinding, EveryTypeAndPrimitiveVariables) {
  PluginRegistry reg(std::vector<std::string>{});
  reg.addStatic(probeQuery(), "test");
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  // The shader is bound under Translate 1 2 3 (with a camera at identity):
  // points move, vectors do not; normals go through the inverse transpose.
  Rendered r = renderWith(reg,
                          "Format 8 8 1\nProjection \"orthographic\"\nWorldBegin\nTranslate 1 2 3\nScale 1 2 1\n"
                          "Surface \"probe\" \"c\" [0.1 0.2 0.3] \"p\" [1 0 0] \"vec\" [0 1 0] \"nrm\" [0 1 0] "
                          "\"str\" \"hello\" \"k\" \"oops\" \"bogus\" 1\n"
                          "Identity\nTranslate 0 0 5\n"
                          "Polygon \"P\" [-1 -1 0  1 -1 0  1 1 0  -1 1 0] \"varying float f\" [0 1 2 3]\nWorldEnd\n",
                          diag);
  EXPECT_GT(seen.calls, 0);
  EXPECT_NEAR(seen.c.y, 0.2f, 1e-6f);
  EXPECT_NEAR(seen.p.x, 2.f, 1e-5f);  // (1,0,0) scaled then moved by (1,2,3)
  EXPECT_NEAR(seen.p.y, 2.f, 1e-5f);
  EXPECT_NEAR(seen.p.z, 3.f, 1e-5f);
  EXPECT_NEAR(seen.vec.y, 2.f, 1e-5f);  // scaled, not translated
  EXPECT_NEAR(seen.vec.z, 0.f, 1e-5f);
  EXPECT_NEAR(seen.nrm.y, 0.5f, 1e-5f);  // inverse transpose of Scale 1 2 1
  EXPECT_EQ(seen.str, "hello");
  // The varying primitive variable "f" overrides the parameter per point.
  EXPECT_NEAR(seen.fmin, 0.f, 1e-5f);
  EXPECT_NEAR(seen.fmax, 3.f, 1e-5f);
  // Mistyped "k" (a string for a float) and unknown "bogus": warnings with
  // their locations; the default (7) is used.
  EXPECT_EQ(diag.count("mistyped parameter probe.k"), 1);
  EXPECT_EQ(diag.count("unknown parameter probe.bogus"), 1);
  bool located = false;
  for (auto& m : diag.messages()) located |= m.find("b.rib:6:") != std::string::npos;
  EXPECT_TRUE(located);
  EXPECT_NEAR(r.px(4, 4)[0], 7.f, 1e-5f);
}

// -------------------------------------------------------- displacement

TEST(Displacement, BoundsAreGrownAndExceedingThemIsCounted) {
  // bumpy with noise displaces by up to Km = 0.2 along N.
  std::string base = "Format 32 32 1\nProjection \"perspective\" \"fov\" 40\nWorldBegin\nTranslate 0 0 5\n";
  auto scene = [&](const std::string& bound) {
    return base + bound + "Displacement \"bumpy\" \"Km\" 0.2\nSphere 1 -1 1 360\nWorldEnd\n";
  };
  Diagnostics d1;
  d1.setLevel(Diagnostics::Level::Quiet);
  Rendered ok = renderRib(scene("Attribute \"displacementbound\" \"sphere\" 0.25\n"), 2, &d1);
  EXPECT_GT(ok.result.stats.displaced_points, 0u);
  EXPECT_EQ(ok.result.stats.displacement_exceeded, 0u);
  EXPECT_LE(ok.result.stats.max_displacement_ratio, 1.0);
  Rendered over = renderRib(scene("Attribute \"displacementbound\" \"sphere\" 0.05\n"), 2, &d1);
  EXPECT_GT(over.result.stats.displacement_exceeded, 0u);
  EXPECT_GT(over.result.stats.max_displacement_ratio, 2.0);
  EXPECT_GT(over.result.stats.exceeded_by_shader["bumpy"], 0u);
  // Displaced outward: more coverage than the plain sphere.
  Rendered plain = renderRib(base + "Sphere 1 -1 1 360\nWorldEnd\n");
  double a = 0, b = 0;
  for (size_t i = 3; i < ok.result.image.rgba.size(); i += 4) a += ok.result.image.rgba[i];
  for (size_t i = 3; i < plain.result.image.rgba.size(); i += 4) b += plain.result.image.rgba[i];
  EXPECT_GT(a, b * 1.05);
}

TEST(Displacement, BoundFollowsTheLargestStretchAndItsCoordinateSystem) {
  // A bound of 0.1 under Scale 1 10 1 can reach 1.0 along y in camera space
  // (the cube root of the determinant would say 0.215); in "world" space it
  // is scaled by the camera transform only; in "camera" space as given.
  auto bound = [](const std::string& attr) {
    Diagnostics diag;
    diag.setLevel(Diagnostics::Level::Quiet);
    float b = -1;
    RiBuilder ri(diag, PluginRegistry::standard(), [&](Scene& s) { b = s.surfaces[0]->attributes().displacementBound; });
    RibParser(ri).parseString("Scale 2 2 2\nWorldBegin\nScale 1 10 1\n" + attr + "\nSphere 1 -1 1 360\nWorldEnd\n", "b.rib");
    return b;
  };
  EXPECT_NEAR(bound("Attribute \"displacementbound\" \"sphere\" 0.1"), 2.0, 1e-5);  // 0.1 * 10 * 2
  EXPECT_NEAR(bound("Attribute \"displacementbound\" \"sphere\" 0.1 \"coordinatesystem\" \"world\""), 0.2, 1e-5);
  EXPECT_NEAR(bound("Attribute \"displacementbound\" \"coordinatesystem\" \"camera\" \"sphere\" 0.1"), 0.1, 1e-6);
  // The largest stretch of a rotation and scale, against its closed form.
  M44d m;
  m.setAxisAngle(V3d(1, 2, 3).normalized(), 0.7);
  m = M44d().setScale(V3d(0.5, 3, 1.5)) * m;
  EXPECT_NEAR(maxStretch(m), 3.0, 1e-9);
  EXPECT_NEAR(meanStretch(m), std::cbrt(0.5 * 3 * 1.5), 1e-9);  // the typical stretch, for widths
}

// ------------------------------------------------------------ textures

namespace {

/// A checker texture: 8x8 squares of 0 and 1 (linear, float EXR).
std::string checker() {
  std::string path = ::testing::TempDir() + "/spangle_checker.exr";
  OIIO::ImageBuf buf(OIIO::ImageSpec(256, 256, 3, OIIO::TypeDesc::FLOAT));
  float on[3] = {1, 1, 1}, off[3] = {0, 0, 0};
  OIIO::ImageBufAlgo::checker(buf, 32, 32, 1, on, off);
  buf.write(path);
  return path;
}

}  // namespace

TEST(Textures, FilteredCheckerKeepsItsMeanAtADistance) {
  std::string tex = checker();
  // A square far away: each pixel covers many checks. Filtered lookups must
  // average to the texture's mean (0.5), not alias to 0 or 1.
  auto rib = [&](double z) {
    return "Format 32 32 1\nPixelSamples 2 2\nPixelFilter \"box\" 1 1\nProjection \"perspective\" \"fov\" 30\n"
           "WorldBegin\nLightSource \"ambientlight\" 1\nSurface \"paintedplastic\" \"texturename\" \"" +
           tex + "\" \"Ka\" 1 \"Kd\" 0 \"Ks\" 0\nTranslate 0 0 " + std::to_string(z) +
           "\nPolygon \"P\" [-1 -1 0  1 -1 0  1 1 0  -1 1 0] \"st\" [0 0  16 0  16 16  0 16]\nWorldEnd\n";
  };
  Rendered far = renderRib(rib(4.0));
  double sum = 0, sum2 = 0;
  int n = 0;
  for (int y = 10; y < 22; ++y)
    for (int x = 10; x < 22; ++x) {
      double v = far.px(x, y)[0];
      sum += v, sum2 += v * v, ++n;
    }
  double mean = sum / n, sd = std::sqrt(std::max(0.0, sum2 / n - mean * mean));
  EXPECT_NEAR(mean, 0.5, 0.05);
  EXPECT_LT(sd, 0.1);  // no aliasing: every pixel near the mean
  // Close up (7 pixels a check), the checks are resolved: values near 0 and
  // 1 both appear.
  std::string close = rib(2.0);
  close.replace(close.find("[0 0  16 0  16 16  0 16]"), 24, "[0 0  1 0  1 1  0 1]");
  Rendered near = renderRib(close);
  float lo = 1, hi = 0;
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 32; ++x) lo = std::min(lo, near.px(x, y)[0]), hi = std::max(hi, near.px(x, y)[0]);
  EXPECT_LT(lo, 0.1f);
  EXPECT_GT(hi, 0.9f);
}

TEST(Textures, SrgbCheckerIsFilteredInLinearLight) {
  // An 8-bit sRGB checker of 0 and 255, minified: its mean in linear light
  // is 0.5 (filtering the encoded values first would give 0.5 encoded, 0.214
  // linear). The linear copy is made once, in the texture cache.
  std::string path = ::testing::TempDir() + "/spangle_srgb_checker.png";
  OIIO::ImageBuf buf(OIIO::ImageSpec(256, 256, 3, OIIO::TypeDesc::UINT8));
  float on[3] = {1, 1, 1}, off[3] = {0, 0, 0};
  OIIO::ImageBufAlgo::checker(buf, 8, 8, 1, on, off);
  ASSERT_TRUE(buf.write(path));
  std::string rib = "Format 32 32 1\nPixelSamples 2 2\nPixelFilter \"box\" 1 1\nProjection \"perspective\" \"fov\" 30\n"
                    "WorldBegin\nLightSource \"ambientlight\" 1\nSurface \"paintedplastic\" \"texturename\" \"" +
                    path +
                    "\" \"Ka\" 1 \"Kd\" 0 \"Ks\" 0\nTranslate 0 0 4\n"
                    "Polygon \"P\" [-1 -1 0  1 -1 0  1 1 0  -1 1 0] \"st\" [0 0  4 0  4 4  0 4]\nWorldEnd\n";
  Rendered r = renderRib(rib);
  double sum = 0;
  int n = 0;
  for (int y = 10; y < 22; ++y)
    for (int x = 10; x < 22; ++x) sum += r.px(x, y)[0], ++n;
  EXPECT_NEAR(sum / n, 0.5, 0.03);
}

TEST(Textures, FootprintsDoNotChangeWithShadingRate) {
  // A square filling a 32-pixel orthographic view with s and t running 0..1:
  // ds/dx = dt/dy = 1/32 a pixel, whatever the size of the micropolygons.
  // testfootprint shows (|ds/dx| + |ds/dy|) * 10 in red.
  auto footprint = [&](double rate) {
    Diagnostics diag;
    diag.setLevel(Diagnostics::Level::Quiet);
    PluginRegistry reg({kPlugins});
    Rendered out;
    RiBuilder ri(diag, reg, [&](Scene& s) {
      RenderSettings rs;
      out.result = renderFrame(s, rs, diag);
    });
    RibParser(ri).parseString("Format 32 32 1\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\nShadingRate " +
                                  std::to_string(rate) +
                                  "\nWorldBegin\nSurface \"testfootprint\" \"scale\" 10\nTranslate 0 0 5\n"
                                  "Polygon \"P\" [-1 1 0  1 1 0  1 -1 0  -1 -1 0] \"st\" [0 0  1 0  1 1  0 1]\nWorldEnd\n",
                              "f.rib");
    return out.px(16, 16)[0];
  };
  for (double rate : {0.25, 1.0, 16.0}) EXPECT_NEAR(footprint(rate), 10.0 / 32, 0.003) << "ShadingRate " << rate;
}

TEST(Textures, SrgbTexturesAreLinearisedAndMissingOnesAreReported) {
  // An 8-bit texture of value 128 is sRGB: linear 0.2158.
  std::string path = ::testing::TempDir() + "/spangle_grey.png";
  OIIO::ImageBuf buf(OIIO::ImageSpec(4, 4, 3, OIIO::TypeDesc::UINT8));
  float grey[3] = {128 / 255.f, 128 / 255.f, 128 / 255.f};
  OIIO::ImageBufAlgo::fill(buf, grey);
  buf.write(path);
  std::string rib = "Format 8 8 1\nPixelFilter \"box\" 1 1\nWorldBegin\nLightSource \"ambientlight\" 1\n"
                    "Surface \"paintedplastic\" \"texturename\" \"" +
                    path + "\" \"Ka\" 1 \"Kd\" 0 \"Ks\" 0\nTranslate 0 0 5\n"
                           "Polygon \"P\" [-9 -9 0  9 -9 0  9 9 0  -9 9 0]\nWorldEnd\n";
  Rendered r = renderRib(rib);
  EXPECT_NEAR(r.px(4, 4)[0], 0.2158f, 0.002f);
  // Missing: an error for the frame by default, naming what was searched ...
  std::string missing = rib;
  missing.replace(missing.find(path), path.size(), "no_such_texture.tx");
  try {
    renderRib(missing);
    ADD_FAILURE() << "expected an error";
  } catch (const RenderError& e) {
    EXPECT_NE(std::string(e.what()).find("no_such_texture.tx"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("searched"), std::string::npos) << e.what();
  }
  // ... or a warning and a visible magenta.
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  ShadingHost host(ColorManager::fromFile(""), diag, ShadingHost::Settings{false, {}, {}});
  Rendered m;
  RiBuilder ri(diag, PluginRegistry::standard(), [&](Scene& s) {
    RenderSettings rs;
    rs.host = &host;
    m.result = renderFrame(s, rs, diag);
  });
  RibParser(ri).parseString(missing, "m.rib");
  EXPECT_NEAR(m.px(4, 4)[0], 1.f, 1e-5f);
  EXPECT_NEAR(m.px(4, 4)[1], 0.f, 1e-5f);
  EXPECT_EQ(diag.count("missing texture no_such_texture.tx"), 1);
}

// Textures as data (issue 21): an 8-bit RGB height map of 128 displaces by
// 128/255 (its value), not by 0.216 (its value decoded as sRGB colour).
TEST(Textures, HeightMapsAreReadAsDataNotColour) {
  std::string path = ::testing::TempDir() + "/spangle_height128.png";
  OIIO::ImageBuf buf(OIIO::ImageSpec(4, 4, 3, OIIO::TypeDesc::UINT8));
  float grey[3] = {128 / 255.f, 128 / 255.f, 128 / 255.f};
  OIIO::ImageBufAlgo::fill(buf, grey);
  ASSERT_TRUE(buf.write(path));
  auto depth = [&](const std::string& displacement) {
    Rendered r = renderRib("Format 8 8 1\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\nWorldBegin\n"
                           "Attribute \"displacementbound\" \"sphere\" 1\n" + displacement +
                           "\nTranslate 0 0 5\nPolygon \"P\" [-9 9 0  9 9 0  9 -9 0  -9 -9 0]\nWorldEnd\n");
    return r.result.image.z[size_t(4) * 8 + 4];
  };
  const float flat = depth("");
  ASSERT_NEAR(flat, 5.f, 1e-4f);
  const float moved = std::abs(depth("Displacement \"bumpy\" \"Km\" 1 \"texturename\" \"" + path + "\"") - flat);
  EXPECT_NEAR(moved, 128 / 255.f, 2e-3f);
}

// ------------------------------------------------- shaders vs formulas

TEST(StandardShaders, PlasticHighlightPositionAndValue) {
  // Orthographic camera, a plane facing it, a distant light from the camera
  // direction: N = L = V everywhere, so plastic is exactly
  // Ka*ambient + Kd*Cs + Ks*1 (N.H = 1) wherever it is lit.
  std::string rib =
      "Format 16 16 1\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\nWorldBegin\n"
      "LightSource \"ambientlight\" 1 \"intensity\" 0.1\n"
      "LightSource \"distantlight\" 2 \"from\" [0 0 0] \"to\" [0 0 1]\n"
      "Color [0.5 0.25 1]\nSurface \"plastic\" \"Ks\" 0.3 \"Kd\" 0.6 \"Ka\" 1 \"roughness\" 0.2\n"
      "Translate 0 0 5\nPolygon \"P\" [-2 -2 0 2 -2 0 2 2 0 -2 2 0]\nWorldEnd\n";
  Rendered r = renderRib(rib);
  const float* p = r.px(8, 8);
  EXPECT_NEAR(p[0], 0.5f * (0.1f + 0.6f) + 0.3f, 1e-5f);
  EXPECT_NEAR(p[1], 0.25f * (0.1f + 0.6f) + 0.3f, 1e-5f);
  // A sphere lit from the camera: the highlight peaks where N faces the eye
  // (the centre for an orthographic camera), and it is Ks there (roughness
  // 0.4: exponent 20, broad enough for one pixel to average close to 1).
  Rendered s = renderRib(
      "Format 33 33 1\nPixelSamples 4 4\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\nWorldBegin\n"
      "LightSource \"distantlight\" 2 \"from\" [0 0 0] \"to\" [0 0 1]\nColor [0 0 0]\n"
      "Surface \"plastic\" \"Ks\" 1 \"roughness\" 0.4\nShadingInterpolation \"smooth\"\nShadingRate 0.25\n"
      "Translate 0 0 5\nSphere 0.9 -0.9 0.9 360\nWorldEnd\n");
  int bx = 0, by = 0;
  float best = -1;
  for (int y = 0; y < 33; ++y)
    for (int x = 0; x < 33; ++x)
      if (s.px(x, y)[0] > best) best = s.px(x, y)[0], bx = x, by = y;
  EXPECT_EQ(bx, 16);
  EXPECT_EQ(by, 16);
  EXPECT_NEAR(best, 1.f, 0.02f);
}

namespace {

/// plastic on a unit sphere seen by an orthographic camera (a [-1,1] screen
/// window, res x res): Cs (Ka ambient + Kd N.L) + Ks pow(N.H, exponent),
/// averaged over sub x sub points of each pixel; -1 near the limb.
std::vector<double> plasticSphere(int res, int sub, const V3d& L, double Ka, double Kd, double Ks, double exponent,
                                  double amb, double Cs) {
  std::vector<double> out(size_t(res) * size_t(res), -1.0);
  const V3d V(0, 0, -1), H = (L + V).normalized();
  for (int y = 0; y < res; ++y)
    for (int x = 0; x < res; ++x) {
      double sum = 0;
      bool ok = true;
      for (int j = 0; j < sub && ok; ++j)
        for (int i = 0; i < sub; ++i) {
          double sx = -1 + 2 * (x + (i + 0.5) / sub) / res, sy = 1 - 2 * (y + (j + 0.5) / sub) / res;
          double r2 = sx * sx + sy * sy;
          if (r2 > 0.8) {  // near the limb (N.V < 0.45): skip the pixel
            ok = false;
            break;
          }
          V3d N(sx, sy, -std::sqrt(1 - r2));
          sum += Cs * (Ka * amb + Kd * std::max(0.0, N.dot(L))) + Ks * std::pow(std::max(0.0, N.dot(H)), exponent);
        }
      if (ok) out[size_t(y) * size_t(res) + size_t(x)] = sum / (sub * sub);
    }
  return out;
}

double plasticError(const Rendered& r, const std::vector<double>& expect) {
  double worst = 0;
  for (int y = 0; y < r.height(); ++y)
    for (int x = 0; x < r.width(); ++x) {
      double e = expect[size_t(y) * size_t(r.width()) + size_t(x)];
      if (e < 0) continue;
      worst = std::max(worst, std::abs(r.px(x, y)[0] - e) / std::max(e, 0.05));
    }
  return worst;
}

}  // namespace

TEST(StandardShaders, PlasticSpecularUsesThePrmanExponent) {
  // specular() is pow(N.H, 8/roughness), as PRMan, BMRT and Aqsis render it.
  // Metric: max relative error (floor 0.05) over pixels away from the limb
  // against the formula evaluated here; tolerance 2%. The RISpec text's
  // 1/roughness fails it.
  const int res = 64;
  const double Ka = 0.5, Kd = 0.6, Ks = 0.7, rough = 0.2, amb = 0.1;
  const V3d L = V3d(-1, 1, -1.5).normalized();  // towards the light
  char rib[1024];
  std::snprintf(rib, sizeof rib,
                "Format %d %d 1\nPixelSamples 4 4\nPixelFilter \"box\" 1 1\nShadingRate 0.25\n"
                "Projection \"orthographic\"\nWorldBegin\nLightSource \"ambientlight\" 1 \"intensity\" %g\n"
                "LightSource \"distantlight\" 2 \"from\" [0 0 0] \"to\" [%.17g %.17g %.17g]\n"
                "ShadingInterpolation \"smooth\"\nColor [0.4 0.4 0.4]\n"
                "Surface \"plastic\" \"Ka\" %g \"Kd\" %g \"Ks\" %g \"roughness\" %g\n"
                "Translate 0 0 5\nSphere 1 -1 1 360\nWorldEnd\n",
                res, res, amb, -L.x, -L.y, -L.z, Ka, Kd, Ks, rough);
  Rendered r = renderRib(rib);
  double err = plasticError(r, plasticSphere(res, 4, L, Ka, Kd, Ks, 8 / rough, amb, 0.4));
  std::printf("plastic: max relative error %.3f%%\n", err * 100);
  EXPECT_LT(err, 0.02);
  double rispec = plasticError(r, plasticSphere(res, 4, L, Ka, Kd, Ks, 1 / rough, amb, 0.4));
  std::printf("plastic against the 1/roughness formula: %.1f%%\n", rispec * 100);
  EXPECT_GT(rispec, 0.02);
}

TEST(StandardShaders, MetalConstantAndSpotlightCone) {
  // metal = Os*Cs*(Ka*ambient + Ks*specular): with the light at the eye on
  // a facing plane, specular is 1.
  Rendered m = renderRib(
      "Format 8 8 1\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\nWorldBegin\n"
      "LightSource \"distantlight\" 1\nColor [0.8 0.4 0.2]\nSurface \"metal\" \"Ks\" 0.5 \"Ka\" 0\n"
      "Translate 0 0 5\nPolygon \"P\" [-2 -2 0 2 -2 0 2 2 0 -2 2 0]\nWorldEnd\n");
  EXPECT_NEAR(m.px(4, 4)[0], 0.4f, 1e-5f);
  EXPECT_NEAR(m.px(4, 4)[2], 0.1f, 1e-5f);
  // A spotlight of cone 10 degrees from the eye onto a plane at z = 5 (cos^2
  // beam, 1/d^2): lit inside the cone, dark outside it.
  Rendered s = renderRib(
      "Format 64 64 1\nPixelFilter \"box\" 1 1\nProjection \"perspective\" \"fov\" 60\nWorldBegin\n"
      "LightSource \"spotlight\" 1 \"intensity\" 25 \"coneangle\" 0.17453 \"conedeltaangle\" 0.01\n"
      "Surface \"matte\"\nTranslate 0 0 5\nPolygon \"P\" [-9 -9 0 9 -9 0 9 9 0 -9 9 0]\nWorldEnd\n");
  EXPECT_NEAR(s.px(32, 32)[0], 1.f, 0.02f);  // 25 / 5^2 at the centre, N.L = 1
  // tan(10 deg) * 5 = 0.88 units = 0.88 / (5 tan 30) * 32 px = 9.8 px from centre.
  EXPECT_GT(s.px(32 + 7, 32)[0], 0.5f);
  EXPECT_EQ(s.px(32 + 13, 32)[0], 0.f);
}

TEST(StandardShaders, ShinymetalReflectsTheEnvironmentAndGlassTransmits) {
  // A constant environment: every reflection direction sees (0.3, 0.6, 0.9).
  std::string env = ::testing::TempDir() + "/spangle_env.exr";
  OIIO::ImageBuf buf(OIIO::ImageSpec(64, 32, 3, OIIO::TypeDesc::FLOAT));
  float c[3] = {0.3f, 0.6f, 0.9f};
  OIIO::ImageBufAlgo::fill(buf, c);
  buf.write(env);
  Rendered s = renderRib("Format 16 16 1\nPixelFilter \"box\" 1 1\nProjection \"perspective\" \"fov\" 30\n"
                         "WorldBegin\nSurface \"shinymetal\" \"Ka\" 0 \"Ks\" 0 \"Kr\" 1 \"texturename\" \"" +
                         env + "\"\nTranslate 0 0 5\nSphere 1 -1 1 360\nWorldEnd\n");
  EXPECT_NEAR(s.px(8, 8)[0], 0.3f, 0.003f);
  EXPECT_NEAR(s.px(8, 8)[2], 0.9f, 0.009f);
  // Glass in front of a red wall, facing the camera: at normal incidence the
  // Fresnel reflectance is ((eta-1)/(eta+1))^2 = 0.04, so 96% of the wall
  // shows through (Kr 0, Ks 0, Ka 0: the glass adds no light of its own).
  Rendered g = renderRib(
      "Format 16 16 1\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\nWorldBegin\n"
      "AttributeBegin\nSurface \"glass\" \"Kr\" 0 \"Ks\" 0 \"Ka\" 0\nTranslate 0 0 4\n"
      "Polygon \"P\" [-2 -2 0 2 -2 0 2 2 0 -2 2 0]\nAttributeEnd\n"
      "Color [1 0 0]\nSurface \"constant\"\nTranslate 0 0 6\nPolygon \"P\" [-2 -2 0 2 -2 0 2 2 0 -2 2 0]\nWorldEnd\n");
  EXPECT_NEAR(g.px(8, 8)[0], 0.96f, 1e-4f);
  EXPECT_NEAR(g.px(8, 8)[3], 1.f, 1e-5f);
  EXPECT_GT(g.result.stats.fragments, 0u);
}

// ------------------------------------------------------------------ AOVs

namespace {
const SpParamDecl aovParams[] = {SPANGLE_OUTPUT_COLOR("diffusepart"), SPANGLE_OUTPUT_FLOAT("broken")};
int aovShade(SpGlobals* g) {
  spangle::sdk::Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    float* d = sh.out(0, i);
    d[0] = 0.25f, d[1] = 0.5f, d[2] = 1.f;
    *sh.out(1, i) = std::numeric_limits<float>::quiet_NaN();
    sh.Ci(i) = V3f(0.1f);
    sh.Oi(i) = V3f(1.f);
  }
  return 0;
}
SPANGLE_SURFACE(aovDesc, "aovtest", "writes output variables", aovParams, aovShade)
SPANGLE_PLUGIN_NAMED(aovQuery, "aov", &aovDesc)
}  // namespace

TEST(OutputVariables, ShaderOutputsAndStandardVariablesReachDisplays) {
  PluginRegistry reg(std::vector<std::string>{});
  reg.addStatic(aovQuery(), "test");
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  std::string body = "Format 16 16 1\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\nWorldBegin\n"
                     "Surface \"aovtest\"\nTranslate 0 0 5\nSphere 0.5 -0.5 0.5 360\nWorldEnd\n";
  Rendered r = renderWith(reg,
                          "Display \"a.exr\" \"openexr\" \"rgba\"\n"
                          "Display \"+d.exr\" \"openexr\" \"varying color diffusepart\"\n"
                          "Display \"+b.exr\" \"openexr\" \"varying float broken\"\n"
                          "Display \"+n.exr\" \"openexr\" \"N\"\n" + body,
                          diag);
  ASSERT_EQ(r.result.image.aov.size(), 3u);
  const float* d = &r.result.image.aov[0][(8 * 16 + 8) * 3];
  EXPECT_NEAR(d[0], 0.25f, 1e-6f);
  EXPECT_NEAR(d[2], 1.f, 1e-6f);
  EXPECT_EQ(r.result.image.aov[1][8 * 16 + 8], 0.f);  // NaN replaced at the shader boundary
  EXPECT_GT(r.result.stats.nan_by_shader["aovtest"], 0u);
  const float* n = &r.result.image.aov[2][(8 * 16 + 8) * 3];
  EXPECT_LT(n[2], -0.9f);  // near the centre the sphere faces the camera (filtered, not renormalised)
  EXPECT_EQ(r.result.image.aov[0][0], 0.f);  // nothing there
  // No display asks: no output-variable buffers at all.
  Rendered plain = renderWith(reg, body, diag);
  EXPECT_TRUE(plain.result.image.aov.empty());
}

TEST(Displacement, LumpySinMovesPointsByItsSines) {
  // |0.05 (sin 10x + sin 30y + sin 20z)| <= 0.15: within a 0.15 bound,
  // beyond a 0.05 one, and on a sphere of radius 1 it reaches well past half
  // of 0.15 somewhere.
  std::string base = "Format 32 32 1\nProjection \"perspective\" \"fov\" 40\nWorldBegin\nTranslate 0 0 5\n";
  auto scene = [&](const char* bound) {
    return base + "Attribute \"displacementbound\" \"sphere\" " + bound +
           "\nDisplacement \"lumpy_sin\"\nSphere 1 -1 1 360\nWorldEnd\n";
  };
  Diagnostics d;
  d.setLevel(Diagnostics::Level::Quiet);
  Rendered ok = renderRib(scene("0.15"), 1, &d);
  EXPECT_EQ(ok.result.stats.displacement_exceeded, 0u);
  EXPECT_LE(ok.result.stats.max_displacement_ratio, 1.0);
  EXPECT_GT(ok.result.stats.max_displacement_ratio, 0.6);
  Rendered over = renderRib(scene("0.05"), 1, &d);
  EXPECT_GT(over.result.stats.exceeded_by_shader["lumpy_sin"], 0u);
}
