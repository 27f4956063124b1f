#include "render/grid_builder.h"

#include "core/hider.h"
#include "render/node_tree.h"
#include "io/scene.h"
#include "shading/shader.h"

#include <algorithm>
#include <chrono>

namespace spangle::frame {

bool GridBuilder::build(const GridDesc& d, Scratch& s, const BucketHider& hider, ShadedGrid& out, Stats& st,
                        double& diceSeconds, double& shadeSeconds) const {
  const auto c0 = Clock::now();
  Grid& grid = s.grid;
  dicer_.dice(d, grid);
  grid.orthographic = !cam_.perspective();
  ++st.grids;
  st.micropolygons += uint64_t(d.nu) * uint64_t(d.nv);
  if (grid.particles()) st.particles += grid.radius.size();
  const auto c1 = Clock::now();
  diceSeconds += std::chrono::duration<double>(c1 - c0).count();
  const Attributes& a = d.surf->attributes();
  const SurfaceMotion* motion = scene_.options.motionBlur() ? d.surf->motion() : nullptr;
  if (a.sides == 1 && a.solid < 0 && !a.displacement && !motion && !grid.particles() && hider.allBackFacing(grid)) {
    ++st.culled_backface_grids;
    return false;
  }
  s.later.clear();
  if (motion && !motion->shapes.empty()) laterShapes(d, *motion, s);
  velocities(motion, s);
  s.shading.object = &d.surf->objectSpace();
  s.shading.world = &world_;
  ShadingSystem::shade(grid, a, scene_.defaultSurface.get(), host_, s.shading, st, &scene_.options.aovs, &cam_);
  if (a.displacement && !grid.particles()) countEscapes(d, s, st);
  shadeSeconds += since(c1);
  // Only what the hider needs waits for the other buckets.
  out.take(grid);
  if (motion) motionPositions(*motion, a.displacement != nullptr, s, out);
  return true;
}

void GridBuilder::laterShapes(const GridDesc& d, const SurfaceMotion& m, Scratch& s) const {
  const size_t nv = s.grid.P.size();
  s.later.resize(nv * (m.times.size() - 1));
  for (size_t k = 1; k < m.times.size(); ++k) {
    dicer_.dice(m.shapes[k] ? onShape(d, *m.shapes[k]) : d, s.shapeGrid);
    std::copy(s.shapeGrid.P.begin(), s.shapeGrid.P.begin() + long(nv), s.later.begin() + long((k - 1) * nv));
  }
  if (d.surf->attributes().displacement) s.undisplaced.assign(s.grid.P.begin(), s.grid.P.begin() + long(nv));
}

void GridBuilder::velocities(const SurfaceMotion* m, Scratch& s) const {
  // dPdtime where it is shaded (the first time): the first motion
  // segment's change over its length in time (shutter fractions times the
  // shutter's length); zero without motion. (Before displacement, which
  // moves with the surface.)
  const Options& o = scene_.options;
  s.shading.time = float(o.shutterStart());
  s.shading.dtime = o.motionBlur() ? float(o.shutterClose - o.shutterOpen) : 0.f;
  s.shading.dPdtime.clear();
  if (!m || m->times.size() < 2 || !o.motionBlur()) return;
  const double span = (double(m->times[1]) - m->times[0]) * (o.shutterClose - o.shutterOpen);
  if (!(span > 0)) return;
  const Grid& g = s.grid;
  const size_t nv = g.P.size();
  s.shading.dPdtime.resize(nv);
  for (size_t v = 0; v < nv; ++v) {
    const V3d p0(g.P[v]);
    const V3d p1 = (m->shapes.empty() ? p0 : V3d(s.later[v])) * m->deltas[1];
    s.shading.dPdtime[v] = V3f((p1 - p0) / span);
  }
}

void GridBuilder::countEscapes(const GridDesc& d, const Scratch& s, Stats& st) const {
  const Box2f& rb = d.raster;
  const float tol = 1e-3f;
  uint64_t escaped = 0;
  const Grid& grid = s.grid;
  for (size_t i = 0; i < grid.P.size(); ++i) {
    if (cam_.perspective() && !(grid.P[i].z > 0.f)) continue;
    const float x = s.shading.rx[i], y = s.shading.ry[i];
    const bool seen = x >= region_.min.x && x <= region_.max.x && y >= region_.min.y && y <= region_.max.y;
    const float o = std::max({rb.min.x - x, x - rb.max.x, rb.min.y - y, y - rb.max.y});
    if (seen && o > tol) ++escaped, st.max_escape_px = std::max(st.max_escape_px, double(o));
  }
  if (escaped) st.displacement_escaped += escaped, st.escaped_by_shader[d.surf->attributes().displacement->name()] += escaped;
}

void GridBuilder::motionPositions(const SurfaceMotion& m, bool displaced, const Scratch& s, ShadedGrid& out) {
  // Shaded once, where it is at the first time.
  const size_t nv = out.P.size();
  out.mt = m.times;
  out.Pm.resize(nv * (m.times.size() - 1));
  const bool deformed = !m.shapes.empty();
  for (size_t k = 1; k < m.times.size(); ++k)
    for (size_t v = 0; v < nv; ++v) {
      V3f p = out.P[v];
      if (deformed) {
        p = s.later[(k - 1) * nv + v];
        if (displaced) p += out.P[v] - s.undisplaced[v];
      }
      out.Pm[(k - 1) * nv + v] = V3f(V3d(p) * m.deltas[k]);
    }
}

}  // namespace spangle::frame
