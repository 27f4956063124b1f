#pragma once
/// \file
/// The spangle command line: `spangle render`, `spangle info`,
/// `spangle plugins`, `spangle --version`, and subcommands that libraries
/// above this one register (the benchmark suite's `spangle bench`). Exit
/// codes: 0 success, 1 render failure, 2 usage or scene error.

#include <functional>

namespace CLI {
class App;
}

namespace spangle {

enum ExitCode { kExitOk = 0, kExitRenderFailure = 1, kExitSceneError = 2 };

/// A subcommand from outside render/: `add` declares it on the app and
/// returns it with the function that runs it when it is chosen.
struct CliSubcommand {
  CLI::App* command = nullptr;
  std::function<int()> run;
};
using CliSubcommandFactory = CliSubcommand (*)(CLI::App& app);
/// Registers a subcommand (call before runCli, e.g. from a static
/// initialiser of the library that provides it).
void registerCliSubcommand(CliSubcommandFactory f);

/// Runs the command line; returns the exit code. Scene errors (SceneError),
/// render failures and exceptions of registered subcommands become exit codes.
int runCli(int argc, char** argv);

}  // namespace spangle
