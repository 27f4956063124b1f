// Hostile input (issue 19): what a probe of truncated, corrupted, hostile
// and enormous input found, each case run through the program as a user
// (or an attacker's scene) would. No code loaded from what a scene names,
// no crash, no hang, no silent loss, bounded memory.

#include "cli_util.h"
#include "test_util.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <string>

using namespace spangle;
using namespace spangle::test;
namespace fs = std::filesystem;

namespace {

const std::string kPlugins = SPANGLE_TEST_PLUGINS;

std::string frame(const std::string& options, const std::string& world) {
  return "Format 16 16 1\nPixelSamples 1 1\n" + options + "\nWorldBegin\n" + world + "\nWorldEnd\n";
}

}  // namespace

// A scene's shader or driver name is a name: one that is a path (absolute,
// or walking out with ..) was joined onto the plugin directory and loaded,
// running the library's constructor.
TEST(Hostile, AShaderOrDriverNamedByPathIsRefusedAndNeverLoaded) {
  TempDir d;
  fs::create_directories(d.path / "lib");
  fs::copy_file(kPlugins + "/evil.so", d.path / "lib/evil.so");
  const std::string abs = (d.path / "lib/evil").string();
  const std::string marker = d / "marker";
  const std::string env = "SPANGLE_TEST_MARKER='" + marker + "'";
  const std::string rel = "../../../../../../../../.." + abs;
  struct Case {
    std::string options, world;
  };
  const std::vector<Case> cases = {
      {"", "Surface \"" + abs + "\"\nSphere 1 -1 1 360"},
      {"", "Surface \"" + rel + "\"\nSphere 1 -1 1 360"},
      {"", "LightSource \"" + abs + "\" 1\nSphere 1 -1 1 360"},
      {"", "Displacement \"" + abs + "\"\nSphere 1 -1 1 360"},
      {"", "Atmosphere \"" + abs + "\"\nSphere 1 -1 1 360"},
      {"Imager \"" + abs + "\"", "Sphere 1 -1 1 360"},
      {"Display \"out.exr\" \"" + abs + "\" \"rgba\"", "Sphere 1 -1 1 360"},
      {"Display \"out.exr\" \"" + rel + "\" \"rgba\"", "Sphere 1 -1 1 360"},
  };
  for (const Case& c : cases) {
    d.write("s.rib", frame("Translate 0 0 5\n" + c.options, c.world));
    for (const std::string& flags : {std::string(""), std::string("--allow-scene-plugin-paths"),
                                     std::string("--missing-shaders warn")}) {
      const CliRun r = runSpangle("render s.rib " + flags + " --plugin-path '" + (d / "lib") + "'", d.str(),
                                  60, env);
      EXPECT_EQ(r.code, 2) << c.options << c.world << "\n" << r.err;
      EXPECT_NE(r.err.find("s.rib:"), std::string::npos) << r.err;
      EXPECT_NE(r.err.find("is not a name"), std::string::npos) << r.err;
      EXPECT_FALSE(fs::exists(marker)) << "loaded by: " << c.options << c.world << " " << flags;
    }
    runSpangle("info s.rib --plugin-path '" + (d / "lib") + "'", d.str(), 60, env);
    EXPECT_FALSE(fs::exists(marker)) << "spangle info loaded " << c.world;
  }
}

// Looking up a name that no plugin has opened every other library on the
// path (running their constructors); now only files whose name index lists
// it are loaded.
TEST(Hostile, LookingUpAMissingNameLoadsNoOtherLibrary) {
  TempDir d;
  const std::string marker = d / "marker";
  const std::string env = "SPANGLE_TEST_MARKER='" + marker + "'";
  d.write("s.rib", frame("Translate 0 0 5", "Surface \"nosuchshader\"\nSphere 1 -1 1 360"));
  const CliRun r = runSpangle("render s.rib -o o.exr --plugin-path '" + kPlugins + "'", d.str(), 60, env);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("nosuchshader"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("name index"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(marker)) << "a missing name loaded evil.so";
  // A shader held by a plugin of another name is still found, by its index
  // (testplugin.so holds testwave, a displacement), and nothing else runs.
  d.write("s.rib", frame("Translate 0 0 5", "Displacement \"testwave\"\nSphere 1 -1 1 360"));
  const CliRun ok = runSpangle("render s.rib -o o.exr --plugin-path '" + kPlugins + "'", d.str(), 60, env);
  EXPECT_EQ(ok.code, 0) << ok.err;
  EXPECT_FALSE(fs::exists(marker)) << "finding testwave loaded evil.so";
}

namespace {
/// An 8-bit grey PNG of `w` x `h` (value 128/255: linear 0.2158 through the
/// sRGB decode colour lookups apply).
void writeGreyPng(const std::string& path, int w, int h) {
  OIIO::ImageBuf buf(OIIO::ImageSpec(w, h, 3, OIIO::TypeDesc::UINT8));
  const float grey[3] = {128 / 255.f, 128 / 255.f, 128 / 255.f};
  OIIO::ImageBufAlgo::fill(buf, grey);
  ASSERT_TRUE(buf.write(path));
}

std::string texturedPlane(const std::string& tex) {
  return frame("PixelFilter \"box\" 1 1\nDisplay \"o.exr\" \"openexr\" \"rgba\"",
               "LightSource \"ambientlight\" 1\nSurface \"paintedplastic\" \"texturename\" \"" + tex +
                   "\" \"Ka\" 1 \"Kd\" 0 \"Ks\" 0\nTranslate 0 0 5\nPolygon \"P\" [-9 -9 0  9 -9 0  9 9 0  -9 9 0]");
}

float centreRed(const std::string& exr) {
  auto in = OIIO::ImageInput::open(exr);
  if (!in) return -1;
  std::vector<float> px(size_t(in->spec().width) * size_t(in->spec().height) * size_t(in->spec().nchannels));
  in->read_image(0, 0, 0, in->spec().nchannels, OIIO::TypeDesc::FLOAT, px.data());
  return px[(size_t(8) * size_t(in->spec().width) + 8) * size_t(in->spec().nchannels)];
}

std::vector<fs::path> filesIn(const fs::path& dir) {
  std::vector<fs::path> out;
  std::error_code ec;
  for (auto& e : fs::directory_iterator(dir, ec))
    if (e.is_regular_file() && e.path().filename().string()[0] != '.') out.push_back(e.path());
  return out;
}
}  // namespace

// A cache entry is trusted only when this user made it, nobody else can
// change it, and it is whole: a full disk once left a 0-byte file under the
// entry's name, used (black) ever after.
TEST(Hostile, ATextureCacheEntryIsCheckedBeforeUse) {
  TempDir d;
  writeGreyPng(d / "grey.png", 8, 8);
  d.write("s.rib", texturedPlane("grey.png"));
  const fs::path cache = d.path / "cache";
  const std::string env = "SPANGLE_TEXTURE_CACHE='" + cache.string() + "'";
  CliRun r = runSpangle("render s.rib", d.str(), 60, env);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NEAR(centreRed(d / "o.exr"), 0.2158f, 0.002f);
  EXPECT_EQ(fs::status(cache).permissions() & (fs::perms::group_write | fs::perms::others_write), fs::perms::none);
  auto entries = filesIn(cache);
  ASSERT_EQ(entries.size(), 1u);
  // Cut to nothing (what the full disk left): not used, made again.
  fs::resize_file(entries[0], 0);
  fs::remove(d / "o.exr");
  r = runSpangle("render s.rib", d.str(), 60, env);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("not used"), std::string::npos) << r.err;
  EXPECT_NEAR(centreRed(d / "o.exr"), 0.2158f, 0.002f);
  EXPECT_GT(fs::file_size(entries[0]), 0u);
  // Cut in the middle of its tiles: the same.
  fs::resize_file(entries[0], fs::file_size(entries[0]) * 2 / 3);
  r = runSpangle("render s.rib", d.str(), 60, env);
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("not used"), std::string::npos) << r.err;
  EXPECT_NEAR(centreRed(d / "o.exr"), 0.2158f, 0.002f);
  // An entry others may write to is not trusted either.
  fs::permissions(entries[0], fs::perms::others_write, fs::perm_options::add);
  r = runSpangle("render s.rib", d.str(), 60, env);
  EXPECT_NE(r.err.find("writable by others"), std::string::npos) << r.err;
  // Nor a cache directory others may write to: it is not used at all.
  fs::permissions(cache, fs::perms::others_write, fs::perm_options::add);
  r = runSpangle("render s.rib", d.str(), 60, env);
  EXPECT_NE(r.err.find("the texture cache is not used"), std::string::npos) << r.err;
}

// A 74-byte PNG that declares 100000 x 100000 pixels aborted inside
// OpenImageIO's texture system: a texture read whole is bounded.
TEST(Hostile, ATextureDeclaringHugeDimensionsIsRefusedWithTheReason) {
  TempDir d;
  // An 8-bit greyscale PNG header claiming 100000 x 100000, one tiny IDAT
  // and IEND (CRCs right, the pixel data far too short).
  auto crc = [](const std::string& s) {
    uint32_t c = 0xffffffffu;
    for (unsigned char b : s) {
      c ^= b;
      for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xedb88320u & (0u - (c & 1u)));
    }
    return c ^ 0xffffffffu;
  };
  auto be32 = [](uint32_t v) {
    return std::string{char(v >> 24), char(v >> 16), char(v >> 8), char(v)};
  };
  auto chunk = [&](const std::string& type, const std::string& data) {
    return be32(uint32_t(data.size())) + type + data + be32(crc(type + data));
  };
  const std::string ihdr = be32(100000) + be32(100000) + std::string{8, 0, 0, 0, 0};
  const std::string idat = std::string("\x78\x9c\x63\x00\x00\x00\x01\x00\x01", 9);
  const std::string png = std::string("\x89PNG\r\n\x1a\n", 8) + chunk("IHDR", ihdr) + chunk("IDAT", idat) +
                          chunk("IEND", "");
  d.write("huge.png", png);
  d.write("s.rib", texturedPlane("huge.png"));
  const std::string env = "SPANGLE_TEXTURE_CACHE='" + (d / "cache") + "'";
  CliRun r = runSpangle("render s.rib", d.str(), 120, env);
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("huge.png"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("100000x100000"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--max-texture-mb"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("not found"), std::string::npos) << r.err;  // it is there: it cannot be read
  r = runSpangle("render s.rib --missing-textures warn", d.str(), 120, env);
  EXPECT_EQ(r.code, 0) << r.err;
}

// 10^5 nested SolidBegin blocks crashed the CSG resolve (a recursion per
// level): the nesting is bounded, and the error located.
TEST(Hostile, DeeplyNestedSolidsAreALocatedError) {
  TempDir d;
  std::string world;
  for (int i = 0; i < 200000; ++i) world += "SolidBegin \"union\"\n";
  world += "SolidBegin \"primitive\"\nSphere 1 -1 1 360\nSolidEnd\n";
  for (int i = 0; i < 200000; ++i) world += "SolidEnd\n";
  d.write("s.rib", frame("Translate 0 0 5", world));
  const CliRun r = runSpangle("render s.rib -o o.exr", d.str(), 60);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("s.rib:"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("nested deeper than"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(d / "o.exr"));
}

// A RunProgram helper that exits without reading its input killed spangle
// by SIGPIPE (exit 141, no message).
TEST(Hostile, ARunProgramHelperThatDoesNotReadIsAnErrorNotASignal) {
  TempDir d;
  d.write("helper.sh", "#!/bin/sh\nexec 0<&-\nsleep 0.3\nexit 3\n");
  fs::permissions(d.path / "helper.sh", fs::perms::owner_all);
  // Its "data" is longer than a pipe holds, so the write meets the closed
  // end whatever the timing.
  d.write("s.rib", frame("Translate 0 0 5", "Procedural \"RunProgram\" [\"" + (d / "helper.sh") + "\" \"" +
                                                std::string(300000, 'x') + "\"] [-1 1 -1 1 -1 1]"));
  const CliRun r = runSpangle("render s.rib -o o.exr --allow-run-program", d.str(), 60);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("s.rib:"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("did not read its input"), std::string::npos) << r.err;
  // One that writes for ever without ending its answer, or never answers,
  // is stopped by an interrupt (below) or the output bound; one that
  // answers and lingers is stopped.
  d.write("linger.sh", "#!/bin/sh\nread line\nprintf 'Sphere 1 -1 1 360\\377'\nexec 0<&-\nsleep 30\n");
  fs::permissions(d.path / "linger.sh", fs::perms::owner_all);
  d.write("s.rib", frame("Translate 0 0 5",
                         "Procedural \"RunProgram\" [\"" + (d / "linger.sh") + "\" \"\"] [-1 1 -1 1 -1 1]"));
  const CliRun l = runSpangle("render s.rib -o o.exr --allow-run-program", d.str(), 20);
  EXPECT_EQ(l.code, 0) << l.err;
}

// A DelayedReadArchive that names itself expanded for ever (5.5 GB after 7
// minutes): procedurals are bounded by depth, and by the memory they take.
TEST(Hostile, AnArchiveThatReadsItselfEnds) {
  TempDir d;
  d.write("self.rib", "Sphere 0.1 -0.1 0.1 360\nProcedural \"DelayedReadArchive\" [\"self.rib\"] [-1 1 -1 1 -1 1]\n");
  d.write("s.rib", frame("Translate 0 0 5", "Procedural \"DelayedReadArchive\" [\"self.rib\"] [-1 1 -1 1 -1 1]"));
  CliRun r = runSpangle("render s.rib -o o.exr", d.str(), 60);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("self.rib:2:1"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--max-procedural-depth"), std::string::npos) << r.err;
  // A fractal is legitimate: ten levels of it render.
  r = runSpangle("render s.rib -o o.exr --max-procedural-depth 10", d.str(), 60);
  EXPECT_EQ(r.code, 2) << r.err;  // still more than ten
  // Doubling at every level: stopped by the memory it takes.
  d.write("twice.rib", "Procedural \"DelayedReadArchive\" [\"twice.rib\"] [-1 1 -1 1 -1 1]\n"
                       "Procedural \"DelayedReadArchive\" [\"twice.rib\"] [-1 1 -1 1 -1 1]\n");
  d.write("s.rib", frame("Translate 0 0 5", "Procedural \"DelayedReadArchive\" [\"twice.rib\"] [-1 1 -1 1 -1 1]"));
  r = runSpangle("render s.rib -o o.exr --max-procedural-depth 100000 --max-memory-mb 400", d.str(), 120);
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("memory limit of 400 MB"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(d / "o.exr"));
}

// A torus with phimin and phimax near 10^9 degrees looped in its bound
// before the first bucket (and at 10^20 for ever).
TEST(Hostile, ATorusWithHugeAnglesRendersAtOnce) {
  TempDir d;
  for (const char* t : {"Torus 1 0.3 1e9 1.0000001e9 360", "Torus 1 0.3 -1e20 1e20 1e30",
                        "Torus 1 0.3 0 360 -1e300", "Sphere 1 -1 1 1e300"}) {
    d.write("s.rib", frame("Translate 0 0 5", t));
    const CliRun r = runSpangle("render s.rib -o o.exr", d.str(), 30);
    EXPECT_EQ(r.code, 0) << t << "\n" << r.err;
  }
}

// A hang that ignored SIGINT: the interrupt reaches every loop over the
// input (here a RunProgram that never answers, and an archive that reads
// itself with no limit), and the exit says so.
TEST(Hostile, AnInterruptStopsWhatWouldRunForEver) {
  TempDir d;
  d.write("mute.sh", "#!/bin/sh\nsleep 60\n");
  fs::permissions(d.path / "mute.sh", fs::perms::owner_all);
  d.write("mute.rib", frame("Translate 0 0 5",
                            "Procedural \"RunProgram\" [\"" + (d / "mute.sh") + "\" \"\"] [-1 1 -1 1 -1 1]"));
  d.write("twice.rib", "Procedural \"DelayedReadArchive\" [\"twice.rib\"] [-1 1 -1 1 -1 1]\n"
                       "Procedural \"DelayedReadArchive\" [\"twice.rib\"] [-1 1 -1 1 -1 1]\n");
  d.write("grow.rib", frame("Translate 0 0 5", "Procedural \"DelayedReadArchive\" [\"twice.rib\"] [-1 1 -1 1 -1 1]"));
  for (const std::string& scene : {std::string("mute.rib"), std::string("grow.rib")}) {
    for (const char* sig : {"INT", "TERM"}) {
      d.write("run.sh", "cd '" + d.str() + "'\n" + spangleBinary() + " render " + scene +
                            " -o o.exr --allow-run-program --max-procedural-depth 100000 2>err.txt &\n"
                            "p=$!\nsleep 1.5\nkill -" + sig + " $p\ns=0\nwait $p || s=$?\necho $s > code.txt\n");
      const auto t0 = std::chrono::steady_clock::now();
      ASSERT_EQ(std::system(("timeout -s KILL 30 sh '" + (d / "run.sh") + "'").c_str()), 0) << scene;
      const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const int code = std::stoi(slurp(d.path / "code.txt"));
      EXPECT_EQ(code, std::string(sig) == "INT" ? 130 : 143) << scene << " " << slurp(d.path / "err.txt");
      EXPECT_LT(secs, 10.0) << scene;
      EXPECT_NE(slurp(d.path / "err.txt").find("interrupted"), std::string::npos) << slurp(d.path / "err.txt");
      EXPECT_FALSE(fs::exists(d / "o.exr"));
    }
  }
}

// Inputs that are not RIB files: /dev/zero grew without end, a directory
// was an empty archive, a UTF-8 byte-order mark was "binary RIB".
TEST(Hostile, InputsThatAreNotRibFiles) {
  TempDir d;
  d.write("s.rib", frame("Translate 0 0 5", "ReadArchive \"/dev/zero\""));
  CliRun r = runSpangle("render s.rib -o o.exr", d.str(), 30);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("/dev/zero:1:1"), std::string::npos) << r.err;
  fs::create_directories(d.path / "dir.rib");
  d.write("s.rib", frame("Translate 0 0 5", "ReadArchive \"dir.rib\""));
  r = runSpangle("render s.rib -o o.exr", d.str(), 30);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("s.rib:5:1"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("is a directory"), std::string::npos) << r.err;
  r = runSpangle("render dir.rib -o o.exr", d.str(), 30);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("is a directory"), std::string::npos) << r.err;
  d.write("bom.rib", "\xEF\xBB\xBF" + frame("Translate 0 0 5", "Sphere 1 -1 1 360"));
  r = runSpangle("render bom.rib -o o.exr", d.str(), 30);
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(fs::exists(d / "o.exr"));
}

namespace {
/// A scene whose image does not compress to nothing (a noise of spheres).
std::string busyScene(const std::string& display) {
  std::string world = "Surface \"plastic\"\n";
  for (int i = 0; i < 40; ++i)
    world += "AttributeBegin\nColor [" + std::to_string((i * 37 % 100) / 100.0) + " " +
             std::to_string((i * 61 % 100) / 100.0) + " 0.5]\nTranslate " + std::to_string((i % 8) - 3.5) + " " +
             std::to_string((i / 8) - 2.0) + " 8\nSphere 0.6 -0.6 0.6 360\nAttributeEnd\n";
  return "Format 256 256 1\nPixelSamples 2 2\nProjection \"perspective\" \"fov\" 60\n" + display +
         "\nWorldBegin\nLightSource \"distantlight\" 1\n" + world + "WorldEnd\n";
}
}  // namespace

// A full disk: a PNG without its end was reported written (exit 0), stats
// to /dev/full were an empty file and exit 0. Every write is checked and
// every image read back whole before it takes its name. (A file-size limit
// stands in for the full disk: writes past it fail as on a full disk.)
TEST(Hostile, AFullDiskIsAnErrorAndLeavesNothingBehind) {
  TempDir d;
  d.write("s.rib", busyScene("Display \"o.exr\" \"openexr\" \"rgba\""));
  for (const std::string& out : {std::string("-o o.png"), std::string("--preview p.png"), std::string("-o o.tif"),
                                 std::string("-o o.exr")}) {
    const CliRun r = runSpangle("render s.rib " + out, d.str(), 60, "prlimit --fsize=6000");
    EXPECT_EQ(r.code, 1) << out << "\n" << r.err;
    EXPECT_NE(r.err.find("cannot write"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("wrote"), std::string::npos) << r.err;
    for (const fs::path& f : filesIn(d.path)) EXPECT_EQ(f.filename(), "s.rib") << out << " left " << f;
  }
  const CliRun s = runSpangle("render s.rib --stats /dev/full", d.str(), 60);
  EXPECT_EQ(s.code, 1) << s.err;
  EXPECT_NE(s.err.find("/dev/full"), std::string::npos) << s.err;
}

// A scene's zfile, shadow or xpm display and MakeShadow's output replaced
// any file the user could write (a zfile named like a text file overwrote
// it). Images are replaced; other files only with --overwrite-any.
TEST(Hostile, OutputsDoNotReplaceFilesThatAreNotImages) {
  TempDir d;
  const std::string notes = "my notes, not an image\n";
  for (const std::string& display : {std::string("Display \"notes.txt\" \"zfile\" \"z\""),
                                     std::string("Display \"notes.txt\" \"shadow\" \"z\""),
                                     std::string("Display \"notes.txt\" \"xpm\" \"rgba\"")}) {
    d.write("notes.txt", notes);
    d.write("s.rib", frame("Translate 0 0 5\n" + display, "Sphere 1 -1 1 360"));
    CliRun r = runSpangle("render s.rib", d.str(), 60);
    EXPECT_EQ(r.code, 2) << display << "\n" << r.err;
    EXPECT_NE(r.err.find("s.rib:4:1"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("--overwrite-any"), std::string::npos) << r.err;
    EXPECT_EQ(slurp(d.path / "notes.txt"), notes) << display;
    r = runSpangle("render s.rib --overwrite-any", d.str(), 60);
    EXPECT_EQ(r.code, 0) << display << "\n" << r.err;
    EXPECT_NE(slurp(d.path / "notes.txt"), notes) << display;
    // What it wrote is an image spangle writes: replaced again freely.
    r = runSpangle("render s.rib", d.str(), 60);
    EXPECT_EQ(r.code, 0) << display << "\n" << r.err;
  }
  d.write("notes.txt", notes);
  d.write("s.rib", "FrameBegin 1\n" + frame("Translate 0 0 5\nDisplay \"m.z\" \"zfile\" \"z\"", "Sphere 1 -1 1 360") +
                       "FrameEnd\nMakeShadow \"m.z\" \"notes.txt\"\n");
  const CliRun r = runSpangle("render s.rib", d.str(), 60);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("MakeShadow"), std::string::npos) << r.err;
  EXPECT_EQ(slurp(d.path / "notes.txt"), notes);
}

// Temporaries that a kill -9 left were never cleaned: those of processes
// of this host that no longer run go when the next render writes there.
TEST(Hostile, StaleTemporariesOfDeadProcessesAreRemoved) {
  TempDir d;
  char host[256] = {0};
  gethostname(host, sizeof host - 1);
  std::string h = host;
  for (char& c : h)
    if (c == '.' || c == '/') c = '_';
  const std::string dead = ".o.spangle-tmp." + h + ".999999999.0.exr";
  const std::string alive = ".o.spangle-tmp." + h + "." + std::to_string(getpid()) + ".0.exr";
  d.write(dead, "left by a killed render");
  d.write(alive, "a render still running");
  d.write("s.rib", frame("Translate 0 0 5\nDisplay \"o.exr\" \"openexr\" \"rgba\"", "Sphere 1 -1 1 360"));
  const CliRun r = runSpangle("render s.rib", d.str(), 60);
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_FALSE(fs::exists(d / dead));
  EXPECT_TRUE(fs::exists(d / alive));
}

// Nothing to render is not a success.
TEST(Hostile, AFileWithNoFrameIsAnError) {
  TempDir d;
  for (const std::string& text : {std::string(""), std::string("# only a comment\n"),
                                  std::string("Format 16 16 1\nProjection \"perspective\"\n")}) {
    d.write("s.rib", text);
    CliRun r = runSpangle("render s.rib", d.str(), 30);
    EXPECT_EQ(r.code, 2) << r.err;
    EXPECT_NE(r.err.find("no frame to render"), std::string::npos) << r.err;
    r = runSpangle("render s.rib --list-missing", d.str(), 30);
    EXPECT_EQ(r.code, 2) << r.err;
  }
}

// Messages and options the probe found wanting.
TEST(Hostile, OptionsAndRequestsThatWereAcceptedOrMisreported) {
  TempDir d;
  d.write("s.rib", frame("Translate 0 0 5\nDisplay \"o.exr\" \"openexr\" \"rgba\"", "Sphere 1 -1 1 360"));
  // The pixel filter's width: a number in (0, 16].
  for (const char* f : {"gaussian:abc", "box:-1", "box:nan", "gaussian:1e9", "gaussian:0", "box:", "nosuch:2"}) {
    const CliRun r = runSpangle(std::string("render s.rib --filter ") + f, d.str(), 30);
    EXPECT_EQ(r.code, 2) << f << "\n" << r.err;
    EXPECT_NE(r.err.find("--filter"), std::string::npos) << f << "\n" << r.err;
    EXPECT_EQ(r.err.find("stof"), std::string::npos) << r.err;
    EXPECT_EQ(r.err.find("_M_default_append"), std::string::npos) << r.err;
  }
  // --chunk K/N exactly.
  for (const char* c : {"1/3/4", "1/", "/3", "0/3", "4/3", "1/3x"}) {
    const CliRun r = runSpangle(std::string("render s.rib --chunk ") + c, d.str(), 30);
    EXPECT_EQ(r.code, 2) << c << "\n" << r.err;
  }
  // An empty crop: a located error (exit 2), not OpenEXR's message about a
  // temporary.
  d.write("crop.rib", frame("Translate 0 0 5\nCropWindow 0.5 0.5 0 1", "Sphere 1 -1 1 360"));
  CliRun r = runSpangle("render crop.rib -o o.exr", d.str(), 30);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("crop.rib:4:1"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("tmp"), std::string::npos) << r.err;
  r = runSpangle("render s.rib --crop 0.5 0.5 0 1", d.str(), 30);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("crop window"), std::string::npos) << r.err;
  // An unclosed MotionBegin.
  d.write("m.rib", frame("", "MotionBegin [0 1]\nTranslate 0 0 5\nTranslate 0 0 6\nSphere 1 -1 1 360"));
  r = runSpangle("render m.rib -o o.exr", d.str(), 30);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("MotionBegin at m.rib:5:1"), std::string::npos) << r.err;
  // Control characters from the scene are escaped in messages.
  d.write("esc.rib", frame("Translate 0 0 5", "Surface \"\\033[2J\\033[31mred\"\nSphere 1 -1 1 360"));
  r = runSpangle("render esc.rib -o o.exr", d.str(), 30);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_EQ(r.err.find('\033'), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("\\x1b[31mred"), std::string::npos) << r.err;
  // --shading-rate has ShadingRate's floor of 1/64.
  auto micropolygons = [&](const std::string& rate) {
    const CliRun s = runSpangle("render s.rib --shading-rate " + rate + " --stats st.json", d.str(), 60);
    EXPECT_EQ(s.code, 0) << s.err;
    return nlohmann::json::parse(slurp(d.path / "st.json"))["frames"][0]["counters"]["micropolygons"].get<uint64_t>();
  };
  EXPECT_EQ(micropolygons("1e-9"), micropolygons("0.015625"));
}

// A filter too narrow for any sample (PixelFilter 1e-45, or box 0.5 with
// one sample a pixel) left pixels black or NaN: each pixel takes its
// nearest sample, so a uniform field stays uniform.
TEST(Hostile, AFilterTooNarrowForAnySampleKeepsAUniformFieldUniform) {
  for (const std::string& filter : {std::string("\"gaussian\" 1e-45 1e-45"), std::string("\"box\" 0.5 0.5"),
                                    std::string("\"triangle\" 0.1 0.1"), std::string("\"catmull-rom\" 0.2 0.2"),
                                    std::string("\"blackman-harris\" 0.3 0.3"), std::string("\"sinc\" 0.2 0.2")}) {
    for (int ps : {1, 2}) {
      const Rendered r = renderRib("Format 64 64 1\nPixelSamples " + std::to_string(ps) + " " + std::to_string(ps) +
                                   "\nPixelFilter " + filter +
                                   "\nProjection \"orthographic\"\nWorldBegin\nSurface \"constant\"\nColor [1 1 1]\n"
                                   "Translate 0 0 5\nPolygon \"P\" [-9 -9 0  9 -9 0  9 9 0  -9 9 0]\nWorldEnd\n");
      int off = 0;
      for (int y = 0; y < 64; ++y)
        for (int x = 0; x < 64; ++x)
          for (int c = 0; c < 4; ++c) off += !(std::abs(r.px(x, y)[c] - 1.f) < 1e-5f);
      EXPECT_EQ(off, 0) << filter << " PixelSamples " << ps;
    }
  }
}

// Small inputs that took unbounded memory: a gzip of spaces (3 MB reached
// 6.1 GB), and 2^30 instances from a 1 KB file. RIB is read as a stream, so
// what it does not keep costs nothing; what it keeps is bounded by the
// memory limit, which says so.
TEST(Hostile, SmallInputsThatAskForUnboundedMemory) {
  TempDir d;
  d.write("frame.rib", frame("Translate 0 0 5\nDisplay \"o.exr\" \"openexr\" \"rgba\"", "Sphere 1 -1 1 360"));
  ASSERT_EQ(std::system(("cd '" + d.str() +
                         "' && head -c 400000000 /dev/zero | tr '\\0' ' ' | gzip -1 > bomb.rib.gz && gzip -c frame.rib "
                         ">> bomb.rib.gz")
                            .c_str()),
            0);
  EXPECT_LT(fs::file_size(d.path / "bomb.rib.gz"), 2000000u);
  CliRun r = runSpangle("render bomb.rib.gz --stats st.json", d.str(), 120);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_LT(nlohmann::json::parse(slurp(d.path / "st.json"))["sequence"]["peak_rss_mb"].get<double>(), 150.0);
  // Objects instancing the one before twice, 30 deep: 2^30 spheres.
  std::string objects = "ObjectBegin 0\nSphere 0.01 -0.01 0.01 360\nObjectEnd\n";
  for (int i = 1; i <= 30; ++i)
    objects += "ObjectBegin " + std::to_string(i) + "\nObjectInstance " + std::to_string(i - 1) +
               "\nTranslate 0.001 0 0\nObjectInstance " + std::to_string(i - 1) + "\nObjectEnd\n";
  d.write("inst.rib", frame("Translate 0 0 5", objects + "ObjectInstance 30"));
  const auto t0 = std::chrono::steady_clock::now();
  r = runSpangle("render inst.rib -o o.exr --max-memory-mb 300", d.str(), 180);
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("memory limit of 300 MB"), std::string::npos) << r.err;
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 120.0);
}
