#include "render/bucket_renderer.h"

#include "core/checkpoint.h"
#include "render/frame.h"
#include "shading/shading_system.h"

#include <ctime>

namespace spangle::frame {

namespace {

/// CPU time of the calling thread, for per-stage times summed over threads.
double threadCpu() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

}  // namespace

void Worker::beginBucket() {
  wDice = wShade = wHide = wFilter = 0;
  bucketWall = Clock::now();
  bucketCpu = threadCpu();
}

void Worker::endBucket() {
  const double wall = since(bucketWall), cpu = threadCpu() - bucketCpu;
  const double k = wall > 0 ? std::min(cpu / wall, 1.0) : 1.0;
  stats.t_dice += wDice * k, stats.t_shade += wShade * k, stats.t_hide += wHide * k, stats.t_filter += wFilter * k;
}

namespace {

/// Grid g of node p, shaded once (by the first bucket to need it).
void shadeOnce(GridEntry& g, Node& p, Worker& w, BucketWork& work) {
  work.failure.once(g.shaded, [&] {
    std::unique_ptr<ShadedGrid> sg = work.tree.newGrid();
    const bool made = work.builder.build(*g.desc, w.scratch, w.hider, *sg, w.stats, w.wDice, w.wShade);
    g.desc.reset();  // diced and shaded: what waits for the other buckets is the grid
    NodeTree::shaded(p);
    if (!made) {
      work.tree.recycle(std::move(sg));
      return;
    }
    work.tree.keep(*sg);
    g.grid = std::move(sg);
  });
}

/// A surface or piece: culled whole, or split and what it gave that
/// touches this bucket queued.
void visitNode(Node& p, int bx, int by, const Box2f& sr, Worker& w, BucketWork& work) {
  Stats& st = w.stats;
  if (w.hider.occluded(p.raster, p.zmin)) {
    ++st.culled_occlusion_surfaces;
    work.tree.releaseNode(p, bx, by, true);
    return;
  }
  work.tree.split(p, sr, st, w.wDice);
  {
    tbb::spin_mutex::scoped_lock lock(p.mu);
    if (p.kids) {
      for (auto& g : p.kids->grids)
        if (g && g->rect.contains(bx, by)) w.queue.push(itemOf(p, *g));
      for (auto& n : p.kids->nodes)
        if (n && n->rect.contains(bx, by)) w.queue.push(itemOf(*n));
    }
  }
  w.expanded.push_back(&p);  // released when its children are done here
}

/// A grid: culled (outside the bucket's samples, or behind what it
/// holds), or shaded (once) and hidden into the bucket.
void visitGrid(GridEntry& g, Node& p, const Box2f& sr, Worker& w, BucketWork& work) {
  Stats& st = w.stats;
  if (g.raster.max.x < sr.min.x || g.raster.min.x > sr.max.x || g.raster.max.y < sr.min.y ||
      g.raster.min.y > sr.max.y) {
    work.tree.releaseGrid(p, g);
    return;
  }
  if (w.hider.occluded(g.raster, g.zmin)) {
    ++st.culled_occlusion;
    work.tree.releaseGrid(p, g);
    return;
  }
  shadeOnce(g, p, w, work);
  if (g.grid) {
    const auto c2 = Clock::now();
    ++st.grid_uses;
    w.hider.hide(*g.grid, g.smoothShading, st);
    w.wHide += since(c2);
  }
  work.tree.releaseGrid(p, g);
}

}  // namespace

bool renderBucket(int b, Worker& w, BucketWork& work, FrameBuffer* tile) {
  Stats& st = w.stats;
  int bx, by, x0, y0, x1, y1;
  work.buckets.pixels(b, bx, by, x0, y0, x1, y1);
  w.beginBucket();
  w.hider.begin(x0, y0, x1, y1);
  const Box2f sr = w.hider.sampleRegion();
  for (uint32_t i : work.lists[size_t(b)]) w.queue.push(itemOf(work.prims[i]));
  std::vector<uint32_t>().swap(work.lists[size_t(b)]);
  while (!w.queue.empty()) {
    // An interrupt, or the memory limit (a runaway archive), stops the
    // frame here too: a bucket's queue can be as large as its input.
    try {
      checkpoint("rendering the frame");
    } catch (...) {
      work.failure.keep(std::current_exception());
      return false;
    }
    if (work.failure.failed()) return false;
    const Item it = w.queue.top();
    w.queue.pop();
    if (it.kind == 0) visitNode(*it.node, bx, by, sr, w, work);
    else visitGrid(*it.grid, *it.node, sr, w, work);
  }
  // Deepest first: a piece's node before the node that holds it.
  for (auto e = w.expanded.rbegin(); e != w.expanded.rend(); ++e) work.tree.releaseNode(**e, bx, by, false);
  w.expanded.clear();
  const auto c4 = Clock::now();
  if (tile) {
    allocate(*tile, x0, y0, x1, y1, work.opts.aovs, work.deep);
    w.hider.resolve(*tile, st);
    if (work.imager)
      ShadingSystem::image(*work.imager, tile->rgba.data(), x0, y0, x1 - x0, y1 - y0, work.host, &work.cam, st);
  } else {
    w.hider.resolve(*work.image, st);
  }
  w.wFilter += since(c4);
  w.endBucket();
  st.peak_bucket_bytes = std::max<uint64_t>(st.peak_bucket_bytes, w.hider.bytes());
  return true;
}

}  // namespace spangle::frame
