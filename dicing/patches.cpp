#include "dicing/patches.h"

#include "dicing/face_source.h"

#include "dicing/patches_internal.h"
#include "dicing/polygons.h"
#include "dicing/primvars.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

namespace spangle {

using namespace patch_detail;

namespace {

constexpr int kMaxOrder = 16;  // NURBS order (degree + 1) at most

/// Bernstein polynomials B_i^n(t), i = 0..n, and their derivatives.
void bernstein(int n, double t, double* b, double* db) {
  double lower[kMaxOrder + 1];
  // B^(n-1) first (for the derivative), then raise once more.
  auto basis = [&](int m, double* out) {
    out[0] = 1;
    const double s = 1 - t;
    for (int j = 1; j <= m; ++j) {
      double saved = 0;
      for (int k = 0; k < j; ++k) {
        double tmp = out[k];
        out[k] = saved + s * tmp;
        saved = t * tmp;
      }
      out[j] = saved;
    }
  };
  if (n == 0) {
    b[0] = 1;
    if (db) db[0] = 0;
    return;
  }
  basis(n - 1, lower);
  if (db)
    for (int i = 0; i <= n; ++i) db[i] = n * ((i > 0 ? lower[i - 1] : 0.0) - (i < n ? lower[i] : 0.0));
  basis(n, b);
}

/// de Casteljau on a row of homogeneous points: exact at t = 0 and t = 1.
V4d casteljau(std::vector<V4d> p, double t) {
  if (t <= 0) return p.front();
  if (t >= 1) return p.back();
  for (size_t n = p.size(); n > 1; --n)
    for (size_t i = 0; i + 1 < n; ++i) p[i] = p[i] + (p[i + 1] - p[i]) * t;
  return p[0];
}
double casteljau1(std::vector<double> p, double t) {
  if (t <= 0) return p.front();
  if (t >= 1) return p.back();
  for (size_t n = p.size(); n > 1; --n)
    for (size_t i = 0; i + 1 < n; ++i) p[i] = p[i] + (p[i + 1] - p[i]) * t;
  return p[0];
}

/// The part [a, b] of a Bezier curve given by p (in place).
void subCurve(V4d* p, int n, int stride, double a, double b) {
  std::vector<V4d> q(size_t(n) + 1);
  for (int i = 0; i <= n; ++i) q[size_t(i)] = p[i * stride];
  // Right part of a split at a: the last point of each de Casteljau level.
  if (a > 0) {
    std::vector<V4d> r(size_t(n) + 1), lvl = q;
    r[size_t(n)] = lvl[size_t(n)];
    for (int k = 1; k <= n; ++k) {
      for (int i = 0; i <= n - k; ++i) lvl[size_t(i)] = lvl[size_t(i)] + (lvl[size_t(i) + 1] - lvl[size_t(i)]) * a;
      r[size_t(n - k)] = lvl[size_t(n - k)];
    }
    q = r;
  }
  if (b < 1) {
    const double t = a < 1 ? (b - a) / (1 - a) : 0;
    std::vector<V4d> l(size_t(n) + 1), lvl = q;
    l[0] = lvl[0];
    for (int k = 1; k <= n; ++k) {
      for (int i = 0; i <= n - k; ++i) lvl[size_t(i)] = lvl[size_t(i)] + (lvl[size_t(i) + 1] - lvl[size_t(i)]) * t;
      l[size_t(k)] = lvl[0];
    }
    q = l;
  }
  for (int i = 0; i <= n; ++i) p[i * stride] = q[size_t(i)];
}

V3f project(const V4d& h) { return V3f(float(h.x / h.w), float(h.y / h.w), float(h.z / h.w)); }


}  // namespace

BezierPatch::BezierPatch(int degU, int degV, std::vector<V4d> cp, const double range[4],
                         std::shared_ptr<const Attributes> attrs, bool flipNormals)
    : Surface(std::move(attrs), flipNormals), degU_(degU), degV_(degV), cp_(std::move(cp)) {
  for (int k = 0; k < 4; ++k) range_[k] = range[k];
  for (const V4d& p : cp_) rational_ |= p.w != 1.0;
  netReversed(cp_.data(), degU_, degV_, reversed_);
}

namespace patch_detail {

void netReversed(const V4d* cp, int degU, int degV, bool reversed[4]) {
  const int nu = degU + 1;
  auto at = [&](int i, int j) { return cp[size_t(j) * size_t(nu) + size_t(i)]; };
  // Canonical direction of each side: from the smaller end control point.
  reversed[0] = lessPos(at(degU, 0), at(0, 0));
  reversed[1] = lessPos(at(degU, degV), at(degU, 0));
  reversed[2] = lessPos(at(degU, degV), at(0, degV));
  reversed[3] = lessPos(at(0, degV), at(0, 0));
}

void netSideRow(const V4d* cp, int degU, int degV, const bool reversed[4], int s, std::vector<V4d>& row) {
  const int nu = degU + 1;
  row.clear();
  if (s == 0 || s == 2) {
    const int j = s == 0 ? 0 : degV;
    for (int i = 0; i <= degU; ++i) row.push_back(cp[size_t(j) * size_t(nu) + size_t(i)]);
  } else {
    const int i = s == 3 ? 0 : degU;
    for (int j = 0; j <= degV; ++j) row.push_back(cp[size_t(j) * size_t(nu) + size_t(i)]);
  }
  if (reversed[s]) std::reverse(row.begin(), row.end());
}

std::vector<uint32_t> netsOrder(const std::vector<std::vector<V4d>>& nets) {
  Imath::Box3d box;
  std::vector<V3d> first(nets.size());
  for (size_t k = 0; k < first.size(); ++k) {
    const V4d& h = nets[k][0];
    first[k] = V3d(h.x / h.w, h.y / h.w, h.z / h.w);
    box.extendBy(first[k]);
  }
  return mortonOrder(first, box);
}

}  // namespace patch_detail

namespace {
/// A net's homogeneous point and partial derivatives at (u, v).
void netHomogeneous(const V4d* cp, int degU, int degV, double u, double v, V4d& S, V4d& Su, V4d& Sv) {
  double bu[kMaxOrder + 1], dbu[kMaxOrder + 1], bv[kMaxOrder + 1], dbv[kMaxOrder + 1];
  bernstein(degU, u, bu, dbu);
  bernstein(degV, v, bv, dbv);
  S = Su = Sv = V4d(0, 0, 0, 0);
  const int nu = degU + 1;
  for (int j = 0; j <= degV; ++j) {
    V4d row(0, 0, 0, 0), rowU(0, 0, 0, 0);
    for (int i = 0; i <= degU; ++i) {
      const V4d& p = cp[size_t(j) * size_t(nu) + size_t(i)];
      row += p * bu[i];
      rowU += p * dbu[i];
    }
    S += row * bv[j];
    Su += rowU * bv[j];
    Sv += row * dbv[j];
  }
}

/// A net's point and derivatives at (u, v), projected.
void netEval(const V4d* cp, int degU, int degV, double u, double v, V3f& P, V3f& dPdu, V3f& dPdv) {
  V4d S, Su, Sv;
  netHomogeneous(cp, degU, degV, u, v, S, Su, Sv);
  const double w = S.w;
  const V3d p(S.x / w, S.y / w, S.z / w);
  P = toFloat(p);
  dPdu = toFloat((V3d(Su.x, Su.y, Su.z) - p * Su.w) / w);
  dPdv = toFloat((V3d(Sv.x, Sv.y, Sv.z) - p * Sv.w) / w);
}
}  // namespace

void BezierPatch::evalHomogeneous(double u, double v, V4d& S, V4d& Su, V4d& Sv) const {
  netHomogeneous(cp_.data(), degU_, degV_, u, v, S, Su, Sv);
}

void BezierPatch::eval(double u, double v, V3f& P, V3f& dPdu, V3f& dPdv) const {
  netEval(cp_.data(), degU_, degV_, u, v, P, dPdu, dPdv);
}

V3f patch_detail::netUnitNormal(const V4d* cp, int degU, int degV, double u, double v) {
  V3f P, du, dv;
  netEval(cp, degU, degV, u, v, P, du, dv);
  const V3f n = du.cross(dv);
  return n.length2() > 1e-30f ? n.normalized() : V3f(0.f);
}

Box3f BezierPatch::bound(double u0, double u1, double v0, double v1) const {
  // The control points of the sub-patch: its convex hull holds it (for
  // positive weights).
  std::vector<V4d> sub = cp_;
  const int nu = degU_ + 1, nv = degV_ + 1;
  if (u0 > 0 || u1 < 1)
    for (int j = 0; j < nv; ++j) subCurve(&sub[size_t(j) * size_t(nu)], degU_, 1, u0, u1);
  if (v0 > 0 || v1 < 1)
    for (int i = 0; i < nu; ++i) subCurve(&sub[size_t(i)], degV_, nu, v0, v1);
  Box3f b;
  for (const V4d& p : sub) {
    if (!(p.w > 0)) return Surface::bound(u0, u1, v0, v1);
    b.extendBy(project(p));
  }
  // Float rounding of the projected points.
  const float pad = 1e-6f * (std::abs(b.max.z) + std::abs(b.min.z) + (b.max - b.min).length());
  b.min -= V3f(pad);
  b.max += V3f(pad);
  return b;
}

void BezierPatch::sideRow(int s, std::vector<V4d>& row) const { netSideRow(cp_.data(), degU_, degV_, reversed_, s, row); }

V3f BezierPatch::sidePoint(int s, double t, V3f* N) const {
  if (N) *N = V3f(0.f);  // (the neighbour's normal there depends on its own points)
  std::vector<V4d> row;
  sideRow(s, row);
  return project(casteljau(std::move(row), t));
}

double BezierPatch::netValue(const VertexNet& n, int c, double u, double v) const {
  double bu[kMaxOrder + 1], bv[kMaxOrder + 1];
  bernstein(degU_, u, bu, nullptr);
  bernstein(degV_, v, bv, nullptr);
  const int nu = degU_ + 1;
  double sum = 0;
  for (int j = 0; j <= degV_; ++j)
    for (int i = 0; i <= degU_; ++i)
      sum += bu[i] * bv[j] * n.values[(size_t(j) * size_t(nu) + size_t(i)) * size_t(n.comps) + size_t(c)];
  return sum;
}

double BezierPatch::sideNetValue(const VertexNet& n, int c, int s, double t) const {
  const int nu = degU_ + 1;
  std::vector<double> row;
  auto val = [&](int i, int j) { return n.values[(size_t(j) * size_t(nu) + size_t(i)) * size_t(n.comps) + size_t(c)]; };
  if (s == 0 || s == 2)
    for (int i = 0; i <= degU_; ++i) row.push_back(val(i, s == 0 ? 0 : degV_));
  else
    for (int j = 0; j <= degV_; ++j) row.push_back(val(s == 3 ? 0 : degU_, j));
  if (reversed_[s]) std::reverse(row.begin(), row.end());
  return casteljau1(std::move(row), t);
}

namespace {
const CornerVar* findCorner(const std::vector<CornerVar>& v, const char* name) {
  for (auto& c : v)
    if (c.name == name) return &c;
  return nullptr;
}
const VertexNet* findNet(const std::vector<VertexNet>& v, const char* name) {
  for (auto& n : v)
    if (n.name == name) return &n;
  return nullptr;
}
float bilerpCorner(const CornerVar& c, int k, float u, float v) {
  return (c.corner[0][k] * (1 - u) + c.corner[1][k] * u) * (1 - v) + (c.corner[2][k] * (1 - u) + c.corner[3][k] * u) * v;
}
}  // namespace

namespace patch_detail {
bool isStd(const std::string& n) { return standardComponents(n) > 0; }
}  // namespace patch_detail

void BezierPatch::fillVariables(Grid& g) const {
  geometricNormals(g);
  fillVars(g);  // user corner variables
  const size_t n = size_t(g.verts());
  const Attributes& at = attributes();
  const VertexNet *nCs = findNet(nets_, "Cs"), *nOs = findNet(nets_, "Os"), *ns = findNet(nets_, "s"),
                  *nt = findNet(nets_, "t");
  const CornerVar *cCs = findCorner(cornerStd_, "Cs"), *cOs = findCorner(cornerStd_, "Os"),
                  *cs = findCorner(cornerStd_, "s"), *ct = findCorner(cornerStd_, "t");
  // User vertex nets after the corner variables.
  std::vector<const VertexNet*> user;
  for (auto& nn : nets_)
    if (!isStd(nn.name)) user.push_back(&nn);
  const int base = g.nvars;
  g.nvars = base + int(user.size());
  if (g.vars.size() < size_t(g.nvars)) g.vars.resize(size_t(g.nvars));
  for (size_t k = 0; k < user.size(); ++k) {
    GridVar& gv = g.vars[size_t(base) + k];
    gv.name = user[k]->name;
    gv.comps = user[k]->comps;
    gv.data.resize(n * size_t(gv.comps));
  }
  for (size_t k = 0; k < n; ++k) {
    const float u = g.u[k], v = g.v[k];
    auto color = [&](const VertexNet* net, const CornerVar* c, const C3f& def) {
      if (net) return C3f(float(netValue(*net, 0, u, v)), float(netValue(*net, 1, u, v)), float(netValue(*net, 2, u, v)));
      if (c) return C3f(bilerpCorner(*c, 0, u, v), bilerpCorner(*c, 1, u, v), bilerpCorner(*c, 2, u, v));
      return def;
    };
    g.Cs[k] = color(nCs, cCs, at.Cs);
    g.Os[k] = color(nOs, cOs, at.Os);
    const float mu = float(range_[0] + (range_[1] - range_[0]) * u), mv = float(range_[2] + (range_[3] - range_[2]) * v);
    float ds, dt;  // TextureCoordinates over the mesh's (u, v)
    at.stAt(mu, mv, ds, dt);
    g.s[k] = ns ? float(netValue(*ns, 0, u, v)) : cs ? bilerpCorner(*cs, 0, u, v) : ds;
    g.t[k] = nt ? float(netValue(*nt, 0, u, v)) : ct ? bilerpCorner(*ct, 0, u, v) : dt;
    for (size_t q = 0; q < user.size(); ++q)
      for (int c = 0; c < user[q]->comps; ++c)
        g.vars[size_t(base) + q].data[k * size_t(user[q]->comps) + size_t(c)] = float(netValue(*user[q], c, u, v));
  }
  // Shaders see the mesh's parameters.
  for (size_t k = 0; k < n; ++k) {
    g.u[k] = float(range_[0] + (range_[1] - range_[0]) * g.u[k]);
    g.v[k] = float(range_[2] + (range_[3] - range_[2]) * g.v[k]);
  }
  g.du *= float(range_[1] - range_[0]);
  g.dv *= float(range_[3] - range_[2]);
}

V3f BezierPatch::unitNormal(double u, double v) const { return netUnitNormal(cp_.data(), degU_, degV_, u, v); }

void BezierPatch::sideVertex(int s, double t, Grid& g, size_t k) const {
  g.P[k] = sidePoint(s, t);
  // The normal from one patch of the mesh for every patch sharing the
  // vertex: a corner's owner, else the first of the side's two patches.
  V3f n(0.f);
  const int endCorner = t <= 0 ? kSideEnds[s][reversed_[s] ? 1 : 0] : t >= 1 ? kSideEnds[s][reversed_[s] ? 0 : 1] : -1;
  if (endCorner >= 0 && corner_[endCorner].net) {
    n = netUnitNormal(corner_[endCorner].net, degU_, degV_, corner_[endCorner].u, corner_[endCorner].v);
  } else {
    const V4d* net = cp_.data();
    int side = s;
    bool rev = reversed_[s];
    if (link_[s].net && link_[s].order < order_) net = link_[s].net, side = link_[s].side, rev = link_[s].reversed;
    // (Surface::sideParam for that patch's side)
    const double x = rev ? 1.0 - t : t;
    const double u = side == 1 ? 1.0 : side == 3 ? 0.0 : x, v = side == 0 ? 0.0 : side == 2 ? 1.0 : x;
    n = netUnitNormal(net, degU_, degV_, u, v);
  }
  if (n.length2() > 0.f) g.N[k] = g.Ng[k] = flipNormals() ? -n : n;
  const int ia = kSideEnds[s][reversed_[s] ? 1 : 0], ib = kSideEnds[s][reversed_[s] ? 0 : 1];
  const float f = float(t);
  auto cornerAlong = [&](const CornerVar& c, int comp) {
    return c.corner[ia][comp] + (c.corner[ib][comp] - c.corner[ia][comp]) * f;
  };
  auto color = [&](const char* name, C3f& out) {
    if (const VertexNet* n = findNet(nets_, name))
      out = C3f(float(sideNetValue(*n, 0, s, t)), float(sideNetValue(*n, 1, s, t)), float(sideNetValue(*n, 2, s, t)));
    else if (const CornerVar* c = findCorner(cornerStd_, name))
      out = C3f(cornerAlong(*c, 0), cornerAlong(*c, 1), cornerAlong(*c, 2));
  };
  color("Cs", g.Cs[k]);
  color("Os", g.Os[k]);
  auto scalar = [&](const char* name, float& out) {
    if (const VertexNet* n = findNet(nets_, name)) out = float(sideNetValue(*n, 0, s, t));
    else if (const CornerVar* c = findCorner(cornerStd_, name)) out = cornerAlong(*c, 0);
  };
  scalar("s", g.s[k]);
  scalar("t", g.t[k]);
  int q = 0;
  for (const CornerVar& cv : vars()) {
    GridVar& gv = g.vars[size_t(q++)];
    for (int c = 0; c < cv.comps; ++c) gv.data[k * size_t(cv.comps) + size_t(c)] = cornerAlong(cv, c);
  }
  for (const VertexNet& nn : nets_) {
    if (isStd(nn.name)) continue;
    GridVar& gv = g.vars[size_t(q++)];
    for (int c = 0; c < nn.comps; ++c) gv.data[k * size_t(nn.comps) + size_t(c)] = float(sideNetValue(nn, c, s, t));
  }
}

// ------------------------------------------------------------ bases

bool basisFromName(const std::string& name, PatchBasis& out) {
  static const struct {
    const char* name;
    double m[16];
    int step;
  } kBases[] = {
      {"bezier", {-1, 3, -3, 1, 3, -6, 3, 0, -3, 3, 0, 0, 1, 0, 0, 0}, 3},
      {"b-spline",
       {-1 / 6., 3 / 6., -3 / 6., 1 / 6., 3 / 6., -6 / 6., 3 / 6., 0, -3 / 6., 0, 3 / 6., 0, 1 / 6., 4 / 6., 1 / 6., 0},
       1},
      {"catmull-rom", {-0.5, 1.5, -1.5, 0.5, 1, -2.5, 2, -0.5, -0.5, 0, 0.5, 0, 0, 1, 0, 0}, 1},
      {"hermite", {2, 1, -2, 1, -3, -2, 3, -1, 0, 1, 0, 0, 1, 0, 0, 0}, 2},
      {"power", {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}, 4},
  };
  for (auto& b : kBases)
    if (name == b.name) {
      std::copy(b.m, b.m + 16, out.m);
      out.step = b.step;
      return true;
    }
  return false;
}

namespace patch_detail {

V4d homogeneous(const Param& P, size_t i, int comps, int nu, int nv, const M44d& m) {
  V4d h;
  if (comps == 4) h = V4d(P.nums[i * 4], P.nums[i * 4 + 1], P.nums[i * 4 + 2], P.nums[i * 4 + 3]);
  else if (comps == 1) h = V4d(nu > 1 ? double(i % size_t(nu)) / (nu - 1) : 0, nv > 1 ? double(i / size_t(nu)) / (nv - 1) : 0, P.nums[i], 1);
  else h = V4d(P.nums[i * 3], P.nums[i * 3 + 1], P.nums[i * 3 + 2], 1);
  // Row vector times the 4x4 matrix (rational points transform as such).
  return V4d(h.x * m[0][0] + h.y * m[1][0] + h.z * m[2][0] + h.w * m[3][0],
             h.x * m[0][1] + h.y * m[1][1] + h.z * m[2][1] + h.w * m[3][1],
             h.x * m[0][2] + h.y * m[1][2] + h.z * m[2][2] + h.w * m[3][2],
             h.x * m[0][3] + h.y * m[1][3] + h.z * m[2][3] + h.w * m[3][3]);
}

const Param* positions(const ParamList& pl, int& comps, const FileLoc& loc, const char* what) {
  if (const Param* p = pl.find("Pw")) return comps = 4, p;
  if (const Param* p = pl.find("P")) return comps = 3, p;
  if (const Param* p = pl.find("Pz")) return comps = 1, p;
  throw SceneError(loc, std::string(what) + " has no \"P\", \"Pw\" or \"Pz\"");
}

MeshLinks linkNets(const std::vector<const V4d*>& nets, int degU, int degV, int nup, int nvp, bool uper, bool vper) {
  MeshLinks L;
  const size_t n = nets.size();
  L.sides.resize(n * 4), L.corners.resize(n * 4), L.reversed.resize(n * 4);
  std::vector<bool> rev(n * 4);
  for (size_t k = 0; k < n; ++k) {
    bool r[4];
    netReversed(nets[k], degU, degV, r);
    for (int c = 0; c < 4; ++c) L.reversed[k * 4 + size_t(c)] = r[c];
  }
  const int nu = degU + 1;
  auto cornerPoint = [&](int k, int c) -> const V4d& {
    return nets[size_t(k)][size_t((c >> 1) * degV * nu + (c & 1) * degU)];
  };
  auto at = [&](int iu, int iv) {
    if (uper) iu = (iu % nup + nup) % nup;
    if (vper) iv = (iv % nvp + nvp) % nvp;
    if (iu < 0 || iu >= nup || iv < 0 || iv >= nvp) return -1;
    return iv * nup + iu;
  };
  std::vector<V4d> a, b;
  for (int iv = 0; iv < nvp; ++iv)
    for (int iu = 0; iu < nup; ++iu) {
      const int me = at(iu, iv);
      // Sides: 0 v=0, 1 u=1, 2 v=1, 3 u=0. Neighbours only where the sides
      // are one curve (a knot of full multiplicity leaves a gap).
      auto link = [&](int s, int o, int os) {
        if (o < 0 || o == me) return;
        bool rm[4], ro[4];
        for (int c = 0; c < 4; ++c) rm[c] = L.reversed[size_t(me) * 4 + size_t(c)], ro[c] = L.reversed[size_t(o) * 4 + size_t(c)];
        netSideRow(nets[size_t(me)], degU, degV, rm, s, a);
        netSideRow(nets[size_t(o)], degU, degV, ro, os, b);
        if (a == b) L.sides[size_t(me) * 4 + size_t(s)] = {o, os};
      };
      link(0, at(iu, iv - 1), 2), link(1, at(iu + 1, iv), 3), link(2, at(iu, iv + 1), 0), link(3, at(iu - 1, iv), 1);
      for (int c = 0; c < 4; ++c) {
        const int ca = iu + (c & 1), cb = iv + (c >> 1);  // the corner's mesh vertex
        // The first patch (in mesh order) around it, and the corner there.
        int best = 1 << 30;
        MeshLinks::Corner owner;
        for (int dv = -1; dv <= 0; ++dv)
          for (int du = -1; du <= 0; ++du) {
            int qu = ca + du, qv = cb + dv;
            if (uper) qu = (qu % nup + nup) % nup;
            if (vper) qv = (qv % nvp + nvp) % nvp;
            if (qu < 0 || qu >= nup || qv < 0 || qv >= nvp) continue;
            const int idx = qv * nup + qu;
            // (the corner there: (-du, -dv); the same point, or not one corner)
            const int oc = (du == 0 ? 0 : 1) + (dv == 0 ? 0 : 2);
            if (idx < best && cornerPoint(idx, oc) == cornerPoint(me, c))
              best = idx, owner = {idx, double(-du), double(-dv)};
          }
        L.corners[size_t(me) * 4 + size_t(c)] = owner;
      }
    }
  return L;
}

void applyLinks(BezierPatch& p, size_t k, const MeshLinks& L, const std::vector<const V4d*>& nets) {
  for (int s = 0; s < 4; ++s) {
    const MeshLinks::Side& sd = L.sides[k * 4 + size_t(s)];
    if (sd.other >= 0)
      p.setNeighbour(s, nets[size_t(sd.other)], sd.other, sd.side, L.reversed[size_t(sd.other) * 4 + size_t(sd.side)] != 0);
    const MeshLinks::Corner& c = L.corners[k * 4 + size_t(s)];
    if (c.owner >= 0) p.setCornerOwner(s, nets[size_t(c.owner)], c.u, c.v);
  }
}

void linkMesh(const std::vector<BezierPatch*>& p, int nup, int nvp, bool uper, bool vper) {
  if (p.empty()) return;
  std::vector<const V4d*> nets;
  for (BezierPatch* q : p) nets.push_back(q->controlPoints().data());
  const MeshLinks L = linkNets(nets, p[0]->degreeU(), p[0]->degreeV(), nup, nvp, uper, vper);
  for (size_t k = 0; k < p.size(); ++k) applyLinks(*p[k], k, L, nets);
}

}  // namespace patch_detail

// ------------------------------------------------------------ NURBS

namespace {

/// Inserts knot t once into a curve of `order` (Boehm), on rows of
/// homogeneous points (each row a curve along this direction).
void insertKnot(std::vector<double>& knots, std::vector<std::vector<V4d>>& rows, int order, double t) {
  const int p = order - 1;
  const int n = int(rows[0].size());
  int k = p;
  while (k < n && !(t < knots[size_t(k) + 1])) ++k;  // t in [knots[k], knots[k+1])
  k = std::min(k, n - 1);
  for (auto& row : rows) {
    std::vector<V4d> q(size_t(n) + 1);
    for (int i = 0; i <= n; ++i) {
      if (i <= k - p) q[size_t(i)] = row[size_t(i)];
      else if (i > k) q[size_t(i)] = row[size_t(i) - 1];
      else {
        double den = knots[size_t(i + p)] - knots[size_t(i)];
        double a = den > 0 ? (t - knots[size_t(i)]) / den : 0;
        q[size_t(i)] = row[size_t(i) - 1] * (1 - a) + row[size_t(i)] * a;
      }
    }
    row = std::move(q);
  }
  knots.insert(knots.begin() + k + 1, t);
}

int multiplicity(const std::vector<double>& knots, double t) {
  return int(std::count(knots.begin(), knots.end(), t));
}

/// Refines a knot vector until every distinct knot in [lo, hi], and lo and
/// hi themselves, have multiplicity order-1: the curve is then a chain of
/// Bezier segments. Returns the segments' first control point indices and
/// their parameter ranges.
void bezierSegments(std::vector<double>& knots, std::vector<std::vector<V4d>>& rows, int order, double lo,
                    double hi, std::vector<int>& first, std::vector<std::pair<double, double>>& spans) {
  const int p = order - 1;
  std::vector<double> cuts{lo, hi};
  for (double k : knots)
    if (k > lo && k < hi) cuts.push_back(k);
  std::sort(cuts.begin(), cuts.end());
  cuts.erase(std::unique(cuts.begin(), cuts.end()), cuts.end());
  for (double c : cuts)
    while (multiplicity(knots, c) < p) insertKnot(knots, rows, order, c);
  // Segment between consecutive cuts: its control points start where the
  // knot vector reaches the segment's start with full multiplicity.
  for (size_t s = 0; s + 1 < cuts.size(); ++s) {
    const double a = cuts[s], b = cuts[s + 1];
    int idx = -1;
    for (int i = 0; i + p < int(knots.size()); ++i)
      if (knots[size_t(i + p)] == a && knots[size_t(i + p) + 1] == b) idx = i, i = int(knots.size());
    // Control points i..i+p belong to the span [knots[i+p], knots[i+p+1]).
    if (idx < 0) continue;
    first.push_back(idx);
    spans.emplace_back(a, b);
  }
}

}  // namespace

namespace {

/// A NuPatch's knot spans inside its ranges as Bezier nets of its degrees,
/// row-major (nus x nvs), with each span's range of the knots.
struct NuSpans {
  int du = 0, dv = 0, nus = 0, nvs = 0;
  std::vector<std::vector<V4d>> nets;
  std::vector<std::array<double, 4>> ranges;
};

/// Checks the NuPatch and cuts it into spans; none if nothing is in range.
NuSpans nuSpans(const NuPatchDesc& n, const M44d& toCamera, const FileLoc& loc, Diagnostics& diag) {
  NuSpans out;
  if (n.uorder < 2 || n.vorder < 2 || n.uorder > kMaxOrder || n.vorder > kMaxOrder)
    throw SceneError(loc, "NuPatch orders must be 2.." + std::to_string(kMaxOrder));
  if (n.nu < n.uorder || n.nv < n.vorder || double(n.nu) * n.nv > 1e7)
    throw SceneError(loc, "NuPatch needs at least order control points in each direction");
  if (n.uknot.size() != size_t(n.nu + n.uorder) || n.vknot.size() != size_t(n.nv + n.vorder))
    throw SceneError(loc, "NuPatch knot vectors need nu + uorder and nv + vorder values");
  for (auto* k : {&n.uknot, &n.vknot})
    for (size_t i = 1; i < k->size(); ++i)
      if (!((*k)[i] >= (*k)[i - 1])) throw SceneError(loc, "NuPatch knots must not decrease");
  const double u0 = std::max(n.umin, n.uknot[size_t(n.uorder - 1)]), u1 = std::min(n.umax, n.uknot[size_t(n.nu)]);
  const double v0 = std::max(n.vmin, n.vknot[size_t(n.vorder - 1)]), v1 = std::min(n.vmax, n.vknot[size_t(n.nv)]);
  if (!(u1 > u0) || !(v1 > v0)) return out;  // nothing in range
  int pcomps = 3;
  const Param* P = positions(n.params, pcomps, loc, "NuPatch");
  const size_t npts = size_t(n.nu) * size_t(n.nv);
  if (P->nums.size() != npts * size_t(pcomps))
    throw SceneError(P->loc, std::string("\"") + P->name + "\" needs " + std::to_string(npts * size_t(pcomps)) +
                                 " values, got " + std::to_string(P->nums.size()));
  for (const Param& p : n.params.items())
    if (p.name != "P" && p.name != "Pw" && p.name != "Pz")
      diag.warn("nupatch primvar " + p.name, p.loc,
                "primitive variable \"" + p.name + "\" on NuPatch is not interpolated yet; ignored");
  // Rows along u (one per v index), refined in u; then columns in v.
  std::vector<std::vector<V4d>> rows(size_t(n.nv), std::vector<V4d>(size_t(n.nu)));
  for (int j = 0; j < n.nv; ++j)
    for (int i = 0; i < n.nu; ++i) rows[size_t(j)][size_t(i)] = homogeneous(*P, size_t(j) * size_t(n.nu) + size_t(i), pcomps, n.nu, n.nv, toCamera);
  std::vector<double> uk = n.uknot, vk = n.vknot;
  std::vector<int> ufirst, vfirst;
  std::vector<std::pair<double, double>> uspans, vspans;
  bezierSegments(uk, rows, n.uorder, u0, u1, ufirst, uspans);
  const size_t nuRef = rows[0].size();
  std::vector<std::vector<V4d>> cols(nuRef, std::vector<V4d>(size_t(n.nv)));
  for (size_t i = 0; i < nuRef; ++i)
    for (int j = 0; j < n.nv; ++j) cols[i][size_t(j)] = rows[size_t(j)][i];
  bezierSegments(vk, cols, n.vorder, v0, v1, vfirst, vspans);
  out.du = n.uorder - 1, out.dv = n.vorder - 1;
  out.nus = int(ufirst.size()), out.nvs = int(vfirst.size());
  for (size_t sv = 0; sv < vfirst.size(); ++sv)
    for (size_t su = 0; su < ufirst.size(); ++su) {
      std::vector<V4d> net;
      for (int j = 0; j <= out.dv; ++j)
        for (int i = 0; i <= out.du; ++i) net.push_back(cols[size_t(ufirst[su] + i)][size_t(vfirst[sv] + j)]);
      out.nets.push_back(std::move(net));
      out.ranges.push_back({uspans[su].first, uspans[su].second, vspans[sv].first, vspans[sv].second});
    }
  return out;
}

/// A large NuPatch held once: its spans' nets and who shares each side and
/// corner, its spans made into patches where buckets need them (in the
/// Morton order of their first corners), pointing into the nets for their
/// neighbours' normals.
class NuPatchSpans final : public FaceSource, public std::enable_shared_from_this<NuPatchSpans> {
 public:
  NuPatchSpans(NuSpans spans, std::shared_ptr<const Attributes> attrs, bool flip)
      : s_(std::move(spans)), attrs_(std::move(attrs)), flip_(flip) {
    for (const auto& net : s_.nets) nets_.push_back(net.data());
    links_ = linkNets(nets_, s_.du, s_.dv, s_.nus, s_.nvs, false, false);
    order_ = netsOrder(s_.nets);
    boxBlocks();
  }
  size_t size() const override { return order_.size(); }
  const Attributes& attributes() const override { return *attrs_; }
  void make(size_t i0, size_t i1, Diagnostics&, std::vector<std::unique_ptr<Surface>>& out) const override {
    for (size_t i = i0; i < i1; ++i) {
      const size_t k = order_[i];
      auto bp = std::make_unique<BezierPatch>(s_.du, s_.dv, s_.nets[k], s_.ranges[k].data(), attrs_, flip_);
      bp->setOrder(int(k));
      applyLinks(*bp, k, links_, nets_);
      bp->keep(shared_from_this());
      out.push_back(std::move(bp));
    }
  }

 private:
  Box3f piecesBound(size_t i0, size_t i1) const override {
    Box3f b;
    for (size_t i = i0; i < i1; ++i) {
      const size_t k = order_[i];
      b.extendBy(BezierPatch(s_.du, s_.dv, s_.nets[k], s_.ranges[k].data(), attrs_, flip_).bound(0, 1, 0, 1));
    }
    return b;
  }
  NuSpans s_;
  std::vector<const V4d*> nets_;
  MeshLinks links_;
  std::shared_ptr<const Attributes> attrs_;
  bool flip_;
  std::vector<uint32_t> order_;
};

}  // namespace

void makeNuPatch(const NuPatchDesc& n, const M44d& toCamera, std::shared_ptr<const Attributes> attrs, bool flip,
                 const FileLoc& loc, Diagnostics& diag, std::vector<std::unique_ptr<Surface>>& out) {
  NuSpans sp = nuSpans(n, toCamera, loc, diag);
  std::vector<BezierPatch*> made;
  for (size_t k = 0; k < sp.nets.size(); ++k) {
    auto bp = std::make_unique<BezierPatch>(sp.du, sp.dv, std::move(sp.nets[k]), sp.ranges[k].data(), attrs, flip);
    bp->setOrder(int(made.size()));
    made.push_back(bp.get());
    out.push_back(std::move(bp));
  }
  linkMesh(made, sp.nus, sp.nvs, false, false);
}

std::shared_ptr<const FaceSource> makeNuPatchFaces(const NuPatchDesc& n, const M44d& toCamera,
                                                   std::shared_ptr<const Attributes> attrs, bool flip,
                                                   const FileLoc& loc, Diagnostics& diag, size_t atLeast) {
  // (At most this many spans: knots of higher multiplicity make fewer.)
  if (n.nu < n.uorder || n.nv < n.vorder ||
      size_t(n.nu - n.uorder + 1) * size_t(n.nv - n.vorder + 1) <= atLeast)
    return nullptr;
  NuSpans sp = nuSpans(n, toCamera, loc, diag);
  if (sp.nets.empty()) return nullptr;
  return std::make_shared<const NuPatchSpans>(std::move(sp), std::move(attrs), flip);
}

}  // namespace spangle
