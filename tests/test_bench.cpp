// The benchmark suite's quick profile end to end: the report files, the
// reference agreement, and the trends the suite exists to show. No timing
// is asserted.
#include "test_util.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

namespace fs = std::filesystem;
using json = nlohmann::json;

TEST(BenchSuite, QuickProfileWritesReportsAndShowsTheTrends) {
  // Names of this process's own: two suites on one machine must not share them.
  const std::string me = std::to_string(getpid());
  fs::path out = fs::path(::testing::TempDir()) / ("spangle_bench_quick_" + me);
  fs::path here = fs::path(::testing::TempDir()) / ("spangle_bench_cwd_" + me);
  fs::remove_all(out);
  fs::remove_all(here);
  fs::create_directories(here);
  // On one CPU (as a taskset or a container's cpuset gives), from a folder
  // of its own: the report must say the thread figures are not the
  // renderer's, and nothing may land in the folder it was started from.
  const fs::path err = out.string() + ".err";
  std::string cmd = "cd '" + here.string() + "' && taskset -c 0 " + std::string(SPANGLE_BINARY) + " bench --quick --out " +
                    out.string() + " 2>" + err.string();
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  EXPECT_TRUE(fs::is_empty(here)) << "the bench wrote into the folder it was started from";
  {
    std::ifstream e(err);
    std::stringstream es;
    es << e.rdbuf();
    EXPECT_NE(es.str().find("] render 1: "), std::string::npos) << "no progress per render";
    EXPECT_NE(es.str().find("may use 1 CPU"), std::string::npos) << es.str().substr(0, 2000);
    std::ifstream m(out / "report.md");
    std::stringstream ms;
    ms << m.rdbuf();
    EXPECT_NE(ms.str().find("WARNING: this process may run on 1 CPU only"), std::string::npos);
    EXPECT_NE(ms.str().find("Renders ran on 2 threads (1 CPU allowed of"), std::string::npos);
  }
  fs::remove(err);
  fs::remove_all(here);
  for (const char* f : {"report.json", "report.csv", "report.md", "plots/pareto_quadrics.png", "plots/memory.png",
                        "plots/threads.png", "plots/mps.png"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  std::ifstream in(out / "report.json");
  json r = json::parse(in);
  EXPECT_EQ(r["profile"], "quick");
  EXPECT_TRUE(r.contains("machine"));
  EXPECT_TRUE(r.contains("build_type"));
  EXPECT_EQ(r["machine"]["cpus_allowed"], 1);
  EXPECT_TRUE(r["machine"].contains("load_average_start"));
  EXPECT_TRUE(r["machine"].contains("load_average_end"));
  EXPECT_EQ(r["threads"], 2);
  EXPECT_GT(r["renders"]["count"].get<int>(), 50);
  auto find = [&](const std::string& scene, const std::string& sweep, const std::string& setting) -> const json& {
    for (const json& x : r["runs"])
      if (x["scene"] == scene && x["sweep"] == sweep && x["setting"] == setting) return x;
    static json none;
    ADD_FAILURE() << "no run " << scene << " " << sweep << " " << setting;
    return none;
  };
  for (const char* scene : {"quadrics", "polygons", "transparent"}) {
    auto rmse = [&](const char* sweep, const char* s) { return find(scene, sweep, s)["error"]["rmse"].get<double>(); };
    // Error falls as sampling and shading refine ...
    EXPECT_GT(rmse("PixelSamples", "1"), rmse("PixelSamples", "4")) << scene;
    EXPECT_GT(rmse("ShadingRate", "4"), rmse("ShadingRate", "0.5")) << scene;
    // ... and the default render agrees with the independent ray-cast
    // reference (RMSE 0.01, the reference's own noise is far below).
    EXPECT_LT(rmse("PixelSamples", "4"), 0.01) << scene;
    for (const json& x : r["runs"]) EXPECT_EQ(x["exit_code"], 0) << x.dump();
  }
  // Bucketed memory grows far slower than a full-frame buffer's.
  double b0 = find("quadrics", "resolution-bucketed", "128")["peak_rss_mb"];
  double b1 = find("quadrics", "resolution-bucketed", "512")["peak_rss_mb"];
  double f1 = find("quadrics", "resolution-fullframe", "512")["peak_rss_mb"];
  EXPECT_LT(b1 - b0, 0.5 * (f1 - b0));
  // The A-buffer run stores fragments; the z-buffer run none.
  EXPECT_GT(find("quadrics", "hider", "abuffer")["fragments"].get<uint64_t>(), 0u);
  EXPECT_EQ(find("quadrics", "hider", "zbuffer")["fragments"].get<uint64_t>(), 0u);
  // Blur coarsening stays within its error budget (10% above the frame
  // with it off, against a high-sample reference) and dices fewer
  // micropolygons.
  const json& peers = r["blur"]["peers"]["scenes"];
  ASSERT_EQ(peers.size(), 2u);
  for (const json& sc : peers) {
    const json& curve = sc["curve"];
    ASSERT_EQ(curve.size(), 2u) << sc.dump();
    EXPECT_GT(curve[0]["rmse"].get<double>(), 0) << sc["scene"];
    EXPECT_LE(curve[1]["rmse_x_off"].get<double>(), 1.10) << sc["scene"];
    EXPECT_LT(curve[1]["micropolygons"].get<double>(), curve[0]["micropolygons"].get<double>()) << sc["scene"];
  }
  for (const json& f : r["blur"]["rmse_vs_reference"]) {
    EXPECT_GT(f["rmse_off"].get<double>(), 0) << f["frame"];
    EXPECT_LE(f["rmse_default"].get<double>(), 1.10 * f["rmse_off"].get<double>()) << f["frame"];
  }
  fs::remove_all(out);
}
