// Standard light shaders (RISpec 3.2 appendix A). L points from the surface
// towards the light.
#include "stdlib.h"

#include <spangle/sdk.hpp>

using namespace spangle::sdk;

namespace {

const SpParamDecl ambientParams[] = {SPANGLE_FLOAT("intensity", 1.f), SPANGLE_COLOR("lightcolor", 1, 1, 1)};
int ambientShade(SpGlobals* g) {
  Shading sh(g);
  sh.setAmbient();
  for (int i = 0; i < sh.size(); ++i) {
    sh.L(i) = V3f(0.f);
    sh.Cl(i) = sh.f(0, i) * sh.c(1, i);
  }
  return 0;
}

// distantlight: solar(to - from, 0); Cl = intensity * lightcolor.
const SpParamDecl distantParams[] = {SPANGLE_FLOAT("intensity", 1.f), SPANGLE_COLOR("lightcolor", 1, 1, 1),
                                     SPANGLE_POINT("from", 0, 0, 0), SPANGLE_POINT("to", 0, 0, 1)};
int distantShade(SpGlobals* g) {
  Shading sh(g);
  V3f L = sh.p3(2, 0) - sh.p3(3, 0);  // towards the light: from - to
  for (int i = 0; i < sh.size(); ++i) {
    sh.L(i) = L;
    sh.Cl(i) = sh.f(0, i) * sh.c(1, i);
  }
  return 0;
}

// pointlight: illuminate(from); Cl = intensity * lightcolor / (L.L).
const SpParamDecl pointParams[] = {SPANGLE_FLOAT("intensity", 1.f), SPANGLE_COLOR("lightcolor", 1, 1, 1),
                                   SPANGLE_POINT("from", 0, 0, 0)};
int pointShade(SpGlobals* g) {
  Shading sh(g);
  V3f from = sh.p3(2, 0);
  for (int i = 0; i < sh.size(); ++i) {
    V3f L = from - sh.P(i);
    sh.L(i) = L;
    sh.Cl(i) = sh.f(0, i) * sh.c(1, i) / std::max(L.length2(), 1e-20f);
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

}  // namespace

SPANGLE_LIGHT(spAmbient, "ambientlight", "Uniform ambient light", ambientParams, ambientShade)
SPANGLE_LIGHT(spDistant, "distantlight", "Parallel light from `from` towards `to`", distantParams, distantShade)
SPANGLE_LIGHT(spPoint, "pointlight", "Point light with inverse-square falloff", pointParams, pointShade)
SPANGLE_LIGHT(spSpot, "spotlight", "Spot light with a cone and a smooth penumbra", spotParams, spotShade)

namespace spangle::stdlib {
const SpPluginDesc* const lights[] = {&spAmbient, &spDistant, &spPoint, &spSpot};
const int nlights = int(sizeof(lights) / sizeof(lights[0]));
}  // namespace spangle::stdlib
