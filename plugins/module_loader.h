#pragma once
/// \file
/// Finds and opens one of spangle's own modules (spangle_oiio.so,
/// spangle_view.so): libraries with heavy dependencies that only some runs
/// need, loaded the first time they are asked for. Searched: $ENV_VAR,
/// beside the running program, <program>/../lib/spangle/, the build tree,
/// the install directory.

#include <string>

namespace spangle {

struct ModuleSearch {
  const char* file;         ///< "spangle_oiio.so"
  const char* envVar;       ///< "SPANGLE_OIIO_MODULE"
  const char* buildPath;    ///< where the build tree has it
  const char* installPath;  ///< where the install puts it
  const char* entry;        ///< the C function it exports
};

/// The entry function's address in the first module found that exports it
/// and that `accept` (given the entry) takes; else null, with every path
/// tried and why in `why`.
void* openModule(const ModuleSearch& m, bool (*accept)(void* entry), std::string* why);

}  // namespace spangle
