#pragma once
/// \file
/// Where a bucket's samples are, and when and through which lens point
/// each looks: positions stratified and jittered by a hash of (pixel,
/// sample, seed) and snapped, like micropolygon vertices, to the
/// fixed-point grid of 1/kSub pixel; with motion blur, times that take the
/// shutter's strata in an order shuffled per pixel; with depth of field,
/// lens positions that take the lens square's strata in their own order,
/// mapped onto the disk by the concentric map. A function of the pixel and
/// the seed only, so any bucket size gives the same samples. The hider's
/// sampler (as pbrt-v4 separates Sampler from Film).

#include "core/math.h"
#include "core/options.h"

#include <cstdint>
#include <vector>

namespace spangle {

/// Jitter in [0,1)^2 of sample (i, j) of pixel (px, py): a pure hash.
V2f sampleJitter(int px, int py, int i, int j, uint32_t seed);

class SamplePattern {
 public:
  static constexpr int kSubBits = 8;
  static constexpr int kSub = 1 << kSubBits;
  explicit SamplePattern(const Options& o);
  /// Makes the samples of pixels [rx0, rx0 + rw) x [ry0, ry0 + rh), ns a
  /// pixel, pixel after pixel in raster order.
  void make(int rx0, int ry0, int rw, int rh);
  size_t bytes() const;

  std::vector<int32_t> sx, sy;    ///< fixed-point positions (units of 1/kSub pixel)
  std::vector<float> offx, offy;  ///< each sample's offset in its pixel (0..kSub-1)
  std::vector<float> tm;          ///< each sample's time (a fraction of the shutter), with motion blur
  std::vector<float> lx, ly;      ///< each sample's lens position (camera-space units), with depth of field
  /// Blurred samples by slot: each pixel has one sample per time stratum
  /// (with motion blur) or per lens cell (depth of field alone); a
  /// micropolygon is bounded per slot, so only that slot's samples in the
  /// slot's small bound are tested. Per pixel, per slot: the sample's index
  /// in its pixel.
  std::vector<uint16_t> slotSample;
  std::vector<float> cellBox;  ///< per lens cell: lx min, lx max, ly min, ly max
  /// With motion blur: the shutter time (a fraction of it) where each time
  /// stratum (slot) begins, ns + 1 of them; k / ns unless the shutter has
  /// an opening (Options::shutterOpening), whose strata are of equal weight.
  std::vector<double> slotEdge;
  /// The shutter time (a fraction of it) at fraction u of the shutter's
  /// weight: u itself when the shutter is open the whole time.
  static double shutterTime(const Options& o, double u);

 private:
  const Options& opts_;
  int nx_, ny_, ns_;
};

}  // namespace spangle
