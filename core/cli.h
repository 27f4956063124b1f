#pragma once
/// \file
/// The spangle command line: `spangle render`, `spangle info`,
/// `spangle --version`. Exit codes: 0 success, 1 render failure, 2 usage or
/// scene error.

namespace spangle {

enum ExitCode { kExitOk = 0, kExitRenderFailure = 1, kExitSceneError = 2 };

int runCli(int argc, char** argv);

}  // namespace spangle
