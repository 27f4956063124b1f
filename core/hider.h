#pragma once
/// \file
/// The hider: rasterization of a grid's micropolygons at sample resolution
/// into a bucket's A-buffer, then resolve and pixel filtering. Its parts:
/// the samples (sample_pattern.h), the still rasterizer (hider_still.cpp),
/// the blurred one and particles (hider_blur.cpp), the sample store
/// (hider.cpp) and the resolve (hider_resolve.cpp).
///
/// Micropolygon vertices are snapped, like the samples, to a fixed-point
/// grid of 1/256 pixel. Each micropolygon is two triangles sharing the
/// (00, 11) diagonal; every sample of every pixel of a triangle's bounding
/// box gets an exact edge test (integer values, in float where they stay
/// exact, vectorised over a pixel's samples) with a top-left tie rule, so
/// micropolygons that share an edge cover every sample exactly once
/// (DESIGN: Watertight). Blurred triangles are tested per sample slot in
/// double, with a rule by vertex index.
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
#include "core/sample_pattern.h"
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
  int sampleCount() { return makeSamples(), int(z_.size()); }
  /// Fixed-point raster position of sample s (units of 1/kSub pixel).
  V2f samplePosition(int s) const { return V2f(float(pat_.sx[size_t(s)]), float(pat_.sy[size_t(s)])) / float(kSub); }
  int64_t sampleX(int s) const { return pat_.sx[size_t(s)]; }
  int64_t sampleY(int s) const { return pat_.sy[size_t(s)]; }
  /// Transparent fragments stored at sample s.
  int fragmentCount(int s) const;
  /// Nearest opaque depth at sample s (+inf if none).
  float sampleDepth(int s) const { return z_[size_t(s)]; }
  /// Depth from which sample s is hidden: its opaque depth, or where its
  /// fragments' accumulated opacity reaches the threshold (+inf if neither).
  float occlusionDepth(int s) const { return occ_[size_t(s)]; }

 private:
  struct Frag {
    float z;
    C3f c, o;
    int32_t next;
    bool matte;
    bool back = false;    // a back-facing micropolygon (CSG: where a ray leaves its solid)
    int32_t solid = -1;   // its CSG primitive solid, or -1
    float tie = 0.f;      // CSG: how far its depth may be off (raster snapping)
  };
  struct FxVert {
    int64_t p[2];  // fixed-point raster x, y
  };
  /// A triangle's setup for the float path.
  struct Tri {
    int ia, ib, ic;
    bool front;  // faces the camera
    int64_t area, minX, maxX, minY, maxY;
    float ex[3], ey[3], ec[3], bias[3], reach[3], invArea;
  };
  /// 0: nothing to draw (degenerate, facing away, outside); 1: the float
  /// path; 2: too large for it.
  int setup(const ShadedGrid& g, int ia, int ib, int ic, Tri& t, Stats& st) const;
  void edges(Tri& t, int64_t ox, int64_t oy) const;
  /// A micropolygon: its two triangles over one pass of their pixels.
  void quad(const ShadedGrid& g, int a, int b, int c, int d, const C3f* flatC, const C3f* flatO, Stats& st);
  /// A set-up triangle of that kind (setup's answer) by its own path.
  void draw(const ShadedGrid& g, Tri& t, int kind, const C3f* flatC, const C3f* flatO, Stats& st);
  /// The float path: nt (1 or 2) triangles, their edges relative to
  /// (minX, minY), over the pixels of that box.
  void rasterFloat(const ShadedGrid& g, const Tri* t, int nt, int64_t minX, int64_t maxX, int64_t minY, int64_t maxY,
                   const C3f* flatC, const C3f* flatO, Stats& st);
  /// The exact integer path for triangles too large for the float one.
  void triangleWide(const ShadedGrid& g, int a, int b, int c, const int64_t* A, const int64_t* B, const int64_t* C,
                    int64_t area, const C3f* flatC, const C3f* flatO, Stats& st);
  /// A moving grid (motion blur): each sample sees the micropolygons where
  /// they are at its own time.
  void hideMoving(const ShadedGrid& g, bool smooth, Stats& st);
  struct MovingVert {
    double x, y, rz;  // raster position and 1/z (or z)
    bool bad;
  };
  void movingTriangle(const ShadedGrid& g, int ia, int ib, int ic, const C3f* flatC, const C3f* flatO,
                      uint64_t& tested, uint64_t& hit, Stats& st);
  /// Particles (ShadedGrid::radius): each vertex a disk, still or blurred.
  void hidePoints(const ShadedGrid& g, Stats& st);
  /// The motion segment and the fraction along it of shutter time t
  /// (times mt, nt of them).
  static void motionSegment(const std::vector<float>& mt, size_t nt, double t, size_t& seg, double& f);
  /// The times that bound a sample slot's stretch of the shutter (and the
  /// motion times within it); one time (0) if nt < 2. Returns how many.
  int slotTimes(int slot, const std::vector<float>& mt, size_t nt, double ts[8]) const;
  /// Depth of field: the raster offsets of a point with 1/focaldistance -
  /// 1/z = c over the slot's lens cell (the whole lens under motion blur).
  void lensOffsets(int slot, double c, double& cx0, double& cx1, double& cy0, double& cy1) const;
  std::vector<MovingVert> mv_;  // per time, per vertex
  /// A covered sample at depth z: colour, store, output variables.
  void storeSample(const ShadedGrid& g, int s, float z, int ia, int ib, int ic, float l0, float l1,
                   const C3f* flatC, const C3f* flatO, uint64_t& hit, Stats& st);
  /// One covered sample: depth test, colour, store, output variables.
  void shadeSample(const ShadedGrid& g, int s, int ia, int ib, int ic, float l0, float l1, const C3f* flatC,
                   const C3f* flatO, uint64_t& hit, Stats& st);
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
  /// Whether node n of the CSG forest holds the ray, given each primitive's
  /// entries minus exits so far (csgCount_).
  /// The sample of pixel (px, py) nearest its centre (a filter with no
  /// sample under it falls back to it).
  size_t nearestSample(int px, int py) const;
  bool inside(int n) const;
  std::vector<int> csgCount_;  // per CSG node (primitives only), during visible()
  std::vector<int> csgTouched_;
  bool countCsg_ = false;                 // visible() counts open solids (the flat resolve)
  uint64_t csgSamples_ = 0, csgOpen_ = 0;
  bool front_ = true;  // the facing of the triangle being rasterized
  int solid_ = -1;     // the CSG solid of the grid being hidden
  float tie_ = 0.f;    // CSG: the depth error bound of the sample being stored
  /// A pixel's depth from its own samples (`own`: its first), by the depth filter.
  float pixelDepth(size_t own) const;
  /// Returns true when the sample's opaque depth was replaced.
  bool store(int s, float z, const C3f& c, const C3f& o, bool matte, Stats& st);

  const Options& opts_;
  const Camera& cam_;
  FilterTable filter_;
  int nx_, ny_, ns_, margin_x_, margin_y_;
  int bx0_ = 0, by0_ = 0, bx1_ = 0, by1_ = 0;  // bucket pixels
  int rx0_ = 0, ry0_ = 0, rw_ = 0, rh_ = 0;    // sample region pixels
  SamplePattern pat_;                         // the samples (made at the first grid)
  std::vector<uint8_t> touched_;              // per pixel of the region: some fragment was stored
  bool samplesMade_ = false;                  // samples made (at the first grid)
  /// Makes the bucket's samples and clears its store, once a bucket (at the
  /// first grid: a bucket that sees nothing costs nothing).
  void makeSamples();
  std::vector<float> z_;
  std::vector<float> z2_;  // second nearest opaque depth (depthfilter midpoint only)
  std::vector<float> occ_;
  std::vector<C3f> col_;
  std::vector<float> alpha_;  // 1, or 0 for an opaque matte
  std::vector<int32_t> head_;  // transparent lists, empty until needed
  std::vector<Frag> frags_;
  // Occlusion tiles: the farthest hiding depth over each tile's samples
  // (an upper bound while dirty: depths only decrease).
  static constexpr int kTile = 4;  // pixels
  int tw_ = 0, th_ = 0;
  std::vector<float> tileMax_;
  std::vector<char> tileDirty_;
  void markTile(int s) {
    const int pix = s / ns_, px = pix % rw_, py = pix / rw_;
    tileDirty_[size_t((py / kTile) * tw_ + px / kTile)] = 1;
  }
  float tileDepth(int t);
  // Per-grid scratch: fixed-point raster vertices and depths.
  std::vector<FxVert> fx_;
  std::vector<char> bad_;  // vertex cannot be projected
  std::vector<float> rz_;
  std::vector<float> res_[4];   // composited samples, structure of arrays (r, g, b, a)
  std::vector<float> wxs_, wys_;  // separable filter weights: [d][sample] for each pixel offset d
  int aovComps_ = 0;               // floats per sample for output variables
  std::vector<char> aovComposite_; // per float: composited through transparency (colour-like)
  std::vector<float> aovSamples_;  // nearest opaque surface's values
  std::vector<float> fragAov_;     // each transparent fragment's values
  std::vector<float> resolvedAov_; // per sample, after compositing
  int32_t lastFrag_ = -1;          // the fragment store() just added
};

}  // namespace spangle
