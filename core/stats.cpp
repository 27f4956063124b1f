#include "core/stats.h"

#include <algorithm>

namespace spangle {

void Stats::merge(const Stats& o) {
#define SPANGLE_ADD(name, desc) name += o.name;
  SPANGLE_COUNTERS(SPANGLE_ADD)
#undef SPANGLE_ADD
  peak_bucket_bytes = std::max(peak_bucket_bytes, o.peak_bucket_bytes);
  peak_grid_bytes = std::max(peak_grid_bytes, o.peak_grid_bytes);
  t_dice += o.t_dice;
  t_shade += o.t_shade;
  t_hide += o.t_hide;
  t_filter += o.t_filter;
  for (auto& [k, v] : o.nan_by_shader) nan_by_shader[k] += v;
  for (auto& [k, v] : o.shader_loc) shader_loc.emplace(k, v);
  for (auto& [k, v] : o.exceeded_by_shader) exceeded_by_shader[k] += v;
  for (auto& [k, v] : o.escaped_by_shader) escaped_by_shader[k] += v;
  max_escape_px = std::max(max_escape_px, o.max_escape_px);
  max_displacement_ratio = std::max(max_displacement_ratio, o.max_displacement_ratio);
}

}  // namespace spangle
