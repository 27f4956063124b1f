#include "shading/color.h"

#include "core/error.h"
#include "spangle_builtin_ocio.h"

#include <OpenColorIO/OpenColorIO.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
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
