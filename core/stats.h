#pragma once
/// \file
/// Named counters and stage times of one frame. Each bucket counts into its
/// own Stats; the frame merges them, so counts are exact and deterministic.

#include <cstdint>
#include <map>
#include <string>

namespace spangle {

// name, description
#define SPANGLE_COUNTERS(X)                                                        \
  X(primitives, "surfaces read")                                                   \
  X(pieces, "pieces diced into grids")                              \
  X(splits, "splits made")                                                         \
  X(eye_splits, "splits of pieces crossing the eye plane")                         \
  X(culled_frustum, "pieces or grids outside the view")                            \
  X(culled_behind_eye, "pieces behind the eye or near plane")                      \
  X(culled_split_limit, "pieces dropped at the split-depth limit")                 \
  X(culled_piece_limit, "pieces dropped because their surface reached the piece limit") \
  X(culled_eye_split_limit, "pieces crossing the eye plane dropped at the eye-split limit") \
  X(culled_micropolygons, "micropolygons behind the eye or outside the raster range")    \
  X(culled_occlusion, "grids behind opaque samples of a bucket")                   \
  X(culled_occlusion_surfaces, "surfaces behind opaque samples of a bucket, not split for it") \
  X(culled_backface_grids, "grids facing away (Sides 1)")                          \
  X(culled_backface_micropolygons, "micropolygons facing away (Sides 1)")          \
  X(grids, "grids diced and shaded (each once)")                                   \
  X(grid_uses, "grids hidden into a bucket")                                       \
  X(micropolygons, "micropolygons diced")                                          \
  X(particles, "particles shaded (each once, its disk sampled)")                   \
  X(shaded_points, "grid vertices shaded")                                         \
  X(samples_tested, "sample-in-micropolygon tests")                                \
  X(samples_hit, "samples covered")                                                \
  X(fragments, "transparent fragments stored")                                     \
  X(fragments_dropped, "fragments dropped at the per-sample list limit")           \
  X(nan_replaced, "non-finite shader outputs replaced")                            \
  X(displaced_points, "points run through a displacement shader")                  \
  X(displacement_exceeded, "displaced points beyond their displacementbound")      \
  X(csg_samples, "samples with CSG solids' fragments")                          \
  X(csg_open_samples, "of those, rays that end inside a solid (open or inside-out solids)") \
  X(deep_samples, "deep samples written (after merging each pixel's fragments within 0.5% of depth)") \
  X(deep_dropped, "deep samples behind an opaque pixel, not written") \
  X(displacement_escaped, "displaced points outside the bound their grid was bucketed by (clipped)") \
  X(shader_failures, "shader calls that returned an error")                        \
  X(buckets, "buckets rendered")

struct Stats {
#define SPANGLE_DECL(name, desc) uint64_t name = 0;
  SPANGLE_COUNTERS(SPANGLE_DECL)
#undef SPANGLE_DECL
  uint64_t peak_bucket_bytes = 0;
  uint64_t peak_grid_bytes = 0;  ///< shaded grids alive at once, at most
  /// CPU seconds per stage, summed over threads.
  double t_dice = 0, t_shade = 0, t_hide = 0, t_filter = 0;
  /// Non-finite values replaced, by shader name.
  std::map<std::string, uint64_t> nan_by_shader;
  /// Where the scene bound each shader named above (its first binding), for
  /// messages: "scene.rib:12:1".
  std::map<std::string, std::string> shader_loc;
  /// Points displaced beyond the bound, by shader; and the largest
  /// displacement seen relative to its bound.
  std::map<std::string, uint64_t> exceeded_by_shader;
  /// Of those, the points that left the raster bound their grid was put in
  /// buckets by (what buckets clip), by shader.
  std::map<std::string, uint64_t> escaped_by_shader;
  double max_escape_px = 0;  ///< the farthest such point outside its bound, in pixels
  double max_displacement_ratio = 0;

  void merge(const Stats& o);
  /// Visits every counter: f(name, description, value).
  template <class F>
  void forEach(F&& f) const {
#define SPANGLE_VISIT(name, desc) f(#name, desc, name);
    SPANGLE_COUNTERS(SPANGLE_VISIT)
#undef SPANGLE_VISIT
  }
};

}  // namespace spangle
