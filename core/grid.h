#pragma once
/// \file
/// A grid of micropolygons in structure-of-arrays form: what dicing makes,
/// shading fills in and the hider rasterizes. (nu x nv) micropolygons, so
/// (nu+1) x (nv+1) vertices, row-major with u fastest.

#include "core/math.h"

#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace spangle {

/// A primitive variable carried to the shaders (bound to shader parameters
/// of the same name): `comps` floats per vertex.
struct GridVar {
  std::string name;
  int comps = 1;
  std::vector<float> data;
};

struct Grid {
  int nu = 0, nv = 0;
  /// Vertex arrays: camera space positions and derivatives.
  std::vector<V3f> P, N, Ng, dPdu, dPdv, I;
  std::vector<float> u, v, s, t;
  std::vector<C3f> Cs, Os, Ci, Oi;
  std::vector<GridVar> vars;  ///< user primitive variables (first `nvars` in use)
  std::vector<std::vector<float>> aov;  ///< output variables a display asked for, per vertex
  int nvars = 0;
  /// Vertices on a side shared with another surface whose normal there is
  /// not the face's own (a crease, a C0 join; elsewhere only rounding):
  /// the side's one normal, which displacement moves the vertex along so
  /// every grid sharing it moves it alike. N holds the face's own, for
  /// shading.
  std::vector<std::pair<uint32_t, V3f>> sharedN;
  /// Particles: each vertex a disk facing the eye, of this camera-space
  /// radius (a row of points: nv = 0). Empty for a grid of micropolygons.
  std::vector<float> radius;
  bool particles() const { return !radius.empty(); }
  float du = 0.f, dv = 0.f;  ///< parametric step between vertices
  /// Front-facing micropolygons have positive raster area when false.
  bool flipFacing = false;
  bool twoSided = true;
  bool matte = false;
  int solid = -1;  ///< the CSG primitive solid (a node of Options::csg) the surface bounds, or -1
  bool orthographic = false;  ///< eye rays along +z (I = (0, 0, z)) instead of from the origin

  int verts() const { return (nu + 1) * (nv + 1); }
  int idx(int i, int j) const { return j * (nu + 1) + i; }
  void resize(int nu_, int nv_) {
    nu = nu_;
    nv = nv_;
    size_t n = size_t(verts());
    for (auto* a : {&P, &N, &Ng, &dPdu, &dPdv, &I}) a->resize(n);
    for (auto* a : {&u, &v, &s, &t}) a->resize(n);
    for (auto* a : {&Cs, &Os, &Ci, &Oi}) a->resize(n);
  }
  const GridVar* var(const std::string& name) const {
    for (int i = 0; i < nvars; ++i)
      if (vars[size_t(i)].name == name) return &vars[size_t(i)];
    return nullptr;
  }
  size_t bytes() const { return size_t(verts()) * (6 * sizeof(V3f) + 4 * sizeof(float) + 4 * sizeof(C3f)); }
};

/// What the hider needs of a shaded grid, and all a grid keeps while it
/// waits for the other buckets it touches: positions, colour, opacity and
/// the output variables a display asked for.
struct ShadedGrid {
  int nu = 0, nv = 0;
  std::vector<V3f> P;
  std::vector<C3f> Ci, Oi;  ///< Oi is empty when every vertex is opaque (1, 1, 1)
  std::vector<std::vector<float>> aov;
  /// Motion blur: times (fractions of the shutter, increasing; empty if the
  /// grid does not move) and the positions at times 1.. (P is at times[0]),
  /// verts() each, one time after another.
  std::vector<float> mt;
  std::vector<V3f> Pm;
  bool moving() const { return !mt.empty(); }
  bool flipFacing = false, twoSided = true, matte = false;
  int solid = -1;  ///< CSG primitive solid, or -1
  std::vector<float> radius;  ///< particles (see Grid::radius), else empty
  bool particles() const { return !radius.empty(); }
  bool opaque() const { return Oi.empty(); }
  C3f oi(size_t k) const { return Oi.empty() ? C3f(1.f) : Oi[k]; }

  int verts() const { return (nu + 1) * (nv + 1); }
  int idx(int i, int j) const { return j * (nu + 1) + i; }
  /// Takes what the hider needs from a shaded grid (g is left reusable).
  void take(Grid& g) {
    nu = g.nu, nv = g.nv;
    const size_t n = size_t(verts());
    bool allOpaque = true;
    for (size_t k = 0; k < n && allOpaque; ++k) allOpaque = g.Oi[k] == C3f(1.f);
    // Copied at their own size: the working arrays keep the capacity of
    // the largest grid, which a waiting grid would otherwise carry.
    // A recycled grid's arrays are reused unless much larger than needed.
    auto fit = [n](auto& v) {
      if (v.capacity() > n + n / 4 + 16) std::decay_t<decltype(v)>().swap(v);
    };
    fit(P), fit(Ci), fit(Oi);
    P.assign(g.P.begin(), g.P.begin() + long(n));
    Ci.assign(g.Ci.begin(), g.Ci.begin() + long(n));
    if (allOpaque) Oi.clear();
    else Oi.assign(g.Oi.begin(), g.Oi.begin() + long(n));
    aov.swap(g.aov);
    radius.swap(g.radius);
    g.radius.clear();
    mt.clear(), Pm.clear();
    flipFacing = g.flipFacing, twoSided = g.twoSided, matte = g.matte, solid = g.solid;
  }
  size_t bytes() const {
    size_t b = (P.capacity() + Pm.capacity()) * sizeof(V3f) + (Ci.capacity() + Oi.capacity()) * sizeof(C3f) +
               radius.capacity() * sizeof(float);
    for (auto& a : aov) b += a.capacity() * sizeof(float);
    return b;
  }
};

}  // namespace spangle
