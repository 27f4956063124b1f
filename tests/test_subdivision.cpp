// Subdivision surfaces against OpenSubdiv's regression baselines (uniform
// refinement of 14 shapes, levels 0-3, positions compared without assuming
// vertex order), limit positions and normals against Far's own limit
// projection (an evaluation path separate from the Bfr surfaces spangle
// dices), creases, corners and holes against closed-form limits, the area of
// a diced surface converging with the shading rate, the crack tests, and
// malformed topology rejected at its location.

#include "dicing/subdivision.h"
#include "surface_util.h"

#include <opensubdiv/far/primvarRefiner.h>
#include <opensubdiv/far/topologyDescriptor.h>

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

using namespace spangle;
using namespace spangle::test;
namespace Far = OpenSubdiv::Far;
namespace Sdc = OpenSubdiv::Sdc;

namespace {

/// A shape in OpenSubdiv's regression format: "v x y z", "f i j k ..."
/// (1-based) and "t name ni/nf/ns ints floats strings" tags.
struct Shape {
  std::string name, scheme;
  std::vector<V3d> P;
  std::vector<int> nverts, verts;
  struct Tag {
    std::string name;
    std::vector<int> ints;
    std::vector<double> floats;
    std::vector<std::string> strings;
  };
  std::vector<Tag> tags;
};

std::string dataDir() { return sourceDir() + "/tests/data/subdiv/"; }

Shape loadShape(const std::string& name) {
  Shape s;
  s.name = name;
  s.scheme = name.rfind("bilinear", 0) == 0 ? "bilinear" : "catmull-clark";
  std::ifstream in(dataDir() + name + ".obj");
  EXPECT_TRUE(in) << name;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream l(line);
    std::string kind;
    l >> kind;
    if (kind == "v") {
      V3d p;
      l >> p.x >> p.y >> p.z;
      s.P.push_back(p);
    } else if (kind == "f") {
      int n = 0, i;
      while (l >> i) s.verts.push_back(i - 1), ++n;
      s.nverts.push_back(n);
    } else if (kind == "t") {
      Shape::Tag t;
      char slash;
      int ni, nf, ns;
      l >> t.name >> ni >> slash >> nf >> slash >> ns;
      t.ints.resize(size_t(ni)), t.floats.resize(size_t(nf)), t.strings.resize(size_t(ns));
      for (auto& v : t.ints) l >> v;
      for (auto& v : t.floats) l >> v;
      for (auto& v : t.strings) l >> v;
      s.tags.push_back(t);
    }
  }
  return s;
}

/// The positions of an OBJ file (a baseline).
std::vector<V3d> loadPoints(const std::string& path) {
  std::vector<V3d> out;
  std::ifstream in(path);
  EXPECT_TRUE(in) << path;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream l(line);
    std::string kind;
    l >> kind;
    if (kind != "v") continue;
    V3d p;
    l >> p.x >> p.y >> p.z;
    out.push_back(p);
  }
  return out;
}

std::string ribOf(const Shape& s) {
  std::ostringstream r;
  r.precision(17);
  bool strings = false;
  for (auto& t : s.tags) strings |= !t.strings.empty();
  r << "SubdivisionMesh \"" << s.scheme << "\" [";
  for (int n : s.nverts) r << n << " ";
  r << "] [";
  for (int v : s.verts) r << v << " ";
  r << "] [";
  for (auto& t : s.tags) r << "\"" << t.name << "\" ";
  r << "] [";
  for (auto& t : s.tags) {
    r << t.ints.size() << " " << t.floats.size() << " ";
    if (strings) r << t.strings.size() << " ";
  }
  r << "] [";
  for (auto& t : s.tags)
    for (int v : t.ints) r << v << " ";
  r << "] [";
  for (auto& t : s.tags)
    for (double v : t.floats) r << v << " ";
  r << "] ";
  if (strings) {
    r << "[";
    for (auto& t : s.tags)
      for (auto& v : t.strings) r << "\"" << v << "\" ";
    r << "] ";
  }
  r << "\"P\" [" << pts(s.P) << "]\n";
  return r.str();
}

SubdivMeshDesc descOf(const Shape& s) {
  SubdivMeshDesc d;
  d.scheme = s.scheme;
  d.nverts = s.nverts, d.verts = s.verts;
  bool strings = false;
  for (auto& t : s.tags) strings |= !t.strings.empty();
  for (auto& t : s.tags) {
    d.tags.push_back(t.name);
    d.nargs.push_back(int(t.ints.size()));
    d.nargs.push_back(int(t.floats.size()));
    if (strings) d.nargs.push_back(int(t.strings.size()));
    d.intargs.insert(d.intargs.end(), t.ints.begin(), t.ints.end());
    d.floatargs.insert(d.floatargs.end(), t.floats.begin(), t.floats.end());
    d.stringargs.insert(d.stringargs.end(), t.strings.begin(), t.strings.end());
  }
  Param p;
  p.name = "P";
  for (auto& q : s.P) p.nums.insert(p.nums.end(), {q.x, q.y, q.z});
  d.params.items().push_back(std::move(p));
  return d;
}

/// For each point of `a`, the index of its nearest point in `b`.
std::vector<size_t> nearest(const std::vector<V3d>& a, const std::vector<V3d>& b) {
  std::vector<size_t> order(b.size());
  for (size_t i = 0; i < b.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t i, size_t j) { return b[i].x < b[j].x; });
  std::vector<size_t> out;
  for (const V3d& p : a) {
    double best = 1e30;
    size_t bi = 0;
    auto it = std::lower_bound(order.begin(), order.end(), p.x, [&](size_t i, double x) { return b[i].x < x; });
    for (auto j = it; j != order.end() && b[*j].x - p.x < best; ++j)
      if ((b[*j] - p).length() < best) best = (b[*j] - p).length(), bi = *j;
    for (auto j = it; j != order.begin();) {
      --j;
      if (p.x - b[*j].x >= best) break;
      if ((b[*j] - p).length() < best) best = (b[*j] - p).length(), bi = *j;
    }
    out.push_back(bi);
  }
  return out;
}

/// The largest distance from a point of `a` to its nearest point of `b`.
double oneSided(const std::vector<V3d>& a, const std::vector<V3d>& b) {
  const std::vector<size_t> n = nearest(a, b);
  double worst = 0;
  for (size_t i = 0; i < a.size(); ++i) worst = std::max(worst, (a[i] - b[n[i]]).length());
  return worst;
}

double setDistance(const std::vector<V3d>& a, const std::vector<V3d>& b) {
  return std::max(oneSided(a, b), oneSided(b, a));
}

/// Far's uniform refinement of the shape to `level`, every vertex of the
/// last level projected to the limit with unit normals; from the test's own
/// descriptor of the shape (independent of spangle's tag handling and of
/// the Bfr surfaces it dices).
struct FarLimit {
  std::unique_ptr<Far::TopologyRefiner> refiner;
  std::vector<V3d> P, N;
  /// The limit points of vertices that touch a face that is not a hole.
  std::vector<V3d> visible() const {
    std::vector<V3d> out;
    const Far::TopologyLevel& last = refiner->GetLevel(refiner->GetMaxLevel());
    for (int i = 0; i < last.GetNumVertices(); ++i) {
      bool used = false;
      for (int f : last.GetVertexFaces(i)) used |= !last.IsFaceHole(f);
      if (used) out.push_back(P[size_t(i)]);
    }
    return out;
  }
};

FarLimit farLimit(const Shape& s, int level, std::vector<int> holes = {}) {
  Sdc::Options o;
  o.SetVtxBoundaryInterpolation(Sdc::Options::VTX_BOUNDARY_NONE);
  std::vector<int> creases, corners;
  std::vector<float> creaseW, cornerW;
  for (auto& t : s.tags) {
    if (t.name == "crease")
      for (size_t i = 0; i + 1 < t.ints.size(); ++i)
        creases.push_back(t.ints[i]), creases.push_back(t.ints[i + 1]), creaseW.push_back(float(t.floats[0]));
    if (t.name == "corner")
      for (int v : t.ints) corners.push_back(v), cornerW.push_back(float(t.floats[0]));
    if (t.name == "interpolateboundary")
      o.SetVtxBoundaryInterpolation(t.ints[0] == 2 ? Sdc::Options::VTX_BOUNDARY_EDGE_ONLY
                                                    : Sdc::Options::VTX_BOUNDARY_EDGE_AND_CORNER);
    if (t.name == "creasemethod" && t.strings[0] == "chaikin") o.SetCreasingMethod(Sdc::Options::CREASE_CHAIKIN);
  }
  Far::TopologyDescriptor d;
  d.numVertices = int(s.P.size());
  d.numFaces = int(s.nverts.size());
  d.numVertsPerFace = s.nverts.data();
  d.vertIndicesPerFace = s.verts.data();
  d.numCreases = int(creaseW.size());
  d.creaseVertexIndexPairs = creases.data();
  d.creaseWeights = creaseW.data();
  d.numCorners = int(cornerW.size());
  d.cornerVertexIndices = corners.data();
  d.cornerWeights = cornerW.data();
  d.numHoles = int(holes.size());
  d.holeIndices = holes.data();
  const Sdc::SchemeType scheme = s.scheme == "bilinear" ? Sdc::SCHEME_BILINEAR
                                 : s.scheme == "loop"   ? Sdc::SCHEME_LOOP
                                                        : Sdc::SCHEME_CATMARK;
  FarLimit out;
  out.refiner.reset(Far::TopologyRefinerFactory<Far::TopologyDescriptor>::Create(
      d, Far::TopologyRefinerFactory<Far::TopologyDescriptor>::Options(scheme, o)));
  Far::TopologyRefiner& r = *out.refiner;
  Far::TopologyRefiner::UniformOptions uo(level);
  uo.fullTopologyInLastLevel = true;
  r.RefineUniform(uo);
  struct V {
    double p[3];
    void Clear() { p[0] = p[1] = p[2] = 0; }
    void AddWithWeight(const V& q, double w) {
      for (int c = 0; c < 3; ++c) p[c] += w * q.p[c];
    }
    V3d v() const { return V3d(p[0], p[1], p[2]); }
  };
  std::vector<V> buf(size_t(r.GetNumVerticesTotal()));
  for (size_t i = 0; i < s.P.size(); ++i) buf[i] = {{s.P[i].x, s.P[i].y, s.P[i].z}};
  Far::PrimvarRefinerReal<double> pr(r);
  V* src = buf.data();
  for (int l = 1; l <= level; ++l) {
    V* dst = src + r.GetLevel(l - 1).GetNumVertices();
    pr.Interpolate(l, src, dst);
    src = dst;
  }
  const size_t n = size_t(r.GetLevel(level).GetNumVertices());
  std::vector<V> lim(n), du(n), dv(n);
  V *l = lim.data(), *u = du.data(), *v = dv.data();
  pr.Limit(src, l, u, v);
  for (size_t i = 0; i < n; ++i) {
    out.P.push_back(lim[i].v());
    out.N.push_back(du[i].v().cross(dv[i].v()).normalized());
  }
  return out;
}

/// spangle's surfaces of the shape, evaluated on the lattice that uniform
/// level L has on each sub-face (spacing 2^(1-L)).
/// Normals only at points inside a sub-face (on its sides they may lie on
/// a crease, where the surface has two), NaN elsewhere.
void spangleLimit(const Scene& sc, int level, std::vector<V3d>& P, std::vector<V3d>& N) {
  const int m = 1 << (level - 1);
  P.clear(), N.clear();
  for (auto& surf : sc.surfaces)
    for (int j = 0; j <= m; ++j)
      for (int i = 0; i <= m; ++i) {
        V3f p, du, dv;
        surf->eval(double(i) / m, double(j) / m, p, du, dv);
        P.push_back(V3d(p.x, p.y, p.z));
        const V3f n = du.cross(dv);
        const bool inside = i > 0 && i < m && j > 0 && j < m;
        N.push_back(inside ? V3d(n.x, n.y, n.z).normalized() : V3d(NAN, NAN, NAN));
      }
}

const char* const kShapes[] = {"bilinear_cube",        "catmark_chaikin0",      "catmark_cube",
                               "catmark_cube_corner0", "catmark_cube_creases0", "catmark_cube_creases1",
                               "catmark_dart_edgeonly", "catmark_edgecorner",   "catmark_edgeonly",
                               "catmark_flap",         "catmark_pyramid",       "catmark_pyramid_creases0",
                               "catmark_tent",         "catmark_tent_creases0"};

std::unique_ptr<Scene> sceneOf(const Shape& s, const std::string& extra = "") {
  return captureSurfaces("WorldBegin\n" + extra + ribOf(s) + "WorldEnd\n");
}

}  // namespace

TEST(Subdivision, UniformRefinementMatchesOpenSubdivBaselines) {
  // Metric: the symmetric largest nearest-point distance between the points
  // of uniform refinement and the baseline's. Tolerance 2e-5 (the shapes are
  // given to 6 decimals). The baselines' level N is N + 1 refinements of the
  // shape (their level 0 is already refined once). The baselines' points
  // are in tests/data/subdiv/baselines (from ../shared/scenes/subdiv).
  const std::string base = dataDir() + "baselines/";
  for (const char* name : kShapes) {
    const Shape s = loadShape(name);
    for (int level = 0; level <= 3; ++level) {
      const std::vector<V3d> mine = refineUniform(descOf(s), level + 1, FileLoc{});
      const std::vector<V3d> ref = loadPoints(base + name + "_level" + std::to_string(level) + ".obj");
      ASSERT_FALSE(ref.empty());
      EXPECT_EQ(mine.size(), ref.size()) << name << " level " << level;
      const double d = setDistance(mine, ref);
      EXPECT_LT(d, 2e-5) << name << " level " << level;
    }
  }
}

TEST(Subdivision, WrongTagsMissTheBaselines) {
  // The same comparison fails when a tag is dropped: the baseline test can
  // tell a crease, a corner and a boundary rule from their absence.
  const std::string base = dataDir() + "baselines/";
  for (const char* name : {"catmark_cube_creases0", "catmark_cube_corner0", "catmark_edgeonly", "catmark_chaikin0"}) {
    Shape s = loadShape(name);
    if (std::string(name) == "catmark_edgeonly") {
      for (auto& t : s.tags)
        if (t.name == "interpolateboundary") t.ints[0] = 1;  // edges and corners instead of edges only
    } else if (std::string(name) == "catmark_chaikin0") {
      s.tags.back().strings[0] = "chaikin";  // the baseline is uniform creasing
    } else {
      s.tags.erase(s.tags.begin());
    }
    const std::vector<V3d> ref = loadPoints(base + name + "_level1.obj");
    ASSERT_FALSE(ref.empty()) << name;
    const double d = setDistance(refineUniform(descOf(s), 2, FileLoc{}), ref);
    EXPECT_GT(d, 1e-3) << name;
  }
}

TEST(Subdivision, LimitSurfaceMatchesFarLimitProjection) {
  // Every vertex of uniform level 6, projected to the limit by Far's
  // PrimvarRefiner (exact limit masks, once refinement has used up the
  // creases' sharpness), against spangle's surfaces (Bfr) at the same
  // parameters. Metric: symmetric largest nearest-point distance, relative
  // to the shape's size (its bounding box diagonal); and the angle between
  // normals at matching points inside sub-faces. Tolerances: 5e-4 and 1
  // degree (Bfr approximates the regions around extraordinary vertices with
  // Gregory patches after 5 levels: measured 3.8e-4 and 0.64 degrees at
  // worst; at Bfr's default of 2 levels the creased cube is off by 4.1e-3
  // and 1.2 degrees and this fails).
  for (const char* name : kShapes) {
    const Shape s = loadShape(name);
    if (std::string(name) == "catmark_flap") continue;  // no boundary rule: nothing to render
    auto sc = sceneOf(s);
    ASSERT_TRUE(sc);
    const FarLimit far = farLimit(s, 6);
    const std::vector<V3d>& fp = far.P;
    const std::vector<V3d>& fn = far.N;
    std::vector<V3d> sp, sn;
    spangleLimit(*sc, 6, sp, sn);
    Imath::Box3d box;
    for (auto& p : fp) box.extendBy(p);
    const double size = (box.max - box.min).length();
    const double d = setDistance(fp, sp) / size;
    EXPECT_LT(d, 5e-4) << name;
    // Normals: each spangle point against the nearest Far point's normal.
    double worst = 0;
    const std::vector<size_t> near = nearest(sp, fp);
    for (size_t i = 0; i < sp.size(); ++i) {
      const size_t best = near[i];
      if (!std::isfinite(sn[i].x) || !std::isfinite(fn[best].x) || fn[best].length() < 0.5) continue;
      worst = std::max(worst, std::acos(std::min(1.0, std::abs(sn[i].dot(fn[best])))) * 180 / M_PI);
    }
    EXPECT_LT(worst, 1.0) << name;
    std::printf("%-26s limit distance %.2e, normal %.3f deg (%zu points)\n", name, d, worst, sp.size());
  }
}

TEST(Subdivision, LoopLimitMatchesFarAtVerticesAndEdgeMidpoints) {
  // Loop's triangles are cut into three quads each (corner, edge midpoint,
  // centre, edge midpoint): the sub-faces' corners other than the centre are
  // exactly the vertices of one level of Loop refinement, whose limit Far
  // projects. An octahedron (valence 4) with one vertex creased to a corner.
  Shape oct;
  oct.name = "octahedron", oct.scheme = "loop";
  oct.P = {V3d(1, 0, 0), V3d(-1, 0, 0), V3d(0, 1, 0), V3d(0, -1, 0), V3d(0, 0, 1), V3d(0, 0, -1)};
  oct.verts = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};
  oct.nverts.assign(8, 3);
  for (int sharp = 0; sharp < 2; ++sharp) {
    Shape s = oct;
    if (sharp) s.tags.push_back({"corner", {4}, {10.0}, {}});
    auto sc = sceneOf(s);
    ASSERT_TRUE(sc);
    ASSERT_EQ(sc->surfaces.size(), 24u);
    std::vector<V3d> mine;
    for (auto& surf : sc->surfaces)
      for (auto [u, v] : {std::pair{0.0, 0.0}, std::pair{1.0, 0.0}, std::pair{0.0, 1.0}}) {
        V3f p, du, dv;
        surf->eval(u, v, p, du, dv);
        mine.push_back(V3d(p.x, p.y, p.z));
      }
    const FarLimit far = farLimit(s, 1);
    EXPECT_EQ(far.P.size(), 18u);
    EXPECT_LT(setDistance(mine, far.P), 1e-6) << (sharp ? "with a corner" : "smooth");
    // Smooth: the apex is pulled in; with the corner it stays at (0, 0, 1).
    double top = 0;
    for (auto& p : mine) top = std::max(top, p.z);
    if (sharp) EXPECT_NEAR(top, 1.0, 1e-6);
    else EXPECT_LT(top, 0.9);
  }
}

TEST(Subdivision, CreasesAndCornersMoveTheLimitAsTheRulesSay) {
  // A cube [-1, 1]^3 (the shape's cube rotated 45 degrees about z: corner
  // vertex 0 at (0, -sqrt 2, 1)). Smooth: the limit of a valence-3 corner is
  // (9 v + 4 sum(edge neighbours) + sum(diagonal neighbours)) / 24, i.e.
  // half-way to the centre. Infinitely sharp corner: the vertex itself.
  Shape cube = loadShape("catmark_cube");
  auto cornerLimit = [&](const Shape& s) {
    auto sc = sceneOf(s);
    V3d best(0, 0, 0);
    double bd = 1e30;
    for (auto& surf : sc->surfaces) {
      V3f p, du, dv;
      surf->eval(0, 0, p, du, dv);
      V3d q(p.x, p.y, p.z);
      if ((q - s.P[0]).length() < bd) bd = (q - s.P[0]).length(), best = q;
    }
    return best;
  };
  const V3d v0 = cube.P[0];
  EXPECT_LT((cornerLimit(cube) - v0 * 0.5).length(), 1e-5) << "smooth corner";
  Shape sharp = cube;
  sharp.tags.push_back({"corner", {0}, {10.0}, {}});
  EXPECT_LT((cornerLimit(sharp) - v0).length(), 1e-5) << "sharp corner";
  // A semi-sharp corner lies between, moving outward with its sharpness.
  double last = (v0 * 0.5).length();
  for (double sharpness : {0.3, 0.7, 1.5, 3.0}) {
    Shape semi = cube;
    semi.tags.push_back({"corner", {0}, {sharpness}, {}});
    const double r = cornerLimit(semi).length();
    EXPECT_GT(r, last + 1e-4) << "corner sharpness " << sharpness;
    EXPECT_LT(r, v0.length()) << "corner sharpness " << sharpness;
    last = r;
  }
  // Every edge infinitely sharp: the limit surface is the cube itself, so
  // every point of it lies on one of the six planes |x'| = 1 etc. (in the
  // shape's rotated frame: |x +- y| = sqrt 2 or |z| = 1).
  Shape box = cube;
  for (int f = 0; f < 6; ++f)
    for (int k = 0; k < 4; ++k) {
      const int a = box.verts[size_t(f * 4 + k)], b = box.verts[size_t(f * 4 + (k + 1) % 4)];
      if (a < b) box.tags.push_back({"crease", {a, b}, {10.0}, {}});
    }
  auto sc = sceneOf(box);
  double worst = 0, smoothWorst = 0;
  auto offCube = [](const V3f& p) {
    const double a = std::abs(p.x + p.y) / std::sqrt(2.0), b = std::abs(p.x - p.y) / std::sqrt(2.0), c = std::abs(p.z);
    return std::abs(std::max({a, b, c}) - 1.0);
  };
  for (auto& surf : sc->surfaces)
    for (double u = 0; u <= 1; u += 0.25)
      for (double v = 0; v <= 1; v += 0.25) {
        V3f p, du, dv;
        surf->eval(u, v, p, du, dv);
        worst = std::max(worst, offCube(p));
      }
  auto smooth = sceneOf(cube);
  for (auto& surf : smooth->surfaces) {
    V3f p, du, dv;
    surf->eval(0.5, 0.5, p, du, dv);
    smoothWorst = std::max(smoothWorst, offCube(p));
  }
  EXPECT_LT(worst, 1e-5) << "all edges sharp";
  EXPECT_GT(smoothWorst, 0.05) << "the smooth cube is not the cube";
}

TEST(Subdivision, HolesRemoveFacesAndLeaveTheRestOfTheLimit) {
  const Shape cube = loadShape("catmark_cube");
  auto whole = sceneOf(cube);
  Shape holed = cube;
  holed.tags.push_back({"hole", {0, 3}, {}, {}});
  auto sc = sceneOf(holed);
  ASSERT_EQ(whole->surfaces.size(), 24u);
  ASSERT_EQ(sc->surfaces.size(), 16u);  // four sub-faces per face, two faces gone
  // The other faces' limit is unchanged: against Far with the same holes.
  std::vector<V3d> sp, sn;
  spangleLimit(*sc, 3, sp, sn);
  EXPECT_LT(setDistance(farLimit(cube, 3, {0, 3}).visible(), sp), 1e-5);
  std::vector<V3d> wp, wn;
  spangleLimit(*whole, 3, wp, wn);
  EXPECT_LT(oneSided(sp, wp), 1e-6) << "a hole changes its neighbours";
}

TEST(Subdivision, DicedAreaConvergesWithShadingRate) {
  // The area of the diced micropolygons of the smooth cube against the area
  // of Far's uniform level 7 projected to the limit (98k quads). Metric:
  // relative area error; it must shrink as the shading rate does, to below
  // 0.1% at ShadingRate 0.25.
  const Shape cube = loadShape("catmark_cube");
  const int L = 7;
  const FarLimit far = farLimit(cube, L);
  const Far::TopologyLevel& last = far.refiner->GetLevel(L);
  double refArea = 0;
  for (int f = 0; f < last.GetNumFaces(); ++f) {
    auto fv = last.GetFaceVertices(f);
    V3d q[4];
    for (int k = 0; k < 4; ++k) q[k] = far.P[size_t(fv[k])];
    refArea += 0.5 * ((q[1] - q[0]).cross(q[2] - q[0]).length() + (q[2] - q[0]).cross(q[3] - q[0]).length());
  }
  double lastErr = 1;
  for (double rate : {16.0, 4.0, 1.0, 0.25}) {
    std::ostringstream rib;
    rib << "Format 200 200 1\nProjection \"perspective\" \"fov\" 50\nShadingRate " << rate
        << "\nTranslate 0 0 6\nWorldBegin\n" << ribOf(cube) << "WorldEnd\n";
    auto sc = captureSurfaces(rib.str());
    double area = 0;
    forEachGrid(*sc, sc->options, [&](const Grid& g) {
      for (int j = 0; j < g.nv; ++j)
        for (int i = 0; i < g.nu; ++i) {
          const V3f a = g.P[size_t(g.idx(i, j))], b = g.P[size_t(g.idx(i + 1, j))], c = g.P[size_t(g.idx(i + 1, j + 1))],
                    e = g.P[size_t(g.idx(i, j + 1))];
          area += 0.5 * double((b - a).cross(c - a).length() + (c - a).cross(e - a).length());
        }
    });
    const double err = std::abs(area - refArea) / refArea;
    std::printf("ShadingRate %5.2f: diced area %.6f vs %.6f, error %.4f%%\n", rate, area, refArea, err * 100);
    EXPECT_LT(err, lastErr) << "ShadingRate " << rate;
    lastErr = err;
  }
  EXPECT_LT(lastErr, 1e-3);
}

TEST(Crack, SubdivisionMeshesShareEveryVertexBitForBit) {
  const std::string place = "Translate 0 0 5\nRotate 27 1 0.4 0.1\nWorldBegin\n";
  for (const char* name : {"catmark_cube_creases1", "catmark_pyramid", "catmark_chaikin0"})
    for (const char* rate : {"0.5", "8"}) {
      auto sc = captureSurfaces("ShadingRate " + std::string(rate) + "\n" + place + ribOf(loadShape(name)) + "WorldEnd\n");
      ASSERT_TRUE(sc) << name;
      int total = 0;
      EXPECT_EQ(unmatchedSegments(*sc, &total), 0) << name << " at ShadingRate " << rate << " (" << total << " segments)";
      EXPECT_GT(total, 100) << name;
    }
}

TEST(Crack, SubdivisionNormalsAgreeOnSharedEdges) {
  // Displacement moves a vertex along its normal: vertices that grids share
  // must have the same normal, bit for bit, or displaced grids crack.
  const std::string place = "Translate 0 0 5\nRotate 27 1 0.4 0.1\nWorldBegin\n";
  for (const char* name : {"catmark_cube", "catmark_pyramid", "catmark_tent_creases0"})
    for (const char* rate : {"0.5", "8"}) {
      auto sc = captureSurfaces("ShadingRate " + std::string(rate) + "\n" + place + ribOf(loadShape(name)) + "WorldEnd\n");
      ASSERT_TRUE(sc) << name;
      int shared = 0;
      EXPECT_EQ(disagreeingNormals(*sc, &shared), 0) << name << " at ShadingRate " << rate;
      EXPECT_GT(shared, 50) << name;
    }
}

TEST(Crack, CreasedSubdivisionCube) {
  crackTest("creased subdivision cube", ribOf(loadShape("catmark_cube_creases0")), 4, 12);
}

TEST(Crack, DisplacedSubdivisionCube) {
  // Displacement along N by a function of P: shared edge vertices get the
  // same normal (from the side's owner) and so move alike.
  PluginRegistry reg({SPANGLE_TEST_PLUGINS});
  crackTest("displaced subdivision cube",
            "Attribute \"displacementbound\" \"sphere\" [0.1]\nDisplacement \"testwave\" \"amp\" 0.05 \"freq\" 2\n" +
                ribOf(loadShape("catmark_cube_creases0")),
            4, 12, &reg);
}

TEST(Crack, SubdivisionPyramidOfTrianglesAndAQuad) {
  crackTest("subdivision pyramid", "Translate 0 0 -0.7\n" + ribOf(loadShape("catmark_pyramid")), 5, 10);
}

TEST(Subdivision, AMeshOutOfViewCostsOnlyItsBound) {
  // The dicer culls a subdivision face by the hull of the points its limit
  // depends on before evaluating it: out of view, no limit surface is made.
  const Shape cube = loadShape("catmark_cube");
  for (const char* where : {"Translate 30 0 0", "Translate 0 0 -10", "Translate 0 0 0"}) {
    auto sc = captureSurfaces(std::string("Format 64 64 1\nProjection \"perspective\" \"fov\" 40\nTranslate 0 0 6\n") +
                              "WorldBegin\n" + where + "\n" + ribOf(cube) + "WorldEnd\n");
    ASSERT_TRUE(sc);
    int grids = 0;
    forEachGrid(*sc, sc->options, [&](const Grid&) { ++grids; });
    const int made = limitSurfacesMade(*sc->surfaces[0]);
    if (std::string(where) == "Translate 0 0 0") {
      EXPECT_EQ(made, 6) << where;
      EXPECT_GT(grids, 0);
    } else {
      EXPECT_EQ(made, 0) << where;
      EXPECT_EQ(grids, 0) << where;
    }
  }
}

TEST(Subdivision, NonManifoldMeshesRenderWithAWarning) {
  // Three faces on one edge (a fin), and two faces oriented against each
  // other: OpenSubdiv refines both (the edge a sharp crease, its ends
  // corners), so they render, said once with the edge. The faces meet
  // along the edge's one limit curve, evaluated by its owner: each segment
  // of it is in every face's grids (3 and 2 times), and together they run
  // its whole length (2).
  struct Case {
    const char* faces;
    int meeting;
    const char* said;
  };
  for (const Case& c : {Case{"[4 4 4] [0 1 2 3  0 1 4 5  0 1 6 7]", 3, "more than two faces"},
                        Case{"[4 4] [0 1 2 3  0 1 4 5]", 2, "twice in the same direction"}}) {
    Diagnostics diag;
    auto sc = captureSurfaces(std::string("Format 160 120 1\nProjection \"perspective\" \"fov\" [40]\nTranslate 0 0 5\n"
                                          "WorldBegin\nSubdivisionMesh \"catmull-clark\" ") +
                                  c.faces +
                                  " [\"interpolateboundary\"] [0 0] [] [] \"P\" [-1 0 0  1 0 0  1 1 0  -1 1 0  1 -1 0.5  "
                                  "-1 -1 0.5  1 -1 -0.5  -1 -1 -0.5]\nWorldEnd\n",
                              &diag);
    ASSERT_TRUE(sc) << c.faces;
    EXPECT_EQ(diag.count("subdivision non-manifold"), 1) << c.faces;
    std::map<std::array<float, 6>, int> seg;
    forEachGrid(*sc, sc->options, [&](const Grid& g) { addBoundarySegments(g, seg); });
    double along = 0;
    int other = 0;
    for (const auto& [k, n] : seg) {
      const bool onEdge = std::abs(k[1]) < 1e-5f && std::abs(k[4]) < 1e-5f && std::abs(k[2] - 5.f) < 1e-5f &&
                          std::abs(k[5] - 5.f) < 1e-5f;
      if (onEdge) {
        EXPECT_EQ(n, c.meeting) << c.faces;
        along += std::abs(double(k[3]) - k[0]);
      } else {
        other += n > 2;
      }
    }
    EXPECT_NEAR(along, 2.0, 1e-4) << c.faces;
    EXPECT_EQ(other, 0) << c.faces;
  }
}

TEST(Subdivision, MalformedTopologyIsALocatedError) {
  const std::pair<const char*, const char*> cases[] = {
      {"SubdivisionMesh \"catmull-clark\" [4] [0 1 2 7] [] [] [] [] \"P\" [0 0 0 1 0 0 1 1 0 0 1 0]", "out of range"},
      {"SubdivisionMesh \"catmull-clark\" [4] [0 1 1 2] [] [] [] [] \"P\" [0 0 0 1 0 0 1 1 0 0 1 0]", "twice"},
      {"SubdivisionMesh \"catmull-clark\" [4 2] [0 1 2 3 0 1] [] [] [] [] \"P\" [0 0 0 1 0 0 1 1 0 0 1 0]", "vertices"},
      {"SubdivisionMesh \"catmull-clark\" [4] [0 1 2] [] [] [] [] \"P\" [0 0 0 1 0 0 1 1 0 0 1 0]", "indices"},
      {"SubdivisionMesh \"catmull-clark\" [4] [0 1 2 3] [\"crease\"] [2 1] [0 9] [2] \"P\" [0 0 0 1 0 0 1 1 0 0 1 0]",
       "out of range"},
      {"SubdivisionMesh \"catmull-clark\" [4] [0 1 2 3] [\"crease\"] [4 1] [0 1] [2] \"P\" [0 0 0 1 0 0 1 1 0 0 1 0]",
       "more arguments"},
      {"SubdivisionMesh \"sqrt3\" [4] [0 1 2 3] [] [] [] [] \"P\" [0 0 0 1 0 0 1 1 0 0 1 0]", "scheme"},
      {"SubdivisionMesh \"loop\" [4] [0 1 2 3] [] [] [] [] \"P\" [0 0 0 1 0 0 1 1 0 0 1 0]", "triangles"},
      {"SubdivisionMesh \"catmull-clark\" [4] [0 1 2 3] [] [] [] [] \"P\" [0 0 0 1 0 0 1 1 0 0 1]", "multiple of 3"},
  };
  for (auto& [rib, what] : cases) {
    Diagnostics diag;
    diag.setLevel(Diagnostics::Level::Quiet);
    RiBuilder ri(diag, PluginRegistry::standard(), [](Scene&) {});
    try {
      RibParser(ri).parseString(std::string("WorldBegin\nAttributeBegin\n") + rib + "\nAttributeEnd\nWorldEnd\n", "bad.rib");
      ADD_FAILURE() << "accepted: " << rib;
    } catch (const SceneError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find("bad.rib:3:"), std::string::npos) << msg;
      EXPECT_NE(msg.find(what), std::string::npos) << msg;
    }
  }
}

TEST(Determinism, SubdivisionAndPatchesAtAnyThreadCount) {
  // Limit surfaces are made lazily by whichever thread evaluates a face
  // first: the pixels must not depend on which one that was.
  const std::string rib = "Format 96 72 1\nPixelSamples 2 2\nProjection \"perspective\" \"fov\" 40\nTranslate 0 -0.5 9\n"
                          "Rotate -100 1 0 0\nWorldBegin\nLightSource \"distantlight\" 1 \"from\" [1 1 -2]\n"
                          "Surface \"plastic\"\nAttributeBegin\nTranslate -1.6 0 0\n" +
                          ribOf(loadShape("catmark_cube_creases1")) + "AttributeEnd\nAttributeBegin\nTranslate 1.2 0 -1\n"
                          "Scale 0.6 0.6 0.6\nGeometry \"teapot\"\nAttributeEnd\nWorldEnd\n";
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 4);
  Rendered a = renderRib(rib, 1), b = renderRib(rib, 4);
  double cover = 0;
  for (size_t i = 3; i < a.result.image.rgba.size(); i += 4) cover += a.result.image.rgba[i];
  ASSERT_GT(cover, 500.0);
  EXPECT_TRUE(a.result.image.rgba == b.result.image.rgba);
  EXPECT_EQ(a.result.stats.micropolygons, b.result.stats.micropolygons);
}
