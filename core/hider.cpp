// The hider of a bucket: its samples, store and rasterizers put together
// (core/hider.h). The rasterizers: raster_still.cpp, raster_motion.cpp; the
// store: sample_store.cpp; resolve and filtering: hider_resolve.cpp.
#include "core/hider.h"

#include "core/filter.h"
#include "core/hider_internal.h"

#include <algorithm>
#include <cmath>

namespace spangle {

using namespace hider_detail;

BucketHider::BucketHider(const Options& o, const Camera& cam)
    : opts_(o),
      cam_(cam),
      filter_(o.filter, kSub),
      pat_(o),
      view_{o, cam, pat_},
      store_(o, cam),
      still_(view_, store_),
      motion_(view_, store_) {
  view_.nx = o.pixelSamplesX;
  view_.ny = o.pixelSamplesY;
  view_.ns = view_.nx * view_.ny;
  margin_x_ = filterMargin(o.filter.xwidth);
  margin_y_ = filterMargin(o.filter.ywidth);
  for (const AovSpec& a : o.aovs) {
    aovComps_ += a.comps;
    for (int q = 0; q < a.comps; ++q) aovComposite_.push_back(a.rule == AovSpec::Rule::Composite ? 1 : 0);
  }
}

void BucketHider::begin(int x0, int y0, int x1, int y1) {
  bx0_ = x0, by0_ = y0, bx1_ = x1, by1_ = y1;
  view_.rx0 = x0 - margin_x_;
  view_.ry0 = y0 - margin_y_;
  view_.rw = (x1 - x0) + 2 * margin_x_;
  view_.rh = (y1 - y0) + 2 * margin_y_;
  // The samples are made when the first grid arrives: a bucket that sees
  // nothing costs nothing.
  samplesMade_ = false;
}

void BucketHider::makeSamples() {
  if (samplesMade_) return;
  samplesMade_ = true;
  store_.reset(view_.rw, view_.rh, view_.ns);
  pat_.make(view_.rx0, view_.ry0, view_.rw, view_.rh);
  motion_.beginBucket();
}

Box2f BucketHider::sampleRegion() const {
  return Box2f(V2f(float(view_.rx0), float(view_.ry0)), V2f(float(view_.rx0 + view_.rw), float(view_.ry0 + view_.rh)));
}

bool BucketHider::occluded(const Box2f& r, float z) {
  // The region's pixels that the rectangle touches.
  int x0, x1, y0, y1;
  pixelSpan(double(r.min.x) - view_.rx0, double(r.max.x) - view_.rx0, 0, view_.rw - 1, x0, x1);
  pixelSpan(double(r.min.y) - view_.ry0, double(r.max.y) - view_.ry0, 0, view_.rh - 1, y0, y1);
  if (x0 > x1 || y0 > y1) return true;  // touches none of the bucket's samples
  // Nothing hidden yet: nothing hides.
  return samplesMade_ && store_.occluded(x0, y0, x1, y1, z);
}

void BucketHider::hide(const Grid& grid, bool smooth, Stats& st) {
  ShadedGrid g;
  Grid copy = grid;
  g.take(copy);
  hide(g, smooth, st);
}

void BucketHider::hide(const ShadedGrid& g, bool smooth, Stats& st) {
  makeSamples();
  if (g.particles()) motion_.hidePoints(g, st);
  else if ((g.moving() && !pat_.tm.empty()) || !pat_.lx.empty()) motion_.hide(g, smooth, st);
  else still_.hide(g, smooth, st);
}

size_t BucketHider::bytes() const {
  // Every array the bucket holds, per sample or not (what a bucket costs).
  size_t n = pat_.bytes() + store_.bytes() + still_.bytes() + motion_.bytes();
  auto add = [&n](const auto& v) { n += v.capacity() * sizeof(v[0]); };
  add(csgCount_), add(csgTouched_);
  for (const auto& r : res_) add(r);
  add(wxs_), add(wys_), add(aovComposite_), add(resolvedAov_);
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

}  // namespace spangle
