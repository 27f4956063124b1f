#include "dicing/subdivision.h"

#include "dicing/face_source.h"
#include "dicing/primvars.h"

#include <opensubdiv/bfr/refinerSurfaceFactory.h>
#include <opensubdiv/bfr/surfaceFactoryCache.h>
#include <opensubdiv/bfr/surface.h>
#include <opensubdiv/far/primvarRefiner.h>
#include <opensubdiv/far/topologyDescriptor.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <map>
#include <mutex>
#include <shared_mutex>

namespace spangle {

namespace Far = OpenSubdiv::Far;
namespace Bfr = OpenSubdiv::Bfr;
namespace Sdc = OpenSubdiv::Sdc;

namespace {

/// A primitive variable of the mesh, by storage class.
struct SubdivVar {
  std::string name;
  PClass cls = PClass::Vertex;
  int comps = 1;
  std::vector<double> data;  // per vertex / face / face-vertex (welded for facevarying) / one
  int fvarChannel = -1;
};

/// The validated topology, ready for Far.
struct Topology {
  Sdc::SchemeType scheme = Sdc::SCHEME_CATMARK;
  Sdc::Options options;
  int numVerts = 0;
  std::vector<int> nverts, verts;
  std::vector<int> creasePairs;
  std::vector<float> creaseWeights;
  std::vector<int> corners;
  std::vector<float> cornerWeights;
  std::vector<int> holes;
  std::vector<std::vector<int>> fvarIndices;  // per channel, per face-vertex
  std::vector<int> fvarValues;                // per channel: number of values
};

Topology validate(const SubdivMeshDesc& m, int numVerts, const FileLoc& loc, Diagnostics& diag) {
  Topology t;
  if (m.scheme == "catmull-clark") t.scheme = Sdc::SCHEME_CATMARK;
  else if (m.scheme == "loop") t.scheme = Sdc::SCHEME_LOOP;
  else if (m.scheme == "bilinear") t.scheme = Sdc::SCHEME_BILINEAR;
  else throw SceneError(loc, "unknown subdivision scheme \"" + m.scheme + "\" (catmull-clark, loop, bilinear)");
  t.numVerts = numVerts;
  t.nverts = m.nverts;
  t.verts = m.verts;
  size_t total = 0;
  for (size_t f = 0; f < m.nverts.size(); ++f) {
    const int n = m.nverts[f];
    if (n < 3 || n > 1024)
      throw SceneError(loc, "SubdivisionMesh face " + std::to_string(f) + " has " + std::to_string(n) + " vertices");
    if (t.scheme == Sdc::SCHEME_LOOP && n != 3)
      throw SceneError(loc, "the loop scheme needs triangles; face " + std::to_string(f) + " has " + std::to_string(n) +
                                " vertices");
    total += size_t(n);
  }
  if (total != m.verts.size())
    throw SceneError(loc, "SubdivisionMesh faces have " + std::to_string(total) + " vertices but " +
                              std::to_string(m.verts.size()) + " indices are given");
  // Indices in range, no repeated vertex in a face. An edge used twice in
  // one direction or by more than two faces (non-manifold, or faces
  // oriented against each other) renders, as OpenSubdiv allows: its faces
  // meet along the edge's sharp limit curve (Far makes it a sharp crease,
  // its vertices non-manifold corners), each face shaded on its own. Said
  // once, with the first such edge.
  size_t at = 0;
  for (size_t f = 0; f < m.nverts.size(); ++f) {
    const int n = m.nverts[f];
    const int* fv = m.verts.data() + at;
    for (int k = 0; k < n; ++k) {
      const int v = fv[k];
      if (v < 0 || v >= numVerts)
        throw SceneError(loc, "SubdivisionMesh vertex index " + std::to_string(v) + " out of range (" +
                                  std::to_string(numVerts) + " points)");
      for (int j = 0; j < k; ++j)
        if (fv[j] == v)
          throw SceneError(loc, "SubdivisionMesh face " + std::to_string(f) + " uses vertex " + std::to_string(v) +
                                    " twice");
    }
    at += size_t(n);
  }
  // Each use of an edge, in the faces' order: sorted by the edge, the
  // first use at which it has been used twice in one direction or more
  // than twice in all is the one said.
  struct Use {
    uint64_t edge;  // (lo << 32) | hi
    size_t order;
    bool forward;   // lo to hi
  };
  std::vector<Use> uses;
  uses.reserve(m.verts.size());
  at = 0;
  for (size_t f = 0; f < m.nverts.size(); ++f) {
    const int n = m.nverts[f];
    for (int k = 0; k < n; ++k) {
      const uint32_t v = uint32_t(m.verts[at + size_t(k)]), w = uint32_t(m.verts[at + size_t((k + 1) % n)]);
      uses.push_back({(uint64_t(std::min(v, w)) << 32) | std::max(v, w), at + size_t(k), v < w});
    }
    at += size_t(n);
  }
  std::sort(uses.begin(), uses.end(), [](const Use& a, const Use& b) {
    return a.edge != b.edge ? a.edge < b.edge : a.order < b.order;
  });
  size_t firstBad = SIZE_MAX;
  std::string nonManifold;
  for (size_t i = 0; i < uses.size();) {
    size_t j = i;
    int fwd = 0, back = 0;
    for (; j < uses.size() && uses[j].edge == uses[i].edge; ++j) {
      const int here = uses[j].forward ? ++fwd : ++back, other = uses[j].forward ? back : fwd;
      const bool twice = here > 1, many = here + other > 2;
      if ((twice || many) && uses[j].order < firstBad) {
        firstBad = uses[j].order;
        const uint32_t lo = uint32_t(uses[j].edge >> 32), hi = uint32_t(uses[j].edge);
        const uint32_t v = uses[j].forward ? lo : hi, w = uses[j].forward ? hi : lo;
        nonManifold = "edge " + std::to_string(v) + "-" + std::to_string(w) +
                      (many ? " is shared by more than two faces" : " is used twice in the same direction");
      }
    }
    i = j;
  }
  std::vector<Use>().swap(uses);
  if (!nonManifold.empty())
    diag.warn("subdivision non-manifold", loc,
              "SubdivisionMesh " + nonManifold + " (non-manifold or inconsistently oriented faces): rendered as "
              "OpenSubdiv refines it, the faces meeting along a sharp crease there");
  // Tags.
  t.options.SetVtxBoundaryInterpolation(Sdc::Options::VTX_BOUNDARY_NONE);  // RISpec: without interpolateboundary
  t.options.SetFVarLinearInterpolation(Sdc::Options::FVAR_LINEAR_CORNERS_ONLY);
  const size_t ntags = m.tags.size();
  const size_t per = ntags && m.nargs.size() == 3 * ntags ? 3 : 2;
  if (ntags && m.nargs.size() != per * ntags)
    throw SceneError(loc, "SubdivisionMesh tags need 2 (or 3) argument counts each: " + std::to_string(ntags) +
                              " tags, " + std::to_string(m.nargs.size()) + " counts");
  size_t ia = 0, fa = 0, sa = 0;
  for (size_t k = 0; k < ntags; ++k) {
    const int ni = m.nargs[k * per], nf = m.nargs[k * per + 1], ns = per == 3 ? m.nargs[k * per + 2] : 0;
    if (ni < 0 || nf < 0 || ns < 0 || ia + size_t(ni) > m.intargs.size() || fa + size_t(nf) > m.floatargs.size() ||
        sa + size_t(ns) > m.stringargs.size())
      throw SceneError(loc, "SubdivisionMesh tag \"" + m.tags[k] + "\" has more arguments than were given");
    const int* I = m.intargs.data() + ia;
    const double* F = m.floatargs.data() + fa;
    const std::string& tag = m.tags[k];
    auto vertexOk = [&](int v) {
      if (v < 0 || v >= numVerts) throw SceneError(loc, "SubdivisionMesh " + tag + " vertex " + std::to_string(v) + " out of range");
    };
    if (tag == "interpolateboundary") {
      const int mode = ni ? I[0] : 1;
      t.options.SetVtxBoundaryInterpolation(mode == 0   ? Sdc::Options::VTX_BOUNDARY_NONE
                                            : mode == 2 ? Sdc::Options::VTX_BOUNDARY_EDGE_ONLY
                                                        : Sdc::Options::VTX_BOUNDARY_EDGE_AND_CORNER);
    } else if (tag == "facevaryinginterpolateboundary") {
      const int mode = ni ? I[0] : 1;
      t.options.SetFVarLinearInterpolation(mode == 0   ? Sdc::Options::FVAR_LINEAR_NONE
                                           : mode == 2 ? Sdc::Options::FVAR_LINEAR_BOUNDARIES
                                           : mode == 3 ? Sdc::Options::FVAR_LINEAR_ALL
                                                       : Sdc::Options::FVAR_LINEAR_CORNERS_ONLY);
    } else if (tag == "facevaryingpropagatecorners") {
      if (!ni || I[0]) t.options.SetFVarLinearInterpolation(Sdc::Options::FVAR_LINEAR_CORNERS_PLUS1);
    } else if (tag == "crease") {
      if (ni < 2 || nf < 1) throw SceneError(loc, "SubdivisionMesh crease needs a vertex chain and a sharpness");
      for (int i = 0; i + 1 < ni; ++i) {
        vertexOk(I[i]), vertexOk(I[i + 1]);
        t.creasePairs.push_back(I[i]);
        t.creasePairs.push_back(I[i + 1]);
        t.creaseWeights.push_back(float(F[std::min(i, nf - 1)]));
      }
    } else if (tag == "corner") {
      if (nf < 1) throw SceneError(loc, "SubdivisionMesh corner needs a sharpness");
      for (int i = 0; i < ni; ++i) {
        vertexOk(I[i]);
        t.corners.push_back(I[i]);
        t.cornerWeights.push_back(float(F[std::min(i, nf - 1)]));
      }
    } else if (tag == "creasemethod") {
      const std::string method = ns ? m.stringargs[sa] : "";
      if (method == "chaikin")
        t.options.SetCreasingMethod(Sdc::Options::CREASE_CHAIKIN);
      else if (method == "normal" || method == "uniform")
        t.options.SetCreasingMethod(Sdc::Options::CREASE_UNIFORM);
      else
        diag.warn("creasemethod " + method, loc, "SubdivisionMesh creasemethod \"" + method + "\" is unknown; uniform creasing used");
    } else if (tag == "hole") {
      for (int i = 0; i < ni; ++i) {
        if (I[i] < 0 || I[i] >= int(m.nverts.size())) throw SceneError(loc, "SubdivisionMesh hole face out of range");
        t.holes.push_back(I[i]);
      }
    } else {
      diag.warn("subdivision tag " + tag, loc, "SubdivisionMesh tag \"" + tag + "\" is not supported; ignored");
    }
    ia += size_t(ni), fa += size_t(nf), sa += size_t(ns);
  }
  return t;
}

std::unique_ptr<Far::TopologyRefiner> refinerOf(const Topology& t, const FileLoc& loc) {
  Far::TopologyDescriptor d;
  d.numVertices = t.numVerts;
  d.numFaces = int(t.nverts.size());
  d.numVertsPerFace = t.nverts.data();
  d.vertIndicesPerFace = t.verts.data();
  d.numCreases = int(t.creaseWeights.size());
  d.creaseVertexIndexPairs = t.creasePairs.data();
  d.creaseWeights = t.creaseWeights.data();
  d.numCorners = int(t.corners.size());
  d.cornerVertexIndices = t.corners.data();
  d.cornerWeights = t.cornerWeights.data();
  d.numHoles = int(t.holes.size());
  d.holeIndices = t.holes.data();
  std::vector<Far::TopologyDescriptor::FVarChannel> ch(t.fvarIndices.size());
  for (size_t c = 0; c < ch.size(); ++c) {
    ch[c].numValues = t.fvarValues[c];
    ch[c].valueIndices = t.fvarIndices[c].data();
  }
  d.numFVarChannels = int(ch.size());
  d.fvarChannels = ch.empty() ? nullptr : ch.data();
  Far::TopologyRefinerFactory<Far::TopologyDescriptor>::Options o(t.scheme, t.options);
  std::unique_ptr<Far::TopologyRefiner> r(Far::TopologyRefinerFactory<Far::TopologyDescriptor>::Create(d, o));
  if (!r) throw SceneError(loc, "OpenSubdiv rejects this SubdivisionMesh's topology");
  return r;
}

using PD = Bfr::Surface<double>::PointDescriptor;

}  // namespace

/// Bfr's factory with a cache shared by the threads that prepare surfaces.
using SurfaceFactory = Bfr::RefinerSurfaceFactory<Bfr::SurfaceFactoryCacheThreaded<
    std::shared_mutex, std::shared_lock<std::shared_mutex>, std::unique_lock<std::shared_mutex>>>;

/// The mesh all of its sub-faces share: topology, limit surfaces, variables,
/// who owns each shared side and each corner. A face's limit surface is
/// made the first time it is evaluated (by whichever thread gets there
/// first): a mesh out of view costs its topology and bounds only.
class SubdivMesh {
 public:
  struct Face {
    Bfr::Parameterization param;
    Box3f ring;  ///< the control points the face's limit depends on (it lies in their hull)
    mutable std::once_flag once;
    mutable Bfr::Surface<double> vtx, var;
    mutable std::vector<Bfr::Surface<double>> fvar;  // per channel
    mutable std::vector<double> P;                   // patch points of P (camera space)
    mutable std::vector<std::vector<double>> vars;   // patch points per vertex/varying/facevarying variable
  };
  /// The sub-face coordinates -> the face's Bfr (u, v): a bilinear map of
  /// four points (then the sub-face conversion for n-gons). The same few
  /// for every face of a kind (quad corner k, triangle corner k, n-gon).
  struct Corners {
    double cu[4], cv[4];
  };
  /// One corner's quarter of a face (52 bytes: a mesh has one per face
  /// corner).
  struct Sub {
    int face = 0;
    int16_t corners = 0;  // its Corners in cornerSets
    int16_t bfrSub = -1;  // Bfr sub-face for n-gons (-1: none)
    int corner[4];        // ids of corners 00 10 01 11
    int ownerSub[4];
    int8_t ownerSide[4];
    bool reversed[4];
    bool open[4];  // no other sub-face has this side (the mesh's boundary)
  };
  std::vector<Corners> cornerSets;

  std::unique_ptr<Far::TopologyRefiner> refiner;
  std::unique_ptr<SurfaceFactory> factory;
  std::unique_ptr<Face[]> faces;
  std::vector<Sub> subs;
  std::vector<SubdivVar> vars;
  std::vector<double> Pc;  // camera-space points (double)
  bool needVarying = false;
  int fvarChannels = 0;
  /// Per corner id: the sub-face that evaluates it and which of its corners.
  std::vector<std::pair<int, int>> cornerOwner;

  /// Face f with its limit surfaces made.
  const Face& face(int f) const {
    const Face& F = faces[size_t(f)];
    std::call_once(F.once, [&] {
      prepare(f, F);
      ++prepared;
    });
    return F;
  }
  mutable std::atomic<int> prepared{0};  ///< faces whose limit surfaces were made
  void prepare(int f, const Face& face) const {
    factory->InitVertexSurface(f, &face.vtx);
    face.P.resize(size_t(face.vtx.GetNumPatchPoints()) * 3);
    face.vtx.PreparePatchPoints(Pc.data(), PD(3), face.P.data(), PD(3));
    if (needVarying) factory->InitVaryingSurface(f, &face.var);
    face.fvar.resize(size_t(fvarChannels));
    for (size_t c = 0; c < face.fvar.size(); ++c) factory->InitFaceVaryingSurface(f, &face.fvar[c], int(c));
    face.vars.resize(vars.size());
    for (size_t q = 0; q < vars.size(); ++q) {
      const SubdivVar& v = vars[q];
      const Bfr::Surface<double>* s = v.cls == PClass::Vertex        ? &face.vtx
                                      : v.cls == PClass::Varying     ? &face.var
                                      : v.cls == PClass::FaceVarying ? &face.fvar[size_t(v.fvarChannel)]
                                                                     : nullptr;
      if (!s || !s->IsValid()) continue;
      face.vars[q].resize(size_t(s->GetNumPatchPoints()) * size_t(v.comps));
      s->PreparePatchPoints(v.data.data(), PD(v.comps), face.vars[q].data(), PD(v.comps));
    }
  }

  /// (u, v) of sub-face s to the face's Bfr coordinates, with the Jacobian.
  void toFace(const Sub& s, double u, double v, double uv[2], double J[4]) const {
    const Corners& k = cornerSets[size_t(s.corners)];
    const double a = (1 - u) * (1 - v), b = u * (1 - v), c = (1 - u) * v, d = u * v;
    double x = k.cu[0] * a + k.cu[1] * b + k.cu[2] * c + k.cu[3] * d;
    double y = k.cv[0] * a + k.cv[1] * b + k.cv[2] * c + k.cv[3] * d;
    double xu = (k.cu[1] - k.cu[0]) * (1 - v) + (k.cu[3] - k.cu[2]) * v, xv = (k.cu[2] - k.cu[0]) * (1 - u) + (k.cu[3] - k.cu[1]) * u;
    double yu = (k.cv[1] - k.cv[0]) * (1 - v) + (k.cv[3] - k.cv[2]) * v, yv = (k.cv[2] - k.cv[0]) * (1 - u) + (k.cv[3] - k.cv[1]) * u;
    if (s.bfrSub >= 0) {
      // Normalized sub-face coordinates to the face's: affine.
      const Bfr::Parameterization p = faces[size_t(s.face)].param;
      double in[2] = {x, y}, o0[2], o1[2], o2[2], z[2] = {0, 0}, ex[2] = {1, 0}, ey[2] = {0, 1};
      p.ConvertNormalizedSubFaceToCoord(s.bfrSub, in, uv);
      p.ConvertNormalizedSubFaceToCoord(s.bfrSub, z, o0);
      p.ConvertNormalizedSubFaceToCoord(s.bfrSub, ex, o1);
      p.ConvertNormalizedSubFaceToCoord(s.bfrSub, ey, o2);
      const double ax = o1[0] - o0[0], ay = o1[1] - o0[1], bx = o2[0] - o0[0], by = o2[1] - o0[1];
      J[0] = ax * xu + bx * yu, J[1] = ax * xv + bx * yv;
      J[2] = ay * xu + by * yu, J[3] = ay * xv + by * yv;
      return;
    }
    uv[0] = x, uv[1] = y;
    J[0] = xu, J[1] = xv, J[2] = yu, J[3] = yv;
  }

  void eval(int sub, double u, double v, V3f& P, V3f& du, V3f& dv) const {
    const Sub& s = subs[size_t(sub)];
    const Face& f = face(s.face);
    double uv[2], J[4], p[3], pu[3], pv[3];
    toFace(s, u, v, uv, J);
    f.vtx.Evaluate(uv, f.P.data(), PD(3), p, pu, pv);
    P = V3f(float(p[0]), float(p[1]), float(p[2]));
    du = V3f(float(pu[0] * J[0] + pv[0] * J[2]), float(pu[1] * J[0] + pv[1] * J[2]), float(pu[2] * J[0] + pv[2] * J[2]));
    dv = V3f(float(pu[0] * J[1] + pv[0] * J[3]), float(pu[1] * J[1] + pv[1] * J[3]), float(pu[2] * J[1] + pv[2] * J[3]));
  }

  /// The position alone (eval's bits: Bfr's position weights do not depend
  /// on the derivatives asked for).
  V3f position(int sub, double u, double v) const {
    const Sub& s = subs[size_t(sub)];
    const Face& f = face(s.face);
    double uv[2], J[4], p[3];
    toFace(s, u, v, uv, J);
    f.vtx.Evaluate(uv, f.P.data(), PD(3), p);
    return V3f(float(p[0]), float(p[1]), float(p[2]));
  }

  /// Variable q at (u, v) of sub-face `sub`: `out` gets comps values.
  void evalVar(int sub, size_t q, double u, double v, double* out) const {
    const Sub& s = subs[size_t(sub)];
    const SubdivVar& var = vars[q];
    const Face& f = face(s.face);
    if (var.cls == PClass::Constant) {
      for (int c = 0; c < var.comps; ++c) out[c] = var.data[size_t(c)];
      return;
    }
    if (var.cls == PClass::Uniform) {
      for (int c = 0; c < var.comps; ++c) out[c] = var.data[size_t(s.face) * size_t(var.comps) + size_t(c)];
      return;
    }
    double uv[2], J[4];
    toFace(s, u, v, uv, J);
    const Bfr::Surface<double>& surf = var.cls == PClass::Vertex    ? f.vtx
                                       : var.cls == PClass::Varying ? f.var
                                                                    : f.fvar[size_t(var.fvarChannel)];
    surf.Evaluate(uv, f.vars[q].data(), PD(var.comps), out);
  }

  /// The point of sub-face `sub`'s side `side` at canonical parameter t, and
  /// its unit normal (zero where the derivatives are degenerate), as the
  /// side's owner evaluates them; the ends from the corner tables.
  V3f sidePoint(int sub, int side, double t, V3f* normal = nullptr) const {
    const Sub& s = subs[size_t(sub)];
    if (t <= 0 || t >= 1) {
      int a = s.corner[kSideEnds[side][0]], b = s.corner[kSideEnds[side][1]];
      const auto [o, c] = cornerOwner[size_t(t <= 0 ? std::min(a, b) : std::max(a, b))];
      if (!normal) return position(o, kCornerUV[c][0], kCornerUV[c][1]);
      V3f P, du, dv;
      eval(o, kCornerUV[c][0], kCornerUV[c][1], P, du, dv);
      *normal = unitNormal(du, dv);
      return P;
    }
    const int o = s.ownerSub[side], os = s.ownerSide[side];
    const Sub& own = subs[size_t(o)];
    double x = own.reversed[os] ? 1 - t : t, u, v;
    switch (os) {
      case 0: u = x, v = 0; break;
      case 1: u = 1, v = x; break;
      case 2: u = x, v = 1; break;
      default: u = 0, v = x; break;
    }
    if (!normal) return position(o, u, v);
    V3f P, du, dv;
    eval(o, u, v, P, du, dv);
    *normal = unitNormal(du, dv);
    return P;
  }
  static V3f unitNormal(const V3f& du, const V3f& dv) {
    const V3f n = du.cross(dv);
    return n.length2() > 1e-30f ? n.normalized() : V3f(0.f);
  }
};

namespace {

class SubdivFace final : public Surface {
 public:
  SubdivFace(std::shared_ptr<const SubdivMesh> mesh, int sub, std::shared_ptr<const Attributes> attrs, bool flip)
      : Surface(std::move(attrs), flip), mesh_(std::move(mesh)), sub_(sub) {}
  const char* typeName() const override { return "subdivision mesh"; }
  void eval(double u, double v, V3f& P, V3f& dPdu, V3f& dPdv) const override { mesh_->eval(sub_, u, v, P, dPdu, dPdv); }
  V3f position(double u, double v) const override { return mesh_->position(sub_, u, v); }
  const SubdivMesh& mesh() const { return *mesh_; }
  bool quickBound(Box3f& b) const override {
    b = mesh_->faces[size_t(mesh_->subs[size_t(sub_)].face)].ring;
    return true;
  }
  bool sideReversed(int s) const override { return mesh_->subs[size_t(sub_)].reversed[s]; }
  V3f sidePoint(int s, double t, V3f* N = nullptr) const override { return mesh_->sidePoint(sub_, s, t, N); }
  bool sideOpen(int s) const override { return mesh_->subs[size_t(sub_)].open[s]; }
  bool sharedSide(int s) const override { return true; }
  void sideVertex(int s, double t, Grid& g, size_t k) const override {
    // The position and the normal (which displacement moves it along) from
    // the side's owner, so every grid sharing the vertex has both bit for bit.
    V3f n;
    g.P[k] = mesh_->sidePoint(sub_, s, t, &n);
    if (n.length2() > 0.f) g.N[k] = g.Ng[k] = flipNormals() ? -n : n;
    // Continuous variables from the side's owner, at the same parameter.
    const SubdivMesh::Sub& me = mesh_->subs[size_t(sub_)];
    const int o = me.ownerSub[s], os = me.ownerSide[s];
    double x = mesh_->subs[size_t(o)].reversed[os] ? 1 - t : t, u, v;
    switch (os) {
      case 0: u = x, v = 0; break;
      case 1: u = 1, v = x; break;
      case 2: u = x, v = 1; break;
      default: u = 0, v = x; break;
    }
    fillAt(o, u, v, g, k, /*continuousOnly=*/true);
  }
  void fillVariables(Grid& g) const override {
    geometricNormals(g);
    const size_t n = size_t(g.verts());
    const Attributes& a = attributes();
    // Grid variables: the user ones.
    int user = 0;
    for (const SubdivVar& v : mesh_->vars)
      if (!isStd(v.name)) ++user;
    g.nvars = user;
    if (g.vars.size() < size_t(user)) g.vars.resize(size_t(user));
    int q = 0;
    for (const SubdivVar& v : mesh_->vars) {
      if (isStd(v.name)) continue;
      GridVar& gv = g.vars[size_t(q++)];
      gv.name = v.name;
      gv.comps = v.comps;
      gv.data.resize(n * size_t(v.comps));
    }
    for (size_t k = 0; k < n; ++k) {
      g.Cs[k] = a.Cs, g.Os[k] = a.Os;
      g.s[k] = g.u[k], g.t[k] = g.v[k];
      fillAt(sub_, g.u[k], g.v[k], g, k, false);
    }
  }

 private:
  /// Cs, Os, st, s, t: the grid's own (N is never one of the mesh's variables).
  static bool isStd(const std::string& n) { return standardComponents(n) > 0; }
  /// Writes the variables of sub-face `sub` at (u, v) into vertex k of g.
  void fillAt(int sub, double u, double v, Grid& g, size_t k, bool continuousOnly) const {
    double val[16];
    int q = 0;
    for (size_t i = 0; i < mesh_->vars.size(); ++i) {
      const SubdivVar& var = mesh_->vars[i];
      const bool user = !isStd(var.name);
      const bool continuous = var.cls == PClass::Vertex || var.cls == PClass::Varying || var.cls == PClass::Constant;
      if (continuousOnly && !continuous) {
        q += user;
        continue;
      }
      mesh_->evalVar(sub, i, u, v, val);
      if (var.name == "Cs") g.Cs[k] = C3f(float(val[0]), float(val[1]), float(val[2]));
      else if (var.name == "Os") g.Os[k] = C3f(float(val[0]), float(val[1]), float(val[2]));
      else if (var.name == "st") g.s[k] = float(val[0]), g.t[k] = float(val[1]);
      else if (var.name == "s") g.s[k] = float(val[0]);
      else if (var.name == "t") g.t[k] = float(val[0]);
      else {
        GridVar& gv = g.vars[size_t(q++)];
        for (int c = 0; c < var.comps; ++c) gv.data[k * size_t(var.comps) + size_t(c)] = float(val[c]);
      }
    }
  }
  std::shared_ptr<const SubdivMesh> mesh_;
  int sub_;
};

}  // namespace

namespace {

/// The mesh, checked, with its sub-faces and their sides' owners.
std::shared_ptr<const SubdivMesh> buildMesh(const SubdivMeshDesc& m, const M44d& toCamera, const FileLoc& loc,
                                            Diagnostics& diag) {
  const Param* P = m.params.find("P");
  if (!P) throw SceneError(loc, "SubdivisionMesh has no \"P\"");
  if (P->nums.size() % 3) throw SceneError(P->loc, "\"P\" needs a multiple of 3 values");
  const int numVerts = int(P->nums.size() / 3);
  Topology topo = validate(m, numVerts, loc, diag);
  const int nfaces = int(m.nverts.size());
  const size_t nfv = m.verts.size();

  auto mesh = std::make_shared<SubdivMesh>();
  // Primitive variables (their classes and sizes checked); facevarying ones
  // become face-varying channels, values welded where a vertex's values agree.
  ClassCounts counts;
  counts.uniform = size_t(nfaces);
  counts.varying = counts.vertex = size_t(numVerts);
  counts.faceVarying = counts.faceVertex = nfv;
  for (const Param& p : m.params.items()) {
    if (p.name == "P") continue;
    if (p.name == "N") {
      diag.warn("subdiv N", p.loc, "\"N\" on subdivision meshes is not used: normals come from the limit surface");
      continue;
    }
    const std::optional<CheckedVar> c = checkVar(p, counts, "subdivision mesh", UserComps::AnyNumeric, diag);
    if (!c) continue;
    SubdivVar v;
    v.name = p.name;
    v.cls = c->cls, v.comps = c->comps;
    if (v.cls == PClass::FaceVertex) v.cls = PClass::FaceVarying;
    if (v.cls == PClass::FaceVarying) {
      std::map<std::pair<int, std::vector<double>>, int> weld;
      std::vector<int> idx(nfv);
      for (size_t i = 0; i < nfv; ++i) {
        std::vector<double> val(p.nums.begin() + long(i * size_t(v.comps)), p.nums.begin() + long((i + 1) * size_t(v.comps)));
        auto key = std::make_pair(m.verts[i], val);
        auto it = weld.find(key);
        if (it == weld.end()) {
          it = weld.emplace(key, int(v.data.size() / size_t(v.comps))).first;
          v.data.insert(v.data.end(), val.begin(), val.end());
        }
        idx[i] = it->second;
      }
      v.fvarChannel = int(topo.fvarIndices.size());
      topo.fvarIndices.push_back(std::move(idx));
      topo.fvarValues.push_back(int(v.data.size() / size_t(v.comps)));
    } else {
      v.data = p.nums;
    }
    mesh->vars.push_back(std::move(v));
  }
  mesh->refiner = refinerOf(topo, loc);
  // Bfr approximates the regions around extraordinary vertices with
  // Gregory patches after `smooth` levels of refinement: at its default (2)
  // the limit is off by up to 0.41% of the object's size and 1.2 degrees in
  // normal (a creased cube), at 5 by 0.04% and 0.64 degrees, for 23% more
  // time on an all-irregular mesh (Subdivision.LimitSurfaceMatchesFar-
  // LimitProjection; a triangulated cow, see README).
  SurfaceFactory::Options fo;
  fo.SetApproxLevelSmooth(5);
  mesh->factory = std::make_unique<SurfaceFactory>(*mesh->refiner, fo);
  for (auto& v : mesh->vars) mesh->needVarying |= v.cls == PClass::Varying;
  mesh->fvarChannels = int(topo.fvarIndices.size());

  // Camera-space points (in double).
  std::vector<double>& Pc = mesh->Pc;
  Pc.resize(P->nums.size());
  for (int i = 0; i < numVerts; ++i) {
    V3d q = xformPointD(toCamera, V3d(P->nums[size_t(i) * 3], P->nums[size_t(i) * 3 + 1], P->nums[size_t(i) * 3 + 2]));
    Pc[size_t(i) * 3] = q.x, Pc[size_t(i) * 3 + 1] = q.y, Pc[size_t(i) * 3 + 2] = q.z;
  }

  const Far::TopologyLevel& base = mesh->refiner->GetLevel(0);
  const int NV = numVerts, NE = base.GetNumEdges();
  mesh->faces = std::make_unique<SubdivMesh::Face[]>(size_t(nfaces));
  mesh->subs.reserve(nfv);
  // Who owns each side a sub-face can have, by what it joins: a vertex and
  // the midpoint of one of its edges (2 per edge: which end), or the
  // midpoint of a face's edge and the face's centre (one per face corner).
  // The first sub-face to have a side owns it. Entries: sub * 4 + side, + 1.
  std::vector<int> halfEdgeOwner(size_t(NE) * 2, 0), spokeOwner(nfv, 0);
  std::vector<size_t> firstCorner(size_t(nfaces) + 1, 0);
  for (int f = 0; f < nfaces; ++f) firstCorner[size_t(f) + 1] = firstCorner[size_t(f)] + size_t(m.nverts[size_t(f)]);
  // The sub-faces' corner coordinates, one set per kind of face and corner.
  std::map<std::pair<int, int>, int16_t> cornerSetOf;  // (face size, corner; -1: n-gon) -> set
  auto cornerSet = [&](const Bfr::Parameterization& param, int k) {
    const int n = param.GetFaceSize();
    const auto key = std::make_pair(param.HasSubFaces() ? -1 : n, param.HasSubFaces() ? 0 : k);
    auto it = cornerSetOf.find(key);
    if (it != cornerSetOf.end()) return it->second;
    SubdivMesh::Corners c;
    if (param.HasSubFaces()) {
      // Bfr's sub-face k of an n-gon, normalized (the Ptex convention):
      // (0,0) vertex k, (1,0) the midpoint of edge k, (0,1) that of edge
      // k-1, (1,1) the centre: our corners exactly.
      const double su[4] = {0, 1, 0, 1}, sv[4] = {0, 0, 1, 1};
      for (int q = 0; q < 4; ++q) c.cu[q] = su[q], c.cv[q] = sv[q];
    } else {
      // A quad (or a Loop triangle): the four features' coordinates.
      double uv[4][2];
      param.GetVertexCoord(k, uv[0]);
      param.GetEdgeCoord(k, 0.5, uv[1]);
      param.GetCenterCoord(uv[3]);
      param.GetEdgeCoord((k + n - 1) % n, 0.5, uv[2]);
      for (int q = 0; q < 4; ++q) c.cu[q] = uv[q][0], c.cv[q] = uv[q][1];
    }
    mesh->cornerSets.push_back(c);
    return cornerSetOf[key] = int16_t(mesh->cornerSets.size() - 1);
  };
  for (int f = 0; f < nfaces; ++f) {
    SubdivMesh::Face& face = mesh->faces[size_t(f)];
    if (!mesh->factory->FaceHasLimitSurface(f)) continue;  // a hole, or a boundary face without a rule
    face.param = mesh->factory->GetFaceParameterization(f);
    // Its bound: the points of every face around its corners (every rule
    // of the schemes is a convex combination of those), padded for Bfr's
    // approximation of irregular regions.
    for (int cv : base.GetFaceVertices(f))
      for (int g : base.GetVertexFaces(cv))
        for (int w : base.GetFaceVertices(g))
          face.ring.extendBy(V3f(float(Pc[size_t(w) * 3]), float(Pc[size_t(w) * 3 + 1]), float(Pc[size_t(w) * 3 + 2])));
    const float pad = 1e-3f * (face.ring.max - face.ring.min).length() + 1e-6f * std::max(std::abs(face.ring.min.z), std::abs(face.ring.max.z));
    face.ring.min -= V3f(pad), face.ring.max += V3f(pad);
    // One sub-face per corner: corner vertex, edge midpoint, centre,
    // previous edge midpoint, located in the face's parameterization.
    const Bfr::Parameterization param = face.param;
    const int n = param.GetFaceSize();
    auto fverts = base.GetFaceVertices(f);
    auto fedges = base.GetFaceEdges(f);
    for (int k = 0; k < n; ++k) {
      SubdivMesh::Sub s;
      s.face = f;
      s.corner[0] = fverts[k];
      s.corner[1] = NV + fedges[k];
      s.corner[3] = NV + NE + f;
      s.corner[2] = NV + fedges[(k + n - 1) % n];
      s.corners = cornerSet(param, k);
      if (param.HasSubFaces()) s.bfrSub = int16_t(k);
      const int id = int(mesh->subs.size());
      for (int side = 0; side < 4; ++side) {
        const int a = s.corner[kSideEnds[side][0]], b = s.corner[kSideEnds[side][1]];
        s.reversed[side] = b < a;
        const int lo = std::min(a, b), hi = std::max(a, b);
        int* owner;
        if (hi < NV + NE) {  // vertex lo, the midpoint of edge hi - NV
          const int e = hi - NV;
          owner = &halfEdgeOwner[size_t(e) * 2 + (base.GetEdgeVertices(e)[0] == lo ? 0 : 1)];
        } else {  // the midpoint of edge lo - NV of face f, its centre
          const int e = lo - NV;
          owner = &spokeOwner[firstCorner[size_t(f)] + size_t(e == fedges[k] ? k : (k + n - 1) % n)];
        }
        if (!*owner) *owner = id * 4 + side + 1;
        s.ownerSub[side] = (*owner - 1) / 4;
        s.ownerSide[side] = int8_t((*owner - 1) % 4);
      }
      mesh->subs.push_back(s);
    }
  }
  // A side whose owner has it alone is on the mesh's boundary.
  {
    std::vector<int> uses(mesh->subs.size() * 4, 0);
    for (const auto& s : mesh->subs)
      for (int side = 0; side < 4; ++side) ++uses[size_t(s.ownerSub[side]) * 4 + size_t(s.ownerSide[side])];
    for (auto& s : mesh->subs)
      for (int side = 0; side < 4; ++side) s.open[side] = uses[size_t(s.ownerSub[side]) * 4 + size_t(s.ownerSide[side])] < 2;
  }
  // Each corner is evaluated by the first sub-face that has it.
  mesh->cornerOwner.assign(size_t(NV + NE + nfaces), {-1, 0});
  for (size_t i = 0; i < mesh->subs.size(); ++i)
    for (int c = 0; c < 4; ++c) {
      auto& o = mesh->cornerOwner[size_t(mesh->subs[i].corner[c])];
      if (o.first < 0) o = {int(i), c};
    }
  return mesh;
}

/// A large mesh's sub-faces, made into surfaces where buckets need them, in
/// the Morton order of their corner vertices.
class SubdivFaces final : public FaceSource {
 public:
  SubdivFaces(std::shared_ptr<const SubdivMesh> mesh, std::shared_ptr<const Attributes> attrs, bool flip)
      : mesh_(std::move(mesh)), attrs_(std::move(attrs)), flip_(flip) {
    const std::vector<double>& Pc = mesh_->Pc;
    Imath::Box3d box;
    for (size_t i = 0; i + 2 < Pc.size(); i += 3) box.extendBy(V3d(Pc[i], Pc[i + 1], Pc[i + 2]));
    std::vector<V3d> first(mesh_->subs.size());
    for (size_t i = 0; i < first.size(); ++i) {
      const size_t v = size_t(mesh_->subs[i].corner[0]);
      first[i] = V3d(Pc[v * 3], Pc[v * 3 + 1], Pc[v * 3 + 2]);
    }
    order_ = mortonOrder(first, box);
    boxBlocks();
  }
  size_t size() const override { return order_.size(); }
  const Attributes& attributes() const override { return *attrs_; }
  void make(size_t i0, size_t i1, Diagnostics&, std::vector<std::unique_ptr<Surface>>& out) const override {
    for (size_t i = i0; i < i1; ++i) out.push_back(std::make_unique<SubdivFace>(mesh_, int(order_[i]), attrs_, flip_));
  }

 private:
  Box3f piecesBound(size_t i0, size_t i1) const override {
    // Each sub-face's quick bound: its face's ring.
    Box3f b;
    for (size_t i = i0; i < i1; ++i) b.extendBy(mesh_->faces[size_t(mesh_->subs[order_[i]].face)].ring);
    return b;
  }
  std::shared_ptr<const SubdivMesh> mesh_;
  std::shared_ptr<const Attributes> attrs_;
  bool flip_;
  std::vector<uint32_t> order_;
};

}  // namespace

void makeSubdivisionMesh(const SubdivMeshDesc& m, const M44d& toCamera, std::shared_ptr<const Attributes> attrs,
                         bool flip, const FileLoc& loc, Diagnostics& diag, std::vector<std::unique_ptr<Surface>>& out) {
  const std::shared_ptr<const SubdivMesh> mesh = buildMesh(m, toCamera, loc, diag);
  for (size_t i = 0; i < mesh->subs.size(); ++i) out.push_back(std::make_unique<SubdivFace>(mesh, int(i), attrs, flip));
}

std::shared_ptr<const FaceSource> makeSubdivisionFaces(const SubdivMeshDesc& m, const M44d& toCamera,
                                                       std::shared_ptr<const Attributes> attrs, bool flip,
                                                       const FileLoc& loc, Diagnostics& diag) {
  return std::make_shared<const SubdivFaces>(buildMesh(m, toCamera, loc, diag), std::move(attrs), flip);
}

int limitSurfacesMade(const Surface& s) {
  const auto* f = dynamic_cast<const SubdivFace*>(&s);
  return f ? f->mesh().prepared.load() : 0;
}

std::vector<V3d> refineUniform(const SubdivMeshDesc& m, int level, const FileLoc& loc) {
  Diagnostics quiet;
  quiet.setLevel(Diagnostics::Level::Quiet);
  const Param* P = m.params.find("P");
  if (!P) throw SceneError(loc, "no \"P\"");
  Topology topo = validate(m, int(P->nums.size() / 3), loc, quiet);
  auto r = refinerOf(topo, loc);
  r->RefineUniform(Far::TopologyRefiner::UniformOptions(level));
  struct V {
    double p[3];
    void Clear() { p[0] = p[1] = p[2] = 0; }
    void AddWithWeight(const V& s, double w) {
      for (int c = 0; c < 3; ++c) p[c] += w * s.p[c];
    }
  };
  std::vector<V> buf(size_t(r->GetNumVerticesTotal()));
  for (size_t i = 0; i < P->nums.size() / 3; ++i)
    for (int c = 0; c < 3; ++c) buf[i].p[c] = P->nums[i * 3 + size_t(c)];
  Far::PrimvarRefinerReal<double> pr(*r);
  V* src = buf.data();
  for (int l = 1; l <= level; ++l) {
    V* dst = src + r->GetLevel(l - 1).GetNumVertices();
    pr.Interpolate(l, src, dst);
    src = dst;
  }
  std::vector<V3d> outPts;
  for (int i = 0; i < r->GetLevel(level).GetNumVertices(); ++i) outPts.push_back(V3d(src[i].p[0], src[i].p[1], src[i].p[2]));
  return outPts;
}

}  // namespace spangle
