// PatchMesh: a lattice of points cut into bilinear cells or bicubic patches
// (each through its basis to Bezier form), with the primitive variables of
// every storage class and neighbours linked so shared sides agree bit for bit.
#include "dicing/patches.h"

#include "dicing/face_source.h"
#include "dicing/patches_internal.h"
#include "dicing/polygons.h"
#include "dicing/primvars.h"

#include <string>

namespace spangle {

using namespace patch_detail;

namespace {

/// C = Mb^-1 M: from a basis' control values to Bezier control values.
void toBezier(const PatchBasis& b, double C[4][4]) {
  static const double mbi[4][4] = {{0, 0, 0, 1}, {0, 0, 1 / 3., 1}, {0, 1 / 3., 2 / 3., 1}, {1, 1, 1, 1}};
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) {
      C[i][j] = 0;
      for (int k = 0; k < 4; ++k) C[i][j] += mbi[i][k] * b.m[k * 4 + j];
    }
}

/// A primitive variable of a patch mesh with its storage class checked.
struct MeshVar {
  const Param* p = nullptr;
  PClass cls = PClass::Vertex;
  int comps = 1;
};

/// How a mesh is cut: its points, patches and varying values in each
/// direction, and the basis steps.
struct MeshShape {
  int nu = 0, nv = 0;    ///< points
  int nup = 0, nvp = 0;  ///< patches
  int nuv = 0, nvv = 0;  ///< varying values
  int su = 1, sv = 1;    ///< basis steps (1 for bilinear)
  bool uper = false, vper = false;
  int wrapU(int i) const { return uper ? i % nu : i; }
  int wrapV(int j) const { return vper ? j % nv : j; }
  size_t point(int i, int j) const { return size_t(j) * size_t(nu) + size_t(i); }
  size_t patch(int iu, int iv) const { return size_t(iv) * size_t(nup) + size_t(iu); }
};

/// Patches along one direction of n points; throws if n does not fit.
int patchCount(bool bicubic, int n, bool periodic, int step, const char* dir, const FileLoc& loc) {
  if (!bicubic) {
    if (n < (periodic ? 1 : 2)) throw SceneError(loc, std::string("a bilinear patch mesh needs 2 points in ") + dir);
    return periodic ? n : n - 1;
  }
  if (step < 1) throw SceneError(loc, std::string("basis step in ") + dir + " must be positive");
  if (periodic) {
    if (n % step != 0 || n < step)
      throw SceneError(loc, std::string("a periodic bicubic mesh needs a multiple of the basis step (") +
                                std::to_string(step) + ") of points in " + dir + ", got " + std::to_string(n));
    return n / step;
  }
  if (n < 4 || (n - 4) % step != 0)
    throw SceneError(loc, std::string("a bicubic mesh needs 4 + k * ") + std::to_string(step) + " points in " + dir +
                              ", got " + std::to_string(n));
  return (n - 4) / step + 1;
}

MeshShape shapeOf(const PatchMeshDesc& m, const FileLoc& loc, const char* what) {
  if (m.nu < 1 || m.nv < 1 || m.nu > (1 << 20) || m.nv > (1 << 20) || double(m.nu) * m.nv > 1e8)
    throw SceneError(loc, std::string(what) + " mesh size " + std::to_string(m.nu) + " x " + std::to_string(m.nv) +
                              " is out of range");
  MeshShape sh;
  sh.nu = m.nu, sh.nv = m.nv;
  sh.uper = m.uperiodic, sh.vper = m.vperiodic;
  sh.su = m.bicubic ? m.ubasis.step : 1, sh.sv = m.bicubic ? m.vbasis.step : 1;
  sh.nup = patchCount(m.bicubic, m.nu, m.uperiodic, sh.su, "u", loc);
  sh.nvp = patchCount(m.bicubic, m.nv, m.vperiodic, sh.sv, "v", loc);
  sh.nuv = m.uperiodic ? sh.nup : sh.nup + 1, sh.nvv = m.vperiodic ? sh.nvp : sh.nvp + 1;
  return sh;
}

/// The mesh's primitive variables, their classes and sizes checked (a
/// malformed one is warned and left out).
std::vector<MeshVar> meshVars(const PatchMeshDesc& m, const MeshShape& sh, Diagnostics& diag) {
  std::vector<MeshVar> vars;
  ClassCounts n;
  n.uniform = size_t(sh.nup) * size_t(sh.nvp);
  n.varying = size_t(sh.nuv) * size_t(sh.nvv);
  n.vertex = size_t(sh.nu) * size_t(sh.nv);
  n.faceVarying = n.faceVertex = n.uniform * 4;
  for (const Param& p : m.params.items()) {
    if (p.name == "P" || p.name == "Pw" || p.name == "Pz") continue;
    if (p.name == "N") {
      diag.warn("patch N", p.loc, "\"N\" on patches is not used: normals come from the surface");
      continue;
    }
    const std::optional<CheckedVar> c = checkVar(p, n, "patch mesh", UserComps::FloatsAndTriples, diag);
    if (!c) continue;
    MeshVar v;
    v.p = &p;
    v.cls = c->cls, v.comps = c->comps;
    vars.push_back(v);
  }
  return vars;
}

/// Corner values of patch (iu, iv) for a non-vertex variable (corners 00 10
/// 01 11).
void cornerValues(const MeshVar& v, const MeshShape& sh, int iu, int iv, int comp, float c[4]) {
  const std::vector<double>& x = v.p->nums;
  for (int k = 0; k < 4; ++k) {
    size_t idx = 0;
    switch (v.cls) {
      case PClass::Constant: idx = 0; break;
      case PClass::Uniform: idx = sh.patch(iu, iv); break;
      case PClass::FaceVarying:
      case PClass::FaceVertex: idx = sh.patch(iu, iv) * 4 + size_t(k); break;
      default: {  // varying: at the patch corners
        int cu = (iu + (k & 1)) % sh.nuv, cv = (iv + (k >> 1)) % sh.nvv;
        if (!sh.uper) cu = iu + (k & 1);
        if (!sh.vper) cv = iv + (k >> 1);
        idx = size_t(cv) * size_t(sh.nuv) + size_t(cu);
      }
    }
    c[k] = float(x[idx * size_t(v.comps) + size_t(comp)]);
  }
}

/// Bilinear cell (iu, iv) as a BilinearPatch, its corners the mesh points.
std::unique_ptr<BilinearPatch> bilinearCell(const MeshShape& sh, const std::vector<V4d>& pts,
                                            const std::vector<MeshVar>& vars,
                                            const std::shared_ptr<const Attributes>& attrs, bool flip, int iu, int iv) {
  Corner c[4];
  unsigned has = 0;
  const int ci[4] = {sh.wrapU(iu), sh.wrapU(iu + 1), sh.wrapU(iu), sh.wrapU(iu + 1)};
  const int cj[4] = {sh.wrapV(iv), sh.wrapV(iv), sh.wrapV(iv + 1), sh.wrapV(iv + 1)};
  for (int k = 0; k < 4; ++k) {
    const V4d& h = pts[sh.point(ci[k], cj[k])];
    c[k].P = V3d(h.x / h.w, h.y / h.w, h.z / h.w);
    c[k].Cs = attrs->Cs, c[k].Os = attrs->Os;
  }
  std::vector<CornerVar> user;
  for (const MeshVar& v : vars) {
    float val[3][4];
    for (int comp = 0; comp < v.comps; ++comp) {
      if (v.cls == PClass::Vertex) {
        for (int k = 0; k < 4; ++k)
          val[comp][k] = float(v.p->nums[sh.point(ci[k], cj[k]) * size_t(v.comps) + size_t(comp)]);
      } else {
        cornerValues(v, sh, iu, iv, comp, val[comp]);
      }
    }
    const std::string& n = v.p->name;
    if (n == "Cs" || n == "Os") {
      for (int k = 0; k < 4; ++k) (n == "Cs" ? c[k].Cs : c[k].Os) = C3f(val[0][k], val[1][k], val[2][k]);
      has |= n == "Cs" ? BilinearPatch::kCs : BilinearPatch::kOs;
    } else if (n == "st" || n == "s" || n == "t") {
      for (int k = 0; k < 4; ++k) {
        if (n == "st") c[k].s = val[0][k], c[k].t = val[1][k];
        else (n == "s" ? c[k].s : c[k].t) = val[0][k];
      }
      has |= BilinearPatch::kST;
    } else {
      CornerVar cv;
      cv.name = n;
      cv.comps = v.comps;
      for (int k = 0; k < 4; ++k)
        for (int comp = 0; comp < v.comps; ++comp) cv.corner[k][comp] = val[comp][k];
      user.push_back(cv);
    }
  }
  const double range[4] = {double(iu) / sh.nup, double(iu + 1) / sh.nup, double(iv) / sh.nvp,
                           double(iv + 1) / sh.nvp};
  auto bp = std::make_unique<BilinearPatch>(c, has, V3f(0.f), attrs, flip);
  bp->setRange(range);
  for (auto& cv : user) bp->vars().push_back(cv);
  return bp;
}

/// Bilinear: each cell a BilinearPatch.
void makeBilinearCells(const MeshShape& sh, const std::vector<V4d>& pts, const std::vector<MeshVar>& vars,
                       const std::shared_ptr<const Attributes>& attrs, bool flip,
                       std::vector<std::unique_ptr<Surface>>& out) {
  for (int iv = 0; iv < sh.nvp; ++iv)
    for (int iu = 0; iu < sh.nup; ++iu) out.push_back(bilinearCell(sh, pts, vars, attrs, flip, iu, iv));
}

/// The Bezier control nets of a bicubic mesh's patches (points, and each
/// vertex variable's values, flat by component), row-major by patch.
struct BezierNets {
  double Cu[4][4], Cv[4][4];  ///< from each basis to Bezier form
  std::vector<std::vector<V4d>> points;
  std::vector<std::vector<std::vector<double>>> vars;  ///< [patch][variable][16 * comps]

  /// The 4x4 values of patch (iu, iv) that `get(i, j)` gives, through the
  /// bases.
  template <class T, class Get>
  std::vector<T> net(const MeshShape& sh, Get get, T zero, int iu, int iv) const {
    T G[4][4], tmp[4][4], B[4][4];
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 4; ++i) G[j][i] = get(sh.wrapU(iu * sh.su + i), sh.wrapV(iv * sh.sv + j));
    for (int j = 0; j < 4; ++j)  // along u: tmp[j][i] = sum_k Cu[i][k] G[j][k]
      for (int i = 0; i < 4; ++i) {
        T acc = zero;
        for (int k = 0; k < 4; ++k) acc = acc + G[j][k] * Cu[i][k];
        tmp[j][i] = acc;
      }
    for (int j = 0; j < 4; ++j)  // along v
      for (int i = 0; i < 4; ++i) {
        T acc = zero;
        for (int k = 0; k < 4; ++k) acc = acc + tmp[k][i] * Cv[j][k];
        B[j][i] = acc;
      }
    std::vector<T> out(16);
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 4; ++i) out[size_t(j) * 4 + size_t(i)] = B[j][i];
    return out;
  }

  /// Control value (i, j) of patch `from` onto (ti, tj) of patch `to`, for
  /// the points and every variable.
  void copy(const std::vector<MeshVar>& vs, size_t from, int i, int j, size_t to, int ti, int tj) {
    const size_t f = size_t(j) * 4 + size_t(i), t = size_t(tj) * 4 + size_t(ti);
    points[to][t] = points[from][f];
    for (size_t q = 0; q < vs.size(); ++q)
      for (int c = 0; c < vs[q].comps; ++c)
        vars[to][q][t * size_t(vs[q].comps) + size_t(c)] = vars[from][q][f * size_t(vs[q].comps) + size_t(c)];
  }
};

BezierNets bezierNets(const PatchMeshDesc& m, const MeshShape& sh, const std::vector<V4d>& pts, int pcomps,
                      const std::vector<MeshVar>& vars) {
  BezierNets b;
  toBezier(m.ubasis, b.Cu);
  toBezier(m.vbasis, b.Cv);
  b.points.resize(size_t(sh.nup) * size_t(sh.nvp));
  b.vars.resize(b.points.size());
  for (int iv = 0; iv < sh.nvp; ++iv)
    for (int iu = 0; iu < sh.nup; ++iu) {
      auto& net = b.points[sh.patch(iu, iv)];
      net = b.net(sh, [&](int i, int j) { return pts[sh.point(i, j)]; }, V4d(0, 0, 0, 0), iu, iv);
      // Non-rational points stay points: bases that are not a partition of
      // unity (hermite's tangents, power) must not turn w into a weight.
      if (pcomps != 4)
        for (V4d& q : net) q.w = 1;
      auto& vn = b.vars[sh.patch(iu, iv)];
      for (const MeshVar& v : vars) {
        std::vector<double> flat(16 * size_t(v.comps));
        if (v.cls == PClass::Vertex)
          for (int c = 0; c < v.comps; ++c) {
            auto one = b.net(
                sh, [&](int i, int j) { return v.p->nums[sh.point(i, j) * size_t(v.comps) + size_t(c)]; }, 0.0, iu, iv);
            for (size_t k = 0; k < 16; ++k) flat[k * size_t(v.comps) + size_t(c)] = one[k];
          }
        vn.push_back(std::move(flat));
      }
    }
  // Shared boundary rows made bit-identical: copied from the neighbour
  // before, in u and in v, and across the seam of a periodic direction.
  for (int iv = 0; iv < sh.nvp; ++iv)
    for (int iu = 0; iu < sh.nup; ++iu) {
      if (iu > 0)
        for (int j = 0; j < 4; ++j) b.copy(vars, sh.patch(iu - 1, iv), 3, j, sh.patch(iu, iv), 0, j);
      if (iv > 0)
        for (int i = 0; i < 4; ++i) b.copy(vars, sh.patch(iu, iv - 1), i, 3, sh.patch(iu, iv), i, 0);
    }
  if (sh.uper && sh.nup > 1)
    for (int iv = 0; iv < sh.nvp; ++iv)
      for (int j = 0; j < 4; ++j) b.copy(vars, sh.patch(0, iv), 0, j, sh.patch(sh.nup - 1, iv), 3, j);
  if (sh.vper && sh.nvp > 1)
    for (int iu = 0; iu < sh.nup; ++iu)
      for (int i = 0; i < 4; ++i) b.copy(vars, sh.patch(iu, 0), i, 0, sh.patch(iu, sh.nvp - 1), i, 3);
  return b;
}

/// Gives patch (iu, iv) its variables: vertex ones as Bezier nets, the
/// others by their corners.
void attachVars(BezierPatch& bp, const MeshShape& sh, const std::vector<MeshVar>& vars,
                const std::vector<std::vector<double>>& nets, int iu, int iv) {
  for (size_t q = 0; q < vars.size(); ++q) {
    const MeshVar& v = vars[q];
    const std::string& n = v.p->name;
    if (v.cls == PClass::Vertex) {
      if (n == "st") {
        VertexNet s{"s", 1, {}}, t{"t", 1, {}};
        for (size_t i = 0; i < 16; ++i) s.values.push_back(nets[q][i * 2]), t.values.push_back(nets[q][i * 2 + 1]);
        bp.nets().push_back(std::move(s));
        bp.nets().push_back(std::move(t));
      } else {
        bp.nets().push_back(VertexNet{n, v.comps, nets[q]});
      }
      continue;
    }
    float val[3][4];
    for (int comp = 0; comp < v.comps; ++comp) cornerValues(v, sh, iu, iv, comp, val[comp]);
    auto corner = [&](const std::string& name, int comps, int first) {
      CornerVar cv;
      cv.name = name;
      cv.comps = comps;
      for (int kk = 0; kk < 4; ++kk)
        for (int c = 0; c < comps; ++c) cv.corner[kk][c] = val[first + c][kk];
      return cv;
    };
    if (n == "st") {
      bp.cornerStd().push_back(corner("s", 1, 0));
      bp.cornerStd().push_back(corner("t", 1, 1));
    } else if (isStd(n)) {
      bp.cornerStd().push_back(corner(n, v.comps, 0));
    } else {
      bp.vars().push_back(corner(n, v.comps, 0));
    }
  }
}

/// Bicubic: each patch's 4x4 points through its basis to Bezier form, the
/// patches linked as neighbours.
/// Patch k (row-major) of a bicubic mesh from its net, with its variables:
/// its neighbours are told after (linkMesh or applyLinks).
std::unique_ptr<BezierPatch> bicubicPatch(const MeshShape& sh, const BezierNets& b, const std::vector<MeshVar>& vars,
                                          const std::shared_ptr<const Attributes>& attrs, bool flip, size_t k) {
  const int iu = int(k % size_t(sh.nup)), iv = int(k / size_t(sh.nup));
  const double range[4] = {double(iu) / sh.nup, double(iu + 1) / sh.nup, double(iv) / sh.nvp,
                           double(iv + 1) / sh.nvp};
  auto bp = std::make_unique<BezierPatch>(3, 3, b.points[k], range, attrs, flip);
  bp->setOrder(int(k));
  attachVars(*bp, sh, vars, b.vars[k], iu, iv);
  return bp;
}

void makeBicubicPatches(const PatchMeshDesc& m, const MeshShape& sh, const std::vector<V4d>& pts, int pcomps,
                        const std::vector<MeshVar>& vars, const std::shared_ptr<const Attributes>& attrs, bool flip,
                        std::vector<std::unique_ptr<Surface>>& out) {
  BezierNets b = bezierNets(m, sh, pts, pcomps, vars);
  std::vector<BezierPatch*> made(b.points.size());
  for (size_t k = 0; k < made.size(); ++k) {
    auto bp = bicubicPatch(sh, b, vars, attrs, flip, k);
    made[k] = bp.get();
    out.push_back(std::move(bp));
  }
  linkMesh(made, sh.nup, sh.nvp, m.uperiodic, m.vperiodic);
}

}  // namespace

namespace {

/// A patch mesh checked, its points in camera space (homogeneous) and its
/// variables sized.
struct PreparedMesh {
  MeshShape sh;
  int pcomps = 3;
  std::vector<MeshVar> vars;
  std::vector<V4d> pts;
};

PreparedMesh prepare(const PatchMeshDesc& m, const M44d& toCamera, const FileLoc& loc, Diagnostics& diag) {
  const char* what = m.bicubic ? "bicubic patch" : "bilinear patch";
  PreparedMesh r;
  r.sh = shapeOf(m, loc, what);
  const Param* P = positions(m.params, r.pcomps, loc, what);
  const size_t npts = size_t(m.nu) * size_t(m.nv);
  if (P->nums.size() != npts * size_t(r.pcomps))
    throw SceneError(P->loc, std::string("\"") + P->name + "\" needs " + std::to_string(npts * size_t(r.pcomps)) +
                                 " values for " + std::to_string(m.nu) + " x " + std::to_string(m.nv) + " points, got " +
                                 std::to_string(P->nums.size()));
  r.vars = meshVars(m, r.sh, diag);
  r.pts.resize(npts);
  for (size_t i = 0; i < npts; ++i) r.pts[i] = homogeneous(*P, i, r.pcomps, m.nu, m.nv, toCamera);
  return r;
}

/// A large bilinear patch mesh held once (its request, camera-space points
/// and checked variables), its cells made into BilinearPatches where
/// buckets need them, in the Morton order of their first corners.
class BilinearCells final : public FaceSource {
 public:
  BilinearCells(PatchMeshDesc m, const M44d& toCamera, std::shared_ptr<const Attributes> attrs, bool flip,
                const FileLoc& loc, Diagnostics& diag)
      : desc_(std::move(m)), attrs_(std::move(attrs)), flip_(flip) {
    mesh_ = prepare(desc_, toCamera, loc, diag);  // (its variables point into desc_'s parameters)
    const MeshShape& sh = mesh_.sh;
    Imath::Box3d box;
    for (const V4d& h : mesh_.pts) box.extendBy(V3d(h.x / h.w, h.y / h.w, h.z / h.w));
    std::vector<V3d> first(size_t(sh.nup) * size_t(sh.nvp));
    for (size_t k = 0; k < first.size(); ++k) {
      const V4d& h = mesh_.pts[sh.point(int(k % size_t(sh.nup)), int(k / size_t(sh.nup)))];
      first[k] = V3d(h.x / h.w, h.y / h.w, h.z / h.w);
    }
    order_ = mortonOrder(first, box);
    boxBlocks();
  }
  size_t size() const override { return order_.size(); }
  const Attributes& attributes() const override { return *attrs_; }
  void make(size_t i0, size_t i1, Diagnostics&, std::vector<std::unique_ptr<Surface>>& out) const override {
    const size_t nup = size_t(mesh_.sh.nup);
    for (size_t i = i0; i < i1; ++i)
      out.push_back(bilinearCell(mesh_.sh, mesh_.pts, mesh_.vars, attrs_, flip_, int(order_[i] % nup), int(order_[i] / nup)));
  }

 private:
  Box3f piecesBound(size_t i0, size_t i1) const override {
    // A cell's corners (BilinearPatch's own bound, before its rounding pad).
    const MeshShape& sh = mesh_.sh;
    Box3f b;
    for (size_t i = i0; i < i1; ++i) {
      const int iu = int(order_[i] % size_t(sh.nup)), iv = int(order_[i] / size_t(sh.nup));
      for (int k = 0; k < 4; ++k) {
        const V4d& h = mesh_.pts[sh.point(sh.wrapU(iu + (k & 1)), sh.wrapV(iv + (k >> 1)))];
        b.extendBy(V3f(V3d(h.x / h.w, h.y / h.w, h.z / h.w)));
      }
    }
    return b;
  }
  PatchMeshDesc desc_;
  PreparedMesh mesh_;
  std::shared_ptr<const Attributes> attrs_;
  bool flip_;
  std::vector<uint32_t> order_;
};

/// A large bicubic patch mesh held once: its patches' Bezier nets (made
/// together, their shared rows copied in mesh order) and who shares each
/// side and corner, its patches made where buckets need them, in the Morton
/// order of their first corners, pointing into the nets for their
/// neighbours' normals.
class BicubicPatches final : public FaceSource, public std::enable_shared_from_this<BicubicPatches> {
 public:
  BicubicPatches(PatchMeshDesc m, const M44d& toCamera, std::shared_ptr<const Attributes> attrs, bool flip,
                 const FileLoc& loc, Diagnostics& diag)
      : desc_(std::move(m)), attrs_(std::move(attrs)), flip_(flip) {
    mesh_ = prepare(desc_, toCamera, loc, diag);  // (its variables point into desc_'s parameters)
    nets_ = bezierNets(desc_, mesh_.sh, mesh_.pts, mesh_.pcomps, mesh_.vars);
    std::vector<V4d>().swap(mesh_.pts);
    for (const auto& n : nets_.points) netPtrs_.push_back(n.data());
    const MeshShape& sh = mesh_.sh;
    links_ = linkNets(netPtrs_, 3, 3, sh.nup, sh.nvp, desc_.uperiodic, desc_.vperiodic);
    order_ = netsOrder(nets_.points);
    boxBlocks();
  }
  size_t size() const override { return order_.size(); }
  const Attributes& attributes() const override { return *attrs_; }
  void make(size_t i0, size_t i1, Diagnostics&, std::vector<std::unique_ptr<Surface>>& out) const override {
    for (size_t i = i0; i < i1; ++i) {
      auto bp = bicubicPatch(mesh_.sh, nets_, mesh_.vars, attrs_, flip_, order_[i]);
      applyLinks(*bp, order_[i], links_, netPtrs_);
      bp->keep(shared_from_this());
      out.push_back(std::move(bp));
    }
  }

 private:
  Box3f piecesBound(size_t i0, size_t i1) const override {
    // Each patch's own bound (its net's hull where the weights are positive).
    Box3f b;
    for (size_t i = i0; i < i1; ++i) {
      const BezierPatch bp(3, 3, nets_.points[order_[i]], kWhole, attrs_, flip_);
      b.extendBy(bp.bound(0, 1, 0, 1));
    }
    return b;
  }
  static constexpr double kWhole[4] = {0, 1, 0, 1};
  PatchMeshDesc desc_;
  PreparedMesh mesh_;
  BezierNets nets_;
  std::vector<const V4d*> netPtrs_;
  MeshLinks links_;
  std::shared_ptr<const Attributes> attrs_;
  bool flip_;
  std::vector<uint32_t> order_;
};

}  // namespace

void makePatchMesh(const PatchMeshDesc& m, const M44d& toCamera, std::shared_ptr<const Attributes> attrs,
                   bool flip, const FileLoc& loc, Diagnostics& diag, std::vector<std::unique_ptr<Surface>>& out) {
  const PreparedMesh pm = prepare(m, toCamera, loc, diag);
  if (m.bicubic) makeBicubicPatches(m, pm.sh, pm.pts, pm.pcomps, pm.vars, attrs, flip, out);
  else makeBilinearCells(pm.sh, pm.pts, pm.vars, attrs, flip, out);
}

std::shared_ptr<const FaceSource> makePatchMeshFaces(PatchMeshDesc&& m, const M44d& toCamera,
                                                     std::shared_ptr<const Attributes> attrs, bool flip,
                                                     const FileLoc& loc, Diagnostics& diag, size_t atLeast) {
  const MeshShape sh = shapeOf(m, loc, m.bicubic ? "bicubic patch" : "bilinear patch");
  if (size_t(sh.nup) * size_t(sh.nvp) <= atLeast) return nullptr;
  if (m.bicubic) return std::make_shared<const BicubicPatches>(std::move(m), toCamera, std::move(attrs), flip, loc, diag);
  return std::make_shared<const BilinearCells>(std::move(m), toCamera, std::move(attrs), flip, loc, diag);
}

}  // namespace spangle
