// Standard display drivers: OpenEXR (scene-linear, half or float, with
// chromaticities and metadata) and PNG (display-referred 8-bit through the
// host's OCIO view). The host writes to a temporary name and renames.
#include "stdlib.h"

#include <spangle/sdk.hpp>

#include <OpenImageIO/imageio.h>

#include <cstdio>
#include <string>

namespace {

void fail(char* err, int errlen, const std::string& msg) { std::snprintf(err, size_t(errlen), "%s", msg.c_str()); }

const SpParamDecl exrParams[] = {SPANGLE_STRING("compression", "zip")};
int exrWrite(const SpHost*, const SpImage* img, const char* filename, const SpParamValue* params, char* err,
             int errlen) {
  auto out = OIIO::ImageOutput::create("openexr");
  if (!out) return fail(err, errlen, "no OpenEXR writer: " + OIIO::geterror()), 1;
  const bool half = img->half_float != 0;
  OIIO::ImageSpec spec(img->width, img->height, img->nchannels, half ? OIIO::TypeDesc::HALF : OIIO::TypeDesc::FLOAT);
  spec.channelnames.clear();
  for (int c = 0; c < img->nchannels; ++c) {
    std::string n = img->channel_names[c];
    spec.channelnames.push_back(n);
    if (n == "A") spec.alpha_channel = c;
    if (n == "Z") spec.z_channel = c;
  }
  if (spec.z_channel >= 0 && half) {
    spec.channelformats.assign(size_t(img->nchannels), OIIO::TypeDesc::HALF);
    spec.channelformats[size_t(spec.z_channel)] = OIIO::TypeDesc::FLOAT;  // depth keeps full precision
  }
  // Rec.709 primaries and D65 white: the working space of the shipped config.
  const float chroma[8] = {0.64f, 0.33f, 0.30f, 0.60f, 0.15f, 0.06f, 0.3127f, 0.3290f};
  spec.attribute("chromaticities", OIIO::TypeDesc(OIIO::TypeDesc::FLOAT, 8), chroma);
  if (img->world_to_camera) spec.attribute("worldToCamera", OIIO::TypeMatrix, img->world_to_camera);
  if (img->world_to_screen) spec.attribute("worldToScreen", OIIO::TypeMatrix, img->world_to_screen);
  spec.attribute("compression", params[0].str && *params[0].str ? params[0].str : "zip");
  for (int a = 0; a < img->nattribs; ++a) spec.attribute(img->attrib_names[a], img->attrib_values[a]);
  if (!out->open(filename, spec)) return fail(err, errlen, out->geterror()), 1;
  if (!out->write_image(OIIO::TypeDesc::FLOAT, img->pixels)) return fail(err, errlen, out->geterror()), 1;
  if (!out->close()) return fail(err, errlen, out->geterror()), 1;
  return 0;
}

int pngWrite(const SpHost* host, const SpImage* img, const char* filename, const SpParamValue*, char* err,
             int errlen) {
  if (img->nchannels != 4) return fail(err, errlen, "the png driver needs RGBA"), 1;
  const int n = img->width * img->height;
  std::vector<float> disp(size_t(n) * 4);
  if (!host->to_display(host, img->pixels, n, disp.data())) return fail(err, errlen, "display transform failed"), 1;
  std::vector<unsigned char> px(disp.size());
  for (size_t i = 0; i < disp.size(); ++i) {
    float x = std::isfinite(disp[i]) ? std::clamp(disp[i], 0.f, 1.f) : 0.f;
    px[i] = static_cast<unsigned char>(std::lround(x * 255.f));
  }
  auto out = OIIO::ImageOutput::create("png");
  if (!out) return fail(err, errlen, "no PNG writer"), 1;
  OIIO::ImageSpec spec(img->width, img->height, 4, OIIO::TypeDesc::UINT8);
  spec.alpha_channel = 3;
  spec.attribute("oiio:UnassociatedAlpha", 1);  // already unpremultiplied: OIIO must not do it again
  for (int a = 0; a < img->nattribs; ++a)
    if (std::string(img->attrib_names[a]) == "Software") spec.attribute("Software", img->attrib_values[a]);
  if (!out->open(filename, spec)) return fail(err, errlen, out->geterror()), 1;
  if (!out->write_image(OIIO::TypeDesc::UINT8, px.data())) return fail(err, errlen, out->geterror()), 1;
  if (!out->close()) return fail(err, errlen, out->geterror()), 1;
  return 0;
}

}  // namespace

SPANGLE_DISPLAY(spExr, "openexr", "Scene-linear OpenEXR, half or float, with chromaticities", exrParams, exrWrite)
// No parameters: the colour config's default display and view are used.
static const SpShaderDesc spPng = {SP_KIND_DISPLAY, "png", "8-bit sRGB PNG through the OCIO display view", 0, nullptr,
                                   nullptr, pngWrite};

namespace spangle::stdlib {
const SpShaderDesc* const displays[] = {&spExr, &spPng};
const int ndisplays = 2;
}  // namespace spangle::stdlib
