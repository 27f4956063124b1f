// Watertightness of the scanline rasterizer: micropolygons that share edges
// cover every sample exactly once, including slivers, vertices exactly on
// sample positions and degenerate (zero-area) micropolygons.

#include "core/hider.h"
#include "core/hider_internal.h"
#include "core/options.h"

#include <gtest/gtest.h>

#include <functional>
#include <memory>
#include <random>

using namespace spangle;

namespace {

/// A camera whose raster space equals camera x, y (orthographic, y flipped):
/// raster = (x * res/2 + res/2, res/2 - y * res/2).
struct RasterSetup {
  Options opts;
  std::unique_ptr<Camera> cam;
  explicit RasterSetup(int res, int samples, bool jitter) {
    opts.xres = opts.yres = res;
    opts.projection = Projection::Orthographic;
    opts.pixelSamplesX = opts.pixelSamplesY = samples;
    opts.filter = FilterSpec{FilterType::Box, 1, 1};
    opts.jitter = jitter;
    cam = std::make_unique<Camera>(opts);
  }
  /// Camera-space point for raster (rx, ry).
  V3f fromRaster(double rx, double ry) const {
    double h = opts.xres * 0.5;
    return V3f(float((rx - h) / h), float((h - ry) / h), 1.f);
  }
};

/// A grid of translucent micropolygons over raster rectangle [x0,x1]x[y0,y1]
/// with interior vertices moved by `perturb` (boundary vertices stay on the
/// rectangle's edges, so the union is exactly the rectangle).
Grid makeGrid(const RasterSetup& s, int nu, int nv, double x0, double y0, double x1, double y1,
              const std::function<void(int, int, double&, double&)>& perturb) {
  Grid g;
  g.resize(nu, nv);
  for (int j = 0; j <= nv; ++j)
    for (int i = 0; i <= nu; ++i) {
      double x = x0 + (x1 - x0) * i / nu, y = y0 + (y1 - y0) * j / nv;
      if (i > 0 && i < nu && j > 0 && j < nv) perturb(i, j, x, y);
      size_t k = size_t(g.idx(i, j));
      g.P[k] = s.fromRaster(x, y);
      g.Ci[k] = C3f(1.f);
      g.Oi[k] = C3f(0.5f);  // translucent: every covering fragment is kept
      g.u[k] = float(i) / float(nu);
      g.v[k] = float(j) / float(nv);
    }
  return g;
}

/// Checks each sample strictly inside the rectangle has exactly one
/// fragment and each strictly outside none. Returns the number checked.
int checkCoverage(BucketHider& h, double x0, double y0, double x1, double y1) {
  int checked = 0;
  for (int s = 0; s < h.sampleCount(); ++s) {
    V2f p = h.samplePosition(s);
    bool inside = p.x > x0 && p.x < x1 && p.y > y0 && p.y < y1;
    bool outside = p.x < x0 || p.x > x1 || p.y < y0 || p.y > y1;
    if (inside) {
      EXPECT_EQ(h.fragmentCount(s), 1) << "sample at " << p.x << "," << p.y;
      ++checked;
    } else if (outside) {
      EXPECT_EQ(h.fragmentCount(s), 0) << "sample at " << p.x << "," << p.y;
    }
  }
  return checked;
}

}  // namespace

TEST(Raster, RandomMeshCoversEachSampleOnce) {
  RasterSetup s(32, 4, true);
  BucketHider h(s.opts, *s.cam);
  h.begin(0, 0, 32, 32);
  std::mt19937 rng(7);
  // Up to a quarter cell each way: irregular, never folded (a fold is real
  // double coverage).
  std::uniform_real_distribution<double> jit(-0.25, 0.25);
  const int nu = 23, nv = 19;
  double cw = 28.0 / nu, ch = 28.0 / nv;
  Grid g = makeGrid(s, nu, nv, 2, 2, 30, 30, [&](int, int, double& x, double& y) {
    x += jit(rng) * cw;
    y += jit(rng) * ch;
  });
  Stats st;
  h.hide(g, true, st);
  EXPECT_GT(checkCoverage(h, 2, 2, 30, 30), 10000);
}

TEST(Raster, VerticesExactlyOnSamplesAndSlivers) {
  // Without jitter samples sit at stratum centres; put many vertices exactly
  // on them, and squeeze columns into slivers a fraction of a sample wide.
  RasterSetup s(16, 4, false);
  BucketHider h(s.opts, *s.cam);
  h.begin(0, 0, 16, 16);
  const int nu = 16, nv = 16;
  Grid g = makeGrid(s, nu, nv, 1, 1, 15, 15, [&](int i, int j, double& x, double& y) {
    // Snap to the nearest sample centre (k + 0.125 + 0.25 m).
    if ((i + j) % 2 == 0) {
      x = std::floor(x * 4) / 4 + 0.125;
      y = std::floor(y * 4) / 4 + 0.125;
    }
    if (i % 5 == 0) x += 0.4;  // column i nearly meets column i+1: slivers
  });
  Stats st;
  h.hide(g, false, st);
  EXPECT_GT(checkCoverage(h, 1, 1, 15, 15), 2500);
}

TEST(Raster, CollapsedRowsAndBackFacingAreWatertight) {
  // Collapsed vertices (zero-area micropolygons, like a sphere's pole) and a
  // mesh that is back-facing as a whole are still covered exactly once.
  RasterSetup s(16, 3, true);
  for (bool flip : {false, true}) {
    BucketHider h(s.opts, *s.cam);
    h.begin(0, 0, 16, 16);
    Grid g = makeGrid(s, 9, 9, 1.5, 1.5, 14.5, 14.5, [&](int i, int j, double& x, double& y) {
      if (j == 4) y = 1.5 + 13.0 * 5 / 9;  // row 4 collapses onto row 5
      if (i == 2 && j == 2) x = 1.5 + 13.0 * 3 / 9;
    });
    if (flip)  // mirror in x: every micropolygon now has the other orientation
      for (auto& P : g.P) P.x = -P.x;
    Stats st;
    h.hide(g, true, st);
    double x0 = flip ? 16 - 14.5 : 1.5, x1 = flip ? 16 - 1.5 : 14.5;
    EXPECT_GT(checkCoverage(h, x0, 1.5, x1, 14.5), 1000);
  }
}

TEST(Raster, SidesOneCullsBackFacingMicropolygons) {
  RasterSetup s(16, 2, true);
  BucketHider h(s.opts, *s.cam);
  h.begin(0, 0, 16, 16);
  Grid g = makeGrid(s, 4, 4, 2, 2, 14, 14, [](int, int, double&, double&) {});
  g.twoSided = false;
  Stats st;
  h.hide(g, true, st);
  // u right, v down in raster => dPdu x dPdv faces the camera-space -z... this
  // grid is front- or back-facing; with the facing flipped exactly the other
  // set is culled.
  uint64_t culledA = st.culled_backface_micropolygons, hitA = st.samples_hit;
  BucketHider h2(s.opts, *s.cam);
  h2.begin(0, 0, 16, 16);
  g.flipFacing = true;
  Stats st2;
  h2.hide(g, true, st2);
  EXPECT_EQ(culledA + st2.culled_backface_micropolygons, 32u);  // 16 quads, 2 triangles each
  EXPECT_TRUE((hitA == 0) != (st2.samples_hit == 0));
}

// A bound far beyond int's range (a point near the eye through a large lens)
// or NaN becomes a span of the region, never a cast out of range: the cast
// was undefined, and on x86 a bound reaching past 2^31 pixels drew nothing.
TEST(Raster, PixelSpansOfBoundsBeyondTheIntRange) {
  using spangle::hider_detail::pixelSpan;
  int p0, p1;
  pixelSpan(3.5, 7.2, 0, 31, p0, p1);
  EXPECT_EQ(p0, 3);
  EXPECT_EQ(p1, 7);
  pixelSpan(-1e20, 1e20, 0, 31, p0, p1);  // the whole region
  EXPECT_EQ(p0, 0);
  EXPECT_EQ(p1, 31);
  pixelSpan(-5.0, 3e12, -4, 27, p0, p1);
  EXPECT_EQ(p0, -4);
  EXPECT_EQ(p1, 27);
  pixelSpan(-0.5, 0.5, 0, 31, p0, p1);  // floor, not truncation
  EXPECT_EQ(p0, 0);
  EXPECT_EQ(p1, 0);
  pixelSpan(31.5, 40.0, 0, 31, p0, p1);  // within the last pixel
  EXPECT_EQ(p0, 31);
  EXPECT_EQ(p1, 31);
  for (auto [a, b] : {std::pair{32.0, 50.0}, {-9.0, -1.0}, {std::nan(""), 5.0}, {1.0, std::nan("")}, {5.0, 2.0}}) {
    pixelSpan(a, b, 0, 31, p0, p1);
    EXPECT_GT(p0, p1) << a << " " << b;  // none
  }
}
