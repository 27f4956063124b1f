// Standard light shaders (RISpec 3.2 appendix A). L points from the surface
// towards the light.
#include "stdlib.h"

#include <spangle/sdk.hpp>

using namespace spangle::sdk;

namespace {

const SpParamDecl ambientParams[] = {SPANGLE_FLOAT("intensity", 1.f), SPANGLE_COLOR("lightcolor", 1, 1, 1)};
/// Cl = intensity * lightcolor at every point: once when both are one
/// value for the grid (the usual case), else per point.
void uniformColour(Shading& sh, SpVec3* __restrict Cl) {
  const int n = sh.size();
  if (!sh.perPoint(0) && !sh.perPoint(1)) {
    const C3f c = sh.f(0, 0) * sh.c(1, 0);
    for (int i = 0; i < n; ++i) Cl[i] = SpVec3{c.x, c.y, c.z};
    return;
  }
  for (int i = 0; i < n; ++i) as(Cl[i]) = sh.f(0, i) * sh.c(1, i);
}

int ambientShade(SpGlobals* g) {
  Shading sh(g);
  sh.setAmbient();
  SpVec3* __restrict L = g->L;
  for (int i = 0; i < sh.size(); ++i) L[i] = SpVec3{0.f, 0.f, 0.f};
  uniformColour(sh, g->Cl);
  return 0;
}

// distantlight: solar(to - from, 0); Cl = intensity * lightcolor.
const SpParamDecl distantParams[] = {SPANGLE_FLOAT("intensity", 1.f), SPANGLE_COLOR("lightcolor", 1, 1, 1),
                                     SPANGLE_POINT("from", 0, 0, 0), SPANGLE_POINT("to", 0, 0, 1)};
int distantShade(SpGlobals* g) {
  Shading sh(g);
  const V3f d = sh.p3(2, 0) - sh.p3(3, 0);  // towards the light: from - to
  SpVec3* __restrict L = g->L;
  for (int i = 0; i < sh.size(); ++i) L[i] = SpVec3{d.x, d.y, d.z};
  uniformColour(sh, g->Cl);
  return 0;
}

// pointlight: illuminate(from); Cl = intensity * lightcolor / (L.L).
const SpParamDecl pointParams[] = {SPANGLE_FLOAT("intensity", 1.f), SPANGLE_COLOR("lightcolor", 1, 1, 1),
                                   SPANGLE_POINT("from", 0, 0, 0)};
int pointShade(SpGlobals* g) {
  Shading sh(g);
  const V3f from = sh.p3(2, 0);
  uniformColour(sh, g->Cl);
  const SpVec3* __restrict P = g->P;
  SpVec3* __restrict L = g->L;
  SpVec3* __restrict Cl = g->Cl;
  for (int i = 0; i < sh.size(); ++i) {
    const float x = from.x - P[i].x, y = from.y - P[i].y, z = from.z - P[i].z;
    L[i] = SpVec3{x, y, z};
    const float d2 = x * x + y * y + z * z, m = d2 > 1e-20f ? d2 : 1e-20f;
    Cl[i] = SpVec3{Cl[i].x / m, Cl[i].y / m, Cl[i].z / m};
  }
  return 0;
}

// spotlight: illuminate(from, A, coneangle); Cl = intensity * lightcolor *
// pow(cosangle, beamdistribution) / (L.L) * smoothstep(cos(coneangle),
// cos(coneangle - conedeltaangle), cosangle).
const SpParamDecl spotParams[] = {SPANGLE_FLOAT("intensity", 1.f),      SPANGLE_COLOR("lightcolor", 1, 1, 1),
                                  SPANGLE_POINT("from", 0, 0, 0),       SPANGLE_POINT("to", 0, 0, 1),
                                  SPANGLE_FLOAT("coneangle", 0.5235988f), SPANGLE_FLOAT("conedeltaangle", 0.0872665f),
                                  SPANGLE_FLOAT("beamdistribution", 2.f)};
int spotShade(SpGlobals* g) {
  Shading sh(g);
  V3f from = sh.p3(2, 0), A = unit(sh.p3(3, 0) - from);
  for (int i = 0; i < sh.size(); ++i) {
    V3f L = from - sh.P(i);
    float d2 = std::max(L.length2(), 1e-20f);
    float cosA = (-L).dot(A) / std::sqrt(d2);
    float cone = sh.f(4, i), delta = sh.f(5, i);
    C3f cl(0.f);
    if (cosA > std::cos(cone)) {
      float atten = std::pow(std::max(cosA, 0.f), sh.f(6, i)) / d2;
      atten *= smoothstep(std::cos(cone), std::cos(cone - delta), cosA);
      cl = sh.f(0, i) * sh.c(1, i) * atten;
    }
    sh.L(i) = L;
    sh.Cl(i) = cl;
  }
  return 0;
}

// The shadow() options every shadowed light takes, after its own
// parameters: shadowname, samples, width, blur, bias (negative: Option
// "shadow" "bias", else the renderer's default).
#define SHADOW_PARAMS                                                                              \
  SPANGLE_STRING("shadowname", ""), SPANGLE_FLOAT("samples", 16.f), SPANGLE_FLOAT("width", 1.f), \
      SPANGLE_FLOAT("blur", 0.f), SPANGLE_FLOAT("bias", -1.f)

/// Cl *= 1 - shadow(shadowname, Ps, ...) where the light has a map; `first`
/// is the index of shadowname.
void applyShadow(Shading& sh, int first) {
  const char* map = sh.str(first);
  if (!*map) return;
  const int n = sh.size();
  float* occl = sh.temp<float>(n);
  const SpShadowOptions o{sh.f(first + 1, 0), sh.f(first + 2, 0), sh.f(first + 3, 0), sh.f(first + 4, 0)};
  sh.shadow(map, &sh.P(0), o, occl);
  for (int i = 0; i < n; ++i) sh.Cl(i) *= 1.f - occl[i];
}

// shadowspot (Aqsis's and PRMan's example light): spotlight, its colour
// times 1 - shadow(shadowname, Ps).
const SpParamDecl shadowSpotParams[] = {
    SPANGLE_FLOAT("intensity", 1.f),       SPANGLE_COLOR("lightcolor", 1, 1, 1),  SPANGLE_POINT("from", 0, 0, 0),
    SPANGLE_POINT("to", 0, 0, 1),          SPANGLE_FLOAT("coneangle", 0.5235988f), SPANGLE_FLOAT("conedeltaangle", 0.0872665f),
    SPANGLE_FLOAT("beamdistribution", 2.f), SHADOW_PARAMS};
int shadowSpotShade(SpGlobals* g) {
  spotShade(g);
  Shading sh(g);
  applyShadow(sh, 7);
  return 0;
}

// shadowdistant: distantlight with a shadow map.
const SpParamDecl shadowDistantParams[] = {SPANGLE_FLOAT("intensity", 1.f), SPANGLE_COLOR("lightcolor", 1, 1, 1),
                                           SPANGLE_POINT("from", 0, 0, 0), SPANGLE_POINT("to", 0, 0, 1),
                                           SHADOW_PARAMS};
int shadowDistantShade(SpGlobals* g) {
  distantShade(g);
  Shading sh(g);
  applyShadow(sh, 4);
  return 0;
}

}  // namespace

SPANGLE_LIGHT(spShadowSpot, "shadowspot", "spotlight with a shadow map (shadowname, samples, width, blur, bias)",
              shadowSpotParams, shadowSpotShade)
SPANGLE_LIGHT(spShadowDistant, "shadowdistant", "distantlight with a shadow map (shadowname, samples, width, blur, bias)",
              shadowDistantParams, shadowDistantShade)
SPANGLE_LIGHT(spAmbient, "ambientlight", "Uniform ambient light", ambientParams, ambientShade)
SPANGLE_LIGHT(spDistant, "distantlight", "Parallel light from `from` towards `to`", distantParams, distantShade)
SPANGLE_LIGHT(spPoint, "pointlight", "Point light with inverse-square falloff", pointParams, pointShade)
SPANGLE_LIGHT(spSpot, "spotlight", "Spot light with a cone and a smooth penumbra", spotParams, spotShade)

namespace spangle::stdlib {
const SpPluginDesc* const lights[] = {&spAmbient, &spDistant, &spPoint, &spSpot, &spShadowSpot, &spShadowDistant};
const int nlights = int(sizeof(lights) / sizeof(lights[0]));
}  // namespace spangle::stdlib
