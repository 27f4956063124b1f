// Shadow maps end to end, through the program as a user runs it: a depth
// pass ("zfile"), MakeShadow, and a frame lit by shadowdistant, compared with
// the shadow's outline worked out by hand (a square occluder over a ground
// plane, a parallel light: the shadow is the square moved along the light).
// The depth image itself against a ray cast of the same two squares, the
// midpoint depth filter against self-shadowing, and a missing map.
#include "test_util.h"

#include <gtest/gtest.h>

#include <OpenImageIO/imageio.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <vector>

namespace fs = std::filesystem;

namespace {

struct V {
  double x, y, z;
};
V operator-(V a, V b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
V operator+(V a, V b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
V operator*(V a, double s) { return {a.x * s, a.y * s, a.z * s}; }
double dot(V a, V b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
V cross(V a, V b) { return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }
V unit(V a) { return a * (1.0 / std::sqrt(dot(a, a))); }

/// A camera at `eye` looking along `f` with `upHint` up, as RIB's
/// Transform (row vectors: camera = world * M): right r, up u, forward f,
/// left-handed like RenderMan's camera space (x right, y up, z forward).
struct Cam {
  V eye, r, u, f;
  std::string rib() const {
    std::ostringstream o;
    o.precision(17);
    o << "Transform [" << r.x << " " << u.x << " " << f.x << " 0 " << r.y << " " << u.y << " " << f.y << " 0 " << r.z
      << " " << u.z << " " << f.z << " 0 " << -dot(eye, r) << " " << -dot(eye, u) << " " << -dot(eye, f) << " 1]\n";
    return o.str();
  }
};
Cam lookAlong(V f, V eye, V upHint) {
  Cam c;
  c.f = unit(f);
  c.r = unit(cross(upHint, c.f));
  c.u = cross(c.f, c.r);
  c.eye = eye;
  return c;
}

// The light travels along (2, -1, 0): the occluder square (|x|, |z| <= 0.5
// at y = 1) casts its shadow on the ground (y = 0) at x in [1.5, 2.5].
const V kLightDir = unit({2, -1, 0});
const double kCos = 1.0 / std::sqrt(5.0);  // N.L on the ground
/// The light's camera, `dist` units back along the light from the origin.
Cam lightCam(double dist = 10) { return lookAlong(kLightDir, kLightDir * -dist, {0, 1, 0}); }

/// The occluder square at y = `height`, the light's camera `dist` away.
std::string scene(const std::string& filter, const std::string& shadowParams, bool sphere = false, double height = 1,
                  double dist = 10) {
  const std::string ground = "AttributeBegin\nSurface \"matte\" \"Ka\" 0 \"Kd\" 1\n"
                             "Polygon \"P\" [-4 0 -4  4 0 -4  4 0 4  -4 0 4]\nAttributeEnd\n";
  const std::string occluder = sphere ? "AttributeBegin\nSurface \"matte\" \"Ka\" 0 \"Kd\" 1\nTranslate 0 1.5 0\n"
                                        "Sphere 1 -1 1 360\nAttributeEnd\n"
                                      : "AttributeBegin\nSurface \"constant\"\nColor [0 0 1]\nTranslate 0 " +
                                            std::to_string(height) +
                                            " 0\nPolygon \"P\" [-0.5 0 -0.5  0.5 0 -0.5  0.5 0 0.5  -0.5 0 0.5]\n"
                                            "AttributeEnd\n";
  std::ostringstream o;
  o << "FrameBegin 1\nDisplay \"map.z\" \"zfile\" \"z\"\nHider \"hidden\" \"jitter\" [0] \"depthfilter\" \"" << filter
    << "\"\n"
    << "Format 256 256 1\nPixelSamples 1 1\nPixelFilter \"box\" 1 1\nProjection \"orthographic\"\n"
    << "ScreenWindow -4 4 -4 4\n"
    << lightCam(dist).rib() << "WorldBegin\n" << ground << occluder << "WorldEnd\nFrameEnd\n"
    << "MakeShadow \"map.z\" \"map.shad\"\n"
    << "FrameBegin 2\nDisplay \"beauty.exr\" \"openexr\" \"rgba\"\nFormat 128 128 1\nPixelSamples 2 2\n"
    << "PixelFilter \"box\" 1 1\nProjection \"orthographic\"\nScreenWindow -4 4 -4 4\n"
    << lookAlong({0, -1, 0}, {0, 10, 0}, {0, 0, 1}).rib() << "WorldBegin\n"
    << "LightSource \"shadowdistant\" 1 \"intensity\" 1 \"from\" [0 0 0] \"to\" [2 -1 0] \"shadowname\" \"map.shad\" "
    << shadowParams << "\n"
    << ground << occluder << "WorldEnd\nFrameEnd\n";
  return o.str();
}

struct CliRun {
  int status = -1;
  std::string err;
};
CliRun run(const fs::path& dir, const std::string& rib, const std::string& args = "") {
  {
    std::ofstream(dir / "scene.rib") << rib;
  }
  const std::string cmd = "cd '" + dir.string() + "' && " + SPANGLE_BINARY + " render scene.rib -q " + args + " 2>err.txt";
  CliRun r;
  const int st = std::system(cmd.c_str());
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  std::ifstream in(dir / "err.txt");
  std::stringstream ss;
  ss << in.rdbuf();
  r.err = ss.str();
  return r;
}

struct Image {
  int w = 0, h = 0, nc = 0;
  std::vector<float> px;
  float at(int x, int y, int c) const { return px[(size_t(y) * size_t(w) + size_t(x)) * size_t(nc) + size_t(c)]; }
};
/// Read straight from the file (an ImageBuf would keep the first read of a
/// name in OpenImageIO's cache, and these tests rewrite their files).
Image read(const fs::path& p) {
  Image im;
  auto in = OIIO::ImageInput::open(p.string());
  if (!in) return im;
  const OIIO::ImageSpec& spec = in->spec();
  im.w = spec.width, im.h = spec.height, im.nc = spec.nchannels;
  im.px.resize(size_t(im.w) * size_t(im.h) * size_t(im.nc));
  if (!in->read_image(0, 0, 0, im.nc, OIIO::TypeDesc::FLOAT, im.px.data())) im.w = 0;
  return im;
}

fs::path scratch(const char* name) {
  const fs::path d = fs::path(::testing::TempDir()) / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

/// Where the shadow falls, worked out by hand: the ground points whose map
/// pixel (256 x 256 over the light's 8 x 8 window, each pixel holding the
/// depth at its centre) sees the occluder. Seen from the light, ground and
/// occluder are axis-aligned rectangles (map x follows world z, map y world
/// x), so the shadow is the rectangle of ground behind the occluder's
/// pixels: the occluder's outline snapped to the pixels whose centres it
/// covers (the map's own resolution; 4.8% larger than the exact shadow).
struct Rect {
  double x0, x1, z0, z1;
};
Rect shadowOnGround(double height = 1, double dist = 10) {
  const Cam c = lightCam(dist);
  const double n = 256, pxPerUnit = n / 8;
  auto mapX = [&](V p) { return (dot(p - c.eye, c.r) + 4) * pxPerUnit; };
  auto mapY = [&](V p) { return (4 - dot(p - c.eye, c.u)) * pxPerUnit; };
  double lx = 1e9, hx = -1e9, ly = 1e9, hy = -1e9;
  for (V q : {V{-0.5, height, -0.5}, V{0.5, height, -0.5}, V{0.5, height, 0.5}, V{-0.5, height, 0.5}}) {
    lx = std::min(lx, mapX(q)), hx = std::max(hx, mapX(q));
    ly = std::min(ly, mapY(q)), hy = std::max(hy, mapY(q));
  }
  // Pixels whose centres lie inside: [ceil(lo - 1/2), floor(hi - 1/2)].
  const double px0 = std::ceil(lx - 0.5), px1 = std::floor(hx - 0.5) + 1;
  const double py0 = std::ceil(ly - 0.5), py1 = std::floor(hy - 0.5) + 1;
  // Back on the ground (y = 0): map x = f(z), map y = g(x), both linear.
  auto groundZ = [&](double mx) {
    const double a = mapX(V{0, 0, 0}), b = mapX(V{0, 0, 1}) - a;
    return (mx - a) / b;
  };
  auto groundX = [&](double my) {
    const double a = mapY(V{0, 0, 0}), b = mapY(V{1, 0, 0}) - a;
    return (my - a) / b;
  };
  Rect r{groundX(py0), groundX(py1), groundZ(px0), groundZ(px1)};
  if (r.x0 > r.x1) std::swap(r.x0, r.x1);
  if (r.z0 > r.z1) std::swap(r.z0, r.z1);
  return r;
}

/// The beauty image against that shadow: ground pixels away from the
/// occluder, the ground's border and the shadow's edges must be lit (N.L)
/// or dark (0). Returns the number of pixels that are not, and the shadow's
/// area in world units (from the darkness of every ground pixel).
struct Compare {
  int checked = 0, wrong = 0;
  double shadowArea = 0;
};
Compare compare(const Image& im, const Rect& sh) {
  Compare c;
  const double px = 8.0 / im.w;  // world units a pixel
  const double edge = 2.0 * px;  // the filter footprint: left out
  for (int y = 0; y < im.h; ++y)
    for (int x = 0; x < im.w; ++x) {
      const double wx = -4 + (x + 0.5) * px, wz = 4 - (y + 0.5) * px;  // the camera looks down, up = +z
      if (std::abs(wx) < 0.5 + edge && std::abs(wz) < 0.5 + edge) continue;  // the occluder itself
      if (std::max(std::abs(wx), std::abs(wz)) > 4 - edge) continue;          // the ground's own edge
      const double v = im.at(x, y, 0);
      c.shadowArea += (1.0 - v / kCos) * px * px;
      const double dx = std::max(sh.x0 - wx, wx - sh.x1), dz = std::max(sh.z0 - wz, wz - sh.z1);  // > 0: outside
      const double dist = std::max(dx, dz);
      if (std::abs(dist) < edge) continue;
      const double want = dist < 0 ? 0.0 : kCos;
      ++c.checked;
      if (std::abs(v - want) > 0.01) ++c.wrong;
    }
  return c;
}

}  // namespace

TEST(ShadowMaps, ShadowdistantCastsTheOccludersOutline) {
  const fs::path d = scratch("spangle_shadow_outline");
  const CliRun r = run(d, scene("min", "\"samples\" 16"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err.find("warning"), std::string::npos) << r.err;
  const Image im = read(d / "beauty.exr");
  ASSERT_EQ(im.w, 128);
  const Rect sh = shadowOnGround();
  const double area = (sh.x1 - sh.x0) * (sh.z1 - sh.z0);
  const Compare c = compare(im, sh);
  EXPECT_GT(c.checked, 12000);
  EXPECT_EQ(c.wrong, 0);
  std::printf("shadow outline: %d of %d ground pixels wrong, shadow area %.4f (the map's %.4f, exact 1)\n", c.wrong,
              c.checked, c.shadowArea, area);
  EXPECT_NEAR(c.shadowArea, area, 0.01 * area);

  // The comparison fails on a wrong picture: a bias so large that nothing
  // is shadowed.
  const CliRun r2 = run(d, scene("min", "\"bias\" 100"));
  ASSERT_EQ(r2.status, 0) << r2.err;
  const Compare bad = compare(read(d / "beauty.exr"), sh);
  EXPECT_GT(bad.wrong, 100);  // the shadow's inside: 12 x 12 pixels and more
  EXPECT_LT(bad.shadowArea, 0.03);
}

TEST(ShadowMaps, TheDefaultBiasDoesNotDependOnTheLightsDistance) {
  // An occluder low over the ground (0.3: 0.67 along the light), its
  // orthographic light 10 and 100 units away: the same map pixels, so the
  // same shadow, worked out by hand, and no lit pixel shadowed (one
  // comparison a lookup, nearest depths: where acne shows first). A bias of
  // 1% of the light's distance left the far light's shadow out.
  const fs::path d = scratch("spangle_shadow_bias_distance");
  const double h = 0.3;
  for (double dist : {10.0, 100.0}) {
    const CliRun r = run(d, scene("min", "\"samples\" 1", false, h, dist));
    ASSERT_EQ(r.status, 0) << r.err;
    const Rect sh = shadowOnGround(h, dist);
    // What the camera sees of it: the occluder (and its filter footprint,
    // which compare() leaves out) hides the part under it.
    const double hidden = 0.5 + 2.0 * 8.0 / 128;
    const double area = (sh.x1 - std::max(sh.x0, hidden)) * (sh.z1 - sh.z0);
    const Compare c = compare(read(d / "beauty.exr"), sh);
    std::printf("light %.0f away: %d of %d ground pixels wrong, seen shadow area %.4f (the map's %.4f)\n", dist, c.wrong,
                c.checked, c.shadowArea, area);
    EXPECT_GT(c.checked, 12000);
    EXPECT_EQ(c.wrong, 0) << "light " << dist << " away";
    EXPECT_NEAR(c.shadowArea, area, 0.05 * area) << "light " << dist << " away";
  }
  // A curved receiver that shadows itself where it turns from the light:
  // its lit side has no acne under the default bias either.
  EXPECT_EQ(run(d, scene("min", "\"samples\" 1", true)).status, 0);
  const Image im = read(d / "beauty.exr");
  int lit = 0, acne = 0;
  const double px = 8.0 / im.w;
  for (int y = 0; y < im.h; ++y)
    for (int x = 0; x < im.w; ++x) {
      const double wx = -4 + (x + 0.5) * px, wz = 4 - (y + 0.5) * px, r2 = wx * wx + wz * wz;
      if (r2 > 0.81) continue;
      const V n = {wx, std::sqrt(1.0 - r2), wz};
      if (dot(n, kLightDir * -1.0) < 0.3) continue;
      ++lit;
      acne += im.at(x, y, 0) < 0.02f;
    }
  EXPECT_GT(lit, 300);
  EXPECT_EQ(acne, 0) << "lit sphere pixels shadowed by the sphere itself";
}

TEST(ShadowMaps, DepthImageIsTheLightsRayCastDepth) {
  const fs::path d = scratch("spangle_shadow_depth");
  ASSERT_EQ(run(d, scene("min", "")).status, 0);
  for (const char* name : {"map.z", "map.shad"}) {
    auto in = OIIO::ImageInput::open((d / name).string());
    ASSERT_TRUE(in) << name;
    EXPECT_EQ(in->spec().get_string_attribute("spangle:depthmap"), std::string(name) == "map.z" ? "zfile" : "shadow");
    EXPECT_EQ(in->spec().nchannels, 1);
  }
  const Image z = read(d / "map.shad");
  ASSERT_EQ(z.w, 256);
  // Each map pixel's ray from the light camera (orthographic, 8 x 8 world
  // units) against the occluder square and the ground.
  const Cam c = lightCam();
  int checked = 0, wrong = 0, sky = 0;
  for (int y = 0; y < z.h; ++y)
    for (int x = 0; x < z.w; ++x) {
      const double sx = -4 + (x + 0.5) * 8.0 / z.w, sy = 4 - (y + 0.5) * 8.0 / z.h;
      const V o = c.eye + c.r * sx + c.u * sy;
      double want = std::numeric_limits<double>::infinity();
      double margin = 1e9;  // distance to an edge of what the ray hits (world units)
      for (double plane : {1.0, 0.0}) {
        const double t = (plane - o.y) / c.f.y;
        const V p = o + c.f * t;
        const double half = plane == 1.0 ? 0.5 : 4.0;
        const double m = half - std::max(std::abs(p.x), std::abs(p.z));
        if (m >= 0 && t < want) want = t, margin = m;
        else if (m > -0.1) margin = std::min(margin, -m);
      }
      if (margin < 0.1) continue;  // a pixel straddling an edge
      ++checked;
      const float got = z.at(x, y, 0);
      if (std::isinf(want)) sky += std::isinf(got) ? 0 : 1;
      else if (!(std::abs(got - want) < 1e-4 * want)) ++wrong;
    }
  EXPECT_GT(checked, 40000);
  EXPECT_EQ(wrong, 0);
  EXPECT_EQ(sky, 0);
}

TEST(ShadowMaps, MidpointDepthDoesNotShadowItself) {
  // A sphere over the ground, no bias, one sample a lookup: with the nearest
  // depth the flat ground shadows itself (acne: a lookup between map pixel
  // centres is as often behind the stored depth as in front); with the
  // midpoint of the two nearest surfaces nothing lit shadows itself, and
  // the sphere still casts its shadow.
  const fs::path d = scratch("spangle_shadow_midpoint");
  struct Counts {
    int groundAcne = 0, sphereAcne = 0, sphereLit = 0, shadow = 0;
  };
  auto count = [&](const std::string& filter) {
    Counts c;
    EXPECT_EQ(run(d, scene(filter, "\"bias\" 0 \"samples\" 1", true)).status, 0);
    const Image im = read(d / "beauty.exr");
    const double px = 8.0 / im.w;
    for (int y = 0; y < im.h; ++y)
      for (int x = 0; x < im.w; ++x) {
        const double wx = -4 + (x + 0.5) * px, wz = 4 - (y + 0.5) * px;
        const double r2 = wx * wx + wz * wz;
        const float v = im.at(x, y, 0);
        if (r2 > 1.21) {
          // Ground beyond the sphere (radius 1 at y = 1.5, seen from above):
          // its shadow lies towards +x (from x = 0.5 to 4.5, |z| < 1), the
          // rest is lit.
          if (std::max(std::abs(wx), std::abs(wz)) > 3.8) continue;
          if (wx > 1.4 && wx < 3.0 && std::abs(wz) < 0.5) c.shadow += v < 0.05f * float(kCos);
          else if (wx < 0.0) c.groundAcne += v < 0.9f * float(kCos);
          continue;
        }
        if (r2 > 0.81) continue;
        // The sphere's points facing the light (N.L > 0.3) must be lit.
        const V n = {wx, std::sqrt(1.0 - r2), wz};
        if (dot(n, kLightDir * -1.0) < 0.3) continue;
        ++c.sphereLit;
        c.sphereAcne += v < 0.02f;
      }
    return c;
  };
  const Counts mn = count("min"), mid = count("midpoint");
  std::printf("self-shadowed lit pixels with min depth: %d ground, %d sphere; with midpoint: %d, %d\n", mn.groundAcne,
              mn.sphereAcne, mid.groundAcne, mid.sphereAcne);
  EXPECT_GT(mn.groundAcne, 1000);  // the test sees acne where there is some
  EXPECT_EQ(mid.groundAcne, 0);
  EXPECT_GT(mid.sphereLit, 300);
  EXPECT_EQ(mid.sphereAcne, 0);
  EXPECT_GT(mid.shadow, 150);  // and the sphere still shadows the ground
}

TEST(ShadowMaps, MissingMapIsAnErrorNamingIt) {
  const fs::path d = scratch("spangle_shadow_missing");
  std::string rib = scene("min", "");
  rib.replace(rib.find("\"shadowname\" \"map.shad\""), 23, "\"shadowname\" \"nosuch.shad\"");
  const CliRun r = run(d, rib);
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_NE(r.err.find("shadow map \"nosuch.shad\" not found"), std::string::npos) << r.err;
  // MakeShadow of a depth image nobody made: a located scene error.
  std::string rib2 = scene("min", "");
  rib2.replace(rib2.find("MakeShadow \"map.z\""), 18, "MakeShadow \"gone.z\"");
  const CliRun r2 = run(d, rib2);
  EXPECT_EQ(r2.status, 2) << r2.err;
  EXPECT_NE(r2.err.find("scene.rib:"), std::string::npos) << r2.err;
  EXPECT_NE(r2.err.find("gone.z"), std::string::npos) << r2.err;
}

TEST(ShadowMaps, ImageOverridesLeaveTheDepthPassAlone) {
  // -o and --width are the image's: the shadow pass keeps its name (frame 2
  // reads it) and its resolution, and the one image frame is not numbered.
  const fs::path d = scratch("spangle_shadow_overrides");
  const CliRun r = run(d, scene("min", ""), "-o out.exr --width 64");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(read(d / "map.z").w, 256);
  EXPECT_EQ(read(d / "out.exr").w, 64);
  EXPECT_FALSE(fs::exists(d / "out.0002.exr"));
}
