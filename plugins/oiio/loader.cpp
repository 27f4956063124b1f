#include "loader.h"

#include "plugins/module_loader.h"

#include <mutex>

namespace spangle {

const SpOiio* oiioModule(std::string* why) {
  static std::once_flag once;
  static const SpOiio* module = nullptr;
  static std::string failure;
  std::call_once(once, [] {
    const ModuleSearch search{"spangle_oiio.so", "SPANGLE_OIIO_MODULE", SPANGLE_OIIO_BUILD_PATH,
                              SPANGLE_OIIO_INSTALL_PATH, "spangle_oiio"};
    auto versionOk = [](void* entry) {
      const SpOiio* m = reinterpret_cast<SpOiioEntry>(entry)();
      return m && m->version == SPANGLE_OIIO_VERSION;
    };
    std::string why;
    if (void* entry = openModule(search, versionOk, &why)) module = reinterpret_cast<SpOiioEntry>(entry)();
    else failure = "the OpenImageIO module " + why;
  });
  if (!module && why) *why = failure;
  return module;
}

}  // namespace spangle
