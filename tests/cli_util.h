#pragma once
// Running the spangle program from the tests, as a user would: its exit
// code and what it printed, in a scratch folder of its own.

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <unistd.h>

namespace spangle::test {

struct CliRun {
  int code = -1;     ///< exit code, or 128 + signal
  std::string err;   ///< what it wrote on stderr
  std::string out;   ///< and on stdout
};

inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// The program under test: $SPANGLE_TEST_BINARY if set (to show that a
/// test fails on an older build), else this build's.
inline std::string spangleBinary() {
  const char* b = std::getenv("SPANGLE_TEST_BINARY");
  return b && *b ? b : SPANGLE_BINARY;
}

/// Runs `spangle ARGS` through the shell (so ARGS may redirect), in `dir`
/// if given, killed after `timeout` seconds (code 137: a hang).
inline CliRun runSpangle(const std::string& args, const std::string& dir = "", int timeout = 120,
                         const std::string& env = "") {
  static int n = 0;
  const std::filesystem::path base =
      std::filesystem::temp_directory_path() / ("spangle_cli_" + std::to_string(getpid()) + "_" + std::to_string(n++));
  const std::string cmd = (dir.empty() ? std::string() : "cd '" + dir + "' && ") + env + " timeout -s KILL " +
                          std::to_string(timeout) + " " + spangleBinary() + " " + args + " >" + base.string() +
                          ".out 2>" + base.string() + ".err";
  const int status = std::system(cmd.c_str());
  CliRun r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.out = slurp(base.string() + ".out");
  r.err = slurp(base.string() + ".err");
  std::filesystem::remove(base.string() + ".out");
  std::filesystem::remove(base.string() + ".err");
  return r;
}

struct TempDir {
  std::filesystem::path path;
  TempDir() {
    static int n = 0;
    path = std::filesystem::temp_directory_path() /
           ("spangle_t_" + std::to_string(getpid()) + "_" + std::to_string(n++) + "_" + std::to_string(std::rand()));
    std::filesystem::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  std::string operator/(const std::string& f) const { return (path / f).string(); }
  void write(const std::string& f, const std::string& text) const {
    std::ofstream(path / f, std::ios::binary) << text;
  }
  std::string str() const { return path.string(); }
};

}  // namespace spangle::test
