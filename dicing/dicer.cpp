#include "dicing/dicer.h"

#include "core/error.h"

namespace spangle {

Dicer::Dicer(const Camera& cam, const Options& opts, const Box2f& region)
    : cam_(cam), opts_(opts), region_(region) {
  eyeEps_ = std::max(cam.nearClip() * 0.5f, 1e-7f);
  // Pieces whose raster bound reaches further than this beyond the screen are
  // split before rating, so off-screen parts neither cost nor overflow.
  guard_ = 2.f * float(std::max(cam.xres(), cam.yres())) + 256.f;
}

static Box3f grow(Box3f b, float d) {
  if (d > 0.f) {
    b.min -= V3f(d);
    b.max += V3f(d);
  }
  return b;
}

bool Dicer::rate(const Surface& s, const Piece& p, int& NU, int& NV) const {
  constexpr int K = 8;
  V3f r[K + 1][K + 1];
  for (int j = 0; j <= K; ++j)
    for (int i = 0; i <= K; ++i) {
      V3f P, du, dv;
      s.eval(lattice(p.u0, p.u1, i, K), lattice(p.v0, p.v1, j, K), P, du, dv);
      r[j][i] = cam_.toRaster(P);
    }
  float lu = 0.f, lv = 0.f;
  for (int j = 0; j <= K; ++j) {
    float a = 0.f, b = 0.f;
    for (int i = 0; i < K; ++i) {
      V3f d1 = r[j][i + 1] - r[j][i], d2 = r[i + 1][j] - r[i][j];
      a += std::sqrt(d1.x * d1.x + d1.y * d1.y);
      b += std::sqrt(d2.x * d2.x + d2.y * d2.y);
    }
    lu = std::max(lu, a);
    lv = std::max(lv, b);
  }
  float side = std::sqrt(std::max(s.attributes().shadingRate, 1e-4f));
  float fu = std::ceil(lu / side), fv = std::ceil(lv / side);
  const float cap = float(opts_.limits.maxDiceRate);
  bool clamped = !(fu <= cap) || !(fv <= cap);
  NU = int(std::clamp(std::isfinite(fu) ? fu : cap, 1.f, cap));
  NV = int(std::clamp(std::isfinite(fv) ? fv : cap, 1.f, cap));
  return !clamped;
}

void Dicer::prepare(const Surface& s, std::vector<GridDesc>& grids, Stats& st, Diagnostics* diag) const {
  ++st.primitives;
  const float db = s.attributes().displacementBound;
  const Limits& lim = opts_.limits;
  std::vector<Piece> stack{{0.f, 1.f, 0.f, 1.f, 0, 0}};
  while (!stack.empty()) {
    Piece p = stack.back();
    stack.pop_back();
    Box3f b = grow(s.bound(p.u0, p.u1, p.v0, p.v1), db);
    if (!isFinite(b.min) || !isFinite(b.max)) {
      ++st.culled_frustum;
      if (diag)
        diag->warn("non-finite bound", std::string("a ") + s.typeName() +
                                           " has a non-finite bound (coordinates overflow float); culled");
      continue;
    }
    if (b.max.z < cam_.nearClip() || b.min.z > cam_.farClip()) {
      ++st.culled_behind_eye;
      continue;
    }
    if (cam_.boxOutside(b, region_.min.x, region_.min.y, region_.max.x, region_.max.y)) {
      ++st.culled_frustum;
      continue;
    }
    // Split along the parametric direction that is longer in camera space.
    auto split = [&](bool eye) {
      // Arc lengths through the middle (polylines, so closed curves such as a
      // full circle do not look short).
      float um = 0.5f * (p.u0 + p.u1), vm = 0.5f * (p.v0 + p.v1);
      float lu = 0.f, lv = 0.f;
      V3f pu, pv, d0, d1;
      for (int k = 0; k <= 4; ++k) {
        V3f qu, qv;
        s.eval(lattice(p.u0, p.u1, k, 4), vm, qu, d0, d1);
        s.eval(um, lattice(p.v0, p.v1, k, 4), qv, d0, d1);
        if (k) lu += (qu - pu).length(), lv += (qv - pv).length();
        pu = qu, pv = qv;
      }
      bool alongU = lu >= lv;
      Piece a = p, c = p;
      a.depth = c.depth = p.depth + 1;
      if (eye) a.eyeDepth = c.eyeDepth = p.eyeDepth + 1;
      if (alongU) a.u1 = c.u0 = um;
      else a.v1 = c.v0 = vm;
      stack.push_back(c);
      stack.push_back(a);
      ++st.splits;
      if (eye) ++st.eye_splits;
    };
    if (cam_.perspective() && b.min.z <= eyeEps_) {
      if (p.eyeDepth >= lim.eyeSplits || p.depth >= lim.maxSplitDepth) {
        ++st.culled_split_limit;
        if (diag)
          diag->warn("eye split limit", std::string("a ") + s.typeName() +
                                            " crossing the eye plane reached the eye-split limit (" +
                                            std::to_string(lim.eyeSplits) + "); a piece of it was culled");
        continue;
      }
      split(true);
      continue;
    }
    // Raster bound of the box (all corners are in front of the eye).
    Box2f rb;
    for (int c = 0; c < 8; ++c) {
      V3f q((c & 1) ? b.max.x : b.min.x, (c & 2) ? b.max.y : b.min.y, (c & 4) ? b.max.z : b.min.z);
      V3f r = cam_.toRaster(q);
      rb.extendBy(V2f(r.x, r.y));
    }
    bool beyondGuard = rb.min.x < region_.min.x - guard_ || rb.max.x > region_.max.x + guard_ ||
                       rb.min.y < region_.min.y - guard_ || rb.max.y > region_.max.y + guard_;
    if (beyondGuard && p.depth < lim.maxSplitDepth) {
      split(false);
      continue;
    }
    int NU, NV;
    bool ok = rate(s, p, NU, NV);
    if (!ok && p.depth < lim.maxSplitDepth) {
      split(false);
      continue;
    }
    if (!ok) {
      ++st.dice_rate_clamped;
      if (diag)
        diag->warn("dice rate clamped", std::string("a ") + s.typeName() + " needs more than " +
                                            std::to_string(lim.maxDiceRate) +
                                            " micropolygons along a direction at the split-depth limit; clamped");
    }
    int edgeRate[4] = {0, 0, 0, 0};
    if (s.stitchEdges() && p.u0 == 0.f && p.u1 == 1.f && p.v0 == 0.f && p.v1 == 1.f) {
      // Each edge's rate from its own raster length: the same for both
      // faces that share it. The lattice is at least as fine, so snapping
      // its boundary onto the edge's points reaches every one of them.
      float side = std::sqrt(std::max(s.attributes().shadingRate, 1e-4f));
      for (int e = 0; e < 4; ++e) {
        V3f a, b;
        s.edgeEnds(e, a, b);
        V3f ra = cam_.toRaster(a), rb = cam_.toRaster(b);
        float len = std::sqrt((ra.x - rb.x) * (ra.x - rb.x) + (ra.y - rb.y) * (ra.y - rb.y));
        float k = std::ceil(len / side);
        edgeRate[e] = int(std::clamp(std::isfinite(k) ? k : 1.f, 1.f, float(lim.maxDiceRate)));
      }
      NU = std::max({NU, edgeRate[0], edgeRate[2]});
      NV = std::max({NV, edgeRate[1], edgeRate[3]});
    }
    ++st.pieces;
    cut(s, p, NU, NV, edgeRate, grids, st);
  }
}

V3f Dicer::latticePoint(const GridDesc& t, int i, int j, V3f* dPdu, V3f* dPdv) {
  V3f P, du, dv;
  t.surf->eval(lattice(t.u0, t.u1, i, t.NU), lattice(t.v0, t.v1, j, t.NV), P, du, dv);
  if (dPdu) *dPdu = du, *dPdv = dv;
  // Snap: lattice index i of N onto edge point round(i * k / N).
  auto snap = [](int i, int N, int k) { return int((int64_t(2) * i * k + N) / (int64_t(2) * N)); };
  if (j == 0 && t.edgeRate[0]) return t.surf->edgePoint(0, snap(i, t.NU, t.edgeRate[0]), t.edgeRate[0]);
  if (j == t.NV && t.edgeRate[2]) return t.surf->edgePoint(2, snap(i, t.NU, t.edgeRate[2]), t.edgeRate[2]);
  if (i == 0 && t.edgeRate[3]) return t.surf->edgePoint(3, snap(j, t.NV, t.edgeRate[3]), t.edgeRate[3]);
  if (i == t.NU && t.edgeRate[1]) return t.surf->edgePoint(1, snap(j, t.NV, t.edgeRate[1]), t.edgeRate[1]);
  return P;
}

void Dicer::cut(const Surface& s, const Piece& p, int NU, int NV, const int* edgeRate, std::vector<GridDesc>& grids,
                 Stats& st) const {
  const int gs = std::max(opts_.limits.gridSize, 1);
  int side = std::max(1, int(std::sqrt(double(gs))));
  int tu = std::min(NU, side);
  int tv = std::min(NV, std::max(1, gs / tu));
  const float db = s.attributes().displacementBound;
  std::vector<V3f> P;
  for (int j0 = 0; j0 < NV; j0 += tv)
    for (int i0 = 0; i0 < NU; i0 += tu) {
      GridDesc t;
      t.surf = &s;
      t.u0 = p.u0, t.u1 = p.u1, t.v0 = p.v0, t.v1 = p.v1;
      t.NU = NU, t.NV = NV;
      for (int e = 0; e < 4; ++e) t.edgeRate[e] = edgeRate[e];
      t.i0 = i0, t.i1 = std::min(i0 + tu, NU);
      t.j0 = j0, t.j1 = std::min(j0 + tv, NV);
      Box3f b;
      for (int j = t.j0; j <= t.j1; ++j)
        for (int i = t.i0; i <= t.i1; ++i) b.extendBy(latticePoint(t, i, j));
      b = grow(b, db);
      if (b.max.z < cam_.nearClip() || b.min.z > cam_.farClip() ||
          cam_.boxOutside(b, region_.min.x, region_.min.y, region_.max.x, region_.max.y)) {
        ++st.culled_frustum;
        continue;
      }
      float zlo = std::max(b.min.z, eyeEps_);
      Box2f rb;
      for (int c = 0; c < 8; ++c) {
        V3f q((c & 1) ? b.max.x : b.min.x, (c & 2) ? b.max.y : b.min.y, (c & 4) ? b.max.z : zlo);
        V3f r = cam_.toRaster(q);
        rb.extendBy(V2f(r.x, r.y));
      }
      t.raster = rb;
      t.zmin = b.min.z;
      t.zmax = b.max.z;
      grids.push_back(t);
    }
}

void Dicer::dice(const GridDesc& t, Grid& g) const {
  g.resize(t.nu(), t.nv());
  const Surface& s = *t.surf;
  for (int j = 0; j <= g.nv; ++j) {
    float v = lattice(t.v0, t.v1, t.j0 + j, t.NV);
    for (int i = 0; i <= g.nu; ++i) {
      size_t k = size_t(g.idx(i, j));
      g.P[k] = latticePoint(t, t.i0 + i, t.j0 + j, &g.dPdu[k], &g.dPdv[k]);
      g.u[k] = lattice(t.u0, t.u1, t.i0 + i, t.NU);
      g.v[k] = v;
    }
  }
  g.du = (t.u1 - t.u0) / float(t.NU);
  g.dv = (t.v1 - t.v0) / float(t.NV);
  s.fillVariables(g);
  const Attributes& a = s.attributes();
  g.trim = s.trim();
  g.flipFacing = s.flipNormals();
  g.twoSided = a.sides != 1;
  g.matte = a.matte;
}

}  // namespace spangle
