// The spangle command line end to end: exit codes, outputs and their
// metadata, malformed input (file:line:column, exit 2, no output written),
// and a regression test of the default scene against a stored reference.

#include "spangle_version.h"
#include "test_util.h"
#include "cli_util.h"

#include <gtest/gtest.h>

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <sys/wait.h>

using namespace spangle;
using namespace spangle::test;
namespace fs = std::filesystem;

TEST(Cli, VersionAndUsage) {
  CliRun v = runSpangle("--version");
  EXPECT_EQ(v.code, 0);
  EXPECT_EQ(runSpangle("").code, 2);              // a subcommand is required
  EXPECT_EQ(runSpangle("render").code, 2);        // a scene is required
  EXPECT_EQ(runSpangle("render --bogus x.rib").code, 2);
  EXPECT_EQ(runSpangle("render /no/such/file.rib").code, 2);
}

TEST(Cli, RenderWritesExrWithMetadataPngAndStats) {
  TempDir d;
  d.write("s.rib",
          "Format 40 30 1\nPixelSamples 2 2\nProjection \"perspective\" \"fov\" 40\nTranslate 0 0 4\n"
          "WorldBegin\nLightSource \"distantlight\" 1\nSurface \"matte\"\nSphere 1 -1 1 360\nWorldEnd\n");
  CliRun r = runSpangle("render " + d / "s.rib" + " -o " + d / "out.exr" + " --preview " + d / "out.png" + " --stats " +
                  d / "stats.json" + " --threads 2 -q");
  ASSERT_EQ(r.code, 0) << r.err;
  OIIO::ImageBuf exr(d / "out.exr");
  ASSERT_TRUE(exr.read()) << exr.geterror();
  const OIIO::ImageSpec& spec = exr.spec();
  EXPECT_EQ(spec.width, 40);
  EXPECT_EQ(spec.nchannels, 4);
  EXPECT_EQ(spec.format, OIIO::TypeDesc::HALF);
  EXPECT_EQ(spec.channelnames[3], "A");
  EXPECT_NE(spec.find_attribute("chromaticities"), nullptr);
  EXPECT_NE(spec.find_attribute("worldToCamera"), nullptr);
  EXPECT_EQ(spec.get_string_attribute("spangle:colorSpace"), "lin_rec709");
  EXPECT_EQ(spec.get_string_attribute("spangle:version"), std::string(kVersion));
  OIIO::ImageBuf png(d / "out.png");
  ASSERT_TRUE(png.read());
  EXPECT_EQ(png.spec().format, OIIO::TypeDesc::UINT8);
  // The sphere's centre is lit, the corner is empty.
  float c[4], e[4];
  exr.getpixel(20, 15, c);
  exr.getpixel(0, 0, e);
  EXPECT_GT(c[3], 0.99f);
  EXPECT_EQ(e[3], 0.f);
  std::ifstream js(d / "stats.json");
  std::stringstream ss;
  ss << js.rdbuf();
  EXPECT_NE(ss.str().find("\"micropolygons\""), std::string::npos);
  EXPECT_NE(ss.str().find("\"peak_bucket_bytes\""), std::string::npos);
  // Nothing but our outputs in the directory: no temporary files left.
  int files = 0;
  for (auto& f : fs::directory_iterator(d.path)) {
    ++files;
    EXPECT_EQ(f.path().filename().string().find(".tmp"), std::string::npos) << f.path();
  }
  EXPECT_EQ(files, 4);
}

TEST(OutputMetadata, ChromaticitiesComeFromTheWorkingSpace) {
  // The shipped config: linear Rec.709. A config whose scene_linear is
  // ACEScg: AP1's primaries and D60 white. A config whose working space has
  // a name nobody knows but is ACEScg by its transform: measured through the
  // config's linear Rec.709 space (AP1 primaries, the config's adapted white).
  TempDir d;
  d.write("s.rib", "Format 8 8 1\nWorldBegin\nSphere 1 -1 1 360\nWorldEnd\n");
  std::string shipped;
  {
    std::ifstream in(sourceDir() + "/shading/ocio/config.ocio");
    std::stringstream ss;
    ss << in.rdbuf();
    shipped = ss.str();
  }
  int run = 0;
  auto chroma = [&](const std::string& ocio) {
    // A new file each time: OIIO's image cache would return the first one.
    const std::string out = d / ("c" + std::to_string(run++) + ".exr");
    std::string cmd = (ocio.empty() ? "" : "OCIO=" + ocio + " ") + SPANGLE_BINARY + " render " + d / "s.rib" + " -o " +
                      out + " -q";
    EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
    OIIO::ImageBuf exr(out);
    EXPECT_TRUE(exr.read());
    std::array<float, 8> c{};
    const OIIO::ParamValue* p = exr.spec().find_attribute("chromaticities");
    if (p) std::copy((const float*)p->data(), (const float*)p->data() + 8, c.begin());
    return c;
  };
  auto near = [](const std::array<float, 8>& a, const std::array<float, 8>& b, float tol) {
    for (int i = 0; i < 8; ++i)
      if (std::abs(a[i] - b[i]) > tol) return false;
    return true;
  };
  const std::array<float, 8> rec709{0.64f, 0.33f, 0.30f, 0.60f, 0.15f, 0.06f, 0.3127f, 0.3290f};
  const std::array<float, 8> ap1{0.713f, 0.293f, 0.165f, 0.830f, 0.128f, 0.044f, 0.32168f, 0.33767f};
  EXPECT_TRUE(near(chroma(""), rec709, 1e-5f));
  std::string aces = shipped;
  aces.replace(aces.find("  scene_linear: lin_rec709"), 26, "  scene_linear: acescg");
  d.write("aces.ocio", aces);
  EXPECT_TRUE(near(chroma(d / "aces.ocio"), ap1, 1e-5f));
  std::string renamed = aces;
  renamed.replace(renamed.find("aliases: [ACEScg, lin_ap1]"), 26, "aliases: [studio_linear]");
  renamed.replace(renamed.find("name: acescg"), 12, "name: studio");
  renamed.replace(renamed.find("  scene_linear: acescg"), 22, "  scene_linear: studio");
  d.write("studio.ocio", renamed);
  auto measured = chroma(d / "studio.ocio");
  // The config's ACEScg transform adapts D60 to D65 (Bradford), so the
  // measured primaries are AP1's adapted ones: computed here from AP1's xy
  // and the Bradford matrix.
  std::array<float, 8> ap1d65{};
  {
    auto XYZ = [](double x, double y) { return std::array<double, 3>{x / y, 1.0, (1 - x - y) / y}; };
    const double B[3][3] = {{0.8951, 0.2664, -0.1614}, {-0.7502, 1.7135, 0.0367}, {0.0389, -0.0685, 1.0296}};
    const double Bi[3][3] = {{0.9869929, -0.1470543, 0.1599627}, {0.4323053, 0.5183603, 0.0492912},
                             {-0.0085287, 0.0400428, 0.9684867}};
    auto mul = [](const double M[3][3], const std::array<double, 3>& v) {
      return std::array<double, 3>{M[0][0] * v[0] + M[0][1] * v[1] + M[0][2] * v[2],
                                   M[1][0] * v[0] + M[1][1] * v[1] + M[1][2] * v[2],
                                   M[2][0] * v[0] + M[2][1] * v[1] + M[2][2] * v[2]};
    };
    auto ws = mul(B, XYZ(0.32168, 0.33767)), wd = mul(B, XYZ(0.3127, 0.3290));
    for (int k = 0; k < 3; ++k) {
      auto c = mul(B, XYZ(ap1[size_t(2 * k)], ap1[size_t(2 * k + 1)]));
      for (int i = 0; i < 3; ++i) c[size_t(i)] *= wd[size_t(i)] / ws[size_t(i)];
      auto X = mul(Bi, c);
      double sum = X[0] + X[1] + X[2];
      ap1d65[size_t(2 * k)] = float(X[0] / sum), ap1d65[size_t(2 * k + 1)] = float(X[1] / sum);
    }
    ap1d65[6] = 0.3127f, ap1d65[7] = 0.3290f;
  }
  std::string got;
  for (float v : measured) got += std::to_string(v) + " ";
  EXPECT_TRUE(near(measured, ap1d65, 0.003f)) << got;
  EXPECT_FALSE(near(measured, rec709, 0.003f));
}

TEST(OutputMetadata, CropIsTheDataWindowAndWorldToScreenProjects) {
  TempDir d;
  d.write("s.rib", "Format 40 30 1\nPixelSamples 2 2\nProjection \"perspective\" \"fov\" 40\nTranslate 0 0 4\n"
                   "WorldBegin\nSurface \"constant\"\nSphere 1 -1 1 360\nWorldEnd\n");
  CliRun r = runSpangle("render " + d / "s.rib" + " -o " + d / "crop.exr" + " --crop 0.25 0.75 0.5 1 -q");
  ASSERT_EQ(r.code, 0) << r.err;
  OIIO::ImageBuf exr(d / "crop.exr");
  ASSERT_TRUE(exr.read());
  const OIIO::ImageSpec& spec = exr.spec();
  // The crop: x 10..30, y 15..30 of the 40 x 30 display window.
  EXPECT_EQ(spec.x, 10);
  EXPECT_EQ(spec.y, 15);
  EXPECT_EQ(spec.width, 20);
  EXPECT_EQ(spec.height, 15);
  EXPECT_EQ(spec.full_width, 40);
  EXPECT_EQ(spec.full_height, 30);
  float px[4];
  exr.getpixel(20, 15, px);  // the sphere's centre, in display coordinates
  EXPECT_GT(px[3], 0.99f);
  // worldToScreen: a homogeneous projection. The world point (1, 0.5, 0) is
  // camera (1, 0.5, 4): screen x = 1 / (4 tan 20deg), y = 0.5 / (4 tan 20deg).
  const OIIO::ParamValue* m = spec.find_attribute("worldToScreen");
  ASSERT_NE(m, nullptr);
  const float* M = (const float*)m->data();
  const double p[4] = {1, 0.5, 0, 1};
  double q[4] = {0, 0, 0, 0};
  for (int c = 0; c < 4; ++c)
    for (int k = 0; k < 4; ++k) q[c] += p[k] * M[k * 4 + c];
  const double t = std::tan(20 * 3.14159265358979323846 / 180);
  EXPECT_NEAR(q[0] / q[3], 1 / (4 * t), 1e-5);
  EXPECT_NEAR(q[1] / q[3], 0.5 / (4 * t), 1e-5);
  EXPECT_GE(q[2] / q[3], 0.0);
  EXPECT_LE(q[2] / q[3], 1.0);
  // A point twice as far projects half as far from the centre: a true
  // projection, not an affine map.
  const double p2[4] = {2, 1, 4, 1};
  double q2[4] = {0, 0, 0, 0};
  for (int c = 0; c < 4; ++c)
    for (int k = 0; k < 4; ++k) q2[c] += p2[k] * M[k * 4 + c];
  EXPECT_NEAR(q2[0] / q2[3], 1 / (4 * t), 1e-5);
}

TEST(Cli, DisplayParametersReachTheDriver) {
  TempDir d;
  d.write("s.rib", "Display \"" + d / "piz.exr" + "\" \"openexr\" \"rgba\" \"string compression\" \"piz\" "
                   "\"string type\" \"float\"\nFormat 8 8 1\nWorldBegin\nSphere 1 -1 1 360\nWorldEnd\n");
  CliRun r = runSpangle("render " + d / "s.rib" + " -q");
  ASSERT_EQ(r.code, 0) << r.err;
  OIIO::ImageBuf exr(d / "piz.exr");
  ASSERT_TRUE(exr.read()) << exr.geterror();
  EXPECT_EQ(exr.spec().get_string_attribute("compression"), "piz");
  EXPECT_EQ(exr.spec().format, OIIO::TypeDesc::FLOAT);
}

TEST(Cli, MalformedSceneExitsTwoWithLocationAndWritesNothing) {
  TempDir d;
  // Frame 1 is fine; the error is later in the file: still no image at all.
  d.write("bad.rib",
          "Display \"img.exr\" \"openexr\" \"rgba\"\nFormat 16 16 1\nFrameBegin 1\nWorldBegin\n"
          "Sphere 1 -1 1 360\nWorldEnd\nFrameEnd\nFrameBegin 2\nWorldBegin\n  Sphere 1 -1 [1 360\nWorldEnd\n");
  CliRun r = runSpangle("render " + d / "bad.rib" + " -o " + d / "out.exr" + " -q");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("bad.rib:10:"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(d / "out.exr"));
  EXPECT_FALSE(fs::exists(d / "out.0001.exr"));
  // An existing output is never clobbered by a failed render.
  d.write("out.exr", "precious");
  r = runSpangle("render " + d / "bad.rib" + " -o " + d / "out.exr" + " -q");
  EXPECT_EQ(r.code, 2);
  std::ifstream in(d / "out.exr");
  std::string content;
  in >> content;
  EXPECT_EQ(content, "precious");
}

TEST(Cli, UnwritableOutputIsRenderFailure) {
  TempDir d;
  d.write("s.rib", "Format 8 8 1\nWorldBegin\nSphere 1 -1 1 360\nWorldEnd\n");
  CliRun r = runSpangle("render " + d / "s.rib" + " -o /nonexistent-dir/x.exr -q");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("/nonexistent-dir/x.exr"), std::string::npos) << r.err;
}

TEST(Cli, InfoSummarizesScene) {
  TempDir d;
  d.write("s.rib",
          "Format 32 16 1\nPixelSamples 3 3\nFrameBegin 5\nWorldBegin\nSurface \"plastic\"\nSphere 1 -1 1 360\n"
          "Sphere 1 -1 1 360\nLightSource \"pointlight\" 1\nPolygon \"P\" [0 0 0 1 0 0 1 1 0]\nWorldEnd\nFrameEnd\n");
  std::string cmd = std::string(SPANGLE_BINARY) + " info --json " + d / "s.rib";
  FILE* p = popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  std::string out;
  std::array<char, 4096> buf;
  while (size_t n = fread(buf.data(), 1, buf.size(), p)) out.append(buf.data(), n);
  EXPECT_EQ(WEXITSTATUS(pclose(p)), 0);
  EXPECT_NE(out.find("\"Sphere\": 2"), std::string::npos) << out;
  EXPECT_NE(out.find("\"Polygon\": 1"), std::string::npos) << out;
  EXPECT_NE(out.find("surface plastic"), std::string::npos) << out;
  EXPECT_NE(out.find("light pointlight"), std::string::npos) << out;
  EXPECT_NE(out.find("\"frame\": 5"), std::string::npos) << out;
}

namespace {

/// Regression metric: OIIO's compare over RGBA. Pass: RMS <= 0.002 and no
/// more than 0.1% of pixels differing by more than 0.02.
/// Regression metric: every pixel and channel within 0.01 of the reference
/// (a bound per pixel, not an average that one bad region can hide in).
bool matchesReference(const OIIO::ImageBuf& img, const OIIO::ImageBuf& ref, std::string* why) {
  auto cmp = OIIO::ImageBufAlgo::compare(img, ref, 0.01f, 0.01f);
  *why = "max " + std::to_string(cmp.maxerror) + " at (" + std::to_string(cmp.maxx) + ", " + std::to_string(cmp.maxy) +
         "), " + std::to_string(cmp.nfail) + " pixels over 0.01, rms " + std::to_string(cmp.rms_error);
  return !cmp.error && cmp.nfail == 0;
}

OIIO::ImageBuf toBuf(const FrameBuffer& fb) {
  OIIO::ImageBuf b(OIIO::ImageSpec(fb.width, fb.height, 4, OIIO::TypeDesc::FLOAT));
  b.set_pixels(OIIO::ROI(0, fb.width, 0, fb.height, 0, 1, 0, 4), OIIO::TypeDesc::FLOAT, fb.rgba.data());
  return b;
}

std::string readFile(const std::string& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

TEST(RegressionImage, DefaultSceneMatchesReference) {
  const std::string refPath = sourceDir() + "/tests/images/default.exr";
  std::string rib = readFile(sourceDir() + "/scenes/default.rib");
  Rendered r = renderRib(rib);
  OIIO::ImageBuf img = toBuf(r.result.image);
  if (std::getenv("SPANGLE_UPDATE_REFERENCES")) {
    img.write(refPath, OIIO::TypeDesc::HALF);
    GTEST_SKIP() << "reference updated: " << refPath;
  }
  OIIO::ImageBuf ref(refPath);
  ASSERT_TRUE(ref.read(0, 0, true, OIIO::TypeDesc::FLOAT)) << ref.geterror();
  std::string why;
  EXPECT_TRUE(matchesReference(img, ref, &why)) << why;
  // The metric fails on a wrong image: the distant light 10% brighter.
  std::string brighter = rib;
  brighter.replace(brighter.find("\"intensity\" 0.9"), 15, "\"intensity\" 1.0");
  Rendered w = renderRib(brighter);
  EXPECT_FALSE(matchesReference(toBuf(w.result.image), ref, &why)) << why;
}

namespace {
/// An image's pixels as floats in [0, 1] (integers divided by their maximum), its format, its type.
struct Pixels {
  std::vector<float> v;
  std::string format;
  OIIO::TypeDesc type;
  int nch = 0;
};
Pixels readPixels(const fs::path& p) {
  // The stored values: unassociated alpha is not multiplied in on reading.
  OIIO::ImageSpec config;
  config.attribute("oiio:UnassociatedAlpha", 1);
  OIIO::ImageBuf b(p.string(), 0, 0, nullptr, &config);
  EXPECT_TRUE(b.read()) << p << ": " << b.geterror();
  Pixels out;
  out.format = b.file_format_name();
  out.type = b.spec().format;
  out.nch = b.spec().nchannels;
  out.v.resize(size_t(b.spec().image_pixels()) * size_t(out.nch));
  b.get_pixels(b.roi(), OIIO::TypeDesc::FLOAT, out.v.data());
  return out;
}
}  // namespace

// PRMan's and Aqsis's TIFF: the scene's name kept ("file" writes TIFF, as
// theirs do), the rendered values quantized as Quantize says (8 bits by
// default, within one step of the linear values, dithered), 16 bits or
// float when asked; the display view (as the PNG preview) when asked.
TEST(Cli, TiffDisplaysAreTheQuantizedValuesAsPRManWrites) {
  TempDir d;
  const std::string body = "Format 32 24 1\nProjection \"perspective\" \"fov\" [40]\nTranslate 0 0 4\nWorldBegin\n"
                           "LightSource \"distantlight\" 1\nSurface \"plastic\"\nSphere 1 -1 1 360\nWorldEnd\n";
  const std::string exr = "Display \"+lin.exr\" \"openexr\" \"rgba\" \"string type\" \"float\"\n";
  d.write("t.rib", "Display \"t.tif\" \"file\" \"rgba\"\n" + exr + body);
  CliRun r = runSpangle("render t.rib --preview t.png", d.str());
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_FALSE(fs::exists(d.path / "t.exr"));
  EXPECT_EQ(r.err.find("display name extension"), std::string::npos) << r.err;
  const Pixels tif = readPixels(d.path / "t.tif"), lin = readPixels(d.path / "lin.exr"),
               png = readPixels(d.path / "t.png");
  EXPECT_EQ(tif.format, "tiff");
  EXPECT_EQ(tif.type, OIIO::TypeDesc::UINT8);
  ASSERT_EQ(tif.v.size(), lin.v.size());
  double sum = 0, worst = 0, bias = 0;
  for (size_t i = 0; i < tif.v.size(); ++i) {
    const double want = std::clamp(double(lin.v[i]), 0.0, 1.0) * 255, got = double(tif.v[i]) * 255;
    worst = std::max(worst, std::abs(got - want));
    bias += got - want;
    sum += tif.v[i];
  }
  EXPECT_LE(worst, 1.0 + 1e-3) << "8-bit values more than a step from the linear ones";
  EXPECT_LT(std::abs(bias / double(tif.v.size())), 0.1) << "the dither is not centred";
  EXPECT_GT(sum, 10);
  EXPECT_NE(tif.v, png.v) << "the TIFF is the display view, not the values";
  // The same bits at any thread count (the dither is a function of the pixel).
  ASSERT_EQ(runSpangle("render t.rib -q --reproducible --threads 1", d.str()).code, 0);
  const std::string one = slurp(d.path / "t.tif");
  ASSERT_EQ(runSpangle("render t.rib -q --reproducible --threads 2", d.str()).code, 0);
  EXPECT_EQ(one, slurp(d.path / "t.tif"));
  // The display view: --tiff-view, or the display's "view".
  ASSERT_EQ(runSpangle("render t.rib -q --preview t.png --tiff-view", d.str()).code, 0);
  EXPECT_EQ(readPixels(d.path / "t.tif").v, readPixels(d.path / "t.png").v);
  d.write("v.rib", "Display \"v.tif\" \"tiff\" \"rgba\" \"string view\" \"display\"\n" + body);
  ASSERT_EQ(runSpangle("render v.rib -q --preview v.png", d.str()).code, 0);
  EXPECT_EQ(readPixels(d.path / "v.tif").v, readPixels(d.path / "v.png").v);
  // Quantize: 16 bits, and float (one 0: the values themselves).
  d.write("q16.rib", "Quantize \"rgba\" 65535 0 65535 0.5\nDisplay \"q.tif\" \"tiff\" \"rgba\"\n" + exr + body);
  ASSERT_EQ(runSpangle("render q16.rib -q", d.str()).code, 0);
  const Pixels q16 = readPixels(d.path / "q.tif"), lin16 = readPixels(d.path / "lin.exr");
  EXPECT_EQ(q16.type, OIIO::TypeDesc::UINT16);
  for (size_t i = 0; i < q16.v.size(); ++i)
    ASSERT_LE(std::abs(double(q16.v[i]) - std::clamp(double(lin16.v[i]), 0.0, 1.0)) * 65535, 1.0 + 1e-3) << i;
  d.write("qf.rib", "Quantize \"rgba\" 0 0 0 0\nDisplay \"f.tif\" \"file\" \"rgb\"\n" + exr + body);
  ASSERT_EQ(runSpangle("render qf.rib -q", d.str()).code, 0);
  const Pixels qf = readPixels(d.path / "f.tif"), linf = readPixels(d.path / "lin.exr");
  EXPECT_EQ(qf.type, OIIO::TypeDesc::FLOAT);
  ASSERT_EQ(qf.nch, 3);  // the mode's channels
  for (size_t p = 0; p < qf.v.size() / 3; ++p)
    for (int c = 0; c < 3; ++c) ASSERT_EQ(qf.v[p * 3 + size_t(c)], linf.v[p * 4 + size_t(c)]) << p;
  // "file" by the name's extension; a driver whose format the name
  // contradicts keeps the name and says so.
  d.write("e.rib", "Display \"e.exr\" \"file\" \"rgba\"\nDisplay \"+e.png\" \"file\" \"rgba\"\n"
                   "Display \"+o.tif\" \"openexr\" \"rgba\"\n" + body);
  CliRun e = runSpangle("render e.rib", d.str());
  ASSERT_EQ(e.code, 0) << e.err;
  EXPECT_EQ(readPixels(d.path / "e.exr").format, "openexr");
  EXPECT_EQ(readPixels(d.path / "e.png").format, "png");
  EXPECT_EQ(readPixels(d.path / "o.tif").format, "openexr");
  EXPECT_NE(e.err.find("display \"o.tif\" (driver \"openexr\") holds OpenEXR data, not TIFF as its name says"),
            std::string::npos)
      << e.err;
}

// A display's "quantize" [zero one min max] (PRMan's): an output variable
// (N in [-1, 1]) into 8 bits around 128.
TEST(Cli, TiffQuantizeOfAVariableHasItsZero) {
  TempDir d;
  d.write("n.rib", "Display \"n.tif\" \"file\" \"N\" \"quantize\" [128 255 0 255] \"dither\" [0]\n"
                   "Display \"+n.exr\" \"openexr\" \"N\" \"string type\" \"float\"\n"
                   "Format 32 24 1\nProjection \"perspective\" \"fov\" [40]\nTranslate 0 0 4\nWorldBegin\n"
                   "Surface \"matte\"\nSphere 1 -1 1 360\nWorldEnd\n");
  CliRun r = runSpangle("render n.rib", d.str());
  ASSERT_EQ(r.code, 0) << r.err;
  const Pixels t = readPixels(d.path / "n.tif"), n = readPixels(d.path / "n.exr");
  ASSERT_EQ(t.nch, 3);
  ASSERT_EQ(t.v.size(), n.v.size());
  int lit = 0;
  for (size_t i = 0; i < t.v.size(); ++i) {
    const double want = std::clamp(std::round(128 + double(n.v[i]) * 127), 0.0, 255.0);
    ASSERT_NEAR(double(t.v[i]) * 255, want, 1e-3) << i;
    lit += n.v[i] != 0;
  }
  EXPECT_GT(lit, 100);
}

TEST(Cli, ExposureScalesAndCurvesTheColourNotTheAlpha) {
  const fs::path d = fs::path(::testing::TempDir()) / "spangle_exposure";
  fs::remove_all(d);
  fs::create_directories(d);
  const std::string body = "Format 16 12 1\nProjection \"perspective\" \"fov\" [40]\nTranslate 0 0 4\nWorldBegin\n"
                           "Surface \"matte\"\nLightSource \"ambientlight\" 1 \"intensity\" [0.3]\nSphere 1 -1 1 360\nWorldEnd\n";
  std::ofstream(d / "plain.rib") << body;
  std::ofstream(d / "exposed.rib") << "Exposure 2 2\n" << body;
  ASSERT_EQ(std::system(("cd '" + d.string() + "' && " + SPANGLE_BINARY + " render plain.rib -q && " + SPANGLE_BINARY +
                         " render exposed.rib -q").c_str()),
            0);
  OIIO::ImageBuf a((d / "plain.exr").string()), b((d / "exposed.exr").string());
  std::vector<float> pa(16 * 12 * 4), pb(pa.size());
  a.get_pixels(a.roi(), OIIO::TypeDesc::FLOAT, pa.data());
  b.get_pixels(b.roi(), OIIO::TypeDesc::FLOAT, pb.data());
  int checked = 0;
  for (size_t i = 0; i < pa.size(); ++i) {
    const bool alpha = i % 4 == 3;
    const float want = alpha ? pa[i] : std::sqrt(2 * pa[i]);  // (gain v)^(1/gamma)
    EXPECT_NEAR(pb[i], want, 2e-3f * std::max(1.f, want)) << i;  // half-float files
    checked += !alpha && pa[i] > 0.05f;
  }
  EXPECT_GT(checked, 20);
}

TEST(Determinism, WideShadingGivesTheBaselineBits) {
  // The shaders' AVX2 build (sdk::wide, taken where the CPU has AVX2) and
  // their baseline build give the same image bit for bit: every standard
  // light kind, surfaces lit and unlit, a displacement, translucency and an
  // atmosphere, on both sides of each grid's 8-wide loops (grid sizes not a
  // multiple of 8).
  TempDir d;
  d.write("wide.rib",
          "Display \"wide.exr\" \"openexr\" \"rgba\"\nFormat 96 72 1\nPixelSamples 2 2\n"
          "Projection \"perspective\" \"fov\" [40]\nTranslate 0 0 9\nRotate -20 1 0 0\nWorldBegin\n"
          "LightSource \"ambientlight\" 1 \"intensity\" [0.1]\n"
          "LightSource \"distantlight\" 2 \"from\" [-1 2 -3] \"to\" [0 0 0]\n"
          "LightSource \"pointlight\" 3 \"from\" [2 2 -2] \"intensity\" [6]\n"
          "LightSource \"spotlight\" 4 \"from\" [0 4 -2] \"to\" [0 0 0] \"intensity\" [12]\n"
          "Atmosphere \"fog\" \"distance\" [30]\n"
          "AttributeBegin Translate -2.5 1 0 Surface \"plastic\" \"roughness\" [0.07] Sphere 1 -1 1 360 AttributeEnd\n"
          "AttributeBegin Translate 0 1 0 Color [0.2 0.5 0.9] Surface \"matte\" Sphere 1 -1 1 360 AttributeEnd\n"
          "AttributeBegin Translate 2.5 1 0 Surface \"metal\" Sphere 1 -1 1 360 AttributeEnd\n"
          "AttributeBegin Translate -2.5 -1.5 0 Attribute \"displacementbound\" \"sphere\" [0.2] "
          "Displacement \"dented\" \"Km\" [0.3] Surface \"plastic\" Sphere 1 -1 1 360 AttributeEnd\n"
          "AttributeBegin Translate 0 -1.5 0 Surface \"wood2\" Sphere 1 -1 1 360 AttributeEnd\n"
          "AttributeBegin Translate 2.5 -1.5 -1.5 Opacity [0.4 0.5 0.6] Surface \"glass\" Sphere 1 -1 1 360 "
          "AttributeEnd\n"
          "AttributeBegin Translate 2.5 -1.5 1 Surface \"microscope\" Cylinder 0.8 -1 1 300 AttributeEnd\n"
          "WorldEnd\n");
  auto render = [&](const char* isa, const std::string& out) {
    const std::string cmd = "cd '" + d.path.string() + "' && SPANGLE_ISA=" + isa + " " + SPANGLE_BINARY +
                            " render wide.rib -q -o " + out + " --stats " + out + ".json";
    EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
    std::ifstream in(d / (out + ".json"));
    return nlohmann::json::parse(in, nullptr, false).value("shading_isa", std::string("?"));
  };
  const std::string wideIsa = render("any", "a.exr"), baseIsa = render("baseline", "b.exr");
  EXPECT_EQ(baseIsa, "baseline");
  __builtin_cpu_init();
  const bool avx2 = __builtin_cpu_supports("avx2");
  if (!avx2) std::printf("this CPU has no AVX2: both renders take the baseline build\n");
  EXPECT_EQ(wideIsa, avx2 ? "avx2" : "baseline");
  auto pixels = [&](const std::string& f) {
    OIIO::ImageBuf b(d / f);
    std::vector<float> px(size_t(b.spec().width) * size_t(b.spec().height) * size_t(b.spec().nchannels));
    b.get_pixels(b.roi(), OIIO::TypeDesc::FLOAT, px.data());
    return px;
  };
  const std::vector<float> a = pixels("a.exr"), b = pixels("b.exr");
  ASSERT_EQ(a.size(), size_t(96 * 72 * 4));
  ASSERT_EQ(a.size(), b.size());
  size_t differ = 0, lit = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    differ += std::memcmp(&a[i], &b[i], sizeof(float)) != 0;
    lit += i % 4 != 3 && a[i] > 0.01f;
  }
  EXPECT_EQ(differ, 0u) << "channels that differ between the AVX2 and baseline builds";
  EXPECT_GT(lit, size_t(96 * 72));  // the objects are there and lit
  // The same comparison sees one light's change (what a wrong build would be).
  std::string rib;
  {
    std::ifstream in(d / "wide.rib");
    std::stringstream ss;
    ss << in.rdbuf();
    rib = ss.str();
  }
  rib.replace(rib.find("[6]"), 3, "[6.05]");
  d.write("wide.rib", rib);
  render("baseline", "c.exr");
  const std::vector<float> c = pixels("c.exr");
  size_t changed = 0;
  for (size_t i = 0; i < a.size(); ++i) changed += std::memcmp(&a[i], &c[i], sizeof(float)) != 0;
  EXPECT_GT(changed, 1000u);
}

TEST(Cli, PreviewOfADepthOnlySceneSaysNothingWasWritten) {
  // A scene whose only display is a depth pass (zfile) keeps its own name:
  // --preview and -o, which name an image, cannot apply, and the user is
  // told rather than left looking for a file that never comes.
  TempDir d;
  d.write("z.rib", "Display \"" + d / "depth.tif" +
                       "\" \"zfile\" \"z\"\nFormat 32 24 1\nProjection \"perspective\" \"fov\" [40]\n"
                       "WorldBegin\nTranslate 0 0 5\nSphere 1 -1 1 360\nWorldEnd\n");
  CliRun r = runSpangle("render " + d / "z.rib" + " -o " + d / "img.exr" + " --preview " + d / "img.png");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(fs::exists(d / "depth.tif")) << r.err;
  EXPECT_FALSE(fs::exists(d / "img.png"));
  EXPECT_NE(r.err.find("--preview " + d / "img.png" + ": every frame rendered was a depth pass"), std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("-o " + d / "img.exr" + ": every frame rendered was a depth pass"), std::string::npos) << r.err;
  // A scene with an image display takes both, and says nothing of it.
  d.write("img.rib", "Display \"" + d / "x.exr" + "\" \"openexr\" \"rgba\"\nFormat 32 24 1\nWorldBegin\nTranslate 0 0 5\n"
                     "Sphere 1 -1 1 360\nWorldEnd\n");
  CliRun ok = runSpangle("render " + d / "img.rib" + " -o " + d / "img.exr" + " --preview " + d / "img.png");
  EXPECT_EQ(ok.code, 0) << ok.err;
  EXPECT_TRUE(fs::exists(d / "img.png"));
  EXPECT_EQ(ok.err.find("depth pass"), std::string::npos) << ok.err;
}
