#include "io/ri.h"

#include "io/image_output.h"
#include "rsl/shaders.h"

#include <filesystem>
#include "shading/shadowmap.h"

#include "io/rib_parser.h"

#include "core/filter.h"
#include "dicing/curves.h"
#include "dicing/polygons.h"
#include "dicing/teapot.h"
#include "shading/registry.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <sstream>

namespace spangle {

namespace {

bool finite(double x) { return std::isfinite(x); }

M44d matrixFrom(const double m[16]) {
  return M44d(m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8], m[9], m[10], m[11], m[12], m[13], m[14],
              m[15]);
}

double det3(const M44d& m) {
  return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
         m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
}

}  // namespace

Ri::Ri(Diagnostics& diag) : diag_(diag) {
  static const char* standard[][2] = {
      {"P", "vertex point"},        {"Pw", "vertex hpoint"},      {"Pz", "vertex float"},
      {"N", "varying normal"},      {"Np", "uniform normal"},     {"Cs", "varying color"},
      {"Os", "varying color"},      {"st", "varying float[2]"},   {"s", "varying float"},
      {"t", "varying float"},       {"fov", "float"},             {"intensity", "float"},
      {"lightcolor", "color"},      {"from", "point"},            {"to", "point"},
      {"Ka", "float"},              {"Kd", "float"},              {"Ks", "float"},
      {"roughness", "float"},       {"specularcolor", "color"},   {"coneangle", "float"},
      {"conedeltaangle", "float"},  {"beamdistribution", "float"}, {"gridsize", "integer"},
      {"bucketsize", "integer[2]"}, {"eyesplits", "integer"},      {"othreshold", "color"},
      {"sphere", "float"},          {"coordinatesystem", "string"}, {"name", "string"},
      {"width", "varying float"},   {"constantwidth", "constant float"}};
  for (auto& d : standard) decls_[d[0]] = parseDeclaration(d[1])->decl;
}

Ri::~Ri() = default;

RiBuilder::RiBuilder(Diagnostics& diag, const PluginRegistry& shaders, FrameCallback onFrame, RiPolicy policy)
    : Ri(diag), shaders_(shaders), policy_(policy), onFrame_(std::move(onFrame)) {
  cur_.attrs = std::make_shared<Attributes>();
}

RiBuilder::~RiBuilder() = default;

/// What a delayed archive is read with: the builder's state at its request.
struct RiBuilder::Seed {
  const PluginRegistry* shaders = nullptr;
  RiPolicy policy;
  Options options;
  State cur;
  std::map<std::string, M44d> coordSystems;
  std::map<std::string, std::shared_ptr<const ShaderInstance>> lightHandles;
  std::map<std::string, TypeDecl> decls;
  int depth = 0;  ///< the archive's own depth
  std::vector<std::string> shaderDirs;  ///< the scene's RSL search path
};

RiBuilder::RiBuilder(const Seed& seed, Diagnostics& diag)
    : Ri(diag), shaders_(*seed.shaders), policy_(seed.policy), options_(seed.options), cur_(seed.cur),
      coordSystems_(seed.coordSystems), lightHandles_(seed.lightHandles) {
  procDepth_ = seed.depth;
  sceneShaderDirs_ = seed.shaderDirs;
  setDeclarations(seed.decls);
  // Inside the world, in a block of its own: the archive's attribute and
  // transform changes stay in it.
  inWorld_ = inFrame_ = true;
  scene_ = std::make_unique<Scene>();
  stack_.push_back(cur_);
  stack_.back().barrier = true;
}

void RiBuilder::DelayedReadArchive(const std::string& path, const double b[6]) {
  requireWorld("Procedural");
  if (procDepth_ + 1 > policy_.maxProceduralDepth)
    throw SceneError(loc_, "Procedural \"DelayedReadArchive\" of \"" + path + "\" is nested " +
                               std::to_string(procDepth_ + 1) + " archives deep, more than the limit of " +
                               std::to_string(policy_.maxProceduralDepth) +
                               " (an archive that reads itself for ever?); raise it with --max-procedural-depth");
  auto seed = std::make_shared<Seed>();
  seed->depth = procDepth_ + 1;
  seed->shaderDirs = sceneShaderDirs_;
  seed->shaders = &shaders_;
  seed->policy = policy_;
  seed->options = options_;
  seed->cur = cur_;
  seed->cur.attrs = std::make_shared<Attributes>(*cur_.attrs);  // its own copy: later changes here do not reach it
  seed->coordSystems = coordSystems_;
  seed->lightHandles = lightHandles_;
  seed->decls = declarations();
  DelayedArchive d;
  d.path = path;
  d.loc = loc_;
  d.depth = procDepth_ + 1;
  // The object-space bound's corners, to camera space.
  Box3f cb;
  for (int k = 0; k < 8; ++k) {
    const V3d c(b[(k & 1) ? 1 : 0], b[(k & 2) ? 3 : 2], b[(k & 4) ? 5 : 4]);
    cb.extendBy(V3f(c * cur_.xform));
  }
  d.bound = cb;
  d.state = std::move(seed);
  scene_->requestCounts["Procedural"] += 1;
  scene_->delayed.push_back(std::move(d));
}

RiBuilder::ArchiveContents RiBuilder::readDelayedArchive(const DelayedArchive& a, Diagnostics& diag) {
  const Seed& seed = *static_cast<const Seed*>(a.state.get());
  RiBuilder b(seed, diag);
  RibParser parser(b);
  parser.parseArchive(a.path);
  if (b.stack_.size() != 1 || !b.stack_.back().barrier)
    diag.warn("unbalanced archive " + a.path, a.loc,
              "archive \"" + a.path + "\" leaves an AttributeBegin or TransformBegin open; closed at its end");
  ArchiveContents out;
  out.surfaces = std::move(b.scene_->surfaces);
  out.delayed = std::move(b.scene_->delayed);
  out.requestCounts = std::move(b.scene_->requestCounts);
  return out;
}

const TypeDecl* Ri::declaration(const std::string& name) const {
  auto it = decls_.find(name);
  return it == decls_.end() ? nullptr : &it->second;
}

void Ri::Declare(const std::string& name, const std::string& decl) {
  auto d = parseDeclaration(decl);
  if (!d || !d->name.empty()) throw SceneError(loc_, "bad declaration \"" + decl + "\" for \"" + name + "\"");
  decls_[name] = d->decl;
}

void RiBuilder::requireWorld(const char* what) {
  if (!inWorld_) throw SceneError(loc_, std::string(what) + " outside WorldBegin/WorldEnd");
}
void RiBuilder::requireOutsideWorld(const char* what) {
  if (inWorld_) {
    diag_.warn(std::string("option in world ") + what, loc_,
               std::string(what) + " inside WorldBegin/WorldEnd has no effect on this frame");
  }
}

// ---------------------------------------------------------------- options

void RiBuilder::Format(int xres, int yres, float pa) {
  requireOutsideWorld("Format");
  if (xres < 1 || yres < 1 || xres > Limits::kMaxResolution || yres > Limits::kMaxResolution)
    throw SceneError(loc_, "Format " + std::to_string(xres) + " " + std::to_string(yres) +
                               " is outside 1.." + std::to_string(Limits::kMaxResolution));
  options_.xres = xres;
  options_.yres = yres;
  options_.pixelAspect = (pa > 0 && finite(pa)) ? pa : 1.f;
}

void RiBuilder::FrameAspectRatio(float a) {
  if (!(a > 0) || !finite(a)) throw SceneError(loc_, "FrameAspectRatio must be positive");
  options_.frameAspect = a;
}

void RiBuilder::ScreenWindow(float l, float r, float b, float t) {
  if (!(l != r && b != t) || !finite(l) || !finite(r) || !finite(b) || !finite(t))
    throw SceneError(loc_, "ScreenWindow must have a non-empty area");
  options_.screenWindow = Box2f(V2f(l, b), V2f(r, t));
}

void RiBuilder::CropWindow(float x0, float x1, float y0, float y1) {
  auto c = [](float v) { return std::clamp(finite(v) ? v : 0.f, 0.f, 1.f); };
  options_.crop[0] = c(x0), options_.crop[1] = c(x1), options_.crop[2] = c(y0), options_.crop[3] = c(y1);
  options_.cropLoc = loc_;
}

void RiBuilder::Projection(const std::string& name, const ParamList& params) {
  requireOutsideWorld("Projection");
  if (name == "perspective") {
    options_.projection = Projection::Perspective;
    double fov = params.getFloat("fov", 90.0);
    if (!(fov > 0 && fov < 180)) throw SceneError(loc_, "perspective fov must be in (0, 180)");
    options_.fov = float(fov);
  } else if (name == "orthographic") {
    options_.projection = Projection::Orthographic;
  } else if (name == "fisheye") {
    // A REYES rasterizer projects straight edges to straight edges; a
    // fisheye does not, so it would need its own dicing and hider.
    throw SceneError(loc_, "Projection \"fisheye\" is not supported (perspective or orthographic)");
  } else {
    diag_.warn("unknown projection " + name, loc_, "unknown projection \"" + name + "\"; using orthographic");
    options_.projection = Projection::Orthographic;
  }
  // RISpec: the transformation current now becomes part of camera-to-screen
  // (after the projection): a Scale -1 1 1 mirrors the picture, a Translate
  // moves it in screen space. Only its screen x, y part means something to
  // a picture; a depth or perspective part is said and left out.
  const M44d& m = cur_.xform;
  const bool flat = m[0][2] == 0 && m[1][2] == 0 && m[2][0] == 0 && m[2][1] == 0 && m[2][2] == 1 && m[3][2] == 0 &&
                    m[0][3] == 0 && m[1][3] == 0 && m[2][3] == 0 && m[3][3] == 1;
  if (!flat)
    diag_.warn("screen transform depth", loc_,
               "the transformation before Projection changes depth or is a projection itself: only its screen x, y "
               "part is used");
  M44d screen;
  screen[0][0] = m[0][0], screen[0][1] = m[0][1], screen[1][0] = m[1][0], screen[1][1] = m[1][1];
  screen[3][0] = m[3][0] / (m[3][3] != 0 ? m[3][3] : 1), screen[3][1] = m[3][1] / (m[3][3] != 0 ? m[3][3] : 1);
  const double det = screen[0][0] * screen[1][1] - screen[0][1] * screen[1][0];
  if (!(std::abs(det) > 1e-12) || !std::isfinite(det) || !std::isfinite(screen[3][0]) || !std::isfinite(screen[3][1]))
    throw SceneError(loc_, "the transformation before Projection flattens the screen (its x, y part is singular)");
  options_.screenTransform = screen;
  cur_.xform = M44d();  // the current transform becomes the camera's from here
}

void RiBuilder::Clipping(float n, float f) {
  if (!(n > 0) || !(f > n)) throw SceneError(loc_, "Clipping needs 0 < near < far");
  options_.nearClip = std::max(n, 1e-7f);
  options_.farClip = f;
}

void RiBuilder::PixelSamples(float x, float y) {
  bool clamped = false;
  auto fix = [&](float v) {
    int n = finite(v) ? int(std::lround(std::clamp(v, -1e9f, 1e9f))) : 1;
    if (n < 1 || n > Limits::kMaxPixelSamples) clamped = true;
    return std::clamp(n, 1, Limits::kMaxPixelSamples);
  };
  options_.pixelSamplesX = fix(x);
  options_.pixelSamplesY = fix(y);
  // Said once for the request, with what it became.
  auto fmtNum = [](float v) {
    char b[32];
    std::snprintf(b, sizeof b, "%g", double(v));
    return std::string(b);
  };
  if (clamped)
    diag_.warn("PixelSamples range", loc_,
               "PixelSamples " + fmtNum(x) + " " + fmtNum(y) + " clamped to " + std::to_string(options_.pixelSamplesX) +
                   " " + std::to_string(options_.pixelSamplesY) + " (each 1.." +
                   std::to_string(Limits::kMaxPixelSamples) + ")");
}

void RiBuilder::PixelFilter(const std::string& name, float xw, float yw) {
  auto t = filterFromName(name);
  if (!t) {
    diag_.warn("unknown filter " + name, loc_, "unknown pixel filter \"" + name + "\"; using gaussian");
    t = FilterType::Gaussian;
  }
  if (!(xw > 0 && yw > 0 && xw <= 16 && yw <= 16)) throw SceneError(loc_, "PixelFilter widths must be in (0, 16]");
  options_.filter = FilterSpec{*t, xw, yw};
}

int RiBuilder::outputVariable(const std::string& mode) {
  // Declared inline ("varying color diffuse"), by Declare or DisplayChannel,
  // or one of the standard variables.
  AovSpec spec;
  auto inl = parseDeclaration(mode);
  static const std::pair<const char*, int> builtin[] = {{"N", 3}, {"Ng", 3}, {"P", 3}, {"dPdu", 3}, {"dPdv", 3},
                                                        {"Cs", 3}, {"Os", 3}, {"Ci", 3}, {"Oi", 3}, {"s", 1},
                                                        {"t", 1}, {"u", 1}, {"v", 1}, {"id", 1}};
  if (inl && !inl->name.empty()) {
    spec.name = inl->name;
    spec.comps = inl->decl.components();
    spec.color = inl->decl.type == PType::Color;
  } else if (const TypeDecl* decl = declaration(mode)) {
    spec.name = mode;
    spec.comps = decl->components();
    spec.color = decl->type == PType::Color;
  } else {
    for (auto& [n, c] : builtin)
      if (mode == n) spec.name = n, spec.comps = c, spec.color = mode[0] == 'C' || mode[0] == 'O';
  }
  // How a pixel is made of it: colours composite like Ci, ids take the
  // nearest surface, the rest the nearest opaque one, filtered; a
  // DisplayChannel's "filter" says otherwise.
  spec.rule = spec.color ? AovSpec::Rule::Composite : spec.name == "id" ? AovSpec::Rule::Nearest : AovSpec::Rule::Opaque;
  if (auto it = channelRules_.find(spec.name); it != channelRules_.end()) spec.rule = it->second;
  if (spec.name.empty() || (spec.comps != 1 && spec.comps != 3)) return -1;
  auto it = std::find_if(options_.aovs.begin(), options_.aovs.end(), [&](const AovSpec& a) { return a.name == spec.name; });
  if (it == options_.aovs.end()) {
    options_.aovs.push_back(spec);
    it = options_.aovs.end() - 1;
  }
  return int(it - options_.aovs.begin());
}

void RiBuilder::Display(const std::string& name, const std::string& type, const std::string& mode,
                        const ParamList& params) {
  spangle::Display d;
  bool add = !name.empty() && name[0] == '+';
  d.name = add ? name.substr(1) : name;
  d.type = type;
  d.mode = mode;
  d.loc = loc_;
  d.params = params;
  std::string pt = params.getString("type", "half");
  d.halfFloat = pt != "float";
  static const char* standardModes[] = {"rgb", "rgba", "rgbz", "rgbaz", "z", "a", "rgbza"};
  auto standard = [](const std::string& m) {
    return std::find(std::begin(standardModes), std::end(standardModes), m) != std::end(standardModes);
  };
  auto unknown = [&](const std::string& m) {
    diag_.warn("display mode " + m, loc_,
               "display mode \"" + m + "\" is neither rgb(a)(z) nor a declared output variable; " +
                   (m == mode ? "using rgba" : "left out"));
  };
  if (mode.find(',') != std::string::npos) {
    // PRMan's channel list ("rgba,diffuse,N", "Ci,a,z"): the image's own
    // channels and output variables in one file.
    bool rgb = false, a = false, z = false;
    std::stringstream ss(mode);
    for (std::string tok; std::getline(ss, tok, ',');) {
      tok.erase(0, tok.find_first_not_of(' '));
      tok.erase(tok.find_last_not_of(' ') + 1);
      if (tok.empty()) continue;
      if (tok == "Ci" || tok == "rgb") rgb = true;
      else if (standard(tok)) rgb |= tok.find("rgb") != std::string::npos, a |= tok.find('a') != std::string::npos,
                              z |= tok.find('z') != std::string::npos;
      else if (const int k = outputVariable(tok); k >= 0) d.extraAovs.push_back(k);
      else unknown(tok);
    }
    d.mode = std::string(rgb ? "rgb" : "") + (a ? "a" : "") + (z ? "z" : "");
    if (d.mode.empty() || d.mode == "a") {
      // No colour: the first variable is the display's own, the rest extra.
      if (!d.extraAovs.empty()) {
        d.aov = d.extraAovs.front();
        d.extraAovs.erase(d.extraAovs.begin());
        d.mode = options_.aovs[size_t(d.aov)].name;
      } else {
        d.mode = "rgba";
      }
    }
  } else if (!standard(mode)) {
    if (const int k = outputVariable(mode); k >= 0) {
      d.aov = k;
      d.mode = options_.aovs[size_t(k)].name;
    } else {
      unknown(mode);
      d.mode = "rgba";
    }
  }
  if (!add) options_.displays.clear();
  options_.displays.push_back(d);
  // Output variables only for displays that exist.
  std::vector<AovSpec> used;
  auto remap = [&](int& k) {
    AovSpec a = options_.aovs[size_t(k)];
    auto it = std::find_if(used.begin(), used.end(), [&](const AovSpec& x) { return x.name == a.name; });
    if (it == used.end()) used.push_back(a), it = used.end() - 1;
    k = int(it - used.begin());
  };
  for (auto& disp : options_.displays) {
    if (disp.aov >= 0) remap(disp.aov);
    for (int& k : disp.extraAovs) remap(k);
  }
  options_.aovs = used;
}

void RiBuilder::DisplayChannel(const std::string& channel, const ParamList& params) {
  // "varying color diffuse": declares the variable (for Display modes that
  // name it); "filter" "zmin"/"min"/"max" (PRMan's depth filters) takes the
  // nearest surface's value rather than a blend.
  auto inl = parseDeclaration(channel);
  if (!inl || inl->name.empty()) throw SceneError(loc_, "DisplayChannel \"" + channel + "\": not a declaration (\"varying color name\")");
  Declare(inl->name, channel.substr(0, channel.rfind(inl->name)));
  for (const Param& p : params.items()) {
    if (p.name == "filter" && !p.strs.empty()) {
      const std::string& f = p.strs[0];
      if (f == "zmin" || f == "min" || f == "max" || f == "zmax")
        channelRules_[inl->name] = AovSpec::Rule::Nearest;
      else if (f == "box" || f == "gaussian" || f == "triangle" || f == "catmull-rom" || f == "sinc")
        channelRules_[inl->name] = inl->decl.type == PType::Color ? AovSpec::Rule::Composite : AovSpec::Rule::Opaque;
      else
        diag_.warn("channel filter " + f, p.loc, "DisplayChannel filter \"" + f + "\" is not known; the pixel filter is used");
      continue;
    }
    diag_.warn("DisplayChannel " + p.name, p.loc, "DisplayChannel \"" + p.name + "\" is not supported; ignored");
  }
}

void RiBuilder::Option(const std::string& name, const ParamList& params) {
  for (const Param& p : params.items()) {
    bool used = false;
    if (name == "user") {
      auto& items = options_.user.items();
      items.erase(std::remove_if(items.begin(), items.end(), [&](const Param& q) { return q.name == p.name; }),
                  items.end());
      items.push_back(p);
      used = true;
    } else if (name == "limits") {
      if (p.name == "gridsize" && !p.nums.empty()) {
        options_.limits.gridSize = std::clamp(int(p.nums[0]), 1, 1 << 16);
        used = true;
      } else if (p.name == "bucketsize" && !p.nums.empty()) {
        options_.limits.bucketSize = std::clamp(int(p.nums[0]), 1, 1024);
        used = true;
      } else if (p.name == "eyesplits" && !p.nums.empty()) {
        options_.limits.eyeSplits = std::clamp(int(p.nums[0]), 0, 32);
        used = true;
      } else if (p.name == "othreshold" && !p.nums.empty()) {
        options_.limits.opacityThreshold = float(std::clamp(p.nums[0], 0.0, 1.0));
        used = true;
      }
    } else if (name == "searchpath") {
      searchPath(p);
      used = true;
    } else if (name == "texture" && p.name == "missing") {
      used = true;  // handled by the CLI's --missing-textures
    } else if (name == "texture" && p.name == "colorspace" && p.strs.size() == 1) {
      options_.textureColorSpace = p.strs[0];
      used = true;
    } else if (name == "render" && p.name == "seed" && !p.nums.empty()) {
      options_.seed = uint32_t(int64_t(p.nums[0]));
      used = true;
    } else if (name == "hider" && p.name == "jitter" && !p.nums.empty()) {
      options_.jitter = p.nums[0] != 0;
      used = true;
    } else if (name == "shadow" && p.name == "bias" && !p.nums.empty() && std::isfinite(p.nums[0])) {
      options_.shadowBias = float(p.nums[0]);
      used = true;
    } else if (name == "statistics" && p.name == "endofframe" && !p.nums.empty()) {
      options_.statsEndOfFrame = std::clamp(int(p.nums[0]), 0, 3);
      used = true;
    }
    if (!used)
      diag_.warn("unknown option " + name + "." + p.name, p.loc,
                 "Option \"" + name + "\" \"" + p.name + "\" is not supported; ignored");
  }
}

void RiBuilder::searchPath(const Param& p) {
  if (p.strs.size() != 1) {
    diag_.warn("searchpath type", p.loc, "Option \"searchpath\" \"" + p.name + "\" expects one string; ignored");
    return;
  }
  // Colon-separated; "&" stands for the current path, "@" for the default
  // places (always searched anyway); a relative folder is the file's that
  // set the option (rendered from anywhere, the scene finds its own).
  namespace fs = std::filesystem;
  std::vector<std::string> dirs;
  std::string item;
  std::stringstream ss(p.strs[0]);
  bool keepOld = false;
  const fs::path base = p.loc.file.empty() ? fs::path() : fs::path(p.loc.file).parent_path();
  while (std::getline(ss, item, ':')) {
    if (item == "&") keepOld = true;
    else if (item == "@") continue;
    else if (!item.empty()) dirs.push_back(fs::path(item).is_relative() ? (base / item).lexically_normal().string() : item);
  }
  if (p.name == "texture") {
    if (!keepOld) options_.textureSearchPath.clear();
    options_.textureSearchPath.insert(options_.textureSearchPath.end(), dirs.begin(), dirs.end());
  } else if (p.name == "archive") {
    if (!keepOld) archiveSearchPath_.clear();
    archiveSearchPath_.insert(archiveSearchPath_.end(), dirs.begin(), dirs.end());
  } else if (p.name == "shader" || p.name == "display" || p.name == "procedural") {
    // RSL sources may come from where the scene says: they cannot do what
    // native code can. Plugins only with the user's leave.
    if (p.name == "shader") {
      if (!keepOld) sceneShaderDirs_.clear();
      for (const std::string& d : dirs) {
        sceneShaderDirs_.push_back(d);
      }
    }
    bool plugins = p.name != "shader";
    if (!plugins)
      for (const std::string& d : dirs) {
        std::error_code ec;
        for (auto it = std::filesystem::directory_iterator(d, ec); !ec && it != std::filesystem::directory_iterator();
             it.increment(ec))
          plugins |= it->path().extension() == ".so";
      }
    if (!plugins) return;
    if (!policy_.allowScenePluginPaths) {
      diag_.warn("scene plugin path", p.loc,
                 "Option \"searchpath\" \"" + p.name +
                     "\" ignored: a scene file cannot add plugin directories unless the user passes "
                     "--allow-scene-plugin-paths");
      return;
    }
    shaders_.addDirectories(dirs);
  } else {
    diag_.warn("searchpath " + p.name, p.loc, "Option \"searchpath\" \"" + p.name + "\" is not supported; ignored");
  }
}

void RiBuilder::Hider(const std::string& name, const ParamList& params) {
  if (name != "hidden" && name != "null")
    diag_.warn("unknown hider " + name, loc_, "unknown hider \"" + name + "\"; using \"hidden\"");
  options_.hider = name == "null" ? "null" : "hidden";
  if (auto* j = params.find("jitter"); j && !j->nums.empty()) options_.jitter = j->nums[0] != 0;
  if (auto* sd = params.find("seed"); sd && !sd->nums.empty() && std::isfinite(sd->nums[0]))
    options_.seed = uint32_t(int64_t(sd->nums[0]) & 0xffffffff);
  if (auto* df = params.find("depthfilter"); df && !df->strs.empty()) {
    const std::string& f = df->strs[0];
    using DF = Options::DepthFilter;
    bool known = false;
    for (DF k : {DF::Min, DF::Max, DF::Average, DF::Midpoint})
      if (f == Options::depthFilterName(k)) options_.depthFilter = k, known = true;
    if (!known)
      diag_.warn("depthfilter " + f, df->loc,
                 "unknown depthfilter \"" + f + "\" (min, max, average or midpoint); using min");
  }
}

// -------------------------------------------------------------- structure

void RiBuilder::FrameBegin(int frame) {
  if (inFrame_) throw SceneError(loc_, "FrameBegin inside a frame");
  if (inWorld_) throw SceneError(loc_, "FrameBegin inside WorldBegin/WorldEnd");
  inFrame_ = true;
  savedOptions_.push_back(options_);
  savedImagers_.push_back(imager_);
  stack_.push_back(cur_);
  stack_.back().barrier = true;
  options_.frame = frame;
}

void RiBuilder::FrameEnd() {
  if (!inFrame_) throw SceneError(loc_, "FrameEnd without FrameBegin");
  requireNoMotion("FrameEnd");
  if (inWorld_) throw SceneError(loc_, "FrameEnd before WorldEnd");
  if (stack_.empty() || !stack_.back().barrier)
    throw SceneError(loc_, "FrameEnd inside an unclosed AttributeBegin or TransformBegin");
  inFrame_ = false;
  options_ = savedOptions_.back();
  savedOptions_.pop_back();
  imager_ = savedImagers_.back();
  savedImagers_.pop_back();
  cur_ = stack_.back();
  stack_.pop_back();
}

void RiBuilder::WorldBegin() {
  if (inWorld_) throw SceneError(loc_, "WorldBegin inside WorldBegin/WorldEnd");
  requireNoMotion("WorldBegin");
  inWorld_ = true;
  options_.worldToCamera = cur_.xform;
  scene_ = std::make_unique<Scene>();
  scene_->worldLoc = loc_;
  stack_.push_back(cur_);
  stack_.back().barrier = true;
  ParamList none;
  scene_->defaultSurface = bindShader(*shaders_.find("defaultsurface", PluginKind::Surface), none, M44d(), loc_, diag_);
  scene_->imager = imager_;
}

void RiBuilder::WorldEnd() {
  if (!inWorld_) throw SceneError(loc_, "WorldEnd without WorldBegin");
  requireNoMotion("WorldEnd");
  if (!solids_.empty()) throw SceneError(loc_, "WorldEnd inside the SolidBegin at " + solidLoc_.str());
  if (stack_.empty() || !stack_.back().barrier)
    throw SceneError(loc_, "WorldEnd inside an unclosed AttributeBegin or TransformBegin");
  inWorld_ = false;
  cur_ = stack_.back();
  stack_.pop_back();
  scene_->options = options_;
  options_.csg.clear();  // solids are the world's
  std::unique_ptr<Scene> s = std::move(scene_);
  ++framesDone_;
  if (onFrame_) onFrame_(*s);
}

void RiBuilder::AttributeBegin() {
  stack_.push_back(cur_);
  stack_.back().transformOnly = false;
  stack_.back().barrier = false;
}

void RiBuilder::AttributeEnd() {
  if (stack_.empty() || stack_.back().barrier)
    throw SceneError(loc_, "AttributeEnd without AttributeBegin");
  if (stack_.back().transformOnly)
    throw SceneError(loc_, "AttributeEnd closes a TransformBegin");
  cur_ = stack_.back();
  stack_.pop_back();
}

void RiBuilder::TransformBegin() {
  State s = cur_;
  s.transformOnly = true;
  s.barrier = false;
  stack_.push_back(s);
}

void RiBuilder::TransformEnd() {
  if (stack_.empty() || !stack_.back().transformOnly)
    throw SceneError(loc_, "TransformEnd without TransformBegin");
  cur_.xform = stack_.back().xform;
  stack_.pop_back();
}

void RiBuilder::finish() {
  requireNoMotion("the end of input");
  if (inWorld_) throw SceneError(loc_, "end of input inside WorldBegin (missing WorldEnd)");
  if (inFrame_) throw SceneError(loc_, "end of input inside FrameBegin (missing FrameEnd)");
}

// ------------------------------------------------------------- transforms

void RiBuilder::transformOp(const std::function<M44d(const M44d&)>& f) {
  if (inMotion_) {
    const size_t k = motionX_.size();
    if (k >= motionTimes_.size())
      throw SceneError(loc_, "MotionBegin with " + std::to_string(motionTimes_.size()) +
                                 " times has more transforms than times");
    const M44d& base =
        motionBase_.xformT.size() == motionTimes_.size() ? motionBase_.xformT[k] : motionBase_.xform;
    motionX_.push_back(f(base));
    cur_.xform = motionX_.front();
    return;
  }
  cur_.xform = f(cur_.xform);
  for (M44d& m : cur_.xformT) m = f(m);
}

void RiBuilder::Shutter(double open, double close) {
  options_.shutterOpen = open;
  options_.shutterClose = close;
}

void RiBuilder::DepthOfField(double fstop, double focalLength, double focalDistance) {
  options_.fstop = fstop;
  options_.focalLength = focalLength;
  options_.focalDistance = focalDistance;
}

void RiBuilder::requireNoMotion(const char* request) const {
  if (inMotion_)
    throw SceneError(loc_, std::string(request) + " inside the MotionBegin at " + motionBeginLoc_.str() +
                               " (missing MotionEnd)");
}

void RiBuilder::MotionBegin(const std::vector<double>& times) {
  if (inMotion_) throw SceneError(loc_, "MotionBegin inside MotionBegin (missing MotionEnd)");
  inMotion_ = true;
  motionBeginLoc_ = loc_;
  motionTimes_ = times;
  motionBase_ = cur_;
  motionX_.clear();
  motionPrims_ = 0;
}

void RiBuilder::MotionEnd() {
  if (!inMotion_) throw SceneError(loc_, "MotionEnd without MotionBegin");
  inMotion_ = false;
  if (motionPrims_ > 0 && size_t(motionPrims_) != motionTimes_.size())
    throw SceneError(loc_, "MotionBegin with " + std::to_string(motionTimes_.size()) + " times has " +
                               std::to_string(motionPrims_) + " primitive" + (motionPrims_ > 1 ? "s" : ""));
  if (motionPrims_ > 1) {
    if (size_t(motionPrims_) != motionTimes_.size())
      throw SceneError(loc_, "MotionBegin with " + std::to_string(motionTimes_.size()) + " times has " +
                                 std::to_string(motionPrims_) + " primitives");
    if (options_.motionBlur()) {
      const double o = options_.shutterOpen, c = options_.shutterClose;
      for (size_t i = 0; i < motionFirst_.size(); ++i) {
        auto m = std::make_shared<SurfaceMotion>();
        const SurfaceMotion* rigid = motionFirst_[i]->motion();  // a transform motion of the block around it
        for (size_t k = 0; k < motionTimes_.size(); ++k) {
          m->times.push_back(float(std::clamp((motionTimes_[k] - o) / (c - o), -1e6, 1e6)));
          m->deltas.push_back(rigid && rigid->deltas.size() == motionTimes_.size() ? rigid->deltas[k] : M44d());
        }
        m->shapes.push_back(nullptr);
        for (auto& sh : motionShapes_[i]) m->shapes.push_back(sh);
        motionFirst_[i]->setMotion(std::move(m));
      }
    }
  }
  motionFirst_.clear();
  motionShapes_.clear();
  if (motionX_.empty()) return;  // primitives only (deformation), or nothing
  if (motionX_.size() != motionTimes_.size())
    throw SceneError(loc_, "MotionBegin with " + std::to_string(motionTimes_.size()) + " times has " +
                               std::to_string(motionX_.size()) + " transforms");
  cur_.xform = motionX_.front();
  bool moves = false;
  for (const M44d& m : motionX_) moves |= m != motionX_.front();
  if (!inWorld_) {
    // Camera motion: the camera transform at each time; the frame uses the
    // first, and every surface moves by the camera's motion.
    cur_.xformT.clear();
    if (moves) options_.cameraMotion = motionX_, options_.cameraTimes = motionTimes_;
    else options_.cameraMotion.clear(), options_.cameraTimes.clear();
    return;
  }
  if (moves) {
    cur_.xformT = motionX_;
    cur_.timesT = motionTimes_;
  } else {
    cur_.xformT.clear();
  }
}

void RiBuilder::Identity() {
  const M44d base = inWorld_ ? options_.worldToCamera : M44d();
  transformOp([&](const M44d&) { return base; });
}

void RiBuilder::Transform(const double m[16]) {
  for (int i = 0; i < 16; ++i)
    if (!finite(m[i])) throw SceneError(loc_, "Transform has a non-finite element");
  const M44d t = inWorld_ ? matrixFrom(m) * options_.worldToCamera : matrixFrom(m);
  transformOp([&](const M44d&) { return t; });
}

void RiBuilder::ConcatTransform(const double m[16]) {
  for (int i = 0; i < 16; ++i)
    if (!finite(m[i])) throw SceneError(loc_, "ConcatTransform has a non-finite element");
  const M44d t = matrixFrom(m);
  transformOp([&](const M44d& x) { return t * x; });
}

void RiBuilder::Translate(double x, double y, double z) {
  if (!finite(x) || !finite(y) || !finite(z)) throw SceneError(loc_, "Translate needs finite values");
  M44d t;
  t.setTranslation(V3d(x, y, z));
  transformOp([&](const M44d& m) { return t * m; });
}

void RiBuilder::Rotate(double angle, double x, double y, double z) {
  V3d axis(x, y, z);
  if (!finite(angle) || !(axis.length2() > 0) || !finite(axis.length2()))
    throw SceneError(loc_, "Rotate needs a finite angle and a non-zero axis");
  M44d r;
  r.setAxisAngle(axis.normalized(), radians(angle));
  transformOp([&](const M44d& m) { return r * m; });
}

void RiBuilder::Scale(double x, double y, double z) {
  if (!finite(x) || !finite(y) || !finite(z)) throw SceneError(loc_, "Scale needs finite values");
  M44d sc;
  sc.setScale(V3d(x, y, z));
  transformOp([&](const M44d& m) { return sc * m; });
}

void RiBuilder::Perspective(double) {
  diag_.warn("Perspective", loc_, "Perspective as a transform is not supported; use Projection; ignored");
}

void RiBuilder::CoordinateSystem(const std::string& name) { coordSystems_[name] = cur_.xform; }

void RiBuilder::CoordSysTransform(const std::string& name) {
  M44d t;
  if (name == "world") {
    t = options_.worldToCamera;
  } else if (name == "camera") {
    t = M44d();
  } else {
    auto it = coordSystems_.find(name);
    if (it == coordSystems_.end()) throw SceneError(loc_, "unknown coordinate system \"" + name + "\"");
    t = it->second;
  }
  transformOp([&](const M44d&) { return t; });
}

// ------------------------------------------------------------- attributes

Attributes& RiBuilder::mutAttrs() {
  if (cur_.attrs.use_count() > 1) cur_.attrs = std::make_shared<Attributes>(*cur_.attrs);
  return *cur_.attrs;
}

std::shared_ptr<const Attributes> RiBuilder::sharedAttrs() {
  if (policy_.forceShadingRate > 0.f && cur_.attrs->shadingRate != policy_.forceShadingRate)
    mutAttrs().shadingRate = policy_.forceShadingRate;
  return cur_.attrs;
}

void RiBuilder::Attribute(const std::string& name, const ParamList& params) {
  // The bound's space: "coordinatesystem" (object, shader, current, world,
  // camera or a named one), the current space if absent.
  M44d boundSpace = cur_.xform;
  if (name == "displacementbound")
    if (const Param* cs = params.find("coordinatesystem"); cs && !cs->strs.empty()) {
      const std::string& n = cs->strs[0];
      if (n == "object" || n == "shader" || n == "current") boundSpace = cur_.xform;
      else if (n == "world") boundSpace = options_.worldToCamera;
      else if (n == "camera") boundSpace = M44d();
      else if (auto it = coordSystems_.find(n); it != coordSystems_.end()) boundSpace = it->second;
      else throw SceneError(cs->loc, "displacementbound: unknown coordinate system \"" + n + "\"");
    }
  for (const Param& p : params.items()) {
    bool used = false;
    if (name == "user") {
      // Values for shaders: attribute("user:name") reads them.
      auto user = std::make_shared<ParamList>(cur_.attrs->user ? *cur_.attrs->user : ParamList());
      auto& items = user->items();
      items.erase(std::remove_if(items.begin(), items.end(), [&](const Param& q) { return q.name == p.name; }),
                  items.end());
      items.push_back(p);
      mutAttrs().user = std::move(user);
      used = true;
    } else if (name == "displacementbound" && p.name == "coordinatesystem") {
      used = true;  // the space of the bound, read above
    } else if (name == "displacementbound" && p.name == "sphere" && !p.nums.empty()) {
      // A sphere of that radius in its space: in camera space, the largest
      // stretch of the transform (a non-uniform scale stretches it most along
      // one axis; the cube root of the determinant would under-bound).
      mutAttrs().displacementBound = float(std::abs(p.nums[0]) * maxStretch(boundSpace));
      used = true;
    } else if (name == "identifier" && p.name == "name" && !p.strs.empty()) {
      mutAttrs().name = p.strs[0];
      used = true;
    } else if (name == "identifier" || (name == "dice" && p.name == "binary")) {
      // Ignored on purpose (README): other identifiers are names for other
      // tools, and spangle's dicer chooses its own rates (binary dicing
      // would change grid shapes, not the picture).
      used = true;
    } else if (name == "light" && p.name == "shadows" && !p.strs.empty()) {
      // BMRT's and Aqsis's ray-traced shadows for the lights that follow.
      // Off is what spangle does anyway; on asks for ray tracing, which
      // spangle does not do (shadow maps do: README).
      if (p.strs[0] == "on")
        diag_.warn("ray-traced shadows", p.loc,
                   "Attribute \"light\" \"shadows\" \"on\" asks for ray-traced shadows, which spangle does not "
                   "trace: the lights cast none (use shadow maps: shadowspot, shadowdistant)");
      used = true;
    }
    if (!used)
      diag_.warn("unknown attribute " + name + "." + p.name, p.loc,
                 "Attribute \"" + name + "\" \"" + p.name + "\" is not supported; ignored");
  }
}

void RiBuilder::Color(const C3f& c) { mutAttrs().Cs = c; }
void RiBuilder::Opacity(const C3f& o) {
  mutAttrs().Os = C3f(std::clamp(o.x, 0.f, 1.f), std::clamp(o.y, 0.f, 1.f), std::clamp(o.z, 0.f, 1.f));
}

void RiBuilder::GeometricApproximation(const std::string& type, double value) {
  // "flatness" (the largest distance, in pixels, of the approximation from
  // the surface): micropolygon edges already stay within 1/128 pixel of the
  // surface, so any flatness down to that is met. Finer asks are warned.
  if (type == "flatness") {
    if (value < 1.0 / 128)
      diag_.warn("flatness", loc_, "GeometricApproximation \"flatness\" below 1/128 pixel is not met (1/128 is)");
    return;
  }
  diag_.warn("GeometricApproximation " + type, loc_,
             "GeometricApproximation \"" + type + "\" is not known (flatness is); ignored");
  (void)value;
}

void RiBuilder::ShadingRate(float r) {
  constexpr float kMin = 1.f / 64.f;
  if (!(r >= kMin) || !finite(r)) {
    diag_.warn("ShadingRate range", loc_, "ShadingRate below 1/64 clamped (bounds micropolygons per pixel)");
    r = (finite(r) && r > kMin) ? r : kMin;
  }
  mutAttrs().shadingRate = std::min(r, 1e6f);
}

void RiBuilder::ShadingInterpolation(const std::string& type) {
  if (type != "smooth" && type != "constant")
    diag_.warn("ShadingInterpolation " + type, loc_, "unknown ShadingInterpolation \"" + type + "\"; ignored");
  else
    mutAttrs().smoothShading = type == "smooth";
}

void RiBuilder::Sides(int n) {
  if (n != 1 && n != 2) throw SceneError(loc_, "Sides must be 1 or 2");
  mutAttrs().sides = n;
}

void RiBuilder::Orientation(const std::string& o) {
  // "outside"/"inside" are relative to the current space's handedness;
  // "lh"/"rh" are absolute: the current space is left-handed (like camera
  // space) where its transform keeps orientation.
  const bool currentLeft = det3(cur_.xform) >= 0;
  if (o == "outside") mutAttrs().orientationInside = false;
  else if (o == "inside") mutAttrs().orientationInside = true;
  else if (o == "lh") mutAttrs().orientationInside = !currentLeft;
  else if (o == "rh") mutAttrs().orientationInside = currentLeft;
  else throw SceneError(loc_, "unknown Orientation \"" + o + "\" (outside, inside, lh or rh)");
}

void RiBuilder::ReverseOrientation() { mutAttrs().orientationInside = !cur_.attrs->orientationInside; }

void RiBuilder::Matte(bool on) { mutAttrs().matte = on; }

const PluginDesc* RiBuilder::lookup(const std::string& name, PluginKind kind, const char* fallback) {
  const PluginDesc* d = shaders_.find(name, kind, loc_);
  if (d) return d;
  // Not a plugin: the scene's own RSL, compiled (or taken from the cache).
  rsl::ShaderSearch search;
  namespace fs = std::filesystem;
  if (!loc_.file.empty()) search.dirs.push_back(fs::path(loc_.file).parent_path().string());
  search.compiledAllowed.assign(search.dirs.size(), false);
  for (const std::string& dir : policy_.shaderPath) search.dirs.push_back(dir), search.compiledAllowed.push_back(true);
  for (const std::string& dir : sceneShaderDirs_) search.dirs.push_back(dir), search.compiledAllowed.push_back(false);
  search.cache = policy_.shaderCache;
  std::string rslSearched;
  if ((d = rsl::findShader(name, kind, search, &rslSearched))) return d;
  std::string msg = std::string(kindName(kind)) + " shader \"" + name + "\" not found (searched: " +
                    shaders_.searched(name) + (rslSearched.empty() ? "" : ", " + rslSearched) + ")";
  if (policy_.missingShadersAreErrors) throw SceneError(loc_, msg + "; pass --missing-shaders warn to go on without it");
  diag_.warn(std::string("missing ") + kindName(kind) + " " + name, loc_, msg + "; " + fallback);
  return nullptr;
}

void RiBuilder::Surface(const std::string& name, const ParamList& params) {
  if (scene_) scene_->shadersNamed.insert("surface " + name);
  const PluginDesc* d = lookup(name, PluginKind::Surface, "using defaultsurface");
  if (!d) {
    mutAttrs().surface = nullptr;
    return;
  }
  mutAttrs().surface = bindShader(*d, params, cur_.xform, loc_, diag_);
}

void RiBuilder::Displacement(const std::string& name, const ParamList& params) {
  if (scene_) scene_->shadersNamed.insert("displacement " + name);
  const PluginDesc* d = lookup(name, PluginKind::Displacement, "no displacement");
  if (!d) {
    mutAttrs().displacement = nullptr;
    return;
  }
  mutAttrs().displacement = bindShader(*d, params, cur_.xform, loc_, diag_);
}

void RiBuilder::Atmosphere(const std::string& name, const ParamList& params) {
  if (scene_) scene_->shadersNamed.insert("volume " + name);
  const PluginDesc* d = name.empty() || name == "null" ? nullptr : lookup(name, PluginKind::Volume, "no atmosphere");
  mutAttrs().atmosphere = d ? bindShader(*d, params, cur_.xform, loc_, diag_) : nullptr;
}

void RiBuilder::SolidBegin(const std::string& op) {
  requireWorld("SolidBegin");
  using Op = CsgNode::Op;
  CsgNode n;
  if (op == "primitive") n.op = Op::Primitive;
  else if (op == "union") n.op = Op::Union;
  else if (op == "intersection") n.op = Op::Intersection;
  else if (op == "difference") n.op = Op::Difference;
  else throw SceneError(loc_, "SolidBegin \"" + op + "\": not primitive, union, intersection or difference");
  std::vector<CsgNode>& csg = options_.csg;
  // The resolve walks the tree per sample: a bound on its depth bounds
  // that walk (a scene nesting 10^5 levels crashed it).
  if (solids_.size() >= size_t(kMaxSolidDepth))
    throw SceneError(loc_, "SolidBegin nested deeper than " + std::to_string(kMaxSolidDepth) + " levels (the first at " +
                               solidLoc_.str() + ")");
  if (!solids_.empty() && csg[size_t(solids_.back())].op == Op::Primitive)
    throw SceneError(loc_, "SolidBegin inside a SolidBegin \"primitive\" (a primitive solid holds surfaces only)");
  const int id = int(csg.size());
  n.root = solids_.empty() ? id : csg[size_t(solids_.front())].root;
  csg.push_back(n);
  if (!solids_.empty()) csg[size_t(solids_.back())].kids.push_back(id);
  else solidLoc_ = loc_;
  solids_.push_back(id);
  // A solid block keeps its attributes and transform to itself.
  AttributeBegin();
  mutAttrs().solid = n.op == Op::Primitive ? id : -1;
}

void RiBuilder::SolidEnd() {
  if (solids_.empty()) throw SceneError(loc_, "SolidEnd without SolidBegin");
  AttributeEnd();
  const int id = solids_.back();
  solids_.pop_back();
  const CsgNode& n = options_.csg[size_t(id)];
  if (n.op != CsgNode::Op::Primitive && n.kids.empty())
    diag_.warn("empty solid", loc_, "a SolidBegin block with no solids in it: it is empty");
}

void RiBuilder::Imager(const std::string& name, const ParamList& params) {
  requireOutsideWorld("Imager");
  const PluginDesc* d = name.empty() || name == "null" ? nullptr : lookup(name, PluginKind::Imager, "no imager");
  imager_ = d ? bindShader(*d, params, cur_.xform, loc_, diag_) : nullptr;
}

void RiBuilder::LightSource(const std::string& name, const std::string& handle, const ParamList& params) {
  if (scene_) scene_->shadersNamed.insert("light " + name);
  const PluginDesc* d = lookup(name, PluginKind::Light, "the light is skipped");
  if (!d) return;
  auto inst = bindShader(*d, params, cur_.xform, loc_, diag_);
  lightHandles_[handle] = inst;
  mutAttrs().lights.push_back(inst);
}

void RiBuilder::Illuminate(const std::string& handle, bool on) {
  auto it = lightHandles_.find(handle);
  if (it == lightHandles_.end()) {
    diag_.warn("unknown light handle " + handle, loc_, "Illuminate: no light \"" + handle + "\"; ignored");
    return;
  }
  auto& lights = mutAttrs().lights;
  auto pos = std::find(lights.begin(), lights.end(), it->second);
  if (on && pos == lights.end()) lights.push_back(it->second);
  if (!on && pos != lights.end()) lights.erase(pos);
}

// --------------------------------------------------------------- geometry

bool RiBuilder::flipNormals() const { return cur_.attrs->orientationInside != (det3(cur_.xform) < 0); }

void RiBuilder::addSurfaces(std::vector<std::unique_ptr<spangle::Surface>>&& s, const char* request) {
  if (cur_.lodWeight <= 0) return;  // outside this level's DetailRange
  if (inMotion_ && motionPrims_++ > 0) {
    // The same primitive at a later time: its shapes deform the first's.
    bool same = request == motionRequest_ && s.size() == motionFirst_.size();
    for (size_t i = 0; same && i < s.size(); ++i)
      same = std::string(s[i]->typeName()) == motionFirst_[i]->typeName();
    if (!same)
      throw SceneError(loc_, std::string("the primitives of a motion block must be one primitive with the same "
                                         "topology at each time: ") +
                                 request + " does not match the " + motionRequest_ + " at " + motionLoc_.str());
    for (size_t i = 0; i < s.size(); ++i) motionShapes_[i].push_back(std::shared_ptr<const spangle::Surface>(std::move(s[i])));
    return;
  }
  if (inMotion_) {
    motionRequest_ = request;
    motionLoc_ = loc_;
    motionFirst_.clear();
    motionShapes_.assign(s.size(), {});
    for (auto& x : s) motionFirst_.push_back(x.get());
  }
  scene_->requestCounts[request] += 1;
  if (!solids_.empty() && cur_.attrs->solid < 0)
    diag_.warn("geometry outside a primitive solid", loc_,
               std::string(request) + " inside a SolidBegin operation but outside any SolidBegin \"primitive\" is "
                                      "no part of the solid: drawn as a plain surface");
  std::shared_ptr<const SurfaceMotion> motion;
  const std::vector<M44d>& camX_ = options_.cameraMotion;
  const std::vector<double>& camT_ = options_.cameraTimes;
  if ((!cur_.xformT.empty() || !camX_.empty()) && options_.motionBlur()) {
    // Camera-space positions at each time: P * inverse(X0) * Xk, Xk the
    // object's transform at time k (to the world at the first camera) then
    // the camera's motion; times as fractions of the shutter. Where both
    // move with different times, the camera's are used and the object's
    // transform is taken at its first time (said once).
    const bool cam = !camX_.empty();
    const std::vector<double>& times = cam ? camT_ : cur_.timesT;
    if (cam && !cur_.xformT.empty() && cur_.xformT.size() != camT_.size())
      diag_.warn("motion times differ", loc_,
                 "object and camera motion have different numbers of times; the object's first transform is used");
    const M44d camInv0 = cam ? camX_.front().inverse() : M44d();
    auto X = [&](size_t k) {
      const M44d obj = cur_.xformT.size() == times.size() ? cur_.xformT[k] : cur_.xform;
      return cam ? obj * camInv0 * camX_[k] : obj;
    };
    auto m = std::make_shared<SurfaceMotion>();
    const M44d inv0 = X(0).inverse();
    const double o = options_.shutterOpen, c = options_.shutterClose;
    for (size_t k = 0; k < times.size(); ++k) {
      m->times.push_back(float(std::clamp((times[k] - o) / (c - o), -1e6, 1e6)));
      m->deltas.push_back(inv0 * X(k));
    }
    motion = std::move(m);
  }
  // Object space for shaders: one per distinct transform, shared.
  if (!objectSpace_ || objectSpaceOf_ != cur_.xform) {
    objectSpace_ = std::make_shared<const SpaceXform>(cur_.xform);
    objectSpaceOf_ = cur_.xform;
  }
  for (auto& x : s) {
    if (motion) x->setMotion(motion);
    x->setObjectSpace(objectSpace_);
    scene_->surfaces.push_back(std::move(x));
  }
}

void RiBuilder::Quadric(const QuadricParams& q, const char* request, const ParamList& params) {
  requireWorld(request);
  for (double a : q.a)
    if (!finite(a)) throw SceneError(loc_, std::string(request) + " needs finite arguments");
  std::vector<std::unique_ptr<spangle::Surface>> v;
  v.push_back(std::make_unique<spangle::Quadric>(q, cur_.xform, sharedAttrs(), flipNormals()));
  // Primitive variables: constant/uniform (one value) or varying/vertex
  // (four, at the parametric corners), bound to shader parameters by name.
  for (const Param& p : params.items()) {
    int comps = p.decl ? p.decl->components() : 0;
    bool ok = p.decl && !p.decl->isString() && p.decl->arraySize == 1 && (comps == 1 || comps == 3);
    size_t per = (p.decl && (p.decl->cls == PClass::Varying || p.decl->cls == PClass::Vertex ||
                             p.decl->cls == PClass::FaceVarying))
                     ? 4
                     : 1;
    if (!ok || p.nums.size() != per * size_t(comps)) {
      diag_.warn(std::string("quadric primvar ") + p.name, p.loc,
                 std::string("primitive variable \"") + p.name + "\" on " + request +
                     " needs a float or triple declaration and 1 (uniform) or 4 (varying) values; ignored");
      continue;
    }
    CornerVar cv;
    cv.name = p.name;
    cv.comps = comps;
    for (int k = 0; k < 4; ++k)
      for (int c = 0; c < comps; ++c) cv.corner[k][c] = float(p.nums[(per == 4 ? size_t(k) * size_t(comps) : 0) + size_t(c)]);
    if (p.name == "Cs" || p.name == "Os") {
      diag_.warn(std::string("quadric primvar ") + p.name, p.loc,
                 "\"" + p.name + "\" on quadrics: use Color/Opacity; ignored");
      continue;
    }
    v.back()->vars().push_back(cv);
  }
  addSurfaces(std::move(v), request);
}

void RiBuilder::Polygon(const ParamList& params) {
  requireWorld("Polygon");
  const Param* P = params.find("P");
  if (!P) throw SceneError(loc_, "Polygon has no \"P\"");
  PolygonMesh m;
  int n = int(P->nums.size() / 3);
  m.loopsPerFace = {1};
  m.vertsPerLoop = {n};
  m.indices.resize(size_t(n));
  std::iota(m.indices.begin(), m.indices.end(), 0);
  m.params = params;
  std::vector<std::unique_ptr<spangle::Surface>> v;
  makePolygons(m, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, v);
  addSurfaces(std::move(v), "Polygon");
}

namespace {

PatchBasis basisOf(const double* m, int step);

/// How a transform scales lengths (the cube root of its volume scale): for
/// widths given in object space.
double lengthScale(const M44d& m) {
  const double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                     m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                     m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  return std::cbrt(std::abs(det));
}

/// Per-vertex widths: "width" (varying), else "constantwidth", else 1.
std::vector<double> widthsOf(const ParamList& params, size_t n, const FileLoc& loc, const char* what) {
  if (const Param* w = params.find("width")) {
    if (w->nums.size() != n)
      throw SceneError(loc, std::string(what) + ": \"width\" has " + std::to_string(w->nums.size()) +
                                " values for " + std::to_string(n));
    return w->nums;
  }
  if (const Param* c = params.find("constantwidth"); c && !c->nums.empty()) return std::vector<double>(n, c->nums[0]);
  return std::vector<double>(n, 1.0);
}

}  // namespace

void RiBuilder::Detail(const double b[6]) {
  requireWorld("Detail");
  cur_.detail = detailOf(b) * options_.relativeDetail;
}

double RiBuilder::detailOf(const double b[6]) {
  // The raster area of the bound's projection (as RISpec defines detail).
  const Camera cam(options_);
  Imath::Box2d r;
  bool behind = false;
  for (int k = 0; k < 8; ++k) {
    const V3d p = V3d(b[(k & 1) ? 1 : 0], b[(k & 2) ? 3 : 2], b[(k & 4) ? 5 : 4]) * cur_.xform;
    if (cam.perspective() && !(p.z > 1e-9)) {
      behind = true;
      continue;
    }
    const V3f q = cam.toRaster(V3f(p));
    r.extendBy(V2d(q.x, q.y));
  }
  return behind ? 1e38 : (r.isEmpty() ? 0.0 : (r.max.x - r.min.x) * (r.max.y - r.min.y));
}

void RiBuilder::DetailRange(double minVisible, double lowerTransition, double upperTransition, double maxVisible) {
  requireWorld("DetailRange");
  if (cur_.detail < 0) diag_.warn("DetailRange without Detail", loc_, "DetailRange before any Detail: drawn at full weight");
  const double d = cur_.detail < 0 ? lowerTransition : cur_.detail;
  double w = 1;
  if (d < minVisible || d > maxVisible) w = 0;
  else if (d < lowerTransition) w = (d - minVisible) / (lowerTransition - minVisible);
  else if (d > upperTransition) w = (maxVisible - d) / (maxVisible - upperTransition);
  // A new range: the opacity it fades starts again from the one before the
  // last DetailRange of this block.
  if (cur_.lodWeight < 1) mutAttrs().Os = cur_.lodBaseOs;
  cur_.lodBaseOs = cur_.attrs->Os;
  cur_.lodWeight = std::clamp(w, 0.0, 1.0);
  if (cur_.lodWeight > 0 && cur_.lodWeight < 1) mutAttrs().Os = cur_.lodBaseOs * float(cur_.lodWeight);
}

void RiBuilder::RelativeDetail(double relative) { options_.relativeDetail = relative; }

void RiBuilder::Exposure(double gain, double gamma) {
  options_.exposureGain = gain;
  options_.exposureGamma = gamma;
}

void RiBuilder::MakeShadow(const std::string& picture, const std::string& texture, const ParamList& params) {
  for (const Param& p : params.items())
    diag_.warn("MakeShadow " + p.name, p.loc, "MakeShadow has no parameter \"" + p.name + "\"; ignored");
  checkReplaceable(texture, policy_.overwriteAny, loc_, "MakeShadow");
  if (!policy_.makeFiles) {
    ++filesNotMade_;
    return;
  }
  std::string why;
  std::shared_ptr<const DepthMap> in = readDepthMap(picture, &why);
  if (!in)
    throw SceneError(loc_, "MakeShadow: cannot read the depth image \"" + picture + "\" (" + why +
                               "; a \"zfile\" or \"shadow\" display of an earlier frame makes it)");
  DepthMap map = *in;
  map.kind = "shadow";
  try {
    writeAtomically(texture, [&](const std::string& tmp) {
      writeDepthMap(map, tmp);
      if (std::string bad; !imageFileWhole(tmp, &bad)) throw RenderError("the file written is not whole (" + bad + ")");
    });
  } catch (const std::exception& e) {
    throw SceneError(loc_, "MakeShadow: cannot write \"" + texture + "\": " + e.what());
  }
}

void RiBuilder::Points(const ParamList& params) {
  requireWorld("Points");
  const Param* P = params.find("P");
  if (!P || P->nums.size() % 3 != 0) throw SceneError(loc_, "Points needs \"P\" (3 numbers a point)");
  const size_t n = P->nums.size() / 3;
  const std::vector<double> w = widthsOf(params, n, loc_, "Points");
  const double scale = lengthScale(cur_.xform);
  std::vector<V3f> centre(n);
  std::vector<float> radius(n);
  Box3f box;
  for (size_t i = 0; i < n; ++i) {
    const V3d c = V3d(P->nums[i * 3], P->nums[i * 3 + 1], P->nums[i * 3 + 2]) * cur_.xform;
    if (!finite(c.x) || !finite(c.y) || !finite(c.z) || !(w[i] >= 0) || !finite(w[i]))
      throw SceneError(loc_, "Points: point " + std::to_string(i) + " or its width is not finite");
    centre[i] = V3f(c);
    radius[i] = float(0.5 * w[i] * scale);
    box.extendBy(centre[i]);
  }
  // Batches of up to 64 points near one another, so that a batch touches
  // few buckets: the Morton order of the centres in their bound (10 bits
  // an axis; ties by index). At later times of a motion block, the first
  // time's batches (the same points in each).
  std::vector<uint32_t> order;
  if (inMotion_ && motionPrims_ > 0 && motionPointOrder_.size() == n) {
    order = motionPointOrder_;
  } else {
    auto spread = [](uint32_t x) {  // 10 bits to every third of 30
      x &= 0x3ff;
      x = (x | (x << 16)) & 0x30000ff, x = (x | (x << 8)) & 0x300f00f;
      x = (x | (x << 4)) & 0x30c30c3, x = (x | (x << 2)) & 0x9249249;
      return x;
    };
    const V3f size = box.size();
    auto cell = [&](float p, float lo, float extent) {
      return extent > 0.f ? uint32_t(std::clamp((p - lo) / extent * 1023.f, 0.f, 1023.f)) : 0u;
    };
    std::vector<std::pair<uint32_t, uint32_t>> key(n);
    for (size_t i = 0; i < n; ++i)
      key[i] = {spread(cell(centre[i].x, box.min.x, size.x)) | (spread(cell(centre[i].y, box.min.y, size.y)) << 1) |
                    (spread(cell(centre[i].z, box.min.z, size.z)) << 2),
                uint32_t(i)};
    std::sort(key.begin(), key.end());
    order.resize(n);
    for (size_t i = 0; i < n; ++i) order[i] = key[i].second;
    if (inMotion_) motionPointOrder_ = order;
  }
  constexpr size_t kBatch = 64;
  std::vector<std::unique_ptr<spangle::Surface>> v;
  for (size_t b = 0; b < n; b += kBatch) {
    const size_t e = std::min(n, b + kBatch);
    std::vector<V3f> c;
    std::vector<float> r;
    for (size_t k = b; k < e; ++k) c.push_back(centre[order[k]]), r.push_back(radius[order[k]]);
    v.push_back(std::make_unique<PointCloud>(std::move(c), std::move(r), sharedAttrs(), flipNormals()));
  }
  addSurfaces(std::move(v), "Points");
}

void RiBuilder::Curves(const std::string& type, const std::vector<int>& nvertices, const std::string& wrap,
                       const ParamList& params) {
  requireWorld("Curves");
  if (type != "linear" && type != "cubic") throw SceneError(loc_, "Curves type \"" + type + "\" (linear or cubic)");
  if (wrap != "periodic" && wrap != "nonperiodic")
    throw SceneError(loc_, "Curves wrap \"" + wrap + "\" (periodic or nonperiodic)");
  const bool cubic = type == "cubic", periodic = wrap == "periodic";
  const Attributes& a = *cur_.attrs;
  const PatchBasis basis = basisOf(a.vbasis, a.vstep);
  const Param* P = params.find("P");
  if (!P || P->nums.size() % 3 != 0) throw SceneError(loc_, "Curves needs \"P\" (3 numbers a point)");
  size_t total = 0, varying = 0;
  std::vector<int> segs;
  for (int n : nvertices) {
    if (n < (cubic ? 4 : 2) || n > (1 << 24)) throw SceneError(loc_, "Curves: a curve needs at least " +
                                                                      std::string(cubic ? "4" : "2") + " vertices");
    if (cubic && !periodic && (n - 4) % basis.step != 0)
      throw SceneError(loc_, "Curves: a nonperiodic cubic curve of " + std::to_string(n) +
                                 " vertices does not fit the basis step " + std::to_string(basis.step));
    const int s = !cubic ? (periodic ? n : n - 1) : (periodic ? n / basis.step : (n - 4) / basis.step + 1);
    segs.push_back(s);
    total += size_t(n);
    varying += size_t(periodic ? s : s + 1);
  }
  if (P->nums.size() != total * 3)
    throw SceneError(loc_, "Curves: \"P\" has " + std::to_string(P->nums.size() / 3) + " points for " +
                               std::to_string(total) + " vertices");
  // "width" is varying (one per segment end); "constantwidth" one for all.
  std::vector<double> w;
  if (const Param* wp = params.find("width")) {
    if (wp->nums.size() != varying)
      throw SceneError(loc_, "Curves: \"width\" has " + std::to_string(wp->nums.size()) + " values for " +
                                 std::to_string(varying) + " varying points");
    w = wp->nums;
  } else {
    w = widthsOf(params, varying, loc_, "Curves");
  }
  const double scale = lengthScale(cur_.xform);
  std::vector<std::unique_ptr<spangle::Surface>> v;
  size_t at = 0, wat = 0;
  for (size_t c = 0; c < nvertices.size(); ++c) {
    std::vector<V3d> cps;
    for (int k = 0; k < nvertices[c]; ++k, ++at) {
      const V3d p = V3d(P->nums[at * 3], P->nums[at * 3 + 1], P->nums[at * 3 + 2]) * cur_.xform;
      if (!finite(p.x) || !finite(p.y) || !finite(p.z)) throw SceneError(loc_, "Curves: a point is not finite");
      cps.push_back(p);
    }
    const size_t nw = size_t(periodic ? segs[c] : segs[c] + 1);
    std::vector<double> cw(w.begin() + long(wat), w.begin() + long(wat + nw));
    if (periodic) cw.push_back(cw.front());
    for (double& x : cw) x *= scale;
    wat += nw;
    v.push_back(std::make_unique<CurveRibbon>(std::move(cps), cubic, basis, periodic, std::move(cw), sharedAttrs(),
                                              flipNormals()));
  }
  addSurfaces(std::move(v), "Curves");
}

void RiBuilder::GeneralPolygon(const std::vector<int>& nverts, const ParamList& params) {
  requireWorld("GeneralPolygon");
  PolygonMesh m;
  m.loopsPerFace = {int(nverts.size())};
  m.vertsPerLoop = nverts;
  long total = 0;
  for (int n : nverts) {
    if (n < 0 || n > (1 << 26)) throw SceneError(loc_, "GeneralPolygon vertex count out of range");
    total += n;
  }
  const Param* P = params.find("P");
  if (!P) throw SceneError(loc_, "GeneralPolygon has no \"P\"");
  if (size_t(total) * 3 != P->nums.size())
    throw SceneError(loc_, "GeneralPolygon loops have " + std::to_string(total) + " vertices but \"P\" has " +
                               std::to_string(P->nums.size() / 3));
  m.indices.resize(size_t(total));
  std::iota(m.indices.begin(), m.indices.end(), 0);
  m.params = params;
  std::vector<std::unique_ptr<spangle::Surface>> v;
  makePolygons(m, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, v);
  addSurfaces(std::move(v), "GeneralPolygon");
}

void RiBuilder::PointsPolygons(const std::vector<int>& nverts, const std::vector<int>& verts,
                               const ParamList& params) {
  requireWorld("PointsPolygons");
  PolygonMesh m;
  m.loopsPerFace.assign(nverts.size(), 1);
  m.vertsPerLoop = nverts;
  m.indices = verts;
  m.params = params;
  std::vector<std::unique_ptr<spangle::Surface>> v;
  makePolygons(m, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, v);
  addSurfaces(std::move(v), "PointsPolygons");
}

void RiBuilder::PointsGeneralPolygons(const std::vector<int>& nloops, const std::vector<int>& nverts,
                                      const std::vector<int>& verts, const ParamList& params) {
  requireWorld("PointsGeneralPolygons");
  PolygonMesh m;
  m.loopsPerFace = nloops;
  m.vertsPerLoop = nverts;
  m.indices = verts;
  m.params = params;
  std::vector<std::unique_ptr<spangle::Surface>> v;
  makePolygons(m, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, v);
  addSurfaces(std::move(v), "PointsGeneralPolygons");
}

void RiBuilder::Basis(const PatchBasis& u, int ustep, const PatchBasis& v, int vstep) {
  if (ustep < 1 || vstep < 1 || ustep > 16 || vstep > 16) throw SceneError(loc_, "Basis steps must be 1..16");
  Attributes& a = mutAttrs();
  std::copy(u.m, u.m + 16, a.ubasis);
  std::copy(v.m, v.m + 16, a.vbasis);
  a.ustep = ustep;
  a.vstep = vstep;
}

namespace {
PatchBasis basisOf(const double* m, int step) {
  PatchBasis b;
  std::copy(m, m + 16, b.m);
  b.step = step;
  return b;
}
}  // namespace

void RiBuilder::Patch(const std::string& type, const ParamList& params) {
  requireWorld("Patch");
  if (type != "bilinear" && type != "bicubic")
    throw SceneError(loc_, "unknown patch type \"" + type + "\" (bilinear or bicubic)");
  PatchMeshDesc m;
  m.bicubic = type == "bicubic";
  m.nu = m.nv = m.bicubic ? 4 : 2;
  const Attributes& a = *cur_.attrs;
  m.ubasis = basisOf(a.ubasis, a.ustep);
  m.vbasis = basisOf(a.vbasis, a.vstep);
  m.params = params;
  std::vector<std::unique_ptr<spangle::Surface>> v;
  makePatchMesh(m, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, v);
  addSurfaces(std::move(v), "Patch");
}

void RiBuilder::PatchMesh(const std::string& type, int nu, const std::string& uwrap, int nv, const std::string& vwrap,
                          const ParamList& params) {
  requireWorld("PatchMesh");
  if (type != "bilinear" && type != "bicubic")
    throw SceneError(loc_, "unknown patch type \"" + type + "\" (bilinear or bicubic)");
  auto wrap = [&](const std::string& w) {
    if (w != "periodic" && w != "nonperiodic")
      throw SceneError(loc_, "unknown wrap mode \"" + w + "\" (periodic or nonperiodic)");
    return w == "periodic";
  };
  PatchMeshDesc m;
  m.bicubic = type == "bicubic";
  m.nu = nu, m.nv = nv;
  m.uperiodic = wrap(uwrap), m.vperiodic = wrap(vwrap);
  const Attributes& a = *cur_.attrs;
  m.ubasis = basisOf(a.ubasis, a.ustep);
  m.vbasis = basisOf(a.vbasis, a.vstep);
  m.params = params;
  std::vector<std::unique_ptr<spangle::Surface>> v;
  makePatchMesh(m, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, v);
  addSurfaces(std::move(v), "PatchMesh");
}

void RiBuilder::Geometry(const std::string& type, const ParamList& params) {
  requireWorld("Geometry");
  if (type == "sweptsphere") {
    // spangle's extension (README): Geometry "sweptsphere" "P" [x0 y0 z0
    // x1 y1 z1] "radius" [r] or [r0 r1]: Patel and Hubbold's swept sphere.
    const Param* P = params.find("P");
    const Param* R = params.find("radius");
    if (!P || P->nums.size() != 6) throw SceneError(loc_, "Geometry \"sweptsphere\" needs \"P\" [x0 y0 z0 x1 y1 z1]");
    if (!R || R->nums.empty() || R->nums.size() > 2)
      throw SceneError(loc_, "Geometry \"sweptsphere\" needs \"radius\" [r] or [r0 r1]");
    for (double x : P->nums)
      if (!finite(x)) throw SceneError(loc_, "Geometry \"sweptsphere\" needs finite points");
    const double r0 = R->nums[0], r1 = R->nums.size() == 2 ? R->nums[1] : R->nums[0];
    if (!finite(r0) || !finite(r1) || !(r0 > 0) || !(r1 > 0))
      throw SceneError(loc_, "Geometry \"sweptsphere\" needs radii above 0");
    for (const Param& p : params.items())
      if (p.name != "P" && p.name != "radius")
        diag_.warn("sweptsphere param " + p.name, p.loc, "Geometry \"sweptsphere\" takes no \"" + p.name + "\"; ignored");
    std::vector<std::unique_ptr<spangle::Surface>> v;
    for (const QuadricPiece& piece : sweptSphere(V3d(P->nums[0], P->nums[1], P->nums[2]), r0,
                                                 V3d(P->nums[3], P->nums[4], P->nums[5]), r1))
      v.push_back(std::make_unique<spangle::Quadric>(piece.q, piece.frame * cur_.xform, sharedAttrs(), flipNormals()));
    addSurfaces(std::move(v), "Geometry");
    return;
  }
  if (type != "teapot") {
    diag_.warn("geometry " + type, loc_, "Geometry \"" + type + "\" is not known (teapot, sweptsphere are); ignored");
    return;
  }
  for (const Param& p : params.items())
    diag_.warn("teapot param " + p.name, p.loc, "Geometry \"teapot\" takes no \"" + p.name + "\"; ignored");
  // Bezier patches whatever the current Basis.
  std::vector<std::unique_ptr<spangle::Surface>> v;
  for (const auto& patch : newellTeapot()) {
    PatchMeshDesc m;
    basisFromName("bezier", m.ubasis);
    basisFromName("bezier", m.vbasis);
    Param P;
    P.name = "P";
    P.loc = loc_;
    for (const V3d& q : patch) P.nums.insert(P.nums.end(), {q.x, q.y, q.z});
    m.params.items().push_back(std::move(P));
    makePatchMesh(m, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, v);
  }
  addSurfaces(std::move(v), "Geometry");
}

void RiBuilder::NuPatch(const NuPatchDesc& n) {
  requireWorld("NuPatch");
  std::vector<std::unique_ptr<spangle::Surface>> v;
  makeNuPatch(n, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, v);
  addSurfaces(std::move(v), "NuPatch");
}

void RiBuilder::SubdivisionMesh(const SubdivMeshDesc& m) {
  requireWorld("SubdivisionMesh");
  std::vector<std::unique_ptr<spangle::Surface>> v;
  makeSubdivisionMesh(m, cur_.xform, sharedAttrs(), flipNormals(), loc_, diag_, v);
  addSurfaces(std::move(v), "SubdivisionMesh");
}

void RiBuilder::TrimCurve() {
  diag_.warn("trim curves", loc_, "TrimCurve is not applied yet: NURBS render untrimmed");
}

}  // namespace spangle
