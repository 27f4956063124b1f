#include "core/checkpoint.h"

#include <atomic>
#include <cstdio>
#include <fstream>
#include <string>
#include <unistd.h>

namespace spangle {

namespace {
std::atomic<bool> g_interrupt{false};
std::atomic<int> g_signal{0};

size_t defaultLimit() {
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGESIZE);
  size_t total = pages > 0 && page > 0 ? size_t(pages) * size_t(page) : 0;
  // A container's own limit, if lower (cgroup v2, then v1).
  for (const char* f : {"/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"}) {
    std::ifstream in(f);
    unsigned long long v = 0;
    if (in >> v && v > 0 && (total == 0 || v < total)) total = size_t(v);
  }
  return total / 10 * 9;
}

std::atomic<size_t>& limitRef() {
  static std::atomic<size_t> l{defaultLimit()};
  return l;
}
}  // namespace

void requestInterrupt() noexcept { g_interrupt.store(true); }
void requestInterruptBySignal(int sig) noexcept {
  g_signal.store(sig);
  g_interrupt.store(true);
}
void clearInterrupt() noexcept {
  g_interrupt.store(false);
  g_signal.store(0);
}
bool interruptRequested() noexcept { return g_interrupt.load(std::memory_order_relaxed); }
int interruptSignal() noexcept { return g_signal.load(); }

void setMemoryLimit(size_t bytes) noexcept { limitRef().store(bytes); }
size_t memoryLimit() noexcept { return limitRef().load(); }

size_t residentBytes() noexcept {
  // statm: size resident shared ... in pages.
  FILE* f = std::fopen("/proc/self/statm", "r");
  if (!f) return 0;
  unsigned long size = 0, rss = 0;
  const int n = std::fscanf(f, "%lu %lu", &size, &rss);
  std::fclose(f);
  return n == 2 ? size_t(rss) * size_t(sysconf(_SC_PAGESIZE)) : 0;
}

void checkpoint(const char* what, bool now) {
  if (interruptRequested()) throw Interrupted();
  thread_local unsigned calls = 0;
  if (!now && (++calls & 2047u) != 0) return;
  const size_t limit = memoryLimit();
  if (limit == 0) return;
  const size_t rss = residentBytes();
  if (rss > limit)
    throw RenderError(std::string(what) + ": the process needs more than its memory limit of " +
                      std::to_string(limit >> 20) + " MB (" + std::to_string(rss >> 20) +
                      " MB in use); raise it with --max-memory-mb if the scene is meant to be this large");
}

}  // namespace spangle
