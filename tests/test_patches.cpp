// Patches and NURBS against their definitions, and the watertight dicer's
// crack test: closed surfaces, half transparent, must show exactly one or
// two layers at every interior pixel (a crack lets a sample through one
// layer, an overlap doubles one) at any shading rate and distance.

#include "dicing/dicer.h"
#include "dicing/face_source.h"
#include "dicing/patches.h"
#include "surface_util.h"
#include "shading/color.h"
#include "shading/host.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <array>
#include <functional>
#include <map>
#include <tuple>
#include <random>
#include <filesystem>
#include <sstream>

using namespace spangle;
using namespace spangle::test;

namespace {

double binom(int n, int k) {
  double r = 1;
  for (int i = 1; i <= k; ++i) r = r * (n - k + i) / i;
  return r;
}

/// A cube of six bicubic Bezier patches with bulging faces: the patches
/// share their edge rows (the same RIB numbers, in other orders).
std::string bicubicCube(double bulge) {
  std::string out;
  // Face f: origin o, axes a, b (each of length 2): points o + a x + b y.
  struct Face {
    V3d o, a, b;
  };
  const Face faces[6] = {{V3d(-1, -1, -1), V3d(2, 0, 0), V3d(0, 2, 0)}, {V3d(-1, -1, 1), V3d(0, 2, 0), V3d(2, 0, 0)},
                         {V3d(-1, -1, -1), V3d(0, 2, 0), V3d(0, 0, 2)}, {V3d(1, -1, -1), V3d(0, 0, 2), V3d(0, 2, 0)},
                         {V3d(-1, -1, -1), V3d(0, 0, 2), V3d(2, 0, 0)}, {V3d(-1, 1, -1), V3d(2, 0, 0), V3d(0, 0, 2)}};
  for (Face f : faces) {
    // Consistently oriented (a x b outward), so neighbours run along their
    // shared edges in opposite directions.
    V3d n = f.a.cross(f.b).normalized();
    const V3d c = f.o + (f.a + f.b) * 0.5;
    if ((c + n).length() < c.length()) std::swap(f.a, f.b), n = -n;
    std::vector<V3d> p;
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 4; ++i) {
        V3d q = f.o + f.a * (i / 3.0) + f.b * (j / 3.0);
        if (i > 0 && i < 3 && j > 0 && j < 3) q += n * bulge;  // interior points only: edges stay shared
        p.push_back(q);
      }
    out += "Patch \"bicubic\" \"P\" [" + pts(p) + "]\n";
  }
  return out;
}

std::string bilinearCube() {
  std::string out;
  const V3d c[8] = {V3d(-1, -1, -1), V3d(1, -1, -1), V3d(-1, 1, -1), V3d(1, 1, -1),
                    V3d(-1, -1, 1),  V3d(1, -1, 1),  V3d(-1, 1, 1),  V3d(1, 1, 1)};
  const int f[6][4] = {{0, 1, 2, 3}, {5, 4, 7, 6}, {4, 0, 6, 2}, {1, 5, 3, 7}, {4, 5, 0, 1}, {2, 3, 6, 7}};
  for (auto& q : f) out += "Patch \"bilinear\" \"P\" [" + pts({c[q[0]], c[q[1]], c[q[2]], c[q[3]]}) + "]\n";
  return out;
}

}  // namespace

TEST(Crack, SurfacesSharingEdgesShareEveryVertexBitForBit) {
  // Closed surfaces made of many surfaces: every grid boundary segment is in
  // exactly two grids, across patches as within them.
  const std::string place = "Translate 0 0 5\nRotate 27 1 0.4 0.1\nWorldBegin\n";
  std::vector<V3d> torus;  // a periodic b-spline torus mesh, 12 x 8 points
  for (int j = 0; j < 8; ++j)
    for (int i = 0; i < 12; ++i) {
      double a = 2 * 3.14159265358979 * i / 12, b = 2 * 3.14159265358979 * j / 8, r = 1 + 0.4 * std::cos(b);
      torus.push_back(V3d(r * std::cos(a), r * std::sin(a), 0.4 * std::sin(b)));
    }
  const std::pair<const char*, std::string> cases[] = {
      {"bicubic cube", place + bicubicCube(0.4) + "WorldEnd\n"},
      {"bilinear cube", place + bilinearCube() + "WorldEnd\n"},
      {"b-spline torus", place + "Basis \"b-spline\" 1 \"b-spline\" 1\nPatchMesh \"bicubic\" 12 \"periodic\" 8 "
                                 "\"periodic\" \"P\" [" + pts(torus) + "]\nWorldEnd\n"},
      {"catmull-rom torus", place + "Basis \"catmull-rom\" 1 \"catmull-rom\" 1\nPatchMesh \"bicubic\" 12 "
                                    "\"periodic\" 8 \"periodic\" \"P\" [" + pts(torus) + "]\nWorldEnd\n"},
  };
  for (auto& [name, rib] : cases)
    for (const char* rate : {"0.5", "8"}) {
      auto sc = captureSurfaces("ShadingRate " + std::string(rate) + "\n" + rib);
      ASSERT_TRUE(sc) << name;
      int total = 0;
      EXPECT_EQ(unmatchedSegments(*sc, &total), 0) << name << " at ShadingRate " << rate << " (" << total << " segments)";
      EXPECT_GT(total, 100) << name;
    }
}

TEST(Crack, PatchMeshNormalsAgreeOnSharedEdges) {
  // As for subdivision meshes: the patches of one mesh (and the pieces of
  // one patch) give shared vertices one normal, so displacement keeps them
  // together.
  const std::string place = "Translate 0 0 5\nRotate 27 1 0.4 0.1\nWorldBegin\n";
  std::vector<V3d> torus;
  for (int j = 0; j < 8; ++j)
    for (int i = 0; i < 12; ++i) {
      double a = 2 * 3.14159265358979 * i / 12, b = 2 * 3.14159265358979 * j / 8, r = 1 + 0.4 * std::cos(b);
      torus.push_back(V3d(r * std::cos(a), r * std::sin(a), 0.4 * std::sin(b)));
    }
  for (const char* basis : {"b-spline", "catmull-rom"})
    for (const char* rate : {"0.5", "8"}) {
      auto sc = captureSurfaces("ShadingRate " + std::string(rate) + "\n" + place + "Basis \"" + basis + "\" 1 \"" + basis +
                                "\" 1\nPatchMesh \"bicubic\" 12 \"periodic\" 8 \"periodic\" \"P\" [" + pts(torus) +
                                "]\nWorldEnd\n");
      ASSERT_TRUE(sc);
      int shared = 0;
      EXPECT_EQ(disagreeingNormals(*sc, &shared), 0) << basis << " torus at ShadingRate " << rate;
      EXPECT_GT(shared, 50) << basis;
    }
  // A NURBS of several spans each way (a bumpy sheet, cubic by cubic).
  std::vector<V3d> sheet;
  for (int j = 0; j < 7; ++j)
    for (int i = 0; i < 7; ++i) sheet.push_back(V3d(i / 3.0 - 1, j / 3.0 - 1, 0.3 * std::sin(i * 1.3 + j * 0.7)));
  auto sc = captureSurfaces(place + "NuPatch 7 4 [0 0 0 0 1 2 3 4 4 4 4] 0 4 7 4 [0 0 0 0 1 2 3 4 4 4 4] 0 4 \"P\" [" +
                            pts(sheet) + "]\nWorldEnd\n");
  ASSERT_TRUE(sc);
  ASSERT_EQ(sc->surfaces.size(), 16u);
  int shared = 0;
  EXPECT_EQ(disagreeingNormals(*sc, &shared), 0) << "NURBS sheet";
  EXPECT_GT(shared, 50);
}

TEST(Crack, QuadricNormalsAgreeOnSeamsAndPoles) {
  // A full quadric's seam (u = 0 and u = 1 are one curve) and its poles are
  // shared by many grids.
  const std::string place = "Translate 0 0 5\nRotate 27 1 0.4 0.1\nWorldBegin\n";
  for (const char* q : {"Sphere 1 -1 1 360", "Torus 1 0.4 0 360 360", "Cylinder 1 -1 1 360", "Cone 1.5 1 360",
                        "Paraboloid 1 0 1.5 360", "Hyperboloid 1 0 -1 0.5 1 1 360", "Disk 0 1 360"})
    for (const char* rate : {"0.5", "8"}) {
      auto sc = captureSurfaces("ShadingRate " + std::string(rate) + "\n" + place + q + "\nWorldEnd\n");
      ASSERT_TRUE(sc);
      int shared = 0;
      EXPECT_EQ(disagreeingNormals(*sc, &shared), 0) << q << " at ShadingRate " << rate;
    }
}

TEST(Patches, BezierPatchMatchesItsBernsteinDefinition) {
  // A random bicubic Bezier patch: every diced point against sum_ij
  // B_i(u) B_j(v) P_ij evaluated here in double.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(-1, 1);
  std::vector<V3d> cp;
  for (int j = 0; j < 4; ++j)
    for (int i = 0; i < 4; ++i) cp.push_back(V3d(i - 1.5 + 0.3 * U(rng), j - 1.5 + 0.3 * U(rng), 0.5 * U(rng)));
  auto scene = captureSurfaces("WorldBegin\nTranslate 0 0 10\nPatch \"bicubic\" \"P\" [" + pts(cp) + "]\nWorldEnd\n");
  ASSERT_EQ(scene->surfaces.size(), 1u);
  const Surface& s = *scene->surfaces[0];
  for (int k = 0; k < 50; ++k) {
    const double u = (k % 7) / 6.0, v = (k % 11) / 10.0;
    V3d expect(0, 0, 0);
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 4; ++i)
        expect += cp[size_t(j) * 4 + size_t(i)] * (binom(3, i) * std::pow(u, i) * std::pow(1 - u, 3 - i) * binom(3, j) *
                                                   std::pow(v, j) * std::pow(1 - v, 3 - j));
    expect.z += 10;
    V3f P, du, dv;
    s.eval(u, v, P, du, dv);
    EXPECT_NEAR(P.x, expect.x, 1e-5);
    EXPECT_NEAR(P.y, expect.y, 1e-5);
    EXPECT_NEAR(P.z, expect.z, 1e-5);
    // The derivatives against central differences of the definition.
    V3f Pa, Pb, d1, d2;
    s.eval(std::min(u + 1e-4, 1.0), v, Pa, d1, d2);
    s.eval(std::max(u - 1e-4, 0.0), v, Pb, d1, d2);
    V3f fd = (Pa - Pb) / float(std::min(u + 1e-4, 1.0) - std::max(u - 1e-4, 0.0));
    EXPECT_NEAR((fd - du).length(), 0, 2e-3 * (1 + du.length()));
  }
}

TEST(Patches, EveryBasisMatchesItsMatrix) {
  // One patch in each basis, against P(u, v) = U M G M^T V^T evaluated here.
  const char* names[] = {"bezier", "b-spline", "catmull-rom", "hermite", "power"};
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(-1, 1);
  for (const char* name : names) {
    PatchBasis b;
    ASSERT_TRUE(basisFromName(name, b));
    std::vector<V3d> cp;
    for (int k = 0; k < 16; ++k) cp.push_back(V3d(U(rng), U(rng), U(rng)));
    auto scene = captureSurfaces(std::string("WorldBegin\nBasis \"") + name + "\" 1 \"" + name +
                         "\" 1\nPatch \"bicubic\" \"P\" [" + pts(cp) + "]\nWorldEnd\n");
    ASSERT_EQ(scene->surfaces.size(), 1u) << name;
    for (double u : {0.0, 0.3, 0.71, 1.0})
      for (double v : {0.0, 0.45, 1.0}) {
        double U4[4] = {u * u * u, u * u, u, 1}, V4[4] = {v * v * v, v * v, v, 1}, wu[4], wv[4];
        for (int i = 0; i < 4; ++i) {
          wu[i] = wv[i] = 0;
          for (int k = 0; k < 4; ++k) wu[i] += U4[k] * b.m[k * 4 + i], wv[i] += V4[k] * b.m[k * 4 + i];
        }
        V3d expect(0, 0, 0);
        for (int j = 0; j < 4; ++j)
          for (int i = 0; i < 4; ++i) expect += cp[size_t(j) * 4 + size_t(i)] * (wu[i] * wv[j]);
        V3f P, du, dv;
        scene->surfaces[0]->eval(u, v, P, du, dv);
        EXPECT_NEAR((V3d(P.x, P.y, P.z) - expect).length(), 0, 1e-5) << name << " at " << u << "," << v;
      }
  }
}

TEST(Patches, PatchMeshCountsPeriodicWrapAndVaryingValues) {
  // A periodic b-spline mesh of 8 x 4 points wrapping in u: 8 patches around
  // (step 1) by 1 in v; varying Cs has 8 x 2 values, one per patch corner.
  std::vector<V3d> p;
  for (int j = 0; j < 4; ++j)
    for (int i = 0; i < 8; ++i) {
      double a = 2 * 3.14159265358979 * i / 8;
      p.push_back(V3d(std::cos(a), std::sin(a), j - 1.5));
    }
  std::string cs;
  for (int k = 0; k < 16; ++k) cs += std::to_string(k / 16.0) + " 0 0 ";
  auto scene = captureSurfaces("WorldBegin\nBasis \"b-spline\" 1 \"b-spline\" 1\nPatchMesh \"bicubic\" 8 \"periodic\" 4 "
                       "\"nonperiodic\" \"P\" [" + pts(p) + "] \"Cs\" [" + cs + "]\nWorldEnd\n");
  ASSERT_EQ(scene->surfaces.size(), 8u);
  // Closed in u: the last patch's u = 1 side is the first patch's u = 0 side.
  V3f a = scene->surfaces[7]->sidePoint(1, 0.5), b = scene->surfaces[0]->sidePoint(3, 0.5);
  EXPECT_EQ(a, b);
  // A wrong count is a located error.
  EXPECT_THROW(captureSurfaces("WorldBegin\nPatchMesh \"bicubic\" 5 \"nonperiodic\" 4 \"nonperiodic\" \"P\" [" +
                       pts(std::vector<V3d>(20, V3d(0, 0, 0))) + "]\nWorldEnd\n"),
               SceneError);
}

TEST(Patches, RationalNurbsCircleIsExact) {
  // A NURBS cylinder: the circle as a rational quadratic of 9 points (weights
  // 1 and sqrt(2)/2, knots 0 0 0 1 1 2 2 3 3 4 4 4) swept along z. Every
  // point must lie on the unit circle (a polynomial could not).
  const double w = std::sqrt(0.5);
  const double cx[9] = {1, 1, 0, -1, -1, -1, 0, 1, 1}, cy[9] = {0, 1, 1, 1, 0, -1, -1, -1, 0};
  std::ostringstream pw;
  pw.precision(17);
  for (int j = 0; j < 2; ++j)
    for (int i = 0; i < 9; ++i) {
      double wi = (i % 2) ? w : 1;
      pw << cx[i] * wi << " " << cy[i] * wi << " " << (j ? 1.0 : -1.0) * wi << " " << wi << " ";
    }
  auto scene = captureSurfaces("WorldBegin\nNuPatch 9 3 [0 0 0 1 1 2 2 3 3 4 4 4] 0 4 2 2 [0 0 1 1] 0 1 \"Pw\" [" + pw.str() +
                       "]\nWorldEnd\n");
  ASSERT_EQ(scene->surfaces.size(), 4u);  // four quarter arcs
  for (auto& s : scene->surfaces)
    for (double u = 0; u <= 1; u += 0.125) {
      V3f P, du, dv;
      s->eval(u, 0.5, P, du, dv);
      EXPECT_NEAR(std::hypot(P.x, P.y), 1.0, 1e-6);
      EXPECT_NEAR(P.z, 0.0, 1e-6);
    }
  // The quarter arcs meet exactly.
  EXPECT_EQ(scene->surfaces[0]->sidePoint(1, 0.3), scene->surfaces[1]->sidePoint(3, 0.3));
}

TEST(Crack, SplitSphereHasOneOrTwoLayersEverywhere) {
  crackTest("sphere", "Sphere 1 -1 1 360\n", 2.5, 12);
}

TEST(Crack, CubeOfBicubicPatches) { crackTest("bicubic cube", bicubicCube(0.4), 4, 20); }

TEST(Crack, CubeOfBilinearPatches) { crackTest("bilinear cube", bilinearCube(), 4, 20); }

TEST(Patches, GeometryTeapotIsNewellsTeapotStandingOnZZero) {
  // 28 bicubic Bezier patches: 20 of revolution (rim, body, lid), 4 handle,
  // 4 spout. Corners are control points: the lid's knob tops out at z = 3,
  // the body meets the ground at radius 1.5, its widest ring is radius 2 at
  // z = 0.75.
  auto sc = captureSurfaces("WorldBegin\nGeometry \"teapot\"\nWorldEnd\n");
  ASSERT_TRUE(sc);
  ASSERT_EQ(sc->surfaces.size(), 28u);
  double zmin = 1e9, zmax = -1e9, xmin = 1e9, xmax = -1e9;
  for (size_t k = 0; k < sc->surfaces.size(); ++k)
    for (double u = 0; u <= 1; u += 0.125)
      for (double v = 0; v <= 1; v += 0.125) {
        V3f P, du, dv;
        sc->surfaces[k]->eval(u, v, P, du, dv);
        zmin = std::min(zmin, double(P.z)), zmax = std::max(zmax, double(P.z));
        xmin = std::min(xmin, double(P.x)), xmax = std::max(xmax, double(P.x));
        // (Newell's quarter arcs use 0.56 for the ideal 0.552: 0.4% bulge.)
        if (P.z < 1e-9) {
          EXPECT_NEAR(std::hypot(P.x, P.y), 1.5, 0.01) << "patch " << k;
        }
      }
  EXPECT_NEAR(zmin, 0.0, 1e-9);
  EXPECT_NEAR(zmax, 3.0, 1e-9);
  EXPECT_GT(xmax, 3.3);  // the spout
  EXPECT_LT(xmin, -2.8);  // the handle
  // Orientation: dPdu x dPdv mid-patch points out of the pot, up on the
  // rim's lip (patches 0-3) and the lid's flange (16-19), radially outward
  // on the body (4-11), as Sides 1 needs.
  for (int k : {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 16, 17, 18, 19}) {
    V3f P, du, dv;
    sc->surfaces[size_t(k)]->eval(0.5, 0.5, P, du, dv);
    const V3f n = du.cross(dv).normalized();
    const float out = (k >= 4 && k < 12) ? (n.x * P.x + n.y * P.y) / std::hypot(P.x, P.y) : n.z;
    EXPECT_GT(out, 0.5f) << "patch " << k;
  }
  // A ring at the body's widest point.
  V3f P, du, dv;
  sc->surfaces[4]->eval(0, 1, P, du, dv);
  EXPECT_NEAR(P.x, 2.0, 1e-6);
  EXPECT_NEAR(P.z, 0.75, 1e-6);
}

TEST(RealScenes, PatchAndSubdivisionScenesRenderWhole) {
  // The real scenes made of patches, NURBS, subdivision meshes and the
  // teapot: nothing of their geometry is skipped, no pixel is NaN, and each
  // shows something. (From ../shared/scenes; rendered at a quarter size.)
  namespace fs = std::filesystem;
  const std::string root = sharedScenes() + "/rib/";
  if (!fs::is_directory(root)) GTEST_SKIP() << "../shared/scenes is not beside this checkout (CI always has it)";
  for (const char* scene : {"ribtools/Airplane.rib", "ribtools/Bag.rib", "ribtools/Elephant.rib", "ribtools/dragonhead.rib",
                            "ribtools/uteapot.rib", "aqsis/scenes/tenpatch.rib", "aqsis/subdivision/creases.rib",
                            "aqsis/vase/vase.rib", "aqsis/microbe/microbe.rib", "aqsis/xpm/teapotgeom.rib"}) {
    Diagnostics diag;
    diag.setLevel(Diagnostics::Level::Quiet);
    RiPolicy lenient;
    lenient.missingShadersAreErrors = false;  // the scenes' own shaders are Aqsis's
    // No file callback: frames render to memory, no depth maps to make shadows of.
    size_t surfaces = 0;
    double sum = 0;
    int nan = 0;
    RiBuilder ri(diag, PluginRegistry::standard(), [&](Scene& s) {
      s.options.xres = std::max(1, s.options.xres / 4);
      s.options.yres = std::max(1, s.options.yres / 4);
      surfaces += s.surfaces.size() + s.delayed.size();  // (a large mesh's faces come in delayed runs)
      RenderSettings rs;
      rs.threads = 2;
      ShadingHost::Settings hs;
      hs.missingTextureIsError = false;  // the shadow maps the vase's depth passes would write
      ShadingHost host(ColorManager::fromFile(""), diag, hs);
      rs.host = &host;
      FrameResult r = renderFrame(s, rs, diag);
      for (float v : r.image.rgba) {
        nan += !std::isfinite(v);
        sum += std::isfinite(v) ? v : 0.0;
      }
    }, lenient);
    ASSERT_NO_THROW(RibParser(ri).parseFile(root + scene)) << scene;
    for (const char* req : {"Patch", "PatchMesh", "NuPatch", "SubdivisionMesh", "Geometry", "TrimCurve"})
      EXPECT_EQ(diag.count(std::string("unsupported request ") + req), 0) << scene << ": " << req;
    for (auto& [key, n] : diag.counts()) {
      EXPECT_EQ(key.find("not supported"), std::string::npos) << scene << ": " << key;
      EXPECT_EQ(key.rfind("subdivision tag", 0), std::string::npos) << scene << ": " << key;
    }
    EXPECT_GT(surfaces, 0u) << scene;
    EXPECT_EQ(nan, 0) << scene;
    EXPECT_GT(sum, 1.0) << scene;
  }
}

TEST(PatchMesh, PatchesMadeFromTheSharedNetsAreThePatchesMadeTogether) {
  // A large bicubic mesh's patches are made where buckets need them from
  // nets kept once (BicubicPatches), their neighbours and corner owners
  // pointing into those nets; made together (makePatchMesh) they point into
  // each other. Every point, every shared side's vertex (the position and
  // the one normal displacement moves it along: a neighbour's, or a corner
  // owner's) and every bound must be the same bits either way: a periodic
  // b-spline mesh (wrapping in u, so the seam's neighbours too) with vertex
  // colours and a Bezier mesh with a C0 row (a crease: no shared normal).
  struct Mesh {
    const char* basis;
    int step, nu, nv;
    bool uper;
  };
  for (const Mesh& mc : {Mesh{"b-spline", 1, 24, 12, true}, Mesh{"bezier", 3, 34, 16, false}}) {
    PatchMeshDesc m;
    m.bicubic = true;
    m.nu = mc.nu, m.nv = mc.nv;
    m.uperiodic = mc.uper;
    ASSERT_TRUE(basisFromName(mc.basis, m.ubasis));
    ASSERT_TRUE(basisFromName(mc.basis, m.vbasis));
    m.ubasis.step = m.vbasis.step = mc.step;
    ParamList& pl = m.params;
    Param P, Cs;
    P.name = "P";
    Cs.name = "Cs";
    Cs.decl = parseDeclaration("vertex color")->decl;
    for (int j = 0; j < mc.nv; ++j)
      for (int i = 0; i < mc.nu; ++i) {
        const double a = 2 * M_PI * i / mc.nu, y = 0.2 * j;
        const double r = mc.uper ? 1.5 : 1.0, x = mc.uper ? r * std::cos(a) : 0.1 * i;
        const double z = (mc.uper ? r * std::sin(a) : 0.3 * std::sin(0.7 * i)) + (j == 6 ? 0.2 : 0.0) + 5;
        for (double c : {x, y - 1.0, z}) P.nums.push_back(c);
        for (double c : {double(i) / mc.nu, double(j) / mc.nv, 0.5}) Cs.nums.push_back(c);
      }
    pl.items().push_back(std::move(P));
    pl.items().push_back(std::move(Cs));
    auto attrs = std::make_shared<Attributes>();
    Diagnostics diag;
    std::vector<std::unique_ptr<Surface>> together;
    makePatchMesh(m, M44d(), attrs, false, FileLoc{}, diag, together);
    PatchMeshDesc copy = m;
    std::shared_ptr<const FaceSource> src = makePatchMeshFaces(std::move(copy), M44d(), attrs, false, FileLoc{}, diag, 16);
    ASSERT_TRUE(src);
    ASSERT_EQ(src->size(), together.size());
    std::vector<std::unique_ptr<Surface>> made;
    src->make(0, src->size(), diag, made);
    int compared = 0;
    for (const auto& s : made) {
      const auto* a = dynamic_cast<const BezierPatch*>(s.get());
      ASSERT_TRUE(a);
      const auto* b = dynamic_cast<const BezierPatch*>(together[size_t(a->order())].get());
      ASSERT_TRUE(b);
      const Box3f ba = a->bound(0, 1, 0, 1), bb = b->bound(0, 1, 0, 1);
      EXPECT_TRUE(ba.min == bb.min && ba.max == bb.max);
      for (int side = 0; side < 4; ++side)
        for (double t : {0.0, 0.3, 1.0}) {
          Grid ga, gb;
          for (Grid* g : {&ga, &gb}) g->resize(1, 1);
          a->sideVertex(side, t, ga, 0);
          b->sideVertex(side, t, gb, 0);
          EXPECT_TRUE(ga.P[0] == gb.P[0] && ga.N[0] == gb.N[0] && ga.Cs[0] == gb.Cs[0])
              << mc.basis << " patch " << a->order() << " side " << side << " t " << t;
          ++compared;
        }
    }
    EXPECT_EQ(compared, int(together.size()) * 12);
  }
}
