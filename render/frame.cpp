#include "render/frame.h"

#include "core/checkpoint.h"
#include "core/parallel.h"
#include "render/bucket_renderer.h"
#include "render/grid_builder.h"
#include "render/node_tree.h"
#include "render/tile_sink.h"
#include "shading/color.h"
#include "shading/host.h"
#include "shading/shading_system.h"

#include <tbb/enumerable_thread_specific.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>

namespace spangle {

using namespace frame;

namespace {

/// Every surface's bound (in parallel), and which buckets it reaches:
/// nothing is split yet. Returns, per bucket, the surfaces that reach it.
std::vector<std::vector<uint32_t>> boundSurfaces(const Scene& scene, const Dicer& dicer, const BucketLayout& buckets,
                                                 tbb::task_arena& arena, std::vector<Node>& prims, Stats& stats) {
  const size_t nsurf = scene.surfaces.size(), nprims = prims.size();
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
        p.rect = buckets.rectOf(p.raster);
        p.done.reset(p.rect.count());
        p.refs = p.rect.count();
      }
    }));
  });
  tsanJoined();
  for (const Stats& s : boundStats) stats.merge(s);
  std::vector<std::vector<uint32_t>> lists(size_t(std::max(buckets.count(), 0)));
  for (size_t i = 0; i < nprims; ++i) {
    const BucketRect& r = prims[i].rect;
    for (int by = r.by0; by <= r.by1; ++by)
      for (int bx = r.bx0; bx <= r.bx1; ++bx) lists[size_t(by * buckets.nbx + bx)].push_back(uint32_t(i));
  }
  return lists;
}

/// The split limits are a last resort: say how often they bit.
void warnLimits(const Stats& st, const Options& opts, Diagnostics& diag) {
  if (st.culled_eye_split_limit)
    diag.warn("eye split limit", fmt::format("{} pieces of surfaces crossing the eye plane were dropped at the "
                                             "eye-split limit ({}; Option \"limits\" \"eyesplits\")",
                                             st.culled_eye_split_limit, opts.limits.eyeSplits));
  if (st.culled_piece_limit)
    diag.warn("piece limit", fmt::format("{} pieces were dropped because a surface was split into more than {} "
                                         "pieces",
                                         st.culled_piece_limit, opts.limits.maxPieces));
  if (st.culled_split_limit)
    diag.warn("split limit", fmt::format("{} pieces were dropped at the split-depth limit ({})",
                                         st.culled_split_limit, opts.limits.maxSplitDepth));
}

/// What a finished frame lost or repaired, said once (a program using the
/// library sees it, not only the command line).
void warnFrame(const Stats& st, Diagnostics& diag) {
  if (st.nan_replaced)
    for (auto& [shader, n] : st.nan_by_shader) {
      const auto at = st.shader_loc.find(shader);
      diag.warn("nan " + shader,
                fmt::format("shader \"{}\"{} produced {} non-finite values (a division by zero, a square root of a "
                            "negative number?); replaced",
                            shader, at == st.shader_loc.end() ? std::string() : " (bound at " + at->second + ")",
                            n));
    }
  // Points beyond their displacementbound are only counted (stats); those
  // that left the bound their grid was bucketed by were clipped: said.
  for (auto& [shader, n] : st.escaped_by_shader)
    diag.warn("displacement bound " + shader,
              fmt::format("displacement shader \"{}\" moved {} points out of the bound their grid was bucketed "
                          "by, up to {:.2f} pixels ({}): raise Attribute \"displacementbound\"; those "
                          "micropolygons are clipped at bucket edges",
                          shader, n, st.max_escape_px,
                          st.max_displacement_ratio >= 1e29
                              ? std::string("the primitives have no displacementbound")
                              : fmt::format("largest displacement {:.2f}x the displacementbound",
                                            st.max_displacement_ratio)));
  if (st.csg_open_samples * 100 > st.csg_samples && st.csg_open_samples > 16)
    diag.warn("open solid",
              fmt::format("{} of {} samples through CSG solids end inside one: a solid is not closed or its "
                          "surfaces face inwards (RISpec: each primitive solid a closed, outward-facing surface)",
                          st.csg_open_samples, st.csg_samples));
  if (st.fragments_dropped)
    diag.warn("fragments dropped", fmt::format("{} transparent fragments dropped at the per-sample limit",
                                               st.fragments_dropped));
}

}  // namespace

FrameResult renderFrame(const Scene& scene, const RenderSettings& settings, Diagnostics& diag) {
  const auto t0 = Clock::now();
  const Options& opts = scene.options;
  const Camera cam(opts);
  FrameResult res;
  const bool streaming = bool(settings.onBucket);
  if (!streaming) allocate(res.image, 0, 0, opts.xres, opts.yres, opts.aovs);

  const BucketLayout buckets(cam, opts);
  const int mx = buckets.mx, my = buckets.my;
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
  const SpHost* abiHost = host->abi();

  int threads = settings.threads > 0 ? settings.threads : tbb::this_task_arena::max_concurrency();
  res.threads = threads;
  // A task_arena larger than the core count is capped unless lifted.
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, size_t(threads));
  tbb::task_arena arena(threads);

  // 1. Bounds, and the surfaces each bucket starts with.
  const size_t nsurf = scene.surfaces.size();
  std::vector<Node> prims(nsurf + scene.delayed.size());
  std::vector<std::vector<uint32_t>> lists = boundSurfaces(scene, dicer, buckets, arena, prims, res.stats);
  const int nbuckets = buckets.count();
  res.seconds_prepare = since(t0);
  res.buckets = nbuckets;

  // 2. Buckets in raster order, handed out one at a time to the workers, so
  //    the surfaces and grids alive are those of about one row of buckets.
  const auto t1 = Clock::now();
  Failure failure;
  NodeTree tree(dicer, buckets, diag, failure);
  const GridBuilder builder(scene, dicer, cam, region, abiHost, worldSpace);
  TileSink sink(settings.onBucket, buckets.nbx);
  BucketWork work{opts, cam, buckets, tree, builder, failure, prims, lists, streaming ? nullptr : &res.image};
  work.deep = streaming && opts.deepOutput();
  work.imager = scene.imager.get();
  work.host = abiHost;
  tbb::enumerable_thread_specific<std::unique_ptr<Worker>> workers;
  std::atomic<int> next{0}, done{0};
  std::mutex progressMu;
  arena.execute([&] {
    tbb::parallel_for(0, threads, tsanMarked([&](int) {
      auto& wp = workers.local();
      if (!wp) wp = std::make_unique<Worker>(opts, cam);
      Worker& w = *wp;
      for (int b = next++; b < nbuckets; b = next++) {
        if (host->failed()) return;  // a fatal shading problem: stop early
        if (diag.strict() && diag.strictFailed()) return;  // --strict: a warning was given
        if (interruptRequested() || (settings.cancel && settings.cancel->load(std::memory_order_relaxed))) return;
        if (sink.failed() || failure.failed()) return;
        std::unique_ptr<FrameBuffer> tile = streaming ? sink.tile() : nullptr;
        if (!renderBucket(b, w, work, tile.get())) return;
        if (streaming) sink.push(std::move(tile));
        ++done;
        if (settings.progress) {
          // The count as it is now, read under the lock: reports never go back.
          std::lock_guard<std::mutex> lock(progressMu);
          settings.progress(done.load(), nbuckets);
        }
      }
    }));
  });
  tsanJoined();
  if (streaming) sink.finish();  // what a worker queued as another was delivering
  failure.rethrow();
  if (host->failed()) throw RenderError(host->error());
  if (interruptRequested() || (settings.cancel && settings.cancel->load())) throw Interrupted();
  if (!sink.error().empty()) throw RenderError(sink.error());
  for (auto& w : workers)
    if (w) res.stats.merge(w->stats);
  if (scene.imager && !streaming)  // the whole frame at once (streaming ran it bucket by bucket)
    ShadingSystem::image(*scene.imager, res.image.rgba.data(), res.image.x0, res.image.y0, res.image.width,
                         res.image.height, abiHost, &cam, res.stats);
  res.stats.peak_grid_bytes = tree.peakBytes();
  res.stats.primitives = nsurf + tree.expanded();  // split or not
  warnLimits(res.stats, opts, diag);
  warnFrame(res.stats, diag);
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
