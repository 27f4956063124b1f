// A toon surface with its own parameter (the number of bands) and a custom
// light (a head light at the eye), in one plugin file.
#include <spangle/sdk.hpp>

using namespace spangle::sdk;

namespace {

// Each shader's parameters, declared once: the descriptors' tables
// (ToonParams[]) and the indices the shaders read them by (Toon::bands).
#define TOON_PARAMS(P) P(FLOAT, bands, 3.f) P(COLOR, rimcolor, 0.f, 0.f, 0.f)
SPANGLE_PARAMETERS(Toon, TOON_PARAMS)
#define HEAD_PARAMS(P) P(FLOAT, intensity, 1.f)
SPANGLE_PARAMETERS(Head, HEAD_PARAMS)

// Diffuse lighting quantized into `bands` flat levels, plus a rim where the
// surface turns away from the viewer.
int toonShade(SpGlobals* g) {
  Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    V3f n = sh.Nf(i), v = sh.V(i);
    C3f d = sh.diffuse(i, n);
    float level = std::max({d.x, d.y, d.z});
    float bands = std::max(1.f, sh.f(Toon::bands, i));
    float q = std::ceil(level * bands) / bands;
    float rim = 1.f - smoothstep(0.f, 0.3f, n.dot(v));
    sh.Oi(i) = sh.Os(i);
    sh.Ci(i) = sh.Os(i) * (sh.Cs(i) * q + sh.c(Toon::rimcolor, i) * rim);
  }
  return 0;
}

// A distant light shining from the eye along the view direction.
int headShade(SpGlobals* g) {
  Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    sh.L(i) = -sh.P(i);  // towards the eye, at the camera-space origin
    sh.Cl(i) = C3f(sh.f(Head::intensity, i));
  }
  return 0;
}

}  // namespace

SPANGLE_SURFACE(toonDesc, "toon", "Banded diffuse with a rim", ToonParams, toonShade)
SPANGLE_LIGHT(headDesc, "headlight", "A light at the eye", HeadParams, headShade)
SPANGLE_PLUGIN("toon example", &toonDesc, &headDesc)
