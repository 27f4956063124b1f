#pragma once
/// \file
/// Where a streaming frame's finished buckets go: a queue in front of the
/// output. A worker queues its tile and delivers the queue if no other
/// worker is delivering, else goes on to its next bucket (the one
/// delivering takes its tile too), so the output, which compresses and
/// writes whole rows of the image, does not hold up the buckets. Bounded:
/// past `bound` tiles waiting (empty buckets are quicker to render than
/// rows are to compress), a worker waits its turn. The first failure of
/// the output is kept and stops the frame. Internal to the frame driver.

#include "core/hider.h"

#include <tbb/concurrent_queue.h>

#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <string>

namespace spangle::frame {

class TileSink {
 public:
  TileSink(std::function<void(const FrameBuffer&)> output, int bound) : output_(std::move(output)), bound_(bound) {}
  /// A tile to fill (a delivered one reused, or a new one).
  std::unique_ptr<FrameBuffer> tile();
  /// Queues a finished tile, and delivers the queue unless another worker
  /// is.
  void push(std::unique_ptr<FrameBuffer> t);
  /// Delivers what is still queued (after the workers have returned).
  void finish() { deliver(true); }
  bool failed() const { return failed_.load(std::memory_order_relaxed); }
  /// The output's first failure ("" if none).
  const std::string& error() const { return error_; }

 private:
  void deliver(bool last);
  std::function<void(const FrameBuffer&)> output_;
  int bound_;
  tbb::concurrent_queue<std::unique_ptr<FrameBuffer>> finished_, spare_;
  std::atomic<int> queued_{0};
  std::mutex mu_;
  std::string error_;
  std::atomic<bool> failed_{false};
};

}  // namespace spangle::frame
