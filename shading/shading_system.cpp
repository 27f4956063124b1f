#include "shading/shading_system.h"

namespace spangle {

void ShadingSystem::shade(Grid& g, const Attributes& a, const ShaderInstance* fallbackSurface,
                          Scratch& s, Stats& stats) {
  const size_t n = size_t(g.verts());
  for (size_t i = 0; i < n; ++i) g.I[i] = g.P[i];  // the eye is the camera-space origin

  // Lights, each over the whole grid.
  s.lights.resize(a.lights.size());
  for (size_t l = 0; l < a.lights.size(); ++l) {
    LightOutput& out = s.lights[l];
    out.ambient = false;
    // Imath vectors do not initialise themselves: start from zero so a light
    // that leaves an output unset cannot leak another grid's values.
    out.L.assign(n, V3f(0.f));
    out.Cl.assign(n, C3f(0.f));
    a.lights[l]->desc->light(g, *a.lights[l], out);
    // Guard: a light that makes NaN lights nothing there.
    for (size_t i = 0; i < n; ++i)
      if (!isFinite(out.Cl[i]) || !isFinite(out.L[i])) {
        out.Cl[i] = C3f(0.f);
        out.L[i] = V3f(0.f);
        ++stats.nan_replaced;
        ++stats.nan_by_shader[a.lights[l]->name()];
      }
  }

  const ShaderInstance* surf = a.surface ? a.surface.get() : fallbackSurface;
  ShadeContext ctx(g, s.lights);
  surf->desc->surface(ctx, *surf);
  stats.shaded_points += n;

  // The shader boundary: non-finite values never reach the image.
  uint64_t bad = 0;
  for (size_t i = 0; i < n; ++i) {
    if (!isFinite(g.Ci[i])) {
      g.Ci[i] = C3f(0.f);
      ++bad;
    }
    if (!isFinite(g.Oi[i])) {
      g.Oi[i] = C3f(1.f);
      ++bad;
    }
  }
  if (bad) {
    stats.nan_replaced += bad;
    stats.nan_by_shader[surf->name()] += bad;
  }
  if (g.matte) std::fill(g.Ci.begin(), g.Ci.begin() + long(n), C3f(0.f));
}

}  // namespace spangle
