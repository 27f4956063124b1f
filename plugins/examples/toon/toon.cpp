// A toon surface with its own parameter (the number of bands) and a custom
// light (a head light at the eye), in one plugin file.
#include <spangle/sdk.hpp>

using namespace spangle::sdk;

namespace {

enum { BANDS, RIM };
const SpParamDecl toonParams[] = {SPANGLE_FLOAT("bands", 3.f), SPANGLE_COLOR("rimcolor", 0, 0, 0)};

// Diffuse lighting quantized into `bands` flat levels, plus a rim where the
// surface turns away from the viewer.
int toonShade(SpGlobals* g) {
  Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    V3f n = sh.Nf(i), v = sh.V(i);
    C3f d = sh.diffuse(i, n);
    float level = std::max({d.x, d.y, d.z});
    float bands = std::max(1.f, sh.f(BANDS, i));
    float q = std::ceil(level * bands) / bands;
    float rim = 1.f - smoothstep(0.f, 0.3f, n.dot(v));
    sh.Oi(i) = sh.Os(i);
    sh.Ci(i) = sh.Os(i) * (sh.Cs(i) * q + sh.c(RIM, i) * rim);
  }
  return 0;
}

const SpParamDecl headParams[] = {SPANGLE_FLOAT("intensity", 1.f)};

// A distant light shining from the eye along the view direction.
int headShade(SpGlobals* g) {
  Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    sh.L(i) = -sh.P(i);  // towards the eye, at the camera-space origin
    sh.Cl(i) = C3f(sh.f(0, i));
  }
  return 0;
}

}  // namespace

SPANGLE_SURFACE(toonDesc, "toon", "Banded diffuse with a rim", toonParams, toonShade)
SPANGLE_LIGHT(headDesc, "headlight", "A light at the eye", headParams, headShade)
SPANGLE_PLUGIN("toon example", &toonDesc, &headDesc)
