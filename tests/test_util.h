#pragma once
// Helpers shared by the tests: render RIB text in-process.

#include "render/frame.h"
#include "io/ri.h"
#include "io/rib_parser.h"
#include "shading/registry.h"

#include <string>
#include <vector>

namespace spangle::test {

struct Rendered {
  FrameResult result;
  Options options;
  int width() const { return result.image.width; }
  int height() const { return result.image.height; }
  const float* px(int x, int y) const {
    return &result.image.rgba[(size_t(y) * size_t(width()) + size_t(x)) * 4];
  }
};

/// Parses `rib` and renders its (last) frame.
inline Rendered renderRib(const std::string& rib, int threads = 2, Diagnostics* diag = nullptr,
                          const PluginRegistry* plugins = nullptr) {
  Diagnostics local;
  local.setLevel(Diagnostics::Level::Error);
  Diagnostics& d = diag ? *diag : local;
  Rendered out;
  RiBuilder ri(d, plugins ? *plugins : PluginRegistry::standard(), [&](Scene& s) {
    RenderSettings rs;
    rs.threads = threads;
    out.result = renderFrame(s, rs, d);
    out.options = s.options;
  });
  RibParser(ri).parseString(rib, "test.rib");
  return out;
}

inline std::string sharedScenes() { return SPANGLE_SHARED_SCENES; }
inline std::string sourceDir() { return SPANGLE_SOURCE_DIR; }

}  // namespace spangle::test
