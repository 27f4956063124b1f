// Standard displacement: bumpy (RISpec 3.2): P += Km * amplitude * N, with the
// amplitude from a texture, or from noise at `frequency` when no texture is
// named. The host recomputes N from the displaced P afterwards.
#include "stdlib.h"

#include <spangle/sdk.hpp>

using namespace spangle::sdk;

namespace {

const SpParamDecl bumpyParams[] = {SPANGLE_FLOAT("Km", 1.f), SPANGLE_STRING("texturename", ""),
                                   SPANGLE_FLOAT("frequency", 4.f)};
int bumpyShade(SpGlobals* g) {
  Shading sh(g);
  const char* name = sh.str(1);
  float* tex = sh.temp<float>(sh.size());
  bool useTex = *name && sh.texture(name, 0, 1, tex);
  for (int i = 0; i < sh.size(); ++i) {
    float amp;
    if (useTex) {
      amp = tex[i];
    } else {
      // Noise over the surface parameters: the same on every grid that
      // shares a point, so displaced grids stay crack-free.
      float fr = sh.f(2, i);
      amp = 0.5f * (noise(sh.s(i) * fr, sh.t(i) * fr, 0.37f) + 1.f);
    }
    V3f n = unit(sh.N(i), unit(sh.Ng(i)));
    sh.P(i) += n * (sh.f(0, i) * amp);
  }
  return 0;
}

// lumpy_sin (Aqsis's example shader, written anew from what it computes):
// P += Km * 0.05 (sin 10x + sin 30y + sin 20z) * normalize(N), x, y, z the
// point in the current (camera) space as the scenes that use it expect.
const SpParamDecl lumpyParams[] = {SPANGLE_FLOAT("Km", 1.f)};
int lumpySinShade(SpGlobals* g) {
  Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    const V3f p = sh.P(i);
    const float amp = sh.f(0, i) * 0.05f * (std::sin(10.f * p.x) + std::sin(30.f * p.y) + std::sin(20.f * p.z));
    sh.P(i) += unit(sh.N(i), unit(sh.Ng(i))) * amp;
  }
  return 0;
}

}  // namespace

SPANGLE_DISPLACEMENT(spLumpySin, "lumpy_sin", "Aqsis's lumps: 0.05 Km (sin 10x + sin 30y + sin 20z) along N",
                     lumpyParams, lumpySinShade)
SPANGLE_DISPLACEMENT(spBumpy, "bumpy", "Displace along N by Km * texture (or noise)", bumpyParams, bumpyShade)

namespace spangle::stdlib {
const SpPluginDesc* const displacements[] = {&spBumpy, &spLumpySin};
const int ndisplacements = 2;
}  // namespace spangle::stdlib
