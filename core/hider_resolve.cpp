// Resolve: each sample's visible fragments composited front to back (CSG
// solids cut by Patel and Hubbold's rule, with coincident crossings as one
// event), output variables, the pixel filter, and deep pixels.
#include "core/hider.h"

#include "core/filter.h"
#include "core/hider_internal.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace spangle {

using namespace hider_detail;

float BucketHider::pixelDepth(size_t own) const {
  using DF = Options::DepthFilter;
  const DF f = opts_.depthFilter;
  float m = f == DF::Max ? -kInf : kInf;
  double sum = 0;
  int count = 0;
  for (int k = 0; k < view_.ns; ++k) {
    float z = store_.opaqueZ[own + size_t(k)];
    if (f == DF::Midpoint) {
      const float z2 = store_.secondZ[own + size_t(k)];
      z = z2 < kInf ? 0.5f * (z + z2) : kInf;
    }
    if (f == DF::Max) m = std::max(m, z);
    else if (f == DF::Average) {
      if (z < kInf) sum += z, ++count;
    } else {
      m = std::min(m, z);
    }
  }
  if (f == DF::Average) return count ? float(sum / count) : kInf;
  return m;
}

size_t BucketHider::nearestSample(int px, int py) const {
  const int cx = px * kSub + kSub / 2, cy = py * kSub + kSub / 2;
  const size_t base = size_t((((py - view_.ry0) * view_.rw) + (px - view_.rx0)) * view_.ns);
  size_t best = base;
  int64_t bestD = INT64_MAX;
  for (int k = 0; k < view_.ns; ++k) {
    const int64_t dx = pat_.sx[base + size_t(k)] - cx, dy = pat_.sy[base + size_t(k)] - cy;
    if (dx * dx + dy * dy < bestD) bestD = dx * dx + dy * dy, best = base + size_t(k);
  }
  return best;
}

bool BucketHider::inside(int n) const {
  const CsgNode& node = opts_.csg[size_t(n)];
  switch (node.op) {
    case CsgNode::Op::Primitive: return csgCount_[size_t(n)] > 0;
    case CsgNode::Op::Union:
      for (int k : node.kids)
        if (inside(k)) return true;
      return false;
    case CsgNode::Op::Intersection:
      for (int k : node.kids)
        if (!inside(k)) return false;
      return !node.kids.empty();
    case CsgNode::Op::Difference:
      if (node.kids.empty() || !inside(node.kids[0])) return false;
      for (size_t k = 1; k < node.kids.size(); ++k)
        if (inside(node.kids[k])) return false;
      return true;
  }
  return false;
}

template <class F>
void BucketHider::visible(size_t s, F&& f) {
  const bool csg = !opts_.csg.empty();
  if (csg && csgCount_.size() != opts_.csg.size()) csgCount_.assign(opts_.csg.size(), 0);
  bool stopped = false;
  if (!store_.head.empty())
    for (int32_t i = store_.head[s]; i >= 0;) {
      const SampleStore::Frag& fr = store_.frags[size_t(i)];
      if (!(fr.z < store_.opaqueZ[s])) break;
      int32_t shown = i, next = fr.next;
      if (csg && fr.solid >= 0) {
        // Seen only where the ray crosses the boundary of its whole solid.
        // Crossings of one solid at one depth (coincident faces: a cutter's
        // cap on the solid's face, two boxes sharing a face) are one event,
        // so the order they are sorted in cannot matter: every count of the
        // group changes, then the group is seen if the ray crossed the
        // solid's boundary, as the fragment whose crossing made it so.
        const int root = opts_.csg[size_t(fr.solid)].root;
        const bool before = inside(root);
        const float tie = fr.z + fr.tie + kCsgTie * std::abs(fr.z);
        int n = 0;
        for (int32_t j = i; j >= 0; j = store_.frags[size_t(j)].next, ++n) {
          const SampleStore::Frag& g = store_.frags[size_t(j)];
          if (g.solid < 0 || !(g.z <= tie + g.tie) || !(g.z < store_.opaqueZ[s]) || opts_.csg[size_t(g.solid)].root != root) break;
          if (csgCount_[size_t(g.solid)] == 0) csgTouched_.push_back(g.solid);
          csgCount_[size_t(g.solid)] += g.back ? -1 : 1;
          next = g.next;
        }
        if (stopped || inside(root) == before) {  // (once stopped: only counting, for open solids)
          i = next;
          continue;
        }
        if (n > 1)
          for (int32_t j = i; j != next; j = store_.frags[size_t(j)].next) {
            const SampleStore::Frag& g = store_.frags[size_t(j)];
            const int d = g.back ? -1 : 1;
            csgCount_[size_t(g.solid)] -= d;
            const bool without = inside(root);
            csgCount_[size_t(g.solid)] += d;
            if (without == before) {
              shown = j;
              break;
            }
          }
      }
      i = next;
      if (stopped) continue;
      const SampleStore::Frag& sf = store_.frags[size_t(shown)];
      if (f(sf.z, sf.c, sf.o, sf.matte, shown)) {
        stopped = true;
        if (!countCsg_) break;
      }
    }
  if (!stopped && store_.opaqueZ[s] < kInf) f(store_.opaqueZ[s], store_.opaqueC[s], C3f(1.f), store_.opaqueA[s] == 0.f, -1);
  if (countCsg_ && !csgTouched_.empty()) {
    // A ray that went all the way through (nothing opaque but solids in
    // front of their far sides, every fragment kept) leaves every closed
    // solid it entered: else a solid is open.
    bool open = false;
    if (!(store_.opaqueZ[s] < kInf))
      for (int n : csgTouched_) open |= csgCount_[size_t(n)] != 0;
    ++csgSamples_;
    csgOpen_ += open;
  }
  for (int n : csgTouched_) csgCount_[size_t(n)] = 0;
  csgTouched_.clear();
}

void BucketHider::resolveDeep(FrameBuffer& fb, Stats& st) {
  struct Entry {
    float z;
    float c[3], a;  // weighted contributions to the flat pixel
  };
  thread_local std::vector<Entry> entries;
  const float thr = opts_.limits.opacityThreshold;
  for (int py = by0_; py < by1_; ++py)
    for (int px = bx0_; px < bx1_; ++px) {
      const int cx = px * kSub + kSub / 2, cy = py * kSub + kSub / 2;
      entries.clear();
      double wsum = 0;
      for (int qy = py - margin_y_; qy <= py + margin_y_; ++qy)
        for (int qx = px - margin_x_; qx <= px + margin_x_; ++qx) {
          const size_t qpix = size_t(((qy - view_.ry0) * view_.rw) + (qx - view_.rx0));
          for (int k = 0; k < view_.ns; ++k) {
            const size_t s = qpix * size_t(view_.ns) + size_t(k);
            const float w = filter_(pat_.sx[s] - cx, pat_.sy[s] - cy);
            if (w == 0.f) continue;
            wsum += w;
            if (!store_.touched[qpix]) continue;
            // The sample's fragments front to back, as resolve composites them.
            C3f T(1.f);
            visible(s, [&](float z, const C3f& c, const C3f& o, bool matte, int32_t) {
              const C3f tc = T * c;
              const float ta = matte ? 0.f : (T.x * o.x + T.y * o.y + T.z * o.z) * (1.f / 3.f);
              entries.push_back(Entry{z, {w * tc.x, w * tc.y, w * tc.z}, w * ta});
              T *= C3f(1.f) - o;
              return std::max({T.x, T.y, T.z}) <= 1.f - thr;
            });
          }
        }
      const size_t pix = size_t(py - fb.y0) * size_t(fb.width) + size_t(px - fb.x0);
      if (entries.empty() || wsum == 0) continue;
      std::stable_sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return a.z < b.z; });
      const float k = float(1.0 / wsum);
      double A = 0;  // alpha so far (flat)
      int count = 0;
      for (size_t i = 0; i < entries.size();) {
        // Fragments within 0.5% of the first's depth: one deep sample.
        const float zf = entries[i].z;
        double c[3] = {0, 0, 0}, a = 0;
        float zb = zf;
        for (; i < entries.size() && entries[i].z <= zf + 5e-3f * std::abs(zf); ++i) {
          for (int q = 0; q < 3; ++q) c[q] += double(entries[i].c[q]) * k;
          a += double(entries[i].a) * k;
          zb = entries[i].z;
        }
        const double rest = 1.0 - A;  // what the samples in front leave
        if (rest <= 1e-7) {
          ++st.deep_dropped;
          continue;
        }
        const double alpha = std::clamp(a / rest, 0.0, 1.0);
        for (int q = 0; q < 3; ++q) fb.deepSamples.push_back(float(c[q] / rest));
        fb.deepSamples.push_back(float(alpha));
        fb.deepSamples.push_back(zf);
        fb.deepSamples.push_back(zb);
        A += a;
        ++count;
      }
      fb.deepCount[pix] = count;
      st.deep_samples += uint64_t(count);
    }
}

void BucketHider::resolve(FrameBuffer& fb, Stats& st) {
  if (!fb.deepCount.empty() && samplesMade_) resolveDeep(fb, st);
  if (!samplesMade_) clearBucket(fb);  // nothing was hidden in this bucket
  else {
    compositeSamples(st);
    if (filter_.separable() && aovComps_ == 0) filterSeparable(fb);
    else filterPixels(fb);
  }
  ++st.buckets;
}

void BucketHider::clearBucket(FrameBuffer& fb) const {
  for (int py = by0_; py < by1_; ++py)
    for (int px = bx0_; px < bx1_; ++px) {
      const size_t pix = size_t(py - fb.y0) * size_t(fb.width) + size_t(px - fb.x0);
      for (int c = 0; c < 4; ++c) fb.rgba[pix * 4 + size_t(c)] = 0.f;
      fb.z[pix] = kInf;
      for (size_t a = 0; a < opts_.aovs.size() && a < fb.aov.size(); ++a)
        for (int q = 0; q < opts_.aovs[a].comps; ++q) fb.aov[a][pix * size_t(opts_.aovs[a].comps) + size_t(q)] = 0.f;
    }
}

void BucketHider::compositeSamples(Stats& st) {
  const size_t n = store_.opaqueZ.size();
  if (aovComps_) resolvedAov_.assign(n * size_t(aovComps_), 0.f);
  for (auto& r : res_) r.resize(n);
  const float thr = opts_.limits.opacityThreshold;
  for (size_t s = 0; s < n; ++s) {
    if (!store_.touched[s / size_t(view_.ns)]) {
      // Nothing stored at this pixel: every sample is empty.
      const size_t end = (s / size_t(view_.ns) + 1) * size_t(view_.ns);
      for (; s < end; ++s) res_[0][s] = res_[1][s] = res_[2][s] = res_[3][s] = 0.f;
      --s;
      continue;
    }
    // Front to back: colour and alpha through the transmittance T; a matte
    // fragment attenuates what lies behind it and adds neither.
    C3f c(0.f), a(0.f), T(1.f);
    // Output variables: colour-like ones composite through the fragments
    // as Ci does (each weighted by its opacity), the others take the
    // nearest opaque surface's.
    float* av = aovComps_ ? &resolvedAov_[s * size_t(aovComps_)] : nullptr;
    if (av) {
      const float* opaque = &store_.aovSamples[s * size_t(aovComps_)];
      for (int q = 0; q < aovComps_; ++q) av[q] = aovComposite_[size_t(q)] ? 0.f : opaque[q];
    }
    countCsg_ = !opts_.csg.empty();
    visible(s, [&](float, const C3f& fc, const C3f& fo, bool matte, int32_t fi) {
      if (av) {
        const float w = (T.x * fo.x + T.y * fo.y + T.z * fo.z) * (1.f / 3.f);
        const float* src = fi >= 0 ? &store_.fragAov[size_t(fi) * size_t(aovComps_)] : &store_.aovSamples[s * size_t(aovComps_)];
        for (int q = 0; q < aovComps_; ++q)
          if (aovComposite_[size_t(q)]) av[q] += w * src[q];
      }
      c += T * fc;
      if (!matte) a += T * fo;
      T *= C3f(1.f) - fo;
      return std::max({T.x, T.y, T.z}) <= 1.f - thr;
    });
    countCsg_ = false;
    res_[0][s] = c.x, res_[1][s] = c.y, res_[2][s] = c.z, res_[3][s] = (a.x + a.y + a.z) * (1.f / 3.f);
  }
  st.csg_samples += csgSamples_, st.csg_open_samples += csgOpen_;
  csgSamples_ = csgOpen_ = 0;
}

void BucketHider::filterSeparable(FrameBuffer& fb) {
  // Each sample's weights towards the pixels d = -m..m away, once; then
  // each pixel sums its neighbours' samples, contiguous.
  const size_t n = store_.opaqueZ.size();
  const int nxw = 2 * margin_x_ + 1, nyw = 2 * margin_y_ + 1;
  wxs_.resize(size_t(nxw) * n);
  wys_.resize(size_t(nyw) * n);
  for (size_t s = 0; s < n; ++s) {
    const int ox = int(pat_.offx[s]) - kSub / 2, oy = int(pat_.offy[s]) - kSub / 2;  // from its own pixel's centre
    for (int d = -margin_x_; d <= margin_x_; ++d) wxs_[size_t(d + margin_x_) * n + s] = filter_.wx(ox - d * kSub);
    for (int d = -margin_y_; d <= margin_y_; ++d) wys_[size_t(d + margin_y_) * n + s] = filter_.wy(oy - d * kSub);
  }
  const int ns = view_.ns;
  for (int py = by0_; py < by1_; ++py)
    for (int px = bx0_; px < bx1_; ++px) {
      float acc[4] = {0, 0, 0, 0}, wsum = 0;
      for (int qy = py - margin_y_; qy <= py + margin_y_; ++qy)
        for (int qx = px - margin_x_; qx <= px + margin_x_; ++qx) {
          const size_t qpix = size_t(((qy - view_.ry0) * view_.rw) + (qx - view_.rx0));
          if (!store_.touched[qpix]) {
            // Empty samples add weight only.
            const float* __restrict wx = &wxs_[size_t(px - qx + margin_x_) * n + qpix * size_t(ns)];
            const float* __restrict wy = &wys_[size_t(py - qy + margin_y_) * n + qpix * size_t(ns)];
            float sw = 0;
            for (int k = 0; k < ns; ++k) sw += wx[k] * wy[k];
            wsum += sw;
            continue;
          }
          const size_t base = qpix * size_t(ns);
          // Sample in pixel q, target pixel p: p = q + d.
          const float* __restrict wx = &wxs_[size_t(px - qx + margin_x_) * n + base];
          const float* __restrict wy = &wys_[size_t(py - qy + margin_y_) * n + base];
          const float *__restrict r = &res_[0][base], *__restrict gg = &res_[1][base], *__restrict bb = &res_[2][base],
                      *__restrict aa = &res_[3][base];
          float s0 = 0, s1 = 0, s2 = 0, s3 = 0, sw = 0;
          for (int k = 0; k < ns; ++k) {
            const float w = wx[k] * wy[k];
            s0 += w * r[k], s1 += w * gg[k], s2 += w * bb[k], s3 += w * aa[k], sw += w;
          }
          acc[0] += s0, acc[1] += s1, acc[2] += s2, acc[3] += s3, wsum += sw;
        }
      const float zmin = pixelDepth(size_t((((py - view_.ry0) * view_.rw) + (px - view_.rx0)) * ns));
      const size_t pix = size_t(py - fb.y0) * size_t(fb.width) + size_t(px - fb.x0);
      float* out = &fb.rgba[pix * 4];
      if (wsum == 0) {
        // No sample under a filter narrower than the samples' spacing:
        // the pixel's sample nearest its centre.
        const size_t s = nearestSample(px, py);
        for (int c = 0; c < 4; ++c) out[c] = res_[c][s];
      } else {
        const float k = 1.f / wsum;
        for (int c = 0; c < 4; ++c) out[c] = acc[c] * k;
      }
      fb.z[pix] = zmin;
    }
}

void BucketHider::filterPixels(FrameBuffer& fb) {
  // Pixel filter over the samples around each pixel centre.
  for (int py = by0_; py < by1_; ++py)
    for (int px = bx0_; px < bx1_; ++px) {
      const int cx = px * kSub + kSub / 2, cy = py * kSub + kSub / 2;
      double acc[4] = {0, 0, 0, 0}, wsum = 0;
      double aacc[64] = {0};  // output variables (at most 64 floats a pixel)
      const int na = std::min(aovComps_, 64);
      const float zmin = pixelDepth(size_t((((py - view_.ry0) * view_.rw) + (px - view_.rx0)) * view_.ns));
      for (int qy = py - margin_y_; qy <= py + margin_y_; ++qy)
        for (int qx = px - margin_x_; qx <= px + margin_x_; ++qx) {
          int base = (((qy - view_.ry0) * view_.rw) + (qx - view_.rx0)) * view_.ns;
          for (int k = 0; k < view_.ns; ++k) {
            size_t s = size_t(base + k);
            float w = filter_(pat_.sx[s] - cx, pat_.sy[s] - cy);
            if (w == 0.f) continue;
            acc[0] += double(w) * res_[0][s];
            acc[1] += double(w) * res_[1][s];
            acc[2] += double(w) * res_[2][s];
            acc[3] += double(w) * res_[3][s];
            for (int q = 0; q < na; ++q) aacc[q] += double(w) * resolvedAov_[s * size_t(aovComps_) + size_t(q)];
            wsum += w;
          }
        }
      const size_t pix = size_t(py - fb.y0) * size_t(fb.width) + size_t(px - fb.x0);
      float* out = &fb.rgba[pix * 4];
      double k = wsum != 0 ? 1.0 / wsum : 0.0;
      if (wsum == 0) {
        // No sample under a filter narrower than the samples' spacing: the
        // pixel's sample nearest its centre, for the image and its variables.
        const size_t s = nearestSample(px, py);
        for (int c = 0; c < 4; ++c) acc[c] = res_[c][s];
        for (int q = 0; q < na; ++q) aacc[q] = resolvedAov_[s * size_t(aovComps_) + size_t(q)];
        k = 1.0;
      }
      for (int ch = 0; ch < 4; ++ch) out[ch] = float(acc[ch] * k);
      fb.z[pix] = zmin;
      // Nearest-rule variables (object ids): the pixel's own sample with
      // the nearest opaque surface, not a blend of neighbours.
      size_t nearest = SIZE_MAX;
      float zn = kInf;
      const size_t own = size_t((((py - view_.ry0) * view_.rw) + (px - view_.rx0)) * view_.ns);
      for (int q = 0; q < view_.ns; ++q)
        if (store_.opaqueZ[own + size_t(q)] < zn) zn = store_.opaqueZ[own + size_t(q)], nearest = own + size_t(q);
      for (size_t a = 0, off = 0; a < opts_.aovs.size() && a < fb.aov.size(); ++a) {
        const int c = opts_.aovs[a].comps;
        const bool near = opts_.aovs[a].rule == AovSpec::Rule::Nearest;
        for (int q = 0; q < c && int(off) + q < na; ++q)
          fb.aov[a][pix * size_t(c) + size_t(q)] =
              near ? (nearest == SIZE_MAX ? 0.f : store_.aovSamples[nearest * size_t(aovComps_) + off + size_t(q)])
                   : float(aacc[off + size_t(q)] * k);
        off += size_t(c);
      }
    }
}

}  // namespace spangle
