// Scene conformance: every RIB scene in ../shared/scenes/rib, rendered small
// by the program as a user would (from a scratch folder, -o to it), must
// render whole: exit 0, no warning of something skipped, something drawn
// (alpha, or a depth pass's depth).
// The known exceptions are listed here, each with its reason and exactly
// the warnings it is allowed; a scene that starts to pass must have its
// exception removed (the test says so).
#include "test_util.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <OpenImageIO/imagebuf.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sys/wait.h>

namespace fs = std::filesystem;

namespace {

struct Exception {
  const char* reason;
  std::set<std::string> allowed;  ///< warning keys it may give
  bool skip = false;              ///< not a scene on its own
  /// The allowed warnings do not change the picture (a stray line that is
  /// not RIB, another renderer's knob): the scene counts as whole, and the
  /// warning must still be there (else the exception goes).
  bool harmless = false;
};

const std::map<std::string, Exception>& exceptions() {
  static const std::map<std::string, Exception> e = {
      {"aqsis/fisheye/world.rib", {"a model archive (no WorldBegin) that a fisheye scene not shipped here reads", {}, true}},
      {"aqsis/scenes/statuemodel.rib", {"a model archive (no WorldBegin) read by other scenes", {}, true}},
      {"aqsis/microbe/microbe.rib",
       {"the scene gives micro_bumps (which moves points in by up to 0.14) no displacementbound: a few points "
        "leave their grids' bounds and are clipped (warned)",
        {"displacement bound micro_bumps"}}},
      {"ribtools/Enterprise_ncc1701d.rib",
       {"the scene names its lights' handles where the shader goes (LightSource \"Global_Distant\" "
        "\"distantlight\"), shaders no renderer has: an error by default, skipped with --missing-shaders warn; "
        "its one surface shader, defaultsurface, ignores lights, so the picture is whole",
        {"missing light Global_Ambient", "missing light Global_Distant"}, false, true}},
      {"ribtools/dragonhead.rib",
       {"GeometricApproximation \"tesselation\", another renderer's polygon knob: spangle dices by ShadingRate",
        {"GeometricApproximation tesselation"}, false, true}},
      {"ribtools/uteapot.rib",
       {"its first line is a stray shell command (\"set -x\"), not RIB: warned and skipped", {"unknown request set"},
        false, true}},
  };
  return e;
}

// Notes that are by design, not something skipped.
// "unused -o": the harness gives every scene -o, and a scene of depth passes
// only (aqsis/scenes/tenpatch.rib, a zfile) keeps its own names.
const std::set<std::string> kAlwaysAllowed = {"framebuffer display", "scene plugin path", "framebuffer only",
                                              "unused -o"};

}  // namespace

TEST(Conformance, EverySharedSceneRendersWholeOrIsAKnownException) {
  const fs::path root = fs::path(SPANGLE_SHARED_SCENES) / "rib";
  if (!fs::is_directory(root)) GTEST_SKIP() << "../shared/scenes is not beside this checkout (CI always has it)";
  const fs::path tmp = fs::path(::testing::TempDir()) / "spangle_conformance";
  fs::remove_all(tmp);
  fs::create_directories(tmp);
  int whole = 0, total = 0;
  std::vector<fs::path> scenes;
  for (auto& e : fs::recursive_directory_iterator(root))
    if (e.path().extension() == ".rib") scenes.push_back(e.path());
  std::sort(scenes.begin(), scenes.end());
  ASSERT_GE(scenes.size(), 20u);
  for (const fs::path& scene : scenes) {
    const std::string rel = fs::relative(scene, root).generic_string();
    auto ex = exceptions().find(rel);
    if (ex != exceptions().end() && ex->second.skip) continue;
    ++total;
    const fs::path stats = tmp / "stats.json";
    for (auto& f : fs::directory_iterator(tmp)) fs::remove(f.path());
    const std::string cmd = "cd '" + tmp.string() + "' && " + SPANGLE_BINARY + " render '" + scene.string() +
                            "' -o out.exr --width 64 -q --missing-shaders warn --stats stats.json >/dev/null 2>&1";
    const int status = std::system(cmd.c_str());
    ASSERT_TRUE(WIFEXITED(status)) << rel;
    EXPECT_EQ(WEXITSTATUS(status), 0) << rel;
    std::set<std::string> keys;
    try {
      std::ifstream in(stats);
      const nlohmann::json j = nlohmann::json::parse(in);
      for (auto& [k, n] : j["warnings"].items()) keys.insert(k);
    } catch (...) {
      ADD_FAILURE() << rel << ": no stats";
    }
    std::set<std::string> unexpected;
    for (const std::string& k : keys)
      if (!kAlwaysAllowed.count(k) && !(ex != exceptions().end() && ex->second.allowed.count(k))) unexpected.insert(k);
    for (const std::string& k : unexpected) ADD_FAILURE() << rel << ": warning \"" << k << "\"";
    // Something drawn (in any frame: several frames write out.NNNN.exr):
    // alpha, or for a depth pass alone its depth maps' finite depths.
    double alpha = 0;
    for (auto& f : fs::directory_iterator(tmp)) {
      if (!f.is_regular_file() || f.path().filename() == "stats.json") continue;
      OIIO::ImageBuf b(f.path().string());
      if (!b.read()) continue;
      const int nc = b.spec().nchannels;
      const bool depth = nc == 1 && b.spec().channelnames[0] == "Z";
      std::vector<float> px(size_t(b.spec().width) * size_t(b.spec().height) * size_t(nc));
      b.get_pixels(b.roi(), OIIO::TypeDesc::FLOAT, px.data());
      for (size_t i = size_t(nc) - 1; i < px.size(); i += size_t(nc)) alpha += depth ? std::isfinite(px[i]) : px[i];
    }
    EXPECT_GT(alpha, 0.0) << rel << ": nothing drawn";
    const bool clean = unexpected.empty() && WEXITSTATUS(status) == 0 && alpha > 0;
    bool anyAllowed = false;
    if (ex != exceptions().end())
      for (const std::string& k : keys) anyAllowed |= ex->second.allowed.count(k) > 0;
    const bool harmless = ex != exceptions().end() && ex->second.harmless;
    if (harmless) {
      EXPECT_TRUE(anyAllowed) << rel << " no longer warns: remove its exception (" << ex->second.reason << ")";
    }
    if (clean && (!anyAllowed || harmless)) {
      ++whole;
      EXPECT_TRUE(ex == exceptions().end() || harmless)
          << rel << " now renders whole: remove its exception (" << ex->second.reason << ")";
    }
  }
  std::printf("conformance: %d of %d scenes render whole; the others are the listed exceptions\n", whole, total);
}
