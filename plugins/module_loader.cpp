#include "plugins/module_loader.h"

#include <dlfcn.h>
#include <limits.h>
#include <unistd.h>

#include <cstdlib>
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

void* openModule(const ModuleSearch& m, bool (*accept)(void* entry), std::string* why) {
  std::vector<std::string> tried;
  if (const char* e = std::getenv(m.envVar); e && *e) tried.push_back(e);
  const std::string dir = programDir();
  if (!dir.empty()) {
    tried.push_back(dir + "/" + m.file);
    tried.push_back(dir + "/../lib/spangle/" + m.file);
  }
  tried.push_back(m.buildPath);
  tried.push_back(m.installPath);
  std::string list;
  for (const std::string& path : tried) {
    list += (list.empty() ? "" : ", ") + path;
    if (access(path.c_str(), R_OK) != 0) continue;
    void* h = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (!h) {
      list += std::string(" (") + dlerror() + ")";
      continue;
    }
    void* entry = dlsym(h, m.entry);
    if (entry && (!accept || accept(entry))) return entry;
    list += std::string(" (not a ") + m.file + " of this spangle)";
  }
  if (why) *why = std::string(m.file) + " was not found (searched: " + list + ")";
  return nullptr;
}

}  // namespace spangle
