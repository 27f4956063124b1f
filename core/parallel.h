#pragma once
// What ThreadSanitizer cannot see. Debian's libtbb is not instrumented, so
// the hand-off of a parallel_for's body to TBB's threads and the join at its
// end happen inside it, invisible to TSan: every capture a worker reads and
// every result it leaves for the waiting thread looks like a race. Wrapping
// the body marks exactly those two edges:
//
//   tbb::parallel_for(0, n, tsanMarked([&](int i) { ... }));
//   tsanJoined();  // the tasks' writes are seen from here on
//
// A copy of the body (TBB copies it into its tasks) releases after it is
// made; each call acquires before it reads the body and releases when it
// returns; tsanJoined() acquires those releases. Tasks do not acquire each
// other's ends, so a real race between two tasks is still reported. TBB's own
// task objects, also handed over inside the library, are left to the
// suppressions in tests/tsan.supp (their top frames are in oneapi/tbb/).
// Without -fsanitize=thread all of this compiles to nothing.
#include <utility>
#if defined(__SANITIZE_THREAD__)
#include <sanitizer/tsan_interface.h>
#endif

namespace spangle {

namespace tsan {
inline char start, end;
#if defined(__SANITIZE_THREAD__)
inline void release(void* p) { __tsan_release(p); }
inline void acquire(void* p) { __tsan_acquire(p); }
#else
inline void release(void*) {}
inline void acquire(void*) {}
#endif
}  // namespace tsan

template <class F>
class TsanMarked {
 public:
  explicit TsanMarked(F f) : f_(std::move(f)) { tsan::release(&tsan::start); }
  TsanMarked(const TsanMarked& o) : f_(o.f_) { tsan::release(&tsan::start); }
  TsanMarked& operator=(const TsanMarked&) = delete;
  template <class... A>
  void operator()(A&&... a) const {
    tsan::acquire(&tsan::start);
    f_(std::forward<A>(a)...);
    tsan::release(&tsan::end);
  }

 private:
  F f_;
};

template <class F>
TsanMarked<F> tsanMarked(F f) {
  return TsanMarked<F>(std::move(f));
}
/// The thread that waited for a parallel call, after it returned.
inline void tsanJoined() { tsan::acquire(&tsan::end); }

}  // namespace spangle
