// The hider: a bucket's samples and their store (depth test, fragment
// lists, occlusion tiles). Rasterizers: hider_still.cpp, hider_blur.cpp;
// resolve and filtering: hider_resolve.cpp.
#include "core/hider.h"

#include "core/filter.h"
#include "core/hider_internal.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace spangle {

using namespace hider_detail;

BucketHider::BucketHider(const Options& o, const Camera& cam)
    : opts_(o), cam_(cam), filter_(o.filter, kSub), pat_(o) {
  nx_ = o.pixelSamplesX;
  ny_ = o.pixelSamplesY;
  ns_ = nx_ * ny_;
  margin_x_ = filterMargin(o.filter.xwidth);
  margin_y_ = filterMargin(o.filter.ywidth);
  for (const AovSpec& a : o.aovs) {
    aovComps_ += a.comps;
    for (int q = 0; q < a.comps; ++q) aovComposite_.push_back(a.rule == AovSpec::Rule::Composite ? 1 : 0);
  }
}

void BucketHider::begin(int x0, int y0, int x1, int y1) {
  bx0_ = x0, by0_ = y0, bx1_ = x1, by1_ = y1;
  rx0_ = x0 - margin_x_;
  ry0_ = y0 - margin_y_;
  rw_ = (x1 - x0) + 2 * margin_x_;
  rh_ = (y1 - y0) + 2 * margin_y_;
  tw_ = (rw_ + kTile - 1) / kTile;
  th_ = (rh_ + kTile - 1) / kTile;
  // The samples are made when the first grid arrives: a bucket that sees
  // nothing costs nothing.
  samplesMade_ = false;
}

void BucketHider::makeSamples() {
  if (samplesMade_) return;
  samplesMade_ = true;
  const size_t n = size_t(rw_) * size_t(rh_) * size_t(ns_);
  z_.assign(n, kInf);
  if (opts_.depthFilter == Options::DepthFilter::Midpoint) z2_.assign(n, kInf);
  else z2_.clear();
  occ_.assign(n, kInf);
  col_.assign(n, C3f(0.f));
  alpha_.assign(n, 0.f);
  touched_.assign(size_t(rw_) * size_t(rh_), 0);
  head_.clear();
  frags_.clear();
  fragAov_.clear();
  if (aovComps_) aovSamples_.assign(n * size_t(aovComps_), 0.f);
  tileMax_.assign(size_t(tw_) * size_t(th_), kInf);
  tileDirty_.assign(size_t(tw_) * size_t(th_), 0);
  pat_.make(rx0_, ry0_, rw_, rh_);
}

Box2f BucketHider::sampleRegion() const {
  return Box2f(V2f(float(rx0_), float(ry0_)), V2f(float(rx0_ + rw_), float(ry0_ + rh_)));
}

float BucketHider::tileDepth(int t) {
  if (tileDirty_[size_t(t)]) {
    const int tx = t % tw_, ty = t / tw_;
    float m = 0.f;
    for (int py = ty * kTile; py < std::min((ty + 1) * kTile, rh_); ++py)
      for (int px = tx * kTile; px < std::min((tx + 1) * kTile, rw_); ++px) {
        const float* o = &occ_[size_t((py * rw_ + px) * ns_)];
        for (int k = 0; k < ns_; ++k) m = std::max(m, o[k]);
      }
    tileMax_[size_t(t)] = m;
    tileDirty_[size_t(t)] = 0;
  }
  return tileMax_[size_t(t)];
}

bool BucketHider::occluded(const Box2f& r, float z) {
  if (!samplesMade_) {
    // Nothing hidden yet: nothing hides; but outside the samples is culled.
    const int x0 = std::max(0, int(std::floor(r.min.x)) - rx0_), x1 = std::min(rw_ - 1, int(std::floor(r.max.x)) - rx0_);
    const int y0 = std::max(0, int(std::floor(r.min.y)) - ry0_), y1 = std::min(rh_ - 1, int(std::floor(r.max.y)) - ry0_);
    return x0 > x1 || y0 > y1;
  }
  // Tiles of the sample region that the rectangle touches.
  const int x0 = std::max(0, int(std::floor(r.min.x)) - rx0_), x1 = std::min(rw_ - 1, int(std::floor(r.max.x)) - rx0_);
  const int y0 = std::max(0, int(std::floor(r.min.y)) - ry0_), y1 = std::min(rh_ - 1, int(std::floor(r.max.y)) - ry0_);
  if (x0 > x1 || y0 > y1) return true;  // touches none of the bucket's samples
  if (!z2_.empty()) return false;  // midpoint depth: the second surface counts too
  for (int ty = y0 / kTile; ty <= y1 / kTile; ++ty)
    for (int tx = x0 / kTile; tx <= x1 / kTile; ++tx) {
      const int t = ty * tw_ + tx;
      if (!(tileMax_[size_t(t)] < z) && !(tileDepth(t) < z)) return false;
    }
  return true;
}

size_t BucketHider::bytes() const {
  // Every array the bucket holds, per sample or not (what a bucket costs).
  size_t n = 0;
  auto add = [&n](const auto& v) { n += v.capacity() * sizeof(v[0]); };
  n += pat_.bytes();
  add(mv_), add(csgCount_), add(csgTouched_);
  add(touched_), add(z_), add(z2_), add(occ_), add(col_), add(alpha_);
  add(head_), add(frags_), add(tileMax_), add(tileDirty_), add(fx_), add(bad_), add(rz_);
  for (const auto& r : res_) add(r);
  add(wxs_), add(wys_), add(aovComposite_), add(aovSamples_), add(fragAov_), add(resolvedAov_);
  return n;
}

int BucketHider::fragmentCount(int s) const {
  if (head_.empty()) return 0;
  int n = 0;
  for (int32_t f = head_[size_t(s)]; f >= 0; f = frags_[size_t(f)].next) ++n;
  return n;
}

bool BucketHider::allBackFacing(const Grid& g) const {
  const bool persp = cam_.perspective();
  auto r = [&](int k) {
    const V3f& P = g.P[size_t(k)];
    return (persp && P.z <= 0.f) ? V3f(0.f) : cam_.toRaster(P);
  };
  for (int j = 0; j < g.nv; ++j)
    for (int i = 0; i < g.nu; ++i) {
      V3f a = r(g.idx(i, j)), b = r(g.idx(i + 1, j)), c = r(g.idx(i + 1, j + 1)), d = r(g.idx(i, j + 1));
      float a1 = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
      float a2 = (c.x - a.x) * (d.y - a.y) - (c.y - a.y) * (d.x - a.x);
      // Conservative: anything not clearly back-facing keeps the grid.
      bool back1 = (g.flipFacing != cam_.mirrored()) ? a1 > 0.f : a1 < 0.f;
      bool back2 = (g.flipFacing != cam_.mirrored()) ? a2 > 0.f : a2 < 0.f;
      if (!(back1 && back2)) return false;
    }
  return true;
}

void BucketHider::shadeSample(const ShadedGrid& g, int s, int ia, int ib, int ic, float l0, float l1, const C3f* flatC,
                              const C3f* flatO, uint64_t& hit, Stats& st) {
  const float l2 = 1.f - l0 - l1;
  const float zi = rz_[size_t(ia)] * l0 + rz_[size_t(ib)] * l1 + rz_[size_t(ic)] * l2;  // 1/z or z: linear in screen space
  const float z = cam_.perspective() ? 1.f / zi : zi;
  if (solid_ >= 0) {
    // A solid's faces meet others at equal depths (coincident faces), but
    // its vertices were snapped to the 1/kSub raster grid, which moves the
    // triangle's plane: by at most half a unit along each axis times the
    // depth's slope (1/z's, in perspective). What the CSG tie rule allows.
    const int64_t *A = fx_[size_t(ia)].p, *B = fx_[size_t(ib)].p, *C = fx_[size_t(ic)].p;
    const double area = double(edge(A, B, C[0], C[1]));
    const double za = rz_[size_t(ia)], zb = double(rz_[size_t(ib)]) - za, zc = double(rz_[size_t(ic)]) - za;
    const double gx = (zb * double(C[1] - A[1]) - zc * double(B[1] - A[1])) / area;
    const double gy = (zc * double(B[0] - A[0]) - zb * double(C[0] - A[0])) / area;
    const double e = 0.5 * (std::abs(gx) + std::abs(gy));
    tie_ = float(cam_.perspective() ? e * double(z) * double(z) : e);
  }
  storeSample(g, s, z, ia, ib, ic, l0, l1, flatC, flatO, hit, st);
  tie_ = 0.f;
}

void BucketHider::storeSample(const ShadedGrid& g, int s, float z, int ia, int ib, int ic, float l0, float l1,
                              const C3f* flatC, const C3f* flatO, uint64_t& hit, Stats& st) {
  if (!(z >= cam_.nearClip() && z <= cam_.farClip())) return;
  const float l2 = 1.f - l0 - l1;
  ++hit;
  bool won;
  if (flatC) {
    won = store(s, z, *flatC, *flatO, g.matte, st);
  } else {
    C3f c = g.Ci[size_t(ia)] * l0 + g.Ci[size_t(ib)] * l1 + g.Ci[size_t(ic)] * l2;
    C3f o = g.opaque() ? C3f(1.f) : g.Oi[size_t(ia)] * l0 + g.Oi[size_t(ib)] * l1 + g.Oi[size_t(ic)] * l2;
    won = store(s, z, c, o, g.matte, st);
  }
  const int32_t frag = lastFrag_;
  lastFrag_ = -1;
  if ((won || frag >= 0) && aovComps_ && g.aov.size() == opts_.aovs.size()) {
    // The opaque sample's values, or the new fragment's.
    if (frag >= 0 && fragAov_.size() < frags_.size() * size_t(aovComps_)) fragAov_.resize(frags_.size() * size_t(aovComps_));
    float* dst = won ? &aovSamples_[size_t(s) * size_t(aovComps_)] : &fragAov_[size_t(frag) * size_t(aovComps_)];
    for (size_t k = 0; k < g.aov.size(); ++k) {
      const int c = opts_.aovs[k].comps;
      const float* src = g.aov[k].data();
      if (opts_.aovs[k].rule == AovSpec::Rule::Nearest) {
        // Not interpolated: an id is one vertex's value, bit for bit.
        for (int q = 0; q < c; ++q) *dst++ = src[size_t(ia) * size_t(c) + size_t(q)];
        continue;
      }
      for (int q = 0; q < c; ++q)
        *dst++ = src[size_t(ia) * size_t(c) + size_t(q)] * l0 + src[size_t(ib) * size_t(c) + size_t(q)] * l1 +
                 src[size_t(ic) * size_t(c) + size_t(q)] * l2;
    }
  }
}

bool BucketHider::store(int s, float z, const C3f& c, const C3f& o, bool matte, Stats& st) {
  float& occ = occ_[size_t(s)];
  const Limits& lim = opts_.limits;
  const float thr = lim.opacityThreshold;
  const bool opaque = std::min({o.x, o.y, o.z}) >= thr && !lim.forceFragmentLists && solid_ < 0;
  if (opaque && !z2_.empty()) {
    // Midpoint depth: the second nearest opaque surface too.
    float& z2 = z2_[size_t(s)];
    if (z < z_[size_t(s)]) z2 = z_[size_t(s)];
    else if (z < z2) z2 = z;
  }
  if (!(z < occ)) return false;  // behind what already hides the sample
  touched_[size_t(s / ns_)] = 1;
  if (opaque) {
    z_[size_t(s)] = z;
    occ = z;
    col_[size_t(s)] = c;
    alpha_[size_t(s)] = matte ? 0.f : 1.f;
    markTile(s);
    return true;
  }
  if (head_.empty()) head_.assign(z_.size(), -1);
  // Insert sorted by depth (stable: after equal depths), bounded length.
  // Links are indices: frags_ may reallocate below.
  int32_t prev = -1, cur = head_[size_t(s)];
  int len = 0;
  while (cur >= 0 && frags_[size_t(cur)].z <= z) {
    prev = cur;
    cur = frags_[size_t(cur)].next;
    ++len;
  }
  if (len >= lim.maxFragments) {
    ++st.fragments_dropped;
    return false;
  }
  frags_.push_back(Frag{z, c, o, cur, matte, !front_, solid_, tie_});
  const int32_t added = int32_t(frags_.size() - 1);
  lastFrag_ = added;
  if (prev < 0) head_[size_t(s)] = added;
  else frags_[size_t(prev)].next = added;
  ++st.fragments;
  // Where the accumulated opacity reaches the threshold the sample is opaque:
  // end the list there. Past the length bound, drop the farthest.
  C3f acc(0.f);
  int count = 0;
  for (int32_t f = head_[size_t(s)]; f >= 0; f = frags_[size_t(f)].next) {
    Frag& fr = frags_[size_t(f)];
    if (fr.solid < 0) acc += (C3f(1.f) - acc) * fr.o;  // a solid's may be cut away: it hides nothing yet
    if (++count >= lim.maxFragments || std::min({acc.x, acc.y, acc.z}) >= thr) {
      if (fr.next >= 0 && count >= lim.maxFragments && std::min({acc.x, acc.y, acc.z}) < thr) ++st.fragments_dropped;
      fr.next = -1;
      if (std::min({acc.x, acc.y, acc.z}) >= thr && fr.z < occ) {
        occ = fr.z;
        markTile(s);
      }
      break;
    }
  }
  return false;
}

}  // namespace spangle
