#pragma once
/// \file
/// The hider of a bucket, as pbrt-v4 separates Sampler, Filter and Film:
/// the samples (positions, times, lens positions: sample_pattern.h), the
/// rasterizers that find what each sample sees (one a kind, each with its
/// tie rule: rasterizers.h), the sample store they put it in (the A-buffer:
/// sample_store.h, where rays will plug in too), and the resolve
/// (hider_resolve.cpp: compositing, CSG, output variables, the pixel filter
/// of filter.h, deep pixels).
///
/// Depth is interpolated as 1/z under perspective (what is linear in screen
/// space), z under orthographic projection. Micropolygons with a vertex that
/// cannot be projected (behind the eye, outside the fixed-point range, not
/// finite) are skipped and counted, never clamped.
///
/// Fragments whose opacity reaches Option "limits" "othreshold" go to a
/// per-sample z-buffer (the fast path: no lists); others to per-sample
/// fragment lists, sorted by depth, allocated only when such a fragment
/// arrives (DESIGN: model only what the scene needs). A list whose
/// accumulated opacity reaches the threshold makes its sample opaque at that
/// depth: what lies behind is hidden and culled. Resolve composites lists
/// front to back over the opaque sample; matte fragments hold out what is
/// behind them by their opacity and add neither colour nor alpha.

#include "core/filter.h"
#include "core/framebuffer.h"
#include "core/grid.h"
#include "core/options.h"
#include "core/rasterizers.h"
#include "core/sample_pattern.h"
#include "core/sample_store.h"
#include "core/stats.h"

#include <cstdint>
#include <vector>

namespace spangle {

class BucketHider {
 public:
  static constexpr int kSubBits = SamplePattern::kSubBits;
  static constexpr int kSub = SamplePattern::kSub;

  BucketHider(const Options& o, const Camera& cam);
  /// Starts a bucket covering pixels [x0,x1) x [y0,y1).
  void begin(int x0, int y0, int x1, int y1);
  /// Raster rectangle holding every sample of the bucket (with filter margin).
  Box2f sampleRegion() const;
  /// True if everything of the raster rectangle `r` at depths beyond `z`
  /// is hidden by what the bucket holds: every sample of the bucket inside
  /// `r` (with its filter margin) is hidden nearer than z. Answered from the
  /// farthest hiding depth of small tiles of samples (4 x 4 pixels), so a
  /// grid behind a near object is culled even where the bucket also sees
  /// sky elsewhere. Conservative: stale tiles are recomputed only when they
  /// would decide.
  bool occluded(const Box2f& r, float z);
  /// True if every micropolygon of the (diced, unshaded) grid faces away
  /// from the camera: with Sides 1 the grid need not be shaded at all.
  bool allBackFacing(const Grid& g) const;
  /// Rasterizes every micropolygon of a shaded grid.
  void hide(const ShadedGrid& g, bool smooth, Stats& st);
  /// The same from a whole grid (tests, benchmarks): copies what it needs.
  void hide(const Grid& g, bool smooth, Stats& st);
  /// Resolves samples and filters them into fb's pixels of this bucket
  /// (and, where fb has deepCount, its deep pixels: resolveDeep).
  void resolve(FrameBuffer& fb, Stats& st);
  size_t bytes() const;

  // Inspection of the samples (tests, deep output).
  int sampleCount() { return makeSamples(), int(store_.opaqueZ.size()); }
  /// Fixed-point raster position of sample s (units of 1/kSub pixel).
  V2f samplePosition(int s) const { return V2f(float(pat_.sx[size_t(s)]), float(pat_.sy[size_t(s)])) / float(kSub); }
  int64_t sampleX(int s) const { return pat_.sx[size_t(s)]; }
  int64_t sampleY(int s) const { return pat_.sy[size_t(s)]; }
  /// Transparent fragments stored at sample s.
  int fragmentCount(int s) const { return store_.fragmentCount(s); }
  /// Nearest opaque depth at sample s (+inf if none).
  float sampleDepth(int s) const { return store_.opaqueZ[size_t(s)]; }
  /// Depth from which sample s is hidden: its opaque depth, or where its
  /// fragments' accumulated opacity reaches the threshold (+inf if neither).
  float occlusionDepth(int s) const { return store_.hiddenZ[size_t(s)]; }

 private:
  /// Deep pixels: each pixel's samples under its filter, their fragments
  /// (transparent ones and the opaque one) by depth with their weighted
  /// contributions, those within 0.5% of depth merged (Z to ZBack), then
  /// each given the alpha that makes front-to-back compositing add up to
  /// the flat pixel: the flattened deep image is the beauty.
  void resolveDeep(FrameBuffer& fb, Stats& st);
  /// A bucket where nothing was hidden: empty pixels.
  void clearBucket(FrameBuffer& fb) const;
  /// Each sample's fragments composited front to back into res_ (and its
  /// output variables into resolvedAov_).
  void compositeSamples(Stats& st);
  /// The pixel filter from res_: a separable one, with each sample's
  /// weights computed once (no output variables) ...
  void filterSeparable(FrameBuffer& fb);
  /// ... or any filter, with the output variables.
  void filterPixels(FrameBuffer& fb);
  /// The fragments of sample s that are seen, nearest first (the
  /// transparent ones, then the opaque one): f(z, colour, opacity, matte)
  /// returns true to stop. With solids, a solid's fragment is seen only
  /// where it changes whether the ray is inside its CSG tree (Patel and
  /// Hubbold's entries and exits); the others are cut away.
  template <class F>
  void visible(size_t s, F&& f);
  /// The sample of pixel (px, py) nearest its centre (a filter with no
  /// sample under it falls back to it).
  size_t nearestSample(int px, int py) const;
  /// Whether node n of the CSG forest holds the ray, given each primitive's
  /// entries minus exits so far (csgCount_).
  bool inside(int n) const;
  std::vector<int> csgCount_;  // per CSG node (primitives only), during visible()
  std::vector<int> csgTouched_;
  bool countCsg_ = false;                 // visible() counts open solids (the flat resolve)
  uint64_t csgSamples_ = 0, csgOpen_ = 0;
  /// A pixel's depth from its own samples (`own`: its first), by the depth filter.
  float pixelDepth(size_t own) const;

  const Options& opts_;
  const Camera& cam_;
  FilterTable filter_;
  int margin_x_, margin_y_;
  int bx0_ = 0, by0_ = 0, bx1_ = 0, by1_ = 0;  // bucket pixels
  SamplePattern pat_;                         // the samples (made at the first grid)
  SampleView view_;                           // them and their region, as the rasterizers see them
  SampleStore store_;
  StillRasterizer still_;
  MotionRasterizer motion_;
  bool samplesMade_ = false;  // samples made (at the first grid)
  /// Makes the bucket's samples and clears its store, once a bucket (at the
  /// first grid: a bucket that sees nothing costs nothing).
  void makeSamples();
  // The resolve's.
  std::vector<float> res_[4];      // composited samples, structure of arrays (r, g, b, a)
  std::vector<float> wxs_, wys_;   // separable filter weights: [d][sample] for each pixel offset d
  int aovComps_ = 0;               // floats per sample for output variables
  std::vector<char> aovComposite_; // per float: composited through transparency (colour-like)
  std::vector<float> resolvedAov_; // per sample, after compositing
};

}  // namespace spangle
