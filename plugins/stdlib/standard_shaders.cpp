// The standard shaders with RenderMan's names, parameters and defaults and
// the formulas of the RenderMan Interface Specification 3.2, appendix A.

#include "shading/registry.h"

#include <cmath>

namespace spangle {
namespace {

using PD = ShaderParamDecl;
PD fparam(const char* n, float v) { return PD{n, PType::Float, {v}, {}}; }
PD cparam(const char* n, float r, float g, float b) { return PD{n, PType::Color, {r, g, b}, {}}; }
PD pparam(const char* n, float x, float y, float z) { return PD{n, PType::Point, {x, y, z}, {}}; }

// --- surfaces -------------------------------------------------------------

// defaultsurface: Ci = Os * Cs * (Ka + Kd * (I.N)^2), a headlight.
void defaultsurface(ShadeContext& ctx, const ShaderInstance& self) {
  Grid& g = ctx.grid;
  float Ka = self.f(0), Kd = self.f(1);
  for (int i = 0; i < ctx.size(); ++i) {
    V3f n = ctx.Nf(i);
    float d = n.dot(ctx.V(i));
    g.Oi[size_t(i)] = g.Os[size_t(i)];
    g.Ci[size_t(i)] = g.Os[size_t(i)] * g.Cs[size_t(i)] * (Ka + Kd * d * d);
  }
}

// constant: Ci = Os * Cs.
void constant(ShadeContext& ctx, const ShaderInstance&) {
  Grid& g = ctx.grid;
  for (int i = 0; i < ctx.size(); ++i) {
    g.Oi[size_t(i)] = g.Os[size_t(i)];
    g.Ci[size_t(i)] = g.Os[size_t(i)] * g.Cs[size_t(i)];
  }
}

// matte: Ci = Os * Cs * (Ka*ambient() + Kd*diffuse(Nf)).
void matte(ShadeContext& ctx, const ShaderInstance& self) {
  Grid& g = ctx.grid;
  float Ka = self.f(0), Kd = self.f(1);
  for (int i = 0; i < ctx.size(); ++i) {
    V3f n = ctx.Nf(i);
    g.Oi[size_t(i)] = g.Os[size_t(i)];
    g.Ci[size_t(i)] = g.Os[size_t(i)] * g.Cs[size_t(i)] * (Ka * ctx.ambient(i) + Kd * ctx.diffuse(i, n));
  }
}

// plastic: Ci = Os * (Cs*(Ka*ambient() + Kd*diffuse(Nf)) +
//                     specularcolor * Ks*specular(Nf, V, roughness)).
void plastic(ShadeContext& ctx, const ShaderInstance& self) {
  Grid& g = ctx.grid;
  float Ks = self.f(0), Kd = self.f(1), Ka = self.f(2), rough = self.f(3);
  C3f spec = self.c(4);
  for (int i = 0; i < ctx.size(); ++i) {
    V3f n = ctx.Nf(i), v = ctx.V(i);
    g.Oi[size_t(i)] = g.Os[size_t(i)];
    g.Ci[size_t(i)] = g.Os[size_t(i)] * (g.Cs[size_t(i)] * (Ka * ctx.ambient(i) + Kd * ctx.diffuse(i, n)) +
                                         spec * Ks * ctx.specular(i, n, v, rough));
  }
}

// metal: Ci = Os * Cs * (Ka*ambient() + Ks*specular(Nf, V, roughness)).
void metal(ShadeContext& ctx, const ShaderInstance& self) {
  Grid& g = ctx.grid;
  float Ka = self.f(0), Ks = self.f(1), rough = self.f(2);
  for (int i = 0; i < ctx.size(); ++i) {
    V3f n = ctx.Nf(i), v = ctx.V(i);
    g.Oi[size_t(i)] = g.Os[size_t(i)];
    g.Ci[size_t(i)] = g.Os[size_t(i)] * g.Cs[size_t(i)] * (Ka * ctx.ambient(i) + Ks * ctx.specular(i, n, v, rough));
  }
}

// --- lights ---------------------------------------------------------------

void ambientlight(const Grid& g, const ShaderInstance& self, LightOutput& out) {
  C3f c = self.f(0) * self.c(1);
  out.ambient = true;
  std::fill(out.Cl.begin(), out.Cl.begin() + g.verts(), c);
  std::fill(out.L.begin(), out.L.begin() + g.verts(), V3f(0.f));
}

// distantlight: solar(to - from, 0); Cl = intensity * lightcolor.
void distantlight(const Grid& g, const ShaderInstance& self, LightOutput& out) {
  C3f c = self.f(0) * self.c(1);
  V3f dir = self.p(3) - self.p(2);  // from -> to
  V3f L = -dir;
  for (int i = 0; i < g.verts(); ++i) {
    out.L[size_t(i)] = L;
    out.Cl[size_t(i)] = c;
  }
}

// pointlight: illuminate(from); Cl = intensity * lightcolor / (L.L).
void pointlight(const Grid& g, const ShaderInstance& self, LightOutput& out) {
  C3f c = self.f(0) * self.c(1);
  V3f from = self.p(2);
  for (int i = 0; i < g.verts(); ++i) {
    V3f L = from - g.P[size_t(i)];
    float d2 = std::max(L.length2(), 1e-20f);
    out.L[size_t(i)] = L;
    out.Cl[size_t(i)] = c / d2;
  }
}

// spotlight: illuminate(from, A, coneangle); smoothstep falloff in the
// penumbra (coneangle - conedeltaangle .. coneangle), cos^beamdistribution.
void spotlight(const Grid& g, const ShaderInstance& self, LightOutput& out) {
  C3f c = self.f(0) * self.c(1);
  V3f from = self.p(2), to = self.p(3);
  float cone = self.f(4), delta = self.f(5), beam = self.f(6);
  V3f A = normalizeOr(to - from, V3f(0, 0, 1));
  float cosOuter = std::cos(cone), cosInner = std::cos(cone - delta);
  for (int i = 0; i < g.verts(); ++i) {
    V3f L = from - g.P[size_t(i)];
    float d2 = std::max(L.length2(), 1e-20f);
    float cosA = (-L).dot(A) / std::sqrt(d2);
    C3f cl(0.f);
    if (cosA > cosOuter) {
      float atten = std::pow(std::max(cosA, 0.f), beam) / d2;
      float t = cosInner > cosOuter ? std::clamp((cosA - cosOuter) / (cosInner - cosOuter), 0.f, 1.f) : 1.f;
      atten *= t * t * (3.f - 2.f * t);
      cl = c * atten;
    }
    out.L[size_t(i)] = L;
    out.Cl[size_t(i)] = cl;
  }
}

const ShaderDesc kShaders[] = {
    {ShaderKind::Surface, "defaultsurface", {fparam("Ka", .2f), fparam("Kd", .8f)}, defaultsurface, nullptr},
    {ShaderKind::Surface, "constant", {}, constant, nullptr},
    {ShaderKind::Surface, "matte", {fparam("Ka", 1.f), fparam("Kd", 1.f)}, matte, nullptr},
    {ShaderKind::Surface,
     "plastic",
     {fparam("Ks", .5f), fparam("Kd", .5f), fparam("Ka", 1.f), fparam("roughness", .1f),
      cparam("specularcolor", 1, 1, 1)},
     plastic,
     nullptr},
    {ShaderKind::Surface, "metal", {fparam("Ka", 1.f), fparam("Ks", 1.f), fparam("roughness", .1f)}, metal, nullptr},
    {ShaderKind::Light, "ambientlight", {fparam("intensity", 1.f), cparam("lightcolor", 1, 1, 1)}, nullptr, ambientlight},
    {ShaderKind::Light,
     "distantlight",
     {fparam("intensity", 1.f), cparam("lightcolor", 1, 1, 1), pparam("from", 0, 0, 0), pparam("to", 0, 0, 1)},
     nullptr,
     distantlight},
    {ShaderKind::Light,
     "pointlight",
     {fparam("intensity", 1.f), cparam("lightcolor", 1, 1, 1), pparam("from", 0, 0, 0)},
     nullptr,
     pointlight},
    {ShaderKind::Light,
     "spotlight",
     {fparam("intensity", 1.f), cparam("lightcolor", 1, 1, 1), pparam("from", 0, 0, 0), pparam("to", 0, 0, 1),
      fparam("coneangle", float(radians(30.0))), fparam("conedeltaangle", float(radians(5.0))),
      fparam("beamdistribution", 2.f)},
     nullptr,
     spotlight},
};

}  // namespace

void registerStandardShaders(ShaderRegistry& r) {
  for (const ShaderDesc& d : kShaders) r.add(&d);
}

}  // namespace spangle
