#pragma once
/// \file
/// Makes a grid ready for the hider from its description: diced (its
/// lattice at every later time of a deformation too), culled if it faces
/// away, shaded (displacement first, then lights and the surface), and what
/// the hider needs of it kept, with its positions over the shutter. What a
/// displacement moved beyond the bound the grid was bucketed by is counted.
/// Internal to the frame driver.

#include "core/grid.h"
#include "dicing/dicer.h"
#include "shading/shading_system.h"

#include <memory>
#include <vector>

struct SpHost;  // the plugin ABI's (C)

namespace spangle {
class BucketHider;
struct Scene;
}  // namespace spangle

namespace spangle::frame {

class GridBuilder {
 public:
  /// `region`: the raster rectangle whose samples matter; `world`: world
  /// space for shaders.
  GridBuilder(const Scene& scene, const Dicer& dicer, const Camera& cam, const Box2f& region, const SpHost* host,
              const SpaceXform& world)
      : scene_(scene), dicer_(dicer), cam_(cam), region_(region), host_(host), world_(world) {}

  /// What one thread reuses from grid to grid.
  struct Scratch {
    ShadingSystem::Scratch shading;
    Grid grid;       // the grid being diced and shaded
    Grid shapeGrid;  // a deforming grid's lattice at a later time
    std::vector<V3f> later, undisplaced;  // its positions at the later times; the first's before displacement
  };

  /// The shaded grid of `d` in `out` (taken from the caller's pool), or
  /// false if it is culled whole (it faces away). `hider` tells facing;
  /// dicing and shading times go to diceSeconds and shadeSeconds.
  bool build(const GridDesc& d, Scratch& s, const BucketHider& hider, ShadedGrid& out, Stats& st,
             double& diceSeconds, double& shadeSeconds) const;

 private:
  /// Deformation: the grid's lattice on the primitive's shape at each
  /// later time (before shading; displacement then moves them as it moves
  /// the first).
  void laterShapes(const GridDesc& d, const SurfaceMotion& m, Scratch& s) const;
  /// The shaders' dPdtime, time and dtime for the grid in s (m: its motion, or null).
  void velocities(const SurfaceMotion* m, Scratch& s) const;
  /// Displaced beyond the bound the grid was put in buckets by, where it
  /// is seen: clipped at bucket edges (said after the frame).
  void countEscapes(const GridDesc& d, const Scratch& s, Stats& st) const;
  /// Positions at the later times of the motion: the deformed shape (with
  /// the first time's displacement), or the shaded positions themselves,
  /// then through the transform motion.
  static void motionPositions(const SurfaceMotion& m, bool displaced, const Scratch& s, ShadedGrid& out);

  const Scene& scene_;
  const Dicer& dicer_;
  const Camera& cam_;
  Box2f region_;
  const SpHost* host_;
  const SpaceXform& world_;
};

}  // namespace spangle::frame
