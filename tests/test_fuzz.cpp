// Randomly corrupted RIB files never crash or hang the renderer: each is
// either rendered or rejected with a located SceneError. A thousand run
// in-process (parse, build and render; resolution capped at 48x32 to keep
// the suite fast: the parser and builder see the corrupted input as it is),
// and a few dozen through the real binary with a time limit.

#include "test_util.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <sys/wait.h>

using namespace spangle;
using namespace spangle::test;

namespace {

std::string baseScene() {
  std::ifstream in(sourceDir() + "/scenes/default.rib");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string corrupt(const std::string& src, std::mt19937& rng) {
  static const char* tokens[] = {"[", "]", "\"", "AttributeEnd", "AttributeBegin", "WorldEnd", "WorldBegin",
                                 "1e30", "-1e30", "0", "-1", "nan", "1e-30", "Sphere", "#", "\n",
                                 "Polygon", "\"P\"", "FrameBegin", "TransformEnd", "99999", "ReadArchive",
                                 "PointsPolygons [3] [0 1 9]", "Format 1 1 1", "ShadingRate 0", "Sides 1"};
  std::string s = src;
  std::uniform_int_distribution<int> op(0, 5), ntok(0, int(std::size(tokens)) - 1);
  int edits = 1 + int(rng() % 4);
  for (int e = 0; e < edits && !s.empty(); ++e) {
    size_t at = rng() % s.size();
    switch (op(rng)) {
      case 0: s[at] = char(32 + rng() % 95); break;                       // printable byte
      case 1: s.erase(at, 1 + rng() % 40); break;                         // delete a span
      case 2: s.insert(at, s.substr(rng() % s.size(), 1 + rng() % 60)); break;  // duplicate a span
      case 3: s.insert(at, std::string(" ") + tokens[ntok(rng)] + " "); break;
      case 4: {  // change a digit
        size_t d = s.find_first_of("0123456789", at);
        if (d != std::string::npos) s[d] = char('0' + rng() % 10);
        break;
      }
      default: s[at] = char(rng() % 256); break;  // any byte, binary included
    }
  }
  return s;
}

/// `count` corruptions of `base`, each parsed, built and rendered in-process
/// (resolution capped at 48x32): rendered with finite pixels, or rejected
/// with a located SceneError. Counts frames rendered and files rejected.
void fuzzInProcess(const std::string& base, uint32_t seed, int count, int& rendered, int& rejected) {
  std::mt19937 rng(seed);
  rendered = rejected = 0;
  for (int n = 0; n < count; ++n) {
    std::string rib = corrupt(base, rng);
    Diagnostics diag;
    diag.setLevel(Diagnostics::Level::Quiet);
    RiBuilder ri(diag, PluginRegistry::standard(), [&](Scene& s) {
      s.options.xres = std::min(s.options.xres, 48);
      s.options.yres = std::min(s.options.yres, 32);
      RenderSettings rs;
      rs.threads = 2;
      FrameResult r = renderFrame(s, rs, diag);
      for (float v : r.image.rgba) ASSERT_TRUE(std::isfinite(v));
      ++rendered;
    });
    try {
      RibParser(ri).parseString(rib, "fuzz.rib");
    } catch (const SceneError& e) {
      // A real location: the file, a line and a column within it, in the
      // message as file:line:column.
      const FileLoc& loc = e.loc();
      EXPECT_EQ(loc.file, "fuzz.rib") << e.what();
      EXPECT_GE(loc.line, 1) << e.what();
      EXPECT_LE(loc.line, int(std::count(rib.begin(), rib.end(), '\n')) + 1) << e.what();
      EXPECT_GE(loc.column, 1) << e.what();
      EXPECT_EQ(std::string(e.what()).rfind(loc.str() + ":", 0), 0u) << e.what();
      ++rejected;
    }
  }
}

}  // namespace

TEST(Fuzz, ThousandCorruptedScenesNeverCrash) {
  int rendered, rejected;
  fuzzInProcess(baseScene(), 20261214, 1000, rendered, rejected);
  std::printf("fuzz: %d rendered, %d rejected with a location\n", rendered, rejected);
  EXPECT_GT(rendered, 100);
  EXPECT_GT(rejected, 100);
}

TEST(Fuzz, CorruptedSolidsAndSweptSpheresNeverCrash) {
  // scenes/glass.rib (CSG over a swept sphere, a cylinder and translucent
  // glass) corrupted: rendered, or rejected with a location.
  std::ifstream in(sourceDir() + "/scenes/glass.rib");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string base = ss.str();
  ASSERT_NE(base.find("SolidBegin"), std::string::npos);
  int rendered, rejected;
  fuzzInProcess(base, 1214, 300, rendered, rejected);
  std::printf("fuzz (solids): %d rendered, %d rejected with a location\n", rendered, rejected);
  EXPECT_GT(rendered, 30);
  EXPECT_GT(rejected, 30);
}

TEST(Fuzz, CorruptedScenesThroughTheBinary) {
  namespace fs = std::filesystem;
  const std::string base = baseScene();
  std::mt19937 rng(99);
  fs::path dir = fs::temp_directory_path() / ("spangle_fuzz_" + std::to_string(getpid()));
  fs::create_directories(dir);
  for (int n = 0; n < 24; ++n) {
    std::string rib = corrupt(base, rng);
    // Keep renders small without touching the corruption: prepend options
    // that the scene's own Format (if intact) overrides only upward in size.
    fs::path f = dir / ("case" + std::to_string(n) + ".rib");
    std::ofstream(f) << rib;
    std::string cmd = "timeout 60 " + std::string(SPANGLE_BINARY) + " render " + f.string() + " -o " +
                      (dir / "out.exr").string() + " -q >/dev/null 2>&1";
    int status = std::system(cmd.c_str());
    ASSERT_TRUE(WIFEXITED(status));
    int code = WEXITSTATUS(status);
    EXPECT_TRUE(code == 0 || code == 2) << "exit " << code << " for " << f << " (124 = timed out)";
  }
  fs::remove_all(dir);
}
