// Micro-benchmarks of the hot loops: grid shading per point for each
// standard shader, dicing per grid, micropolygon rasterization, RIB
// parsing (bytes a second).
//   build/benchmarks/spangle_microbench --benchmark_filter=Shade
#include "core/hider.h"
#include "dicing/dicer.h"
#include "dicing/quadrics.h"
#include "io/rib_parser.h"
#include "rsl/compiler.h"
#include "rsl/shaders.h"
#include "shading/color.h"
#include "shading/host.h"
#include "shading/registry.h"
#include "shading/shading_system.h"

#include <benchmark/benchmark.h>

using namespace spangle;

namespace {

struct World {
  Options opts;
  std::unique_ptr<Camera> cam;
  std::unique_ptr<Dicer> dicer;
  std::unique_ptr<Quadric> sphere;
  std::shared_ptr<Attributes> attrs = std::make_shared<Attributes>();
  std::vector<GridDesc> grids;
  Diagnostics diag;
  World() {
    opts.xres = opts.yres = 512;
    opts.projection = Projection::Perspective;
    opts.fov = 40;
    cam = std::make_unique<Camera>(opts);
    dicer = std::make_unique<Dicer>(*cam, opts, Box2f(V2f(0, 0), V2f(512, 512)));
    QuadricParams q;
    q.kind = QuadricKind::Sphere;
    q.a[0] = 1, q.a[1] = -1, q.a[2] = 1, q.a[3] = 360;
    ParamList none;
    const auto& reg = PluginRegistry::standard();
    attrs->lights.push_back(bindShader(*reg.find("ambientlight", PluginKind::Light), none, M44d(), {}, diag));
    attrs->lights.push_back(bindShader(*reg.find("distantlight", PluginKind::Light), none, M44d(), {}, diag));
    attrs->lights.push_back(bindShader(*reg.find("pointlight", PluginKind::Light), none, M44d(), {}, diag));
    sphere = std::make_unique<Quadric>(q, M44d().setTranslation(V3d(0, 0, 3)), attrs, false);
    Stats st;
    std::vector<Dicer::Deferred> deferred;  // none: the sphere is wholly in view
    dicer->split(*sphere, nullptr, dicer->region(), grids, deferred, st);
  }
};

World& world() {
  static World w;
  return w;
}

/// The shader `name` of `kind`: the C++ standard library's, or (rsl) the
/// RSL version of it in rsl/shaders, compiled.
const PluginDesc* shaderOf(const char* name, PluginKind kind, bool rsl) {
  if (!rsl) return PluginRegistry::standard().find(name, kind);
  rsl::ShaderSearch search;
  search.cache = false;
  return rsl::loadSource(std::string(SPANGLE_RSL_SHADERS) + "/" + name + ".sl", search).descs.at(0);
}

/// Shading every grid of the sphere in turn (the dicer's own grid sizes, up
/// to the default gridsize), with an ambient, a distant and a point light.
/// A displacement runs before plastic (so the two builds differ only in
/// the displacement).
void ShadeWith(benchmark::State& state, const char* shader, PluginKind kind, bool rsl) {
  World& w = world();
  Diagnostics diag;
  ParamList none;
  auto inst = bindShader(*shaderOf(shader, kind, rsl), none, M44d(), {}, diag);
  Attributes a = *w.attrs;
  if (kind == PluginKind::Displacement) {
    a.displacement = inst;
    a.displacementBound = 0.5f;
    inst = bindShader(*PluginRegistry::standard().find("plastic", PluginKind::Surface), none, M44d(), {}, diag);
  }
  a.surface = inst;
  ShadingHost host(ColorManager::fromFile(""), diag, {});
  std::vector<Grid> grids(w.grids.size());
  for (size_t k = 0; k < grids.size(); ++k) w.dicer->dice(w.grids[k], grids[k]);
  std::vector<Grid> pristine = grids;
  ShadingSystem::Scratch scratch;
  Stats st;
  size_t k = 0;
  int64_t points = 0;
  for (auto _ : state) {
    const size_t at = k++ % grids.size();
    Grid& g = grids[at];
    if (kind == PluginKind::Displacement) {
      state.PauseTiming();
      g.P = pristine[at].P, g.N = pristine[at].N, g.Ng = pristine[at].Ng;  // displaced from the same surface each time
      state.ResumeTiming();
    }
    ShadingSystem::shade(g, a, inst.get(), host.abi(), scratch, st);
    points += g.verts();
    benchmark::DoNotOptimize(g.Ci.data());
  }
  state.SetItemsProcessed(points);
  state.counters["points/grid"] = double(points) / double(std::max<int64_t>(1, int64_t(state.iterations())));
  state.counters["points/s"] = benchmark::Counter(double(points), benchmark::Counter::kIsRate);
}
void Shade(benchmark::State& state, const char* shader) { ShadeWith(state, shader, PluginKind::Surface, false); }
/// The RSL versions against the C++ ones, on the same grids (issue 20:
/// within 1.5x of the C++ time).
void ShadeRsl(benchmark::State& state, const char* shader, bool rsl) { ShadeWith(state, shader, PluginKind::Surface, rsl); }
void DisplaceRsl(benchmark::State& state, const char* shader, bool rsl) {
  ShadeWith(state, shader, PluginKind::Displacement, rsl);
}
BENCHMARK_CAPTURE(ShadeRsl, plastic_cpp, "plastic", false);
BENCHMARK_CAPTURE(ShadeRsl, plastic_rsl, "plastic", true);
BENCHMARK_CAPTURE(ShadeRsl, wood2_cpp, "wood2", false);
BENCHMARK_CAPTURE(ShadeRsl, wood2_rsl, "wood2", true);
BENCHMARK_CAPTURE(DisplaceRsl, dented_cpp, "dented", false);
BENCHMARK_CAPTURE(DisplaceRsl, dented_rsl, "dented", true);

/// Compiling an RSL shader (the cache is off: each iteration compiles).
void CompileRsl(benchmark::State& state, const char* shader) {
  const std::string path = std::string(SPANGLE_RSL_SHADERS) + "/" + shader + ".sl";
  for (auto _ : state) benchmark::DoNotOptimize(rsl::compileFile(path).shaders.size());
}
BENCHMARK_CAPTURE(CompileRsl, plastic, "plastic");
BENCHMARK_CAPTURE(CompileRsl, wood2, "wood2");
BENCHMARK_CAPTURE(CompileRsl, shadowspot, "shadowspot");

BENCHMARK_CAPTURE(Shade, constant, "constant");
BENCHMARK_CAPTURE(Shade, matte, "matte");
BENCHMARK_CAPTURE(Shade, plastic, "plastic");
BENCHMARK_CAPTURE(Shade, metal, "metal");
BENCHMARK_CAPTURE(Shade, glass, "glass");
BENCHMARK_CAPTURE(Shade, defaultsurface, "defaultsurface");

void Dice(benchmark::State& state) {
  World& w = world();
  Grid g;
  size_t i = 0;
  int64_t mps = 0;
  for (auto _ : state) {
    const GridDesc& t = w.grids[i++ % w.grids.size()];
    w.dicer->dice(t, g);
    mps += t.nu * t.nv;
    benchmark::DoNotOptimize(g.P.data());
  }
  state.counters["micropolygons/s"] = benchmark::Counter(double(mps), benchmark::Counter::kIsRate);
}
BENCHMARK(Dice);

void Rasterize(benchmark::State& state) {
  World& w = world();
  Options o = w.opts;
  o.pixelSamplesX = o.pixelSamplesY = int(state.range(0));
  BucketHider h(o, *w.cam);
  Grid g;
  const GridDesc& t = w.grids[w.grids.size() / 2];
  w.dicer->dice(t, g);
  for (auto& c : g.Ci) c = C3f(0.5f);
  for (auto& c : g.Oi) c = C3f(1.f);
  int x0 = int(t.raster.min.x) & ~15, y0 = int(t.raster.min.y) & ~15;
  Stats st;
  h.begin(x0, y0, x0 + 32, y0 + 32);  // once: after the first pass the depth test fails, the edge tests remain
  for (auto _ : state) h.hide(g, true, st);
  state.counters["micropolygons/s"] =
      benchmark::Counter(double(state.iterations()) * t.nu * t.nv, benchmark::Counter::kIsRate);
  state.counters["samples tested/s"] = benchmark::Counter(double(st.samples_tested), benchmark::Counter::kIsRate);
}
BENCHMARK(Rasterize)->Arg(1)->Arg(2)->Arg(4)->Arg(8);

/// Starting a 32x32 bucket: jittered sample positions and buffers.
void BucketBegin(benchmark::State& state) {
  World& w = world();
  Options o = w.opts;
  o.pixelSamplesX = o.pixelSamplesY = int(state.range(0));
  BucketHider h(o, *w.cam);
  for (auto _ : state) h.begin(64, 64, 96, 96);
  state.counters["samples/s"] =
      benchmark::Counter(double(state.iterations()) * h.sampleCount(), benchmark::Counter::kIsRate);
}
BENCHMARK(BucketBegin)->Arg(1)->Arg(4);

/// A-buffer insert: translucent grids stacked `range(0)` deep over the same
/// samples, then resolve and filter.
void AbufferInsertResolve(benchmark::State& state) {
  World& w = world();
  Options o = w.opts;
  o.pixelSamplesX = o.pixelSamplesY = 4;
  BucketHider h(o, *w.cam);
  Grid g;
  const GridDesc& t = w.grids[w.grids.size() / 2];
  w.dicer->dice(t, g);
  for (auto& c : g.Ci) c = C3f(0.1f);
  for (auto& c : g.Oi) c = C3f(0.2f);
  const int layers = int(state.range(0));
  int x0 = int(t.raster.min.x) & ~15, y0 = int(t.raster.min.y) & ~15;
  FrameBuffer fb;
  fb.width = fb.height = 512;
  fb.rgba.assign(512 * 512 * 4, 0.f);
  fb.z.assign(512 * 512, 0.f);
  Stats st;
  std::vector<V3f> P0 = g.P;
  for (auto _ : state) {
    h.begin(x0, y0, x0 + 16, y0 + 16);
    for (int l = 0; l < layers; ++l) {
      for (size_t k = 0; k < P0.size(); ++k) g.P[k] = P0[k] * (1.f + 0.01f * float(l));  // further back
      h.hide(g, true, st);
    }
    h.resolve(fb, st);
  }
  state.counters["fragments/s"] = benchmark::Counter(double(st.fragments), benchmark::Counter::kIsRate);
}
BENCHMARK(AbufferInsertResolve)->Arg(1)->Arg(4)->Arg(16);

/// RIB parsing through to the Ri calls (a handler that keeps nothing):
/// range 0 one PointsPolygons of 1000 x 1000 quads (55 MB) (numbers in arrays, as
/// exporters write meshes), range 1 small requests (attribute blocks,
/// transforms, colours, spheres, as a set of many objects is written).
void ParseRib(benchmark::State& state) {
  std::string text = "WorldBegin\n";
  char buf[320];
  if (state.range(0) == 0) {
    const int n = 1000;
    text += "PointsPolygons [";
    for (int k = 0; k < n * n; ++k) text += "4 ";
    text += "] [";
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const int a = j * (n + 1) + i;
        std::snprintf(buf, sizeof buf, "%d %d %d %d ", a, a + 1, a + n + 2, a + n + 1);
        text += buf;
      }
    text += "] \"P\" [";
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i <= n; ++i) {
        std::snprintf(buf, sizeof buf, "%.5f %.5f %.5f ", 2.0 * i / n - 1, 2.0 * j / n - 1, 0.01 * ((i * 7 + j * 3) % 11));
        text += buf;
      }
    text += "]\n";
  } else {
    for (int k = 0; k < 20000; ++k) {
      std::snprintf(buf, sizeof buf,
                    "AttributeBegin\n  Translate %.4f %.4f %.4f\n  Rotate %d 0 0 1\n  Color [%.3f %.3f 0.5]\n"
                    "  Surface \"plastic\" \"Kd\" [0.8] # a comment\n  Sphere 0.25 -0.25 0.25 360\nAttributeEnd\n",
                    0.01 * (k % 97), 0.02 * (k % 89), 1.5 + 0.001 * k, k % 360, (k % 7) / 7.0, (k % 5) / 5.0);
      text += buf;
    }
  }
  text += "WorldEnd\n";
  Diagnostics diag;
  for (auto _ : state) {
    Ri ri(diag);
    RibParser(ri).parseString(text, "bench.rib");
  }
  state.SetBytesProcessed(int64_t(state.iterations()) * int64_t(text.size()));
}
BENCHMARK(ParseRib)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
