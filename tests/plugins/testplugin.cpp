// A plugin for the loading tests: a surface "testflat" (Ci = Os * tint).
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
}  // namespace
SPANGLE_SURFACE(flat, "testflat", "flat colour", params, shade)
SPANGLE_PLUGIN("test plugin", &flat)
