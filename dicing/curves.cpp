#include "dicing/curves.h"

#include <algorithm>
#include <cmath>

namespace spangle {

namespace {

/// Two unit vectors perpendicular to the ray from the eye to c (and to each
/// other): the plane that faces the camera at c.
void facingFrame(const V3d& c, V3d& e1, V3d& e2) {
  V3d view = c.length2() > 1e-30 ? c.normalized() : V3d(0, 0, 1);
  V3d up = std::abs(view.y) < 0.9 ? V3d(0, 1, 0) : V3d(1, 0, 0);
  e1 = up.cross(view).normalized();
  e2 = view.cross(e1);
}

/// Derivatives by central differences (in double; the surfaces are smooth).
template <class F>
void diffs(const F& at, double u, double v, V3f& P, V3f& dPdu, V3f& dPdv) {
  const double h = 1e-5;
  const V3d p = at(u, v);
  const double u0 = std::max(0.0, u - h), u1 = std::min(1.0, u + h), v0 = std::max(0.0, v - h), v1 = std::min(1.0, v + h);
  P = V3f(p);
  dPdu = V3f((at(u1, v) - at(u0, v)) / (u1 - u0));
  dPdv = V3f((at(u, v1) - at(u, v0)) / (v1 - v0));
}

}  // namespace

PointCloud::PointCloud(std::vector<V3f> centres, std::vector<float> radii, std::vector<Var> vars,
                       std::shared_ptr<const Attributes> attrs, bool flip)
    : Surface(std::move(attrs), flip), c_(std::move(centres)), r_(std::move(radii)), vars_(std::move(vars)) {
  for (size_t k = 0; k < c_.size(); ++k) {
    box_.extendBy(c_[k] - V3f(r_[k]));
    box_.extendBy(c_[k] + V3f(r_[k]));
  }
}

void PointCloud::eval(double, double, V3f& P, V3f& dPdu, V3f& dPdv) const {
  P = c_[0];
  dPdu = V3f(2 * r_[0], 0, 0), dPdv = V3f(0, 2 * r_[0], 0);
}

void PointCloud::fillParticles(Grid& g) const {
  // One vertex a point, in a row: nu = count - 1, nv = 0. The dicer turns
  // N to the eye; u, v (and s, t) are the disk's centre, 0.5.
  const size_t n = c_.size();
  g.resize(int(n) - 1, 0);
  g.radius.assign(r_.begin(), r_.end());
  const Attributes& a = attributes();
  for (size_t k = 0; k < n; ++k) {
    V3d e1, e2;
    facingFrame(V3d(c_[k]), e1, e2);
    g.P[k] = c_[k];
    g.dPdu[k] = V3f(e1 * double(2 * r_[k])), g.dPdv[k] = V3f(e2 * double(2 * r_[k]));
    g.u[k] = g.v[k] = g.s[k] = g.t[k] = 0.5f;
    g.Cs[k] = a.Cs, g.Os[k] = a.Os;
  }
  // No steps between the vertices: they are different points, so every
  // derivative a shader takes on a particle is zero.
  g.du = g.dv = 0.f;
  // Cs and Os per point; the others bound to shader parameters by name.
  g.nvars = 0;
  for (const Var& v : vars_) {
    if (v.name == "Cs" || v.name == "Os") {
      std::vector<C3f>& to = v.name == "Cs" ? g.Cs : g.Os;
      for (size_t k = 0; k < n; ++k) to[k] = C3f(v.values[k * 3], v.values[k * 3 + 1], v.values[k * 3 + 2]);
      continue;
    }
    if (g.vars.size() <= size_t(g.nvars)) g.vars.resize(size_t(g.nvars) + 1);
    GridVar& gv = g.vars[size_t(g.nvars++)];
    gv.name = v.name, gv.comps = v.comps;
    gv.data.assign(v.values.begin(), v.values.end());
  }
  g.sharedN.clear();
}

CurveRibbon::CurveRibbon(std::vector<V3d> cps, bool cubic, const PatchBasis& basis, bool periodic,
                         std::vector<double> widths, std::shared_ptr<const Attributes> attrs, bool flip,
                         std::vector<Var> vars)
    : Surface(std::move(attrs), flip), cps_(std::move(cps)), cubic_(cubic), periodic_(periodic), basis_(basis),
      widths_(std::move(widths)), vars_(std::move(vars)) {
  const int n = int(cps_.size());
  if (!cubic_) nseg_ = periodic_ ? n : n - 1;
  else nseg_ = periodic_ ? n / basis_.step : (n - 4) / basis_.step + 1;
  nseg_ = std::max(nseg_, 1);
}

int CurveRibbon::blend(double v, int idx[4], double w[4], double dw[4]) const {
  const double x = std::clamp(v, 0.0, 1.0) * nseg_;
  const int s = std::min(int(x), nseg_ - 1);
  const double t = x - s;
  const int n = int(cps_.size());
  auto wrap = [&](int i) { return ((i % n) + n) % n; };
  if (!cubic_) {
    idx[0] = wrap(s), idx[1] = wrap(s + 1);
    w[0] = 1 - t, w[1] = t;
    dw[0] = -double(nseg_), dw[1] = double(nseg_);
    return 2;
  }
  // [t^3 t^2 t 1] M [P0 P1 P2 P3]^T, RenderMan's row convention.
  const double* m = basis_.m;
  const double T[4] = {t * t * t, t * t, t, 1}, dT[4] = {3 * t * t, 2 * t, 1, 0};
  for (int j = 0; j < 4; ++j) {
    w[j] = dw[j] = 0;
    for (int i = 0; i < 4; ++i) w[j] += T[i] * m[i * 4 + j], dw[j] += dT[i] * m[i * 4 + j];
    dw[j] *= nseg_;
    idx[j] = wrap(s * basis_.step + j);
  }
  return 4;
}

void CurveRibbon::curve(double v, V3d& C, V3d& dC) const {
  int idx[4];
  double w[4], dw[4];
  const int k = blend(v, idx, w, dw);
  C = V3d(0), dC = V3d(0);
  for (int j = 0; j < k; ++j) C += cps_[size_t(idx[j])] * w[j], dC += cps_[size_t(idx[j])] * dw[j];
}

void CurveRibbon::fillVariables(Grid& g) const {
  Surface::fillVariables(g);
  const size_t n = size_t(g.verts());
  for (const Var& var : vars_) {
    const size_t c = size_t(var.comps);
    std::vector<float> at(n * c);
    for (size_t k = 0; k < n; ++k) {
      float* out = &at[k * c];
      if (var.kind == Var::Constant) {
        std::copy(var.values.begin(), var.values.begin() + long(c), out);
      } else if (var.kind == Var::Varying) {
        // Segment ends, linear between (a periodic curve's last end is its first).
        const size_t ends = var.values.size() / c;
        const double x = std::clamp(double(g.v[k]), 0.0, 1.0) * nseg_;
        const size_t i = std::min(size_t(x), size_t(nseg_ - 1));
        const double f = x - double(i);
        const size_t a = i % ends, b = (i + 1) % ends;
        for (size_t q = 0; q < c; ++q)
          out[q] = float(var.values[a * c + q] * (1 - f) + var.values[b * c + q] * f);
      } else {
        int idx[4];
        double w[4], dw[4];
        const int m = blend(g.v[k], idx, w, dw);
        for (size_t q = 0; q < c; ++q) {
          double sum = 0;
          for (int j = 0; j < m; ++j) sum += w[j] * var.values[size_t(idx[j]) * c + q];
          out[q] = float(sum);
        }
      }
    }
    if (var.name == "Cs" || var.name == "Os") {
      std::vector<C3f>& to = var.name == "Cs" ? g.Cs : g.Os;
      for (size_t k = 0; k < n; ++k) to[k] = C3f(at[k * 3], at[k * 3 + 1], at[k * 3 + 2]);
      continue;
    }
    if (g.vars.size() <= size_t(g.nvars)) g.vars.resize(size_t(g.nvars) + 1);
    GridVar& gv = g.vars[size_t(g.nvars++)];
    gv.name = var.name, gv.comps = var.comps;
    gv.data = std::move(at);
  }
}

double CurveRibbon::width(double v) const {
  if (widths_.size() <= 1) return widths_.empty() ? 1.0 : widths_[0];
  const double x = std::clamp(v, 0.0, 1.0) * double(widths_.size() - 1);
  const size_t i = std::min(size_t(x), widths_.size() - 2);
  return widths_[i] + (widths_[i + 1] - widths_[i]) * (x - double(i));
}

V3d CurveRibbon::at(double u, double v) const {
  V3d C, dC;
  curve(v, C, dC);
  // Across the curve, facing the eye: perpendicular to the tangent and to
  // the ray to the point.
  V3d side = dC.cross(C);
  if (side.length2() < 1e-30) {
    V3d e2;
    facingFrame(C, side, e2);
  } else {
    side.normalize();
  }
  return C + side * ((u - 0.5) * width(v));
}

void CurveRibbon::eval(double u, double v, V3f& P, V3f& dPdu, V3f& dPdv) const {
  diffs([&](double x, double y) { return at(x, y); }, u, v, P, dPdu, dPdv);
}

namespace {
/// A curve's bound: its control hull (it holds the curve for the standard
/// bases; padded by a control segment for the others) grown by half the
/// widest width.
Box3f ribbonBound(const V3d* cps, size_t ncps, const double* widths, size_t nw, bool cubic) {
  Imath::Box3d h;
  for (size_t k = 0; k < ncps; ++k) h.extendBy(cps[k]);
  double wmax = 0;
  for (size_t k = 0; k < nw; ++k) wmax = std::max(wmax, widths[k]);
  double pad = 0.5 * wmax;
  if (cubic) pad += 0.25 * (h.max - h.min).length();  // catmull-rom and hermite overshoot their hull a little
  return Box3f(V3f(h.min - V3d(pad)), V3f(h.max + V3d(pad)));
}
}  // namespace

bool CurveRibbon::quickBound(Box3f& b) const {
  b = ribbonBound(cps_.data(), cps_.size(), widths_.data(), widths_.size(), cubic_);
  return true;
}

CurveSet::CurveSet(std::vector<V3d> cps, std::vector<int> nverts, bool cubic, const PatchBasis& basis, bool periodic,
                   std::vector<double> widths, std::vector<Var> vars, std::shared_ptr<const Attributes> attrs,
                   bool flip)
    : cps_(std::move(cps)), nverts_(std::move(nverts)), cubic_(cubic), periodic_(periodic), basis_(basis),
      widths_(std::move(widths)), vars_(std::move(vars)), attrs_(std::move(attrs)), flip_(flip) {
  const size_t n = nverts_.size();
  cp0_.resize(n + 1), w0_.resize(n + 1);
  for (size_t c = 0; c < n; ++c) {
    cp0_[c + 1] = cp0_[c] + size_t(nverts_[c]);
    w0_[c + 1] = w0_[c] + (periodic_ ? segments(c) : segments(c) + 1);
  }
  Imath::Box3d box;
  for (const V3d& p : cps_) box.extendBy(p);
  std::vector<V3d> first(n);
  for (size_t c = 0; c < n; ++c) first[c] = cps_[cp0_[c]];
  order_ = mortonOrder(first, box);
  boxBlocks();
}

size_t CurveSet::segments(size_t c) const {
  const int nv = nverts_[c];
  return size_t(!cubic_ ? (periodic_ ? nv : nv - 1) : (periodic_ ? nv / basis_.step : (nv - 4) / basis_.step + 1));
}

std::unique_ptr<CurveRibbon> CurveSet::ribbon(size_t c) const {
  // This curve's share of each variable.
  std::vector<CurveRibbon::Var> vars;
  const size_t nw = w0_[c + 1] - w0_[c];
  for (const Var& v : vars_) {
    const size_t from = v.kind == CurveRibbon::Var::Vertex    ? cp0_[c]
                        : v.kind == CurveRibbon::Var::Varying ? w0_[c]
                        : v.perCurve                          ? c
                                                              : 0;
    const size_t count = v.kind == CurveRibbon::Var::Vertex ? size_t(nverts_[c]) : v.kind == CurveRibbon::Var::Varying ? nw : 1;
    const size_t k = size_t(v.comps);
    vars.push_back({v.name, v.comps, v.kind,
                    std::vector<float>(v.values.begin() + long(from * k), v.values.begin() + long((from + count) * k))});
  }
  std::vector<V3d> cps(cps_.begin() + long(cp0_[c]), cps_.begin() + long(cp0_[c + 1]));
  std::vector<double> cw(widths_.begin() + long(w0_[c]), widths_.begin() + long(w0_[c + 1]));
  if (periodic_) cw.push_back(cw.front());
  return std::make_unique<CurveRibbon>(std::move(cps), cubic_, basis_, periodic_, std::move(cw), attrs_, flip_,
                                       std::move(vars));
}

void CurveSet::make(size_t i0, size_t i1, Diagnostics&, std::vector<std::unique_ptr<Surface>>& out) const {
  for (size_t i = i0; i < i1; ++i) out.push_back(ribbon(order_[i]));
}

Box3f CurveSet::piecesBound(size_t i0, size_t i1) const {
  // Each curve's CurveRibbon::quickBound (its periodic width repeated at the
  // end changes no maximum).
  Box3f b;
  for (size_t i = i0; i < i1; ++i) {
    const size_t c = order_[i];
    b.extendBy(ribbonBound(&cps_[cp0_[c]], size_t(nverts_[c]), &widths_[w0_[c]], w0_[c + 1] - w0_[c], cubic_));
  }
  return b;
}

}  // namespace spangle
