// A plugin for the loading tests: a surface "testflat" (Ci = Os * tint),
// and "testfootprint", which shows the texture footprint the SDK computes:
// Ci = (|ds/dx| + |ds/dy|, |dt/dx| + |dt/dy|, 0) * scale; and a displacement
// "testwave"; "testfails", which fails.
#include <spangle/sdk.hpp>

#include <cmath>

namespace {
const SpParamDecl params[] = {SPANGLE_COLOR("tint", 0.25f, 0.5f, 0.75f)};
int shade(SpGlobals* g) {
  spangle::sdk::Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    sh.Oi(i) = sh.Os(i);
    sh.Ci(i) = sh.Os(i) * sh.c(0, i);
  }
  return 0;
}
const SpParamDecl fpParams[] = {SPANGLE_FLOAT("scale", 1.f)};
int footprint(SpGlobals* g) {
  spangle::sdk::Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    float dsdx, dtdx, dsdy, dtdy;
    sh.stDerivatives(i, dsdx, dtdx, dsdy, dtdy);
    const float k = sh.f(0, i);
    sh.Oi(i) = spangle::sdk::V3f(1.f);
    sh.Ci(i) = spangle::sdk::V3f((std::abs(dsdx) + std::abs(dsdy)) * k, (std::abs(dtdx) + std::abs(dtdy)) * k, 0.f);
  }
  return 0;
}
// Displacement along N by amp * sin(freq * (x + y + z)) of P in the current
// space: a function of position only, so grids sharing a point displace it
// alike when they agree on its normal.
const SpParamDecl waveParams[] = {SPANGLE_FLOAT("amp", 0.1f), SPANGLE_FLOAT("freq", 5.f)};
int wave(SpGlobals* g) {
  spangle::sdk::Shading sh(g);
  for (int i = 0; i < sh.size(); ++i) {
    const spangle::sdk::V3f p = sh.P(i);
    sh.P(i) += sh.N(i) * (sh.f(0, i) * std::sin(sh.f(1, i) * (p.x + p.y + p.z)));
  }
  return 0;
}
// A surface that gives up: it warns, then returns an error on every grid
// (the frame fails, naming it and its RIB line).
int givesUp(SpGlobals* g) {
  g->host->warning(g->host, "the moon is not in the right phase");
  return 3;
}
}  // namespace
SPANGLE_SURFACE0(fails, "testfails", "warns and fails on every grid", givesUp)
SPANGLE_SURFACE(flat, "testflat", "flat colour", params, shade)
SPANGLE_SURFACE(fp, "testfootprint", "the screen-space derivatives of s and t", fpParams, footprint)
SPANGLE_DISPLACEMENT(wv, "testwave", "displace along N by amp * sin(freq * (x + y + z))", waveParams, wave)
SPANGLE_PLUGIN("test plugin", &flat, &fp, &wv, &fails)
