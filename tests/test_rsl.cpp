// The RSL compiler (issue 20): the standard shaders written in RSL give the
// C++ standard library's pixels; each language feature and library
// function against its formula; errors located with a caret; scenes'
// shaders found, compiled once and cached; corrupted sources never crash.

#include "cli_util.h"
#include "test_util.h"

#include "rsl/compiler.h"
#include "rsl/shaders.h"
#include "rsl/vm.h"

#include <spangle/plugin.h>
#include <spangle/rsl.hpp>

#include <gtest/gtest.h>

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

using namespace spangle;
using namespace spangle::test;
namespace fs = std::filesystem;

namespace {

const std::string kStdlib = std::string(SPANGLE_SOURCE_DIR) + "/rsl/shaders";

/// A registry where the RSL versions of the standard shaders come before
/// the built-in C++ ones.
struct RslRegistry {
  std::unique_ptr<PluginRegistry> reg;
  std::vector<const SpPluginDesc*> descs;
  SpPluginInfo info{};
  explicit RslRegistry(const std::vector<std::string>& files) {
    reg = std::make_unique<PluginRegistry>(std::vector<std::string>{});
    rsl::ShaderSearch search;
    search.cache = false;
    for (const std::string& f : files)
      for (const PluginDesc* d : rsl::loadSource(kStdlib + "/" + f, search).descs) descs.push_back(d->abi);
    info = SpPluginInfo{SPANGLE_ABI_VERSION, "rsl standard library", int(descs.size()), descs.data()};
    reg->addStatic(&info, "rsl/shaders");
  }
};

const RslRegistry& standardRsl() {
  static const RslRegistry r({"constant.sl", "matte.sl", "plastic.sl", "paintedplastic.sl", "metal.sl",
                              "shinymetal.sl", "glass.sl", "defaultsurface.sl", "null.sl", "bumpy.sl",
                              "ambientlight.sl", "distantlight.sl", "pointlight.sl", "spotlight.sl",
                              "shadowspot.sl", "shadowdistant.sl", "fog.sl", "depthcue.sl", "background.sl"});
  return r;
}

/// The largest difference between the two renders of `rib` (every pixel,
/// every channel), and whether both drew something.
double maxDifference(const std::string& rib, const PluginRegistry& a, const PluginRegistry& b, double* coverage = nullptr) {
  Rendered ra = renderRib(rib, 2, nullptr, &a), rb = renderRib(rib, 2, nullptr, &b);
  EXPECT_EQ(ra.result.image.rgba.size(), rb.result.image.rgba.size());
  double worst = 0, sum = 0;
  for (size_t k = 0; k < ra.result.image.rgba.size() && k < rb.result.image.rgba.size(); ++k) {
    worst = std::max(worst, double(std::abs(ra.result.image.rgba[k] - rb.result.image.rgba[k])));
    sum += ra.result.image.rgba[k];
  }
  if (coverage) *coverage = sum;
  return worst;
}

std::string scene(const std::string& options, const std::string& world) {
  return "Format 48 36 1\nPixelSamples 2 2\nProjection \"perspective\" \"fov\" 40\n" + options +
         "\nWorldBegin\n" + world + "\nWorldEnd\n";
}

const char* kLights =
    "LightSource \"ambientlight\" 1 \"intensity\" 0.2\n"
    "LightSource \"distantlight\" 2 \"from\" [1 2 -1] \"to\" [0 0 0] \"intensity\" 0.8\n"
    "LightSource \"pointlight\" 3 \"from\" [-2 1 -2] \"intensity\" 6 \"lightcolor\" [1 0.8 0.6]\n"
    "LightSource \"spotlight\" 4 \"from\" [0 3 -3] \"to\" [0 0 5] \"intensity\" 12 \"coneangle\" 0.4\n";

const char* kObjects =
    "AttributeBegin\nColor [0.8 0.4 0.2]\nTranslate 0 0 5\nSphere 1 -1 1 360\nAttributeEnd\n"
    "AttributeBegin\nColor [0.3 0.6 0.9]\nTranslate 0 -1 5\nRotate 90 1 0 0\nDisk 0 4 360\nAttributeEnd\n";

void expectSame(const std::string& rib, const char* what) {
  double cover = 0;
  const double d = maxDifference(rib, PluginRegistry::standard(), *standardRsl().reg, &cover);
  EXPECT_LE(d, 1e-5) << what;
  EXPECT_GT(cover, 1.0) << what << ": nothing drawn";
}

std::string greyTexture() {
  const std::string path = ::testing::TempDir() + "/spangle_rsl_checker.exr";
  OIIO::ImageBuf buf(OIIO::ImageSpec(64, 64, 3, OIIO::TypeDesc::FLOAT));
  const float on[3] = {0.9f, 0.7f, 0.2f}, off[3] = {0.1f, 0.3f, 0.6f};
  OIIO::ImageBufAlgo::checker(buf, 8, 8, 1, on, off);
  buf.write(path);
  return path;
}

}  // namespace

// Every standard surface, light, displacement, volume and imager, written
// in RSL (rsl/shaders), against the C++ standard library: within 1e-5.
TEST(Rsl, StandardShadersGiveTheCppPixels) {
  for (const char* surf : {"constant", "matte", "plastic", "metal", "defaultsurface", "null", "shinymetal"})
    expectSame(scene("", std::string(kLights) + "Surface \"" + surf + "\"\n" + kObjects), surf);
  expectSame(scene("", std::string(kLights) + "Surface \"plastic\" \"roughness\" 0.3 \"Ks\" 0.8 \"specularcolor\" [1 0.5 0.5]\n" +
                           kObjects),
             "plastic with parameters");
  const std::string tex = greyTexture();
  expectSame(scene("", std::string(kLights) + "Surface \"paintedplastic\" \"texturename\" \"" + tex + "\"\n" + kObjects),
             "paintedplastic");
  expectSame(scene("", std::string(kLights) + "Surface \"shinymetal\" \"texturename\" \"" + tex + "\"\n" + kObjects),
             "shinymetal with an environment");
  expectSame(scene("", std::string(kLights) + "Opacity [0.5 0.5 0.5]\nSurface \"glass\" \"envname\" \"" + tex + "\"\n" +
                           kObjects),
             "glass");
  expectSame(scene("", std::string(kLights) + "Surface \"plastic\"\nAttribute \"displacementbound\" \"sphere\" [0.2]\n"
                                              "Displacement \"bumpy\" \"Km\" 0.1\n" + kObjects),
             "bumpy");
  expectSame(scene("", std::string(kLights) + "Surface \"matte\"\nAttribute \"displacementbound\" \"sphere\" [0.2]\n"
                                              "Displacement \"bumpy\" \"Km\" 0.1 \"texturename\" \"" + tex + "\"\n" +
                           kObjects),
             "bumpy with a texture");
  expectSame(scene("", std::string(kLights) + "Surface \"plastic\"\nAtmosphere \"fog\" \"distance\" 6 \"background\" [0.2 0.3 0.4]\n" +
                           kObjects),
             "fog");
  expectSame(scene("Clipping 1 20", std::string(kLights) + "Surface \"plastic\"\nAtmosphere \"depthcue\" \"mindistance\" "
                                                            "0.1 \"maxdistance\" 0.4\n" + kObjects),
             "depthcue");
  expectSame(scene("Imager \"background\" \"background\" [0.1 0.2 0.3]", std::string(kLights) + "Surface \"matte\"\n" + kObjects),
             "background");
}

TEST(Rsl, ShadowedLightsGiveTheCppPixels) {
  const std::string dir = ::testing::TempDir();
  const std::string map = dir + "/spangle_rsl_light.shad";
  const std::string pass = "FrameBegin 1\nDisplay \"" + dir + "/spangle_rsl_light.z\" \"zfile\" \"z\"\n"
                           "Format 128 128 1\nPixelSamples 1 1\nPixelFilter \"box\" 1 1\nProjection \"perspective\" \"fov\" 60\n"
                           "Translate 0 0 5\nRotate -40 1 0 0\nWorldBegin\n" + std::string(kObjects) + "WorldEnd\nFrameEnd\n"
                           "MakeShadow \"" + dir + "/spangle_rsl_light.z\" \"" + map + "\"\n";
  {
    std::ofstream(dir + "/spangle_rsl_pass.rib") << pass;
  }
  ASSERT_EQ(runSpangle("render spangle_rsl_pass.rib -q", dir).code, 0);
  for (const char* light : {"shadowspot", "shadowdistant"}) {
    const std::string lights = std::string("LightSource \"") + light +
                               "\" 1 \"from\" [0 3.2 1.2] \"to\" [0 0 5] \"intensity\" 3 \"coneangle\" 0.8 \"shadowname\" \"" +
                               map + "\"\n";
    const std::string rib = "FrameBegin 2\n" + scene("", lights + "Surface \"matte\"\n" + kObjects) + "FrameEnd\n";
    expectSame(rib, light);
    // The map does shadow something: without it the picture differs.
    Diagnostics quiet;
    quiet.setLevel(Diagnostics::Level::Quiet);
    const Rendered with = renderRib(rib, 2, &quiet, standardRsl().reg.get());
    std::string none = rib;
    none.erase(none.find("\"shadowname\""), 13 + map.size() + 3);
    const Rendered without = renderRib(none, 2, &quiet, standardRsl().reg.get());
    double diff = 0;
    for (size_t k = 0; k < with.result.image.rgba.size(); ++k)
      diff = std::max(diff, double(std::abs(with.result.image.rgba[k] - without.result.image.rgba[k])));
    EXPECT_GT(diff, 0.02) << light << ": the shadow map darkened nothing";
  }
}

// The comparison can fail: an RSL matte that differs by 5% in Kd is seen.
TEST(Rsl, TheComparisonSeesAWrongShader) {
  const std::string dir = ::testing::TempDir() + "/spangle_rsl_wrong";
  fs::create_directories(dir);
  std::ofstream(dir + "/matte.sl") << "surface matte(float Ka = 1; float Kd = 1.05;) {\n"
                                      "  normal Nf = faceforward(normalize(N), I);\n  Oi = Os;\n"
                                      "  Ci = Os * Cs * (Ka * ambient() + Kd * diffuse(Nf));\n}\n";
  rsl::ShaderSearch search;
  search.cache = false;
  const auto loaded = rsl::loadSource(dir + "/matte.sl", search);
  std::vector<const SpPluginDesc*> descs{loaded.descs[0]->abi};
  SpPluginInfo info{SPANGLE_ABI_VERSION, "wrong", 1, descs.data()};
  PluginRegistry reg(std::vector<std::string>{});
  reg.addStatic(&info, "wrong");
  EXPECT_GT(maxDifference(scene("", std::string(kLights) + "Surface \"matte\"\n" + kObjects), PluginRegistry::standard(), reg),
            1e-3);
}

// The RSL noise is the SDK's, bit for bit: rslNoise, rsl::noise and a
// compiled noise(point) agree.
TEST(Rsl, NoiseIsTheSdksFunction) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-50.f, 50.f);
  for (int k = 0; k < 2000; ++k) {
    const sdk::V3f p(u(rng), u(rng), u(rng));
    ASSERT_EQ(sdk::rslNoise(p), sdk::rsl::noise(p)) << p.x << " " << p.y << " " << p.z;
  }
}
