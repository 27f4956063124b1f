#include "render/tile_sink.h"

#include <exception>

namespace spangle::frame {

std::unique_ptr<FrameBuffer> TileSink::tile() {
  std::unique_ptr<FrameBuffer> t;
  if (!spare_.try_pop(t)) t = std::make_unique<FrameBuffer>();
  return t;
}

void TileSink::push(std::unique_ptr<FrameBuffer> t) {
  finished_.push(std::move(t));
  ++queued_;
  deliver(false);
}

void TileSink::deliver(bool last) {
  for (;;) {
    std::unique_lock<std::mutex> lock(mu_, std::defer_lock);
    if (last || queued_.load() > bound_) lock.lock();
    else if (!lock.try_lock()) return;  // the holder delivers it (or the frame's end does)
    for (std::unique_ptr<FrameBuffer> t; finished_.try_pop(t); spare_.push(std::move(t))) {
      --queued_;
      if (!error_.empty()) continue;
      try {
        output_(*t);
      } catch (const std::exception& e) {
        error_ = e.what();
        failed_ = true;
      }
    }
    lock.unlock();
    if (last || finished_.empty()) return;  // else one came in as this one let go
  }
}

}  // namespace spangle::frame
