// The standard library's descriptor tables (one per file) and its query.
#pragma once
#include <spangle/plugin.h>

namespace spangle::stdlib {
extern const SpPluginDesc* const surfaces[];
extern const int nsurfaces;
extern const SpPluginDesc* const lights[];
extern const int nlights;
extern const SpPluginDesc* const displacements[];
extern const int ndisplacements;
extern const SpPluginDesc* const atmospheres[];  ///< volume and imager shaders
extern const int natmospheres;
extern const SpPluginDesc* const displays[];
extern const int ndisplays;
}  // namespace spangle::stdlib

/// The standard library's plugin query: the same SpPluginInfo a shared
/// plugin returns, linked into the renderer.
extern "C" const SpPluginInfo* spangle_stdlib_query(void);
