#include "shading/color.h"

#include "core/error.h"
#include "spangle_builtin_ocio.h"

#include <OpenColorIO/OpenColorIO.h>

#include <algorithm>
#include <cmath>
#include <cctype>
#include <cstdlib>
#include <vector>
#include <sstream>

namespace OCIO = OCIO_NAMESPACE;

namespace spangle {

struct ColorManager::Impl {
  OCIO::ConstConfigRcPtr config;
};

ColorManager::~ColorManager() = default;

std::shared_ptr<const ColorManager> ColorManager::fromEnvironment() {
  const char* env = std::getenv("OCIO");
  return fromFile(env && *env ? env : "");
}

std::shared_ptr<const ColorManager> ColorManager::fromFile(const std::string& path) {
  std::shared_ptr<ColorManager> cm(new ColorManager());
  cm->impl_ = std::make_unique<Impl>();
  try {
    if (path.empty()) {
      std::istringstream in(builtinOcioConfig());
      cm->impl_->config = OCIO::Config::CreateFromStream(in);
      cm->source_ = "built-in";
    } else {
      cm->impl_->config = OCIO::Config::CreateFromFile(path.c_str());
      cm->source_ = path;
    }
    cm->impl_->config->validate();
    OCIO::ConstColorSpaceRcPtr cs = cm->impl_->config->getColorSpace(OCIO::ROLE_SCENE_LINEAR);
    cm->working_ = cs ? cs->getName() : "";
    if (cm->working_.empty()) throw RenderError("OCIO config has no scene_linear role");
  } catch (const OCIO::Exception& e) {
    throw RenderError("cannot load OpenColorIO config " + (path.empty() ? std::string("(built-in)") : path) +
                      ": " + e.what());
  }
  return cm;
}

void ColorManager::convert(float* rgba, size_t pixels, const std::string& from, const std::string& to) const {
  if (from == to || pixels == 0) return;
  try {
    auto proc = impl_->config->getProcessor(from.c_str(), to.c_str())->getDefaultCPUProcessor();
    OCIO::PackedImageDesc img(rgba, long(pixels), 1, 4);
    proc->apply(img);
  } catch (const OCIO::Exception& e) {
    throw RenderError("colour conversion " + from + " -> " + to + ": " + e.what());
  }
}

namespace {

struct KnownSpace {
  const char* names[8];
  float xy[8];
};
// Published primaries and white points.
const KnownSpace kKnown[] = {
    {{"lin_rec709", "linear", "lin_srgb", "linear rec.709 (srgb)", "scene-linear rec.709", "utility - linear - srgb",
      "linear - rec.709", "lin_rec709_srgb"},
     {0.64f, 0.33f, 0.30f, 0.60f, 0.15f, 0.06f, 0.3127f, 0.3290f}},
    {{"acescg", "aces - acescg", "lin_ap1", "linear ap1", "acescg linear", "aces cg", "lin_ap1_scene", nullptr},
     {0.713f, 0.293f, 0.165f, 0.830f, 0.128f, 0.044f, 0.32168f, 0.33767f}},
    {{"aces2065-1", "aces - aces2065-1", "lin_ap0", "linear ap0", "aces", nullptr, nullptr, nullptr},
     {0.7347f, 0.2653f, 0.0f, 1.0f, 0.0001f, -0.0770f, 0.32168f, 0.33767f}},
    {{"lin_rec2020", "linear rec.2020", "utility - linear - rec.2020", "lin_rec2020_scene", nullptr, nullptr, nullptr,
      nullptr},
     {0.708f, 0.292f, 0.170f, 0.797f, 0.131f, 0.046f, 0.3127f, 0.3290f}},
    {{"lin_p3d65", "linear p3-d65", "lin_displayp3", "utility - linear - p3-d65", nullptr, nullptr, nullptr, nullptr},
     {0.680f, 0.320f, 0.265f, 0.690f, 0.150f, 0.060f, 0.3127f, 0.3290f}},
};

std::string lower(std::string s) {
  for (auto& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

/// The known space a colour space of the config is, by its name or aliases.
const KnownSpace* known(const OCIO::ConstColorSpaceRcPtr& cs) {
  if (!cs) return nullptr;
  std::vector<std::string> names{lower(cs->getName())};
  for (size_t i = 0; i < cs->getNumAliases(); ++i) names.push_back(lower(cs->getAlias(i)));
  for (const KnownSpace& k : kKnown)
    for (const char* n : k.names)
      if (n && std::find(names.begin(), names.end(), n) != names.end()) return &k;
  return nullptr;
}

}  // namespace

bool ColorManager::chromaticities(float xy[8], std::string* how) const {
  const auto& cfg = impl_->config;
  if (const KnownSpace* k = known(cfg->getColorSpace(working_.c_str()))) {
    std::copy(k->xy, k->xy + 8, xy);
    if (how) *how = "known space " + working_;
    return true;
  }
  // Through a linear Rec.709 space of the config: the working space's unit
  // primaries in Rec.709, then to XYZ.
  for (int i = 0; i < cfg->getNumColorSpaces(); ++i) {
    auto cs = cfg->getColorSpace(cfg->getColorSpaceNameByIndex(i));
    if (known(cs) != &kKnown[0]) continue;
    try {
      float rgb[4][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1}};
      auto proc = cfg->getProcessor(working_.c_str(), cs->getName())->getDefaultCPUProcessor();
      for (auto& c : rgb) proc->applyRGB(c);
      static const double m709[3][3] = {{0.4123908, 0.3575843, 0.1804808},
                                        {0.2126390, 0.7151687, 0.0721923},
                                        {0.0193308, 0.1191948, 0.9505322}};
      for (int p = 0; p < 4; ++p) {
        double X = 0, Y = 0, Z = 0;
        for (int c = 0; c < 3; ++c) X += m709[0][c] * rgb[p][c], Y += m709[1][c] * rgb[p][c], Z += m709[2][c] * rgb[p][c];
        double sum = X + Y + Z;
        if (!(std::abs(sum) > 1e-12)) return false;
        xy[2 * p] = float(X / sum), xy[2 * p + 1] = float(Y / sum);
      }
      if (how) *how = "measured through " + std::string(cs->getName());
      return true;
    } catch (const OCIO::Exception&) {
      return false;
    }
  }
  return false;
}

void ColorManager::convertPacked(float* px, size_t pixels, int nch, const std::string& from,
                                 const std::string& to) const {
  if (from == to || pixels == 0 || nch < 3) return;
  try {
    auto proc = impl_->config->getProcessor(from.c_str(), to.c_str())->getDefaultCPUProcessor();
    OCIO::PackedImageDesc img(px, long(pixels), 1, OCIO::ChannelOrdering::CHANNEL_ORDERING_RGB,
                              OCIO::BIT_DEPTH_F32, sizeof(float), ptrdiff_t(nch) * ptrdiff_t(sizeof(float)),
                              OCIO::AutoStride);
    proc->apply(img);
  } catch (const OCIO::Exception& e) {
    throw RenderError("colour conversion " + from + " -> " + to + ": " + e.what());
  }
}

void ColorManager::toDisplayFloat(const float* rgba, size_t pixels, float* out, const std::string& display,
                                  const std::string& view) const {
  std::copy(rgba, rgba + pixels * 4, out);
  for (size_t i = 0; i < pixels; ++i) {
    float a = out[i * 4 + 3];
    if (a > 0.f)
      for (int c = 0; c < 3; ++c) out[i * 4 + size_t(c)] /= a;
  }
  try {
    const auto& cfg = impl_->config;
    std::string d = display.empty() ? cfg->getDefaultDisplay() : display;
    std::string v = view.empty() ? cfg->getDefaultView(d.c_str()) : view;
    auto t = OCIO::DisplayViewTransform::Create();
    t->setSrc(working_.c_str());
    t->setDisplay(d.c_str());
    t->setView(v.c_str());
    auto proc = cfg->getProcessor(t)->getDefaultCPUProcessor();
    OCIO::PackedImageDesc img(out, long(pixels), 1, 4);
    proc->apply(img);
  } catch (const OCIO::Exception& e) {
    throw RenderError(std::string("display transform: ") + e.what());
  }
}

void ColorManager::toDisplay(const float* rgba, size_t pixels, std::vector<uint8_t>& out,
                             const std::string& display, const std::string& view) const {
  std::vector<float> buf(pixels * 4);
  toDisplayFloat(rgba, pixels, buf.data(), display, view);
  out.resize(pixels * 4);
  for (size_t i = 0; i < pixels * 4; ++i) {
    float x = std::isfinite(buf[i]) ? std::clamp(buf[i], 0.f, 1.f) : 0.f;
    out[i] = uint8_t(std::lround(x * 255.f));
  }
}

}  // namespace spangle
