#pragma once
/// \file
/// Finds and loads spangle_oiio.so the first time it is asked for (once,
/// thread-safe). Searched: $SPANGLE_OIIO_MODULE, beside the running program,
/// <program>/../lib/spangle/, the build tree, the install directory.

#include "spangle_oiio.h"

#include <string>

namespace spangle {

/// The module, or null with what was searched and why it failed in `why`.
const SpOiio* oiioModule(std::string* why = nullptr);

}  // namespace spangle
