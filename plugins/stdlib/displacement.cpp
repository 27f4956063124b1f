// Standard displacement: bumpy (RISpec 3.2): P += Km * amplitude * N, with the
// amplitude from a texture, or from RSL's noise at `frequency` when no
// texture is named (the same function as rsl/shaders/bumpy.sl's). The host
// recomputes N from the displaced P afterwards.
#include "stdlib.h"

#include <spangle/rsl.hpp>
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
      amp = rsl::noise(V3f(sh.s(i) * fr, sh.t(i) * fr, 0.37f));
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

// dented (Larry Gritz's, after the RenderMan Companion's; Aqsis ships it),
// written anew from what it computes: a 1/f sum of |0.5 - noise| over
// `maxoctaves` octaves of the shader-space point times `frequency`, raised
// to `power`, pushes P in along N by Km times that.
enum { D_KM, D_POWER, D_FREQ, D_OCT };
const SpParamDecl dentedParams[] = {SPANGLE_FLOAT("Km", 1.f), SPANGLE_FLOAT("power", 3.f),
                                    SPANGLE_FLOAT("frequency", 1.f), SPANGLE_FLOAT("maxoctaves", 6.f)};
int dentedShade(SpGlobals* g) {
  Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    const V3f p = sh.toSpace(Shading::Space::Shader, sh.P(i)) * sh.f(D_FREQ, i);
    const int octaves = std::clamp(int(sh.f(D_OCT, i)), 0, 24);
    float magnitude = 0.f, size = 1.f;
    for (int k = 0; k < octaves; ++k) {
      magnitude += std::abs(0.5f - unitNoise(p * size)) / size;
      size *= 2.f;
    }
    sh.P(i) -= unit(sh.N(i), unit(sh.Ng(i))) * (sh.f(D_KM, i) * std::pow(magnitude, sh.f(D_POWER, i)));
  }
  return 0;
}

// micro_bumps (Aqsis's example, for its microbe), written anew: with
// Po = the object-space point times `mult`, P moves along N by
// Kd * -(noise(Po)^2 + 0.4 noise(10 Po)^2).
const SpParamDecl microBumpsParams[] = {SPANGLE_FLOAT("mult", 5.f), SPANGLE_FLOAT("Kd", 0.2f)};
int microBumpsShade(SpGlobals* g) {
  Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    const V3f po = sh.toSpace(Shading::Space::Object, sh.P(i)) * sh.f(0, i);
    const float a = unitNoise(po), b = unitNoise(po * 10.f);
    const float d = -(a * a) - 0.4f * (b * b);
    sh.P(i) += unit(sh.N(i), unit(sh.Ng(i))) * (sh.f(1, i) * d);
  }
  return 0;
}

}  // namespace

SPANGLE_DISPLACEMENT(spDented, "dented", "Worn dents: Km * (1/f sum of |0.5 - noise|)^power in along N", dentedParams,
                     dentedShade)
SPANGLE_DISPLACEMENT(spMicroBumps, "micro_bumps", "Aqsis's microbe bumps from object-space noise", microBumpsParams,
                     microBumpsShade)
SPANGLE_DISPLACEMENT(spLumpySin, "lumpy_sin", "Aqsis's lumps: 0.05 Km (sin 10x + sin 30y + sin 20z) along N",
                     lumpyParams, lumpySinShade)
SPANGLE_DISPLACEMENT(spBumpy, "bumpy", "Displace along N by Km * texture (or noise)", bumpyParams, bumpyShade)

namespace spangle::stdlib {
const SpPluginDesc* const displacements[] = {&spBumpy, &spLumpySin, &spDented, &spMicroBumps};
const int ndisplacements = int(sizeof(displacements) / sizeof(displacements[0]));
}  // namespace spangle::stdlib
