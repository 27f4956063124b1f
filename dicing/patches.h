#pragma once
/// \file
/// Patches: Patch and PatchMesh ("bilinear", "bicubic" with any Basis and
/// step, "periodic" or "nonperiodic" in u and v) and NuPatch (NURBS of any
/// order, rational, with knot multiplicities and u/v min/max ranges). Every
/// bicubic patch and every NURBS span becomes a rational Bezier patch of its
/// degree in camera space; bilinear ones are BilinearPatch (polygons.h).
///
/// Crack-free: a side of a Bezier patch depends only on its boundary row of
/// control points, and is evaluated from that row in the order of its end
/// points' positions. Neighbours in a mesh are given bit-identical boundary
/// rows (the row is computed once and copied), separate Bezier patches that
/// share control points have them from the RIB, so both sides of a shared
/// edge produce the same bits.

#include "core/error.h"
#include "core/params.h"
#include "dicing/surface.h"

#include <Imath/ImathVec.h>

#include <memory>
#include <vector>

namespace spangle {

class Diagnostics;
class FaceSource;
using V4d = Imath::V4d;

/// A primitive variable given at a patch's control points: interpolated
/// with the patch's own Bernstein basis (RenderMan's "vertex" class).
struct VertexNet {
  std::string name;
  int comps = 1;
  std::vector<double> values;  ///< (degU+1) * (degV+1) * comps, u fastest, Bezier form
};

class BezierPatch final : public Surface {
 public:
  /// `cp`: (degU+1) x (degV+1) homogeneous camera-space control points, u
  /// fastest. `range`: the patch's part of its mesh's parameters (u0, u1,
  /// v0, v1), which is what shaders see as u and v (and s, t by default).
  BezierPatch(int degU, int degV, std::vector<V4d> cp, const double range[4], std::shared_ptr<const Attributes> attrs,
              bool flipNormals);
  const char* typeName() const override { return "patch"; }
  void eval(double u, double v, V3f& P, V3f& dPdu, V3f& dPdv) const override;
  Box3f bound(double u0, double u1, double v0, double v1) const override;
  void fillVariables(Grid& g) const override;
  bool sideReversed(int s) const override { return reversed_[s]; }
  V3f sidePoint(int s, double t, V3f* N = nullptr) const override;
  bool sharedSide(int s) const override { return true; }
  void sideVertex(int s, double t, Grid& g, size_t k) const override;

  /// Neighbours in a mesh, so that shared vertices get one normal (the one
  /// displacement moves them along): across side s lies the side
  /// `otherSide` of the patch of control net `otherNet` (the same degrees),
  /// whose canonical direction there is `otherReversed`; the side's
  /// normals come from whichever of the two is first in the mesh
  /// (`order`). Corner c's normal comes from the patch of net `ownerNet` at
  /// its (u, v). The nets are the neighbours' own (or the mesh's shared
  /// copy of them) and outlive this patch.
  void setOrder(int k) { order_ = k; }
  int order() const { return order_; }
  void setNeighbour(int s, const V4d* otherNet, int otherOrder, int otherSide, bool otherReversed) {
    link_[s] = {otherNet, otherOrder, otherSide, otherReversed};
  }
  void setCornerOwner(int c, const V4d* ownerNet, double u, double v) { corner_[c] = {ownerNet, u, v}; }
  /// Keeps what the neighbours' nets belong to alive as long as this patch.
  void keep(std::shared_ptr<const void> owner) { keep_ = std::move(owner); }
  /// The unit normal at (u, v) (zero where the derivatives degenerate).
  V3f unitNormal(double u, double v) const;

  /// Primitive variables: "vertex" nets (Cs, Os, s, t and user ones by
  /// name) and "varying"/"uniform"/"constant" corner values (user ones go to
  /// vars(); Cs, Os, s, t here).
  std::vector<VertexNet>& nets() { return nets_; }
  std::vector<CornerVar>& cornerStd() { return cornerStd_; }
  int degreeU() const { return degU_; }
  int degreeV() const { return degV_; }
  const std::vector<V4d>& controlPoints() const { return cp_; }
  /// Homogeneous point and partial derivatives at (u, v) (for tests).
  void evalHomogeneous(double u, double v, V4d& S, V4d& Su, V4d& Sv) const;

 private:
  /// The boundary row of side s in canonical order.
  void sideRow(int s, std::vector<V4d>& row) const;
  double netValue(const VertexNet& n, int c, double u, double v) const;
  double sideNetValue(const VertexNet& n, int c, int s, double t) const;
  int degU_, degV_;
  std::vector<V4d> cp_;
  double range_[4];
  bool reversed_[4];
  bool rational_ = false;
  std::vector<VertexNet> nets_;
  std::vector<CornerVar> cornerStd_;
  int order_ = 0;
  struct Link {
    const V4d* net = nullptr;
    int order = 0, side = -1;
    bool reversed = false;
  } link_[4];
  struct CornerOwner {
    const V4d* net = nullptr;
    double u = 0, v = 0;
  } corner_[4];
  std::shared_ptr<const void> keep_;
};

/// The basis of a bicubic patch: RenderMan's matrix M with P(u) =
/// [u^3 u^2 u 1] M G, and the step between patches of a mesh.
struct PatchBasis {
  double m[16];
  int step = 3;
};
/// bezier, b-spline, catmull-rom, hermite or power; nullopt if unknown.
bool basisFromName(const std::string& name, PatchBasis& out);

/// A Patch or PatchMesh request, resolved.
struct PatchMeshDesc {
  bool bicubic = true;
  int nu = 4, nv = 4;
  bool uperiodic = false, vperiodic = false;
  PatchBasis ubasis, vbasis;
  ParamList params;  ///< P / Pw / Pz and primitive variables
};
/// Validates and appends one surface per patch. Throws SceneError at loc.
void makePatchMesh(const PatchMeshDesc& mesh, const M44d& toCamera, std::shared_ptr<const Attributes> attrs,
                   bool flipNormals, const FileLoc& loc, Diagnostics& diag, std::vector<std::unique_ptr<Surface>>& out);
/// The same mesh held once, its patches made where buckets need them (the
/// scene keeps runs of them); null, and nothing checked, if it has at
/// most `atLeast` patches (then `mesh` is left as it was, for
/// makePatchMesh).
std::shared_ptr<const FaceSource> makePatchMeshFaces(PatchMeshDesc&& mesh, const M44d& toCamera,
                                                     std::shared_ptr<const Attributes> attrs, bool flipNormals,
                                                     const FileLoc& loc, Diagnostics& diag, size_t atLeast);

/// A NuPatch request.
struct NuPatchDesc {
  int nu = 0, uorder = 0, nv = 0, vorder = 0;
  std::vector<double> uknot, vknot;
  double umin = 0, umax = 1, vmin = 0, vmax = 1;
  ParamList params;
};
/// Validates, converts every knot span inside the ranges to a rational
/// Bezier patch, and appends them. Throws SceneError at loc.
void makeNuPatch(const NuPatchDesc& nurb, const M44d& toCamera, std::shared_ptr<const Attributes> attrs,
                 bool flipNormals, const FileLoc& loc, Diagnostics& diag, std::vector<std::unique_ptr<Surface>>& out);
/// The same NuPatch held once, its spans made where buckets need them (the
/// scene keeps runs of them); null, and nothing checked, if it has at most
/// `atLeast` spans (made at once: makeNuPatch) or nothing in range.
std::shared_ptr<const FaceSource> makeNuPatchFaces(const NuPatchDesc& nurb, const M44d& toCamera,
                                                   std::shared_ptr<const Attributes> attrs, bool flipNormals,
                                                   const FileLoc& loc, Diagnostics& diag, size_t atLeast);

}  // namespace spangle
