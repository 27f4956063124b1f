// Standard surface shaders, with RenderMan's names, parameters and defaults
// and the formulas of the RenderMan Interface Specification 3.2, appendix A.
#include "stdlib.h"

#include <spangle/sdk.hpp>

using namespace spangle::sdk;

namespace {

// defaultsurface: Ci = Os * Cs * (Ka + Kd * (I.N)^2), a headlight.
const SpParamDecl defaultParams[] = {SPANGLE_FLOAT("Ka", .2f), SPANGLE_FLOAT("Kd", .8f)};
int defaultShade(SpGlobals* g) {
  Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    float d = sh.Nf(i).dot(sh.V(i));
    sh.Oi(i) = sh.Os(i);
    sh.Ci(i) = sh.Os(i) * sh.Cs(i) * (sh.f(0, i) + sh.f(1, i) * d * d);
  }
  return 0;
}

// null: shades nothing (RISpec's null shader): the surface is opaque as its
// Os and black, for depth, matte and shadow passes.
int nullShade(SpGlobals* g) {
  Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    sh.Oi(i) = sh.Os(i);
    sh.Ci(i) = V3f(0.f);
  }
  return 0;
}

// constant: Ci = Os * Cs.
int constantShade(SpGlobals* g) {
  const SpVec3 *__restrict Os = g->Os, *__restrict Cs = g->Cs;
  SpVec3 *__restrict Ci = g->Ci, *__restrict Oi = g->Oi;
  for (int i = 0; i < g->n; ++i) {
    Oi[i] = Os[i];
    Ci[i] = SpVec3{Os[i].x * Cs[i].x, Os[i].y * Cs[i].y, Os[i].z * Cs[i].z};
  }
  return 0;
}

// matte: Ci = Os * Cs * (Ka*ambient() + Kd*diffuse(Nf)).
const SpParamDecl matteParams[] = {SPANGLE_FLOAT("Ka", 1.f), SPANGLE_FLOAT("Kd", 1.f)};
int matteShade(SpGlobals* g) {
  Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    V3f n = sh.Nf(i);
    sh.Oi(i) = sh.Os(i);
    sh.Ci(i) = sh.Os(i) * sh.Cs(i) * (sh.f(0, i) * sh.ambient(i) + sh.f(1, i) * sh.diffuse(i, n));
  }
  return 0;
}

// plastic: Ci = Os * (Cs*(Ka*ambient() + Kd*diffuse(Nf)) +
//                     specularcolor * Ks*specular(Nf, V, roughness)).
enum { P_KS, P_KD, P_KA, P_ROUGH, P_SPEC, P_TEX };
const SpParamDecl plasticParams[] = {SPANGLE_FLOAT("Ks", .5f), SPANGLE_FLOAT("Kd", .5f), SPANGLE_FLOAT("Ka", 1.f),
                                     SPANGLE_FLOAT("roughness", .1f), SPANGLE_COLOR("specularcolor", 1, 1, 1)};
void plasticWith(Shading& sh, SpGlobals* g, const float* tex) {
  // Lit light by light over the whole grid (Shading::lighting), then
  // combined point by point; every loop vectorises.
  const int n = sh.size();
  V3f* nf = sh.temp<V3f>(n);
  V3f* view = sh.temp<V3f>(n);
  float* e = sh.temp<float>(n);
  C3f *amb = sh.temp<C3f>(n), *diff = sh.temp<C3f>(n), *spec = sh.temp<C3f>(n);
  sh.facing(nf, view);
  {
    const float* __restrict r = g->params[P_ROUGH].data;
    const size_t rs = size_t(g->params[P_ROUGH].stride);
    for (int i = 0; i < n; ++i) {
      const float ro = r[size_t(i) * rs];
      e[i] = 8.f / (ro > 1e-4f ? ro : 1e-4f);  // Shading::specularExponent
    }
  }
  sh.lighting(nf, view, e, amb, diff, spec);
  const SpParamValue* P = g->params;
  const float *__restrict ka = P[P_KA].data, *__restrict kd = P[P_KD].data, *__restrict ks = P[P_KS].data,
              *__restrict sc = P[P_SPEC].data;
  const size_t sa = size_t(P[P_KA].stride), sd = size_t(P[P_KD].stride), ss = size_t(P[P_KS].stride),
               sp = size_t(P[P_SPEC].stride);
  const SpVec3 *__restrict Cs = g->Cs, *__restrict Os = g->Os;
  SpVec3 *__restrict Ci = g->Ci, *__restrict Oi = g->Oi;
  const C3f *__restrict A = amb, *__restrict D = diff, *__restrict S = spec;
  for (int i = 0; i < n; ++i) {
    const size_t k = size_t(i);
    float cr = Cs[i].x, cg = Cs[i].y, cb = Cs[i].z;
    if (tex) cr *= tex[i * 3], cg *= tex[i * 3 + 1], cb *= tex[i * 3 + 2];
    const float a = ka[k * sa], d = kd[k * sd], s = ks[k * ss];
    const float* c = sc + k * sp;
    const float o0 = Os[i].x, o1 = Os[i].y, o2 = Os[i].z;
    Oi[i].x = o0, Oi[i].y = o1, Oi[i].z = o2;
    Ci[i].x = o0 * (cr * (a * A[i].x + d * D[i].x) + c[0] * s * S[i].x);
    Ci[i].y = o1 * (cg * (a * A[i].y + d * D[i].y) + c[1] * s * S[i].y);
    Ci[i].z = o2 * (cb * (a * A[i].z + d * D[i].z) + c[2] * s * S[i].z);
  }
}
int plasticShade(SpGlobals* g) {
  Shading sh(g);
  plasticWith(sh, g, nullptr);
  return 0;
}

// paintedplastic: plastic with Cs multiplied by texture(texturename).
const SpParamDecl paintedParams[] = {SPANGLE_FLOAT("Ks", .5f),        SPANGLE_FLOAT("Kd", .5f),
                                     SPANGLE_FLOAT("Ka", 1.f),        SPANGLE_FLOAT("roughness", .1f),
                                     SPANGLE_COLOR("specularcolor", 1, 1, 1), SPANGLE_STRING("texturename", "")};
int paintedShade(SpGlobals* g) {
  Shading sh(g);
  const char* name = sh.str(P_TEX);
  if (*name) {
    float* tex = sh.temp<float>(sh.size() * 3);
    sh.texture(name, 0, 3, tex);  // a missing texture comes back as the fallback colour
    plasticWith(sh, g, tex);
  } else {
    plasticWith(sh, g, nullptr);
  }
  return 0;
}

// metal: Ci = Os * Cs * (Ka*ambient() + Ks*specular(Nf, V, roughness)).
const SpParamDecl metalParams[] = {SPANGLE_FLOAT("Ka", 1.f), SPANGLE_FLOAT("Ks", 1.f), SPANGLE_FLOAT("roughness", .1f)};
int metalShade(SpGlobals* g) {
  Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    V3f n = sh.Nf(i), v = sh.V(i);
    sh.Oi(i) = sh.Os(i);
    sh.Ci(i) = sh.Os(i) * sh.Cs(i) * (sh.f(0, i) * sh.ambient(i) + sh.f(1, i) * sh.specular(i, n, v, sh.f(2, i)));
  }
  return 0;
}

/// Reflection directions and their grid derivatives, for environment maps.
struct Reflections {
  SpVec3 *R, *dRu, *dRv;
};
Reflections reflections(Shading& sh) {
  const int n = sh.size(), w = sh.nu() + 1;
  Reflections r{sh.temp<SpVec3>(n), sh.temp<SpVec3>(n), sh.temp<SpVec3>(n)};
  for (int i = 0; i < n; ++i) as(r.R[i]) = unit(reflect(unit(sh.I(i)), sh.Nf(i)));
  for (int i = 0; i < n; ++i) {
    int x = i % w, y = i / w;
    int iu = x < sh.nu() ? i + 1 : i - 1, iv = y < sh.nv() ? i + w : i - w;
    as(r.dRu[i]) = as(r.R[iu]) - as(r.R[i]);
    as(r.dRv[i]) = as(r.R[iv]) - as(r.R[i]);
  }
  return r;
}

/// An environment lookup into a zeroed temporary (zero where none is named).
float* environment(Shading& sh, SpGlobals* g, const char* name) {
  const int n = sh.size();
  float* env = sh.temp<float>(n * 3);
  std::fill(env, env + size_t(n) * 3, 0.f);
  if (*name) {
    Reflections r = reflections(sh);
    g->host->environment(g->host, name, 0, 3, n, r.R, r.dRu, r.dRv, env);
  }
  return env;
}

// shinymetal: metal plus Kr * environment(texturename, R).
const SpParamDecl shinyParams[] = {SPANGLE_FLOAT("Ka", 1.f), SPANGLE_FLOAT("Ks", 1.f), SPANGLE_FLOAT("Kr", 1.f),
                                   SPANGLE_FLOAT("roughness", .1f), SPANGLE_STRING("texturename", "")};
int shinyShade(SpGlobals* g) {
  Shading sh(g);
  const int n = sh.size();
  const float* env = environment(sh, g, sh.str(4));
  for (int i = 0; i < n; ++i) {
    V3f nn = sh.Nf(i), v = sh.V(i);
    C3f e(env[size_t(i) * 3], env[size_t(i) * 3 + 1], env[size_t(i) * 3 + 2]);
    sh.Oi(i) = sh.Os(i);
    sh.Ci(i) = sh.Os(i) * sh.Cs(i) *
               (sh.f(0, i) * sh.ambient(i) + sh.f(1, i) * sh.specular(i, nn, v, sh.f(3, i)) + sh.f(2, i) * e);
  }
  return 0;
}

// glass: a thin transparent surface without ray tracing. Reflection is
// Kr * fresnel * environment plus a specular highlight; the rest of the light
// passes through: Oi = Os * (fresnel + (1 - Kt) * (1 - fresnel)).
// Fresnel by Schlick's approximation with the index of refraction eta.
enum { G_KA, G_KS, G_KR, G_KT, G_ROUGH, G_ETA, G_ENV };
const SpParamDecl glassParams[] = {SPANGLE_FLOAT("Ka", .2f),         SPANGLE_FLOAT("Ks", .5f),
                                   SPANGLE_FLOAT("Kr", 1.f),         SPANGLE_FLOAT("Kt", 1.f),
                                   SPANGLE_FLOAT("roughness", .05f), SPANGLE_FLOAT("eta", 1.5f),
                                   SPANGLE_STRING("envname", "")};
int glassShade(SpGlobals* g) {
  Shading sh(g);
  const int n = sh.size();
  const float* env = environment(sh, g, sh.str(G_ENV));
  for (int i = 0; i < n; ++i) {
    V3f nn = sh.Nf(i), v = sh.V(i);
    float eta = sh.f(G_ETA, i), r0 = (eta - 1) / (eta + 1);
    r0 *= r0;
    float c = std::clamp(nn.dot(v), 0.f, 1.f), m = 1 - c;
    float fr = r0 + (1 - r0) * m * m * m * m * m;
    C3f e(env[size_t(i) * 3], env[size_t(i) * 3 + 1], env[size_t(i) * 3 + 2]);
    C3f os = sh.Os(i);
    float kt = std::clamp(sh.f(G_KT, i), 0.f, 1.f);
    C3f oi = os * (fr + (1 - kt) * (1 - fr));
    sh.Oi(i) = oi;
    sh.Ci(i) = os * (sh.Cs(i) * sh.f(G_KA, i) * sh.ambient(i) * (1 - kt) +
                     sh.f(G_KS, i) * sh.specular(i, nn, v, sh.f(G_ROUGH, i)) + sh.f(G_KR, i) * fr * e);
  }
  return 0;
}

// ---- Shaders the example scenes of Aqsis and others name, written anew
// from what their RSL computes.

// microscope (Aqsis's): an electron-microscope look, bright where the
// surface turns away: Os * Cs * (Ka + Kd * (1 - (I.N)^2)), I and N unit.
const SpParamDecl microscopeParams[] = {SPANGLE_FLOAT("Kd", .8f), SPANGLE_FLOAT("Ka", .2f)};
int microscopeShade(SpGlobals* g) {
  Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    const float d = unit(sh.I(i)).dot(unit(sh.N(i), unit(sh.Ng(i))));
    sh.Oi(i) = sh.Os(i);
    sh.Ci(i) = sh.Os(i) * sh.Cs(i) * (sh.f(1, i) + sh.f(0, i) * (1.f - d * d));
  }
  return 0;
}

// sticky_texture (Aqsis's): a texture projected along z in shader space
// (s, t = the shader-space x, y of Pref if the primitive gives it, else of
// P), lit like matte: Ct * (Ka * ambient() + Kd * diffuse(Nf)).
const float kNoPref = -1e5f;
const SpParamDecl stickyParams[] = {SPANGLE_FLOAT("Ka", 1.f), SPANGLE_FLOAT("Kd", 1.f),
                                    SPANGLE_PARAM_("Pref", SP_TYPE_POINT, SP_STORAGE_VARYING, 0, kNoPref, kNoPref, kNoPref, nullptr),
                                    SPANGLE_STRING("texturename", "")};
int stickyShade(SpGlobals* g) {
  Shading sh(g);
  const int n = sh.size();
  float *ss = sh.temp<float>(n), *tt = sh.temp<float>(n), *tex = sh.temp<float>(3 * n);
  // Pref only where the primitive gives it (its default is moved into
  // camera space like every point default, so it is not compared).
  const bool hasPref = sh.perPoint(2);
  for (int i = 0; i < n; ++i) {
    const V3f p = sh.toSpace(Shading::Space::Shader, hasPref ? sh.p3(2, i) : sh.P(i));
    ss[i] = p.x, tt[i] = p.y;
  }
  const char* name = sh.str(3);
  const bool textured = *name;
  if (textured) sh.textureAt(name, 0, 3, ss, tt, tex);  // a missing one is the fallback colour
  for (int i = 0; i < n; ++i) {
    const C3f ct = textured ? C3f(tex[3 * i], tex[3 * i + 1], tex[3 * i + 2]) : C3f(1.f);
    sh.Oi(i) = sh.Os(i);
    sh.Ci(i) = ct * (sh.f(0, i) * sh.ambient(i) + sh.f(1, i) * sh.diffuse(i, sh.Nf(i)));
  }
  return 0;
}

// wood2 (Larry Gritz's, BMRT's examples): solid wood in shader space
// scaled by txtscale, rings around z perturbed by noise, a fine grain,
// lit like plastic.
enum { W_KA, W_KD, W_KS, W_ROUGH, W_SPEC, W_RING, W_SCALE, W_LIGHT, W_DARK, W_GRAIN };
const SpParamDecl wood2Params[] = {
    SPANGLE_FLOAT("Ka", 1.f),        SPANGLE_FLOAT("Kd", .75f),       SPANGLE_FLOAT("Ks", .4f),
    SPANGLE_FLOAT("roughness", .1f), SPANGLE_COLOR("specularcolor", 1, 1, 1), SPANGLE_FLOAT("ringscale", 15.f),
    SPANGLE_FLOAT("txtscale", 1.f),  SPANGLE_COLOR("lightwood", .69f, .44f, .25f),
    SPANGLE_COLOR("darkwood", .35f, .22f, .08f), SPANGLE_FLOAT("grainy", 1.f)};
int wood2Shade(SpGlobals* g) {
  Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    const V3f pp = sh.toSpace(Shading::Space::Shader, sh.P(i)) * sh.f(W_SCALE, i);
    const float ringscale = sh.f(W_RING, i);
    float myT = pp.z / ringscale + unitNoise(V3f(pp.x * 8.f, pp.y * 8.f, pp.z)) / 16.f;
    float r = ringscale * unitNoise(V3f(pp.x, myT, pp.y + 12.93f));
    r -= std::floor(r);
    r = 0.2f + 0.8f * smoothstep(0.2f, 0.55f, r) * (1.f - smoothstep(0.75f, 0.8f, r));
    const float grainy = sh.f(W_GRAIN, i);
    const float r2 = grainy * (1.3f - unitNoise(V3f(pp.x * 128.f + 5.f, pp.z * 8.f - 3.f, pp.y * 128.f + 1.f))) +
                     (1.f - grainy);
    const float k = r * r2 * r2;
    const C3f ct = sh.c(W_LIGHT, i) * (1.f - k) + sh.c(W_DARK, i) * k;
    const V3f nf = sh.Nf(i), v = sh.V(i);
    sh.Oi(i) = sh.Os(i);
    sh.Ci(i) = sh.Os(i) * (ct * (sh.f(W_KA, i) * sh.ambient(i) + sh.f(W_KD, i) * sh.diffuse(i, nf)) +
                           sh.c(W_SPEC, i) * sh.f(W_KS, i) * sh.specular(i, nf, v, sh.f(W_ROUGH, i)));
  }
  return 0;
}

}  // namespace

SPANGLE_SURFACE(spMicroscope, "microscope", "Electron-microscope look: Os*Cs*(Ka + Kd*(1 - (I.N)^2))",
                microscopeParams, microscopeShade)
SPANGLE_SURFACE(spSticky, "sticky_texture", "A texture projected along shader-space z (or Pref), lit like matte",
                stickyParams, stickyShade)
SPANGLE_SURFACE(spWood2, "wood2", "Solid wood rings and grain in shader space, lit like plastic", wood2Params,
                wood2Shade)
// Aqsis's example scenes name their headlight surface "default" (with
// defaultsurface's parameters): the same shader under that name.
SPANGLE_SURFACE(spDefaultAlias, "default", "defaultsurface under the name Aqsis's scenes use", defaultParams,
                defaultShade)
SPANGLE_SURFACE(spDefaultSurface, "defaultsurface", "Headlight shading: Os*Cs*(Ka + Kd*(I.N)^2)", defaultParams,
                defaultShade)
SPANGLE_SURFACE0(spConstant, "constant", "Ci = Os*Cs", constantShade)
SPANGLE_SURFACE0(spNull, "null", "Shades nothing: black, opaque as Os (depth and matte passes)", nullShade)
SPANGLE_SURFACE(spMatte, "matte", "Lambertian: Os*Cs*(Ka*ambient + Kd*diffuse)", matteParams, matteShade)
SPANGLE_SURFACE(spPlastic, "plastic", "Diffuse plus a white specular highlight", plasticParams, plasticShade)
SPANGLE_SURFACE(spPainted, "paintedplastic", "plastic with Cs multiplied by a texture", paintedParams, paintedShade)
SPANGLE_SURFACE(spMetal, "metal", "Specular only, tinted by Cs", metalParams, metalShade)
SPANGLE_SURFACE(spShiny, "shinymetal", "metal plus an environment-map reflection", shinyParams, shinyShade)
SPANGLE_SURFACE(spGlass, "glass", "Thin glass: Fresnel reflection, transmission through Opacity", glassParams,
                glassShade)

namespace spangle::stdlib {
const SpPluginDesc* const surfaces[] = {&spDefaultSurface, &spConstant, &spMatte,  &spPlastic,
                                        &spPainted,        &spMetal,    &spShiny,  &spGlass, &spNull,
                                        &spMicroscope,     &spSticky,   &spWood2,  &spDefaultAlias};
const int nsurfaces = int(sizeof(surfaces) / sizeof(surfaces[0]));
}  // namespace spangle::stdlib
