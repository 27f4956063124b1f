#pragma once
/// \file
/// Work done once by whichever thread comes first, the others waiting for
/// it: std::call_once without its cost. glibc's pthread_once makes a futex
/// system call every time a flag's work is done, waiters or not, and the
/// frame does work once for every node and grid (a million-face mesh: two
/// million system calls). Here a waiter marks the flag and only then is one
/// woken. The work must not throw (wrap it: render's Failure::once does).

#include <atomic>

namespace spangle {

class OnceFlag {
 public:
  template <class F>
  void call(F&& fn) {
    if (state_.load(std::memory_order_acquire) == kDone) return;
    int s = kIdle;
    if (state_.compare_exchange_strong(s, kRunning, std::memory_order_acquire)) {
      fn();
      if (state_.exchange(kDone, std::memory_order_acq_rel) == kWaited) wake();
      return;
    }
    wait();
  }
  bool done() const { return state_.load(std::memory_order_acquire) == kDone; }

 private:
  enum : int { kIdle, kRunning, kWaited, kDone };
  void wait();
  void wake();
  std::atomic<int> state_{kIdle};
};

}  // namespace spangle
