#pragma once
/// \file
/// Bound, cull, split and dice. A surface is first split only where it must
/// be (crossing the eye plane, or far beyond the screen's guard band); each
/// resulting piece gets one dicing lattice of NU x NV micropolygons sized by
/// the shading rate, cut into grids of at most `gridsize` micropolygons. Grids
/// of one piece share their boundary vertices exactly, so there are no cracks
/// inside a piece; every decision depends on the surface and the camera only,
/// never on the bucket (DESIGN: Deterministic, Watertight).

#include "core/grid.h"
#include "core/options.h"
#include "core/stats.h"
#include "dicing/surface.h"

#include <vector>

namespace spangle {

class Diagnostics;

/// A rectangle of one piece's dicing lattice: the unit a bucket dices,
/// shades and hides.
struct GridDesc {
  const Surface* surf = nullptr;
  float u0 = 0, u1 = 1, v0 = 0, v1 = 1;  ///< the piece's parametric range
  int NU = 1, NV = 1;                    ///< the piece's lattice
  int edgeRate[4] = {0, 0, 0, 0};        ///< stitched edge rates (0: not stitched)
  int i0 = 0, i1 = 1, j0 = 0, j1 = 1;    ///< micropolygon range of this grid
  Box2f raster;                          ///< raster bound (x, y) of its vertices
  float zmin = 0, zmax = 0;              ///< camera depth range
  int nu() const { return i1 - i0; }
  int nv() const { return j1 - j0; }
};

class Dicer {
 public:
  /// `region` is the raster rectangle whose samples matter (the crop window
  /// grown by the filter radius).
  Dicer(const Camera& cam, const Options& opts, const Box2f& region);

  /// Splits, rates and grids `s`, appending the grids that can be seen.
  void prepare(const Surface& s, std::vector<GridDesc>& grids, Stats& st, Diagnostics* diag = nullptr) const;
  /// Dices one grid: P, dPdu, dPdv, N, Ng, u, v, s, t, Cs, Os; du, dv.
  void dice(const GridDesc& t, Grid& g) const;

  /// The lattice parameter of index i in [0, N] over [a, b]; the same float
  /// in prepare() and dice(), exact at the ends.
  static float lattice(float a, float b, int i, int N) {
    if (i == 0) return a;
    if (i == N) return b;
    return a + (b - a) * (float(i) / float(N));
  }
  /// Position of lattice vertex (i, j) of grid t's piece: the surface at the
  /// lattice parameters, except on a stitched edge, where the vertex snaps to
  /// the nearest of the edge's own points.
  static V3f latticePoint(const GridDesc& t, int i, int j, V3f* dPdu = nullptr, V3f* dPdv = nullptr);

 private:
  struct Piece {
    float u0, u1, v0, v1;
    int depth, eyeDepth;
  };
  bool rate(const Surface& s, const Piece& p, int& NU, int& NV) const;
  void cut(const Surface& s, const Piece& p, int NU, int NV, const int* edgeRate, std::vector<GridDesc>& grids,
            Stats& st) const;

  const Camera& cam_;
  const Options& opts_;
  Box2f region_;
  float eyeEps_;
  float guard_;
};

}  // namespace spangle
