#pragma once
// What the patch files share (patches.cpp: the Bezier patch and NuPatch;
// patch_mesh.cpp: PatchMesh). Not for use outside dicing/.

#include "core/params.h"
#include "dicing/patches.h"

#include <string>
#include <vector>

namespace spangle::patch_detail {

/// A standard variable (Cs, Os, s, t: standardComponents), not a user one.
bool isStd(const std::string& n);
/// Point i of "P" (comps 3), "Pw" (4) or "Pz" (1, on an nu x nv lattice
/// over the unit square) as a homogeneous point through `m`.
V4d homogeneous(const Param& P, size_t i, int comps, int nu, int nv, const M44d& m);
/// Which points of the mesh: "P", "Pw" or "Pz", and their component count.
/// Throws SceneError at `loc` naming `what` if there are none.
const Param* positions(const ParamList& pl, int& comps, const FileLoc& loc, const char* what);
/// A Bezier patch's net (degU + 1) x (degV + 1), u fastest: which of its
/// sides run against their canonical direction (from the smaller end
/// point), its side rows in that direction, its unit normal at (u, v) as
/// BezierPatch::unitNormal computes it (the same bits).
void netReversed(const V4d* cp, int degU, int degV, bool reversed[4]);
void netSideRow(const V4d* cp, int degU, int degV, const bool reversed[4], int s, std::vector<V4d>& row);
V3f netUnitNormal(const V4d* cp, int degU, int degV, double u, double v);

/// Patches 0 .. n-1 in the Morton order of their nets' first corners
/// (FaceSource runs of them are regions).
std::vector<uint32_t> netsOrder(const std::vector<std::vector<V4d>>& nets);

/// Who an nup x nvp mesh's patches (row-major, nets of one degree) share
/// their sides and corners with: across side s the patch and side whose
/// row is the same points (a knot of full multiplicity disconnects), and
/// each corner's owner (the first patch touching the same point, and the
/// corner's (u, v) there), wrapping where the mesh is periodic.
struct MeshLinks {
  struct Side {
    int other = -1, side = -1;
  };
  struct Corner {
    int owner = -1;
    double u = 0, v = 0;
  };
  std::vector<Side> sides;      ///< 4 a patch
  std::vector<Corner> corners;  ///< 4 a patch
  std::vector<uint8_t> reversed;  ///< 4 a patch: netReversed
};
MeshLinks linkNets(const std::vector<const V4d*>& nets, int degU, int degV, int nup, int nvp, bool uper, bool vper);
/// Patch k of the mesh told its neighbours and corner owners (nets[i]:
/// patch i's net, which must outlive it).
void applyLinks(BezierPatch& p, size_t k, const MeshLinks& links, const std::vector<const V4d*>& nets);
/// linkNets and applyLinks for patches made together (their own nets).
void linkMesh(const std::vector<BezierPatch*>& p, int nup, int nvp, bool uper, bool vper);

}  // namespace spangle::patch_detail
