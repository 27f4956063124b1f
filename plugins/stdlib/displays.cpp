// Standard display drivers: OpenEXR (scene-linear, half or float, with
// chromaticities and metadata) and PNG (display-referred 8-bit through the
// host's OCIO view). The host writes to a temporary name and renames.
#include "stdlib.h"

#include <spangle/sdk.hpp>

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

namespace {

void fail(char* err, int errlen, const std::string& msg) { std::snprintf(err, size_t(errlen), "%s", msg.c_str()); }

/// What a driver keeps between open and close: the spec and the data
/// window's pixels as they arrive.
struct Image {
  const SpHost* host = nullptr;
  std::string filename, compression;
  int width = 0, height = 0, x = 0, y = 0, fullWidth = 0, fullHeight = 0, nch = 0;
  bool half = true;
  std::vector<std::string> channels;
  std::vector<std::pair<std::string, std::string>> attribs;
  bool hasCamera = false, hasScreen = false, hasChroma = false;
  float worldToCamera[16], worldToScreen[16], chroma[8];
  std::vector<float> pixels;
};

Image* openImage(const SpHost* host, const SpImageSpec* spec, const char* filename) {
  auto* im = new Image;
  im->host = host;
  im->filename = filename;
  im->width = spec->width, im->height = spec->height, im->x = spec->x_origin, im->y = spec->y_origin;
  im->fullWidth = spec->full_width, im->fullHeight = spec->full_height, im->nch = spec->nchannels;
  im->half = spec->half_float != 0;
  for (int c = 0; c < spec->nchannels; ++c) im->channels.push_back(spec->channel_names[c]);
  for (int a = 0; a < spec->nattribs; ++a) im->attribs.emplace_back(spec->attrib_names[a], spec->attrib_values[a]);
  if ((im->hasCamera = spec->world_to_camera != nullptr)) std::copy(spec->world_to_camera, spec->world_to_camera + 16, im->worldToCamera);
  if ((im->hasScreen = spec->world_to_screen != nullptr)) std::copy(spec->world_to_screen, spec->world_to_screen + 16, im->worldToScreen);
  if ((im->hasChroma = spec->chromaticities != nullptr)) std::copy(spec->chromaticities, spec->chromaticities + 8, im->chroma);
  im->pixels.assign(size_t(im->width) * size_t(im->height) * size_t(im->nch), 0.f);
  return im;
}

int writeRect(void* h, int x0, int y0, int x1, int y1, const float* px, char* err, int errlen) {
  Image& im = *static_cast<Image*>(h);
  if (x0 < 0 || y0 < 0 || x1 > im.width || y1 > im.height || x0 > x1 || y0 > y1)
    return fail(err, errlen, "rectangle outside the data window"), 1;
  const size_t n = size_t(im.nch), rw = size_t(x1 - x0);
  for (int y = y0; y < y1; ++y)
    std::copy(px + size_t(y - y0) * rw * n, px + size_t(y - y0 + 1) * rw * n,
              im.pixels.begin() + long((size_t(y) * size_t(im.width) + size_t(x0)) * n));
  return 0;
}

const SpParamDecl exrParams[] = {SPANGLE_STRING("compression", "zip")};
int exrOpen(const SpHost* host, const SpImageSpec* spec, const char* filename, const SpParamValue* params,
            void** handle, char* err, int errlen) {
  Image* im = openImage(host, spec, filename);
  im->compression = params[0].str && *params[0].str ? params[0].str : "zip";
  *handle = im;
  return 0;
}

int exrClose(void* h, int abandon, char* err, int errlen) {
  std::unique_ptr<Image> im(static_cast<Image*>(h));
  if (abandon) return 0;
  auto out = OIIO::ImageOutput::create("openexr");
  if (!out) return fail(err, errlen, "no OpenEXR writer: " + OIIO::geterror()), 1;
  OIIO::ImageSpec spec(im->width, im->height, im->nch, im->half ? OIIO::TypeDesc::HALF : OIIO::TypeDesc::FLOAT);
  // The data window (the crop) inside the display window, as compositors expect.
  spec.x = im->x, spec.y = im->y;
  spec.full_x = 0, spec.full_y = 0, spec.full_width = im->fullWidth, spec.full_height = im->fullHeight;
  spec.channelnames = im->channels;
  for (int c = 0; c < im->nch; ++c) {
    if (im->channels[size_t(c)] == "A") spec.alpha_channel = c;
    if (im->channels[size_t(c)] == "Z") spec.z_channel = c;
  }
  if (spec.z_channel >= 0 && im->half) {
    spec.channelformats.assign(size_t(im->nch), OIIO::TypeDesc::HALF);
    spec.channelformats[size_t(spec.z_channel)] = OIIO::TypeDesc::FLOAT;  // depth keeps full precision
  }
  // The working space's primaries and white, as the host's colour config says.
  if (im->hasChroma) spec.attribute("chromaticities", OIIO::TypeDesc(OIIO::TypeDesc::FLOAT, 8), im->chroma);
  if (im->hasCamera) spec.attribute("worldToCamera", OIIO::TypeMatrix, im->worldToCamera);
  if (im->hasScreen) spec.attribute("worldToScreen", OIIO::TypeMatrix, im->worldToScreen);
  spec.attribute("compression", im->compression);
  for (auto& [k, v] : im->attribs) spec.attribute(k, v);
  if (!out->open(im->filename, spec)) return fail(err, errlen, out->geterror()), 1;
  if (!out->write_image(OIIO::TypeDesc::FLOAT, im->pixels.data())) return fail(err, errlen, out->geterror()), 1;
  if (!out->close()) return fail(err, errlen, out->geterror()), 1;
  return 0;
}
const SpDisplayFns exrFns = {exrOpen, writeRect, exrClose};

int pngOpen(const SpHost* host, const SpImageSpec* spec, const char* filename, const SpParamValue*, void** handle,
            char* err, int errlen) {
  if (spec->nchannels != 4) return fail(err, errlen, "the png driver needs RGBA"), 1;
  *handle = openImage(host, spec, filename);
  return 0;
}

int pngClose(void* h, int abandon, char* err, int errlen) {
  std::unique_ptr<Image> im(static_cast<Image*>(h));
  if (abandon) return 0;
  const int n = im->width * im->height;
  std::vector<float> disp(size_t(n) * 4);
  if (n && !im->host->to_display(im->host, im->pixels.data(), n, disp.data()))
    return fail(err, errlen, "display transform failed"), 1;
  std::vector<unsigned char> px(disp.size());
  for (size_t i = 0; i < disp.size(); ++i) {
    float x = std::isfinite(disp[i]) ? std::clamp(disp[i], 0.f, 1.f) : 0.f;
    px[i] = static_cast<unsigned char>(std::lround(x * 255.f));
  }
  auto out = OIIO::ImageOutput::create("png");
  if (!out) return fail(err, errlen, "no PNG writer"), 1;
  // PNG has no data window: the image is the crop.
  OIIO::ImageSpec spec(im->width, im->height, 4, OIIO::TypeDesc::UINT8);
  spec.alpha_channel = 3;
  spec.attribute("oiio:UnassociatedAlpha", 1);  // already unpremultiplied: OIIO must not do it again
  for (auto& [k, v] : im->attribs)
    if (k == "Software") spec.attribute("Software", v);
  if (!out->open(im->filename, spec)) return fail(err, errlen, out->geterror()), 1;
  if (!out->write_image(OIIO::TypeDesc::UINT8, px.data())) return fail(err, errlen, out->geterror()), 1;
  if (!out->close()) return fail(err, errlen, out->geterror()), 1;
  return 0;
}
const SpDisplayFns pngFns = {pngOpen, writeRect, pngClose};

}  // namespace

SPANGLE_DISPLAY(spExr, "openexr", "Scene-linear OpenEXR, half or float, with chromaticities", exrParams, &exrFns)
// No parameters: the colour config's default display and view are used.
static const SpPluginDesc spPng = {SP_KIND_DISPLAY, "png", "8-bit sRGB PNG through the OCIO display view", 0, nullptr,
                                   nullptr, &pngFns};

namespace spangle::stdlib {
const SpPluginDesc* const displays[] = {&spExr, &spPng};
const int ndisplays = 2;
}  // namespace spangle::stdlib
