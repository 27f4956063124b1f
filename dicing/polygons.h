#pragma once
/// \file
/// Polygons: convex faces become bilinear patches (quads) or fans of
/// collapsed-corner patches (triangles); concave and holed faces become a
/// plane rectangle trimmed per sample by the even-odd rule.

#include "core/error.h"
#include "core/params.h"
#include "dicing/surface.h"

#include <memory>
#include <vector>

namespace spangle {

class Diagnostics;

/// Vertex data a polygon corner carries.
struct Corner {
  V3f P;
  V3f N;
  C3f Cs, Os;
  float s = 0, t = 0;
};

/// A bilinear patch with corners 00, 10, 01, 11 (camera space).
class BilinearPatch final : public Surface {
 public:
  enum Has : unsigned { kN = 1, kCs = 2, kOs = 4, kST = 8 };
  BilinearPatch(const Corner c[4], unsigned has, const V3f& faceNormal,
                std::shared_ptr<const Attributes> attrs, bool flipNormals);
  const char* typeName() const override { return "polygon"; }
  void eval(float u, float v, V3f& P, V3f& dPdu, V3f& dPdv) const override;
  void fillVariables(Grid& g) const override;
  bool planar() const override { return true; }
  bool stitchEdges() const override { return true; }
  void edgeEnds(int e, V3f& a, V3f& b) const override;
  const Corner& corner(int i) const { return c_[i]; }

 private:
  Corner c_[4];
  unsigned has_;
  V3f faceNormal_;  // oriented, unit; zero if the face is not planar
};

/// A planar polygon with any number of loops, filled by the even-odd rule.
class TrimmedPolygon final : public Surface, private Trim {
 public:
  /// `loops` are camera-space vertex loops (first the outline, then holes).
  TrimmedPolygon(const std::vector<std::vector<V3f>>& loops, const V3f& normal, const C3f& Cs, const C3f& Os,
                 std::shared_ptr<const Attributes> attrs, bool flipNormals);
  const char* typeName() const override { return "polygon"; }
  void eval(float u, float v, V3f& P, V3f& dPdu, V3f& dPdv) const override;
  void fillVariables(Grid& g) const override;
  const Trim* trim() const override { return this; }
  bool planar() const override { return true; }
  bool inside(float u, float v) const override;
  /// The plane: P = origin + (x0 + u*w) e1 + (y0 + v*h) e2.
  void plane(V3f& origin, V3f& e1, V3f& e2, float& x0, float& y0, float& w, float& h) const {
    origin = origin_, e1 = e1_, e2 = e2_, x0 = x0_, y0 = y0_, w = w_, h = h_;
  }

 private:
  V3f origin_, e1_, e2_;  // P = origin + (x0 + u*w) e1 + (y0 + v*h) e2
  float x0_, y0_, w_, h_;
  std::vector<V2f> edgesA_, edgesB_;  // 2D edges in plane coordinates
  V3f normal_;
  C3f Cs_, Os_;
};

/// The RIB polygon requests, resolved into surfaces.
struct PolygonMesh {
  std::vector<int> loopsPerFace;  ///< 1 for Polygon/PointsPolygons
  std::vector<int> vertsPerLoop;
  std::vector<int> indices;       ///< into P
  ParamList params;               ///< "P" (required), "N", "Cs", "Os", "st", "s", "t"
};

/// Validates the mesh (index ranges, primitive variable sizes) and appends
/// one surface per convex piece or trimmed face. Throws SceneError at `loc`.
void makePolygons(const PolygonMesh& mesh, const M44d& objectToCamera, std::shared_ptr<const Attributes> attrs,
                  bool flipNormals, const FileLoc& loc, Diagnostics& diag,
                  std::vector<std::unique_ptr<Surface>>& out);

}  // namespace spangle
