#include "dicing/surface.h"
#include "dicing/face_source.h"

#include <algorithm>

namespace spangle {

Box3f Surface::bound(double u0, double u1, double v0, double v1) const {
  constexpr int K = 8;
  V3f pts[K + 1][K + 1];
  Box3f b;
  for (int j = 0; j <= K; ++j)
    for (int i = 0; i <= K; ++i) {
      pts[j][i] = position(i == K ? u1 : u0 + (u1 - u0) * i / K, j == K ? v1 : v0 + (v1 - v0) * j / K);
      b.extendBy(pts[j][i]);
    }
  if (straightEdged()) return b;
  float step2 = 0.f;
  for (int j = 0; j <= K; ++j)
    for (int i = 0; i < K; ++i) {
      step2 = std::max(step2, (pts[j][i + 1] - pts[j][i]).length2());
      step2 = std::max(step2, (pts[i + 1][j] - pts[i][j]).length2());
    }
  float pad = 0.25f * std::sqrt(step2) + 1e-6f * (std::abs(b.max.z) + std::abs(b.min.z));
  b.min -= V3f(pad);
  b.max += V3f(pad);
  return b;
}

Box3f Surface::boundQuad(const double u[4], const double v[4]) const {
  constexpr int K = 4;
  V3f pts[K + 1][K + 1];
  Box3f b;
  for (int j = 0; j <= K; ++j)
    for (int i = 0; i <= K; ++i) {
      const double x = double(i) / K, y = double(j) / K;
      const double uu = (u[0] * (1 - x) + u[1] * x) * (1 - y) + (u[2] * (1 - x) + u[3] * x) * y;
      const double vv = (v[0] * (1 - x) + v[1] * x) * (1 - y) + (v[2] * (1 - x) + v[3] * x) * y;
      pts[j][i] = position(uu, vv);
      b.extendBy(pts[j][i]);
    }
  float step2 = 0.f;
  for (int j = 0; j <= K; ++j)
    for (int i = 0; i < K; ++i) {
      step2 = std::max(step2, (pts[j][i + 1] - pts[j][i]).length2());
      step2 = std::max(step2, (pts[i + 1][j] - pts[i][j]).length2());
    }
  float pad = (straightEdged() ? 0.f : 0.25f * std::sqrt(step2)) + 1e-6f * (std::abs(b.max.z) + std::abs(b.min.z));
  b.min -= V3f(pad);
  b.max += V3f(pad);
  return b;
}

void Surface::sideParam(int s, double t, double& u, double& v) const {
  double x = sideReversed(s) ? 1.0 - t : t;
  switch (s) {
    case 0: u = x, v = 0; break;
    case 1: u = 1, v = x; break;
    case 2: u = x, v = 1; break;
    default: u = 0, v = x; break;
  }
}

V3f Surface::sidePoint(int s, double t, V3f* N) const {
  double u, v;
  sideParam(s, t, u, v);
  if (!N) return position(u, v);
  V3f P, du, dv;
  eval(u, v, P, du, dv);
  if (N) *N = normalizeOr(du.cross(dv), V3f(0.f));
  return P;
}

void Surface::geometricNormals(Grid& g) const {
  const int nu = g.nu, nv = g.nv;
  for (int j = 0; j <= nv; ++j)
    for (int i = 0; i <= nu; ++i) {
      size_t k = size_t(g.idx(i, j));
      const V3f& du = g.dPdu[k];
      const V3f& dv = g.dPdv[k];
      V3f n = du.cross(dv);
      // Degenerate: no cross product, or one derivative vanishing against
      // the other (a pole, where its direction is only rounding).
      const float l2u = du.length2(), l2v = dv.length2();
      if (!(n.length2() > 1e-30f) || l2u < 1e-10f * l2v || l2v < 1e-10f * l2u) {
        // Degenerate derivatives (poles, collapsed edges): the normal of the
        // neighbouring micropolygon diagonals, then a fixed fallback.
        int i0 = std::max(i - 1, 0), i1 = std::min(i + 1, nu);
        int j0 = std::max(j - 1, 0), j1 = std::min(j + 1, nv);
        V3f a = g.P[size_t(g.idx(i1, j1))] - g.P[size_t(g.idx(i0, j0))];
        V3f b = g.P[size_t(g.idx(i0, j1))] - g.P[size_t(g.idx(i1, j0))];
        n = a.cross(b);  // (du+dv) x (dv-du) = 2 du x dv
        if (!(n.length2() > 1e-30f)) {
          // Ask the surface slightly inside the patch.
          V3f P, du, dv;
          float eu = g.u[k] < 0.5f ? 1e-3f : -1e-3f, ev = g.v[k] < 0.5f ? 1e-3f : -1e-3f;
          eval(g.u[k] + eu, g.v[k] + ev, P, du, dv);
          n = du.cross(dv);
        }
        // A surface that knows its normal there (a quadric's pole or apex:
        // its axis) gives it, so every grid meeting at the point agrees;
        // the estimate above only chooses the sign.
        const V3f axis = degenerateNormal();
        if (axis.length2() > 0.f) n = n.dot(axis) < 0.f ? -axis : axis;
      }
      n = normalizeOr(n, V3f(0, 0, -1));
      if (flip_) n = -n;
      g.Ng[k] = n;
      g.N[k] = n;
    }
}

void Surface::fillVars(Grid& g) const {
  g.nvars = int(vars_.size());
  if (g.vars.size() < vars_.size()) g.vars.resize(vars_.size());
  const size_t n = size_t(g.verts());
  for (size_t k = 0; k < vars_.size(); ++k) {
    const CornerVar& cv = vars_[k];
    GridVar& gv = g.vars[k];
    gv.name = cv.name;
    gv.comps = cv.comps;
    gv.data.resize(n * size_t(cv.comps));
    for (size_t i = 0; i < n; ++i) {
      float u = g.u[i], v = g.v[i];
      for (int c = 0; c < cv.comps; ++c)
        gv.data[i * size_t(cv.comps) + size_t(c)] =
            (cv.corner[0][c] * (1 - u) + cv.corner[1][c] * u) * (1 - v) + (cv.corner[2][c] * (1 - u) + cv.corner[3][c] * u) * v;
    }
  }
}

void Surface::fillVariables(Grid& g) const {
  geometricNormals(g);
  fillVars(g);
  const size_t n = size_t(g.verts());
  const Attributes& a = attributes();
  for (size_t k = 0; k < n; ++k) {
    a.stAt(g.u[k], g.v[k], g.s[k], g.t[k]);
    g.Cs[k] = a.Cs;
    g.Os[k] = a.Os;
  }
}

const SpaceXform& Surface::objectSpace() const {
  static const SpaceXform identity;
  return space_ ? *space_ : identity;
}

bool Surface::shutterBound(bool cheapOnly, Box3f& b) const {
  // The surface and, where it deforms, its shape at every later time.
  auto one = [&](const Surface& x, Box3f& out) {
    if (x.quickBound(out)) return true;
    if (cheapOnly) return false;
    out = x.bound(0, 1, 0, 1);
    return true;
  };
  if (!one(*this, b)) return false;
  if (motion_)
    for (size_t k = 1; k < motion_->shapes.size(); ++k)
      if (Box3f q; motion_->shapes[k]) {
        if (!one(*motion_->shapes[k], q)) return false;
        b.extendBy(q);
      }
  b = motionBound(grow(b, attrs_->displacementBound));
  return true;
}

Box3f Surface::motionBound(const Box3f& b) const { return spangle::motionBound(motion_.get(), b); }

Box3f grow(Box3f b, float d) {
  if (d > 0.f) {
    b.min -= V3f(d);
    b.max += V3f(d);
  }
  return b;
}

Box3f motionBound(const SurfaceMotion* m, const Box3f& b) {
  if (!m || b.isEmpty()) return b;
  Box3f out = b;
  for (size_t k = 1; k < m->deltas.size(); ++k)
    for (int c = 0; c < 8; ++c) {
      const V3d p((c & 1) ? b.max.x : b.min.x, (c & 2) ? b.max.y : b.min.y, (c & 4) ? b.max.z : b.min.z);
      out.extendBy(V3f(p * m->deltas[k]));
    }
  return out;
}

Box3f FaceSource::bound(size_t i0, size_t i1) const {
  Box3f b;
  size_t i = i0;
  for (; i < i1 && i % kBlock != 0; ++i) b.extendBy(piecesBound(i, i + 1));
  for (; i + kBlock <= i1; i += kBlock) b.extendBy(blocks_[i / kBlock]);
  if (i < i1) b.extendBy(piecesBound(i, i1));
  return b;
}

void FaceSource::boxBlocks() {
  const size_t n = size();
  blocks_.resize((n + kBlock - 1) / kBlock);
  for (size_t k = 0; k < blocks_.size(); ++k) blocks_[k] = piecesBound(k * kBlock, std::min(n, (k + 1) * kBlock));
}

std::vector<uint32_t> mortonOrder(const std::vector<V3d>& points, const Imath::Box3d& box) {
  const V3d size = box.size();
  auto spread = [](uint64_t x) {  // 10 bits to every third of 30
    uint64_t r = 0;
    for (int b = 0; b < 10; ++b) r |= ((x >> b) & 1u) << (3 * b);
    return r;
  };
  auto cell = [](double p, double lo, double extent) {
    return extent > 0 ? uint64_t(std::clamp((p - lo) / extent * 1023.0, 0.0, 1023.0)) : uint64_t(0);
  };
  std::vector<uint64_t> key(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const V3d& p = points[i];
    key[i] = (spread(cell(p.x, box.min.x, size.x)) | spread(cell(p.y, box.min.y, size.y)) << 1 |
              spread(cell(p.z, box.min.z, size.z)) << 2)
                 << 32 |
             i;
  }
  std::sort(key.begin(), key.end());
  std::vector<uint32_t> order(points.size());
  for (size_t i = 0; i < points.size(); ++i) order[i] = uint32_t(key[i] & 0xffffffffu);
  return order;
}

}  // namespace spangle
