#include "core/once.h"

#include <climits>
#include <linux/futex.h>
#include <sys/syscall.h>
#include <unistd.h>

namespace spangle {

static_assert(sizeof(std::atomic<int>) == sizeof(int), "a futex is an int");

void OnceFlag::wait() {
  for (;;) {
    int s = state_.load(std::memory_order_acquire);
    if (s == kDone) return;
    if (s == kRunning && !state_.compare_exchange_weak(s, kWaited, std::memory_order_acquire)) continue;
    // Sleeps only while the state is still kWaited (else returns at once).
    syscall(SYS_futex, reinterpret_cast<int*>(&state_), FUTEX_WAIT_PRIVATE, int(kWaited), nullptr, nullptr, 0);
  }
}

void OnceFlag::wake() {
  syscall(SYS_futex, reinterpret_cast<int*>(&state_), FUTEX_WAKE_PRIVATE, INT_MAX, nullptr, nullptr, 0);
}

}  // namespace spangle
