#pragma once
/// \file
/// A small C++ API that mirrors the RenderMan Interface (Ri), and the
/// RiBuilder that implements it for the renderer. The RIB reader calls it;
/// tests and benchmarks can build scenes with it directly. The RiBuilder keeps
/// the graphics state (attribute and transform stacks, options), makes
/// surfaces in camera space, binds shaders, and hands each finished frame (at
/// WorldEnd) to a callback.

#include "core/attributes.h"
#include "core/error.h"
#include "core/params.h"
#include "io/scene.h"
#include "dicing/patches.h"
#include "dicing/quadrics.h"
#include "dicing/subdivision.h"
#include "shading/shader.h"

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace spangle {

namespace rib_detail {
struct Request;
}

class PluginRegistry;
struct PolygonMesh;
struct PolygonShape;

/// A file a scene asks to be made (MakeShadow). The parse only checks it
/// (the output may be replaced); whoever drives the frames makes it, in
/// order with them: the depth image it reads is an earlier frame's.
struct FileRequest {
  std::string request;  ///< "MakeShadow", "MakeTexture", "MakeLatLongEnvironment", "MakeCubeFaceEnvironment"
  std::string input;    ///< the picture read (a cube's +x face)
  std::string output;   ///< the file written
  FileLoc loc;          ///< where the scene asks for it
  std::string filter;   ///< MakeTexture, environments: the filter of its levels
  /// MakeCubeFaceEnvironment: the faces after +x (-x, +y, -y, +z, -z).
  std::vector<std::string> faces;
  double fov = 90;                ///< MakeCubeFaceEnvironment: the faces' field of view, degrees
  std::string textureColorSpace;  ///< Option "texture" "colorspace" when it was asked for
};

/// What the user allows a scene to do and how strict to be.
struct RiPolicy {
  bool missingShadersAreErrors = true;   ///< else a warning and a fallback
  bool allowScenePluginPaths = false;    ///< Option "searchpath" "shader"
  float forceShadingRate = 0.f;          ///< > 0: every primitive's ShadingRate (benchmark sweeps)
  bool allowRunProgram = false;          ///< Procedural "RunProgram" runs programs the scene names
  /// Delayed archives read from delayed archives, at most this deep (a
  /// fractal calls itself; an archive naming itself must still end).
  int maxProceduralDepth = 100;
  /// MakeShadow may replace a file that is not an image (--overwrite-any).
  bool overwriteAny = false;
  /// Folders searched for RSL shader sources (NAME.sl) and compiled
  /// shaders (NAME.spsl) after the folder of the file naming the shader and
  /// before the scene's Option "searchpath" "shader": --shader-path, then
  /// $SPANGLE_SHADER_PATH. A scene may always add folders of RSL sources.
  std::vector<std::string> shaderPath;
  bool shaderCache = true;  ///< compiled RSL kept on disk between runs
};

/// The RenderMan Interface as C++ calls: what the RIB parser drives. Every
/// request has a default that does nothing, so a handler implements what it
/// needs (the RiBuilder everything; the benchmark's reference renderer reads
/// the raw numbers of the requests it can ray cast). Parameter declarations
/// (Declare and the standard ones) are kept here, for every handler.
class Ri {
 public:
  explicit Ri(Diagnostics& diag);
  virtual ~Ri();
  Ri(const Ri&) = delete;
  Ri& operator=(const Ri&) = delete;

  /// Location of the request being executed (for errors and warnings).
  void setLoc(const FileLoc& loc) { loc_ = loc; }
  const FileLoc& loc() const { return loc_; }
  /// The recorded request being executed again (an object's, replayed by
  /// ObjectInstance), or null: what a builder keys what it shares between
  /// instances by.
  void setOrigin(const void* request) { origin_ = request; }
  const void* origin() const { return origin_; }
  Diagnostics& diag() { return diag_; }

  /// The type of a parameter name: Declare'd or standard.
  const TypeDecl* declaration(const std::string& name) const;
  void Declare(const std::string& name, const std::string& decl);
  /// ObjectBegin ... ObjectEnd: the requests of each object by handle (a
  /// number or a string), replayed by ObjectInstance. The scene's, not one
  /// parser's: an archive read later (delayed or not) sees the objects
  /// defined before it.
  using ObjectTable = std::map<std::string, std::shared_ptr<std::vector<rib_detail::Request>>>;
  ObjectTable& objects() { return objects_; }
  /// ArchiveBegin "name" ... ArchiveEnd: inline archives' requests by name,
  /// read by ReadArchive of that name before any file (the scene's too).
  ObjectTable& inlineArchives() { return archives_; }

  // Options
  virtual void Format(int xres, int yres, float pixelAspect) {}
  virtual void FrameAspectRatio(float a) {}
  virtual void ScreenWindow(float l, float r, float b, float t) {}
  virtual void CropWindow(float x0, float x1, float y0, float y1) {}
  virtual void Projection(const std::string& name, const ParamList& params) {}
  virtual void Clipping(float nearZ, float farZ) {}
  virtual void Shutter(double open, double close) {}
  virtual void DepthOfField(double fstop, double focalLength, double focalDistance) {}
  /// Transforms inside a motion block are the same transform at each time.
  virtual void MotionBegin(const std::vector<double>& times) {}
  virtual void MotionEnd() {}
  virtual void PixelSamples(float x, float y) {}
  virtual void PixelFilter(const std::string& name, float xw, float yw) {}
  virtual void Display(const std::string& name, const std::string& type, const std::string& mode,
               const ParamList& params) {}
  virtual void Option(const std::string& name, const ParamList& params) {}
  virtual void Hider(const std::string& name, const ParamList& params) {}

  // Structure
  virtual void FrameBegin(int frame) {}
  virtual void FrameEnd() {}
  virtual void WorldBegin() {}
  virtual void WorldEnd() {}
  virtual void AttributeBegin() {}
  virtual void AttributeEnd() {}
  virtual void TransformBegin() {}
  virtual void TransformEnd() {}

  // Transforms (row vectors: a point p maps to p * M)
  virtual void Identity() {}
  virtual void Transform(const double m[16]) {}
  virtual void ConcatTransform(const double m[16]) {}
  virtual void Translate(double x, double y, double z) {}
  virtual void Rotate(double angle, double x, double y, double z) {}
  /// A shear along axis d2: points along d1 are moved onto d1 turned by
  /// `angle` degrees towards d2 (RISpec's RiSkew).
  virtual void Skew(double angle, const V3d& d1, const V3d& d2) {}
  virtual void Scale(double x, double y, double z) {}
  virtual void Perspective(double fov) {}
  virtual void CoordinateSystem(const std::string& name) {}
  virtual void CoordSysTransform(const std::string& name) {}

  // Attributes
  virtual void Attribute(const std::string& name, const ParamList& params) {}
  virtual void Color(const C3f& c) {}
  virtual void Opacity(const C3f& o) {}
  virtual void ShadingRate(float r) {}
  virtual void GeometricApproximation(const std::string& type, double value) {}
  virtual void ShadingInterpolation(const std::string& type) {}
  virtual void Sides(int n) {}
  virtual void Orientation(const std::string& o) {}
  virtual void ReverseOrientation() {}
  virtual void Matte(bool on) {}
  virtual void TextureCoordinates(const double st[8]) {}
  virtual void Surface(const std::string& name, const ParamList& params) {}
  virtual void Displacement(const std::string& name, const ParamList& params) {}
  virtual void Atmosphere(const std::string& name, const ParamList& params) {}
  virtual void DisplayChannel(const std::string& channel, const ParamList& params) {}
  /// SolidBegin "primitive" | "union" | "intersection" | "difference".
  virtual void SolidBegin(const std::string& op) {}
  virtual void SolidEnd() {}
  virtual void Imager(const std::string& name, const ParamList& params) {}
  virtual void LightSource(const std::string& name, const std::string& handle, const ParamList& params) {}
  virtual void Illuminate(const std::string& handle, bool on) {}

  // Geometry
  virtual void Quadric(const QuadricParams& q, const char* request, const ParamList& params) {}
  virtual void Polygon(const ParamList& params) {}
  virtual void GeneralPolygon(const std::vector<int>& nverts, const ParamList& params) {}
  /// Meshes take their arrays by value: the parser's move in (a mesh's
  /// arrays are not copied on their way to it).
  virtual void PointsPolygons(std::vector<int> nverts, std::vector<int> verts, ParamList params) {}
  virtual void PointsGeneralPolygons(std::vector<int> nloops, std::vector<int> nverts, std::vector<int> verts,
                                     ParamList params) {}
  /// The basis of later bicubic patches, with the steps between patches.
  virtual void Basis(const PatchBasis& u, int ustep, const PatchBasis& v, int vstep) {}
  virtual void Patch(const std::string& type, const ParamList& params) {}
  virtual void PatchMesh(const std::string& type, int nu, const std::string& uwrap, int nv, const std::string& vwrap,
                         const ParamList& params) {}
  virtual void NuPatch(const NuPatchDesc& n) {}
  virtual void TrimCurve() {}
  virtual void SubdivisionMesh(const SubdivMeshDesc& m) {}
  /// Built-in geometry by name ("teapot").
  virtual void Geometry(const std::string& type, const ParamList& params) {}
  virtual void Points(const ParamList& params) {}
  virtual void Detail(const double bound[6]) {}
  virtual void DetailRange(double minVisible, double lowerTransition, double upperTransition, double maxVisible) {}
  virtual void RelativeDetail(double relative) {}
  virtual void Exposure(double gain, double gamma) {}
  virtual void Quantize(const std::string& type, double one, double min, double max, double dither) {}
  /// MakeShadow picturename texturename: a depth image into a shadow map.
  virtual void MakeShadow(const std::string& picture, const std::string& texture, const ParamList& params) {}
  /// MakeTexture picturename texturename swrap twrap filter swidth twidth:
  /// an image into a tiled, mip-mapped texture.
  virtual void MakeTexture(const std::string& picture, const std::string& texture, const std::string& swrap,
                           const std::string& twrap, const std::string& filter, double swidth, double twidth,
                           const ParamList& params) {}
  /// Blobby nleaf [code] [floats] [strings] params: an implicit surface.
  virtual void Blobby(int nleaf, const std::vector<int>& code, const std::vector<double>& floats,
                      const std::vector<std::string>& strings, const ParamList& params) {}
  /// ShaderLayer type name layername params (PRMan 16): a layer of the
  /// current surface network.
  virtual void ShaderLayer(const std::string& type, const std::string& name, const std::string& layer,
                           const ParamList& params) {}
  /// ConnectShaderLayers type layer1 variable1 layer2 variable2.
  virtual void ConnectShaderLayers(const std::string& type, const std::string& layer1, const std::string& var1,
                                   const std::string& layer2, const std::string& var2) {}
  /// MakeLatLongEnvironment picturename texturename filter swidth twidth.
  virtual void MakeLatLongEnvironment(const std::string& picture, const std::string& texture,
                                      const std::string& filter, double swidth, double twidth,
                                      const ParamList& params) {}
  /// MakeCubeFaceEnvironment px nx py ny pz nz texturename fov filter swidth
  /// twidth: six renders looking along the axes into one environment map.
  virtual void MakeCubeFaceEnvironment(const std::vector<std::string>& faces, const std::string& texture, double fov,
                                       const std::string& filter, double swidth, double twidth,
                                       const ParamList& params) {}
  virtual void Curves(const std::string& type, const std::vector<int>& nvertices, const std::string& wrap,
                      const ParamList& params) {}
  /// Procedural "DelayedReadArchive" [path] [xmin xmax ymin ymax zmin zmax]
  /// (the parser resolves the path and reads "ReadArchive" itself).
  virtual void DelayedReadArchive(const std::string& path, const double bound[6]) {}
  /// Whether Procedural "RunProgram" may run the program a scene names.
  virtual bool runProgramAllowed() const { return false; }
  /// Option "searchpath" "archive": folders ReadArchive searches after the
  /// file's own.
  virtual std::vector<std::string> archiveSearchPath() const { return {}; }
  /// The detail (raster area) of a bound in the current space, as a
  /// procedural is told it (0 where there is no camera yet).
  virtual double detailOf(const double bound[6]) { return 0; }

  /// ObjectInstance in the current state, deferred: true if the handler
  /// keeps it, to be made when a bucket first needs it (the parser then
  /// does not replay it now). `depth`: the archives and instances deep its
  /// requests are read.
  virtual bool deferInstance(const std::string& handle,
                             const std::shared_ptr<const std::vector<rib_detail::Request>>& object, int depth) {
    return false;
  }
  /// The parser calls it after a request that may change more than the
  /// attributes and transform (a light, a declaration, an object, an
  /// option): what deferred instances are read with is taken again.
  virtual void stateChanged() {}

  /// Called at the end of the input: checks the blocks are balanced.
  virtual void finish() {}
  /// A variable of RIB conditionals (IfBegin): "Frame", "user:NAME" (the
  /// attribute's, else the option's). False if not defined.
  virtual bool conditionValue(const std::string& name, std::string* str, double* num, bool* isNum) const {
    return false;
  }

 protected:
  Diagnostics& diag_;
  FileLoc loc_;
  const void* origin_ = nullptr;
  const std::map<std::string, TypeDecl>& declarations() const { return decls_; }
  void setDeclarations(const std::map<std::string, TypeDecl>& d) { decls_ = d; }

 private:
  std::map<std::string, TypeDecl> decls_;
  ObjectTable objects_;
  ObjectTable archives_;
};

class RiBuilder final : public Ri {
 public:
  using FrameCallback = std::function<void(Scene&)>;
  using FileCallback = std::function<void(const FileRequest&)>;
  /// Hands each frame to `onFrame` at its end and each file request to
  /// `onFile` where it stands between them; without `onFile` requests are
  /// only checked and counted (filesNotMade).
  RiBuilder(Diagnostics& diag, const PluginRegistry& shaders, FrameCallback onFrame, RiPolicy policy = {},
            FileCallback onFile = {});
  ~RiBuilder() override;

  // Options
  void Format(int xres, int yres, float pixelAspect) override;
  void FrameAspectRatio(float a) override;
  void ScreenWindow(float l, float r, float b, float t) override;
  void CropWindow(float x0, float x1, float y0, float y1) override;
  void Projection(const std::string& name, const ParamList& params) override;
  void Clipping(float nearZ, float farZ) override;
  void Shutter(double open, double close) override;
  void DepthOfField(double fstop, double focalLength, double focalDistance) override;
  void MotionBegin(const std::vector<double>& times) override;
  void MotionEnd() override;
  void PixelSamples(float x, float y) override;
  void PixelFilter(const std::string& name, float xw, float yw) override;
  void Display(const std::string& name, const std::string& type, const std::string& mode,
               const ParamList& params) override;
  void Option(const std::string& name, const ParamList& params) override;
  void Hider(const std::string& name, const ParamList& params) override;

  // Structure
  void FrameBegin(int frame) override;
  void FrameEnd() override;
  void WorldBegin() override;
  void WorldEnd() override;
  void AttributeBegin() override;
  void AttributeEnd() override;
  void TransformBegin() override;
  void TransformEnd() override;

  // Transforms (row vectors: a point p maps to p * M)
  void Identity() override;
  void Transform(const double m[16]) override;
  void ConcatTransform(const double m[16]) override;
  void Translate(double x, double y, double z) override;
  void Rotate(double angle, double x, double y, double z) override;
  void Skew(double angle, const V3d& d1, const V3d& d2) override;
  void Scale(double x, double y, double z) override;
  void Perspective(double fov) override;
  void CoordinateSystem(const std::string& name) override;
  void CoordSysTransform(const std::string& name) override;

  // Attributes
  void Attribute(const std::string& name, const ParamList& params) override;
  void Color(const C3f& c) override;
  void Opacity(const C3f& o) override;
  void ShadingRate(float r) override;
  void GeometricApproximation(const std::string& type, double value) override;
  void ShadingInterpolation(const std::string& type) override;
  void Sides(int n) override;
  void Orientation(const std::string& o) override;
  void ReverseOrientation() override;
  void Matte(bool on) override;
  void TextureCoordinates(const double st[8]) override;
  void Surface(const std::string& name, const ParamList& params) override;
  void Displacement(const std::string& name, const ParamList& params) override;
  void LightSource(const std::string& name, const std::string& handle, const ParamList& params) override;
  void Illuminate(const std::string& handle, bool on) override;

  // Geometry
  void Quadric(const QuadricParams& q, const char* request, const ParamList& params) override;
  void Polygon(const ParamList& params) override;
  void GeneralPolygon(const std::vector<int>& nverts, const ParamList& params) override;
  void PointsPolygons(std::vector<int> nverts, std::vector<int> verts, ParamList params) override;
  void PointsGeneralPolygons(std::vector<int> nloops, std::vector<int> nverts, std::vector<int> verts,
                             ParamList params) override;
  void Basis(const PatchBasis& u, int ustep, const PatchBasis& v, int vstep) override;
  void Patch(const std::string& type, const ParamList& params) override;
  void PatchMesh(const std::string& type, int nu, const std::string& uwrap, int nv, const std::string& vwrap,
                 const ParamList& params) override;
  void NuPatch(const NuPatchDesc& n) override;
  void TrimCurve() override;
  void SubdivisionMesh(const SubdivMeshDesc& m) override;
  void Geometry(const std::string& type, const ParamList& params) override;
  void Points(const ParamList& params) override;
  void Detail(const double bound[6]) override;
  void DetailRange(double minVisible, double lowerTransition, double upperTransition, double maxVisible) override;
  void RelativeDetail(double relative) override;
  void Exposure(double gain, double gamma) override;
  void Quantize(const std::string& type, double one, double min, double max, double dither) override;
  bool conditionValue(const std::string& name, std::string* str, double* num, bool* isNum) const override;
  void MakeShadow(const std::string& picture, const std::string& texture, const ParamList& params) override;
  void Blobby(int nleaf, const std::vector<int>& code, const std::vector<double>& floats,
              const std::vector<std::string>& strings, const ParamList& params) override;
  void ShaderLayer(const std::string& type, const std::string& name, const std::string& layer,
                   const ParamList& params) override;
  void ConnectShaderLayers(const std::string& type, const std::string& layer1, const std::string& var1,
                           const std::string& layer2, const std::string& var2) override;
  void MakeLatLongEnvironment(const std::string& picture, const std::string& texture, const std::string& filter,
                              double swidth, double twidth, const ParamList& params) override;
  void MakeCubeFaceEnvironment(const std::vector<std::string>& faces, const std::string& texture, double fov,
                               const std::string& filter, double swidth, double twidth,
                               const ParamList& params) override;
  void MakeTexture(const std::string& picture, const std::string& texture, const std::string& swrap,
                   const std::string& twrap, const std::string& filter, double swidth, double twidth,
                   const ParamList& params) override;
  void Atmosphere(const std::string& name, const ParamList& params) override;
  void DisplayChannel(const std::string& channel, const ParamList& params) override;
  void SolidBegin(const std::string& op) override;
  void SolidEnd() override;
  void Imager(const std::string& name, const ParamList& params) override;
  void Curves(const std::string& type, const std::vector<int>& nvertices, const std::string& wrap,
              const ParamList& params) override;
  void DelayedReadArchive(const std::string& path, const double bound[6]) override;
  bool deferInstance(const std::string& handle, const std::shared_ptr<const std::vector<rib_detail::Request>>& object,
                     int depth) override;
  void stateChanged() override { common_.reset(); }
  bool runProgramAllowed() const override { return policy_.allowRunProgram; }
  std::vector<std::string> archiveSearchPath() const override { return archiveSearchPath_; }
  double detailOf(const double bound[6]) override;

  /// What a delayed archive holds: its surfaces and the delayed archives it
  /// names in turn.
  struct ArchiveContents {
    std::vector<std::unique_ptr<spangle::Surface>> surfaces;
    std::vector<DelayedArchive> delayed;
    std::map<std::string, int> requestCounts;
  };
  /// Reads a delayed archive with the graphics state of its request (its
  /// attributes, transform, lights, coordinate systems and declarations):
  /// thread-safe. Throws SceneError located in the archive.
  static ArchiveContents readDelayedArchive(const DelayedArchive& a, Diagnostics& diag);

  /// Frames handed to the callback so far.
  int framesDone() const { return framesDone_; }
  /// File requests not carried out (no file callback).
  int filesNotMade() const { return filesNotMade_; }
  /// True between WorldBegin and WorldEnd.
  bool inWorld() const { return inWorld_; }
  /// Checks the stacks are balanced at end of input.
  void finish() override;

 private:
  /// Whether the current attributes are seen in this kind of frame
  /// (Attribute "visibility", BMRT's "render"): camera frames, depth passes.
  bool seenInThisFrame() const {
    return options_.depthPass() ? cur_.attrs->castsShadows : cur_.attrs->cameraVisible;
  }
  /// A Make* request's common checks (parameters, the output replaceable,
  /// not from a delayed archive): whether to hand it to the file callback.
  bool fileRequestTaken(const char* request, const std::string& texture, const ParamList& params);
  struct Seed;
  struct SeedCommon;
  struct InstanceCache;
  RiBuilder(const Seed& seed, Diagnostics& diag);
  /// What every delayed archive and instance is read with but its graphics
  /// state: the options, coordinate systems, lights, declarations, objects.
  std::shared_ptr<const SeedCommon> makeCommon() const;
  /// Replays an instance's object with `seed` in a builder of its own: the
  /// camera-space bound of what it makes (its surfaces over the shutter,
  /// displacement included, and its own deferred instances), and its
  /// requests counted.
  static Box3f instanceBound(const Seed& seed, Diagnostics& diag, std::map<std::string, int>& counts);
  struct State {
    std::shared_ptr<Attributes> attrs;  // copy-on-write
    M44d xform;                          // object -> camera (in world) or current (outside)
    // Transform motion: the transform at each time of the last motion block
    // (empty: none); every later transform applies to each.
    std::vector<M44d> xformT;
    std::vector<double> timesT;
    // Level of detail: the current Detail (raster area of its bound, times
    // RelativeDetail), and the weight DetailRange gave it (primitives of
    // weight 0 are not drawn; between 0 and 1 they fade by opacity).
    double detail = -1;  // no Detail yet
    double lodWeight = 1;
    C3f lodBaseOs = C3f(1.f);
    bool transformOnly = false;
    bool barrier = false;  // pushed by FrameBegin or WorldBegin
  };
  Attributes& mutAttrs();
  /// GeometricApproximation "motionfactor" / "focusfactor" (or Attribute "dice" / "shade"): checked, set.
  void blurFactor(const std::string& type, double value, const FileLoc& loc);
  std::shared_ptr<const Attributes> sharedAttrs();
  bool flipNormals() const;
  /// `given` with its typed primitive variables in camera space (in `own`),
  /// or `given` itself if it has none.
  const ParamList& inCamera(const ParamList& given, ParamList& own) const;
  /// Carries params' typed primitive variables into camera space, in place.
  void typedToCamera(ParamList& params) const;
  void addSurfaces(std::vector<std::unique_ptr<spangle::Surface>>&& s, const char* request);
  /// A polygon mesh: its surfaces now, or (a large one, not deforming) its
  /// faces made where buckets need them.
  /// `shareable`: it has no primitive variables carried into camera space
  /// (so its shape may be shared by all instances of the object it is in).
  void addPolygons(PolygonMesh&& m, const char* request, bool shareable = false);
  /// A large mesh held once: its pieces in runs the buckets make surfaces of.
  void addFaceRuns(std::shared_ptr<const FaceSource> faces, const char* request);
  /// The shape made at an instance's object's request `key` (null if none
  /// yet), or, given `made`, the one kept for all instances (the first).
  std::shared_ptr<const PolygonShape> sharedShape(const void* key, std::shared_ptr<const PolygonShape> made = nullptr);
  /// The current transform's motion over the shutter, and the camera's
  /// (null: none).
  std::shared_ptr<const SurfaceMotion> transformMotion();
  /// The current object space, shared by the primitives that have it.
  std::shared_ptr<const SpaceXform> objectSpaceShared();
  /// A run of a polygon mesh's faces: its halves, or its surfaces.
  static ArchiveContents expandFaces(const DelayedArchive& a, Diagnostics& diag);
  /// Patch and PatchMesh: a mesh of nu x nv points.
  void patchMesh(const char* request, const std::string& type, int nu, bool uperiodic, int nv, bool vperiodic,
                 const ParamList& params);
  void requireWorld(const char* what);
  void requireOutsideWorld(const char* what);

  const PluginDesc* lookup(const std::string& name, PluginKind kind, const char* what);
  /// The output variable a display mode names (registered in options_.aovs), or -1.
  int outputVariable(const std::string& mode);
  void searchPath(const Param& p);

  const PluginRegistry& shaders_;
  std::shared_ptr<const SpaceXform> objectSpace_;  // the last primitives' object space
  int filesNotMade_ = 0;
  M44d objectSpaceOf_;
  RiPolicy policy_;
  FrameCallback onFrame_;
  FileCallback onFile_;
  Options options_;
  std::vector<Options> savedOptions_;  // FrameBegin/FrameEnd
  std::shared_ptr<const ShaderInstance> imager_;  // an option: saved with them
  std::map<std::string, AovSpec::Rule> channelRules_;  // DisplayChannel "filter"s
  int procDepth_ = 0;        // how many delayed archives deep this builder reads (0: the scene file)
  std::vector<std::string> sceneShaderDirs_;  // Option "searchpath" "shader": for RSL sources
  std::vector<std::string> archiveSearchPath_;  // Option "searchpath" "archive"
  std::vector<int> solids_;  // the open SolidBegin blocks (nodes of options_.csg), innermost last
  static constexpr int kMaxSolidDepth = 256;  ///< SolidBegin blocks open at once
  FileLoc solidLoc_;         // the outermost open one
  std::vector<std::shared_ptr<const ShaderInstance>> savedImagers_;
  std::vector<State> stack_;
  State cur_;
  std::map<std::string, M44d> coordSystems_;
  std::map<std::string, std::shared_ptr<const ShaderInstance>> lightHandles_;
  std::unique_ptr<Scene> scene_;
  std::shared_ptr<const SeedCommon> common_;  // for instances: taken again after stateChanged()
  std::shared_ptr<InstanceCache> instances_;  // objects' kinds and bounds: shared with the builders of instances
  // An instance's builder: the object it replays (its requests' addresses).
  const void* replayBegin_ = nullptr;
  const void* replayEnd_ = nullptr;
  bool inFrame_ = false, inWorld_ = false;
  int framesDone_ = 0;
  // Inside MotionBegin ... MotionEnd.
  bool inMotion_ = false;
  std::vector<double> motionTimes_;
  State motionBase_;
  std::vector<M44d> motionX_;
  int motionPrims_ = 0;
  // Deformation: the first time's surfaces (in the scene) and the later
  // times' shapes of each.
  std::string motionRequest_;
  std::vector<spangle::Surface*> motionFirst_;
  std::vector<uint32_t> motionPointOrder_;  ///< Points in a motion block: the first time's batching
  std::vector<std::vector<std::shared_ptr<const spangle::Surface>>> motionShapes_;
  FileLoc motionLoc_;
  FileLoc motionBeginLoc_;  // the open MotionBegin
  void requireNoMotion(const char* request) const;

  /// Applies a transform request: to the current transform and every time
  /// of its motion, or, inside a motion block, as the block's next time.
  void transformOp(const std::function<M44d(const M44d&)>& f);
};

}  // namespace spangle
