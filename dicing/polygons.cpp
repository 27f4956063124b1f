#include "dicing/polygons.h"

#include "dicing/primvars.h"

#include <algorithm>
#include <atomic>
#include <string>

namespace spangle {

// ---------------------------------------------------------------- patches

namespace {
template <class T>
T bilerp(const T& a, const T& b, const T& c, const T& d, double u, double v) {
  return (a * (1 - u) + b * u) * (1 - v) + (c * (1 - u) + d * u) * v;
}
V3f toF(const V3d& p) { return V3f(float(p.x), float(p.y), float(p.z)); }
}  // namespace

BilinearPatch::BilinearPatch(const Corner c[4], unsigned has, const V3f& faceNormal,
                             std::shared_ptr<const Attributes> attrs, bool flipNormals)
    : Surface(std::move(attrs), flipNormals), has_(has), faceNormal_(faceNormal) {
  for (int i = 0; i < 4; ++i) c_[i] = c[i];
  for (int s = 0; s < 4; ++s) reversed_[s] = lessPos(c_[kSideEnds[s][1]].P, c_[kSideEnds[s][0]].P);
}

void BilinearPatch::eval(double u, double v, V3f& P, V3f& dPdu, V3f& dPdv) const {
  const V3d &a = c_[0].P, &b = c_[1].P, &c = c_[2].P, &d = c_[3].P;
  P = toF(bilerp(a, b, c, d, u, v));
  dPdu = toF((b - a) * (1 - v) + (d - c) * v);
  dPdv = toF((c - a) * (1 - u) + (d - b) * u);
}

Box3f BilinearPatch::bound(double u0, double u1, double v0, double v1) const {
  const double u[4] = {u0, u1, u0, u1}, v[4] = {v0, v0, v1, v1};
  Box3f b;
  for (int k = 0; k < 4; ++k) b.extendBy(toF(bilerp(c_[0].P, c_[1].P, c_[2].P, c_[3].P, u[k], v[k])));
  const float pad = 1e-6f * std::max({std::abs(b.min.x), std::abs(b.max.x), std::abs(b.min.y), std::abs(b.max.y),
                                      std::abs(b.min.z), std::abs(b.max.z)});
  b.min -= V3f(pad), b.max += V3f(pad);
  return b;
}

V3f BilinearPatch::sidePoint(int s, double t, V3f* N) const {
  if (N) *N = V3f(0.f);  // (the neighbour's normal there depends on its own corners)
  const V3d& a = c_[kSideEnds[s][reversed_[s] ? 1 : 0]].P;
  const V3d& b = c_[kSideEnds[s][reversed_[s] ? 0 : 1]].P;
  return toF(t <= 0 ? a : t >= 1 ? b : a + (b - a) * t);
}

void BilinearPatch::sideVertex(int s, double t, Grid& g, size_t k) const {
  const Corner& a = c_[kSideEnds[s][reversed_[s] ? 1 : 0]];
  const Corner& b = c_[kSideEnds[s][reversed_[s] ? 0 : 1]];
  const float f = float(t);
  g.P[k] = sidePoint(s, t);
  if (has_ & kN) g.N[k] = normalizeOr(a.N + (b.N - a.N) * f, g.Ng[k]);
  if (has_ & kCs) g.Cs[k] = a.Cs + (b.Cs - a.Cs) * f;
  if (has_ & kOs) g.Os[k] = a.Os + (b.Os - a.Os) * f;
  if (has_ & kST) {
    g.s[k] = a.s + (b.s - a.s) * f;
    g.t[k] = a.t + (b.t - a.t) * f;
  }
  const int ia = kSideEnds[s][reversed_[s] ? 1 : 0], ib = kSideEnds[s][reversed_[s] ? 0 : 1];
  for (int n = 0; n < g.nvars; ++n) {
    GridVar& gv = g.vars[size_t(n)];
    const CornerVar& cv = vars()[size_t(n)];
    for (int c = 0; c < cv.comps; ++c)
      gv.data[k * size_t(cv.comps) + size_t(c)] = cv.corner[ia][c] + (cv.corner[ib][c] - cv.corner[ia][c]) * f;
  }
}

void BilinearPatch::fillVariables(Grid& g) const {
  const size_t n = size_t(g.verts());
  if (faceNormal_.length2() > 0.f) {
    for (size_t k = 0; k < n; ++k) g.Ng[k] = g.N[k] = faceNormal_;
  } else {
    geometricNormals(g);
  }
  const Attributes& at = attributes();
  for (size_t k = 0; k < n; ++k) {
    float u = g.u[k], v = g.v[k];
    if (has_ & kN) {
      V3f nn = bilerp(c_[0].N, c_[1].N, c_[2].N, c_[3].N, u, v);
      g.N[k] = normalizeOr(nn, g.Ng[k]);
    }
    g.Cs[k] = (has_ & kCs) ? bilerp(c_[0].Cs, c_[1].Cs, c_[2].Cs, c_[3].Cs, u, v) : at.Cs;
    g.Os[k] = (has_ & kOs) ? bilerp(c_[0].Os, c_[1].Os, c_[2].Os, c_[3].Os, u, v) : at.Os;
    if (has_ & kST) {
      g.s[k] = bilerp(c_[0].s, c_[1].s, c_[2].s, c_[3].s, u, v);
      g.t[k] = bilerp(c_[0].t, c_[1].t, c_[2].t, c_[3].t, u, v);
    } else {  // TextureCoordinates over the (mesh's) (u, v)
      at.stAt(float(range_[0] + (range_[1] - range_[0]) * u), float(range_[2] + (range_[3] - range_[2]) * v), g.s[k],
              g.t[k]);
    }
  }
  fillVars(g);
  if (hasRange_) {
    for (size_t k = 0; k < n; ++k) {
      g.u[k] = float(range_[0] + (range_[1] - range_[0]) * g.u[k]);
      g.v[k] = float(range_[2] + (range_[3] - range_[2]) * g.v[k]);
    }
    g.du *= float(range_[1] - range_[0]);
    g.dv *= float(range_[3] - range_[2]);
  }
}

// ------------------------------------------------------------ building

namespace {

/// Newell's normal of a loop (unnormalized; length = twice the area).
V3d newell(const std::vector<V3d>& loop) {
  V3d n(0.0);
  for (size_t i = 0; i < loop.size(); ++i) {
    const V3d &a = loop[i], &b = loop[(i + 1) % loop.size()];
    n.x += (a.y - b.y) * (a.z + b.z);
    n.y += (a.z - b.z) * (a.x + b.x);
    n.z += (a.x - b.x) * (a.y + b.y);
  }
  return n;
}

/// Convex (no reflex corner beyond a relative tolerance), for any scale:
/// the turn at each corner against the unit normal, relative to its edges.
bool convex(const std::vector<V3d>& loop, const V3d& unitN) {
  size_t m = loop.size();
  for (size_t i = 0; i < m; ++i) {
    V3d e0 = loop[(i + 1) % m] - loop[i], e1 = loop[(i + 2) % m] - loop[(i + 1) % m];
    if (e0.cross(e1).dot(unitN) < -1e-9 * e0.length() * e1.length()) return false;
  }
  return true;
}

/// A primitive variable's per-corner or per-face access.
struct Primvar {
  const Param* p = nullptr;
  PClass cls = PClass::Vertex;
  int comps = 3;
  bool present() const { return p != nullptr; }
  /// Value for vertex index `vi`, face `f`, face-corner `fc`.
  const double* at(int vi, int f, int fc) const {
    switch (cls) {
      case PClass::Constant: return p->nums.data();
      case PClass::Uniform: return p->nums.data() + size_t(f) * size_t(comps);
      case PClass::FaceVarying:
      case PClass::FaceVertex: return p->nums.data() + size_t(fc) * size_t(comps);
      default: return p->nums.data() + size_t(vi) * size_t(comps);
    }
  }
};

/// The mesh's counts checked: every face has loops, every loop 3 corners,
/// every index a point. Returns the number of face corners.
size_t checkTopology(const PolygonMesh& mesh, int nP, const FileLoc& loc) {
  size_t loopsTotal = 0;
  for (int n : mesh.loopsPerFace) {
    if (n < 1) throw SceneError(loc, "a polygon face needs at least one loop");
    loopsTotal += size_t(n);
  }
  if (loopsTotal != mesh.vertsPerLoop.size())
    throw SceneError(loc, "loop counts do not match: expected " + std::to_string(loopsTotal) + " loops, got " +
                              std::to_string(mesh.vertsPerLoop.size()));
  size_t cornersTotal = 0;
  for (int n : mesh.vertsPerLoop) {
    if (n < 3) throw SceneError(loc, "a polygon loop needs at least 3 vertices, got " + std::to_string(n));
    cornersTotal += size_t(n);
  }
  if (cornersTotal != mesh.indices.size())
    throw SceneError(loc, "vertex counts do not match: expected " + std::to_string(cornersTotal) +
                              " indices, got " + std::to_string(mesh.indices.size()));
  for (int i : mesh.indices)
    if (i < 0 || i >= nP)
      throw SceneError(loc, "vertex index " + std::to_string(i) + " out of range (" + std::to_string(nP) +
                                " points)");
  return cornersTotal;
}

/// A mesh's primitive variables, their classes and sizes checked (a
/// malformed one warned and left out): the standard ones and the user's
/// (declared floats or triples, bound to shader parameters by name).
struct MeshPrimvars {
  Primvar N, Cs, Os, st, s, t;
  std::vector<Primvar> user;
  std::vector<std::string> userNames;
  unsigned has = 0;  ///< BilinearPatch::kN, kCs, kOs, kST

  MeshPrimvars(const PolygonMesh& mesh, int nP, size_t nFaces, size_t corners, Diagnostics& diag) {
    ClassCounts n;
    n.uniform = nFaces;
    n.varying = n.vertex = size_t(nP);
    n.faceVarying = n.faceVertex = corners;
    auto primvar = [&](const Param* p) {
      Primvar v;
      if (!p) return v;
      const std::optional<CheckedVar> c = checkVar(*p, n, "mesh", UserComps::FloatsAndTriples, diag);
      if (!c) return v;
      v.p = p, v.cls = c->cls, v.comps = c->comps;
      return v;
    };
    const ParamList& l = mesh.params;
    N = primvar(l.find("N")), Cs = primvar(l.find("Cs")), Os = primvar(l.find("Os"));
    st = primvar(l.find("st")), s = primvar(l.find("s")), t = primvar(l.find("t"));
    has = (N.present() ? BilinearPatch::kN : 0u) | (Cs.present() ? BilinearPatch::kCs : 0u) |
          (Os.present() ? BilinearPatch::kOs : 0u) |
          (st.present() || (s.present() && t.present()) ? BilinearPatch::kST : 0u);
    for (const Param& p : l.items()) {
      if (standardComponents(p.name) || p.name == "P" || p.name == "Pw" || p.name == "Pz" || p.name == "Np") continue;
      Primvar v = primvar(&p);
      if (!v.present()) continue;
      user.push_back(v);
      userNames.push_back(p.name);
    }
  }

  /// The standard variables of face corner `fc` (vertex vi of face f) on `c`.
  void standardAt(int vi, int f, int fc, const M44d& invT, bool flip, const Attributes& attrs, Corner& c) const {
    if (N.present()) {
      const double* n = N.at(vi, f, fc);
      c.N = normalizeOr(xformNormal(invT, V3d(n[0], n[1], n[2])), V3f(0.f));
      if (flip) c.N = -c.N;
    }
    C3f cs0 = attrs.Cs, os0 = attrs.Os;
    if (Cs.present()) {
      const double* x = Cs.at(vi, f, fc);
      cs0 = C3f(float(x[0]), float(x[1]), float(x[2]));
    }
    if (Os.present()) {
      const double* x = Os.at(vi, f, fc);
      os0 = C3f(float(x[0]), float(x[1]), float(x[2]));
    }
    c.Cs = cs0;
    c.Os = os0;
    if (st.present()) {
      const double* x = st.at(vi, f, fc);
      c.s = float(x[0]), c.t = float(x[1]);
    } else if (s.present() && t.present()) {
      c.s = float(s.at(vi, f, fc)[0]);
      c.t = float(t.at(vi, f, fc)[0]);
    }
  }

  /// The user variables of a face corner, flat.
  std::vector<float> userAt(int vi, int f, int fc) const {
    std::vector<float> vals;
    for (const Primvar& u : user) {
      const double* x = u.at(vi, f, fc);
      for (int q = 0; q < u.comps; ++q) vals.push_back(float(x[q]));
    }
    return vals;
  }

  /// Gives `surf` the user variables of the face corners idx (userVals:
  /// the face's corners, flat).
  void attach(Surface& surf, const int* idx, const std::vector<std::vector<float>>& userVals) const {
    for (size_t u = 0; u < user.size(); ++u) {
      CornerVar cv;
      cv.name = userNames[u];
      cv.comps = user[u].comps;
      size_t off = 0;
      for (size_t w = 0; w < u; ++w) off += size_t(user[w].comps);
      for (int k = 0; k < 4; ++k)
        for (int c = 0; c < cv.comps; ++c) cv.corner[k][c] = userVals[size_t(idx[k])][off + size_t(c)];
      surf.vars().push_back(cv);
    }
  }
};

/// One face's corners (loops concatenated), outlines and user values.
struct Face {
  std::vector<Corner> cs;
  std::vector<std::vector<V3d>> loops;
  std::vector<std::vector<float>> userVals;
};

/// A face as bilinear patches: a convex quadrilateral one, a convex face a
/// fan of triangles, a concave or holed one triangulated in its plane.
void faceSurfaces(const Face& face, const MeshPrimvars& pv, const std::shared_ptr<const Attributes>& attrs, bool flip,
                  std::vector<std::unique_ptr<Surface>>& out) {
  const auto& loops = face.loops;
  const auto& cs = face.cs;
  V3d n = newell(loops[0]);
  if (!(n.length2() > 0.0) || !std::isfinite(n.length2())) return;  // zero-area face: nothing to see
  const V3d un = n.normalized();
  const V3f fn = V3f(float(un.x), float(un.y), float(un.z)) * (flip ? -1.f : 1.f);
  // Planar: every corner within a tiny distance of the plane.
  bool planar = true;
  double scale = 0;
  for (auto& p : loops[0]) scale = std::max(scale, (p - loops[0][0]).length());
  for (auto& p : loops[0])
    if (std::abs((p - loops[0][0]).dot(un)) > 1e-6 * scale) planar = false;
  auto triangle = [&](int a, int b, int c, const V3f& faceN) {
    Corner q[4] = {cs[size_t(a)], cs[size_t(b)], cs[size_t(c)], cs[size_t(c)]};
    out.push_back(std::make_unique<BilinearPatch>(q, pv.has, faceN, attrs, flip));
    const int idx[4] = {a, b, c, c};
    pv.attach(*out.back(), idx, face.userVals);
  };
  const size_t outline = loops[0].size();
  if (loops.size() == 1 && convex(loops[0], un)) {
    if (outline == 4) {
      Corner q[4] = {cs[0], cs[1], cs[3], cs[2]};
      out.push_back(std::make_unique<BilinearPatch>(q, pv.has, planar ? fn : V3f(0.f), attrs, flip));
      const int idx[4] = {0, 1, 3, 2};
      pv.attach(*out.back(), idx, face.userVals);
    } else {
      // A fan of triangles, each a patch whose 01 and 11 corners meet.
      for (size_t k = 1; k + 1 < outline; ++k) triangle(0, int(k), int(k + 1), planar ? fn : V3f(0.f));
    }
    return;
  }
  // Concave or holed: triangulate in the plane of the outline, keeping
  // every corner's data. Triangles keep the loop's orientation.
  V3d e1 = std::abs(un.x) < 0.9 ? V3d(1, 0, 0) : V3d(0, 1, 0);
  e1 = (e1 - un * un.dot(e1)).normalized();
  const V3d e2 = un.cross(e1);
  std::vector<std::vector<Imath::V2d>> flat;
  for (auto& loop : loops) {
    std::vector<Imath::V2d> l;
    for (auto& p : loop) l.push_back(Imath::V2d((p - loops[0][0]).dot(e1), (p - loops[0][0]).dot(e2)));
    flat.push_back(std::move(l));
  }
  std::vector<int> tris = triangulate(flat);
  for (size_t k = 0; k + 2 < tris.size(); k += 3) triangle(tris[k], tris[k + 1], tris[k + 2], fn);
}

}  // namespace

namespace {
/// Face f (its loops from loopIdx, its corners from corner) as makePolygons
/// makes it.
void makeFace(const PolygonMesh& mesh, const Param& pp, const MeshPrimvars& pv, const M44d& toCamera,
              const M44d& invT, const std::shared_ptr<const Attributes>& attrs, bool flip, int f, size_t loopIdx,
              size_t corner, Face& face, std::vector<std::unique_ptr<Surface>>& out) {
  // The face's arrays keep their capacity from face to face.
  face.loops.resize(size_t(mesh.loopsPerFace[size_t(f)]));
  face.cs.clear();
  face.userVals.clear();
  for (int l = 0; l < mesh.loopsPerFace[size_t(f)]; ++l, ++loopIdx) {
    std::vector<V3d>& loop = face.loops[size_t(l)];
    loop.clear();
    for (int k = 0; k < mesh.vertsPerLoop[loopIdx]; ++k, ++corner) {
      int vi = mesh.indices[corner];
      Corner c;
      const double* p = &pp.nums[size_t(vi) * 3];
      toCamera.multVecMatrix(V3d(p[0], p[1], p[2]), c.P);
      pv.standardAt(vi, f, int(corner), invT, flip, *attrs, c);
      loop.push_back(c.P);
      face.cs.push_back(c);
      face.userVals.push_back(pv.userAt(vi, f, int(corner)));
    }
  }
  faceSurfaces(face, pv, attrs, flip, out);
}

const Param& pointsOf(const PolygonMesh& mesh, const FileLoc& loc) {
  const Param* pp = mesh.params.find("P");
  if (!pp) throw SceneError(loc, "polygon has no \"P\"");
  if (pp->nums.size() % 3 != 0) throw SceneError(pp->loc, "\"P\" needs a multiple of 3 values");
  return *pp;
}
}  // namespace

void makePolygons(const PolygonMesh& mesh, const M44d& toCamera, std::shared_ptr<const Attributes> attrs,
                  bool flip, const FileLoc& loc, Diagnostics& diag, std::vector<std::unique_ptr<Surface>>& out) {
  const Param& pp = pointsOf(mesh, loc);
  const int nP = int(pp.nums.size() / 3);
  const int nFaces = int(mesh.loopsPerFace.size());
  const size_t corners = checkTopology(mesh, nP, loc);
  const MeshPrimvars pv(mesh, nP, size_t(nFaces), corners, diag);
  const M44d invT = toCamera.inverse();
  size_t loopIdx = 0, corner = 0;
  Face face;
  for (int f = 0; f < nFaces; ++f) {
    makeFace(mesh, pp, pv, toCamera, invT, attrs, flip, f, loopIdx, corner, face, out);
    for (int l = 0; l < mesh.loopsPerFace[size_t(f)]; ++l) corner += size_t(mesh.vertsPerLoop[loopIdx++]);
  }
}

namespace {
std::atomic<int64_t> g_shapesMade{0};
}
int64_t PolygonShape::made() { return g_shapesMade.load(); }

PolygonShape::PolygonShape(PolygonMesh m, const FileLoc& loc, Diagnostics& diag) : mesh(std::move(m)) {
  ++g_shapesMade;
  const Param& pp = pointsOf(mesh, loc);
  nP = int(pp.nums.size() / 3);
  corners = checkTopology(mesh, nP, loc);
  MeshPrimvars(mesh, nP, mesh.loopsPerFace.size(), corners, diag);  // its warnings, once, now
  // Each face's first loop and corner, and the faces in the Morton order
  // of their first corners (10 bits an axis in the points' box; ties by
  // index): a run of that order is a region of the mesh.
  const size_t nf = mesh.loopsPerFace.size();
  loop0.resize(nf), corner0.resize(nf);
  Imath::Box3d box;
  for (int i = 0; i < nP; ++i) box.extendBy(V3d(pp.nums[size_t(i) * 3], pp.nums[size_t(i) * 3 + 1], pp.nums[size_t(i) * 3 + 2]));
  std::vector<V3d> first(nf);
  size_t loop = 0, corner = 0;
  for (size_t f = 0; f < nf; ++f) {
    loop0[f] = uint32_t(loop), corner0[f] = uint32_t(corner);
    const double* p = &pp.nums[size_t(mesh.indices[corner]) * 3];
    first[f] = V3d(p[0], p[1], p[2]);
    for (int l = 0; l < mesh.loopsPerFace[f]; ++l) corner += size_t(mesh.vertsPerLoop[loop++]);
  }
  order = mortonOrder(first, box);
}

PolygonFaces::PolygonFaces(std::shared_ptr<const PolygonShape> shape, const M44d& toCamera,
                           std::shared_ptr<const Attributes> attrs, bool flip, const FileLoc& loc)
    : shape_(std::move(shape)), toCamera_(toCamera), invT_(toCamera.inverse()), attrs_(std::move(attrs)), flip_(flip),
      loc_(loc) {
  boxBlocks();
}

Box3f PolygonFaces::piecesBound(size_t i0, size_t i1) const {
  const PolygonMesh& mesh = shape_->mesh;
  const Param& pp = *mesh.params.find("P");
  Box3f b;
  for (size_t i = i0; i < i1; ++i) {
    const uint32_t f = shape_->order[i];
    size_t corner = shape_->corner0[f], loop = shape_->loop0[f];
    for (int l = 0; l < mesh.loopsPerFace[f]; ++l, ++loop)
      for (int k = 0; k < mesh.vertsPerLoop[loop]; ++k) {
        const double* p = &pp.nums[size_t(mesh.indices[corner++]) * 3];
        V3d c;
        toCamera_.multVecMatrix(V3d(p[0], p[1], p[2]), c);
        b.extendBy(V3f(c));
      }
  }
  return b;
}

void PolygonFaces::make(size_t i0, size_t i1, Diagnostics& diag, std::vector<std::unique_ptr<Surface>>& out) const {
  const PolygonShape& sh = *shape_;
  const Param& pp = *sh.mesh.params.find("P");
  const MeshPrimvars pv(sh.mesh, sh.nP, sh.mesh.loopsPerFace.size(), sh.corners, diag);
  Face face;
  for (size_t i = i0; i < i1; ++i) {
    const uint32_t f = sh.order[i];
    makeFace(sh.mesh, pp, pv, toCamera_, invT_, attrs_, flip_, int(f), sh.loop0[f], sh.corner0[f], face, out);
  }
}

}  // namespace spangle
