#pragma once
// What the suite's files share (internal to benchmarks/suite*.cpp): running
// a render as its own process and measuring it, comparing images, writing
// scenes, and the sections that suite_sections.cpp adds to the report.

#include "benchmarks/suite.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>

namespace spangle::bench {

namespace fs = std::filesystem;
using json = nlohmann::json;

/// A child process's exit code, wall and CPU seconds and peak memory.
struct Proc {
  int code = -1;
  double wall = 0, cpu = 0, rssMB = 0;
};

/// Errors of an image against a reference over RGBA.
struct Metrics {
  bool ok = false;
  double rmse = 0, maxerr = 0, psnr = 0, over = 0;
};

/// Runs argv as its own process (stdout and stderr discarded); measures it,
/// says on stderr that it ran (with the suite's time so far), and counts
/// it as busy when it had well under the CPU time its threads ask for.
Proc run(const std::vector<std::string>& argv);
/// --threads, as the argument of a render's --threads.
std::string threadsArg();
/// What the machine gave the suite: renders run, and those that had under
/// 70% of the CPU time their threads ask for (a loaded machine, or fewer
/// CPUs than threads: their times are not comparable).
struct Busy {
  int renders = 0, busy = 0;
  std::vector<std::string> examples;  // a few of the busy ones
};
const Busy& busyRenders();
/// The same `runs` times: the walls of each, the last's result.
Proc runRepeated(const std::vector<std::string>& argv, int runs, std::vector<double>& walls);
Metrics compare(const std::string& img, const std::string& ref);
std::string writeBunnyScene(const fs::path& dir, const std::string& obj, int w, int h);
/// A figure of a stats JSON (0 if absent).
double statOf(const json& st, const char* group, const char* key);
json readStats(const std::string& path);
/// The CPU's name.
std::string machine();
/// The one-minute load average (0 if unknown).
double loadAverage();
double median(std::vector<double> v);
std::string writeScene(const fs::path& out, const std::string& name, const std::string& text);

// The report's sections beyond the sweeps (suite_sections.cpp): each renders
// its scenes, appends its Markdown to md and returns its JSON.
json production(const SuiteArgs& args, const fs::path& out, bool quick, int runs, std::string& md);
json scaleSection(const SuiteArgs& args, const fs::path& out, bool quick, int runs, std::string& md);
json parserSection(const fs::path& out, bool quick, int runs, std::string& md);
json particlesSection(const SuiteArgs& args, const fs::path& out, bool quick, int runs, std::string& md);
json abufferSection(const SuiteArgs& args, const fs::path& out, bool quick, int runs, std::string& md);
json blurSection(const SuiteArgs& args, const fs::path& out, bool quick, int runs, std::string& md);

}  // namespace spangle::bench
