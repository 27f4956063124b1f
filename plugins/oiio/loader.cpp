#include "loader.h"

#include <dlfcn.h>
#include <limits.h>
#include <unistd.h>

#include <cstdlib>
#include <mutex>
#include <vector>

namespace spangle {

namespace {

std::string programDir() {
  char buf[PATH_MAX];
  const ssize_t n = readlink("/proc/self/exe", buf, sizeof buf - 1);
  if (n <= 0) return "";
  std::string p(buf, size_t(n));
  const auto slash = p.rfind('/');
  return slash == std::string::npos ? "" : p.substr(0, slash);
}

}  // namespace

const SpOiio* oiioModule(std::string* why) {
  static std::once_flag once;
  static const SpOiio* module = nullptr;
  static std::string failure;
  std::call_once(once, [] {
    std::vector<std::string> tried;
    if (const char* e = std::getenv("SPANGLE_OIIO_MODULE"); e && *e) tried.push_back(e);
    const std::string dir = programDir();
    if (!dir.empty()) {
      tried.push_back(dir + "/spangle_oiio.so");
      tried.push_back(dir + "/../lib/spangle/spangle_oiio.so");
    }
    tried.push_back(SPANGLE_OIIO_BUILD_PATH);
    tried.push_back(SPANGLE_OIIO_INSTALL_PATH);
    std::string list;
    for (const std::string& path : tried) {
      list += (list.empty() ? "" : ", ") + path;
      if (access(path.c_str(), R_OK) != 0) continue;
      void* h = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
      if (!h) {
        list += std::string(" (") + dlerror() + ")";
        continue;
      }
      auto entry = reinterpret_cast<SpOiioEntry>(dlsym(h, "spangle_oiio"));
      const SpOiio* m = entry ? entry() : nullptr;
      if (m && m->version == SPANGLE_OIIO_VERSION) {
        module = m;
        return;
      }
      list += " (not a spangle_oiio module of version " + std::to_string(SPANGLE_OIIO_VERSION) + ")";
    }
    failure = "the OpenImageIO module spangle_oiio.so was not found (searched: " + list + ")";
  });
  if (!module && why) *why = failure;
  return module;
}

}  // namespace spangle
