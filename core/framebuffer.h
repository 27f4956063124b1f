#pragma once
/// \file
/// A rendered frame: its pixels (colour, alpha, depth, output variables) and
/// what it cost (counters, stage times). The frame driver fills it; the
/// output side writes it.

#include "core/stats.h"

#include <vector>

namespace spangle {

/// Pixels [x0, x0 + width) x [y0, y0 + height) of an image: the whole frame,
/// or one bucket's (a tile) when the frame streams out.
struct FrameBuffer {
  int x0 = 0, y0 = 0;
  int width = 0, height = 0;
  std::vector<float> rgba;  ///< premultiplied, scene-linear
  std::vector<float> z;     ///< nearest opaque camera depth, +inf where empty
  /// Output variables (Options::aovs), filtered like colour: comps floats
  /// per pixel each. Values come from the nearest opaque surface.
  std::vector<std::vector<float>> aov;
  /// Deep pixels (tiles of frames with a deep display; empty otherwise):
  /// per pixel its number of samples, and the samples pixel after pixel,
  /// kDeepFloats each (premultiplied R, G, B, alpha, Z, ZBack), nearest
  /// first; composited front to back they give rgba.
  static constexpr int kDeepFloats = 6;
  std::vector<int> deepCount;
  std::vector<float> deepSamples;
};

struct FrameResult {
  FrameBuffer image;
  Stats stats;
  double seconds_prepare = 0, seconds_buckets = 0, seconds_total = 0;
  int buckets = 0;
  int threads = 0;  ///< the worker threads the frame ran on
};

}  // namespace spangle
