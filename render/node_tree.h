#pragma once
/// \file
/// The frame's shared work and its lifetimes: the buckets' layout, the node
/// tree (a scene's surfaces and the pieces they are split into, each split
/// once by whichever bucket first needs it) and the grid cache (each grid
/// shaded once and freed when the last bucket it touches is done with it).
/// Internal to the frame driver (render/frame.cpp).

#include "core/grid.h"
#include "core/once.h"
#include "core/options.h"
#include "dicing/dicer.h"
#include "io/scene.h"

#include <tbb/concurrent_queue.h>
#include <tbb/spin_mutex.h>

#include <atomic>
#include <chrono>
#include <exception>
#include <memory>
#include <mutex>
#include <vector>

namespace spangle {
class Diagnostics;
}

namespace spangle::frame {

/// The frame's stage times: by the monotonic clock, in seconds.
using Clock = std::chrono::steady_clock;
inline double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

/// Buckets [bx0, bx1] x [by0, by1] that a raster rectangle's samples reach.
struct BucketRect {
  int bx0 = 0, by0 = 0, bx1 = -1, by1 = -1;
  bool empty() const { return bx1 < bx0 || by1 < by0; }
  bool contains(int bx, int by) const { return bx >= bx0 && bx <= bx1 && by >= by0 && by <= by1; }
  int count() const { return empty() ? 0 : (bx1 - bx0 + 1) * (by1 - by0 + 1); }
  int index(int bx, int by) const { return (by - by0) * (bx1 - bx0 + 1) + (bx - bx0); }
};

/// The frame's buckets: `size` pixels square over the crop window, in
/// raster order; a bucket's samples reach (mx, my) pixels beyond it (the
/// pixel filter's margin).
struct BucketLayout {
  BucketLayout(const Camera& cam, const Options& opts);
  int size, nbx, nby, mx, my;
  int x0, y0, x1, y1;  ///< the crop window, pixels [x0, x1) x [y0, y1)
  int count() const { return nbx * nby; }
  /// The buckets whose samples a raster rectangle reaches.
  BucketRect rectOf(const Box2f& rb) const;
  /// Bucket b's place and its pixels [px0, px1) x [py0, py1).
  void pixels(int b, int& bx, int& by, int& px0, int& py0, int& px1, int& py1) const;
};

/// A grid: made when its piece of a surface is split, diced and shaded the
/// first time a bucket needs it, hidden into every bucket it touches, freed
/// when the last of them is done with it.
struct GridEntry {
  /// How to dice it: kept until it is shaded (a grid waiting for its other
  /// buckets keeps only what follows).
  std::unique_ptr<GridDesc> desc;
  Box2f raster;                  ///< its raster bound (desc's)
  float zmin = 0;                ///< its nearest depth (desc's)
  double key[4] = {0, 0, 0, 0};  ///< its corners' parameters: its place in a bucket's order
  bool smoothShading = false;    ///< its surface's ShadingInterpolation
  uint32_t seq = 0;  ///< its place among its node's grids
  BucketRect rect;
  OnceFlag shaded;
  std::unique_ptr<ShadedGrid> grid;  ///< shaded; null if culled whole (back-facing) or freed
  std::atomic<int> refs{0};          ///< buckets that have yet to be done with it
};

struct Node;

/// What splitting a node gave: its grids and deferred pieces (each freed
/// when the last bucket it reaches is done with it: the entry is null
/// after), and the delayed archives an archive or instance names (its
/// nodes point into them).
struct Children {
  std::vector<std::unique_ptr<GridEntry>> grids;
  std::vector<std::unique_ptr<Node>> nodes;
  std::vector<DelayedArchive> ownedDelayed;
};

/// Which buckets of a node's rectangle are done with it: bits, held inline
/// up to 64 buckets (nearly every surface), else on the heap.
class DoneSet {
 public:
  void reset(int n) {
    small_ = 0;
    big_.reset(n > 64 ? new uint64_t[size_t(n + 63) / 64]() : nullptr);
  }
  bool test(int i) const { return ((big_ ? big_[i >> 6] : small_) >> (i & 63)) & 1u; }
  void set(int i) { (big_ ? big_[i >> 6] : small_) |= uint64_t(1) << (i & 63); }

 private:
  uint64_t small_ = 0;
  std::unique_ptr<uint64_t[]> big_;
};

/// A surface of the scene, or a piece of one whose splitting was deferred:
/// sorted into the buckets its bound reaches, split the first time a bucket
/// cannot cull it (into grids and further deferred pieces, for buckets
/// further on), released as buckets finish with it. One a primitive (a
/// 69k-triangle mesh is 69k of them): kept small, what splitting gives
/// allocated when it happens.
struct Node {
  uint32_t prim = 0;         ///< the scene's surface or delayed archive it comes from (for the order)
  std::atomic<int> refs{0};  ///< buckets of rect not yet finished with it
  uint64_t sub = 0;          ///< its place within what that archive gave (0: the scene's own)
  const Surface* surf = nullptr;          ///< the surface, or null for a delayed archive
  std::unique_ptr<const Surface> own;     ///< the surface, where an archive or instance made it
  /// Its grids not yet shaded: when the last is, and it gave no deferred
  /// pieces, the surface it owns is freed (its grids need it no more).
  std::atomic<int> unshaded{0};
  Node* parent = nullptr;                  ///< the node whose kids->nodes[slot] this is (null: the scene's)
  uint32_t slot = 0;
  const DelayedArchive* proc = nullptr;   ///< the delayed archive (surf null)
  std::unique_ptr<Dicer::Deferred> piece;  ///< null: the whole surface
  double key[4] = {-1, -1, -1, -1};        ///< its parameter corners: an order that does not depend on timing
  Box2f raster;
  float zmin = 0;
  BucketRect rect;
  OnceFlag once;
  tbb::spin_mutex mu;  // guards done, split and kids (held for a few steps at a time)
  bool split = false;
  DoneSet done;                    // per bucket of rect: finished with this node
  std::unique_ptr<Children> kids;  // once split
};

/// Work done once for every bucket (splitting a node, shading a grid) must
/// not leave the once by an exception (the threads waiting on the flag
/// would wait for ever). A failure is kept, the flag counts as done, and
/// the frame stops and throws it once its workers have returned.
class Failure {
 public:
  template <class F>
  void once(OnceFlag& flag, F&& fn) {
    flag.call([&] {
      try {
        fn();
      } catch (...) {
        keep(std::current_exception());
      }
    });
  }
  void keep(std::exception_ptr e);
  bool failed() const { return failed_.load(std::memory_order_relaxed); }
  /// Throws the first failure kept, if any.
  void rethrow();

 private:
  std::mutex mu_;
  std::exception_ptr first_;
  std::atomic<bool> failed_{false};
};

/// The node tree and the grid cache of one frame.
class NodeTree {
 public:
  NodeTree(const Dicer& dicer, const BucketLayout& buckets, Diagnostics& diag, Failure& failure)
      : dicer_(dicer), buckets_(buckets), diag_(diag), failure_(failure) {}
  /// Splits node p, once: its grids, and its deferred pieces as nodes. What
  /// cannot touch the bucket that asks (its sample region `keep`) is left
  /// for the buckets it does touch. A delayed archive is read here.
  void split(Node& p, const Box2f& keep, Stats& st, double& seconds);
  /// One of p's grids is shaded (see Node::unshaded).
  static void shaded(Node& p);
  /// A bucket is done with grid g of node p: the last one frees it.
  void releaseGrid(Node& p, GridEntry& g);
  /// Bucket (bx, by) is done with node p. If it culled p whole, it never
  /// looks at p's children: they are released here (or, before p is split,
  /// the bucket is left out of their counts).
  void releaseNode(Node& p, int bx, int by, bool culledWhole);

  /// Shaded grids, recycled (their arrays keep their capacity).
  std::unique_ptr<ShadedGrid> newGrid();
  /// A grid from newGrid() not used after all.
  void recycle(std::unique_ptr<ShadedGrid> g) { free_.push(std::move(g)); }
  /// A shaded grid is kept (counted in the live bytes).
  void keep(const ShadedGrid& g);
  uint64_t peakBytes() const { return uint64_t(peak_.load()); }
  /// Surfaces read from delayed archives.
  uint64_t expanded() const { return uint64_t(expanded_.load()); }

 private:
  BucketRect within(const Node& p, BucketRect r) const;
  const Dicer& dicer_;
  const BucketLayout& buckets_;
  Diagnostics& diag_;
  Failure& failure_;
  tbb::concurrent_queue<std::unique_ptr<ShadedGrid>> free_;
  std::atomic<int64_t> live_{0}, peak_{0}, expanded_{0};
};

/// What a bucket works through, nearest first: nodes to split (or cull)
/// and the grids they gave. Ties are broken by the surface and the
/// parameter corners, so the order does not depend on which bucket split
/// what.
struct Item {
  float zmin;
  uint32_t prim;
  uint64_t sub;
  int kind;  // 0: a node, 1: a grid
  double key[4];
  Node* node;       // the node, or the grid's node
  GridEntry* grid;  // the grid (kind 1)
  bool operator>(const Item& o) const {
    if (zmin != o.zmin) return zmin > o.zmin;
    if (prim != o.prim) return prim > o.prim;
    if (sub != o.sub) return sub > o.sub;
    if (kind != o.kind) return kind > o.kind;
    for (int k = 0; k < 4; ++k)
      if (key[k] != o.key[k]) return key[k] > o.key[k];
    return false;
  }
};
Item itemOf(Node& n);
Item itemOf(Node& owner, GridEntry& g);

}  // namespace spangle::frame
