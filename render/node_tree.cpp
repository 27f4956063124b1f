#include "render/node_tree.h"

#include "core/filter.h"
#include "io/ri.h"

#include <algorithm>
#include <chrono>
#include <cmath>

namespace spangle::frame {

BucketLayout::BucketLayout(const Camera& cam, const Options& opts)
    : size(std::max(opts.limits.bucketSize, 1)),
      mx(filterMargin(opts.filter.xwidth)),
      my(filterMargin(opts.filter.ywidth)),
      x0(cam.cropX0),
      y0(cam.cropY0),
      x1(cam.cropX1),
      y1(cam.cropY1) {
  const int cw = x1 - x0, ch = y1 - y0;
  nbx = cw > 0 ? (cw + size - 1) / size : 0;
  nby = ch > 0 ? (ch + size - 1) / size : 0;
}

BucketRect BucketLayout::rectOf(const Box2f& rb) const {
  // Bucket b's samples span pixels [x0 - mx, x1 + mx).
  BucketRect r;
  r.bx0 = std::max(int(std::floor((rb.min.x - float(x0) - float(mx)) / float(size))), 0);
  r.bx1 = std::min(int(std::floor((rb.max.x - float(x0) + float(mx)) / float(size))), nbx - 1);
  r.by0 = std::max(int(std::floor((rb.min.y - float(y0) - float(my)) / float(size))), 0);
  r.by1 = std::min(int(std::floor((rb.max.y - float(y0) + float(my)) / float(size))), nby - 1);
  return r;
}

void BucketLayout::pixels(int b, int& bx, int& by, int& px0, int& py0, int& px1, int& py1) const {
  bx = b % nbx, by = b / nbx;
  px0 = x0 + bx * size, py0 = y0 + by * size;
  px1 = std::min(px0 + size, x1), py1 = std::min(py0 + size, y1);
}

void Failure::keep(std::exception_ptr e) {
  std::lock_guard<std::mutex> lock(mu_);
  if (!first_) first_ = e;
  failed_ = true;
}

void Failure::rethrow() {
  std::lock_guard<std::mutex> lock(mu_);
  if (first_) std::rethrow_exception(first_);
}

BucketRect NodeTree::within(const Node& p, BucketRect r) const {
  // Within the node's own buckets (its bound is conservative).
  r.bx0 = std::max(r.bx0, p.rect.bx0), r.by0 = std::max(r.by0, p.rect.by0);
  r.bx1 = std::min(r.bx1, p.rect.bx1), r.by1 = std::min(r.by1, p.rect.by1);
  return r;
}

void NodeTree::split(Node& p, const Box2f& keep, Stats& st, double& seconds) {
  failure_.once(p.once, [&] {
    const auto c0 = Clock::now();
    std::vector<GridDesc> descs;
    std::vector<Dicer::Deferred> deferred;
    std::vector<std::unique_ptr<Node>> nodes;
    auto kids = std::make_unique<Children>();
    if (p.proc) {
      // A delayed archive, read now: a node for each surface (and each
      // archive it names) that can be seen.
      RiBuilder::ArchiveContents c = RiBuilder::readDelayedArchive(*p.proc, diag_);
      expanded_ += int64_t(c.surfaces.size());
      kids->ownedDelayed = std::move(c.delayed);
      const size_t ns = c.surfaces.size();
      for (size_t k = 0; k < ns + kids->ownedDelayed.size(); ++k) {
        auto n = std::make_unique<Node>();
        n->prim = p.prim;
        n->sub = p.sub * 1000003u + uint64_t(k) + 1;  // the archive's own order
        bool seen;
        if (k < ns) {
          n->own = std::move(c.surfaces[k]);
          n->surf = n->own.get();
          seen = dicer_.surfaceBound(*n->surf, n->raster, n->zmin, st);
        } else {
          n->proc = &kids->ownedDelayed[k - ns];
          seen = dicer_.boxBound(n->proc->bound, n->raster, n->zmin, st);
        }
        if (!seen) continue;
        n->rect = within(p, buckets_.rectOf(n->raster));
        if (n->rect.empty()) continue;
        n->done.reset(n->rect.count());
        nodes.push_back(std::move(n));
      }
    } else {
      dicer_.split(*p.surf, p.piece.get(), keep, descs, deferred, st, &diag_);
    }
    std::vector<std::unique_ptr<GridEntry>> grids;
    grids.reserve(descs.size());
    for (size_t k = 0; k < descs.size(); ++k) {
      auto g = std::make_unique<GridEntry>();
      const GridDesc& d = descs[k];
      g->raster = d.raster, g->zmin = d.zmin;
      g->key[0] = d.c[0].u, g->key[1] = d.c[0].v, g->key[2] = d.c[3].u, g->key[3] = d.c[3].v;
      g->smoothShading = d.surf->attributes().smoothShading;
      g->desc = std::make_unique<GridDesc>(d);
      g->seq = uint32_t(k);
      g->rect = within(p, buckets_.rectOf(descs[k].raster));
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
      n->rect = within(p, buckets_.rectOf(d.raster));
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
    p.unshaded = int(grids.size());
    for (size_t k = 0; k < nodes.size(); ++k) {
      Node* n = nodes[k].get();
      n->parent = &p, n->slot = uint32_t(k);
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
    seconds += since(c0);
  });
}

void NodeTree::releaseGrid(Node& p, GridEntry& g) {
  // The shaded grid back to the pool, its entry freed too, under p's lock:
  // other buckets may be looking through p's grids.
  if (--g.refs != 0) return;
  if (g.grid) {
    live_ -= int64_t(g.grid->bytes());
    free_.push(std::move(g.grid));
  }
  tbb::spin_mutex::scoped_lock lock(p.mu);
  p.kids->grids[g.seq].reset();
}

void NodeTree::releaseNode(Node& p, int bx, int by, bool culledWhole) {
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
    // The node itself (and the surface an archive made it for), from its
    // parent's children, under the parent's lock: other buckets may be
    // looking through them. Every bucket it reaches is done with it, so
    // none holds it; its parent outlives it (a parent's buckets release
    // their pieces first).
    if (Node* parent = p.parent) {
      std::unique_ptr<Node> self;
      {
        tbb::spin_mutex::scoped_lock lock(parent->mu);
        if (parent->kids) self = std::move(parent->kids->nodes[p.slot]);
      }
      self.reset();
    }
  }
}

std::unique_ptr<ShadedGrid> NodeTree::newGrid() {
  std::unique_ptr<ShadedGrid> g;
  if (!free_.try_pop(g)) g = std::make_unique<ShadedGrid>();
  return g;
}

void NodeTree::shaded(Node& p) {
  if (p.unshaded.fetch_sub(1, std::memory_order_acq_rel) == 1 && p.own && p.kids && p.kids->nodes.empty())
    p.own.reset();
}

void NodeTree::keep(const ShadedGrid& g) {
  const int64_t live = (live_ += int64_t(g.bytes()));
  for (int64_t peak = peak_.load(); live > peak && !peak_.compare_exchange_weak(peak, live);) {
  }
}

Item itemOf(Node& n) {
  return Item{n.zmin, n.prim, n.sub, 0, {n.key[0], n.key[1], n.key[2], n.key[3]}, &n, nullptr};
}

Item itemOf(Node& owner, GridEntry& g) {
  return Item{g.zmin, owner.prim, owner.sub, 1, {g.key[0], g.key[1], g.key[2], g.key[3]}, &owner, &g};
}

}  // namespace spangle::frame
