// A plugin that claims another ABI version: the loader must refuse it.
#include <spangle/sdk.hpp>

namespace {
int shade(SpGlobals*) { return 0; }
}  // namespace
SPANGLE_SURFACE0(bad, "badabi", "built for ABI 999", shade)
extern "C" __attribute__((visibility("default"))) const SpPluginInfo* spangle_plugin_query(void) {
  static const SpPluginDesc* const descs[] = {&bad};
  static const SpPluginInfo info = {999, "bad abi", 1, descs};
  return &info;
}
