#pragma once
/// \file
/// Polygons: convex quads become bilinear patches, other convex faces fans of
/// triangles, and concave or holed faces are triangulated (ear clipping,
/// holes bridged into the outline), every corner keeping its primitive
/// variables. A triangle is a bilinear patch whose 01 and 11 corners meet.
/// Corners are kept in double: RIB numbers stay double until camera space.

#include "core/error.h"
#include "core/params.h"
#include "dicing/face_source.h"
#include "dicing/surface.h"

#include <memory>
#include <vector>

namespace spangle {

class Diagnostics;

/// Vertex data a polygon corner carries.
struct Corner {
  V3d P;
  V3f N{0.f};
  C3f Cs{1.f}, Os{1.f};
  float s = 0, t = 0;
};

/// A bilinear patch with corners 00, 10, 01, 11 (camera space). Every side
/// is evaluated from its two corners in the order of their positions, so a
/// face sharing the side gets the same bits.
class BilinearPatch final : public Surface {
 public:
  enum Has : unsigned { kN = 1, kCs = 2, kOs = 4, kST = 8 };
  BilinearPatch(const Corner c[4], unsigned has, const V3f& faceNormal, std::shared_ptr<const Attributes> attrs,
                bool flipNormals);
  const char* typeName() const override { return "polygon"; }
  void eval(double u, double v, V3f& P, V3f& dPdu, V3f& dPdv) const override;
  /// The box of the sub-rectangle's four corners (a bilinear patch over a
  /// parameter rectangle is bilinear again, in the hull of its corners).
  Box3f bound(double u0, double u1, double v0, double v1) const override;
  void fillVariables(Grid& g) const override;
  bool straightEdged() const override { return true; }
  bool sideReversed(int s) const override { return reversed_[s]; }
  V3f sidePoint(int s, double t, V3f* N = nullptr) const override;
  bool sharedSide(int s) const override { return true; }
  void sideVertex(int s, double t, Grid& g, size_t k) const override;
  const Corner& corner(int i) const { return c_[i]; }
  /// The patch's part (u0, u1, v0, v1) of its mesh's parameters: what
  /// shaders see as u and v, and s, t by default (bilinear patch meshes).
  void setRange(const double r[4]) {
    for (int k = 0; k < 4; ++k) range_[k] = r[k];
    hasRange_ = true;
  }

 private:
  Corner c_[4];
  unsigned has_;
  double range_[4] = {0, 1, 0, 1};
  bool hasRange_ = false;
  V3f faceNormal_;  // oriented, unit; zero if the face is not planar
  bool reversed_[4];
};

/// The RIB polygon requests, resolved into surfaces.
struct PolygonMesh {
  std::vector<int> loopsPerFace;  ///< 1 for Polygon/PointsPolygons
  std::vector<int> vertsPerLoop;
  std::vector<int> indices;       ///< into P
  ParamList params;               ///< "P" (required), "N", "Cs", "Os", "st", "s", "t", user variables
};

/// Validates the mesh (index ranges, primitive variable sizes) and appends
/// one surface per quad or triangle. Throws SceneError at `loc`.
void makePolygons(const PolygonMesh& mesh, const M44d& objectToCamera, std::shared_ptr<const Attributes> attrs,
                  bool flipNormals, const FileLoc& loc, Diagnostics& diag,
                  std::vector<std::unique_ptr<Surface>>& out);

/// A polygon mesh in its own space, checked as makePolygons checks it, with
/// each face's first loop and corner and the faces in the Morton order of
/// their first corners (a run of that order is a region of the mesh): what
/// does not depend on where the mesh is drawn, so every instance of an
/// object shares it.
struct PolygonShape {
  PolygonShape(PolygonMesh mesh, const FileLoc& loc, Diagnostics& diag);
  /// Shapes made so far in this process (instances share one).
  static int64_t made();
  PolygonMesh mesh;
  int nP = 0;
  size_t corners = 0;
  std::vector<uint32_t> order, loop0, corner0;
};

/// A polygon mesh whose faces are made only where a bucket needs them
/// (issue 24): its shape held once (and shared by an object's instances),
/// here with where it is drawn: its transform, attributes and the
/// camera-space box of every block of its faces.
class PolygonFaces final : public FaceSource {
 public:
  PolygonFaces(std::shared_ptr<const PolygonShape> shape, const M44d& objectToCamera,
               std::shared_ptr<const Attributes> attrs, bool flipNormals, const FileLoc& loc);
  size_t size() const override { return shape_->order.size(); }
  const Attributes& attributes() const override { return *attrs_; }
  /// Appends the surfaces of faces [i0, i1), as makePolygons makes them.
  void make(size_t i0, size_t i1, Diagnostics& diag, std::vector<std::unique_ptr<Surface>>& out) const override;

 private:
  /// The camera-space box of the corners of faces [i0, i1) of that order.
  Box3f piecesBound(size_t i0, size_t i1) const override;
  std::shared_ptr<const PolygonShape> shape_;
  M44d toCamera_, invT_;
  std::shared_ptr<const Attributes> attrs_;
  bool flip_;
  FileLoc loc_;
};

/// Triangulates a simple polygon with holes given in 2D (the outline first,
/// then the holes, any orientation). Returns corner indices into the
/// concatenated loops, three per triangle, counter-clockwise. Degenerate
/// input gives fewer triangles, never a crash.
std::vector<int> triangulate(const std::vector<std::vector<Imath::V2d>>& loops);

}  // namespace spangle
