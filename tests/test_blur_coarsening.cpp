// Coarser micropolygons where blur hides detail (GeometricApproximation
// "motionfactor" and "focusfactor", Attribute "dice"): fewer of them where
// a surface is blurred, crack-free as ever, and the same grids, bit for
// bit, where nothing blurs. What it costs in error is the benchmark's blur
// section's to measure.
#include "surface_util.h"

#include <gtest/gtest.h>

using namespace spangle;
using namespace spangle::test;

namespace {

struct Diced {
  uint64_t micropolygons = 0;
  int segments = 0, unmatched = 0;  // grid boundary segments, and those not in exactly two grids
  std::vector<float> P;             // every diced position, in order
};

/// `shape` 6 units in front of a 200x200 camera (fov 50: a unit sphere is
/// about 72 pixels across), with `options` before WorldBegin and `attrs`
/// and `motion` before it.
Diced diceShape(const std::string& shape, const std::string& options, const std::string& attrs,
                const std::string& motion = "") {
  auto sc = captureSurfaces("Format 200 200 1\nProjection \"perspective\" \"fov\" [50]\n" + options +
                            "\nWorldBegin\n" + attrs + "\nTranslate 0 0 6\n" + motion + "\n" + shape + "\nWorldEnd\n");
  Diced d;
  if (!sc) return d;
  std::map<std::array<float, 6>, int> seg;
  forEachGrid(*sc, sc->options, [&](const Grid& g) {
    d.micropolygons += uint64_t(g.nu) * uint64_t(g.nv);
    addBoundarySegments(g, seg);
    for (const V3f& p : g.P) d.P.insert(d.P.end(), {p.x, p.y, p.z});
  });
  for (auto& [k, n] : seg) d.unmatched += n != 2;
  d.segments = int(seg.size());
  return d;
}

Diced diceSphere(const std::string& options, const std::string& attrs, const std::string& motion = "") {
  return diceShape("Sphere 1 -1 1 360", options, attrs, motion);
}

/// A Catmull-Clark cube (a closed mesh: every side is shared), turned so
/// that a corner faces the eye.
const char* kSubdivCube =
    "Rotate 30 1 1 0\nSubdivisionMesh \"catmull-clark\" [4 4 4 4 4 4] [0 1 3 2 2 3 5 4 4 5 7 6 6 7 1 0 1 7 5 3 6 0 2 4] "
    "[\"interpolateboundary\"] [0 0] [] [] \"P\" [-1 -1 1 1 -1 1 -1 1 1 1 1 1 -1 1 -1 1 1 -1 -1 -1 -1 1 -1 -1]";

}  // namespace

TEST(BlurCoarsening, AnOutOfFocusSphereIsDicedCoarserAndStaysCrackFree) {
  // Focused at 2 through a lens of radius 1/16: the sphere's circle of
  // confusion is 2 R |1/2 - 1/z| 214.5 pixels across, 8.0 to 8.9 at its
  // depths, so at focusfactor 1 micropolygons 8 times as wide. Its curved
  // outline keeps a flatness that grows only as the root of that, so the
  // count falls by less than 8^2 but by far more than 4.
  const std::string lens = "DepthOfField 8 1 2";
  const Diced off = diceSphere(lens, "GeometricApproximation \"focusfactor\" 0");
  const Diced on = diceSphere(lens, "");
  const Diced more = diceSphere(lens, "Attribute \"dice\" \"float focusfactor\" [2]");
  // Displaced, by a quarter of the factor: focusfactor 4 dices as 1 does.
  const std::string bumps = "Displacement \"bumpy\" \"float Km\" [0.01]\nAttribute \"displacementbound\" \"sphere\" [0.01]\n";
  const Diced displaced = diceSphere(lens, bumps);
  const Diced displaced4 = diceSphere(lens, bumps + "GeometricApproximation \"focusfactor\" 4");
  EXPECT_GT(displaced.micropolygons, 2 * on.micropolygons);
  EXPECT_LT(displaced.micropolygons, off.micropolygons);
  EXPECT_EQ(displaced4.micropolygons, on.micropolygons);
  std::printf("out of focus: %llu micropolygons without coarsening, %llu at focusfactor 1, %llu at 2\n",
              (unsigned long long)off.micropolygons, (unsigned long long)on.micropolygons,
              (unsigned long long)more.micropolygons);
  EXPECT_GT(off.micropolygons, 4 * on.micropolygons);
  EXPECT_LT(off.micropolygons, 64 * on.micropolygons);
  EXPECT_GT(on.micropolygons, more.micropolygons);
  for (const Diced* d : {&off, &on, &more}) {
    EXPECT_GT(d->segments, 20);
    EXPECT_EQ(d->unmatched, 0);
  }
}

TEST(BlurCoarsening, WhereNoOutlineCanRunTheFlatnessLoosensAsTheSizeDoes) {
  // Out of focus (circles of confusion 8 to 9 pixels), a closed subdivision
  // surface's edges that face the eye loosen their flatness by the whole
  // coarsening, those near its outline by its root. The count falls well
  // beyond what the root alone gives (measured: 14605 micropolygons without
  // coarsening, 2511 with the root everywhere, 1818 with this), and the
  // faces, each judging its shared edges from the side's owner's points and
  // normals, still meet without a crack.
  const std::string lens = "DepthOfField 8 1 2";
  const Diced off = diceShape(kSubdivCube, lens, "GeometricApproximation \"focusfactor\" 0");
  const Diced on = diceShape(kSubdivCube, lens, "");
  std::printf("subdivision cube out of focus: %llu micropolygons without coarsening, %llu at focusfactor 1\n",
              (unsigned long long)off.micropolygons, (unsigned long long)on.micropolygons);
  EXPECT_GT(off.micropolygons, 7 * on.micropolygons);
  for (const Diced* d : {&off, &on}) {
    EXPECT_GT(d->segments, 20);
    EXPECT_EQ(d->unmatched, 0);
  }
}

TEST(BlurCoarsening, AFastSphereIsDicedCoarserAndStaysCrackFree) {
  // A quarter unit of motion along x at depth 6: about 9 pixels of blur,
  // and only along x, so micropolygons may grow 9 times along it, not
  // across: the count falls by less than 9 (flatness keeps some), by more
  // than 2.
  const std::string move = "MotionBegin [0 1]\nTranslate -0.125 0 0\nTranslate 0.125 0 0\nMotionEnd";
  const Diced off = diceSphere("Shutter 0 1", "GeometricApproximation \"motionfactor\" 0", move);
  const Diced on = diceSphere("Shutter 0 1", "", move);
  std::printf("moving: %llu micropolygons without coarsening, %llu at motionfactor 1\n",
              (unsigned long long)off.micropolygons, (unsigned long long)on.micropolygons);
  EXPECT_GT(off.micropolygons, 2 * on.micropolygons);
  EXPECT_LT(off.micropolygons, 9 * on.micropolygons);
  EXPECT_EQ(off.unmatched, 0);
  EXPECT_EQ(on.unmatched, 0);
  EXPECT_GT(on.segments, 20);
}

TEST(BlurCoarsening, NothingChangesWhereNothingBlurs) {
  // In focus (a circle of confusion under a pixel), still in a blurred
  // frame, or with the shutter closed: the grids are those with coarsening
  // off, bit for bit.
  const std::string move = "MotionBegin [0 1]\nTranslate -1 0 0\nTranslate 1 0 0\nMotionEnd";
  const Diced sharp = diceSphere("", "");
  EXPECT_GT(sharp.micropolygons, 1000u);
  EXPECT_EQ(diceSphere("DepthOfField 22 1 6", "").P, diceSphere("DepthOfField 22 1 6", "GeometricApproximation \"focusfactor\" 0").P);
  EXPECT_EQ(diceSphere("Shutter 0 1", "").P, sharp.P);
  EXPECT_EQ(diceSphere("Shutter 0 0", "", move).P, diceSphere("Shutter 0 0", "GeometricApproximation \"motionfactor\" 0", move).P);
}

TEST(BlurCoarsening, TheFactorsAreReadAndCheckedAsPRManWritesThem) {
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  std::vector<std::shared_ptr<const Attributes>> got;
  RiBuilder ri(diag, PluginRegistry::standard(), [&](Scene& s) {
    for (auto& surf : s.surfaces) got.push_back(surf->sharedAttributes());
  });
  RibParser(ri).parseString("WorldBegin\nSphere 1 -1 1 360\n"
                            "GeometricApproximation \"motionfactor\" 3\nGeometricApproximation \"focusfactor\" 0.5\n"
                            "Sphere 1 -1 1 360\n"
                            "Attribute \"dice\" \"float motionfactor\" [0] \"float focusfactor\" [2]\nSphere 1 -1 1 360\n"
                            "Attribute \"shade\" \"float focusfactor\" [4]\nGeometricApproximation \"motionfactor\" -1\n"
                            "Sphere 1 -1 1 360\nWorldEnd\n",
                            "f.rib");
  ASSERT_EQ(got.size(), 4u);
  EXPECT_EQ(got[0]->motionFactor, 1.f);
  EXPECT_EQ(got[0]->focusFactor, 1.f);
  EXPECT_EQ(got[1]->motionFactor, 3.f);
  EXPECT_EQ(got[1]->focusFactor, 0.5f);
  EXPECT_EQ(got[2]->motionFactor, 0.f);
  EXPECT_EQ(got[2]->focusFactor, 2.f);
  EXPECT_EQ(got[3]->focusFactor, 4.f);
  EXPECT_EQ(got[3]->motionFactor, 0.f);  // -1 refused, the earlier value kept
  EXPECT_EQ(diag.count("motionfactor range"), 1);
  EXPECT_EQ(diag.count("unknown attribute dice.motionfactor"), 0);
}
