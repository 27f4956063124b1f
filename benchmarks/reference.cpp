#include "benchmarks/reference.h"

#include "io/ri.h"
#include "io/rib_parser.h"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <Imath/ImathMatrix.h>
#include <Imath/ImathVec.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <map>
#include <optional>

namespace spangle::bench {

namespace {

using V3 = Imath::V3d;
using M44 = Imath::M44d;
constexpr double kPiD = 3.14159265358979323846;

// ------------------------------------------------------------ the scene

/// A light in camera space.
struct Light {
  enum Kind { Ambient, Distant, Point, Spot } kind = Ambient;
  V3 color{1, 1, 1};  // intensity * lightcolor
  V3 from{0, 0, 0}, to{0, 0, 1};
  double cone = 0.5235988, delta = 0.0872665, beam = 2;
};

/// A surface shader by name and its parameters (RenderMan's defaults).
struct Shader {
  std::string name = "defaultsurface";
  std::map<std::string, std::vector<double>> p;
  double f(const char* n, double def) const {
    auto it = p.find(n);
    return it == p.end() || it->second.empty() ? def : it->second[0];
  }
  V3 c(const char* n, const V3& def) const {
    auto it = p.find(n);
    return it == p.end() || it->second.size() != 3 ? def : V3(it->second[0], it->second[1], it->second[2]);
  }
};

struct State {
  V3 Cs{1, 1, 1}, Os{1, 1, 1};
  int sides = 2;
  bool inside = false, matte = false;
  std::shared_ptr<const Shader> surface;
  std::vector<std::shared_ptr<const Light>> lights;
  M44 xform;  // current -> camera (in the world), or the current transform (before)
};

struct Prim {
  State st;
  bool flip = false;  // normals along -(dPdu x dPdv): orientation inside or a mirroring transform
  // Quadrics, in object space.
  QuadricParams q;
  bool quadric = false;
  M44 toCamera, toObject;
  // Polygons: loops of camera-space points (outline, then holes); a
  // non-planar quad is the bilinear patch through its corners.
  std::vector<std::vector<V3>> loops;
  V3 normal;      // unit, oriented as the loop winds
  bool bilinear = false;
};

double det3(const M44& m) {
  return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
         m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
}

V3 xfPoint(const M44& m, const V3& p) {
  V3 q;
  m.multVecMatrix(p, q);
  return q;
}
V3 xfDir(const M44& m, const V3& p) {
  V3 q;
  m.multDirMatrix(p, q);
  return q;
}

/// Reads the raw numbers of the RIB: its own transform stack and camera.
class RefScene final : public Ri {
 public:
  explicit RefScene(Diagnostics& d) : Ri(d) { cur_.surface = std::make_shared<Shader>(); }

  int xres = 640, yres = 480, frames = 0;
  double pixelAspect = 1, fov = 90, nearZ = 1e-5, farZ = 1e30, othreshold = 0.996;
  std::optional<double> frameAspect;
  std::optional<std::array<double, 4>> screen;
  bool perspective = false;
  std::string filter = "gaussian";
  double fxw = 2, fyw = 2;
  std::vector<Prim> prims;
  std::string unsupported;

  void note(const std::string& what) {
    if (unsupported.empty()) unsupported = what;
  }

  void Format(int x, int y, float pa) override { xres = x, yres = y, pixelAspect = pa > 0 ? pa : 1; }
  void FrameAspectRatio(float a) override { frameAspect = a; }
  void ScreenWindow(float l, float r, float b, float t) override { screen = std::array<double, 4>{l, r, b, t}; }
  void CropWindow(float, float, float, float) override { note("CropWindow"); }
  void Projection(const std::string& name, const ParamList& params) override {
    perspective = name == "perspective";
    if (perspective) fov = params.getFloat("fov", 90);
    else if (name != "orthographic") note("Projection " + name);
    cur_.xform = M44();
  }
  void Clipping(float n, float f) override { nearZ = n, farZ = f; }
  void PixelFilter(const std::string& name, float xw, float yw) override { filter = name, fxw = xw, fyw = yw; }
  void Option(const std::string& name, const ParamList& params) override {
    if (name == "limits")
      if (const Param* p = params.find("othreshold"); p && !p->nums.empty()) othreshold = p->nums[0];
  }
  void FrameEnd() override { ++frames; }
  void WorldBegin() override {
    if (frames > 0) return;
    worldToCamera_ = cur_.xform;
    inWorld_ = true;
  }
  void WorldEnd() override {
    inWorld_ = false;
    ++frames;
  }
  void AttributeBegin() override { stack_.push_back(cur_); }
  void AttributeEnd() override {
    if (!stack_.empty()) cur_ = stack_.back(), stack_.pop_back();
  }
  void TransformBegin() override { xstack_.push_back(cur_.xform); }
  void TransformEnd() override {
    if (!xstack_.empty()) cur_.xform = xstack_.back(), xstack_.pop_back();
  }
  void Identity() override { cur_.xform = inWorld_ ? worldToCamera_ : M44(); }
  void Transform(const double m[16]) override {
    M44 t(m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8], m[9], m[10], m[11], m[12], m[13], m[14], m[15]);
    cur_.xform = inWorld_ ? t * worldToCamera_ : t;
  }
  void ConcatTransform(const double m[16]) override {
    M44 t(m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8], m[9], m[10], m[11], m[12], m[13], m[14], m[15]);
    cur_.xform = t * cur_.xform;
  }
  void Translate(double x, double y, double z) override { cur_.xform = M44().setTranslation(V3(x, y, z)) * cur_.xform; }
  void Rotate(double a, double x, double y, double z) override {
    cur_.xform = M44().setAxisAngle(V3(x, y, z).normalized(), a * kPiD / 180) * cur_.xform;
  }
  void Scale(double x, double y, double z) override { cur_.xform = M44().setScale(V3(x, y, z)) * cur_.xform; }
  void CoordSysTransform(const std::string&) override { note("CoordSysTransform"); }
  void Color(const C3f& c) override { cur_.Cs = V3(c.x, c.y, c.z); }
  void Opacity(const C3f& o) override { cur_.Os = V3(o.x, o.y, o.z); }
  void Sides(int n) override { cur_.sides = n; }
  void Orientation(const std::string& o) override { cur_.inside = o == "inside" || o == "rh"; }
  void ReverseOrientation() override { cur_.inside = !cur_.inside; }
  void Matte(bool on) override { cur_.matte = on; }
  void Surface(const std::string& name, const ParamList& params) override {
    auto s = std::make_shared<Shader>();
    s->name = name;
    for (const Param& p : params.items()) s->p[p.name] = p.nums;
    static const char* known[] = {"constant", "matte", "plastic", "metal", "defaultsurface", "glass"};
    if (std::find(std::begin(known), std::end(known), name) == std::end(known)) note("surface " + name);
    if (name == "glass" && !params.getString("envname", "").empty()) note("glass with an environment");
    cur_.surface = s;
  }
  void Displacement(const std::string& name, const ParamList&) override { note("displacement " + name); }
  void LightSource(const std::string& name, const std::string&, const ParamList& params) override {
    auto l = std::make_shared<Light>();
    if (name == "ambientlight") l->kind = Light::Ambient;
    else if (name == "distantlight") l->kind = Light::Distant;
    else if (name == "pointlight") l->kind = Light::Point;
    else if (name == "spotlight") l->kind = Light::Spot;
    else return note("light " + name);
    auto pt = [&](const char* n, const V3& def) {
      const Param* p = params.find(n);
      V3 v = p && p->nums.size() == 3 ? V3(p->nums[0], p->nums[1], p->nums[2]) : def;
      return xfPoint(cur_.xform, v);  // points are in the light's current space
    };
    double intensity = params.getFloat("intensity", 1);
    V3 color(1, 1, 1);
    if (const Param* p = params.find("lightcolor"); p && p->nums.size() == 3) color = V3(p->nums[0], p->nums[1], p->nums[2]);
    l->color = color * intensity;
    l->from = pt("from", V3(0, 0, 0));
    l->to = pt("to", V3(0, 0, 1));
    l->cone = params.getFloat("coneangle", l->cone);
    l->delta = params.getFloat("conedeltaangle", l->delta);
    l->beam = params.getFloat("beamdistribution", l->beam);
    cur_.lights.push_back(l);
  }
  void Illuminate(const std::string&, bool) override { note("Illuminate"); }
  void Attribute(const std::string& name, const ParamList&) override {
    if (name == "displacementbound" || name == "identifier") return;
    note("Attribute " + name);
  }

  void Quadric(const QuadricParams& q, const char* request, const ParamList& params) override {
    if (frames > 0) return;
    if (q.kind != QuadricKind::Sphere && q.kind != QuadricKind::Cylinder && q.kind != QuadricKind::Cone &&
        q.kind != QuadricKind::Disk)
      return note(request);
    if (!params.empty()) note(std::string("primitive variables on ") + request);
    Prim p;
    p.st = cur_;
    p.quadric = true;
    p.q = q;
    p.toCamera = cur_.xform;
    p.toObject = cur_.xform.inverse();
    p.flip = cur_.inside != (det3(cur_.xform) < 0);
    prims.push_back(std::move(p));
  }
  void Polygon(const ParamList& params) override {
    const Param* P = params.find("P");
    if (!P) return;
    std::vector<int> idx(P->nums.size() / 3);
    for (size_t i = 0; i < idx.size(); ++i) idx[i] = int(i);
    faces({int(idx.size())}, {1}, idx, params);
  }
  void GeneralPolygon(const std::vector<int>& nverts, const ParamList& params) override {
    const Param* P = params.find("P");
    if (!P) return;
    std::vector<int> idx(P->nums.size() / 3);
    for (size_t i = 0; i < idx.size(); ++i) idx[i] = int(i);
    faces(nverts, {int(nverts.size())}, idx, params);
  }
  void PointsPolygons(std::vector<int> nverts, std::vector<int> verts, ParamList params) override {
    faces(nverts, std::vector<int>(nverts.size(), 1), verts, params);
  }
  void PointsGeneralPolygons(std::vector<int> nloops, std::vector<int> nverts, std::vector<int> verts,
                             ParamList params) override {
    faces(nverts, nloops, verts, params);
  }

 private:
  void faces(const std::vector<int>& vertsPerLoop, const std::vector<int>& loopsPerFace, const std::vector<int>& idx,
             const ParamList& params) {
    if (frames > 0) return;
    for (const Param& p : params.items())
      if (p.name != "P") note("polygon primitive variable " + p.name);
    const Param* P = params.find("P");
    if (!P) return;
    size_t loop = 0, corner = 0;
    for (int nl : loopsPerFace) {
      Prim f;
      f.st = cur_;
      f.flip = cur_.inside != (det3(cur_.xform) < 0);
      for (int l = 0; l < nl; ++l, ++loop) {
        std::vector<V3> pts;
        for (int k = 0; k < vertsPerLoop[loop]; ++k, ++corner) {
          const double* x = &P->nums[size_t(idx[corner]) * 3];
          pts.push_back(xfPoint(cur_.xform, V3(x[0], x[1], x[2])));
        }
        f.loops.push_back(std::move(pts));
      }
      // Newell's normal of the outline.
      V3 n(0, 0, 0);
      const auto& o = f.loops[0];
      for (size_t i = 0; i < o.size(); ++i) {
        const V3 &a = o[i], &b = o[(i + 1) % o.size()];
        n += V3((a.y - b.y) * (a.z + b.z), (a.z - b.z) * (a.x + b.x), (a.x - b.x) * (a.y + b.y));
      }
      if (!(n.length2() > 0)) continue;
      f.normal = n.normalized();
      double size = 0, off = 0;
      for (auto& p : o) size = std::max(size, (p - o[0]).length()), off = std::max(off, std::abs((p - o[0]).dot(f.normal)));
      f.bilinear = o.size() == 4 && nl == 1 && off > 1e-6 * size;
      prims.push_back(std::move(f));
    }
  }

  State cur_;
  std::vector<State> stack_;
  std::vector<M44> xstack_;
  M44 worldToCamera_;
  bool inWorld_ = false;
};

// ------------------------------------------------------------ intersection

struct Hit {
  double t;
  V3 N;  // geometric normal, oriented (camera space)
  const Prim* prim;
};

bool quadratic(double A, double B, double C, double& t0, double& t1) {
  double disc = B * B - 4 * A * C;
  if (disc < 0 || A == 0) return false;
  double s = std::sqrt(disc), qq = B < 0 ? -0.5 * (B - s) : -0.5 * (B + s);
  t0 = qq / A, t1 = C / qq;
  if (t0 > t1) std::swap(t0, t1);
  return true;
}

/// Ray (camera space) against a quadric in object space (the parameter t is
/// the same in both: the map is affine). Normals: the object-space gradient
/// to camera space by the inverse transpose.
void hitQuadric(const Prim& p, const V3& oc, const V3& dc, std::vector<Hit>& hits) {
  const V3 o = xfPoint(p.toObject, oc), d = xfDir(p.toObject, dc);
  const double* a = p.q.a;
  auto keep = [&](double t, const V3& P, double thetamax, const V3& grad) {
    if (t <= 1e-9) return;
    double th = std::atan2(P.y, P.x);
    if (th < 0) th += 2 * kPiD;
    if (th > thetamax * kPiD / 180 + 1e-12) return;
    // Normal: (M^-1)^T grad with row vectors = grad * (M^-1)^T.
    const M44& m = p.toObject;
    V3 n(m[0][0] * grad.x + m[0][1] * grad.y + m[0][2] * grad.z, m[1][0] * grad.x + m[1][1] * grad.y + m[1][2] * grad.z,
         m[2][0] * grad.x + m[2][1] * grad.y + m[2][2] * grad.z);
    n.normalize();
    hits.push_back(Hit{t, p.flip ? -n : n, &p});
  };
  double t0, t1;
  switch (p.q.kind) {
    case QuadricKind::Sphere: {
      double r = std::abs(a[0]), zmin = std::max(std::min(a[1], a[2]), -r), zmax = std::min(std::max(a[1], a[2]), r);
      if (!quadratic(d.length2(), 2 * o.dot(d), o.length2() - r * r, t0, t1)) return;
      for (double t : {t0, t1}) {
        V3 P = o + d * t;
        if (P.z >= zmin && P.z <= zmax) keep(t, P, a[3], P);
      }
      return;
    }
    case QuadricKind::Cylinder: {
      double r = a[0];
      if (!quadratic(d.x * d.x + d.y * d.y, 2 * (o.x * d.x + o.y * d.y), o.x * o.x + o.y * o.y - r * r, t0, t1)) return;
      for (double t : {t0, t1}) {
        V3 P = o + d * t;
        if (P.z >= std::min(a[1], a[2]) && P.z <= std::max(a[1], a[2])) keep(t, P, a[3], V3(P.x, P.y, 0));
      }
      return;
    }
    case QuadricKind::Disk: {
      if (d.z == 0) return;
      double t = (a[0] - o.z) / d.z;
      V3 P = o + d * t;
      if (std::hypot(P.x, P.y) <= a[1]) keep(t, P, a[2], V3(0, 0, 1));
      return;
    }
    case QuadricKind::Cone: {
      // x^2 + y^2 = (r (1 - z/h))^2, 0 <= z <= h.
      double h = a[0], r = a[1], k = r / h;
      double A = d.x * d.x + d.y * d.y - k * k * d.z * d.z;
      double B = 2 * (o.x * d.x + o.y * d.y) + 2 * k * k * (h - o.z) * d.z;
      double C = o.x * o.x + o.y * o.y - k * k * (h - o.z) * (h - o.z);
      if (!quadratic(A, B, C, t0, t1)) return;
      for (double t : {t0, t1}) {
        V3 P = o + d * t;
        if (P.z / h < 0 || P.z / h > 1) continue;
        keep(t, P, a[2], V3(P.x, P.y, k * k * (h - P.z)));
      }
      return;
    }
    default: return;
  }
}

/// Ray against a bilinear patch through quad corners a b c d (in loop
/// order): A(u) = lerp(a, b, u), B(u) = lerp(d, c, u), P = lerp(A, B, v).
/// For the ray to meet the segment A(u)B(u), (A - o, B - A, dir) are
/// coplanar: a quadratic in u; then v and t by least squares.
void hitBilinear(const Prim& p, const V3& o, const V3& dir, std::vector<Hit>& hits) {
  const auto& q = p.loops[0];
  const V3 P00 = q[0], P10 = q[1], P11 = q[2], P01 = q[3];
  const V3 a0 = P00 - o, a1 = P10 - P00, b0 = P01 - P00, b1 = P11 - P01 - P10 + P00;
  const double c0 = a0.cross(b0).dot(dir), c1 = (a0.cross(b1) + a1.cross(b0)).dot(dir), c2 = a1.cross(b1).dot(dir);
  double us[2];
  int nu = 0;
  const double scale = std::abs(c0) + std::abs(c1) + std::abs(c2);
  if (std::abs(c2) <= 1e-12 * scale) {
    if (std::abs(c1) > 1e-300) us[nu++] = -c0 / c1;
  } else {
    double disc = c1 * c1 - 4 * c2 * c0;
    if (disc >= 0) {
      double sq = std::sqrt(disc), qq = c1 < 0 ? -0.5 * (c1 - sq) : -0.5 * (c1 + sq);
      us[nu++] = qq / c2;
      if (qq != 0) us[nu++] = c0 / qq;
    }
  }
  for (int k = 0; k < nu; ++k) {
    double u = us[k];
    if (u < -1e-9 || u > 1 + 1e-9) continue;
    V3 A = a0 + a1 * u, E = b0 + b1 * u;
    double dd = dir.dot(dir), de = dir.dot(E), ee = E.dot(E), da = dir.dot(A), ea = E.dot(A);
    double det = dd * ee - de * de;
    if (std::abs(det) < 1e-30) continue;
    double t = (da * ee - de * ea) / det, v = (de * da - dd * ea) / det;
    if (v < -1e-9 || v > 1 + 1e-9 || t <= 1e-9) continue;
    V3 dPdu = a1 + b1 * v, dPdv = E;
    V3 n = dPdu.cross(dPdv).normalized();
    hits.push_back(Hit{t, p.flip ? -n : n, &p});
  }
}

/// Ray against a planar polygon with holes: the plane, then the even-odd
/// rule in it.
void hitPlanar(const Prim& p, const V3& o, const V3& d, std::vector<Hit>& hits) {
  const V3& n = p.normal;
  double den = n.dot(d);
  if (std::abs(den) < 1e-300) return;
  double t = n.dot(p.loops[0][0] - o) / den;
  if (t <= 1e-9) return;
  V3 P = o + d * t;
  V3 e1 = (std::abs(n.x) < 0.9 ? V3(1, 0, 0) : V3(0, 1, 0)).cross(n).normalized(), e2 = n.cross(e1);
  double x = P.dot(e1), y = P.dot(e2);
  bool in = false;
  for (auto& loop : p.loops)
    for (size_t i = 0; i < loop.size(); ++i) {
      const V3 &A = loop[i], &B = loop[(i + 1) % loop.size()];
      double ay = A.dot(e2), by = B.dot(e2);
      if ((ay > y) != (by > y)) {
        double ax = A.dot(e1), bx = B.dot(e1);
        if (ax + (y - ay) * (bx - ax) / (by - ay) > x) in = !in;
      }
    }
  if (in) hits.push_back(Hit{t, p.flip ? -n : n, &p});
}

// ------------------------------------------------------------ shading

struct Shaded {
  V3 Ci, Oi;
};

/// The standard shaders' formulas (RISpec 3.2 appendix A, with specular's
/// 8/roughness as PRMan renders it) at one point.
Shaded shade(const Prim& p, const V3& P, const V3& Ng, const V3& I) {
  const State& st = p.st;
  const Shader& sh = *st.surface;
  V3 Nf = Ng.dot(I) > 0 ? -Ng : Ng;
  const V3 V = -I.normalized();
  V3 amb(0, 0, 0), diff(0, 0, 0);
  struct Lit {
    V3 L, Cl;
  };
  std::vector<Lit> lit;
  for (const auto& lp : st.lights) {
    const Light& l = *lp;
    if (l.kind == Light::Ambient) {
      amb += l.color;
      continue;
    }
    V3 L = l.kind == Light::Distant ? l.from - l.to : l.from - P;
    V3 Cl = l.color;
    if (l.kind == Light::Point) Cl = Cl / std::max(L.length2(), 1e-40);
    if (l.kind == Light::Spot) {
      V3 A = (l.to - l.from).normalized();
      double d2 = std::max(L.length2(), 1e-40), cosA = (-L).dot(A) / std::sqrt(d2);
      if (cosA <= std::cos(l.cone)) continue;
      double lo = std::cos(l.cone), hi = std::cos(l.cone - l.delta), x = (cosA - lo) / (hi - lo);
      double ss = x <= 0 ? 0 : x >= 1 ? 1 : x * x * (3 - 2 * x);
      Cl = Cl * (std::pow(std::max(cosA, 0.0), l.beam) / d2 * ss);
    }
    V3 Ln = L.normalized();
    if (Ln.dot(Nf) <= 0) continue;  // the hemisphere around Nf
    lit.push_back(Lit{Ln, Cl});
  }
  for (auto& l : lit) diff += l.Cl * l.L.dot(Nf);
  auto specular = [&](double roughness) {
    V3 s(0, 0, 0);
    for (auto& l : lit) {
      V3 H = (l.L + V).normalized();
      s += l.Cl * std::pow(std::max(0.0, Nf.dot(H)), 8 / std::max(roughness, 1e-4));
    }
    return s;
  };
  const V3 &Cs = st.Cs, &Os = st.Os;
  auto mul = [](const V3& a, const V3& b) { return V3(a.x * b.x, a.y * b.y, a.z * b.z); };
  Shaded out{V3(0, 0, 0), Os};
  const std::string& n = sh.name;
  if (n == "constant") {
    out.Ci = mul(Os, Cs);
  } else if (n == "matte") {
    out.Ci = mul(Os, mul(Cs, amb * sh.f("Ka", 1) + diff * sh.f("Kd", 1)));
  } else if (n == "plastic") {
    V3 spec = mul(sh.c("specularcolor", V3(1, 1, 1)), specular(sh.f("roughness", 0.1)) * sh.f("Ks", 0.5));
    out.Ci = mul(Os, mul(Cs, amb * sh.f("Ka", 1) + diff * sh.f("Kd", 0.5)) + spec);
  } else if (n == "metal") {
    out.Ci = mul(Os, mul(Cs, amb * sh.f("Ka", 1) + specular(sh.f("roughness", 0.1)) * sh.f("Ks", 1)));
  } else if (n == "glass") {
    // Thin glass: Schlick's Fresnel reflectance; what is not reflected and
    // not transmitted (1 - Kt) is opaque.
    double eta = sh.f("eta", 1.5), r0 = (eta - 1) / (eta + 1);
    r0 *= r0;
    double c = std::clamp(Nf.dot(V), 0.0, 1.0), fr = r0 + (1 - r0) * std::pow(1 - c, 5);
    double kt = std::clamp(sh.f("Kt", 1), 0.0, 1.0);
    out.Oi = Os * (fr + (1 - kt) * (1 - fr));
    out.Ci = mul(Os, mul(Cs, amb) * (sh.f("Ka", 0.2) * (1 - kt)) + specular(sh.f("roughness", 0.05)) * sh.f("Ks", 0.5));
  } else {  // defaultsurface
    double d = Nf.dot(V);
    out.Ci = mul(Os, Cs) * (sh.f("Ka", 0.2) + sh.f("Kd", 0.8) * d * d);
  }
  if (st.matte) out.Ci = V3(0, 0, 0);
  return out;
}

// ------------------------------------------------------------ filters

/// RISpec 3.2 appendix E's filters that the reference knows; nullopt if not.
std::optional<double> filterWeight(const std::string& name, double x, double y, double xw, double yw) {
  if (std::abs(x) > xw / 2 || std::abs(y) > yw / 2) return 0.0;
  if (name == "box") return 1.0;
  if (name == "triangle") return (1 - std::abs(x) / (xw / 2)) * (1 - std::abs(y) / (yw / 2));
  if (name == "gaussian") {
    double a = 2 * x / xw, b = 2 * y / yw;
    return std::exp(-2 * (a * a + b * b));
  }
  return std::nullopt;
}

}  // namespace

ReferenceResult renderReference(const std::string& ribPath, int width, int spp, int threads) {
  auto t0 = std::chrono::steady_clock::now();
  ReferenceResult res;
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  RefScene sc(diag);
  RibParser(sc).parseFile(ribPath);
  if (width > 0) {
    sc.yres = std::max(1, int(std::lround(double(sc.yres) * width / sc.xres)));
    sc.xres = width;
  }
  if (!filterWeight(sc.filter, 0, 0, sc.fxw, sc.fyw)) sc.note("filter " + sc.filter);
  if (!sc.unsupported.empty()) {
    res.supported = false;
    res.unsupported = sc.unsupported;
    return res;
  }
  FrameBuffer& fb = res.image;
  fb.width = sc.xres, fb.height = sc.yres;
  fb.rgba.assign(size_t(fb.width) * size_t(fb.height) * 4, 0.f);
  fb.z.assign(size_t(fb.width) * size_t(fb.height), std::numeric_limits<float>::infinity());

  // The screen window and the rays through raster points.
  const double aspect = sc.frameAspect ? *sc.frameAspect : sc.xres * sc.pixelAspect / sc.yres;
  double l = -aspect, r = aspect, b = -1, t = 1;
  if (aspect < 1) l = -1, r = 1, b = -1 / aspect, t = 1 / aspect;
  if (sc.screen) l = (*sc.screen)[0], r = (*sc.screen)[1], b = (*sc.screen)[2], t = (*sc.screen)[3];
  const double tanHalf = std::tan(sc.fov * kPiD / 360);
  auto ray = [&](double rx, double ry, V3& o, V3& d) {
    double sx = l + rx / sc.xres * (r - l), sy = t - ry / sc.yres * (t - b);
    if (sc.perspective) o = V3(0, 0, 0), d = V3(sx * tanHalf, sy * tanHalf, 1);
    else o = V3(sx, sy, 0), d = V3(0, 0, 1);
  };
  auto toRaster = [&](const V3& p, double& rx, double& ry) {
    double sx = p.x, sy = p.y;
    if (sc.perspective) sx /= p.z * tanHalf, sy /= p.z * tanHalf;
    rx = (sx - l) / (r - l) * sc.xres, ry = (t - sy) / (t - b) * sc.yres;
  };
  // Raster bounds of each primitive (from its own points: the corners of an
  // object-space box for quadrics), to know which rows and columns it spans.
  struct RBox {
    double x0, y0, x1, y1;
  };
  std::vector<RBox> boxes(sc.prims.size());
  std::vector<std::vector<int>> rows(size_t(fb.height));
  for (size_t k = 0; k < sc.prims.size(); ++k) {
    const Prim& p = sc.prims[k];
    std::vector<V3> pts;
    if (p.quadric) {
      const double* a = p.q.a;
      double rad = 0, z0 = 0, z1 = 0;
      switch (p.q.kind) {
        case QuadricKind::Sphere: rad = std::abs(a[0]), z0 = -rad, z1 = rad; break;
        case QuadricKind::Cylinder: rad = std::abs(a[0]), z0 = std::min(a[1], a[2]), z1 = std::max(a[1], a[2]); break;
        case QuadricKind::Cone: rad = std::abs(a[1]), z0 = std::min(0.0, a[0]), z1 = std::max(0.0, a[0]); break;
        default: rad = std::abs(a[1]), z0 = z1 = a[0]; break;  // disk
      }
      for (int c = 0; c < 8; ++c)
        pts.push_back(xfPoint(p.toCamera, V3((c & 1) ? rad : -rad, (c & 2) ? rad : -rad, (c & 4) ? z1 : z0)));
    } else {
      for (auto& loop : p.loops) pts.insert(pts.end(), loop.begin(), loop.end());
    }
    RBox bx{1e300, 1e300, -1e300, -1e300};
    bool behind = false;
    for (auto& q : pts) {
      if (sc.perspective && q.z <= 1e-9) behind = true;
      double x, y;
      toRaster(q, x, y);
      bx.x0 = std::min(bx.x0, x), bx.y0 = std::min(bx.y0, y), bx.x1 = std::max(bx.x1, x), bx.y1 = std::max(bx.y1, y);
    }
    if (behind) bx = RBox{-1e300, -1e300, 1e300, 1e300};
    bx.x0 -= 1, bx.y0 -= 1, bx.x1 += 1, bx.y1 += 1;
    boxes[k] = bx;
    int y0 = int(std::max(0.0, std::floor(bx.y0))), y1 = int(std::min(double(fb.height - 1), std::floor(bx.y1)));
    for (int y = y0; y <= y1; ++y) rows[size_t(y)].push_back(int(k));
  }

  const int mx = std::max(0, int(std::ceil(sc.fxw * 0.5 - 0.5))), my = std::max(0, int(std::ceil(sc.fyw * 0.5 - 0.5)));
  std::vector<std::vector<double>> rowAcc(size_t(fb.height)), rowW(size_t(fb.height));
  tbb::task_arena arena(threads > 0 ? threads : tbb::this_task_arena::max_concurrency());
  arena.execute([&] {
    tbb::parallel_for(0, fb.height, [&](int py) {
      auto& ra = rowAcc[size_t(py)];
      auto& rw = rowW[size_t(py)];
      ra.assign(size_t(fb.width) * size_t(2 * my + 1) * 4, 0.0);
      rw.assign(size_t(fb.width) * size_t(2 * my + 1), 0.0);
      std::vector<Hit> hits;
      for (int px = 0; px < fb.width; ++px)
        for (int j = 0; j < spp; ++j)
          for (int i = 0; i < spp; ++i) {
            const double rx = px + (i + 0.5) / spp, ry = py + (j + 0.5) / spp;
            V3 o, d;
            ray(rx, ry, o, d);
            hits.clear();
            for (int kk : rows[size_t(py)]) {
              const RBox& bx = boxes[size_t(kk)];
              if (rx < bx.x0 || rx > bx.x1) continue;
              const Prim& p = sc.prims[size_t(kk)];
              if (p.quadric) hitQuadric(p, o, d, hits);
              else if (p.bilinear) hitBilinear(p, o, d, hits);
              else hitPlanar(p, o, d, hits);
            }
            std::sort(hits.begin(), hits.end(), [](const Hit& a, const Hit& c) { return a.t < c.t; });
            // Front to back; a matte holds out by its opacity.
            V3 col(0, 0, 0), alpha(0, 0, 0), T(1, 1, 1);
            for (const Hit& h : hits) {
              const V3 P = o + d * h.t;
              if (P.z < sc.nearZ || P.z > sc.farZ) continue;
              const V3 I = sc.perspective ? P : V3(0, 0, P.z);
              if (h.prim->st.sides == 1 && h.N.dot(I) > 0) continue;  // back-facing
              Shaded s = shade(*h.prim, P, h.N, I);
              col += V3(T.x * s.Ci.x, T.y * s.Ci.y, T.z * s.Ci.z);
              if (!h.prim->st.matte) alpha += V3(T.x * s.Oi.x, T.y * s.Oi.y, T.z * s.Oi.z);
              T = V3(T.x * (1 - s.Oi.x), T.y * (1 - s.Oi.y), T.z * (1 - s.Oi.z));
              if (std::max({T.x, T.y, T.z}) <= 1 - sc.othreshold) break;
            }
            const double a = (alpha.x + alpha.y + alpha.z) / 3;
            for (int qy = -my; qy <= my; ++qy)
              for (int qx = px - mx; qx <= px + mx; ++qx) {
                if (qx < 0 || qx >= fb.width) continue;
                double w = *filterWeight(sc.filter, rx - (qx + 0.5), ry - (py + qy + 0.5), sc.fxw, sc.fyw);
                if (w == 0) continue;
                size_t idx = size_t(qy + my) * size_t(fb.width) + size_t(qx);
                ra[idx * 4 + 0] += w * col.x;
                ra[idx * 4 + 1] += w * col.y;
                ra[idx * 4 + 2] += w * col.z;
                ra[idx * 4 + 3] += w * a;
                rw[idx] += w;
              }
          }
    });
  });
  std::vector<double> acc(size_t(fb.width) * size_t(fb.height) * 4, 0.0), wsum(size_t(fb.width) * size_t(fb.height), 0.0);
  for (int py = 0; py < fb.height; ++py)
    for (int qy = -my; qy <= my; ++qy) {
      int y = py + qy;
      if (y < 0 || y >= fb.height) continue;
      for (int x = 0; x < fb.width; ++x) {
        size_t src = size_t(qy + my) * size_t(fb.width) + size_t(x), dst = size_t(y) * size_t(fb.width) + size_t(x);
        for (int c = 0; c < 4; ++c) acc[dst * 4 + size_t(c)] += rowAcc[size_t(py)][src * 4 + size_t(c)];
        wsum[dst] += rowW[size_t(py)][src];
      }
    }
  for (size_t i = 0; i < wsum.size(); ++i)
    for (int c = 0; c < 4; ++c) fb.rgba[i * 4 + size_t(c)] = float(wsum[i] > 0 ? acc[i * 4 + size_t(c)] / wsum[i] : 0.0);
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace spangle::bench
