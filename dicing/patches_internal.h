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
/// Tells the patches of an nup x nvp mesh (row-major) their neighbours and
/// the owner of each shared corner (the first patch touching it), wrapping
/// where the mesh is periodic.
void linkMesh(const std::vector<BezierPatch*>& p, int nup, int nvp, bool uper, bool vper);

}  // namespace spangle::patch_detail
