#include "io/image_output.h"

#include "core/error.h"
#include "spangle_version.h"
#include "io/color.h"

#include <OpenImageIO/imageio.h>

#include <atomic>
#include <filesystem>
#include <unistd.h>

namespace spangle {

namespace fs = std::filesystem;

Channels channelsFromMode(const std::string& mode) {
  if (mode == "rgb") return Channels::RGB;
  if (mode == "rgbaz") return Channels::RGBAZ;
  if (mode == "rgbz") return Channels::RGBZ;
  if (mode == "z") return Channels::Z;
  return Channels::RGBA;
}

void writeAtomically(const std::string& path, const std::function<void(const std::string&)>& write) {
  static std::atomic<int> counter{0};
  fs::path target(path);
  fs::path dir = target.parent_path();
  std::string tmpName = "." + target.stem().string() + ".tmp" + std::to_string(getpid()) + "_" +
                        std::to_string(counter++) + target.extension().string();
  fs::path tmp = dir / tmpName;
  try {
    write(tmp.string());
    std::error_code ec;
    fs::rename(tmp, target, ec);
    if (ec) throw RenderError("cannot rename " + tmp.string() + " to " + path + ": " + ec.message());
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
}

void writeExr(const std::string& path, const FrameBuffer& fb, Channels ch, bool halfFloat, const ImageMetadata& md) {
  const bool color = ch != Channels::Z;
  const bool alpha = ch == Channels::RGBA || ch == Channels::RGBAZ;
  const bool z = ch == Channels::RGBAZ || ch == Channels::RGBZ || ch == Channels::Z;
  const int nch = (color ? 3 : 0) + (alpha ? 1 : 0) + (z ? 1 : 0);
  const size_t npix = size_t(fb.width) * size_t(fb.height);
  std::vector<float> pixels(npix * size_t(nch));
  for (size_t i = 0; i < npix; ++i) {
    float* o = &pixels[i * size_t(nch)];
    int k = 0;
    if (color)
      for (int c = 0; c < 3; ++c) o[k++] = fb.rgba[i * 4 + size_t(c)];
    if (alpha) o[k++] = fb.rgba[i * 4 + 3];
    if (z) o[k++] = fb.z[i];
  }
  writeAtomically(path, [&](const std::string& tmp) {
    auto out = OIIO::ImageOutput::create("openexr");
    if (!out) throw RenderError("cannot write " + path + ": no OpenEXR writer (" + OIIO::geterror() + ")");
    OIIO::ImageSpec spec(fb.width, fb.height, nch, halfFloat ? OIIO::TypeDesc::HALF : OIIO::TypeDesc::FLOAT);
    std::vector<std::string> names;
    if (color) names = {"R", "G", "B"};
    if (alpha) names.push_back("A");
    if (z) names.push_back("Z");
    spec.channelnames = names;
    spec.alpha_channel = alpha ? 3 : -1;
    spec.z_channel = z ? nch - 1 : -1;
    if (z) {
      spec.channelformats.assign(size_t(nch), halfFloat ? OIIO::TypeDesc::HALF : OIIO::TypeDesc::FLOAT);
      spec.channelformats.back() = OIIO::TypeDesc::FLOAT;  // depth keeps full precision
    }
    // Rec.709 primaries and D65 white: the working space of the shipped config.
    const float chroma[8] = {0.64f, 0.33f, 0.30f, 0.60f, 0.15f, 0.06f, 0.3127f, 0.3290f};
    spec.attribute("chromaticities", OIIO::TypeDesc(OIIO::TypeDesc::FLOAT, 8), chroma);
    Imath::M44f w2c(md.worldToCamera), w2s(md.worldToScreen);
    spec.attribute("worldToCamera", OIIO::TypeMatrix, &w2c);
    spec.attribute("worldToScreen", OIIO::TypeMatrix, &w2s);
    spec.attribute("compression", "zip");
    spec.attribute("Software", std::string("spangle ") + kVersion);
    spec.attribute("spangle:version", kVersion);
    spec.attribute("spangle:renderTime", float(md.renderSeconds));
    spec.attribute("spangle:frame", md.frame);
    spec.attribute("spangle:scene", md.scene);
    spec.attribute("spangle:colorSpace", md.colorSpace);
    if (!out->open(tmp, spec)) throw RenderError("cannot write " + path + ": " + out->geterror());
    if (!out->write_image(OIIO::TypeDesc::FLOAT, pixels.data()))
      throw RenderError("cannot write " + path + ": " + out->geterror());
    if (!out->close()) throw RenderError("cannot write " + path + ": " + out->geterror());
  });
}

void writePng(const std::string& path, const FrameBuffer& fb, const ColorManager& cm) {
  std::vector<uint8_t> px;
  cm.toDisplay(fb.rgba.data(), size_t(fb.width) * size_t(fb.height), px);
  writeAtomically(path, [&](const std::string& tmp) {
    auto out = OIIO::ImageOutput::create("png");
    if (!out) throw RenderError("cannot write " + path + ": no PNG writer");
    OIIO::ImageSpec spec(fb.width, fb.height, 4, OIIO::TypeDesc::UINT8);
    spec.alpha_channel = 3;
    // Pixels are unpremultiplied already: tell OIIO not to do it again.
    spec.attribute("oiio:UnassociatedAlpha", 1);
    spec.attribute("Software", std::string("spangle ") + kVersion);
    if (!out->open(tmp, spec)) throw RenderError("cannot write " + path + ": " + out->geterror());
    if (!out->write_image(OIIO::TypeDesc::UINT8, px.data()))
      throw RenderError("cannot write " + path + ": " + out->geterror());
    if (!out->close()) throw RenderError("cannot write " + path + ": " + out->geterror());
  });
}

}  // namespace spangle
