#pragma once
/// \file
/// `spangle render --view`: the running frame as a local web page, as
/// PRMan's it or Aqsis's piqsl show buckets as they finish. Loopback only
/// (127.0.0.1), under a random token in its address (another user of the
/// machine cannot guess it), on a port given or chosen by the system. The
/// page polls for the buckets done since its last look and draws them with
/// an exposure and a channel of its choice. Started only by --view: a
/// scene's framebuffer display never starts a server.

#include <memory>
#include <string>

namespace spangle {

struct FrameBuffer;

class ViewServer {
 public:
  /// Listens on 127.0.0.1:port (0: any free port); nullptr with `why` if it cannot.
  static std::unique_ptr<ViewServer> start(int port, std::string* why);
  ~ViewServer();
  ViewServer(const ViewServer&) = delete;
  ViewServer& operator=(const ViewServer&) = delete;

  /// The page's address (with its token).
  std::string url() const;
  /// A new frame of `width` x `height` pixels (the display window); the
  /// page starts it afresh.
  void beginFrame(int frame, int width, int height);
  /// A finished bucket: its RGBA (premultiplied, scene-linear) within
  /// [x0, x1) x [y0, y1) of the frame.
  void bucket(const FrameBuffer& tile, int x0, int y0, int x1, int y1);
  /// How many buckets the frame has (known once it starts).
  void total(int buckets);
  /// The frame is complete (or stopped).
  void endFrame();
  /// The sequence is over: the page says so (and stays until the process ends).
  void finish();

  struct State;

 private:
  ViewServer();
  std::unique_ptr<State> s_;
};

}  // namespace spangle
