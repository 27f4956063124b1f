#pragma once
/// \file
/// Checkpoints for loops over input-sized work (parsing, archive and
/// instance expansion, splitting, buckets): each one checks that the
/// process has not been interrupted (SIGINT, SIGTERM, or an embedding
/// application's request) and, every few thousand calls, that it is within
/// its memory limit. A hostile or runaway scene thus ends in bounded time
/// and memory, with the reason, instead of hanging or being killed.

#include "core/error.h"

#include <cstddef>

namespace spangle {

/// Thrown at a checkpoint after an interrupt was requested.
class Interrupted : public RenderError {
 public:
  Interrupted() : RenderError("interrupted") {}
};

/// Asks every checkpoint to throw Interrupted (async-signal-safe: a signal
/// handler may call it). Stays set until clearInterrupt().
void requestInterrupt() noexcept;
void clearInterrupt() noexcept;
bool interruptRequested() noexcept;
/// The signal that asked (0 if none, or not a signal).
int interruptSignal() noexcept;
void requestInterruptBySignal(int sig) noexcept;

/// The process's memory limit in bytes (resident set); 0: none. Default:
/// 90% of the machine's memory or of the cgroup's limit, whichever is less.
void setMemoryLimit(size_t bytes) noexcept;
size_t memoryLimit() noexcept;
/// The resident set of this process now, bytes (0 if it cannot be read).
size_t residentBytes() noexcept;

/// Throws Interrupted if interrupted, or RenderError naming `what` if the
/// process is over its memory limit (looked at every 2048th call on each
/// thread, and always when `now`).
void checkpoint(const char* what, bool now = false);

}  // namespace spangle
