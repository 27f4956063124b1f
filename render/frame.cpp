#include "render/frame.h"

#include "core/checkpoint.h"

#include "core/filter.h"
#include "core/parallel.h"
#include "dicing/dicer.h"
#include "io/ri.h"
#include "shading/color.h"
#include "shading/host.h"
#include "shading/shader.h"
#include "shading/shading_system.h"

#include <exception>
#include <tbb/concurrent_queue.h>
#include <tbb/spin_mutex.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <ctime>
#include <memory>
#include <mutex>
#include <numeric>
#include <queue>

namespace spangle {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

/// CPU time of the calling thread, for per-stage times summed over threads.
double threadCpu() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

/// Buckets [bx0, bx1] x [by0, by1] that a raster rectangle's samples reach.
struct BucketRect {
  int bx0 = 0, by0 = 0, bx1 = -1, by1 = -1;
  bool empty() const { return bx1 < bx0 || by1 < by0; }
  bool contains(int bx, int by) const { return bx >= bx0 && bx <= bx1 && by >= by0 && by <= by1; }
  int count() const { return empty() ? 0 : (bx1 - bx0 + 1) * (by1 - by0 + 1); }
  int index(int bx, int by) const { return (by - by0) * (bx1 - bx0 + 1) + (bx - bx0); }
};

/// A grid: made when its piece of a surface is split, diced and shaded the
/// first time a bucket needs it, hidden into every bucket it touches, freed
/// when the last of them is done with it.
struct GridEntry {
  GridDesc desc;
  uint32_t seq = 0;  ///< its place among its node's grids
  BucketRect rect;
  std::once_flag shaded;
  std::unique_ptr<ShadedGrid> grid;  ///< shaded; null if culled whole (back-facing) or freed
  std::atomic<int> refs{0};          ///< buckets that have yet to be done with it
};

struct Node;

/// What splitting a node gave: its grids and deferred pieces, and a delayed
/// archive's contents (its nodes point into them).
struct Children {
  std::vector<std::unique_ptr<GridEntry>> grids;
  std::vector<std::unique_ptr<Node>> nodes;
  std::vector<std::unique_ptr<Surface>> owned;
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
  const DelayedArchive* proc = nullptr;   ///< the delayed archive (surf null)
  std::unique_ptr<Dicer::Deferred> piece;  ///< null: the whole surface
  double key[4] = {-1, -1, -1, -1};        ///< its parameter corners: an order that does not depend on timing
  Box2f raster;
  float zmin = 0;
  BucketRect rect;
  std::once_flag once;
  tbb::spin_mutex mu;  // guards done, split and kids (held for a few steps at a time)
  bool split = false;
  DoneSet done;                    // per bucket of rect: finished with this node
  std::unique_ptr<Children> kids;  // once split
};

/// Shaded grids are recycled: their arrays keep their capacity.
class GridPool {
 public:
  std::unique_ptr<ShadedGrid> get() {
    std::unique_ptr<ShadedGrid> g;
    if (!free_.try_pop(g)) g = std::make_unique<ShadedGrid>();
    return g;
  }
  void put(std::unique_ptr<ShadedGrid> g) { free_.push(std::move(g)); }

 private:
  tbb::concurrent_queue<std::unique_ptr<ShadedGrid>> free_;
};

struct Worker {
  Worker(const Options& o, const Camera& c) : hider(o, c) {}
  BucketHider hider;
  ShadingSystem::Scratch scratch;
  Stats stats;
  Grid grid;         // the grid being diced and shaded
  Grid shapeGrid;    // a deforming grid's lattice at a later time
  std::vector<V3f> later, undisplaced;  // its positions at the later times; the first's before displacement
  std::unique_ptr<FrameBuffer> tile;  // the bucket's pixels, when the frame streams
  // Stage times of the bucket in hand, by the monotonic clock (a read
  // costs ~20 ns; the thread's CPU clock is a system call): turned into
  // CPU seconds when the bucket ends (endBucket).
  double wDice = 0, wShade = 0, wHide = 0, wFilter = 0;
  Clock::time_point bucketWall;
  double bucketCpu = 0;
  void beginBucket() {
    wDice = wShade = wHide = wFilter = 0;
    bucketWall = Clock::now();
    bucketCpu = threadCpu();
  }
  /// Each stage gets its share of the bucket's CPU time by its share of the
  /// bucket's wall time (equal when the thread was not preempted or
  /// waiting).
  void endBucket() {
    const double wall = since(bucketWall), cpu = threadCpu() - bucketCpu;
    const double k = wall > 0 ? std::min(cpu / wall, 1.0) : 1.0;
    stats.t_dice += wDice * k, stats.t_shade += wShade * k, stats.t_hide += wHide * k, stats.t_filter += wFilter * k;
  }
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
  Node* node;        // the node, or the grid's node
  GridEntry* grid;   // the grid (kind 1)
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

Item itemOf(Node& n) {
  return Item{n.zmin, n.prim, n.sub, 0, {n.key[0], n.key[1], n.key[2], n.key[3]}, &n, nullptr};
}
Item itemOf(Node& owner, GridEntry& g) {
  const GridDesc& d = g.desc;
  return Item{d.zmin, owner.prim, owner.sub, 1, {d.c[0].u, d.c[0].v, d.c[3].u, d.c[3].v}, &owner, &g};
}

}  // namespace

FrameResult renderFrame(const Scene& scene, const RenderSettings& settings, Diagnostics& diag) {
  const auto t0 = Clock::now();
  const Options& opts = scene.options;
  const Camera cam(opts);
  FrameResult res;
  const bool streaming = bool(settings.onBucket);
  if (!streaming) allocate(res.image, 0, 0, opts.xres, opts.yres, opts.aovs);

  const int mx = filterMargin(opts.filter.xwidth), my = filterMargin(opts.filter.ywidth);
  const Box2f region(V2f(float(cam.cropX0 - mx), float(cam.cropY0 - my)),
                     V2f(float(cam.cropX1 + mx), float(cam.cropY1 + my)));
  const Dicer dicer(cam, opts, region);

  std::unique_ptr<ShadingHost> ownHost;
  ShadingHost* host = settings.host;
  if (!host) {
    ownHost = std::make_unique<ShadingHost>(ColorManager::fromFile(""), diag, ShadingHost::Settings{});
    host = ownHost.get();
  }
  host->addTextureDirs(opts.textureSearchPath);
  host->setCameraToWorld(opts.worldToCamera.inverse());
  host->setOptions(&opts);
  host->setShadowBias(opts.shadowBias);
  const SpaceXform worldSpace(opts.worldToCamera);
  const bool deep = streaming && opts.deepOutput();  // tiles carry deep pixels
  const SpHost* abiHost = host->abi();

  int threads = settings.threads > 0 ? settings.threads : tbb::this_task_arena::max_concurrency();
  // A task_arena larger than the core count is capped unless lifted.
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, size_t(threads));
  tbb::task_arena arena(threads);

  const int bs = std::max(opts.limits.bucketSize, 1);
  const int cw = cam.cropX1 - cam.cropX0, ch = cam.cropY1 - cam.cropY0;
  const int nbx = cw > 0 ? (cw + bs - 1) / bs : 0, nby = ch > 0 ? (ch + bs - 1) / bs : 0;
  const int nbuckets = nbx * nby;
  auto rectOf = [&](const Box2f& rb) {
    // Bucket b's samples span pixels [x0 - mx, x1 + mx).
    BucketRect r;
    r.bx0 = std::max(int(std::floor((rb.min.x - float(cam.cropX0) - float(mx)) / float(bs))), 0);
    r.bx1 = std::min(int(std::floor((rb.max.x - float(cam.cropX0) + float(mx)) / float(bs))), nbx - 1);
    r.by0 = std::max(int(std::floor((rb.min.y - float(cam.cropY0) - float(my)) / float(bs))), 0);
    r.by1 = std::min(int(std::floor((rb.max.y - float(cam.cropY0) + float(my)) / float(bs))), nby - 1);
    return r;
  };

  // 1. Every surface's bound (in parallel), and which buckets it reaches.
  //    Nothing is split yet.
  const size_t nsurf = scene.surfaces.size(), nprims = nsurf + scene.delayed.size();
  std::vector<Node> prims(nprims);
  tbb::enumerable_thread_specific<Stats> boundStats;
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nprims, 64), tsanMarked([&](const tbb::blocked_range<size_t>& r) {
      Stats& st = boundStats.local();
      for (size_t i = r.begin(); i != r.end(); ++i) {
        Node& p = prims[i];
        p.prim = uint32_t(i);
        if (i < nsurf) {
          p.surf = scene.surfaces[i].get();
          if (!dicer.surfaceBound(*p.surf, p.raster, p.zmin, st)) continue;
        } else {
          p.proc = &scene.delayed[i - nsurf];
          if (!dicer.boxBound(p.proc->bound, p.raster, p.zmin, st)) continue;
        }
        p.rect = rectOf(p.raster);
        p.done.reset(p.rect.count());
        p.refs = p.rect.count();
      }
    }));
  });
  tsanJoined();
  for (const Stats& s : boundStats) res.stats.merge(s);
  std::vector<std::vector<uint32_t>> lists(size_t(std::max(nbuckets, 0)));
  for (size_t i = 0; i < nprims; ++i) {
    const BucketRect& r = prims[i].rect;
    for (int by = r.by0; by <= r.by1; ++by)
      for (int bx = r.bx0; bx <= r.bx1; ++bx) lists[size_t(by * nbx + bx)].push_back(uint32_t(i));
  }
  res.seconds_prepare = since(t0);
  res.buckets = nbuckets;

  // 2. Buckets in raster order, handed out one at a time to the workers, so
  //    the surfaces and grids alive are those of about one row of buckets.
  //    Each bucket works front to back: a surface not hidden by what the
  //    bucket already holds is split (once, by whichever bucket first needs
  //    it); a grid not hidden is diced and shaded (once) and hidden into the
  //    bucket. What a bucket sees depends only on the bucket, so the pixels
  //    do not depend on which bucket split or shaded what.
  const auto t1 = Clock::now();
  tbb::enumerable_thread_specific<std::unique_ptr<Worker>> workers;
  std::atomic<int> next{0}, done{0};
  std::atomic<int64_t> liveBytes{0}, peakBytes{0};
  std::atomic<int64_t> expandedPrims{0};  // surfaces read from delayed archives
  std::mutex progressMu, outputMu;
  std::string outputError;  // the first failure of the output, which stops the frame
  std::atomic<bool> outputFailed{false};
  GridPool pool;
  // Finished tiles go to the output through a queue: a worker queues its
  // tile and delivers the queue if no other worker is delivering, else goes
  // on to its next bucket (the one delivering takes its tile too). The
  // output, which compresses and writes whole rows of the image, then does
  // not hold up the buckets. Bounded: past a row of buckets waiting (empty
  // buckets are quicker to render than rows are to compress), a worker
  // waits its turn.
  tbb::concurrent_queue<std::unique_ptr<FrameBuffer>> finishedTiles, spareTiles;
  std::atomic<int> queuedTiles{0};
  auto deliverTiles = [&](bool last) {
    for (;;) {
      std::unique_lock<std::mutex> lock(outputMu, std::defer_lock);
      if (last || queuedTiles.load() > nbx) lock.lock();
      else if (!lock.try_lock()) return;  // the holder delivers it (or the frame's end does)
      for (std::unique_ptr<FrameBuffer> t; finishedTiles.try_pop(t); spareTiles.push(std::move(t))) {
        --queuedTiles;
        if (!outputError.empty()) continue;
        try {
          settings.onBucket(*t);
        } catch (const std::exception& e) {
          outputError = e.what();
          outputFailed = true;
        }
      }
      lock.unlock();
      if (last || finishedTiles.empty()) return;  // else one came in as this one let go
    }
  };

  // A bucket is done with grid g of node p: the last one frees it (its
  // shaded grid back to the pool, its entry too, under p's lock: other
  // buckets may be looking through p's grids).
  auto releaseGrid = [&](Node& p, GridEntry& g) {
    if (--g.refs != 0) return;
    if (g.grid) {
      liveBytes -= int64_t(g.grid->bytes());
      pool.put(std::move(g.grid));
    }
    tbb::spin_mutex::scoped_lock lock(p.mu);
    p.kids->grids[g.seq].reset();
  };
  // Bucket (bx, by) is done with node p. If it culled p whole, it never
  // looks at p's children: release them here (or, before p is split, leave
  // the bucket out of their counts).
  std::function<void(Node&, int, int, bool)> releaseNode = [&](Node& p, int bx, int by, bool culledWhole) {
    std::vector<GridEntry*> grids;
    std::vector<Node*> nodes;
    {
      tbb::spin_mutex::scoped_lock lock(p.mu);
      p.done.set(p.rect.index(bx, by));
      if (culledWhole && p.kids) {
        for (auto& g : p.kids->grids)
          if (g && g->rect.contains(bx, by)) grids.push_back(g.get());
        for (auto& n : p.kids->nodes)
          if (n && n->rect.contains(bx, by)) nodes.push_back(n.get());
      }
    }
    for (GridEntry* g : grids) releaseGrid(p, *g);
    for (Node* n : nodes) releaseNode(*n, bx, by, true);
    if (--p.refs == 0) {
      std::unique_ptr<Children> kids;
      {
        tbb::spin_mutex::scoped_lock lock(p.mu);
        kids = std::move(p.kids);
        p.piece.reset();
      }
      kids.reset();  // outside the lock: a tree of nodes and grids
    }
  };
  // Work done once for every bucket (splitting a node, shading a grid) must
  // not leave std::call_once by an exception: over pthread_once the threads
  // waiting on the flag can hang (they do under ThreadSanitizer). A failure
  // is kept, the flag counts as done, and the frame stops and throws it
  // once its workers have returned.
  std::mutex failMu;
  std::exception_ptr failure;
  std::atomic<bool> failed{false};
  auto once = [&](std::once_flag& flag, auto&& fn) {
    std::call_once(flag, [&] {
      try {
        fn();
      } catch (...) {
        std::lock_guard<std::mutex> lock(failMu);
        if (!failure) failure = std::current_exception();
        failed = true;
      }
    });
  };
  // Splits node p, once: its grids, and its deferred pieces as nodes. What
  // cannot touch the bucket that asks (its sample region `keep`) is left for
  // the buckets it does touch.
  auto split = [&](Node& p, const Box2f& keep, Worker& w) {
    Stats& st = w.stats;
    once(p.once, [&] {
      const auto c0 = Clock::now();
      std::vector<GridDesc> descs;
      std::vector<Dicer::Deferred> deferred;
      std::vector<std::unique_ptr<Node>> nodes;
      auto kids = std::make_unique<Children>();
      auto within = [&](BucketRect r) {
        // Within the node's own buckets (its bound is conservative).
        r.bx0 = std::max(r.bx0, p.rect.bx0), r.by0 = std::max(r.by0, p.rect.by0);
        r.bx1 = std::min(r.bx1, p.rect.bx1), r.by1 = std::min(r.by1, p.rect.by1);
        return r;
      };
      if (p.proc) {
        // A delayed archive, read now: a node for each surface (and each
        // archive it names) that can be seen.
        RiBuilder::ArchiveContents c = RiBuilder::readDelayedArchive(*p.proc, diag);
        expandedPrims += int64_t(c.surfaces.size());
        kids->owned = std::move(c.surfaces);
        kids->ownedDelayed = std::move(c.delayed);
        const size_t ns = kids->owned.size();
        for (size_t k = 0; k < ns + kids->ownedDelayed.size(); ++k) {
          auto n = std::make_unique<Node>();
          n->prim = p.prim;
          n->sub = p.sub * 1000003u + uint64_t(k) + 1;  // the archive's own order
          bool seen;
          if (k < ns) {
            n->surf = kids->owned[k].get();
            seen = dicer.surfaceBound(*n->surf, n->raster, n->zmin, st);
          } else {
            n->proc = &kids->ownedDelayed[k - ns];
            seen = dicer.boxBound(n->proc->bound, n->raster, n->zmin, st);
          }
          if (!seen) continue;
          n->rect = within(rectOf(n->raster));
          if (n->rect.empty()) continue;
          n->done.reset(n->rect.count());
          nodes.push_back(std::move(n));
        }
      } else {
        dicer.prepare(*p.surf, p.piece.get(), keep, descs, deferred, st, &diag);
      }
      std::vector<std::unique_ptr<GridEntry>> grids;
      grids.reserve(descs.size());
      for (size_t k = 0; k < descs.size(); ++k) {
        auto g = std::make_unique<GridEntry>();
        g->desc = descs[k];
        g->seq = uint32_t(k);
        g->rect = within(rectOf(descs[k].raster));
        grids.push_back(std::move(g));
      }
      for (Dicer::Deferred& d : deferred) {
        auto n = std::make_unique<Node>();
        n->prim = p.prim;
        n->sub = p.sub;
        n->surf = p.surf;
        const ParamPoint* c = d.piece.c;
        n->key[0] = c[0].u, n->key[1] = c[0].v, n->key[2] = c[3].u, n->key[3] = c[3].v;
        n->raster = d.raster;
        n->zmin = d.zmin;
        n->rect = within(rectOf(d.raster));
        n->done.reset(n->rect.count());
        n->piece = std::make_unique<Dicer::Deferred>(std::move(d));
        nodes.push_back(std::move(n));
      }
      tbb::spin_mutex::scoped_lock lock(p.mu);
      auto pending = [&](const BucketRect& r) {
        int refs = 0;
        for (int by = r.by0; by <= r.by1; ++by)
          for (int bx = r.bx0; bx <= r.bx1; ++bx) refs += !p.done.test(p.rect.index(bx, by));
        return refs;
      };
      for (auto& g : grids) g->refs = pending(g->rect);
      for (auto& n : nodes) {
        // Buckets already done with p are done with this piece too.
        for (int by = n->rect.by0; by <= n->rect.by1; ++by)
          for (int bx = n->rect.bx0; bx <= n->rect.bx1; ++bx)
            if (p.done.test(p.rect.index(bx, by))) n->done.set(n->rect.index(bx, by));
        n->refs = pending(n->rect);
      }
      kids->grids = std::move(grids);
      kids->nodes = std::move(nodes);
      p.kids = std::move(kids);
      p.split = true;
      w.wDice += since(c0);
    });
  };
  auto shade = [&](GridEntry& g, Worker& w) {
    once(g.shaded, [&] {
      Stats& st = w.stats;
      const auto c0 = Clock::now();
      Grid& grid = w.grid;
      dicer.dice(g.desc, grid);
      grid.orthographic = !cam.perspective();
      ++st.grids;
      st.micropolygons += uint64_t(g.desc.nu) * uint64_t(g.desc.nv);
      if (grid.particles()) st.particles += grid.radius.size();
      const auto c1 = Clock::now();
      w.wDice += std::chrono::duration<double>(c1 - c0).count();
      const Attributes& a = g.desc.surf->attributes();
      const SurfaceMotion* motion = opts.motionBlur() ? g.desc.surf->motion() : nullptr;
      if (a.sides == 1 && a.solid < 0 && !a.displacement && !motion && !grid.particles() &&
          w.hider.allBackFacing(grid)) {
        ++st.culled_backface_grids;
        return;
      }
      // Deformation: the grid's lattice on the primitive's shape at each
      // later time (before shading; displacement then moves them as it
      // moves the first).
      std::vector<V3f>& later = w.later;
      later.clear();
      if (motion && !motion->shapes.empty()) {
        const size_t nv = grid.P.size();
        later.resize(nv * (motion->times.size() - 1));
        for (size_t k = 1; k < motion->times.size(); ++k) {
          GridDesc d = g.desc;
          d.surf = motion->shapes[k] ? motion->shapes[k].get() : g.desc.surf;
          dicer.dice(d, w.shapeGrid);
          std::copy(w.shapeGrid.P.begin(), w.shapeGrid.P.begin() + long(nv), later.begin() + long((k - 1) * nv));
        }
        if (a.displacement) w.undisplaced.assign(grid.P.begin(), grid.P.begin() + long(nv));
      }
      w.scratch.object = &g.desc.surf->objectSpace();
      w.scratch.world = &worldSpace;
      ShadingSystem::shade(grid, a, scene.defaultSurface.get(), abiHost, w.scratch, st, &opts.aovs, &cam);
      if (a.displacement && !grid.particles()) {
        // Displaced beyond the bound the grid was put in buckets by, where
        // it is seen: clipped at bucket edges (said after the frame).
        const Box2f& rb = g.desc.raster;
        const float tol = 1e-3f;
        uint64_t escaped = 0;
        for (size_t i = 0; i < grid.P.size(); ++i) {
          if (cam.perspective() && !(grid.P[i].z > 0.f)) continue;
          const float x = w.scratch.rx[i], y = w.scratch.ry[i];
          const bool seen = x >= region.min.x && x <= region.max.x && y >= region.min.y && y <= region.max.y;
          const float out = std::max({rb.min.x - x, x - rb.max.x, rb.min.y - y, y - rb.max.y});
          if (seen && out > tol) ++escaped, st.max_escape_px = std::max(st.max_escape_px, double(out));
        }
        if (escaped) st.displacement_escaped += escaped, st.escaped_by_shader[a.displacement->name()] += escaped;
      }
      w.wShade += since(c1);
      // Only what the hider needs waits for the other buckets.
      std::unique_ptr<ShadedGrid> shaded = pool.get();
      shaded->take(grid);
      if (const SurfaceMotion* m = motion) {
        // Shaded once, where it is at the first time. Later times: the
        // deformed shape (with the first time's displacement), or the
        // shaded positions themselves, then through the transform motion.
        const size_t nv = shaded->P.size();
        shaded->mt = m->times;
        shaded->Pm.resize(nv * (m->times.size() - 1));
        const bool deformed = !m->shapes.empty();
        for (size_t k = 1; k < m->times.size(); ++k)
          for (size_t v = 0; v < nv; ++v) {
            V3f p = shaded->P[v];
            if (deformed) {
              p = later[(k - 1) * nv + v];
              if (a.displacement) p += shaded->P[v] - w.undisplaced[v];
            }
            shaded->Pm[(k - 1) * nv + v] = V3f(V3d(p) * m->deltas[k]);
          }
      }
      const int64_t live = (liveBytes += int64_t(shaded->bytes()));
      for (int64_t peak = peakBytes.load(); live > peak && !peakBytes.compare_exchange_weak(peak, live);) {
      }
      g.grid = std::move(shaded);
    });
  };

  arena.execute([&] {
    tbb::parallel_for(0, threads, tsanMarked([&](int) {
      auto& wp = workers.local();
      if (!wp) wp = std::make_unique<Worker>(opts, cam);
      Worker& w = *wp;
      std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
      std::vector<Node*> expanded;
      for (int b = next++; b < nbuckets; b = next++) {
        if (host->failed()) return;  // a fatal shading problem: stop early
        if (interruptRequested() || (settings.cancel && settings.cancel->load(std::memory_order_relaxed))) return;
        if (outputFailed.load(std::memory_order_relaxed) || failed.load(std::memory_order_relaxed)) return;
        Stats& st = w.stats;
        const int bx = b % nbx, by = b / nbx;
        const int x0 = cam.cropX0 + bx * bs, y0 = cam.cropY0 + by * bs;
        const int x1 = std::min(x0 + bs, cam.cropX1), y1 = std::min(y0 + bs, cam.cropY1);
        w.beginBucket();
        w.hider.begin(x0, y0, x1, y1);
        const Box2f sr = w.hider.sampleRegion();
        for (uint32_t i : lists[size_t(b)]) queue.push(itemOf(prims[i]));
        std::vector<uint32_t>().swap(lists[size_t(b)]);
        while (!queue.empty()) {
          // An interrupt, or the memory limit (a runaway archive), stops the
          // frame here too: a bucket's queue can be as large as its input.
          try {
            checkpoint("rendering the frame");
          } catch (...) {
            std::lock_guard<std::mutex> lock(failMu);
            if (!failure) failure = std::current_exception();
            failed = true;
            return;
          }
          if (failed.load(std::memory_order_relaxed)) return;
          const Item it = queue.top();
          queue.pop();
          if (it.kind == 0) {
            // A surface or piece: cull it whole, or split it and queue what
            // it gave that touches this bucket.
            Node& p = *it.node;
            if (w.hider.occluded(p.raster, p.zmin)) {
              ++st.culled_occlusion_surfaces;
              releaseNode(p, bx, by, true);
              continue;
            }
            split(p, sr, w);
            {
              tbb::spin_mutex::scoped_lock lock(p.mu);
              if (p.kids) {
                for (auto& g : p.kids->grids)
                  if (g && g->rect.contains(bx, by)) queue.push(itemOf(p, *g));
                for (auto& n : p.kids->nodes)
                  if (n && n->rect.contains(bx, by)) queue.push(itemOf(*n));
              }
            }
            expanded.push_back(&p);  // released when its children are done here
            continue;
          }
          GridEntry& g = *it.grid;
          Node& p = *it.node;
          const GridDesc& t = g.desc;
          if (t.raster.max.x < sr.min.x || t.raster.min.x > sr.max.x || t.raster.max.y < sr.min.y ||
              t.raster.min.y > sr.max.y) {
            releaseGrid(p, g);
            continue;
          }
          if (w.hider.occluded(t.raster, t.zmin)) {
            ++st.culled_occlusion;
            releaseGrid(p, g);
            continue;
          }
          shade(g, w);
          if (g.grid) {
            const auto c2 = Clock::now();
            ++st.grid_uses;
            w.hider.hide(*g.grid, t.surf->attributes().smoothShading, st);
            w.wHide += since(c2);
          }
          releaseGrid(p, g);
        }
        // Deepest first: a piece's node before the node that holds it.
        for (auto e = expanded.rbegin(); e != expanded.rend(); ++e) releaseNode(**e, bx, by, false);
        expanded.clear();
        const auto c4 = Clock::now();
        if (streaming) {
          if (!w.tile && !spareTiles.try_pop(w.tile)) w.tile = std::make_unique<FrameBuffer>();
          allocate(*w.tile, x0, y0, x1, y1, opts.aovs, deep);
          w.hider.resolve(*w.tile, st);
          if (scene.imager)
            ShadingSystem::image(*scene.imager, w.tile->rgba.data(), x0, y0, x1 - x0, y1 - y0, abiHost, &cam, st);
        } else {
          w.hider.resolve(res.image, st);
        }
        w.wFilter += since(c4);
        w.endBucket();
        if (streaming) {
          finishedTiles.push(std::move(w.tile));
          ++queuedTiles;
          deliverTiles(false);
        }
        st.peak_bucket_bytes = std::max<uint64_t>(st.peak_bucket_bytes, w.hider.bytes());
        int d = ++done;
        if (settings.progress) {
          std::lock_guard<std::mutex> lock(progressMu);
          settings.progress(d, nbuckets);
        }
      }
    }));
  });
  tsanJoined();
  deliverTiles(true);  // what a worker queued as another was delivering
  if (failure) std::rethrow_exception(failure);
  if (host->failed()) throw RenderError(host->error());
  if (interruptRequested() || (settings.cancel && settings.cancel->load())) throw Interrupted();
  if (!outputError.empty()) throw RenderError(outputError);
  for (auto& w : workers)
    if (w) res.stats.merge(w->stats);
  if (scene.imager && !streaming)  // the whole frame at once (streaming ran it bucket by bucket)
    ShadingSystem::image(*scene.imager, res.image.rgba.data(), res.image.x0, res.image.y0, res.image.width,
                         res.image.height, abiHost, &cam, res.stats);
  res.stats.peak_grid_bytes = uint64_t(peakBytes.load());
  res.stats.primitives = nsurf + uint64_t(expandedPrims.load());  // split or not
  // The split limits are a last resort: say how often they bit.
  if (res.stats.culled_eye_split_limit)
    diag.warn("eye split limit", fmt::format("{} pieces of surfaces crossing the eye plane were dropped at the "
                                             "eye-split limit ({}; Option \"limits\" \"eyesplits\")",
                                             res.stats.culled_eye_split_limit, opts.limits.eyeSplits));
  if (res.stats.culled_piece_limit)
    diag.warn("piece limit", fmt::format("{} pieces were dropped because a surface was split into more than {} "
                                         "pieces",
                                         res.stats.culled_piece_limit, opts.limits.maxPieces));
  if (res.stats.culled_split_limit)
    diag.warn("split limit", fmt::format("{} pieces were dropped at the split-depth limit ({})",
                                         res.stats.culled_split_limit, opts.limits.maxSplitDepth));
  res.seconds_buckets = since(t1);
  res.seconds_total = since(t0);
  return res;
}

void allocate(FrameBuffer& fb, int x0, int y0, int x1, int y1, const std::vector<AovSpec>& aovs, bool deep) {
  fb.x0 = x0, fb.y0 = y0;
  fb.width = x1 - x0, fb.height = y1 - y0;
  const size_t n = size_t(fb.width) * size_t(fb.height);
  fb.rgba.assign(n * 4, 0.f);
  fb.z.assign(n, std::numeric_limits<float>::infinity());
  fb.aov.resize(aovs.size());
  for (size_t a = 0; a < aovs.size(); ++a) fb.aov[a].assign(n * size_t(aovs[a].comps), 0.f);
  fb.deepCount.assign(deep ? n : 0, 0);
  fb.deepSamples.clear();
}

}  // namespace spangle
