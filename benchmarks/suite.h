#pragma once
// `spangle bench`: the scene suite that reports speed against error for every
// quality knob, memory against resolution, and scaling against threads.
#include <string>

namespace spangle::bench {

struct SuiteArgs {
  bool quick = false;
  std::string out;          ///< output directory
  std::string spangle;      ///< the spangle binary to run for each render
  std::string scenes;       ///< benchmarks/scenes
  int runs = 0;             ///< 0: 1 for --quick, 3 otherwise
  std::string baseline;     ///< an older spangle binary to time in the same run (e.g. a build of 31992b6)
  bool productionOnly = false;  ///< skip the quality sweeps
  std::string shared;       ///< ../shared/scenes: the sphere grid and the bunny model
  int threads = 2;          ///< --threads: the threads of every render but the thread sweep's one-thread runs
};

/// Runs the suite; returns the process exit code.
int runSuite(const SuiteArgs& args);

}  // namespace spangle::bench
