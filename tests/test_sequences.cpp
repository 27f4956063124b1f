// Sequences from the command line: frame selections, frame-numbered names
// and scene patterns, --skip-existing, --keep-going, shares of a job array,
// and an interrupt that leaves only complete files.
#include "render/frames.h"
#include "test_util.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <OpenImageIO/imagebuf.h>

#include <chrono>
#include <csignal>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

using namespace spangle;
namespace fs = std::filesystem;

namespace {

fs::path freshDir(const char* name) {
  fs::path d = fs::path(::testing::TempDir()) / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string frameRib(int i, const char* display = "frame.####.exr") {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "FrameBegin %d\nDisplay \"%s\" \"openexr\" \"rgba\"\nFormat 48 32 1\nPixelSamples 2 2\n"
                "Projection \"perspective\" \"fov\" [40]\nTranslate 0 0 5\nWorldBegin\nSurface \"constant\"\n"
                "Translate %g 0 0\nSphere 1 -1 1 360\nWorldEnd\nFrameEnd\n",
                i, display, (i - 4) * 0.2);
  return buf;
}

/// An 8-frame RIB in d, frames 1..8.
fs::path eightFrames(const fs::path& d) {
  std::ofstream f(d / "seq.rib");
  for (int i = 1; i <= 8; ++i) f << frameRib(i);
  return d / "seq.rib";
}

int run(const std::string& args, const fs::path& cwd, const char* env = "") {
  const std::string cmd = std::string("cd '") + cwd.string() + "' && " + env + " " + SPANGLE_BINARY + " " + args +
                          " >/dev/null 2>&1";
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

std::vector<std::string> exrs(const fs::path& d) {
  std::vector<std::string> v;
  for (auto& e : fs::directory_iterator(d))
    if (e.path().extension() == ".exr") v.push_back(e.path().filename().string());
  std::sort(v.begin(), v.end());
  return v;
}

std::vector<float> pixels(const fs::path& p) {
  OIIO::ImageBuf b(p.string());
  std::vector<float> px(size_t(b.spec().width) * size_t(b.spec().height) * size_t(b.spec().nchannels));
  b.get_pixels(b.roi(), OIIO::TypeDesc::FLOAT, px.data());
  return px;
}

}  // namespace

TEST(Frames, SelectionsParseAndTheirErrorsSayWhy) {
  EXPECT_EQ(parseFrameList("1-5"), (std::vector<int>{1, 2, 3, 4, 5}));
  EXPECT_EQ(parseFrameList("1-240x100"), (std::vector<int>{1, 101, 201}));
  EXPECT_EQ(parseFrameList("9,1,5,5"), (std::vector<int>{1, 5, 9}));
  EXPECT_EQ(parseFrameList("1-3,7,10-20x5"), (std::vector<int>{1, 2, 3, 7, 10, 15, 20}));
  EXPECT_EQ(parseFrameList("-2-1"), (std::vector<int>{-2, -1, 0, 1}));
  for (const char* bad : {"", "a", "1-", "5-1", "1-5x0", "1,,2", "1-5x", "1.5", "3-4-5"})
    EXPECT_THROW(parseFrameList(bad), SceneError) << bad;
  try {
    parseFrameList("1-3,x");
  } catch (const SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("\"x\""), std::string::npos) << e.what();
  }
  EXPECT_EQ(selectFrames({1, 2, 3, 4}, {2, 4}), (std::vector<int>{2, 4}));
  EXPECT_THROW(selectFrames({1, 2, 3}, {3, 4}), SceneError);
  // Shares of an array: round robin, together every frame once.
  const std::vector<int> f = parseFrameList("1-8");
  std::vector<int> all;
  for (int t = 0; t < 3; ++t)
    for (int x : chunkOf(f, t, 3)) all.push_back(x);
  std::sort(all.begin(), all.end());
  EXPECT_EQ(all, f);
  EXPECT_EQ(chunkOf(f, 1, 4), (std::vector<int>{2, 6}));
}

TEST(Sequences, FramesSkipExistingAndNames) {
  const fs::path d = freshDir("spangle_seq");
  const fs::path rib = eightFrames(d);
  ASSERT_EQ(run("render seq.rib -q", d), 0);
  EXPECT_EQ(exrs(d).size(), 8u);
  for (auto& e : exrs(d)) fs::remove(d / e);
  ASSERT_EQ(run("render seq.rib -q --frames 2-4", d), 0);
  EXPECT_EQ(exrs(d), (std::vector<std::string>{"frame.0002.exr", "frame.0003.exr", "frame.0004.exr"}));
  // A second run with --skip-existing rewrites none of them.
  const auto t0 = fs::last_write_time(d / "frame.0003.exr");
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ASSERT_EQ(run("render seq.rib -q --frames 1-8 --skip-existing", d), 0);
  EXPECT_EQ(fs::last_write_time(d / "frame.0003.exr"), t0);
  EXPECT_EQ(exrs(d).size(), 8u);
  // The stats say what the sequence did.
  ASSERT_EQ(run("render seq.rib -q --frames 1-8x2 --skip-existing --stats s.json", d), 0);
  {
    std::ifstream in(d / "s.json");
    const nlohmann::json j = nlohmann::json::parse(in);
    EXPECT_EQ(j["sequence"]["selected"], nlohmann::json({1, 3, 5, 7}));
    EXPECT_EQ(j["sequence"]["skipped"], nlohmann::json({1, 3, 5, 7}));
    EXPECT_EQ(j["sequence"]["rendered"], nlohmann::json::array());
  }
  // A truncated image is not complete: it is rendered again.
  const auto whole = fs::file_size(d / "frame.0005.exr");
  fs::resize_file(d / "frame.0005.exr", whole * 3 / 4);
  ASSERT_EQ(run("render seq.rib -q --skip-existing", d), 0);
  EXPECT_EQ(fs::file_size(d / "frame.0005.exr"), whole);
  // A file of that name that is not an image is not replaced (exit 2,
  // nothing written), unless the user allows it.
  { std::ofstream(d / "frame.0005.exr", std::ios::trunc) << "my notes"; }
  EXPECT_EQ(run("render seq.rib -q --skip-existing", d), 2);
  EXPECT_EQ(fs::file_size(d / "frame.0005.exr"), 8u);
  ASSERT_EQ(run("render seq.rib -q --skip-existing --overwrite-any", d), 0);
  EXPECT_EQ(fs::file_size(d / "frame.0005.exr"), whole);
  // -o with printf-style numbering; a frame the file does not have and a
  // malformed list are errors before anything is written.
  ASSERT_EQ(run("render seq.rib -q --frames 7 -o out.%03d.exr", d), 0);
  EXPECT_TRUE(fs::exists(d / "out.007.exr"));
  EXPECT_EQ(run("render seq.rib -q --frames 9-10", d), 2);
  EXPECT_EQ(run("render seq.rib -q --frames 1-x", d), 2);
  EXPECT_FALSE(fs::exists(d / "frame.0009.exr"));
}

TEST(Sequences, PerFrameScenesSharesAndSlurmArrays) {
  const fs::path d = freshDir("spangle_seq_files");
  for (int i = 1; i <= 8; ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "shot.%04d.rib", i);
    std::ofstream(d / name) << frameRib(i, "one.%04d.exr");
  }
  ASSERT_EQ(run("render shot.####.rib -q --frames 1-8", d), 0);
  EXPECT_EQ(exrs(d).size(), 8u);
  EXPECT_EQ(run("render shot.%04d.rib -q", d), 2);  // a pattern needs --frames
  // Split across array tasks, the same frames, pixel for pixel.
  const fs::path split = freshDir("spangle_seq_split");
  for (int i = 1; i <= 8; ++i) fs::copy_file(d / fs::path(fs::path("shot.000" + std::to_string(i) + ".rib")), split / ("shot.000" + std::to_string(i) + ".rib"));
  ASSERT_EQ(run("render shot.%04d.rib -q --frames 1-8 --chunk 1/3", split), 0);
  ASSERT_EQ(run("render shot.%04d.rib -q --frames 1-8", split,
                "SLURM_ARRAY_TASK_ID=11 SLURM_ARRAY_TASK_MIN=10 SLURM_ARRAY_TASK_COUNT=3"),
            0);
  ASSERT_EQ(run("render shot.%04d.rib -q --frames 1-8 --chunk 3/3", split), 0);
  ASSERT_EQ(exrs(split), exrs(d));
  for (auto& e : exrs(d)) EXPECT_EQ(pixels(d / e), pixels(split / e)) << e;
}

TEST(Sequences, KeepGoingRendersTheRestAndSaysWhichFailed) {
  const fs::path d = freshDir("spangle_seq_fail");
  {
    std::ofstream f(d / "seq.rib");
    for (int i = 1; i <= 3; ++i) {
      std::string r = frameRib(i);
      // Frame 2 needs a texture that is not there: a render failure.
      if (i == 2) r.replace(r.find("Surface \"constant\""), 18, "Surface \"paintedplastic\" \"texturename\" \"none.tx\"");
      f << r;
    }
  }
  EXPECT_EQ(run("render seq.rib -q", d), 1);
  EXPECT_EQ(exrs(d), (std::vector<std::string>{"frame.0001.exr"}));  // stops at the first failure
  EXPECT_EQ(run("render seq.rib -q --keep-going", d), 1);
  EXPECT_EQ(exrs(d), (std::vector<std::string>{"frame.0001.exr", "frame.0003.exr"}));
}

TEST(Sequences, AnInterruptStopsSoonAndLeavesOnlyCompleteFiles) {
  const fs::path d = freshDir("spangle_seq_int");
  {
    std::ofstream f(d / "slow.rib");
    for (int i = 1; i <= 4; ++i)
      f << "FrameBegin " << i << "\nDisplay \"slow.####.exr\" \"openexr\" \"rgba\"\nFormat 1280 960 1\n"
        << "PixelSamples 6 6\nShadingRate 0.25\nProjection \"perspective\" \"fov\" [40]\nTranslate 0 0 5\nWorldBegin\n"
        << "Surface \"plastic\"\nSphere 1.5 -1.5 1.5 360\nWorldEnd\nFrameEnd\n";
  }
  const pid_t pid = fork();
  if (pid == 0) {
    if (chdir(d.c_str()) != 0) _exit(126);
    int null = open("/dev/null", O_WRONLY);
    dup2(null, 1), dup2(null, 2);
    execl(SPANGLE_BINARY, SPANGLE_BINARY, "render", "slow.rib", "--threads", "2", (char*)nullptr);
    _exit(127);
  }
  // Mid-way through the first frames.
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  const auto t0 = std::chrono::steady_clock::now();
  kill(pid, SIGINT);
  int status = 0;
  waitpid(pid, &status, 0);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("stopped %.2f s after SIGINT\n", took);
  EXPECT_LT(took, 30.0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 130);
  // Whatever is there is a complete image; no temporary is left.
  for (auto& e : fs::directory_iterator(d)) {
    const std::string n = e.path().filename().string();
    if (n == "slow.rib") continue;
    EXPECT_EQ(e.path().extension(), ".exr") << n;
    EXPECT_EQ(n[0] == '.', false) << n;
    EXPECT_NO_THROW(pixels(e.path())) << n;
  }
}
