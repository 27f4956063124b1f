#include "render/frame.h"

#include "core/filter.h"
#include "dicing/dicer.h"
#include "shading/color.h"
#include "shading/host.h"
#include "shading/shader.h"
#include "shading/shading_system.h"

#include <tbb/enumerable_thread_specific.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <fmt/format.h>

#include <atomic>
#include <chrono>
#include <ctime>
#include <memory>
#include <mutex>
#include <numeric>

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

struct Worker {
  Worker(const Options& o, const Camera& c) : hider(o, c) {}
  BucketHider hider;
  Grid grid;
  ShadingSystem::Scratch scratch;
  std::vector<uint32_t> order;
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

  // 1. Bound, cull, split and cut into grids every surface (in parallel, merged in
  //    surface order so the grid order is deterministic).
  const size_t nsurf = scene.surfaces.size();
  std::vector<std::vector<GridDesc>> perSurface(nsurf);
  std::vector<Stats> perSurfaceStats(nsurf);
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<size_t>(0, nsurf, 16), [&](const tbb::blocked_range<size_t>& r) {
      for (size_t i = r.begin(); i != r.end(); ++i)
        dicer.prepare(*scene.surfaces[i], perSurface[i], perSurfaceStats[i], &diag);
    });
  });
  std::vector<GridDesc> grids;
  for (size_t i = 0; i < nsurf; ++i) {
    res.stats.merge(perSurfaceStats[i]);
    grids.insert(grids.end(), perSurface[i].begin(), perSurface[i].end());
    std::vector<GridDesc>().swap(perSurface[i]);
  }

  // 2. Bucket lists: each grid goes to every bucket whose samples it may touch.
  const int bs = std::max(opts.limits.bucketSize, 1);
  const int cw = cam.cropX1 - cam.cropX0, ch = cam.cropY1 - cam.cropY0;
  const int nbx = cw > 0 ? (cw + bs - 1) / bs : 0, nby = ch > 0 ? (ch + bs - 1) / bs : 0;
  const int nbuckets = nbx * nby;
  std::vector<std::vector<uint32_t>> lists(size_t(std::max(nbuckets, 0)));
  for (size_t t = 0; t < grids.size(); ++t) {
    const Box2f& rb = grids[t].raster;
    // Bucket b's samples span pixels [x0 - mx, x1 + mx).
    int bx0 = int(std::floor((rb.min.x - float(cam.cropX0) - float(mx)) / float(bs)));
    int bx1 = int(std::floor((rb.max.x - float(cam.cropX0) + float(mx)) / float(bs)));
    int by0 = int(std::floor((rb.min.y - float(cam.cropY0) - float(my)) / float(bs)));
    int by1 = int(std::floor((rb.max.y - float(cam.cropY0) + float(my)) / float(bs)));
    bx0 = std::max(bx0, 0), by0 = std::max(by0, 0);
    bx1 = std::min(bx1, nbx - 1), by1 = std::min(by1, nby - 1);
    for (int by = by0; by <= by1; ++by)
      for (int bx = bx0; bx <= bx1; ++bx) lists[size_t(by * nbx + bx)].push_back(uint32_t(t));
  }
  res.seconds_prepare = since(t0);
  res.buckets = nbuckets;

  // 3. Buckets in parallel. Each bucket dices, shades and hides its grids
  //    front to back, culling those behind its opaque samples.
  const auto t1 = Clock::now();
  tbb::enumerable_thread_specific<std::unique_ptr<Worker>> workers;
  std::vector<Stats> bucketStats(size_t(std::max(nbuckets, 0)));
  std::atomic<int> done{0};
  std::mutex progressMu;
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<int>(0, nbuckets, 1), [&](const tbb::blocked_range<int>& r) {
      auto& wp = workers.local();
      if (!wp) wp = std::make_unique<Worker>(opts, cam);
      Worker& w = *wp;
      for (int b = r.begin(); b != r.end(); ++b) {
        if (host->failed()) return;  // a fatal shading problem: stop early
        Stats& st = bucketStats[size_t(b)];
        const int bx = b % nbx, by = b / nbx;
        const int x0 = cam.cropX0 + bx * bs, y0 = cam.cropY0 + by * bs;
        const int x1 = std::min(x0 + bs, cam.cropX1), y1 = std::min(y0 + bs, cam.cropY1);
        w.hider.begin(x0, y0, x1, y1);
        const Box2f sr = w.hider.sampleRegion();
        auto& list = lists[size_t(b)];
        w.order = list;
        std::stable_sort(w.order.begin(), w.order.end(),
                         [&](uint32_t a, uint32_t c) { return grids[a].zmin < grids[c].zmin; });
        size_t peakGrid = 0;
        for (uint32_t ti : w.order) {
          const GridDesc& t = grids[ti];
          if (t.raster.max.x < sr.min.x || t.raster.min.x > sr.max.x || t.raster.max.y < sr.min.y ||
              t.raster.min.y > sr.max.y)
            continue;
          if (!getenv("NOOCC") && t.zmin > w.hider.maxOpaqueDepth()) {
            ++st.culled_occlusion;
            continue;
          }
          double c0 = threadCpu();
          dicer.dice(t, w.grid);
          w.grid.orthographic = !cam.perspective();
          ++st.grids;
          st.micropolygons += uint64_t(t.nu) * uint64_t(t.nv);
          double c1 = threadCpu();
          const Attributes& a = t.surf->attributes();
          if (a.sides == 1 && !a.displacement && w.hider.allBackFacing(w.grid)) {
            ++st.culled_backface_grids;
            st.t_dice += c1 - c0;
            continue;
          }
          ShadingSystem::shade(w.grid, a, scene.defaultSurface.get(), abiHost, w.scratch, st, &opts.aovs, &cam);
          double c2 = threadCpu();
          w.hider.hide(w.grid, a.smoothShading, st);
          double c3 = threadCpu();
          st.t_dice += c1 - c0;
          st.t_shade += c2 - c1;
          st.t_hide += c3 - c2;
          peakGrid = std::max(peakGrid, w.grid.bytes());
        }
        double c4 = threadCpu();
        w.hider.resolve(fb, st);
        st.t_filter += threadCpu() - c4;
        st.peak_bucket_bytes = std::max<uint64_t>(st.peak_bucket_bytes, w.hider.bytes() + peakGrid);
        int d = ++done;
        if (settings.progress) {
          std::lock_guard<std::mutex> lock(progressMu);
          settings.progress(d, nbuckets);
        }
      }
    });
  });
  if (host->failed()) throw RenderError(host->error());
  for (const Stats& s : bucketStats) res.stats.merge(s);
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
