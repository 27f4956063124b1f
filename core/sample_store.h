#pragma once
/// \file
/// A bucket's sample store (the A-buffer): per sample the nearest opaque
/// depth and colour, and transparent fragments in depth-sorted lists made
/// only when one arrives (DESIGN: model only what the scene needs); the depth
/// from which each sample is hidden, with occlusion tiles over it; and the
/// output variables of what was stored.
///
/// Whatever finds what a sample sees stores it here through put(): the
/// rasterizers (core/rasterizers.h) do, and so will rays (the seam: a ray
/// hider gives a sample, a depth and a shaded point, and the store and the
/// resolve are the same). The resolve (BucketHider::resolve) reads the
/// arrays below; only put() and store() write them.

#include "core/grid.h"
#include "core/options.h"
#include "core/stats.h"

#include <cstdint>
#include <vector>

namespace spangle {

class Camera;

class SampleStore {
 public:
  /// A transparent fragment (or a solid's: CSG decides later).
  struct Frag {
    float z;
    C3f c, o;
    int32_t next;
    bool matte;
    bool back = false;   ///< a back-facing micropolygon (CSG: where a ray leaves its solid)
    int32_t solid = -1;  ///< its CSG primitive solid, or -1
    float tie = 0.f;     ///< CSG: how far its depth may be off (raster snapping)
  };
  /// What a stored sample carries besides its colour: the facing of what
  /// covered it, its CSG solid (or -1), and that solid's depth error bound.
  struct Source {
    bool front = true;
    int solid = -1;
    float tie = 0.f;
  };
  static constexpr int kTile = 4;  ///< occlusion tiles, in pixels

  SampleStore(const Options& o, const Camera& cam);
  /// Empties the store for rw x rh pixels of ns samples each.
  void reset(int rw, int rh, int ns);
  /// Sample s covered by grid g at depth z (clipped to the camera's range):
  /// at barycentric (l0, l1) of vertices ia, ib, ic, or with a flat
  /// micropolygon's colour and opacity; its output variables too. Counts a
  /// hit.
  void put(const ShadedGrid& g, int s, float z, int ia, int ib, int ic, float l0, float l1, const C3f* flatC,
           const C3f* flatO, const Source& src, uint64_t& hit, Stats& st);
  /// Stores colour c and opacity o at depth z: opaque into the z-buffer,
  /// otherwise into the sample's list. True when the opaque depth was
  /// replaced.
  bool store(int s, float z, const C3f& c, const C3f& o, bool matte, const Source& src, Stats& st);
  /// True if every sample of pixels [x0, x1] x [y0, y1] (of the region) is
  /// hidden nearer than z.
  bool occluded(int x0, int y0, int x1, int y1, float z);
  /// Transparent fragments stored at sample s.
  int fragmentCount(int s) const;
  size_t bytes() const;
  int aovFloats() const { return aovComps_; }

  // The samples, for the resolve (read only there).
  std::vector<float> opaqueZ;   ///< nearest opaque depth
  std::vector<float> secondZ;   ///< second nearest opaque depth (depthfilter midpoint only)
  std::vector<float> hiddenZ;   ///< depth from which the sample is hidden
  std::vector<C3f> opaqueC;     ///< the opaque colour
  std::vector<float> opaqueA;   ///< 1, or 0 for an opaque matte
  std::vector<uint8_t> touched;  ///< per pixel: some fragment was stored
  std::vector<int32_t> head;   ///< transparent lists, empty until needed
  std::vector<Frag> frags;
  std::vector<float> aovSamples;  ///< the nearest opaque surface's output variables
  std::vector<float> fragAov;     ///< each transparent fragment's

 private:
  void markTile(int s) {
    const int pix = s / ns_, px = pix % rw_, py = pix / rw_;
    tileDirty_[size_t((py / kTile) * tw_ + px / kTile)] = 1;
  }
  float tileDepth(int t);

  const Options& opts_;
  const Camera& cam_;
  int aovComps_ = 0;  // floats a sample for output variables
  int rw_ = 0, rh_ = 0, ns_ = 1, tw_ = 0, th_ = 0;
  // Occlusion tiles: the farthest hiding depth over each tile's samples
  // (an upper bound while dirty: depths only decrease).
  std::vector<float> tileMax_;
  std::vector<char> tileDirty_;
  int32_t lastFrag_ = -1;  // the fragment store() just added
};

}  // namespace spangle
