#pragma once
/// \file
/// One bucket of a frame, front to back: the surfaces whose bounds reach
/// it are culled by what it already holds, or split (once, by whichever
/// bucket first needs them); the grids they give are culled, or built
/// (diced and shaded once) and hidden into the bucket; then the bucket's
/// samples are filtered into its pixels. What a bucket sees depends only
/// on the bucket, so the pixels do not depend on which bucket split or
/// shaded what. Internal to the frame driver.

#include "core/hider.h"
#include "render/grid_builder.h"
#include "render/node_tree.h"

#include <chrono>
#include <memory>
#include <queue>
#include <vector>

namespace spangle {
class ShaderInstance;
}

namespace spangle::frame {

/// A thread's own: its hider, grid scratch and statistics, and the stage
/// times of the bucket in hand.
struct Worker {
  Worker(const Options& o, const Camera& c) : hider(o, c) {}
  BucketHider hider;
  GridBuilder::Scratch scratch;
  Stats stats;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
  std::vector<Node*> expanded;
  // Stage times by the monotonic clock (a read costs ~20 ns; the thread's
  // CPU clock is a system call), turned into CPU seconds when the bucket
  // ends.
  double wDice = 0, wShade = 0, wHide = 0, wFilter = 0;
  std::chrono::steady_clock::time_point bucketWall;
  double bucketCpu = 0;
  void beginBucket();
  /// Each stage gets its share of the bucket's CPU time by its share of
  /// the bucket's wall time (equal when the thread was not preempted or
  /// waiting).
  void endBucket();
};

/// What every bucket of a frame shares.
struct BucketWork {
  const Options& opts;
  const Camera& cam;
  const BucketLayout& buckets;
  NodeTree& tree;
  const GridBuilder& builder;
  Failure& failure;
  std::vector<Node>& prims;                     // the scene's surfaces and delayed archives
  std::vector<std::vector<uint32_t>>& lists;    // per bucket: the prims whose bounds reach it
  FrameBuffer* image;                           // the whole frame's pixels, or null when tiles stream
  bool deep = false;                            // tiles carry deep pixels
  const ShaderInstance* imager = nullptr;       // run on each tile when streaming
  const SpHost* host = nullptr;
};

/// Renders bucket b into the frame's image, or into `tile` (allocated for
/// the bucket) when the frame streams. Stops early (returns false) when the
/// frame is interrupted or has failed.
bool renderBucket(int b, Worker& w, BucketWork& work, FrameBuffer* tile);

}  // namespace spangle::frame
