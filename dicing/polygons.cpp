#include "dicing/polygons.h"

#include <algorithm>
#include <string>

namespace spangle {

// ---------------------------------------------------------------- patches

BilinearPatch::BilinearPatch(const Corner c[4], unsigned has, const V3f& faceNormal,
                             std::shared_ptr<const Attributes> attrs, bool flipNormals)
    : Surface(std::move(attrs), flipNormals), has_(has), faceNormal_(faceNormal) {
  for (int i = 0; i < 4; ++i) c_[i] = c[i];
}

template <class T>
static T bilerp(const T& a, const T& b, const T& c, const T& d, float u, float v) {
  return (a * (1 - u) + b * u) * (1 - v) + (c * (1 - u) + d * u) * v;
}

void BilinearPatch::eval(float u, float v, V3f& P, V3f& dPdu, V3f& dPdv) const {
  const V3f &a = c_[0].P, &b = c_[1].P, &c = c_[2].P, &d = c_[3].P;
  P = bilerp(a, b, c, d, u, v);
  dPdu = (b - a) * (1 - v) + (d - c) * v;
  dPdv = (c - a) * (1 - u) + (d - b) * u;
}

void BilinearPatch::edgeEnds(int e, V3f& a, V3f& b) const {
  static const int ends[4][2] = {{0, 1}, {1, 3}, {2, 3}, {0, 2}};  // corners 00 10 01 11
  a = c_[ends[e][0]].P;
  b = c_[ends[e][1]].P;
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
    } else {
      g.s[k] = u;
      g.t[k] = v;
    }
  }
  fillVars(g);
}

// ------------------------------------------------------------- trimmed

TrimmedPolygon::TrimmedPolygon(const std::vector<std::vector<V3f>>& loops, const V3f& normal, const C3f& Cs,
                               const C3f& Os, std::shared_ptr<const Attributes> attrs, bool flipNormals)
    : Surface(std::move(attrs), flipNormals), normal_(normal), Cs_(Cs), Os_(Os) {
  origin_ = loops[0][0];
  // e1 along the longest outline edge from the origin's side, e2 = n x e1.
  V3f e1(0.f);
  for (size_t i = 0; i < loops[0].size(); ++i) {
    V3f e = loops[0][(i + 1) % loops[0].size()] - loops[0][i];
    e = e - normal * normal.dot(e);
    if (e.length2() > e1.length2()) e1 = e;
  }
  e1_ = normalizeOr(e1, V3f(1, 0, 0));
  e2_ = normal.cross(e1_);
  Box2f b;
  for (auto& loop : loops) {
    for (size_t i = 0; i < loop.size(); ++i) {
      V3f p = loop[i] - origin_, q = loop[(i + 1) % loop.size()] - origin_;
      V2f a(p.dot(e1_), p.dot(e2_)), c(q.dot(e1_), q.dot(e2_));
      edgesA_.push_back(a);
      edgesB_.push_back(c);
      b.extendBy(a);
    }
  }
  x0_ = b.min.x, y0_ = b.min.y;
  w_ = std::max(b.max.x - b.min.x, 1e-20f), h_ = std::max(b.max.y - b.min.y, 1e-20f);
}

void TrimmedPolygon::eval(float u, float v, V3f& P, V3f& dPdu, V3f& dPdv) const {
  P = origin_ + e1_ * (x0_ + u * w_) + e2_ * (y0_ + v * h_);
  dPdu = e1_ * w_;
  dPdv = e2_ * h_;
}

void TrimmedPolygon::fillVariables(Grid& g) const {
  const size_t n = size_t(g.verts());
  V3f nn = flipNormals() ? -normal_ : normal_;
  for (size_t k = 0; k < n; ++k) {
    g.N[k] = g.Ng[k] = nn;
    g.s[k] = g.u[k];
    g.t[k] = g.v[k];
    g.Cs[k] = Cs_;
    g.Os[k] = Os_;
  }
  fillVars(g);
}

bool TrimmedPolygon::inside(float u, float v) const {
  // Even-odd rule: count crossings of a ray towards +x, half-open in y.
  float x = x0_ + u * w_, y = y0_ + v * h_;
  bool in = false;
  for (size_t i = 0; i < edgesA_.size(); ++i) {
    const V2f &a = edgesA_[i], &b = edgesB_[i];
    if ((a.y > y) != (b.y > y)) {
      float xc = a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y);
      if (xc > x) in = !in;
    }
  }
  return in;
}

// ------------------------------------------------------------ building

namespace {

/// Newell's normal of a loop (unnormalized; length = twice the area).
V3f newell(const std::vector<V3f>& loop) {
  V3f n(0.f);
  for (size_t i = 0; i < loop.size(); ++i) {
    const V3f &a = loop[i], &b = loop[(i + 1) % loop.size()];
    n.x += (a.y - b.y) * (a.z + b.z);
    n.y += (a.z - b.z) * (a.x + b.x);
    n.z += (a.x - b.x) * (a.y + b.y);
  }
  return n;
}

bool convex(const std::vector<V3f>& loop, const V3f& n) {
  size_t m = loop.size();
  for (size_t i = 0; i < m; ++i) {
    V3f e0 = loop[(i + 1) % m] - loop[i], e1 = loop[(i + 2) % m] - loop[(i + 1) % m];
    if (e0.cross(e1).dot(n) < -1e-12f * e0.length() * e1.length()) return false;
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

}  // namespace

void makePolygons(const PolygonMesh& mesh, const M44d& toCamera, std::shared_ptr<const Attributes> attrs,
                  bool flip, const FileLoc& loc, Diagnostics& diag, std::vector<std::unique_ptr<Surface>>& out) {
  const Param* pp = mesh.params.find("P");
  if (!pp) throw SceneError(loc, "polygon has no \"P\"");
  if (pp->nums.size() % 3 != 0) throw SceneError(pp->loc, "\"P\" needs a multiple of 3 values");
  const int nP = int(pp->nums.size() / 3);
  const int nFaces = int(mesh.loopsPerFace.size());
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

  // Primitive variables with their storage classes and sizes checked.
  auto primvar = [&](const char* name, PClass defCls, int comps) {
    Primvar v;
    const Param* p = mesh.params.find(name);
    if (!p) return v;
    v.cls = p->decl ? p->decl->cls : defCls;
    v.comps = comps;
    size_t expect = 0;
    switch (v.cls) {
      case PClass::Constant: expect = 1; break;
      case PClass::Uniform: expect = size_t(nFaces); break;
      case PClass::FaceVarying:
      case PClass::FaceVertex: expect = cornersTotal; break;
      default: expect = size_t(nP); break;
    }
    if (p->nums.size() != expect * size_t(comps)) {
      diag.warn("primvar size " + std::string(name), p->loc,
                std::string("\"") + name + "\" (" + className(v.cls) + ") needs " +
                    std::to_string(expect * size_t(comps)) + " values, got " + std::to_string(p->nums.size()) +
                    "; ignored");
      return Primvar{};
    }
    v.p = p;
    return v;
  };
  Primvar pvN = primvar("N", PClass::Varying, 3), pvCs = primvar("Cs", PClass::Varying, 3),
          pvOs = primvar("Os", PClass::Varying, 3), pvST = primvar("st", PClass::Varying, 2),
          pvS = primvar("s", PClass::Varying, 1), pvT = primvar("t", PClass::Varying, 1);
  unsigned has = (pvN.present() ? BilinearPatch::kN : 0u) | (pvCs.present() ? BilinearPatch::kCs : 0u) |
                 (pvOs.present() ? BilinearPatch::kOs : 0u) |
                 (pvST.present() || (pvS.present() && pvT.present()) ? BilinearPatch::kST : 0u);
  const M44d invT = toCamera.inverse();

  // User primitive variables: declared floats or triples, bound to shader
  // parameters of the same name.
  static const char* standard[] = {"P", "N", "Cs", "Os", "st", "s", "t", "Pw", "Pz", "Np"};
  std::vector<Primvar> user;
  std::vector<std::string> userNames;
  for (const Param& p : mesh.params.items()) {
    if (std::find(std::begin(standard), std::end(standard), p.name) != std::end(standard)) continue;
    if (!p.decl || p.decl->isString() || p.decl->arraySize != 1 ||
        (p.decl->components() != 1 && p.decl->components() != 3)) {
      diag.warn("primvar undeclared " + p.name, p.loc,
                "primitive variable \"" + p.name + "\" needs a float, color, point, vector or normal declaration; ignored");
      continue;
    }
    Primvar v = primvar(p.name.c_str(), PClass::Varying, p.decl->components());
    if (!v.present()) continue;
    user.push_back(v);
    userNames.push_back(p.name);
  }
  std::vector<std::vector<float>> userVals;  // per corner of the current face
  auto addVars = [&](Surface& surf, const int* idx) {
    for (size_t u = 0; u < user.size(); ++u) {
      CornerVar cv;
      cv.name = userNames[u];
      cv.comps = user[u].comps;
      size_t off = 0;
      for (size_t w = 0; w < u; ++w) off += size_t(user[w].comps);
      for (int k = 0; k < 4; ++k)
        for (int c = 0; c < cv.comps; ++c) {
          if (idx) {
            cv.corner[k][c] = userVals[size_t(idx[k])][off + size_t(c)];
          } else {  // average over the face's corners
            float sum = 0;
            for (auto& cvv : userVals) sum += cvv[off + size_t(c)];
            cv.corner[k][c] = sum / float(userVals.size());
          }
        }
      surf.vars().push_back(cv);
    }
  };

  size_t loopIdx = 0, corner = 0;
  std::vector<Corner> cs;
  std::vector<std::vector<V3f>> loops;
  for (int f = 0; f < nFaces; ++f) {
    loops.clear();
    cs.clear();
    userVals.clear();
    for (int l = 0; l < mesh.loopsPerFace[size_t(f)]; ++l, ++loopIdx) {
      std::vector<V3f> loop;
      for (int k = 0; k < mesh.vertsPerLoop[loopIdx]; ++k, ++corner) {
        int vi = mesh.indices[corner];
        const double* p = &pp->nums[size_t(vi) * 3];
        Corner c;
        c.P = xformPoint(toCamera, V3f(float(p[0]), float(p[1]), float(p[2])));
        if (pvN.present()) {
          const double* n = pvN.at(vi, f, int(corner));
          c.N = normalizeOr(xformNormal(invT, V3f(float(n[0]), float(n[1]), float(n[2]))), V3f(0.f));
          if (flip) c.N = -c.N;
        }
        C3f cs0 = attrs->Cs, os0 = attrs->Os;
        if (pvCs.present()) {
          const double* x = pvCs.at(vi, f, int(corner));
          cs0 = C3f(float(x[0]), float(x[1]), float(x[2]));
        }
        if (pvOs.present()) {
          const double* x = pvOs.at(vi, f, int(corner));
          os0 = C3f(float(x[0]), float(x[1]), float(x[2]));
        }
        c.Cs = cs0;
        c.Os = os0;
        if (pvST.present()) {
          const double* x = pvST.at(vi, f, int(corner));
          c.s = float(x[0]), c.t = float(x[1]);
        } else if (pvS.present() && pvT.present()) {
          c.s = float(pvS.at(vi, f, int(corner))[0]);
          c.t = float(pvT.at(vi, f, int(corner))[0]);
        }
        loop.push_back(c.P);
        if (l == 0) {
          cs.push_back(c);
          std::vector<float> vals;
          for (const Primvar& u : user) {
            const double* x = u.at(vi, f, int(corner));
            for (int q = 0; q < u.comps; ++q) vals.push_back(float(x[q]));
          }
          userVals.push_back(std::move(vals));
        }
      }
      loops.push_back(std::move(loop));
    }
    V3f n = newell(loops[0]);
    if (!(n.length2() > 0.f) || !isFinite(n)) continue;  // zero-area face: nothing to see
    V3f un = n.normalized();
    if (flip) un = -un;
    bool simple = loops.size() == 1 && convex(loops[0], n);
    if (!simple) {
      // Even-odd fill of the plane rectangle; corner data is averaged.
      C3f Cs(0.f), Os(0.f);
      for (auto& c : cs) Cs += c.Cs, Os += c.Os;
      Cs /= float(cs.size());
      Os /= float(cs.size());
      out.push_back(std::make_unique<TrimmedPolygon>(loops, n.normalized(), Cs, Os, attrs, flip));
      addVars(*out.back(), nullptr);
      continue;
    }
    // Planar test: every corner within a tiny distance of the plane.
    bool planar = true;
    float scale = 0.f;
    for (auto& c : cs) scale = std::max(scale, (c.P - cs[0].P).length());
    for (auto& c : cs)
      if (std::abs((c.P - cs[0].P).dot(n.normalized())) > 1e-4f * scale) planar = false;
    V3f faceN = planar ? un : V3f(0.f);
    if (cs.size() == 4) {
      Corner q[4] = {cs[0], cs[1], cs[3], cs[2]};
      out.push_back(std::make_unique<BilinearPatch>(q, has, faceN, attrs, flip));
      const int idx[4] = {0, 1, 3, 2};
      addVars(*out.back(), idx);
      continue;
    }
    // Convex: a fan of triangles, each a patch whose 01 and 11 corners meet.
    for (size_t k = 1; k + 1 < cs.size(); ++k) {
      Corner q[4] = {cs[0], cs[k], cs[k + 1], cs[k + 1]};
      out.push_back(std::make_unique<BilinearPatch>(q, has, planar ? un : V3f(0.f), attrs, flip));
      const int idx[4] = {0, int(k), int(k + 1), int(k + 1)};
      addVars(*out.back(), idx);
    }
  }
}

}  // namespace spangle
