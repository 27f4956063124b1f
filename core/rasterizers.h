#pragma once
/// \file
/// The rasterizers: each finds the samples a grid covers and puts what they
/// see into the bucket's SampleStore. One a kind, each with its own tie
/// rule for a sample exactly on an edge that two triangles share:
///
/// - StillRasterizer (raster_still.cpp): micropolygons as pairs of triangles
///   on the fixed-point raster (1/256 pixel), exact integer edge tests,
///   vectorised over a pixel's samples; tie rule: top-left (an edge owns
///   the samples on it if it runs downwards, or leftwards when level:
///   hider_detail::owns). Watertight by construction (DESIGN: Watertight).
/// - MotionRasterizer (raster_motion.cpp): motion blur and depth of field,
///   each sample seeing the triangles where they are at its own time and
///   lens position. Per sample slot (a time stratum, or a lens cell), a
///   micropolygon's bound over the slot in double; each sample's own lens
///   offset narrows it; then both triangles in float, vectorised over the
///   slot's samples, every vertex placed relative to the sample (cross
///   products of small numbers: float is exact enough there, where raster
///   coordinates of a few thousand pixels would leave 1/4096 pixel; bounds
///   stay double, and a vertex beyond 2^20 pixels drops its micropolygon).
///   Tie rule: by vertex index (an edge owns a sample on it in the
///   triangle where it runs from its lower vertex index, for that
///   triangle's orientation at that time). The positions are not on a
///   fixed-point grid, so the rule is stated on what both triangles compute
///   bit for bit: the same vertex positions, the same edge function
///   (cross(p, q) = -cross(q, p) exactly). And particles: a disk a vertex,
///   still or blurred.

#include "core/grid.h"
#include "core/options.h"
#include "core/sample_pattern.h"
#include "core/sample_store.h"
#include "core/stats.h"

#include <cstdint>
#include <vector>

namespace spangle {

/// What a rasterizer sees of its bucket: the options, camera and samples,
/// and the sample region (pixels [rx0, rx0 + rw) x [ry0, ry0 + rh), ns =
/// nx x ny samples each).
struct SampleView {
  const Options& opts;
  const Camera& cam;
  const SamplePattern& pat;
  int nx = 1, ny = 1, ns = 1;
  int rx0 = 0, ry0 = 0, rw = 0, rh = 0;
};

class StillRasterizer {
 public:
  static constexpr int kSubBits = SamplePattern::kSubBits;
  static constexpr int kSub = SamplePattern::kSub;
  StillRasterizer(const SampleView& view, SampleStore& store) : v_(view), store_(store) {}
  /// Every micropolygon of a still grid (flat-shaded unless smooth).
  void hide(const ShadedGrid& g, bool smooth, Stats& st);
  size_t bytes() const {
    return fx_.capacity() * sizeof(FxVert) + bad_.capacity() + rz_.capacity() * sizeof(float);
  }

 private:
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
  /// One covered sample: its depth (and, in a solid, the depth's error
  /// bound), then the store.
  void shadeSample(const ShadedGrid& g, int s, int ia, int ib, int ic, float l0, float l1, const C3f* flatC,
                   const C3f* flatO, uint64_t& hit, Stats& st);

  const SampleView& v_;
  SampleStore& store_;
  SampleStore::Source src_;  // the grid's solid, the triangle's facing
  // Per-grid scratch: fixed-point raster vertices and depths.
  std::vector<FxVert> fx_;
  std::vector<char> bad_;  // vertex cannot be projected
  std::vector<float> rz_;
};

class MotionRasterizer {
 public:
  static constexpr int kSub = SamplePattern::kSub;
  MotionRasterizer(const SampleView& view, SampleStore& store) : v_(view), store_(store) {}
  /// A moving grid (motion blur), or a still one through a lens: each
  /// sample sees the micropolygons where they are at its own time and lens
  /// position.
  void hide(const ShadedGrid& g, bool smooth, Stats& st);
  /// Particles (ShadedGrid::radius): each vertex a disk, still or blurred.
  void hidePoints(const ShadedGrid& g, Stats& st);
  /// The bucket's samples are made: its samples slot by slot, and its lens
  /// table (each slot's lens box as a range of raster offsets).
  void beginBucket();
  size_t bytes() const {
    return (mv_.capacity() + bpos_.capacity()) * sizeof(MovingVert) + slots_.capacity() * sizeof(SlotSeg) +
           (ts_.capacity() + lensRange_.capacity() + clipTimes_.capacity()) * sizeof(double) + cross_.capacity() +
           (slotX_.capacity() + slotY_.capacity() + slotLx_.capacity() + slotLy_.capacity() + slotT_.capacity()) *
               sizeof(float);
  }

 private:
  struct MovingVert {
    double x, y, rz;  // raster position and 1/z (or z)
    bool bad;
  };
  /// The grid's per-slot tables (slots_, bpos_) from mv_: n vertices, nt times.
  void slotTables(const ShadedGrid& g, size_t n, size_t nt);
  /// A micropolygon (a, b, c, d) as triangles (a, b, c) and (a, c, d).
  void movingQuad(const ShadedGrid& g, const int (&q)[4], const C3f* flatC, const C3f* flatO, uint64_t& tested,
                  uint64_t& hit, Stats& st);
  static constexpr int kRow = 32;  ///< samples the kernel takes at once
  /// Raster margin of the per-sample lens bound over float rounding (the
  /// kernel's positions are floats relative to the bucket).
  static constexpr float kPad = 1.f / 64;
  /// A micropolygon's vertices at its motion segment's start (x0, y0
  /// bucket-relative raster, z0 = 1/z or z) and their change over it.
  struct QuadVerts {
    float x0[4], y0[4], z0[4], dx[4], dy[4], dz[4];
  };
  /// Micropolygon q's QuadVerts for motion segment seg (mv_: n vertices, nt times).
  void quadVerts(const int (&q)[4], size_t seg, size_t n, size_t nt, QuadVerts& qv) const;
  /// Up to kRow samples of one slot: positions (bucket-relative), lens
  /// offsets, fractions along the segment, pixels.
  struct SampleBatch {
    // (Four more: the kernel takes whole fours, packSeen writes them.)
    alignas(16) float X[kRow + 4], Y[kRow + 4], LX[kRow + 4], LY[kRow + 4], F[kRow + 4];
    int pix[kRow + 4];
    int len = 0;
  };
  /// Entry j of b gets slot sample k's position and lens offset (slotX_ ...).
  void takeSample(SampleBatch& b, int j, size_t k, bool lens) const;
  /// A micropolygon with a vertex nearer than the near plane at some time:
  /// each sample at its own time, where all four vertices are in front.
  void clippedQuad(const ShadedGrid& g, const int (&q)[4], const C3f* flatC, const C3f* flatO, uint64_t& tested,
                   uint64_t& hit, Stats& st);
  /// The batch's samples against micropolygon q; stores what they see.
  void kernel(const int (&q)[4], const QuadVerts& v, SampleBatch& b, bool lens, float ifd, const ShadedGrid& g,
              int slot, const C3f* flatC, const C3f* flatO, uint64_t& tested, uint64_t& hit, Stats& st);
  /// The motion segment and the fraction along it of shutter time t
  /// (times mt, nt of them).
  static void motionSegment(const std::vector<float>& mt, size_t nt, double t, size_t& seg, double& f);
  /// The times that bound a sample slot's stretch of the shutter: its ends
  /// and every motion time within it; one time (0) if nt < 2.
  const std::vector<double>& slotTimes(int slot, const std::vector<float>& mt, size_t nt);
  /// f(s) for slot's sample s in each pixel of the raster box [x0, x1] x
  /// [y0, y1] (clipped to the region).
  template <class F>
  void forSlotSamples(int slot, double x0, double x1, double y0, double y1, F&& f) const;

  const SampleView& v_;
  SampleStore& store_;
  SampleStore::Source src_;
  std::vector<MovingVert> mv_;  // per time, per vertex
  std::vector<double> ts_;      // slotTimes'
  std::vector<double> lensRange_;  // per slot: its lens box's raster offsets (x min, x max, y min, y max)
  /// A slot's motion segment (one = every sample of the slot is in it),
  /// its start time and 1 / its length.
  struct SlotSeg {
    size_t seg = 0;
    bool one = true;
    double t0 = 0, inv = 0;
  };
  std::vector<SlotSeg> slots_;   // per slot (slotTables)
  std::vector<uint8_t> cross_;   // per vertex: nearer than the near plane at some time, not all (hide)
  std::vector<double> clipTimes_;  // clippedQuad's copy of a slot's times
  std::vector<MovingVert> bpos_;  // per vertex, per slot boundary time (SamplePattern::slotEdge; with motion)
  // Per slot, per pixel: the slot's sample (beginBucket).
  std::vector<float> slotX_, slotY_, slotLx_, slotLy_, slotT_;
};

}  // namespace spangle
