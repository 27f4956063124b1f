#include "stdlib.h"

#include <vector>

extern "C" const SpPluginInfo* spangle_stdlib_query(void) {
  using namespace spangle::stdlib;
  static const std::vector<const SpPluginDesc*> all = [] {
    std::vector<const SpPluginDesc*> v;
    for (int i = 0; i < nsurfaces; ++i) v.push_back(surfaces[i]);
    for (int i = 0; i < ndisplacements; ++i) v.push_back(displacements[i]);
    for (int i = 0; i < nlights; ++i) v.push_back(lights[i]);
    for (int i = 0; i < natmospheres; ++i) v.push_back(atmospheres[i]);
    for (int i = 0; i < ndisplays; ++i) v.push_back(displays[i]);
    return v;
  }();
  static const SpPluginInfo info = {SPANGLE_ABI_VERSION, "spangle standard library", int(all.size()), all.data()};
  return &info;
}
