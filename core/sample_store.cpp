// The sample store: depth test, fragment lists, occlusion tiles, output
// variables (core/sample_store.h).
#include "core/sample_store.h"

#include "core/hider_internal.h"
#include "core/options.h"

#include <algorithm>
#include <cmath>

namespace spangle {

using namespace hider_detail;

SampleStore::SampleStore(const Options& o, const Camera& cam) : opts_(o), cam_(cam) {
  for (const AovSpec& a : o.aovs) aovComps_ += a.comps;
}

void SampleStore::reset(int rw, int rh, int ns) {
  rw_ = rw, rh_ = rh, ns_ = ns;
  tw_ = (rw_ + kTile - 1) / kTile;
  th_ = (rh_ + kTile - 1) / kTile;
  const size_t n = size_t(rw_) * size_t(rh_) * size_t(ns_);
  opaqueZ.assign(n, kInf);
  if (opts_.depthFilter == Options::DepthFilter::Midpoint) secondZ.assign(n, kInf);
  else secondZ.clear();
  hiddenZ.assign(n, kInf);
  opaqueC.assign(n, C3f(0.f));
  opaqueA.assign(n, 0.f);
  touched.assign(size_t(rw_) * size_t(rh_), 0);
  head.clear();
  frags.clear();
  fragAov.clear();
  if (aovComps_) aovSamples.assign(n * size_t(aovComps_), 0.f);
  tileMax_.assign(size_t(tw_) * size_t(th_), kInf);
  tileDirty_.assign(size_t(tw_) * size_t(th_), 0);
}

float SampleStore::tileDepth(int t) {
  if (tileDirty_[size_t(t)]) {
    const int tx = t % tw_, ty = t / tw_;
    float m = 0.f;
    for (int py = ty * kTile; py < std::min((ty + 1) * kTile, rh_); ++py)
      for (int px = tx * kTile; px < std::min((tx + 1) * kTile, rw_); ++px) {
        const float* o = &hiddenZ[size_t((py * rw_ + px) * ns_)];
        for (int k = 0; k < ns_; ++k) m = std::max(m, o[k]);
      }
    tileMax_[size_t(t)] = m;
    tileDirty_[size_t(t)] = 0;
  }
  return tileMax_[size_t(t)];
}

bool SampleStore::occluded(int x0, int y0, int x1, int y1, float z) {
  if (!secondZ.empty()) return false;  // midpoint depth: the second surface counts too
  for (int ty = y0 / kTile; ty <= y1 / kTile; ++ty)
    for (int tx = x0 / kTile; tx <= x1 / kTile; ++tx) {
      const int t = ty * tw_ + tx;
      if (!(tileMax_[size_t(t)] < z) && !(tileDepth(t) < z)) return false;
    }
  return true;
}

size_t SampleStore::bytes() const {
  size_t n = 0;
  auto add = [&n](const auto& v) { n += v.capacity() * sizeof(v[0]); };
  add(touched), add(opaqueZ), add(secondZ), add(hiddenZ), add(opaqueC), add(opaqueA);
  add(head), add(frags), add(tileMax_), add(tileDirty_), add(aovSamples), add(fragAov);
  return n;
}

int SampleStore::fragmentCount(int s) const {
  if (head.empty()) return 0;
  int n = 0;
  for (int32_t f = head[size_t(s)]; f >= 0; f = frags[size_t(f)].next) ++n;
  return n;
}

void SampleStore::put(const ShadedGrid& g, int s, float z, int ia, int ib, int ic, float l0, float l1, const C3f* flatC,
                      const C3f* flatO, const Source& src, uint64_t& hit, Stats& st) {
  if (!(z >= cam_.nearClip() && z <= cam_.farClip())) return;
  const float l2 = 1.f - l0 - l1;
  ++hit;
  bool won;
  if (flatC) {
    won = store(s, z, *flatC, *flatO, g.matte, src, st);
  } else {
    C3f c = g.Ci[size_t(ia)] * l0 + g.Ci[size_t(ib)] * l1 + g.Ci[size_t(ic)] * l2;
    C3f o = g.opaque() ? C3f(1.f) : g.Oi[size_t(ia)] * l0 + g.Oi[size_t(ib)] * l1 + g.Oi[size_t(ic)] * l2;
    won = store(s, z, c, o, g.matte, src, st);
  }
  const int32_t frag = lastFrag_;
  lastFrag_ = -1;
  if ((won || frag >= 0) && aovComps_ && g.aov.size() == opts_.aovs.size()) {
    // The opaque sample's values, or the new fragment's.
    if (frag >= 0 && fragAov.size() < frags.size() * size_t(aovComps_)) fragAov.resize(frags.size() * size_t(aovComps_));
    float* dst = won ? &aovSamples[size_t(s) * size_t(aovComps_)] : &fragAov[size_t(frag) * size_t(aovComps_)];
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

bool SampleStore::store(int s, float z, const C3f& c, const C3f& o, bool matte, const Source& src, Stats& st) {
  float& occ = hiddenZ[size_t(s)];
  const Limits& lim = opts_.limits;
  const float thr = lim.opacityThreshold;
  const bool opaque = std::min({o.x, o.y, o.z}) >= thr && !lim.forceFragmentLists && src.solid < 0;
  if (opaque && !secondZ.empty()) {
    // Midpoint depth: the second nearest opaque surface too.
    float& z2 = secondZ[size_t(s)];
    if (z < opaqueZ[size_t(s)]) z2 = opaqueZ[size_t(s)];
    else if (z < z2) z2 = z;
  }
  if (!(z < occ)) return false;  // behind what already hides the sample
  touched[size_t(s / ns_)] = 1;
  if (opaque) {
    opaqueZ[size_t(s)] = z;
    occ = z;
    opaqueC[size_t(s)] = c;
    opaqueA[size_t(s)] = matte ? 0.f : 1.f;
    markTile(s);
    return true;
  }
  if (head.empty()) head.assign(opaqueZ.size(), -1);
  // Insert sorted by depth (stable: after equal depths), bounded length.
  // Links are indices: frags may reallocate below.
  int32_t prev = -1, cur = head[size_t(s)];
  int len = 0;
  while (cur >= 0 && frags[size_t(cur)].z <= z) {
    prev = cur;
    cur = frags[size_t(cur)].next;
    ++len;
  }
  if (len >= lim.maxFragments) {
    ++st.fragments_dropped;
    return false;
  }
  frags.push_back(Frag{z, c, o, cur, matte, !src.front, src.solid, src.tie});
  const int32_t added = int32_t(frags.size() - 1);
  lastFrag_ = added;
  if (prev < 0) head[size_t(s)] = added;
  else frags[size_t(prev)].next = added;
  ++st.fragments;
  // Where the accumulated opacity reaches the threshold the sample is opaque:
  // end the list there. Past the length bound, drop the farthest.
  C3f acc(0.f);
  int count = 0;
  for (int32_t f = head[size_t(s)]; f >= 0; f = frags[size_t(f)].next) {
    Frag& fr = frags[size_t(f)];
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
