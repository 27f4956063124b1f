#pragma once
/// \file
/// Bound, cull, split and dice, crack-free by construction (after Fisher et
/// al., "DiagSplit", 2009).
///
/// A surface is cut into pieces: quadrilaterals in its parameter domain. Each
/// edge of a piece is measured on its own, from points evaluated along the
/// edge alone (canonically, so the piece on the other side gets the same
/// bits): it is either *uniform*, with a dice rate N (its raster length over
/// the micropolygon size ShadingRate asks for, at most sqrt(gridsize)), or it
/// must be cut (too long or too curved, beyond the guard band, or
/// crossing the eye plane). A piece with an edge that must be cut is split
/// across it: an edge that must be cut is cut at its parametric midpoint,
/// or, when it crosses the eye plane, where it crosses z = 3/4 near, so the
/// part behind the eye is culled whole; a uniform edge that the split crosses
/// is cut at its middle vertex, and its halves keep the vertices of the
/// whole. Every decision about an edge depends on the edge alone, so both
/// pieces that share it make the same one. A piece whose edges are all
/// uniform becomes a grid of (max of opposite rates) micropolygons, its
/// boundary vertices snapped onto the edges' own vertices: two grids that
/// share an edge share every vertex on it, bit for bit.
///
/// Sides of the domain shared with another surface (polygon meshes, patch
/// meshes) are evaluated through the surface's canonical side evaluation, so
/// the same holds across surfaces. Every decision depends on the surface and
/// the camera only, never on the bucket (DESIGN: Deterministic, Watertight).

#include "core/grid.h"
#include "core/options.h"
#include "core/stats.h"
#include "dicing/surface.h"

#include <cstdint>
#include <vector>

namespace spangle {

class Diagnostics;

/// A point of a surface's parameter domain. A point on a side of the domain
/// also carries the side's canonical parameter t, the number both surfaces
/// sharing the side agree on.
struct ParamPoint {
  double u = 0, v = 0;
  int8_t side = -1;  ///< 0: v=0, 1: u=1, 2: v=1, 3: u=0; -1: not on a side (or a domain corner)
  double t = 0;      ///< canonical parameter along `side`
};

/// An edge of a piece whose tessellation is decided: vertices k0..k1 (either
/// direction) of an ancestor edge from a to b (canonical order) with n
/// segments. A half of a uniform edge is the same ancestor with a shorter
/// run, so its vertices are the ancestor's, bit for bit.
struct EdgeRun {
  ParamPoint a, b;
  int n = 1;
  int k0 = 0, k1 = 1;
  int rate() const { return k1 > k0 ? k1 - k0 : k0 - k1; }
};

/// What a grid is made from: a piece of a surface, its four uniform edges
/// and its lattice. The unit a bucket dices, shades and hides.
struct GridDesc {
  const Surface* surf = nullptr;
  ParamPoint c[4];   ///< corners 00, 10, 01, 11
  EdgeRun edge[4];   ///< 0: c00-c10, 1: c10-c11, 2: c01-c11, 3: c00-c01 (each from its first corner)
  int nu = 1, nv = 1;
  Box2f raster;      ///< raster bound (x, y), conservative
  float zmin = 0;    ///< nearest camera depth
};

/// The same point of the surface on `to`, a later shape of `from` (a
/// deforming surface: the same primitive, parameterisation and topology):
/// a side whose canonical direction the shape's corners reverse has its
/// canonical parameter reversed. Without it a point on such a side moved
/// to the mirrored point (a triangle with one moving corner lost its swept
/// outline).
ParamPoint onShape(const Surface& from, const Surface& to, ParamPoint p);
/// A grid of `from` as the same grid of its later shape `to`.
GridDesc onShape(const GridDesc& d, const Surface& to);

class Dicer {
 public:
  struct Edge;
  struct Piece;
  /// A piece whose splitting was left for later: out of the region a
  /// caller asked for now (see split). Splitting it later gives the
  /// grids splitting it now would have.
  struct Deferred;

  /// `region` is the raster rectangle whose samples matter (the crop window
  /// grown by the filter radius).
  Dicer(const Camera& cam, const Options& opts, const Box2f& region);

  /// Splits a deferred piece of `s` (or, with `from` null, the whole
  /// surface) and appends a grid for each piece small enough to dice that
  /// can be seen, keeping only what may touch `keep` (raster): pieces that
  /// still need splitting and cannot touch it are deferred, for when a
  /// bucket they touch needs them. Grids are made whatever they touch.
  /// Counts splits and culls in `st`; warns through `diag` when a limit
  /// bites.
  void split(const Surface& s, const Deferred* from, const Box2f& keep, std::vector<GridDesc>& grids,
             std::vector<Deferred>& deferred, Stats& st, Diagnostics* diag = nullptr) const;
  /// The raster rectangle and nearest depth of the whole surface (its cheap
  /// bound if it has one, with the displacement bound), for sorting
  /// surfaces into buckets before any is split. False if it is out of view
  /// (counted in `st`).
  bool surfaceBound(const Surface& s, Box2f& raster, float& zmin, Stats& st) const;
  /// The same for a camera-space box (a procedural's bound).
  bool boxBound(const Box3f& camBox, Box2f& raster, float& zmin, Stats& st) const;
  /// The raster rectangle whose samples matter (given at construction).
  const Box2f& region() const { return region_; }
  /// Dices one grid: P, dPdu, dPdv, N, Ng, u, v, s, t, Cs, Os; du, dv.
  void dice(const GridDesc& t, Grid& g) const;

 private:
  void splitStack(const Surface& s, std::vector<Piece>& stack, const Box2f* keep, std::vector<GridDesc>& grids,
                  std::vector<Deferred>* deferred, Stats& st, Diagnostics* diag,
                  const Box2f* keepAfterFirst = nullptr) const;
  /// Particles: one grid of them, unless out of view.
  void particleGrid(const Surface& s, std::vector<GridDesc>& grids, Stats& st) const;
  /// A piece's camera-space bound over the shutter, displacement included,
  /// and its nearest depth at the motion time where that is largest (z0:
  /// the first time's without motion); false (counted, warned if not
  /// finite) if it cannot be seen.
  bool pieceBound(const Surface& s, const Piece& p, Box3f& b, float& z0, Stats& st, Diagnostics* diag) const;
  /// Which pair of opposite edges to cut: 0 across u, 1 across v, -1 none
  /// (a grid). With every edge uniform, the midlines' rates (midU, midV).
  int cutDirection(const Surface& s, const Piece& p, float side, bool straddles, int& midU, int& midV) const;
  /// Cuts `p` in direction `dir` into c0 (the low side) and c1.
  void cut(const Surface& s, const Piece& p, int dir, bool eyeCut, float side, Piece& c0, Piece& c1) const;
  Edge measure(const Surface& s, const ParamPoint& a, const ParamPoint& b, float side) const;
  /// How much larger than ShadingRate asks the micropolygons along the edge
  /// a..b (canonical order; P its kSamples + 1 points) may be where blur
  /// hides detail: max(1, focusfactor c, motionfactor m), c the smallest
  /// circle of confusion (diameter, pixels) and m the shortest raster path
  /// along the edge over the shutter (motion blurs only along the motion)
  /// of its first, middle and last points. From the edge alone, so both
  /// pieces sharing it agree.
  double blurCoarsening(const Surface& s, const ParamPoint& a, const ParamPoint& b, const V3f* P) const;
  /// How much looser than kFlatness the edge a..b (points P, unit normals N,
  /// zero where unknown) may be at that coarsening: all of it where no
  /// outline can run along it, its square root elsewhere.
  double flatnessLoosening(const Surface& s, const ParamPoint& a, const ParamPoint& b, const V3f* P, const V3f* N,
                           double coarse) const;
  ParamPoint cutPoint(const Surface& s, const Edge& e, const ParamPoint& a, const ParamPoint& b) const;
  /// The raster rectangle of a camera-space box (the guard band's if it
  /// reaches the eye plane).
  Box2f rasterOf(const Box3f& b) const;
  /// Depth of field: the raster radius of the largest circle of confusion
  /// over a camera-space box's depths (0 without).
  V2f cocPad(const Box3f& b) const;
  /// The box cannot reach the region, even blurred.
  bool outside(const Box3f& b) const;
  /// The camera-space box can be seen: within the clipping range and not
  /// outside(); else false, counted (behind the eye or out of the frustum).
  bool inView(const Box3f& b, Stats& st) const;
  /// The whole surface's camera-space bound over the shutter (every shape
  /// and time of its motion), grown by its displacement bound; with
  /// cheapOnly, only from quickBound (false where one has none).
  bool wholeBound(const Surface& s, bool cheapOnly, Box3f& b) const;

  const Camera& cam_;
  const Options& opts_;
  Box2f region_;
  float zEye_;    ///< nearest depth a diced vertex may have (half the near plane)
  float zCut_;    ///< where edges crossing the eye plane are cut (3/4 of the near plane)
  float guard_;   ///< raster distance beyond the region that pieces may reach
  int maxRate_;
};

struct Dicer::Edge {
  bool known = false;
  bool uniform = false;
  EdgeRun run;            // uniform edges
  bool eye = false;       // some point is nearer than zEye (or not finite)
  bool crossing = false;  // the endpoints lie on either side of zCut
  float zA = 0, zB = 0;   // depths of the endpoints, canonical order
  double length = 0;      // camera-space length of the polyline
  bool degenerate = false;  // uniform, and shorter than 1e-4 pixel: a pole or collapsed side
  /// May be cut: at its middle vertex, or anywhere if it is degenerate.
  bool cuttable() const { return !uniform || run.rate() >= 2 || degenerate; }
};

struct Dicer::Piece {
  ParamPoint c[4];  // 00 10 01 11
  Edge e[4];        // 0: c0-c1, 1: c1-c3, 2: c2-c3, 3: c0-c2
  int depth = 0, eyeDepth = 0;
};

struct Dicer::Deferred {
  Piece piece;
  Box2f raster;  ///< its raster bound
  float zmin = 0;
};

}  // namespace spangle
