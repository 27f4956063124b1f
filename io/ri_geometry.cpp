// The RI builder's primitives, built in dicing's vocabulary (surfaces in
// camera space with their attributes and motion).
#include "io/ri.h"

#include "core/math.h"
#include "dicing/blobby.h"
#include "dicing/curves.h"
#include "dicing/polygons.h"
#include "dicing/primvars.h"
#include "dicing/teapot.h"
#include "io/ri_internal.h"
#include "shading/registry.h"
#include "shading/shadowmap.h"

#include <algorithm>
#include <map>
#include <cmath>
#include <numeric>

namespace spangle {

using namespace ri_detail;

bool RiBuilder::flipNormals() const { return cur_.attrs->orientationInside != (det3(cur_.xform) < 0); }

void RiBuilder::addSurfaces(std::vector<std::unique_ptr<spangle::Surface>>&& s, const char* request) {
  if (cur_.lodWeight <= 0) return;  // outside this level's DetailRange
  if (!seenInThisFrame()) return;
  if (inMotion_ && motionPrims_++ > 0) {
    // The same primitive at a later time: its shapes deform the first's.
    bool same = request == motionRequest_ && s.size() == motionFirst_.size();
    for (size_t i = 0; same && i < s.size(); ++i)
      same = std::string(s[i]->typeName()) == motionFirst_[i]->typeName();
    if (!same)
      throw SceneError(loc_, std::string("the primitives of a motion block must be one primitive with the same "
                                         "topology at each time: ") +
                                 request + " does not match the " + motionRequest_ + " at " + motionLoc_.str());
    for (size_t i = 0; i < s.size(); ++i) motionShapes_[i].push_back(std::shared_ptr<const spangle::Surface>(std::move(s[i])));
    return;
  }
  if (inMotion_) {
    motionRequest_ = request;
    motionLoc_ = loc_;
    motionFirst_.clear();
    motionShapes_.assign(s.size(), {});
    for (auto& x : s) motionFirst_.push_back(x.get());
  }
  scene_->requestCounts[request] += 1;
  if (!solids_.empty() && cur_.attrs->solid < 0)
    diag_.warn("geometry outside a primitive solid", loc_,
               std::string(request) + " inside a SolidBegin operation but outside any SolidBegin \"primitive\" is "
                                      "no part of the solid: drawn as a plain surface");
  std::shared_ptr<const SurfaceMotion> motion = transformMotion();
  std::shared_ptr<const SpaceXform> space = objectSpaceShared();
  for (auto& x : s) {
    if (motion) x->setMotion(motion);
    x->setObjectSpace(space);
    scene_->surfaces.push_back(std::move(x));
  }
}

std::shared_ptr<const SurfaceMotion> RiBuilder::transformMotion() {
  const std::vector<M44d>& camX_ = options_.cameraMotion;
  const std::vector<double>& camT_ = options_.cameraTimes;
  if ((cur_.xformT.empty() && camX_.empty()) || !options_.motionBlur()) return nullptr;
  // Camera-space positions at each time: P * inverse(X0) * Xk, Xk the
  // object's transform at time k (to the world at the first camera) then
  // the camera's motion; times as fractions of the shutter. Where both
  // move with different times, the camera's are used and the object's
  // transform is taken at its first time (said once).
  const bool cam = !camX_.empty();
  const std::vector<double>& times = cam ? camT_ : cur_.timesT;
  if (cam && !cur_.xformT.empty() && cur_.xformT.size() != camT_.size())
    diag_.warn("motion times differ", loc_,
               "object and camera motion have different numbers of times; the object's first transform is used");
  const M44d camInv0 = cam ? camX_.front().inverse() : M44d();
  auto X = [&](size_t k) {
    const M44d obj = cur_.xformT.size() == times.size() ? cur_.xformT[k] : cur_.xform;
    return cam ? obj * camInv0 * camX_[k] : obj;
  };
  auto m = std::make_shared<SurfaceMotion>();
  const M44d inv0 = X(0).inverse();
  const double o = options_.shutterStart(), c = options_.shutterEnd();
  for (size_t k = 0; k < times.size(); ++k) {
    m->times.push_back(float(std::clamp((times[k] - o) / (c - o), -1e6, 1e6)));
    m->deltas.push_back(inv0 * X(k));
  }
  return m;
}

std::shared_ptr<const SpaceXform> RiBuilder::objectSpaceShared() {
  // Object space for shaders: one per distinct transform, shared.
  if (!objectSpace_ || objectSpaceOf_ != cur_.xform) {
    objectSpace_ = std::make_shared<const SpaceXform>(cur_.xform);
    objectSpaceOf_ = cur_.xform;
  }
  return objectSpace_;
}

namespace {
/// Faces [i0, i1) of a large mesh, made when a bucket first needs them:
/// runs of more than kFacesALeaf faces are halved first (a node each), so
/// only the regions a bucket reaches are made into surfaces.
struct FaceRun {
  std::shared_ptr<const FaceSource> faces;
  size_t i0 = 0, i1 = 0;
  std::shared_ptr<const SurfaceMotion> motion;
  std::shared_ptr<const SpaceXform> space;
};
constexpr size_t kFacesALeaf = FaceSource::kBlock;

DelayedArchive faceRun(FaceRun run, const FileLoc& loc, const std::string& what) {
  // The run's corners over the shutter, grown by the displacement bound:
  // what Surface::shutterBound gives for each face it makes.
  const Box3f b =
      motionBound(run.motion.get(), grow(run.faces->bound(run.i0, run.i1), run.faces->attributes().displacementBound));
  DelayedArchive a;
  a.kind = DelayedArchive::Faces;
  a.path = what;
  a.loc = loc;
  a.bound = b;
  a.state = std::make_shared<const FaceRun>(std::move(run));
  return a;
}
}  // namespace

void RiBuilder::addPolygons(PolygonMesh&& m, const char* request, bool shareable) {
  if (inMotion_ || !solids_.empty() || m.loopsPerFace.size() <= 2 * kFacesALeaf) {
    std::vector<std::unique_ptr<spangle::Surface>> v;
    makePolygons(m, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, v);
    addSurfaces(std::move(v), request);
    return;
  }
  // A large mesh is held once; its faces are made where buckets need them.
  // An instance's is the object's, one shape for them all (only the
  // object's own requests: their addresses last as long as its cache entry).
  std::shared_ptr<const PolygonShape> shape;
  const void* key = nullptr;
  if (shareable && origin() && replayBegin_ && std::less_equal<const void*>()(replayBegin_, origin()) &&
      std::less<const void*>()(origin(), replayEnd_))
    key = origin();
  if (key) shape = sharedShape(key);
  if (!shape) {
    shape = std::make_shared<const PolygonShape>(std::move(m), loc_, diag_);
    if (key) shape = sharedShape(key, std::move(shape));  // (another thread's, if it came first)
  }
  addFaceRuns(std::make_shared<const PolygonFaces>(std::move(shape), cur_.xform, sharedAttrs(), flipNormals(), loc_),
              request);
}

void RiBuilder::addFaceRuns(std::shared_ptr<const FaceSource> faces, const char* request) {
  if (cur_.lodWeight <= 0) return;  // outside this level's DetailRange: checked, not drawn (as makePolygons)
  if (!seenInThisFrame()) return;
  FaceRun run;
  run.faces = std::move(faces);
  run.i1 = run.faces->size();
  run.motion = transformMotion();
  run.space = objectSpaceShared();
  scene_->requestCounts[request] += 1;
  scene_->delayed.push_back(faceRun(std::move(run), loc_, request));
}

RiBuilder::ArchiveContents RiBuilder::expandFaces(const DelayedArchive& a, Diagnostics& diag) {
  const FaceRun& run = *static_cast<const FaceRun*>(a.state.get());
  ArchiveContents out;
  if (run.i1 - run.i0 > kFacesALeaf) {
    // Halved at a block's edge (their boxes are kept).
    const size_t blocks = (run.i1 - run.i0 + kFacesALeaf - 1) / kFacesALeaf;
    const size_t mid = run.i0 + (blocks + 1) / 2 * kFacesALeaf;
    for (int h = 0; h < 2; ++h) {
      FaceRun half = run;
      (h ? half.i0 : half.i1) = mid;
      out.delayed.push_back(faceRun(std::move(half), a.loc, a.path));
    }
    return out;
  }
  run.faces->make(run.i0, run.i1, diag, out.surfaces);
  for (auto& x : out.surfaces) {
    if (run.motion) x->setMotion(run.motion);
    x->setObjectSpace(run.space);
  }
  return out;
}

namespace {
/// A typed primitive variable the builder carries into camera space (P, Pw,
/// Pz and N are the surfaces' own to transform).
bool typedPrimvar(const Param& p) {
  if (!p.decl || p.name == "P" || p.name == "Pw" || p.name == "Pz" || p.name == "N" || p.name == "Np") return false;
  const PType t = p.decl->type;
  return t == PType::Point || t == PType::Vector || t == PType::Normal || t == PType::HPoint;
}
bool hasTypedPrimvars(const ParamList& l) { return std::any_of(l.items().begin(), l.items().end(), typedPrimvar); }
}  // namespace

const ParamList& RiBuilder::inCamera(const ParamList& given, ParamList& own) const {
  // Given untouched (no copy) when there is nothing to transform.
  if (!hasTypedPrimvars(given)) return given;
  own = given;
  typedToCamera(own);
  return own;
}

void RiBuilder::typedToCamera(ParamList& params) const {
  // Typed primitive variables (point, vector, normal, hpoint) are given in
  // object space and reach shaders in camera space, as P does (a sticky
  // texture's Pref stays on its object as the camera moves).
  const M44d& M = cur_.xform;
  const M44d inv = M.inverse();
  for (Param& p : params.items()) {
    if (!typedPrimvar(p)) continue;
    const PType t = p.decl->type;
    const size_t k = t == PType::HPoint ? 4 : 3;
    for (size_t i = 0; i + k <= p.nums.size(); i += k) {
      double* x = &p.nums[i];
      if (t == PType::HPoint) {
        const V4d h = V4d(x[0], x[1], x[2], x[3]) * M;  // row vectors, as Imath's matrices transform
        x[0] = h.x, x[1] = h.y, x[2] = h.z, x[3] = h.w;
        continue;
      }
      const V3d v(x[0], x[1], x[2]);
      const V3d r = t == PType::Point ? xformPointD(M, v) : t == PType::Vector ? xformVectorD(M, v) : V3d(xformNormal(inv, v));
      x[0] = r.x, x[1] = r.y, x[2] = r.z;
    }
  }
}

void RiBuilder::Quadric(const QuadricParams& q, const char* request, const ParamList& given) {
  ParamList own;
  const ParamList& params = inCamera(given, own);
  requireWorld(request);
  for (double a : q.a)
    if (!finite(a)) throw SceneError(loc_, std::string(request) + " needs finite arguments");
  std::vector<std::unique_ptr<spangle::Surface>> v;
  v.push_back(std::make_unique<spangle::Quadric>(q, cur_.xform, sharedAttrs(), flipNormals()));
  // Primitive variables: constant/uniform (one value) or varying/vertex
  // (four, at the parametric corners), bound to shader parameters by name.
  for (const Param& p : params.items()) {
    int comps = p.decl ? p.decl->components() : 0;
    bool ok = p.decl && !p.decl->isString() && p.decl->arraySize == 1 && (comps == 1 || comps == 3);
    size_t per = (p.decl && (p.decl->cls == PClass::Varying || p.decl->cls == PClass::Vertex ||
                             p.decl->cls == PClass::FaceVarying))
                     ? 4
                     : 1;
    if (!ok || p.nums.size() != per * size_t(comps)) {
      diag_.warn(std::string("quadric primvar ") + p.name, p.loc,
                 std::string("primitive variable \"") + p.name + "\" on " + request +
                     " needs a float or triple declaration and 1 (uniform) or 4 (varying) values; ignored");
      continue;
    }
    CornerVar cv;
    cv.name = p.name;
    cv.comps = comps;
    for (int k = 0; k < 4; ++k)
      for (int c = 0; c < comps; ++c) cv.corner[k][c] = float(p.nums[(per == 4 ? size_t(k) * size_t(comps) : 0) + size_t(c)]);
    if (p.name == "Cs" || p.name == "Os") {
      diag_.warn(std::string("quadric primvar ") + p.name, p.loc,
                 "\"" + p.name + "\" on quadrics: use Color/Opacity; ignored");
      continue;
    }
    v.back()->vars().push_back(cv);
  }
  addSurfaces(std::move(v), request);
}

void RiBuilder::Polygon(const ParamList& given) {
  ParamList own;
  const ParamList& params = inCamera(given, own);
  requireWorld("Polygon");
  const Param* P = params.find("P");
  if (!P) throw SceneError(loc_, "Polygon has no \"P\"");
  PolygonMesh m;
  int n = int(P->nums.size() / 3);
  m.loopsPerFace = {1};
  m.vertsPerLoop = {n};
  m.indices.resize(size_t(n));
  std::iota(m.indices.begin(), m.indices.end(), 0);
  m.params = params;
  addPolygons(std::move(m), "Polygon");
}

namespace {

PatchBasis basisOf(const double* m, int step);

/// Per-vertex widths: "width" (varying), else "constantwidth", else 1.
std::vector<double> widthsOf(const ParamList& params, size_t n, const FileLoc& loc, const char* what) {
  if (const Param* w = params.find("width")) {
    if (w->nums.size() != n)
      throw SceneError(loc, std::string(what) + ": \"width\" has " + std::to_string(w->nums.size()) +
                                " values for " + std::to_string(n));
    return w->nums;
  }
  if (const Param* c = params.find("constantwidth"); c && !c->nums.empty()) return std::vector<double>(n, c->nums[0]);
  return std::vector<double>(n, 1.0);
}

}  // namespace

void RiBuilder::Points(const ParamList& given) {
  ParamList own;
  const ParamList& params = inCamera(given, own);
  requireWorld("Points");
  const Param* P = params.find("P");
  if (!P || P->nums.size() % 3 != 0) throw SceneError(loc_, "Points needs \"P\" (3 numbers a point)");
  const size_t n = P->nums.size() / 3;
  const std::vector<double> w = widthsOf(params, n, loc_, "Points");
  const double scale = meanStretch(cur_.xform);
  std::vector<V3f> centre(n);
  std::vector<float> radius(n);
  Box3f box;
  for (size_t i = 0; i < n; ++i) {
    const V3d c = V3d(P->nums[i * 3], P->nums[i * 3 + 1], P->nums[i * 3 + 2]) * cur_.xform;
    if (!finite(c.x) || !finite(c.y) || !finite(c.z) || !(w[i] >= 0) || !finite(w[i]))
      throw SceneError(loc_, "Points: point " + std::to_string(i) + " or its width is not finite");
    centre[i] = V3f(c);
    radius[i] = float(0.5 * w[i] * scale);
    box.extendBy(centre[i]);
  }
  // Batches of up to 64 points near one another, so that a batch touches
  // few buckets: the Morton order of the centres in their bound (10 bits
  // an axis; ties by index). At later times of a motion block, the first
  // time's batches (the same points in each).
  std::vector<uint32_t> order;
  if (inMotion_ && motionPrims_ > 0 && motionPointOrder_.size() == n) {
    order = motionPointOrder_;
  } else {
    auto spread = [](uint32_t x) {  // 10 bits to every third of 30
      x &= 0x3ff;
      x = (x | (x << 16)) & 0x30000ff, x = (x | (x << 8)) & 0x300f00f;
      x = (x | (x << 4)) & 0x30c30c3, x = (x | (x << 2)) & 0x9249249;
      return x;
    };
    const V3f size = box.size();
    auto cell = [&](float p, float lo, float extent) {
      return extent > 0.f ? uint32_t(std::clamp((p - lo) / extent * 1023.f, 0.f, 1023.f)) : 0u;
    };
    std::vector<std::pair<uint32_t, uint32_t>> key(n);
    for (size_t i = 0; i < n; ++i)
      key[i] = {spread(cell(centre[i].x, box.min.x, size.x)) | (spread(cell(centre[i].y, box.min.y, size.y)) << 1) |
                    (spread(cell(centre[i].z, box.min.z, size.z)) << 2),
                uint32_t(i)};
    std::sort(key.begin(), key.end());
    order.resize(n);
    for (size_t i = 0; i < n; ++i) order[i] = key[i].second;
    if (inMotion_) motionPointOrder_ = order;
  }
  // Primitive variables: one value a point (vertex, varying) or one for
  // all (constant, uniform); Cs and Os are colours whatever their
  // declaration.
  std::vector<PointCloud::Var> vars;
  for (const Param& p : params.items()) {
    if (p.name == "P" || p.name == "width" || p.name == "constantwidth") continue;
    const bool colour = p.name == "Cs" || p.name == "Os";
    const int comps = colour ? 3 : p.decl && !p.decl->isString() && p.decl->arraySize == 1 ? p.decl->components() : 0;
    const size_t per = p.nums.size() == n * size_t(comps) ? 1 : 0;
    if ((comps != 1 && comps != 3) || (per == 0 && p.nums.size() != size_t(comps))) {
      diag_.warn("points primvar " + p.name, p.loc,
                 "primitive variable \"" + p.name + "\" on Points needs a float or triple declaration and one value "
                 "for each of the " + std::to_string(n) + " points, or one for all; ignored");
      continue;
    }
    PointCloud::Var var{p.name, comps, {}};
    var.values.resize(n * size_t(comps));
    for (size_t i = 0; i < n; ++i)
      for (int c = 0; c < comps; ++c) var.values[i * size_t(comps) + size_t(c)] = float(p.nums[per * i * size_t(comps) + size_t(c)]);
    vars.push_back(std::move(var));
  }
  constexpr size_t kBatch = 64;
  std::vector<std::unique_ptr<spangle::Surface>> v;
  for (size_t b = 0; b < n; b += kBatch) {
    const size_t e = std::min(n, b + kBatch);
    std::vector<V3f> c;
    std::vector<float> r;
    std::vector<PointCloud::Var> bv;
    for (const PointCloud::Var& x : vars) bv.push_back(PointCloud::Var{x.name, x.comps, {}});
    for (size_t k = b; k < e; ++k) {
      c.push_back(centre[order[k]]), r.push_back(radius[order[k]]);
      for (size_t q = 0; q < vars.size(); ++q)
        for (int j = 0; j < vars[q].comps; ++j)
          bv[q].values.push_back(vars[q].values[size_t(order[k]) * size_t(vars[q].comps) + size_t(j)]);
    }
    v.push_back(std::make_unique<PointCloud>(std::move(c), std::move(r), std::move(bv), sharedAttrs(), flipNormals()));
  }
  addSurfaces(std::move(v), "Points");
}

void RiBuilder::Curves(const std::string& type, const std::vector<int>& nvertices, const std::string& wrap,
                       const ParamList& given) {
  ParamList own;
  const ParamList& params = inCamera(given, own);
  requireWorld("Curves");
  if (type != "linear" && type != "cubic") throw SceneError(loc_, "Curves type \"" + type + "\" (linear or cubic)");
  if (wrap != "periodic" && wrap != "nonperiodic")
    throw SceneError(loc_, "Curves wrap \"" + wrap + "\" (periodic or nonperiodic)");
  const bool cubic = type == "cubic", periodic = wrap == "periodic";
  const Attributes& a = *cur_.attrs;
  const PatchBasis basis = basisOf(a.vbasis, a.vstep);
  const Param* P = params.find("P");
  if (!P || P->nums.size() % 3 != 0) throw SceneError(loc_, "Curves needs \"P\" (3 numbers a point)");
  size_t total = 0, varying = 0;
  for (int n : nvertices) {
    if (n < (cubic ? 4 : 2) || n > (1 << 24)) throw SceneError(loc_, "Curves: a curve needs at least " +
                                                                      std::string(cubic ? "4" : "2") + " vertices");
    if (cubic && !periodic && (n - 4) % basis.step != 0)
      throw SceneError(loc_, "Curves: a nonperiodic cubic curve of " + std::to_string(n) +
                                 " vertices does not fit the basis step " + std::to_string(basis.step));
    const int s = !cubic ? (periodic ? n : n - 1) : (periodic ? n / basis.step : (n - 4) / basis.step + 1);
    total += size_t(n);
    varying += size_t(periodic ? s : s + 1);
  }
  if (P->nums.size() != total * 3)
    throw SceneError(loc_, "Curves: \"P\" has " + std::to_string(P->nums.size() / 3) + " points for " +
                               std::to_string(total) + " vertices");
  // "width" is varying (one per segment end); "constantwidth" one for all.
  std::vector<double> w;
  if (const Param* wp = params.find("width")) {
    if (wp->nums.size() != varying)
      throw SceneError(loc_, "Curves: \"width\" has " + std::to_string(wp->nums.size()) + " values for " +
                                 std::to_string(varying) + " varying points");
    w = wp->nums;
  } else {
    w = widthsOf(params, varying, loc_, "Curves");
  }
  // Primitive variables by storage class: constant (one), uniform (one a
  // curve), varying (one a segment end), vertex (one a control point,
  // interpolated by the basis); facevarying and facevertex as varying and
  // vertex. Cs and Os are colours whatever their declaration.
  struct CurveParam {
    const Param* p;
    int comps;
    CurveRibbon::Var::Kind kind;
    bool perCurve;  // uniform
  };
  ClassCounts counts;
  counts.uniform = nvertices.size();
  counts.varying = counts.faceVarying = varying;
  counts.vertex = counts.faceVertex = total;
  std::vector<CurveParam> cvars;
  for (const Param& p : params.items()) {
    if (p.name == "P" || p.name == "width" || p.name == "constantwidth" || p.name == "N") continue;
    if (p.name == "st") {
      diag_.warn("curves st", p.loc, "\"st\" on Curves is not used: a ribbon's s and t are its u and v; ignored");
      continue;
    }
    const std::optional<CheckedVar> c = checkVar(p, counts, "Curves request", UserComps::FloatsAndTriples, diag_);
    if (!c) continue;
    const bool vertex = c->cls == PClass::Vertex || c->cls == PClass::FaceVertex;
    const bool vary = c->cls == PClass::Varying || c->cls == PClass::FaceVarying;
    cvars.push_back({&p, c->comps,
                     vertex ? CurveRibbon::Var::Vertex : vary ? CurveRibbon::Var::Varying : CurveRibbon::Var::Constant,
                     c->cls == PClass::Uniform});
  }
  const double scale = meanStretch(cur_.xform);
  std::vector<CurveSet::Var> vars;
  for (const CurveParam& cp : cvars) {
    CurveSet::Var var{cp.p->name, cp.comps, cp.kind, cp.perCurve, {}};
    var.values.reserve(cp.p->nums.size());
    for (double x : cp.p->nums) var.values.push_back(float(x));
    vars.push_back(std::move(var));
  }
  std::vector<V3d> cps(total);
  for (size_t k = 0; k < total; ++k) {
    const V3d p = V3d(P->nums[k * 3], P->nums[k * 3 + 1], P->nums[k * 3 + 2]) * cur_.xform;
    if (!finite(p.x) || !finite(p.y) || !finite(p.z)) throw SceneError(loc_, "Curves: a point is not finite");
    cps[k] = p;
  }
  for (double& x : w) x *= scale;
  auto set = std::make_shared<const CurveSet>(std::move(cps), nvertices, cubic, basis, periodic, std::move(w),
                                              std::move(vars), sharedAttrs(), flipNormals());
  if (!inMotion_ && solids_.empty() && nvertices.size() > 2 * kFacesALeaf) {
    // Held once; its curves made into ribbons where buckets need them.
    addFaceRuns(std::move(set), "Curves");
    return;
  }
  std::vector<std::unique_ptr<spangle::Surface>> v;
  for (size_t c = 0; c < nvertices.size(); ++c) v.push_back(set->ribbon(c));
  addSurfaces(std::move(v), "Curves");
}

void RiBuilder::GeneralPolygon(const std::vector<int>& nverts, const ParamList& given) {
  ParamList own;
  const ParamList& params = inCamera(given, own);
  requireWorld("GeneralPolygon");
  PolygonMesh m;
  m.loopsPerFace = {int(nverts.size())};
  m.vertsPerLoop = nverts;
  long total = 0;
  for (int n : nverts) {
    if (n < 0 || n > (1 << 26)) throw SceneError(loc_, "GeneralPolygon vertex count out of range");
    total += n;
  }
  const Param* P = params.find("P");
  if (!P) throw SceneError(loc_, "GeneralPolygon has no \"P\"");
  if (size_t(total) * 3 != P->nums.size())
    throw SceneError(loc_, "GeneralPolygon loops have " + std::to_string(total) + " vertices but \"P\" has " +
                               std::to_string(P->nums.size() / 3));
  m.indices.resize(size_t(total));
  std::iota(m.indices.begin(), m.indices.end(), 0);
  m.params = params;
  addPolygons(std::move(m), "GeneralPolygon");
}

void RiBuilder::PointsPolygons(std::vector<int> nverts, std::vector<int> verts, ParamList params) {
  requireWorld("PointsPolygons");
  const bool shareable = !hasTypedPrimvars(params);
  typedToCamera(params);
  PolygonMesh m;
  m.loopsPerFace.assign(nverts.size(), 1);
  m.vertsPerLoop = std::move(nverts);
  m.indices = std::move(verts);
  m.params = std::move(params);
  addPolygons(std::move(m), "PointsPolygons", shareable);
}

void RiBuilder::PointsGeneralPolygons(std::vector<int> nloops, std::vector<int> nverts, std::vector<int> verts,
                                      ParamList params) {
  requireWorld("PointsGeneralPolygons");
  const bool shareable = !hasTypedPrimvars(params);
  typedToCamera(params);
  PolygonMesh m;
  m.loopsPerFace = std::move(nloops);
  m.vertsPerLoop = std::move(nverts);
  m.indices = std::move(verts);
  m.params = std::move(params);
  addPolygons(std::move(m), "PointsGeneralPolygons", shareable);
}

void RiBuilder::Basis(const PatchBasis& u, int ustep, const PatchBasis& v, int vstep) {
  if (ustep < 1 || vstep < 1 || ustep > 16 || vstep > 16) throw SceneError(loc_, "Basis steps must be 1..16");
  Attributes& a = mutAttrs();
  std::copy(u.m, u.m + 16, a.ubasis);
  std::copy(v.m, v.m + 16, a.vbasis);
  a.ustep = ustep;
  a.vstep = vstep;
}

namespace {
PatchBasis basisOf(const double* m, int step) {
  PatchBasis b;
  std::copy(m, m + 16, b.m);
  b.step = step;
  return b;
}
}  // namespace

void RiBuilder::Patch(const std::string& type, const ParamList& given) {
  ParamList own;
  const ParamList& params = inCamera(given, own);
  requireWorld("Patch");
  const int n = type == "bicubic" ? 4 : 2;
  patchMesh("Patch", type, n, false, n, false, params);
}

void RiBuilder::PatchMesh(const std::string& type, int nu, const std::string& uwrap, int nv, const std::string& vwrap,
                          const ParamList& given) {
  ParamList own;
  const ParamList& params = inCamera(given, own);
  requireWorld("PatchMesh");
  if (type != "bilinear" && type != "bicubic")
    throw SceneError(loc_, "unknown patch type \"" + type + "\" (bilinear or bicubic)");
  auto wrap = [&](const std::string& w) {
    if (w != "periodic" && w != "nonperiodic")
      throw SceneError(loc_, "unknown wrap mode \"" + w + "\" (periodic or nonperiodic)");
    return w == "periodic";
  };
  patchMesh("PatchMesh", type, nu, wrap(uwrap), nv, wrap(vwrap), params);
}

void RiBuilder::patchMesh(const char* request, const std::string& type, int nu, bool uperiodic, int nv, bool vperiodic,
                          const ParamList& params) {
  if (type != "bilinear" && type != "bicubic")
    throw SceneError(loc_, "unknown patch type \"" + type + "\" (bilinear or bicubic)");
  PatchMeshDesc m;
  m.bicubic = type == "bicubic";
  m.nu = nu, m.nv = nv;
  m.uperiodic = uperiodic, m.vperiodic = vperiodic;
  const Attributes& a = *cur_.attrs;
  m.ubasis = basisOf(a.ubasis, a.ustep);
  m.vbasis = basisOf(a.vbasis, a.vstep);
  m.params = params;
  if (!inMotion_ && solids_.empty()) {
    // A large mesh is held once; its patches made where buckets need them.
    if (auto faces = makePatchMeshFaces(std::move(m), cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, 2 * kFacesALeaf)) {
      addFaceRuns(std::move(faces), request);
      return;
    }
  }
  std::vector<std::unique_ptr<spangle::Surface>> v;
  makePatchMesh(m, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, v);
  addSurfaces(std::move(v), request);
}

void RiBuilder::Geometry(const std::string& type, const ParamList& given) {
  ParamList own;
  const ParamList& params = inCamera(given, own);
  requireWorld("Geometry");
  if (type == "sweptsphere") {
    // spangle's extension (README): Geometry "sweptsphere" "P" [x0 y0 z0
    // x1 y1 z1] "radius" [r] or [r0 r1]: Patel and Hubbold's swept sphere.
    const Param* P = params.find("P");
    const Param* R = params.find("radius");
    if (!P || P->nums.size() != 6) throw SceneError(loc_, "Geometry \"sweptsphere\" needs \"P\" [x0 y0 z0 x1 y1 z1]");
    if (!R || R->nums.empty() || R->nums.size() > 2)
      throw SceneError(loc_, "Geometry \"sweptsphere\" needs \"radius\" [r] or [r0 r1]");
    for (double x : P->nums)
      if (!finite(x)) throw SceneError(loc_, "Geometry \"sweptsphere\" needs finite points");
    const double r0 = R->nums[0], r1 = R->nums.size() == 2 ? R->nums[1] : R->nums[0];
    if (!finite(r0) || !finite(r1) || !(r0 > 0) || !(r1 > 0))
      throw SceneError(loc_, "Geometry \"sweptsphere\" needs radii above 0");
    for (const Param& p : params.items())
      if (p.name != "P" && p.name != "radius")
        diag_.warn("sweptsphere param " + p.name, p.loc, "Geometry \"sweptsphere\" takes no \"" + p.name + "\"; ignored");
    std::vector<std::unique_ptr<spangle::Surface>> v;
    for (const QuadricPiece& piece : sweptSphere(V3d(P->nums[0], P->nums[1], P->nums[2]), r0,
                                                 V3d(P->nums[3], P->nums[4], P->nums[5]), r1))
      v.push_back(std::make_unique<spangle::Quadric>(piece.q, piece.frame * cur_.xform, sharedAttrs(), flipNormals()));
    addSurfaces(std::move(v), "Geometry");
    return;
  }
  if (type != "teapot") {
    diag_.warn("geometry " + type, loc_, "Geometry \"" + type + "\" is not known (teapot, sweptsphere are); ignored");
    return;
  }
  for (const Param& p : params.items())
    diag_.warn("teapot param " + p.name, p.loc, "Geometry \"teapot\" takes no \"" + p.name + "\"; ignored");
  // Bezier patches whatever the current Basis.
  std::vector<std::unique_ptr<spangle::Surface>> v;
  for (const auto& patch : newellTeapot()) {
    PatchMeshDesc m;
    basisFromName("bezier", m.ubasis);
    basisFromName("bezier", m.vbasis);
    Param P;
    P.name = "P";
    P.loc = loc_;
    for (const V3d& q : patch) P.nums.insert(P.nums.end(), {q.x, q.y, q.z});
    m.params.items().push_back(std::move(P));
    makePatchMesh(m, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, v);
  }
  addSurfaces(std::move(v), "Geometry");
}

void RiBuilder::NuPatch(const NuPatchDesc& given) {
  requireWorld("NuPatch");
  NuPatchDesc own;
  const NuPatchDesc* n = &given;
  if (hasTypedPrimvars(given.params)) own = given, typedToCamera(own.params), n = &own;
  if (!inMotion_ && solids_.empty()) {
    // A large NuPatch is held once; its spans made where buckets need them.
    if (auto faces = makeNuPatchFaces(*n, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, 2 * kFacesALeaf)) {
      addFaceRuns(std::move(faces), "NuPatch");
      return;
    }
  }
  std::vector<std::unique_ptr<spangle::Surface>> v;
  makeNuPatch(*n, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, v);
  addSurfaces(std::move(v), "NuPatch");
}

void RiBuilder::SubdivisionMesh(const SubdivMeshDesc& given) {
  requireWorld("SubdivisionMesh");
  SubdivMeshDesc own;
  const SubdivMeshDesc* m = &given;
  if (hasTypedPrimvars(given.params)) own = given, typedToCamera(own.params), m = &own;
  if (!inMotion_ && solids_.empty() && m->verts.size() > 2 * kFacesALeaf) {
    // Held once; its sub-faces (one per face corner) made where buckets need them.
    addFaceRuns(makeSubdivisionFaces(*m, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_), "SubdivisionMesh");
    return;
  }
  std::vector<std::unique_ptr<spangle::Surface>> v;
  makeSubdivisionMesh(*m, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, v);
  addSurfaces(std::move(v), "SubdivisionMesh");
}

void RiBuilder::TrimCurve() {
  diag_.warn("trim curves", loc_, "TrimCurve is not applied yet: NURBS render untrimmed");
}

}  // namespace spangle

namespace spangle {

void RiBuilder::Blobby(int nleaf, const std::vector<int>& code, const std::vector<double>& floats,
                       const std::vector<std::string>& strings, const ParamList& given) {
  requireWorld("Blobby");
  // Repelling planes: the depth map's surface depth less the point's, along
  // the map's view (world space through the map's camera).
  const M44d objectToWorld = cur_.xform * options_.worldToCamera.inverse();
  std::map<std::string, std::shared_ptr<const DepthMap>> maps;
  for (size_t c = 0; c + 2 < code.size(); ++c)
    if (code[c] == 1003 && code[c + 1] >= 0 && size_t(code[c + 1]) < strings.size()) {
      const std::string& name = strings[size_t(code[c + 1])];
      if (maps.count(name)) continue;
      std::string why;
      auto map = readDepthMap(besideScene(name, loc_), &why);
      if (!map)
        diag_.warn("blobby plane " + name, loc_,
                   "Blobby: repelling plane map \"" + name + "\" cannot be read (" + why +
                       "); the plane is z = 0 of object space, as Aqsis takes it");
      maps[name] = map;
    }
  auto plane = [&](const std::string& name, const V3d& p) {
    const auto it = maps.find(name);
    if (it == maps.end() || !it->second) return -p.z;
    const DepthMap& m = *it->second;
    const V3d w = p * objectToWorld;
    double X, Y;
    if (!m.raster(w, X, Y) || !(X >= 0 && Y >= 0 && X < m.width && Y < m.height)) return 1e30;
    const float z = m.z[size_t(int(Y)) * size_t(m.width) + size_t(int(X))];
    return std::isfinite(z) ? double(z) - m.depth(w) : 1e30;
  };
  std::unique_ptr<BlobbyField> field;
  try {
    field = std::make_unique<BlobbyField>(nleaf, code, floats, strings, plane);
  } catch (const std::invalid_argument& e) {
    throw SceneError(loc_, std::string("Blobby: ") + e.what());
  }
  // The lattice: cells of about a pixel (more where ShadingRate is
  // coarse) where the field's bound is nearest the eye.
  const Camera cam(options_);
  const Box3f cb = boxThrough(field->bound().min, field->bound().max, cur_.xform);
  if (cam.perspective() && cb.max.z < options_.nearClip) return;  // wholly behind the eye
  const double zNear = std::max({double(cb.min.z), double(options_.nearClip), 1e-6});
  const double ppu = cam.perspective() ? double(cam.pixelsPerUnit()) / zNear : double(cam.pixelsPerUnit());
  const double pixels = std::clamp(std::sqrt(double(cur_.attrs->shadingRate)), 0.5, 4.0);
  const double cell = pixels / std::max(ppu, 1e-30) / std::max(meanStretch(cur_.xform), 1e-30);
  std::vector<V3d> pts;
  std::vector<int> tris;
  field->polygonize(cell, 256, pts, tris);
  if (tris.empty()) return;  // the field never reaches the threshold
  PolygonMesh m;
  m.loopsPerFace.assign(tris.size() / 3, 1);
  m.vertsPerLoop.assign(tris.size() / 3, 3);
  m.indices = tris;
  const size_t n = pts.size();
  auto add = [&](const std::string& name, const char* decl, std::vector<double> nums) {
    Param p;
    p.name = name;
    p.decl = parseDeclaration(decl)->decl;
    p.nums = std::move(nums);
    p.loc = loc_;
    m.params.items().push_back(std::move(p));
  };
  std::vector<double> P(n * 3), N(n * 3);
  const double h = 0.25 * cell;
  for (size_t i = 0; i < n; ++i) {
    V3d g = -field->gradient(pts[i], h);
    g = g.length2() > 0 ? g.normalized() : V3d(0, 0, 1);
    for (int c = 0; c < 3; ++c) P[i * 3 + size_t(c)] = pts[i][c], N[i * 3 + size_t(c)] = g[c];
  }
  add("P", "vertex point", std::move(P));
  add("N", "vertex normal", std::move(N));
  // Primitive variables: a value a leaf (vertex, varying) blended by the
  // leaves' fields where each point is; one for the whole (constant,
  // uniform) as it is.
  std::vector<double> w(size_t(std::max(1, nleaf)));
  for (const Param& p : given.items()) {
    if (p.name == "P" || p.name == "N") continue;
    if (!p.decl || p.decl->isString() || p.decl->arraySize != 1) {
      diag_.warn("blobby primvar " + p.name, p.loc, "Blobby: primitive variable \"" + p.name +
                                                        "\" needs a numeric declaration; ignored");
      continue;
    }
    const size_t comps = size_t(p.decl->components());
    const bool perLeaf = p.decl->cls == PClass::Vertex || p.decl->cls == PClass::Varying ||
                         p.decl->cls == PClass::FaceVarying || p.decl->cls == PClass::FaceVertex;
    if (p.nums.size() != comps * (perLeaf ? size_t(nleaf) : 1)) {
      diag_.warn("blobby primvar " + p.name, p.loc, "Blobby: primitive variable \"" + p.name + "\" has " +
                                                        std::to_string(p.nums.size()) + " numbers, not " +
                                                        std::to_string(comps * (perLeaf ? size_t(nleaf) : 1)) +
                                                        " (one value a leaf, or one); ignored");
      continue;
    }
    Param out = p;
    if (!perLeaf) {
      out.decl->cls = PClass::Constant;
      m.params.items().push_back(std::move(out));
      continue;
    }
    out.decl->cls = PClass::Vertex;
    out.nums.assign(n * comps, 0.0);
    for (size_t i = 0; i < n; ++i) {
      field->leafValues(pts[i], w.data());
      double sum = 0;
      for (int k = 0; k < nleaf; ++k) sum += std::max(0.0, w[size_t(k)]);
      for (int k = 0; k < nleaf; ++k) {
        const double wk = sum > 0 ? std::max(0.0, w[size_t(k)]) / sum : 1.0 / nleaf;
        for (size_t c = 0; c < comps; ++c) out.nums[i * comps + c] += wk * p.nums[size_t(k) * comps + c];
      }
    }
    m.params.items().push_back(std::move(out));
  }
  const bool shareable = !hasTypedPrimvars(m.params);
  typedToCamera(m.params);
  addPolygons(std::move(m), "Blobby", shareable);
}

}  // namespace spangle
