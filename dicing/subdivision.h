#pragma once
/// \file
/// SubdivisionMesh through OpenSubdiv: the topology refiner (Far) with the
/// mesh's tags (crease, corner, hole, interpolateboundary,
/// facevaryinginterpolateboundary, facevaryingpropagatecorners), and the
/// limit surface of each face evaluated by Bfr (P, dPdu, dPdv and every
/// primitive variable: vertex, varying, facevarying, uniform, constant).
///
/// Every face is cut into quadrilateral sub-faces, one per corner (corner
/// vertex, edge midpoint, face centre, previous edge midpoint), quads and
/// n-gons alike, so every base edge is split at its midpoint on both of its
/// faces. Each sub-face is a Surface over [0,1]^2. A side shared by two
/// sub-faces is evaluated by one of them (the lower index, its owner) at the
/// side's canonical parameter, and corners come from one table, so
/// neighbours agree on every bit of their shared edges.

#include "core/error.h"
#include "core/params.h"
#include "dicing/surface.h"

#include <memory>
#include <string>
#include <vector>

namespace spangle {

class Diagnostics;
class FaceSource;

struct SubdivMeshDesc {
  std::string scheme;  ///< "catmull-clark", "loop" or "bilinear"
  std::vector<int> nverts, verts;
  std::vector<std::string> tags;
  std::vector<int> nargs, intargs;
  std::vector<double> floatargs;
  std::vector<std::string> stringargs;
  ParamList params;
};

/// Validates the mesh (indices, face sizes, manifold edges, tags) and appends
/// one surface per sub-face. Throws SceneError at `loc` on malformed input.
void makeSubdivisionMesh(const SubdivMeshDesc& mesh, const M44d& toCamera, std::shared_ptr<const Attributes> attrs,
                         bool flipNormals, const FileLoc& loc, Diagnostics& diag,
                         std::vector<std::unique_ptr<Surface>>& out);

/// The same mesh's sub-faces held once, made into surfaces where buckets
/// need them (a large mesh: the scene keeps runs of them).
std::shared_ptr<const FaceSource> makeSubdivisionFaces(const SubdivMeshDesc& mesh, const M44d& toCamera,
                                                       std::shared_ptr<const Attributes> attrs, bool flipNormals,
                                                       const FileLoc& loc, Diagnostics& diag);

/// How many faces of the mesh that `s` belongs to have had their limit
/// surfaces made (they are made when first evaluated); 0 for other surfaces.
int limitSurfacesMade(const Surface& s);

/// Uniform refinement of the mesh to `level` with OpenSubdiv, positions
/// only, in object space (tests: against the OpenSubdiv regression
/// baselines).
std::vector<V3d> refineUniform(const SubdivMeshDesc& mesh, int level, const FileLoc& loc);

}  // namespace spangle
