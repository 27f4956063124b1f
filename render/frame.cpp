#include "render/frame.h"

#include "core/filter.h"
#include "dicing/dicer.h"
#include "shading/color.h"
#include "shading/host.h"
#include "shading/shader.h"
#include "shading/shading_system.h"

#include <tbb/concurrent_queue.h>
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

/// A grid: made when its surface is split, diced and shaded the first time
/// a bucket needs it, hidden into every bucket it touches, freed when the
/// last of them is done with it.
struct GridEntry {
  GridDesc desc;
  uint32_t seq = 0;  ///< its place among its surface's grids (for a deterministic order)
  BucketRect rect;
  std::once_flag shaded;
  std::unique_ptr<Grid> grid;  ///< shaded; null if culled whole (back-facing) or freed
  std::atomic<int> refs{0};    ///< buckets that have yet to be done with it
};

/// A surface of the scene: sorted into buckets by its bound, split the
/// first time a bucket cannot cull it, its grids released as buckets finish.
struct Prim {
  Box2f raster;
  float zmin = 0;
  BucketRect rect;
  std::once_flag once;
  std::vector<std::unique_ptr<GridEntry>> grids;
  std::mutex mu;                // guards done and split
  std::vector<uint8_t> done;    // per bucket of rect: finished with this surface
  bool split = false;
  std::atomic<int> refs{0};     // buckets of rect not yet finished with it
};

/// Shaded grids are recycled: their arrays keep their capacity.
class GridPool {
 public:
  std::unique_ptr<Grid> get() {
    std::unique_ptr<Grid> g;
    if (!free_.try_pop(g)) g = std::make_unique<Grid>();
    return g;
  }
  void put(std::unique_ptr<Grid> g) { free_.push(std::move(g)); }

 private:
  tbb::concurrent_queue<std::unique_ptr<Grid>> free_;
};

struct Worker {
  Worker(const Options& o, const Camera& c) : hider(o, c) {}
  BucketHider hider;
  ShadingSystem::Scratch scratch;
  Stats stats;
};

/// What a bucket works through, nearest first: surfaces to split (or cull)
/// and the grids they gave.
struct Item {
  float zmin;
  uint32_t prim;
  int32_t seq;  // -1: the surface itself; else its grid
  bool operator>(const Item& o) const {
    if (zmin != o.zmin) return zmin > o.zmin;
    if (prim != o.prim) return prim > o.prim;
    return seq > o.seq;
  }
};

}  // namespace

FrameResult renderFrame(const Scene& scene, const RenderSettings& settings, Diagnostics& diag) {
  const auto t0 = Clock::now();
  const Options& opts = scene.options;
  const Camera cam(opts);
  FrameResult res;
  FrameBuffer& fb = res.image;
  fb.width = opts.xres;
  fb.height = opts.yres;
  fb.rgba.assign(size_t(fb.width) * size_t(fb.height) * 4, 0.f);
  fb.z.assign(size_t(fb.width) * size_t(fb.height), std::numeric_limits<float>::infinity());
  fb.aov.resize(opts.aovs.size());
  for (size_t a = 0; a < opts.aovs.size(); ++a)
    fb.aov[a].assign(size_t(fb.width) * size_t(fb.height) * size_t(opts.aovs[a].comps), 0.f);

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
  const size_t nsurf = scene.surfaces.size();
  std::vector<Prim> prims(nsurf);
  tbb::enumerable_thread_specific<Stats> boundStats;
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nsurf, 64), [&](const tbb::blocked_range<size_t>& r) {
      Stats& st = boundStats.local();
      for (size_t i = r.begin(); i != r.end(); ++i) {
        Prim& p = prims[i];
        if (!dicer.surfaceBound(*scene.surfaces[i], p.raster, p.zmin, st)) continue;
        p.rect = rectOf(p.raster);
        p.done.assign(size_t(p.rect.count()), 0);
        p.refs = p.rect.count();
      }
    });
  });
  for (const Stats& s : boundStats) res.stats.merge(s);
  std::vector<std::vector<uint32_t>> lists(size_t(std::max(nbuckets, 0)));
  for (size_t i = 0; i < nsurf; ++i) {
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
  std::mutex progressMu;
  GridPool pool;

  auto releaseGrid = [&](GridEntry& g) {
    if (--g.refs == 0 && g.grid) {
      liveBytes -= int64_t(g.grid->bytes());
      pool.put(std::move(g.grid));
    }
  };
  // Bucket (bx, by) is done with surface p. If it culled p whole, it never
  // looks at p's grids: release them here (or, before p is split, leave the
  // bucket out of their counts).
  auto releasePrim = [&](Prim& p, int bx, int by, bool culledWhole) {
    {
      std::lock_guard<std::mutex> lock(p.mu);
      p.done[size_t(p.rect.index(bx, by))] = 1;
      if (culledWhole && p.split)
        for (auto& g : p.grids)
          if (g->rect.contains(bx, by)) releaseGrid(*g);
    }
    if (--p.refs == 0) std::vector<std::unique_ptr<GridEntry>>().swap(p.grids);
  };
  auto split = [&](Prim& p, size_t index, Stats& st) {
    std::call_once(p.once, [&] {
      const double c0 = threadCpu();
      std::vector<GridDesc> descs;
      dicer.prepare(*scene.surfaces[index], descs, st, &diag);
      std::vector<std::unique_ptr<GridEntry>> made;
      made.reserve(descs.size());
      for (size_t k = 0; k < descs.size(); ++k) {
        auto g = std::make_unique<GridEntry>();
        g->desc = descs[k];
        g->seq = uint32_t(k);
        BucketRect r = rectOf(descs[k].raster);
        // Within the surface's own buckets (its bound is conservative).
        r.bx0 = std::max(r.bx0, p.rect.bx0), r.by0 = std::max(r.by0, p.rect.by0);
        r.bx1 = std::min(r.bx1, p.rect.bx1), r.by1 = std::min(r.by1, p.rect.by1);
        g->rect = r;
        made.push_back(std::move(g));
      }
      std::lock_guard<std::mutex> lock(p.mu);
      for (auto& g : made) {
        int refs = 0;
        for (int by = g->rect.by0; by <= g->rect.by1; ++by)
          for (int bx = g->rect.bx0; bx <= g->rect.bx1; ++bx) refs += !p.done[size_t(p.rect.index(bx, by))];
        g->refs = refs;
      }
      p.grids = std::move(made);
      p.split = true;
      st.t_dice += threadCpu() - c0;
    });
  };
  auto shade = [&](GridEntry& g, Worker& w) {
    std::call_once(g.shaded, [&] {
      Stats& st = w.stats;
      const double c0 = threadCpu();
      std::unique_ptr<Grid> grid = pool.get();
      dicer.dice(g.desc, *grid);
      grid->orthographic = !cam.perspective();
      ++st.grids;
      st.micropolygons += uint64_t(g.desc.nu) * uint64_t(g.desc.nv);
      const double c1 = threadCpu();
      st.t_dice += c1 - c0;
      const Attributes& a = g.desc.surf->attributes();
      if (a.sides == 1 && !a.displacement && w.hider.allBackFacing(*grid)) {
        ++st.culled_backface_grids;
        pool.put(std::move(grid));
        return;
      }
      ShadingSystem::shade(*grid, a, scene.defaultSurface.get(), abiHost, w.scratch, st, &opts.aovs, &cam);
      st.t_shade += threadCpu() - c1;
      const int64_t live = (liveBytes += int64_t(grid->bytes()));
      for (int64_t peak = peakBytes.load(); live > peak && !peakBytes.compare_exchange_weak(peak, live);) {
      }
      g.grid = std::move(grid);
    });
  };

  arena.execute([&] {
    tbb::parallel_for(0, threads, [&](int) {
      auto& wp = workers.local();
      if (!wp) wp = std::make_unique<Worker>(opts, cam);
      Worker& w = *wp;
      std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
      std::vector<uint32_t> expanded;
      for (int b = next++; b < nbuckets; b = next++) {
        if (host->failed()) return;  // a fatal shading problem: stop early
        Stats& st = w.stats;
        const int bx = b % nbx, by = b / nbx;
        const int x0 = cam.cropX0 + bx * bs, y0 = cam.cropY0 + by * bs;
        const int x1 = std::min(x0 + bs, cam.cropX1), y1 = std::min(y0 + bs, cam.cropY1);
        w.hider.begin(x0, y0, x1, y1);
        const Box2f sr = w.hider.sampleRegion();
        for (uint32_t i : lists[size_t(b)]) queue.push(Item{prims[i].zmin, i, -1});
        std::vector<uint32_t>().swap(lists[size_t(b)]);
        while (!queue.empty()) {
          const Item it = queue.top();
          queue.pop();
          Prim& p = prims[it.prim];
          if (it.seq < 0) {
            // A surface: cull it whole, or split it and queue its grids.
            if (w.hider.occluded(p.raster, p.zmin)) {
              ++st.culled_occlusion_surfaces;
              releasePrim(p, bx, by, true);
              continue;
            }
            split(p, it.prim, st);
            for (auto& g : p.grids)
              if (g->rect.contains(bx, by)) queue.push(Item{g->desc.zmin, it.prim, int32_t(g->seq)});
            expanded.push_back(it.prim);  // released when its grids are done here
            continue;
          }
          GridEntry& g = *p.grids[size_t(it.seq)];
          const GridDesc& t = g.desc;
          if (t.raster.max.x < sr.min.x || t.raster.min.x > sr.max.x || t.raster.max.y < sr.min.y ||
              t.raster.min.y > sr.max.y) {
            releaseGrid(g);
            continue;
          }
          if (w.hider.occluded(t.raster, t.zmin)) {
            ++st.culled_occlusion;
            releaseGrid(g);
            continue;
          }
          shade(g, w);
          if (g.grid) {
            const double c2 = threadCpu();
            ++st.grid_uses;
            w.hider.hide(*g.grid, t.surf->attributes().smoothShading, st);
            st.t_hide += threadCpu() - c2;
          }
          releaseGrid(g);
        }
        for (uint32_t i : expanded) releasePrim(prims[i], bx, by, false);
        expanded.clear();
        const double c4 = threadCpu();
        w.hider.resolve(fb, st);
        st.t_filter += threadCpu() - c4;
        st.peak_bucket_bytes = std::max<uint64_t>(st.peak_bucket_bytes, w.hider.bytes());
        int d = ++done;
        if (settings.progress) {
          std::lock_guard<std::mutex> lock(progressMu);
          settings.progress(d, nbuckets);
        }
      }
    });
  });
  if (host->failed()) throw RenderError(host->error());
  for (auto& w : workers)
    if (w) res.stats.merge(w->stats);
  res.stats.peak_grid_bytes = uint64_t(peakBytes.load());
  res.stats.primitives = nsurf;  // split or not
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

}  // namespace spangle
