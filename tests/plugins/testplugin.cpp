// A plugin for the loading tests: a surface "testflat" (Ci = Os * tint),
// and "testfootprint", which shows the texture footprint the SDK computes:
// Ci = (|ds/dx| + |ds/dy|, |dt/dx| + |dt/dy|, 0) * scale.
#include <spangle/sdk.hpp>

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
}  // namespace
SPANGLE_SURFACE(flat, "testflat", "flat colour", params, shade)
SPANGLE_SURFACE(fp, "testfootprint", "the screen-space derivatives of s and t", fpParams, footprint)
SPANGLE_PLUGIN("test plugin", &flat, &fp)
