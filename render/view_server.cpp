#include "render/view_server.h"

#include "core/framebuffer.h"
#include "plugins/module_loader.h"
#include "plugins/view/spangle_view.h"

namespace spangle {

struct ViewServer::State {
  const SpView* api = nullptr;
  void* handle = nullptr;
  std::string url;
};

ViewServer::ViewServer() : s_(std::make_unique<State>()) {}

ViewServer::~ViewServer() {
  if (s_->handle) s_->api->close(s_->handle);
}

std::unique_ptr<ViewServer> ViewServer::start(int port, std::string* why) {
  // The server's module, loaded only now (--view).
  const ModuleSearch search{"spangle_view.so", "SPANGLE_VIEW_MODULE", SPANGLE_VIEW_BUILD_PATH,
                            SPANGLE_VIEW_INSTALL_PATH, "spangle_view"};
  auto versionOk = [](void* entry) {
    const SpView* v = reinterpret_cast<SpViewEntry>(entry)();
    return v && v->version == SPANGLE_VIEW_VERSION;
  };
  void* entry = openModule(search, versionOk, why);
  if (!entry) return nullptr;
  std::unique_ptr<ViewServer> v(new ViewServer());
  v->s_->api = reinterpret_cast<SpViewEntry>(entry)();
  char url[256] = {0}, err[256] = {0};
  v->s_->handle = v->s_->api->open(port, url, int(sizeof url), err, int(sizeof err));
  if (!v->s_->handle) {
    if (why) *why = err;
    return nullptr;
  }
  v->s_->url = url;
  return v;
}

std::string ViewServer::url() const { return s_->url; }

void ViewServer::beginFrame(int frame, int width, int height) { s_->api->begin_frame(s_->handle, frame, width, height); }

void ViewServer::total(int buckets) { s_->api->total(s_->handle, buckets); }

void ViewServer::bucket(const FrameBuffer& tile, int x0, int y0, int x1, int y1) {
  const bool whole = tile.rgba.size() >= size_t(tile.width) * size_t(tile.height) * 4;
  s_->api->bucket(s_->handle, whole ? tile.rgba.data() : nullptr, tile.x0, tile.y0, tile.width, tile.height, x0, y0,
                  x1, y1);
}

void ViewServer::endFrame() { s_->api->end_frame(s_->handle); }

void ViewServer::finish() { s_->api->finish(s_->handle); }

}  // namespace spangle
