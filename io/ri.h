#pragma once
/// \file
/// A small C++ API that mirrors the RenderMan Interface. The RIB reader calls
/// it; tests and benchmarks can build scenes with it directly. It keeps the
/// graphics state (attribute and transform stacks, options), makes surfaces
/// in camera space, binds shaders, and hands each finished frame (at
/// WorldEnd) to a callback.

#include "core/attributes.h"
#include "core/error.h"
#include "core/params.h"
#include "io/scene.h"
#include "dicing/quadrics.h"
#include "shading/shader.h"

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace spangle {

class PluginRegistry;

/// What the user allows a scene to do and how strict to be.
struct RiPolicy {
  bool missingShadersAreErrors = true;   ///< else a warning and a fallback
  bool allowScenePluginPaths = false;    ///< Option "searchpath" "shader"
  float forceShadingRate = 0.f;          ///< > 0: every primitive's ShadingRate (benchmark sweeps)
};

class RiBuilder {
 public:
  using FrameCallback = std::function<void(Scene&)>;
  RiBuilder(Diagnostics& diag, const PluginRegistry& shaders, FrameCallback onFrame, RiPolicy policy = {});
  ~RiBuilder();

  /// Location of the request being executed (for errors and warnings).
  void setLoc(const FileLoc& loc) { loc_ = loc; }
  const FileLoc& loc() const { return loc_; }
  Diagnostics& diag() { return diag_; }

  /// The type of a parameter name: Declare'd or standard.
  const TypeDecl* declaration(const std::string& name) const;
  void Declare(const std::string& name, const std::string& decl);

  // Options
  void Format(int xres, int yres, float pixelAspect);
  void FrameAspectRatio(float a);
  void ScreenWindow(float l, float r, float b, float t);
  void CropWindow(float x0, float x1, float y0, float y1);
  void Projection(const std::string& name, const ParamList& params);
  void Clipping(float nearZ, float farZ);
  void PixelSamples(float x, float y);
  void PixelFilter(const std::string& name, float xw, float yw);
  void Display(const std::string& name, const std::string& type, const std::string& mode,
               const ParamList& params);
  void Option(const std::string& name, const ParamList& params);
  void Hider(const std::string& name, const ParamList& params);

  // Structure
  void FrameBegin(int frame);
  void FrameEnd();
  void WorldBegin();
  void WorldEnd();
  void AttributeBegin();
  void AttributeEnd();
  void TransformBegin();
  void TransformEnd();

  // Transforms (row vectors: a point p maps to p * M)
  void Identity();
  void Transform(const double m[16]);
  void ConcatTransform(const double m[16]);
  void Translate(double x, double y, double z);
  void Rotate(double angle, double x, double y, double z);
  void Scale(double x, double y, double z);
  void Perspective(double fov);
  void CoordinateSystem(const std::string& name);
  void CoordSysTransform(const std::string& name);

  // Attributes
  void Attribute(const std::string& name, const ParamList& params);
  void Color(const C3f& c);
  void Opacity(const C3f& o);
  void ShadingRate(float r);
  void ShadingInterpolation(const std::string& type);
  void Sides(int n);
  void Orientation(const std::string& o);
  void ReverseOrientation();
  void Matte(bool on);
  void Surface(const std::string& name, const ParamList& params);
  void Displacement(const std::string& name, const ParamList& params);
  void LightSource(const std::string& name, const std::string& handle, const ParamList& params);
  void Illuminate(const std::string& handle, bool on);

  // Geometry
  void Quadric(const QuadricParams& q, const char* request, const ParamList& params);
  void Polygon(const ParamList& params);
  void GeneralPolygon(const std::vector<int>& nverts, const ParamList& params);
  void PointsPolygons(const std::vector<int>& nverts, const std::vector<int>& verts, const ParamList& params);
  void PointsGeneralPolygons(const std::vector<int>& nloops, const std::vector<int>& nverts,
                             const std::vector<int>& verts, const ParamList& params);

  /// Frames handed to the callback so far.
  int framesDone() const { return framesDone_; }
  /// True between WorldBegin and WorldEnd.
  bool inWorld() const { return inWorld_; }
  /// Checks the stacks are balanced at end of input.
  void finish();

 private:
  struct State {
    std::shared_ptr<Attributes> attrs;  // copy-on-write
    M44d xform;                          // object -> camera (in world) or current (outside)
    bool transformOnly = false;
    bool barrier = false;  // pushed by FrameBegin or WorldBegin
  };
  Attributes& mutAttrs();
  std::shared_ptr<const Attributes> sharedAttrs();
  bool flipNormals() const;
  void addSurfaces(std::vector<std::unique_ptr<spangle::Surface>>&& s, const char* request);
  void requireWorld(const char* what);
  void requireOutsideWorld(const char* what);

  const PluginDesc* lookup(const std::string& name, PluginKind kind, const char* what);
  void searchPath(const Param& p);

  Diagnostics& diag_;
  const PluginRegistry& shaders_;
  RiPolicy policy_;
  FrameCallback onFrame_;
  FileLoc loc_;
  Options options_;
  std::vector<Options> savedOptions_;  // FrameBegin/FrameEnd
  std::vector<State> stack_;
  State cur_;
  std::shared_ptr<const Attributes> frozen_;  // shared copy of cur_.attrs, reset on change
  std::map<std::string, TypeDecl> decls_;
  std::map<std::string, M44d> coordSystems_;
  std::map<std::string, std::shared_ptr<const ShaderInstance>> lightHandles_;
  std::unique_ptr<Scene> scene_;
  bool inFrame_ = false, inWorld_ = false;
  int framesDone_ = 0;
  int frameNumber_ = 0;
};

}  // namespace spangle
