// Randomly corrupted input never crashes or hangs the renderer. RIB files:
// each is either rendered or rejected with a located SceneError. A thousand run
// in-process (parse, build and render; resolution capped at 48x32 to keep
// the suite fast: the parser and builder see the corrupted input as it is),
// and a few dozen through the real binary with a time limit.

#include "cli_util.h"
#include "shading/plugin_index.h"
#include "test_util.h"

#include <gtest/gtest.h>

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>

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

/// Renders a frame at 48x32 at most (the parser and builder saw the input
/// as it is); its pixels must be finite.
void renderSmall(Scene& s, Diagnostics& diag) {
  s.options.xres = std::min(s.options.xres, 48);
  s.options.yres = std::min(s.options.yres, 32);
  RenderSettings rs;
  rs.threads = 2;
  FrameResult r = renderFrame(s, rs, diag);
  for (float v : r.image.rgba) ASSERT_TRUE(std::isfinite(v));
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
      renderSmall(s, diag);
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

// Every other kind of input a scene brings (issue 19): gzip-compressed RIB,
// archives (read at once and delayed), textures, shadow maps, plugin files,
// a RunProgram's output and the command line, each corrupted: rendered, or
// refused with a reason (a located SceneError, or a RenderError for a file
// that cannot be read), never a crash or a hang.

namespace {

namespace fs = std::filesystem;

/// Any byte changed, spans cut or repeated, the file cut short.
std::string corruptBytes(const std::string& src, std::mt19937& rng) {
  std::string s = src;
  const int edits = 1 + int(rng() % 6);
  for (int e = 0; e < edits && !s.empty(); ++e) {
    const size_t at = rng() % s.size();
    switch (rng() % 5) {
      case 0: s[at] = char(rng() % 256); break;
      case 1: s[at] = char(s[at] ^ (1 << (rng() % 8))); break;
      case 2: s.erase(at, 1 + rng() % 64); break;
      case 3: s.insert(at, s.substr(rng() % s.size(), 1 + rng() % 64)); break;
      default: s.resize(at); break;
    }
  }
  return s;
}

void writeFile(const fs::path& p, const std::string& bytes) { std::ofstream(p, std::ios::binary) << bytes; }

/// Parses and renders `path` in-process (48x32 at most): true if it rendered
/// with finite pixels; false if it was refused for a reason.
bool renderFileOrRefuse(const fs::path& path) {
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  bool rendered = false;
  RiBuilder ri(diag, PluginRegistry::standard(), [&](Scene& s) {
    renderSmall(s, diag);
    rendered = true;
  });
  try {
    RibParser(ri).parseFile(path.string());
  } catch (const SceneError& e) {
    EXPECT_FALSE(e.loc().file.empty()) << e.what();
    return false;
  } catch (const RenderError&) {
    return false;
  }
  return rendered;
}

}  // namespace

TEST(Fuzz, CorruptedGzipAndArchivesNeverCrash) {
  const fs::path dir = fs::path(::testing::TempDir()) / "spangle_fuzz_inputs";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string base = baseScene();
  writeFile(dir / "scene.rib", base);
  ASSERT_EQ(std::system(("gzip -c '" + (dir / "scene.rib").string() + "' > '" + (dir / "scene.rib.gz").string() + "'")
                            .c_str()),
            0);
  const std::string gz = slurp(dir / "scene.rib.gz");
  std::mt19937 rng(19);
  int rendered = 0, refused = 0;
  for (int n = 0; n < 60; ++n) {
    writeFile(dir / "bad.rib.gz", corruptBytes(gz, rng));
    (renderFileOrRefuse(dir / "bad.rib.gz") ? rendered : refused)++;
  }
  // Archives: the scene's world in an archive read at once, and one read
  // when a bucket needs it; the archive corrupted.
  const size_t wb = base.find("WorldBegin"), we = base.find("WorldEnd");
  ASSERT_NE(wb, std::string::npos);
  const std::string world = base.substr(wb + 10, we - wb - 10);
  writeFile(dir / "now.rib", base.substr(0, wb + 10) + "\nReadArchive \"arch.rib\"\nWorldEnd\n");
  writeFile(dir / "later.rib", base.substr(0, wb + 10) +
                                   "\nProcedural \"DelayedReadArchive\" [\"arch.rib\"] [-1e3 1e3 -1e3 1e3 -1e3 1e3]\n"
                                   "WorldEnd\n");
  for (int n = 0; n < 120; ++n) {
    writeFile(dir / "arch.rib", n % 3 == 0 ? corruptBytes(world, rng) : corrupt(world, rng));
    (renderFileOrRefuse(dir / (n % 2 ? "now.rib" : "later.rib")) ? rendered : refused)++;
  }
  std::printf("fuzz (gzip, archives): %d rendered, %d refused\n", rendered, refused);
  EXPECT_GT(rendered, 10);
  EXPECT_GT(refused, 10);
}

TEST(Fuzz, CorruptedTexturesAndShadowMapsNeverCrash) {
  const fs::path dir = fs::path(::testing::TempDir()) / "spangle_fuzz_tex";
  fs::remove_all(dir);
  fs::create_directories(dir);
  // A small checker as PNG and as a tiled EXR, and a shadow map made by a
  // depth pass.
  OIIO::ImageBuf buf(OIIO::ImageSpec(32, 32, 3, OIIO::TypeDesc::UINT8));
  const float on[3] = {1, 1, 1}, off[3] = {0, 0, 0};
  OIIO::ImageBufAlgo::checker(buf, 4, 4, 1, on, off);
  ASSERT_TRUE(buf.write((dir / "t.png").string()));
  OIIO::ImageSpec tiled(32, 32, 3, OIIO::TypeDesc::HALF);
  tiled.tile_width = tiled.tile_height = 16;
  OIIO::ImageBuf half(tiled);
  OIIO::ImageBufAlgo::checker(half, 4, 4, 1, on, off);
  ASSERT_TRUE(half.write((dir / "t.exr").string()));
  const std::string pass = "Display \"m.z\" \"zfile\" \"z\"\nFormat 32 32 1\nProjection \"orthographic\"\n"
                           "ScreenWindow -2 2 -2 2\nTranslate 0 0 5\nWorldBegin\nSphere 1 -1 1 360\nWorldEnd\n";
  writeFile(dir / "pass.rib", pass);
  ASSERT_EQ(test::runSpangle("render pass.rib", dir.string()).code, 0);
  const std::string png = slurp(dir / "t.png"), exr = slurp(dir / "t.exr"), map = slurp(dir / "m.z");
  const std::string cache = "SPANGLE_TEXTURE_CACHE='" + (dir / "cache").string() + "'";
  std::mt19937 rng(20);
  int rendered = 0, refused = 0;
  for (int n = 0; n < 36; ++n) {
    const int kind = n % 3;
    const char* name = kind == 0 ? "bad.png" : kind == 1 ? "bad.exr" : "bad.shad";
    writeFile(dir / name, corruptBytes(kind == 0 ? png : kind == 1 ? exr : map, rng));
    const std::string world =
        kind == 2 ? "LightSource \"shadowspot\" 1 \"from\" [0 0 0] \"to\" [0 0 1] \"shadowname\" \"bad.shad\"\n"
                    "Surface \"matte\"\n"
                  : std::string("LightSource \"ambientlight\" 1\nSurface \"paintedplastic\" \"texturename\" \"") + name +
                        "\" \"Ka\" 1\n";
    writeFile(dir / "s.rib", "Format 24 24 1\nDisplay \"o.exr\" \"openexr\" \"rgba\"\nWorldBegin\n" + world +
                                 "Translate 0 0 5\nPolygon \"P\" [-2 -2 0  2 -2 0  2 2 0  -2 2 0]\nWorldEnd\n");
    // Through the program: a texture problem fails the frame (exit 1) with
    // the file named, or the frame renders.
    const test::CliRun r = test::runSpangle("render s.rib", dir.string(), 60, cache);
    EXPECT_TRUE(r.code == 0 || r.code == 1) << "exit " << r.code << ": " << r.err;
    if (r.code == 1) {
      EXPECT_NE(r.err.find(name), std::string::npos) << r.err;
    }
    (r.code == 0 ? rendered : refused)++;
  }
  std::printf("fuzz (textures, shadow maps): %d rendered, %d refused\n", rendered, refused);
  EXPECT_GT(refused, 3);
}

TEST(Fuzz, CorruptedPluginFilesAreReadWithoutRunningThem) {
  // The name index is read from a file's bytes: no corruption of a plugin
  // can make that read crash (it never loads the file).
  const std::string so = slurp(std::string(SPANGLE_TEST_PLUGINS) + "/testplugin.so");
  ASSERT_GT(so.size(), 1000u);
  const fs::path dir = fs::path(::testing::TempDir()) / "spangle_fuzz_so";
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::mt19937 rng(21);
  int indexed = 0;
  for (int n = 0; n < 400; ++n) {
    std::string bytes = so;
    // Headers and section tables are where a reader goes astray: aim there.
    for (int e = 0; e < 1 + int(rng() % 8); ++e) {
      const size_t at = (rng() % 2) ? rng() % 64 : rng() % bytes.size();
      bytes[at] = char(rng() % 256);
    }
    if (rng() % 4 == 0) bytes.resize(rng() % bytes.size());
    writeFile(dir / "p.so", bytes);
    indexed += readPluginIndex((dir / "p.so").string()).has_value();
  }
  std::printf("fuzz (plugin index): %d of 400 still had an index\n", indexed);
  // A plugin file cut short is refused by name with the reason.
  writeFile(dir / "testflat.so", so.substr(0, so.size() / 3));
  PluginRegistry reg({dir.string()});
  try {
    reg.find("testflat", PluginKind::Surface, FileLoc{"p.rib", 1, 1});
    ADD_FAILURE() << "a truncated plugin loaded";
  } catch (const SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("testflat.so"), std::string::npos) << e.what();
  }
}

TEST(Fuzz, CorruptedRunProgramOutputAndCommandLinesNeverCrash) {
  const fs::path dir = fs::path(::testing::TempDir()) / "spangle_fuzz_cli";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string base = baseScene();
  const size_t wb = base.find("WorldBegin"), we = base.find("WorldEnd");
  const std::string world = base.substr(wb + 10, we - wb - 10);
  writeFile(dir / "helper.sh", "#!/bin/sh\nread line\ncat answer.rib\nprintf '\\377'\n");
  fs::permissions(dir / "helper.sh", fs::perms::owner_all);
  writeFile(dir / "s.rib", "Format 32 24 1\n" + base.substr(0, wb + 10) + "\nProcedural \"RunProgram\" [\"" +
                               (dir / "helper.sh").string() + "\" \"\"] [-1e3 1e3 -1e3 1e3 -1e3 1e3]\nWorldEnd\n");
  std::mt19937 rng(22);
  for (int n = 0; n < 16; ++n) {
    writeFile(dir / "answer.rib", n % 2 ? corruptBytes(world, rng) : corrupt(world, rng));
    const test::CliRun r = test::runSpangle("render s.rib -o o.exr --width 32 --allow-run-program", dir.string(), 60);
    EXPECT_TRUE(r.code == 0 || r.code == 2) << "exit " << r.code << ": " << r.err;
  }
  // Command lines: the render options with values of every kind.
  static const char* opts[] = {"--threads", "--width", "--pixel-samples", "--shading-rate", "--filter", "--crop",
                               "--frames", "--chunk", "--seed", "--gridsize", "--bucket-size", "--hider",
                               "--max-memory-mb", "--max-texture-mb", "--max-procedural-depth", "-o", "--preview"};
  static const char* vals[] = {"0", "-1", "1", "3", "1e9", "nan", "inf", "abc", "\"\"", "1/2", "2-1x0", "box:1",
                               "0.5 0.5 0 1", "9999999999999", "o.png", "/dev/full", "x.exr", "--", "-q", "1,,2"};
  writeFile(dir / "t.rib", "Format 32 24 1\n" + base);
  for (int n = 0; n < 40; ++n) {
    std::string args = "render t.rib -q";
    for (int k = 0; k < 1 + int(rng() % 3); ++k)
      args += std::string(" ") + opts[rng() % std::size(opts)] + " " + vals[rng() % std::size(vals)];
    const test::CliRun r = test::runSpangle(args, dir.string(), 60);
    EXPECT_TRUE(r.code == 0 || r.code == 1 || r.code == 2) << "exit " << r.code << " for: " << args << "\n" << r.err;
  }
}
