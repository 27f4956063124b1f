// The standard library's descriptor tables (one per file) and its query.
#pragma once
#include <spangle/plugin.h>

namespace spangle::stdlib {
extern const SpShaderDesc* const surfaces[];
extern const int nsurfaces;
extern const SpShaderDesc* const lights[];
extern const int nlights;
extern const SpShaderDesc* const displacements[];
extern const int ndisplacements;
extern const SpShaderDesc* const displays[];
extern const int ndisplays;
}  // namespace spangle::stdlib

/// The standard library's plugin query: the same SpPluginInfo a shared
/// plugin returns, linked into the renderer.
extern "C" const SpPluginInfo* spangle_stdlib_query(void);
