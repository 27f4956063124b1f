// Procedural "DelayedReadArchive": read only when a bucket first needs its
// bound, with the graphics state of its request; the same pixels as reading
// it at once; errors in it located in the archive.
#include "dicing/polygons.h"
#include "test_util.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

namespace fs = std::filesystem;
using namespace spangle;
using namespace spangle::test;

namespace {

fs::path tempDir(const char* name) {
  fs::path d = fs::path(::testing::TempDir()) / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

const char* kHeader =
    "Format 64 48 1\nPixelSamples 2 2\nProjection \"perspective\" \"fov\" [40]\nTranslate 0 0 4\nWorldBegin\n"
    "LightSource \"distantlight\" 1 \"from\" [1 1 -2]\nSurface \"plastic\"\n";

// Its own attribute block and a transform: the state after it must be the
// request's, inside it the request's state continued.
const char* kPart =
    "AttributeBegin\nColor [1 0 0]\nSurface \"matte\"\nSphere 0.5 -0.5 0.5 360\nAttributeEnd\n"
    "Translate 1 0 0\nSphere 0.3 -0.3 0.3 360\n";

bool samePixels(const Rendered& a, const Rendered& b) {
  return a.result.image.rgba == b.result.image.rgba && a.width() == b.width() && a.height() == b.height();
}

}  // namespace

TEST(DelayedArchive, SamePixelsAsReadingItAtOnceAtAnyThreadCount) {
  const fs::path d = tempDir("spangle_delayed_same");
  write(d / "part.rib", kPart);
  const std::string tail = "Translate -1.2 0 0\nSphere 0.3 -0.3 0.3 360\nWorldEnd\n";
  // ReadArchive is read in place: what it changes stays changed; a
  // procedural's changes end with it, so the inline read is in a block.
  const std::string inl = std::string(kHeader) + "Color [0.5 0.8 0.5]\nAttributeBegin\nReadArchive \"" +
                          (d / "part.rib").string() + "\"\nAttributeEnd\n" + tail;
  const std::string delayed = std::string(kHeader) + "Color [0.5 0.8 0.5]\nProcedural \"DelayedReadArchive\" [\"" +
                              (d / "part.rib").string() + "\"] [-0.5 1.3 -0.5 0.5 -0.5 0.5]\n" + tail;
  Rendered a = renderRib(inl, 1), b1 = renderRib(delayed, 1), b2 = renderRib(delayed, 2);
  EXPECT_TRUE(samePixels(a, b1));
  EXPECT_TRUE(samePixels(b1, b2));
  EXPECT_EQ(a.result.stats.primitives, b1.result.stats.primitives);
  // The archive's surfaces are there: red (its own Color, matte) at the
  // centre, the request's colour on the sphere it translated.
  const float* c = b1.px(32, 24);
  EXPECT_GT(c[0], 2 * c[1]);
  double sum = 0;
  for (float v : b1.result.image.rgba) sum += v;
  EXPECT_GT(sum, 0);
}

// A delayed archive is read while its frame renders: a file request in it
// cannot stand between frames, so it is warned and not carried out.
TEST(DelayedArchive, AFileRequestInItIsWarnedNotMade) {
  const fs::path d = tempDir("spangle_delayed_makeshadow");
  write(d / "part.rib", "MakeShadow \"x.z\" \"" + (d / "x.shad").string() + "\"\nSphere 0.5 -0.5 0.5 360\n");
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Error);
  int requests = 0;
  RiBuilder ri(diag, PluginRegistry::standard(), [&](Scene& s) {
    RenderSettings rs;
    rs.threads = 1;
    renderFrame(s, rs, diag);
  }, {}, [&](const FileRequest&) { ++requests; });
  RibParser(ri).parseString(std::string(kHeader) + "Procedural \"DelayedReadArchive\" [\"" + (d / "part.rib").string() +
                                "\"] [-1 1 -1 1 -1 1]\nWorldEnd\n", "test.rib");
  EXPECT_EQ(diag.count("MakeShadow in an archive"), 1);
  EXPECT_EQ(requests, 0);
  EXPECT_FALSE(fs::exists(d / "x.shad"));
}

TEST(DelayedArchive, NotReadUnlessABucketNeedsIt) {
  const fs::path d = tempDir("spangle_delayed_lazy");
  write(d / "broken.rib", "Sphere 1 -1 1 [[[\n");  // malformed: reading it fails
  // Out of view (far to the side): never read, so the frame renders.
  const std::string off = std::string(kHeader) + "Procedural \"DelayedReadArchive\" [\"" + (d / "broken.rib").string() +
                          "\"] [100 101 -1 1 -1 1]\nSphere 0.5 -0.5 0.5 360\nWorldEnd\n";
  Rendered r = renderRib(off, 2);
  EXPECT_EQ(r.result.stats.primitives, 1u);
  // Hidden behind a near opaque wall that covers the view: culled by
  // occlusion before it is read.
  const std::string hidden = std::string(kHeader) +
                             "Polygon \"P\" [-10 -10 -1  10 -10 -1  10 10 -1  -10 10 -1]\n"
                             "Procedural \"DelayedReadArchive\" [\"" + (d / "broken.rib").string() +
                             "\"] [-1 1 -1 1 1 2]\nWorldEnd\n";
  EXPECT_NO_THROW(renderRib(hidden, 1));
  // In view: read, and its error is located in the archive.
  const std::string in = std::string(kHeader) + "Procedural \"DelayedReadArchive\" [\"" + (d / "broken.rib").string() +
                         "\"] [-1 1 -1 1 -1 1]\nWorldEnd\n";
  try {
    renderRib(in, 2);
    ADD_FAILURE() << "a broken archive in view rendered";
  } catch (const SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("broken.rib:1:"), std::string::npos) << e.what();
  }
}

TEST(DelayedArchive, NestedArchivesAndTheProceduralReadArchive) {
  const fs::path d = tempDir("spangle_delayed_nested");
  write(d / "leaf.rib", "Sphere 0.4 -0.4 0.4 360\n");
  write(d / "mid.rib", "Translate 0.8 0 0\nProcedural \"DelayedReadArchive\" [\"leaf.rib\"] [-0.4 0.4 -0.4 0.4 -0.4 0.4]\n"
                       "Translate -1.6 0 0\nProcedural \"ReadArchive\" [\"leaf.rib\"] [-0.4 0.4 -0.4 0.4 -0.4 0.4]\n");
  const std::string nested = std::string(kHeader) + "Procedural \"DelayedReadArchive\" [\"" + (d / "mid.rib").string() +
                             "\"] [-1.2 1.2 -0.4 0.4 -0.4 0.4]\nWorldEnd\n";
  const std::string flat = std::string(kHeader) +
                           "TransformBegin\nTranslate 0.8 0 0\nSphere 0.4 -0.4 0.4 360\nTransformEnd\n"
                           "TransformBegin\nTranslate -0.8 0 0\nSphere 0.4 -0.4 0.4 360\nTransformEnd\nWorldEnd\n";
  Rendered a = renderRib(nested, 2), b = renderRib(flat, 2);
  EXPECT_EQ(a.result.stats.primitives, 2u);
  // Same spheres, same places: the images agree to float rounding of the
  // concatenated transforms.
  ASSERT_EQ(a.result.image.rgba.size(), b.result.image.rgba.size());
  double maxd = 0;
  for (size_t i = 0; i < a.result.image.rgba.size(); ++i)
    maxd = std::max(maxd, double(std::abs(a.result.image.rgba[i] - b.result.image.rgba[i])));
  EXPECT_LT(maxd, 1e-3);
  // A missing archive is a located error at the request, naming what was
  // searched.
  try {
    renderRib(std::string(kHeader) + "Procedural \"DelayedReadArchive\" [\"nope.rib\"] [-1 1 -1 1 -1 1]\nWorldEnd\n");
    ADD_FAILURE() << "a missing archive rendered";
  } catch (const SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("searched"), std::string::npos) << e.what();
  }
}

TEST(DelayedArchive, RunProgramRunsOnlyWhenAllowed) {
  const fs::path d = tempDir("spangle_runprogram");
  // A generator: reads "detail data" lines, answers with RIB ended by 0377.
  write(d / "gen.sh", "#!/bin/sh\nwhile read detail radius; do printf 'Sphere %s -%s %s 360\\n\\377' \"$radius\" "
                      "\"$radius\" \"$radius\"; done\n");
  fs::permissions(d / "gen.sh", fs::perms::owner_all);
  const std::string rib = std::string(kHeader) + "Procedural \"RunProgram\" [\"" + (d / "gen.sh").string() +
                          "\" \"0.8\"] [-1 1 -1 1 -1 1]\nWorldEnd\n";
  // Not allowed (the default): a warning, nothing run.
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Error);
  Rendered off = renderRib(rib, 1, &diag);
  EXPECT_EQ(diag.count("RunProgram not allowed"), 1);
  EXPECT_EQ(off.result.stats.primitives, 0u);
  // Allowed: the program's sphere, the same as writing it out.
  RiPolicy allow;
  allow.allowRunProgram = true;
  Rendered on;
  RiBuilder ri(diag, PluginRegistry::standard(), [&](Scene& s) {
    RenderSettings rs;
    rs.threads = 1;
    on.result = renderFrame(s, rs, diag);
  }, allow);
  RibParser(ri).parseString(rib, "test.rib");
  Rendered plain = renderRib(std::string(kHeader) + "Sphere 0.8 -0.8 0.8 360\nWorldEnd\n", 1);
  EXPECT_EQ(on.result.stats.primitives, 1u);
  EXPECT_EQ(on.result.image.rgba, plain.result.image.rgba);
  // A program that cannot run is a located error.
  RiBuilder bad(diag, PluginRegistry::standard(), [](Scene&) {}, allow);
  EXPECT_THROW(RibParser(bad).parseString(std::string(kHeader) + "Procedural \"RunProgram\" [\"/nonexistent/gen\" \"\"] "
                                          "[-1 1 -1 1 -1 1]\nWorldEnd\n", "test.rib"),
               SceneError);
}

TEST(ReadArchive, AnArchiveReadByEveryFrameIsLexedOnce) {
  const fs::path d = tempDir("spangle_archive_once");
  write(d / "geo.rib", "Sphere 0.8 -0.8 0.8 360\n");
  std::string rib;
  for (int f = 1; f <= 3; ++f)
    rib += "FrameBegin " + std::to_string(f) + "\n" + kHeader + "ReadArchive \"" + (d / "geo.rib").string() +
           "\"\nWorldEnd\nFrameEnd\n";
  const int before = RibParser::archivesLexed();
  Rendered r = renderRib(rib, 1);
  EXPECT_EQ(RibParser::archivesLexed() - before, 1);
  EXPECT_EQ(r.result.stats.primitives, 1u);
  // Changed on disk: read again.
  write(d / "geo.rib", "Sphere 0.5 -0.5 0.5 360\nSphere 0.2 -0.2 0.2 360\n");  // another size
  Rendered r2 = renderRib(rib, 1);
  EXPECT_EQ(RibParser::archivesLexed() - before, 2);
  EXPECT_EQ(r2.result.stats.primitives, 2u);
}

TEST(ReadArchive, GzipCompressedScenesAndArchives) {
  const fs::path d = tempDir("spangle_gzip");
  write(d / "geo.rib", "Sphere 0.8 -0.8 0.8 360\n");
  const std::string scene = std::string(kHeader) + "ReadArchive \"geo.rib.gz\"\nWorldEnd\n";
  write(d / "scene.rib", scene);
  ASSERT_EQ(std::system(("cd '" + d.string() + "' && gzip -k geo.rib && cp scene.rib plain.rib && gzip scene.rib").c_str()), 0);
  // The gzip'd main file reading a gzip'd archive renders what the plain
  // text does.
  const std::string plain = std::string(kHeader) + "ReadArchive \"" + (d / "geo.rib").string() + "\"\nWorldEnd\n";
  Rendered a = renderRib(plain, 1);
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Error);
  Rendered b;
  RiBuilder ri(diag, PluginRegistry::standard(), [&](Scene& s) {
    RenderSettings rs;
    rs.threads = 1;
    b.result = renderFrame(s, rs, diag);
  });
  RibParser(ri).parseFile((d / "scene.rib.gz").string());
  EXPECT_EQ(a.result.image.rgba, b.result.image.rgba);
  EXPECT_EQ(b.result.stats.primitives, 1u);
  // A damaged one is an error naming the file, not garbage.
  {
    std::ifstream in(d / "geo.rib.gz", std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    bytes.resize(bytes.size() / 2);
    std::ofstream(d / "cut.rib.gz", std::ios::binary) << bytes;
  }
  try {
    renderRib(std::string(kHeader) + "ReadArchive \"" + (d / "cut.rib.gz").string() + "\"\nWorldEnd\n");
    ADD_FAILURE() << "a truncated archive rendered";
  } catch (const SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("cut.rib.gz"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
  }
}

TEST(ObjectInstance, ObjectsAreDrawnWhereverTheyAreInstanced) {
  const std::string defs = "ObjectBegin 7\nAttributeBegin\nColor [1 0 0]\nSphere 0.3 -0.3 0.3 360\nAttributeEnd\n"
                           "ObjectEnd\nObjectBegin \"pair\"\nTranslate -0.5 0 0\nObjectInstance 7\nTranslate 1 0 0\n"
                           "ObjectInstance 7\nObjectEnd\n";
  // Instances at three places, one of them the nested pair: four spheres,
  // the same image as the spheres written out.
  const std::string inst = std::string(kHeader) + defs +
                           "TransformBegin\nTranslate -1 0.6 0\nObjectInstance 7\nTransformEnd\n"
                           "TransformBegin\nTranslate 0 -0.6 0\nObjectInstance \"pair\"\nTransformEnd\n"
                           "Translate 1 0.6 0\nObjectInstance 7\nWorldEnd\n";
  const std::string sphere = "AttributeBegin\nColor [1 0 0]\nSphere 0.3 -0.3 0.3 360\nAttributeEnd\n";
  const std::string flat = std::string(kHeader) + "TransformBegin\nTranslate -1 0.6 0\n" + sphere + "TransformEnd\n" +
                           "TransformBegin\nTranslate -0.5 -0.6 0\n" + sphere + "TransformEnd\n" +
                           "TransformBegin\nTranslate 0.5 -0.6 0\n" + sphere + "TransformEnd\n" +
                           "TransformBegin\nTranslate 1 0.6 0\n" + sphere + "TransformEnd\nWorldEnd\n";
  Rendered a = renderRib(inst, 2), b = renderRib(flat, 2);
  EXPECT_EQ(a.result.stats.primitives, 4u);
  EXPECT_EQ(a.result.image.rgba, b.result.image.rgba);
  // An unknown handle, a definition inside a definition and one never
  // closed are located errors.
  EXPECT_THROW(renderRib(std::string(kHeader) + "ObjectInstance 3\nWorldEnd\n"), SceneError);
  EXPECT_THROW(renderRib(std::string(kHeader) + "ObjectBegin 1\nObjectBegin 2\nObjectEnd\nObjectEnd\nWorldEnd\n"),
               SceneError);
  EXPECT_THROW(renderRib(std::string(kHeader) + "ObjectBegin 1\nSphere 1 -1 1 360\nWorldEnd\n"), SceneError);
}

TEST(ObjectInstance, TheAqsisInstancingSceneDrawsEveryInstance) {
  const std::string scene = SPANGLE_SHARED_SCENES "/rib/aqsis/objectinstance/singlepolygon.rib";
  if (!fs::exists(scene)) GTEST_SKIP() << "../shared/scenes is not beside this checkout (CI always has it)";
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  uint64_t prims = 0;
  RiBuilder ri(diag, PluginRegistry::standard(), [&](Scene& s) {
    s.options.xres /= 4, s.options.yres /= 4;
    RenderSettings rs;
    rs.threads = 2;
    prims += renderFrame(s, rs, diag).stats.primitives;
  });
  RibParser(ri).parseFile(scene);
  EXPECT_EQ(prims, 12u);  // Aqsis draws all 12; 1 before instancing
  for (auto& [key, n] : diag.counts()) EXPECT_EQ(key.rfind("unsupported", 0), std::string::npos) << key;
}

TEST(LevelOfDetail, DetailRangesChooseAndBlendTheLevels) {
  // Two levels of a sphere: red below 50 pixels of bound area, green above
  // 100, blended between. The bound's raster area is (2 k / z)^2 pixels.
  auto lod = [](double z, const char* extra = "") {
    return "Format 64 48 1\nPixelSamples 2 2\nProjection \"perspective\" \"fov\" [40]\nTranslate 0 0 " +
           std::to_string(z) + "\nWorldBegin\nSurface \"constant\"\n" + extra +
           "AttributeBegin\nDetail [-1 1 -1 1 -1 1]\n"
           "DetailRange [0 0 50 100]\nColor [1 0 0]\nSphere 1 -1 1 360\n"
           "DetailRange [50 100 1e38 1e38]\nColor [0 1 0]\nSphere 1 -1 1 360\nAttributeEnd\nWorldEnd\n";
  };
  const double k = 24 / std::tan(20 * M_PI / 180);  // pixels per unit at depth 1
  auto area = [&](double z) { return std::pow(2 * k / z, 2); };
  ASSERT_GT(area(5), 100);
  ASSERT_LT(area(20), 50);
  Rendered nearR = renderRib(lod(5), 1), farR = renderRib(lod(20), 1);
  EXPECT_EQ(nearR.result.stats.primitives, 1u);
  EXPECT_EQ(farR.result.stats.primitives, 1u);
  const float* cn = nearR.px(32, 24);
  const float* cf = farR.px(32, 24);
  EXPECT_GT(cn[1], 0.9f);  // green up close
  EXPECT_LT(cn[0], 0.1f);
  EXPECT_GT(cf[0], 0.9f);  // red far away
  EXPECT_LT(cf[1], 0.1f);
  // Half-way through the transition both are drawn, each faded.
  const double zMid = 2 * k / std::sqrt(75.0);
  Rendered mid = renderRib(lod(zMid), 1);
  EXPECT_EQ(mid.result.stats.primitives, 2u);
  const float* cm = mid.px(32, 24);
  EXPECT_GT(cm[0], 0.2f);
  EXPECT_GT(cm[1], 0.2f);
  // RelativeDetail scales the detail: 0.05 at the near distance is far.
  Rendered rel = renderRib(lod(5, "").replace(0, 0, "RelativeDetail 0.05\n"), 1);
  EXPECT_GT(rel.px(32, 24)[0], 0.9f);
}

TEST(DelayedArchive, AOneFrameFileIsParsedOnce) {
  // The program checks the whole file before rendering; a file of one
  // frame is then rendered as the check built it, not parsed again: its
  // RunProgram generator runs once (it counts its runs in a file), and the
  // parse's warnings are said once.
  const fs::path d = tempDir("spangle_parse_once");
  write(d / "gen.sh", "#!/bin/sh\necho run >> \"$(dirname \"$0\")/runs.txt\"\nwhile read detail radius; do printf "
                      "'Sphere %s -%s %s 360\\n\\377' \"$radius\" \"$radius\" \"$radius\"; done\n");
  fs::permissions(d / "gen.sh", fs::perms::owner_all);
  write(d / "one.rib", "Format 16 16 1\nWorldBegin\nTranslate 0 0 4\nNoSuchRequest 1\nProcedural \"RunProgram\" [\"" +
                           (d / "gen.sh").string() + "\" \"0.8\"] [-1 1 -1 1 -1 1]\nWorldEnd\n");
  const std::string cmd = "cd '" + d.string() + "' && " + SPANGLE_BINARY +
                          " render one.rib -o one.exr --allow-run-program --stats s.json 2> err.txt";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  std::ifstream runs(d / "runs.txt");
  int n = 0;
  for (std::string l; std::getline(runs, l);) ++n;
  EXPECT_EQ(n, 1);
  std::ifstream err(d / "err.txt");
  std::stringstream es;
  es << err.rdbuf();
  size_t said = 0;
  for (size_t at = 0; (at = es.str().find("NoSuchRequest", at)) != std::string::npos; ++at) ++said;
  EXPECT_EQ(said, 1u) << es.str();
  EXPECT_TRUE(fs::exists(d / "one.exr"));
}

TEST(ObjectInstance, ArchivesSeeTheObjectsDefinedBeforeThem) {
  // Object definitions are the scene's: an archive read later (delayed, on
  // whichever thread needs it, or at once) instances an object the main
  // file defined, and draws what instancing it in the main file draws. An
  // object the archive defines stays the archive's.
  const fs::path d = tempDir("spangle_object_archive");
  write(d / "inst.rib", "Translate 0.6 0 0\nObjectInstance \"ball\"\nObjectBegin \"own\"\nSphere 0.2 -0.2 0.2 360\n"
                        "ObjectEnd\nObjectInstance \"own\"\n");
  const std::string object = std::string(kHeader) + "ObjectBegin \"ball\"\nSphere 0.4 -0.4 0.4 360\nObjectEnd\n";
  const std::string direct = object + "AttributeBegin\nTranslate 0.6 0 0\nObjectInstance \"ball\"\n"
                                      "Sphere 0.2 -0.2 0.2 360\nAttributeEnd\nWorldEnd\n";
  const std::string delayed = object + "Procedural \"DelayedReadArchive\" [\"" + (d / "inst.rib").string() +
                              "\"] [0 1.2 -0.6 0.6 -0.6 0.6]\nWorldEnd\n";
  const std::string atOnce = object + "AttributeBegin\nReadArchive \"" + (d / "inst.rib").string() + "\"\nAttributeEnd\nWorldEnd\n";
  Rendered a = renderRib(direct, 1), b1 = renderRib(delayed, 1), b2 = renderRib(delayed, 2), c = renderRib(atOnce, 2);
  EXPECT_GT(a.result.stats.micropolygons, 0u);
  EXPECT_TRUE(samePixels(a, b1));
  EXPECT_TRUE(samePixels(b1, b2));
  EXPECT_TRUE(samePixels(a, c));
  // "own" was the archive's: the main file cannot instance it after.
  EXPECT_THROW(renderRib(object + "Procedural \"DelayedReadArchive\" [\"" + (d / "inst.rib").string() +
                         "\"] [0 1.2 -0.6 0.6 -0.6 0.6]\nObjectInstance \"own\"\nWorldEnd\n"),
               SceneError);
}

namespace {
/// The frame a RIB text makes, with how many surfaces and deferred pieces
/// (delayed archives, instances) it holds before rendering.
struct Counted {
  Rendered r;
  size_t surfaces = 0, deferred = 0;
};
/// With madeAtOnce, a large mesh's runs are all made into surfaces before
/// the frame (as a scene of small meshes would be), not by the buckets.
Counted renderCounted(const std::string& rib, int threads, bool madeAtOnce = false) {
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  Counted c;
  RiBuilder ri(diag, PluginRegistry::standard(), [&](Scene& s) {
    c.surfaces = s.surfaces.size(), c.deferred = s.delayed.size();
    std::vector<DelayedArchive> runs;
    if (madeAtOnce) runs = std::move(s.delayed), s.delayed.clear();
    while (!runs.empty()) {
      std::vector<DelayedArchive> next;
      for (const DelayedArchive& a : runs) {
        RiBuilder::ArchiveContents made = RiBuilder::readDelayedArchive(a, diag);
        for (auto& x : made.surfaces) s.surfaces.push_back(std::move(x));
        for (auto& d : made.delayed) next.push_back(std::move(d));
      }
      runs = std::move(next);
    }
    RenderSettings rs;
    rs.threads = threads;
    c.r.options = s.options;
    c.r.result = renderFrame(s, rs, diag);
  });
  RibParser(ri).parseString(rib, "inline.rib");
  return c;
}
}  // namespace

TEST(ObjectInstance, InstancesAreMadeWhenABucketNeedsThemAndDrawTheirWholeObject) {
  // Each instance is kept as its object, a transform and attributes, and
  // made into surfaces only when the first bucket its bound reaches needs
  // it. Its bound must hold all it makes (what lies outside is lost at
  // the bucket edges): objects of every kind of surface, turned, sheared
  // and scaled unevenly, near the edges of 2-pixel buckets, drawn as the
  // same objects written out draw them. Kind 2 objects (relative
  // transforms, shapes that transform with their points) share one
  // object-space bound by basis; the others are bounded in each
  // instance's state (points, whose widths are measured after the
  // transform; a displacement bound of their own; motion).
  const std::string header =
      "Format 96 64 1\nPixelSamples 2 2\nShutter 0 1\nOption \"limits\" \"bucketsize\" [2]\n"
      "Projection \"perspective\" \"fov\" [40]\nTranslate 0 0 6\nWorldBegin\n"
      "LightSource \"distantlight\" 1 \"from\" [1 1 -2]\nSurface \"plastic\"\n";
  const std::vector<std::string> objects = {
      // A mesh of two quads, a b-spline patch (the basis is the instance's), a NURBS quarter disk,
      // a subdivision cube and a torus.
      "PointsPolygons [4 4] [0 1 4 3 1 2 5 4] \"P\" [-0.5 -0.3 0 0 -0.3 0.2 0.5 -0.3 0 -0.5 0.3 0.1 0 0.3 0.3 0.5 "
      "0.3 0]\n",
      "Patch \"bicubic\" \"P\" [-0.6 -0.6 0 -0.2 -0.6 0.4 0.2 -0.6 0.4 0.6 -0.6 0 -0.6 -0.2 0.4 -0.2 -0.2 0.8 0.2 "
      "-0.2 0.8 0.6 -0.2 0.4 -0.6 0.2 0.4 -0.2 0.2 0.8 0.2 0.2 0.8 0.6 0.2 0.4 -0.6 0.6 0 -0.2 0.6 0.4 0.2 0.6 0.4 "
      "0.6 0.6 0]\n",
      "NuPatch 3 3 [0 0 0 1 1 1] 0 1 2 2 [0 0 1 1] 0 1 \"Pw\" [0.5 0 0 1 0.35 0.35 0 0.707 0 0.5 0 1 0.1 0 0 1 0.07 "
      "0.07 0 0.707 0 0.1 0 1]\n",
      "SubdivisionMesh \"catmull-clark\" [4 4 4 4 4 4] [0 1 3 2 2 3 5 4 4 5 7 6 6 7 1 0 1 7 5 3 6 0 2 4] [] [] [] [] "
      "\"P\" [-0.4 -0.4 0.4 0.4 -0.4 0.4 -0.4 0.4 0.4 0.4 0.4 0.4 -0.4 0.4 -0.4 0.4 0.4 -0.4 -0.4 -0.4 -0.4 0.4 "
      "-0.4 -0.4]\n",
      "Torus 0.4 0.12 0 360 300\n",
      // Kind 1: points, wide after an uneven scale; its own displacement bound; an absolute transform.
      "Points \"P\" [-0.4 0 0 0 0.2 0 0.4 -0.1 0.2] \"constantwidth\" [0.8]\n",
      "Attribute \"displacementbound\" \"sphere\" [0.25]\nDisplacement \"bumpy\" \"Km\" [0.2] \"frequency\" [3]\n"
      "Sphere 0.35 -0.35 0.35 360\n",
  };
  const std::vector<std::string> places = {
      "Translate -1.6 0.75 0\nRotate 30 0 0 1\nScale 1.4 0.5 1\n",
      "Translate -0.35 0.55 0.5\nRotate 70 1 1 0\nScale 0.6 1.5 0.8\n",
      "Translate 1.05 0.8 -0.3\nConcatTransform [1 0.6 0 0 0 1 0 0 0.3 0 1 0 0 0 0 1]\n",
      "Translate -1.25 -0.9 0\nRotate -40 0 1 1\n",
      "Translate 0.45 -0.7 0.2\nRotate 45 1 0 0\nScale 1.2 0.7 1.3\n",
      "Translate -2.35 -0.2 0\nScale 0.05 3 1\n",
      "Translate 1.9 0.2 0\nScale 1.5 0.6 1\n",
  };
  std::string defs, inst, flat;
  for (size_t i = 0; i < objects.size(); ++i) {
    defs += "ObjectBegin " + std::to_string(i) + "\n" + objects[i] + "ObjectEnd\n";
    const std::string attrs = "Color [" + std::to_string(0.3 + 0.1 * double(i)) + " 0.6 0.4]\n" +
                              std::string(i == 1 ? "Basis \"b-spline\" 1 \"b-spline\" 1\n" : "");
    inst += "AttributeBegin\n" + places[i] + attrs + "ObjectInstance " + std::to_string(i) + "\nAttributeEnd\n";
    flat += "AttributeBegin\n" + places[i] + attrs + "AttributeBegin\n" + objects[i] + "AttributeEnd\nAttributeEnd\n";
  }
  // The patch again with the default (Bezier) basis: a shape of its own.
  inst += "AttributeBegin\nTranslate 0 -1.2 -1\nObjectInstance 1\nAttributeEnd\n";
  flat += "AttributeBegin\nTranslate 0 -1.2 -1\nAttributeBegin\n" + objects[1] + "AttributeEnd\nAttributeEnd\n";
  // A moving instance of the mesh, a displaced one (the bound is the
  // instance's), one in an absolute transform.
  const std::string moving = "AttributeBegin\nTranslate 0 0.2 1\nMotionBegin [0 1]\nTranslate -0.5 0 0\nTranslate 0.6 "
                             "0.1 0\nMotionEnd\n";
  inst += moving + "ObjectInstance 0\nAttributeEnd\n";
  flat += moving + objects[0] + "AttributeEnd\n";
  const std::string displaced = "AttributeBegin\nTranslate 0.2 1.3 0\nAttribute \"displacementbound\" \"sphere\" "
                                "[0.3]\nDisplacement \"bumpy\" \"Km\" [0.3] \"frequency\" [2]\n";
  inst += displaced + "ObjectInstance 4\nAttributeEnd\n";
  flat += displaced + objects[4] + "AttributeEnd\n";
  Counted a = renderCounted(header + defs + inst + "WorldEnd\n", 1);
  Counted a2 = renderCounted(header + defs + inst + "WorldEnd\n", 2);
  Counted b = renderCounted(header + flat + "WorldEnd\n", 2);
  EXPECT_EQ(a.surfaces, 0u);
  EXPECT_EQ(a.deferred, objects.size() + 3);
  EXPECT_EQ(a.r.result.stats.primitives, b.r.result.stats.primitives);
  EXPECT_GT(b.r.result.stats.micropolygons, 1000u);
  // Every pixel the same: nothing lost at a bucket edge, and the same at
  // any thread count.
  EXPECT_TRUE(samePixels(a.r, b.r));
  EXPECT_TRUE(samePixels(a.r, a2.r));
  size_t lit = 0;
  for (size_t k = 3; k < b.r.result.image.rgba.size(); k += 4) lit += b.r.result.image.rgba[k] > 0.f;
  EXPECT_GT(lit, size_t(96 * 64 / 6));
  // Points are widened after the transform (their widths by its mean
  // stretch): squeezed to a sliver in x, their disks are far wider than
  // the object-space bound through the transform, so they are bounded in
  // the instance's state.
  const std::string points = "ObjectBegin \"p\"\nPoints \"P\" [0 -0.3 0 0 0.3 0] \"constantwidth\" [2]\nObjectEnd\n";
  const std::string squeeze = "Scale 0.05 3 0.05\n";
  Counted pi = renderCounted(header + points + squeeze + "ObjectInstance \"p\"\nWorldEnd\n", 2);
  Counted pf =
      renderCounted(header + squeeze + "Points \"P\" [0 -0.3 0 0 0.3 0] \"constantwidth\" [2]\nWorldEnd\n", 2);
  EXPECT_EQ(pi.deferred, 1u);
  EXPECT_GT(pf.r.result.stats.samples_hit, 200u);
  EXPECT_TRUE(samePixels(pi.r, pf.r));
  // An object that holds a light is made at once (the light is the scene's).
  Counted l = renderCounted(header + "ObjectBegin 1\nLightSource \"pointlight\" 2 \"from\" [0 0 -2] \"intensity\" "
                                     "[4]\nSphere 0.5 -0.5 0.5 360\nObjectEnd\nObjectInstance 1\nWorldEnd\n",
                            1);
  EXPECT_EQ(l.surfaces, 1u);
  EXPECT_EQ(l.deferred, 0u);
}

TEST(PolygonMesh, ALargeMeshMakesItsFacesWhereBucketsNeedThem) {
  // A mesh of thousands of faces is held once, its faces in regions (runs
  // of the Morton order of their corners) made into surfaces only when a
  // bucket first needs that region, freed after. The same pixels as the
  // same faces given as many small meshes, made at once: quads and
  // triangles, vertex colours, a wavy surface turned towards the eye.
  const int nx = 60, ny = 40;
  std::string P, Cs;
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) {
      const double x = 4.0 * i / nx - 2, y = 2.6 * j / ny - 1.3;
      P += std::to_string(x) + " " + std::to_string(y) + " " + std::to_string(0.2 * std::sin(3 * x) * std::cos(2 * y)) + " ";
      Cs += std::to_string(double(i) / nx) + " " + std::to_string(double(j) / ny) + " 0.5 ";
    }
  std::vector<std::string> faces;  // "nverts|indices"
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const int a = j * (nx + 1) + i, b = a + 1, c = a + nx + 2, d = a + nx + 1;
      auto s = [](std::initializer_list<int> v) {
        std::string r;
        for (int x : v) r += std::to_string(x) + " ";
        return r;
      };
      if ((i + j) % 7 == 0) {
        faces.push_back("3|" + s({a, b, c}));
        faces.push_back("3|" + s({a, c, d}));
      } else {
        faces.push_back("4|" + s({a, b, c, d}));
      }
    }
  auto mesh = [&](size_t f0, size_t f1) {
    std::string nv, idx;
    for (size_t f = f0; f < f1; ++f) {
      const size_t bar = faces[f].find('|');
      nv += faces[f].substr(0, bar) + " ";
      idx += faces[f].substr(bar + 1);
    }
    return "PointsPolygons [" + nv + "] [" + idx + "] \"P\" [" + P + "] \"Cs\" [" + Cs + "]\n";
  };
  const std::string header =
      "Format 96 64 1\nPixelSamples 2 2\nOption \"limits\" \"bucketsize\" [8]\nProjection \"perspective\" \"fov\" "
      "[40]\nTranslate 0 0 4\nRotate -35 1 0 0\nRotate 20 0 1 0\nWorldBegin\nLightSource \"distantlight\" 1 \"from\" "
      "[1 1 -2]\nSurface \"plastic\"\n";
  std::string pieces;
  for (size_t f = 0; f < faces.size(); f += 100) pieces += mesh(f, std::min(faces.size(), f + 100));
  Counted lazy = renderCounted(header + mesh(0, faces.size()) + "WorldEnd\n", 1);
  Counted lazy2 = renderCounted(header + mesh(0, faces.size()) + "WorldEnd\n", 2);
  Counted eager = renderCounted(header + pieces + "WorldEnd\n", 2);
  EXPECT_EQ(lazy.surfaces, 0u);
  EXPECT_EQ(lazy.deferred, 1u);
  EXPECT_EQ(eager.deferred, 0u);
  EXPECT_EQ(eager.surfaces, faces.size());
  EXPECT_EQ(lazy.r.result.stats.primitives, eager.r.result.stats.primitives);
  EXPECT_GT(eager.r.result.stats.micropolygons, 3000u);
  EXPECT_TRUE(samePixels(lazy.r, eager.r));
  EXPECT_TRUE(samePixels(lazy.r, lazy2.r));
}

namespace {
/// A large mesh's runs, made by the buckets that reach them, draw the
/// pixels of the same runs all made before the frame, at 1 and 2 threads:
/// the scene holds one deferred run and no surface, and `pieces` surfaces
/// are made (each once).
void expectRunsDrawWhatTheyMake(const std::string& rib, size_t pieces, uint64_t minMicropolygons) {
  Counted lazy = renderCounted(rib, 1);
  Counted lazy2 = renderCounted(rib, 2);
  Counted eager = renderCounted(rib, 2, true);
  EXPECT_EQ(lazy.surfaces, 0u);
  EXPECT_EQ(lazy.deferred, 1u);
  EXPECT_EQ(lazy.r.result.stats.primitives, pieces);
  EXPECT_EQ(eager.r.result.stats.primitives, pieces);
  EXPECT_GT(eager.r.result.stats.micropolygons, minMicropolygons);
  EXPECT_TRUE(samePixels(lazy.r, eager.r));
  EXPECT_TRUE(samePixels(lazy.r, lazy2.r));
}
}  // namespace

TEST(SubdivisionMesh, ALargeMeshMakesItsSubFacesWhereBucketsNeedThem) {
  // A subdivision mesh of thousands of sub-faces is held once, its sub-faces
  // in runs of the Morton order of their corner vertices, made into
  // surfaces when a bucket first needs a run (its bound: the rings of its
  // faces). The same pixels as every run made at once before the frame
  // (a run's bound short of what it makes loses its pieces at bucket
  // edges): quads, triangles and a pentagon, a crease, vertex colours, a
  // wavy sheet turned towards the eye (its boundary interpolated, so every
  // face has a limit surface), 8-pixel buckets.
  const int nx = 30, ny = 20;
  std::string P, Cs, nv, idx;
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) {
      const double x = 4.0 * i / nx - 2, y = 2.6 * j / ny - 1.3;
      P += std::to_string(x) + " " + std::to_string(y) + " " + std::to_string(0.3 * std::sin(3 * x) * std::cos(2 * y)) + " ";
      Cs += std::to_string(double(i) / nx) + " " + std::to_string(double(j) / ny) + " 0.5 ";
    }
  size_t corners = 0;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const int a = j * (nx + 1) + i, b = a + 1, c = a + nx + 2, d = a + nx + 1;
      auto add = [&](std::initializer_list<int> v) {
        nv += std::to_string(v.size()) + " ";
        for (int x : v) idx += std::to_string(x) + " ";
        corners += v.size();
      };
      if (i == 10 && j == 10) {
        add({a, b, c});  // a triangle and a pentagon (its fifth corner the next square's)
        add({a, c, d});
      } else if (i == 12 && j == 10) {
        add({a, b, b + 1, c + 1, c, d});  // a hexagon over two squares
        ++i;
      } else {
        add({a, b, c, d});
      }
    }
  const std::string mesh = "SubdivisionMesh \"catmull-clark\" [" + nv + "] [" + idx + "] [\"crease\" \"interpolateboundary\"] [2 1 0 0] [" +
                           std::to_string(5 * (nx + 1) + 3) + " " + std::to_string(5 * (nx + 1) + 4) +
                           "] [3] \"P\" [" + P + "] \"Cs\" [" + Cs + "]\n";
  const std::string rib =
      "Format 96 64 1\nPixelSamples 2 2\nOption \"limits\" \"bucketsize\" [8]\nProjection \"perspective\" \"fov\" "
      "[40]\nTranslate 0 0 4\nRotate -35 1 0 0\nRotate 20 0 1 0\nWorldBegin\nLightSource \"distantlight\" 1 \"from\" "
      "[1 1 -2]\nSurface \"plastic\"\n" + mesh + "WorldEnd\n";
  expectRunsDrawWhatTheyMake(rib, corners /* a sub-face a corner */, 3000);
}

TEST(Curves, ALargeRequestMakesItsCurvesWhereBucketsNeedThem) {
  // A Curves request of hundreds of curves is held once (points, widths
  // and variables in shared arrays), its curves in runs of the Morton order
  // of their first points made into ribbons when a bucket first needs a
  // run. The same pixels as every run made at once: cubic b-spline curves
  // of 4 to 7 points with varying widths, vertex colours and a uniform
  // float, 4-pixel buckets.
  std::string nv, P, width, Cs, id;
  size_t curves = 0;
  for (int j = 0; j < 18; ++j)
    for (int i = 0; i < 16; ++i, ++curves) {
      const int n = 4 + (i + j) % 4;
      nv += std::to_string(n) + " ";
      const double x0 = -1.6 + 0.2 * i, y0 = -1.2 + 0.14 * j;
      for (int k = 0; k < n; ++k) {
        P += std::to_string(x0 + 0.05 * std::sin(k + i)) + " " + std::to_string(y0 + 0.06 * k) + " " +
             std::to_string(0.1 * std::cos(k * 0.7 + j)) + " ";
        Cs += std::to_string(double(k) / n) + " " + std::to_string(double(i) / 16) + " " + std::to_string(double(j) / 18) + " ";
      }
      for (int k = 0; k < n - 2; ++k) width += std::to_string(0.02 + 0.01 * ((k + i) % 3)) + " ";  // segments + 1
      id += std::to_string(double(curves % 5) / 4) + " ";
    }
  const std::string rib =
      "Format 96 64 1\nPixelSamples 2 2\nOption \"limits\" \"bucketsize\" [4]\nProjection \"perspective\" \"fov\" "
      "[40]\nTranslate 0 0 4\nRotate -20 1 0 0\nWorldBegin\nSurface \"constant\"\nBasis \"b-spline\" 1 \"b-spline\" 1\n"
      "Declare \"id\" \"uniform float\"\nCurves \"cubic\" [" + nv + "] \"nonperiodic\" \"P\" [" + P + "] \"width\" [" +
      width + "] \"vertex color Cs\" [" + Cs + "] \"id\" [" + id + "]\nWorldEnd\n";
  expectRunsDrawWhatTheyMake(rib, curves, 1000);
}

TEST(PatchMesh, ALargeMeshMakesItsPatchesWhereBucketsNeedThem) {
  // A patch mesh of hundreds of patches is held once (bilinear: its points
  // in camera space; bicubic: its Bezier nets and who shares each side and
  // corner; its variables checked), its patches in runs of the Morton
  // order of their first corners made when a bucket first needs a run. The
  // same pixels as every run made at once: a wavy sheet periodic in u,
  // vertex colours, varying st, 4-pixel buckets; bilinear, and bicubic
  // b-spline (its shared sides' normals from neighbours in other runs).
  const int nu = 24, nv = 16;
  std::string P, Cs, st;
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      const double a = 2 * M_PI * i / nu, y = 2.4 * j / (nv - 1) - 1.2;
      P += std::to_string(1.4 * std::cos(a)) + " " + std::to_string(y) + " " +
           std::to_string(1.4 * std::sin(a) + 0.1 * std::sin(5 * y)) + " ";
      Cs += std::to_string(double(i) / nu) + " " + std::to_string(double(j) / nv) + " 0.5 ";
    }
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) st += std::to_string(double(i) / nu) + " " + std::to_string(double(j) / nv) + " ";
  std::string varying;  // bicubic b-spline: 24 x 14 varying points (13 patches in v)
  for (int j = 0; j < nv - 2; ++j)
    for (int i = 0; i < nu; ++i) varying += std::to_string(double(i) / nu) + " " + std::to_string(double(j) / nv) + " ";
  for (const bool bicubic : {false, true}) {
    SCOPED_TRACE(bicubic ? "bicubic" : "bilinear");
    const std::string rib =
        "Format 96 64 1\nPixelSamples 2 2\nOption \"limits\" \"bucketsize\" [4]\nProjection \"perspective\" \"fov\" "
        "[40]\nTranslate 0 0 5\nRotate -25 1 0 0\nWorldBegin\nLightSource \"distantlight\" 1 \"from\" [1 1 -2]\n"
        "Surface \"plastic\"\nBasis \"b-spline\" 1 \"b-spline\" 1\nPatchMesh \"" +
        std::string(bicubic ? "bicubic" : "bilinear") + "\" " + std::to_string(nu) + " \"periodic\" " +
        std::to_string(nv) + " \"nonperiodic\" \"P\" [" + P + "] \"vertex color Cs\" [" + Cs + "] \"st\" [" +
        (bicubic ? varying : st) + "]\nWorldEnd\n";
    expectRunsDrawWhatTheyMake(rib, size_t(nu) * size_t(bicubic ? nv - 3 : nv - 1), 1000);
  }
}

TEST(NuPatch, ALargeNuPatchMakesItsSpansWhereBucketsNeedThem) {
  // A NuPatch of hundreds of knot spans is held once (its spans' Bezier
  // nets and who shares each side and corner), its spans made into patches
  // when a bucket first needs their run. The same pixels as every run made
  // at once: a cubic rational surface (weights 1 and 1.4) with a knot of
  // multiplicity 3 in u (a C0 crease: no shared normal across it).
  const int nu = 21, nv = 16, order = 4;
  std::string uk, vk, Pw;
  for (int i = 0; i < nu + order; ++i) uk += std::to_string(i < 10 ? i : i < 12 ? 10 : i - 2) + " ";
  for (int i = 0; i < nv + order; ++i) vk += std::to_string(i) + " ";
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      const double x = 3.0 * i / (nu - 1) - 1.5, y = 2.2 * j / (nv - 1) - 1.1, w = (i + 2 * j) % 3 ? 1.0 : 1.4;
      const double z = 0.3 * std::sin(3 * x) * std::cos(2 * y);
      Pw += std::to_string(x * w) + " " + std::to_string(y * w) + " " + std::to_string(z * w) + " " + std::to_string(w) + " ";
    }
  const std::string rib =
      "Format 96 64 1\nPixelSamples 2 2\nOption \"limits\" \"bucketsize\" [4]\nProjection \"perspective\" \"fov\" "
      "[40]\nTranslate 0 0 4\nRotate -25 1 0 0\nWorldBegin\nLightSource \"distantlight\" 1 \"from\" [1 1 -2]\n"
      "Surface \"plastic\"\nNuPatch " + std::to_string(nu) + " " + std::to_string(order) + " [" + uk + "] 3 " +
      std::to_string(nu - 2) + " " + std::to_string(nv) + " " + std::to_string(order) + " [" + vk + "] 3 " +
      std::to_string(nv) + " \"Pw\" [" + Pw + "]\nWorldEnd\n";
  // Spans: the knot intervals inside the ranges, 16 unit ones in u's 3..19
  // (the triple knot repeats a value and adds none) by 13 in v's 3..16.
  expectRunsDrawWhatTheyMake(rib, size_t(16) * size_t(13), 1000);
}

TEST(ObjectInstance, InstancesOfALargeMeshShareItsShape) {
  // An object's large mesh is kept once, in its own space: every instance
  // (turned, scaled, coloured) makes its faces from that one shape, with
  // its own transform and attributes, and draws exactly what the same mesh
  // written out at each place draws. A mesh with a primitive variable
  // carried into camera space (Pref) is the instance's own.
  const int nx = 24, ny = 14;
  std::string nv, idx, P, Cs;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const int a = j * (nx + 1) + i;
      nv += "4 ";
      idx += std::to_string(a) + " " + std::to_string(a + 1) + " " + std::to_string(a + nx + 2) + " " +
             std::to_string(a + nx + 1) + " ";
    }
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) {
      const double x = 1.2 * i / nx - 0.6, y = 0.7 * j / ny - 0.35;
      P += std::to_string(x) + " " + std::to_string(y) + " " + std::to_string(0.1 * std::sin(9 * x) * std::cos(7 * y)) + " ";
      Cs += std::to_string(double(i) / nx) + " 0.5 " + std::to_string(double(j) / ny) + " ";
    }
  const std::string mesh = "PointsPolygons [" + nv + "] [" + idx + "] \"P\" [" + P + "] \"Cs\" [" + Cs + "]\n";
  const std::string prefMesh = "PointsPolygons [" + nv + "] [" + idx + "] \"P\" [" + P + "] \"vertex point Pref\" [" + P + "]\n";
  const std::string header =
      "Format 96 64 1\nPixelSamples 2 2\nOption \"limits\" \"bucketsize\" [8]\nProjection \"perspective\" \"fov\" "
      "[45]\nTranslate 0 0 4\nRotate -30 1 0 0\nWorldBegin\nLightSource \"distantlight\" 1 \"from\" [1 1 -2]\n"
      "Surface \"plastic\"\n";
  std::string places[9];
  for (int k = 0; k < 9; ++k)
    places[k] = "Translate " + std::to_string((k % 3 - 1) * 1.3) + " " + std::to_string((k / 3 - 1) * 0.9) +
                " 0\nRotate " + std::to_string(k * 40) + " 0 0 1\nScale " + std::to_string(0.7 + 0.1 * k) +
                " 1 1\nColor [1 " + std::to_string(k / 9.0) + " 0.3]\n";
  std::string inst = "ObjectBegin \"sheet\"\n" + mesh + "ObjectEnd\nObjectBegin \"pref\"\n" + prefMesh + "ObjectEnd\n";
  std::string flat;
  for (int k = 0; k < 9; ++k) {
    const bool pref = k >= 7;
    inst += "AttributeBegin\n" + places[k] + "ObjectInstance \"" + (pref ? "pref" : "sheet") + "\"\nAttributeEnd\n";
    flat += "AttributeBegin\n" + places[k] + (pref ? prefMesh : mesh) + "AttributeEnd\n";
  }
  const int64_t s0 = PolygonShape::made();
  Counted a = renderCounted(header + inst + "WorldEnd\n", 2);
  const int64_t s1 = PolygonShape::made();
  Counted b = renderCounted(header + flat + "WorldEnd\n", 2);
  const int64_t s2 = PolygonShape::made();
  EXPECT_EQ(a.deferred, 9u);
  // Seven instances (and the replay that bounds the object) share one
  // shape; the two with Pref have their own (and the bounding replay one).
  EXPECT_EQ(s1 - s0, 1 + 3);
  EXPECT_EQ(s2 - s1, 9);
  EXPECT_GT(a.r.result.stats.micropolygons, 2000u);
  EXPECT_EQ(a.r.result.stats.primitives, b.r.result.stats.primitives);
  EXPECT_TRUE(samePixels(a.r, b.r));
}

TEST(InlineArchive, ReadArchiveOfItsNameReplaysItsRequests) {
  // ArchiveBegin "name" ... ArchiveEnd keeps its requests; ReadArchive of
  // the name reads them in place (before any file of that name), as the
  // same requests written there would be; DelayedReadArchive of it reads
  // them in a block of their own; an archive read later (a delayed file)
  // sees the inline archives defined before it.
  const fs::path d = tempDir("spangle_inline_archive");
  const std::string name = (d / "part.rib").string();
  write(name, "Sphere 0.1 -0.1 0.1 360\n");  // a file of the same name: not read
  write(d / "later.rib", "ReadArchive \"" + name + "\"\n");
  const std::string def = "ArchiveBegin \"" + name + "\"\n" + std::string(kPart) + "ArchiveEnd\n";
  const std::string tail = "Translate -1.2 0 0\nSphere 0.3 -0.3 0.3 360\nWorldEnd\n";
  const std::string header = std::string(kHeader) + "Color [0.5 0.8 0.5]\n";
  const Rendered written = renderRib(header + kPart + tail, 1);
  Diagnostics diag;
  diag.setLevel(Diagnostics::Level::Quiet);
  const std::string inl = header + def + "ReadArchive \"" + name + "\"\n" + tail;
  const Rendered read = renderRib(inl, 2);
  EXPECT_TRUE(samePixels(written, read));
  EXPECT_EQ(written.result.stats.primitives, read.result.stats.primitives);
  // Defined, not drawn, until read.
  const Rendered unread = renderRib(header + def + "WorldEnd\n", 1);
  EXPECT_EQ(unread.result.stats.primitives, 0u);
  // DelayedReadArchive of it: its changes end with it.
  const Rendered blockRef = renderRib(header + "AttributeBegin\n" + kPart + "AttributeEnd\n" + tail, 1);
  const Rendered delayed =
      renderRib(header + def + "Procedural \"DelayedReadArchive\" [\"" + name + "\"] [-0.5 1.3 -0.5 0.5 -0.5 0.5]\n" + tail, 2);
  EXPECT_TRUE(samePixels(blockRef, delayed));
  EXPECT_FALSE(samePixels(blockRef, written)) << "the comparison could not tell the block from none";
  // A delayed file archive read on a worker thread reads the inline one.
  const Rendered viaFile = renderRib(header + def + "AttributeBegin\nProcedural \"DelayedReadArchive\" [\"" +
                                         (d / "later.rib").string() + "\"] [-0.5 1.3 -0.5 0.5 -0.5 0.5]\nAttributeEnd\n" +
                                         tail,
                                     2);
  EXPECT_TRUE(samePixels(blockRef, viaFile));
  // Errors at their requests.
  auto where = [](const std::string& rib) {
    try {
      renderRib(rib, 1);
    } catch (const SceneError& e) {
      return std::to_string(e.loc().line) + ":" + std::to_string(e.loc().column) + " " + e.message();
    }
    return std::string("no error");
  };
  EXPECT_EQ(where("WorldBegin\nArchiveEnd\nWorldEnd\n").substr(0, 4), "2:1 ");
  EXPECT_NE(where("WorldBegin\nArchiveBegin \"x\"\nSphere 1 -1 1 360\n").find("missing ArchiveEnd"), std::string::npos);
}
