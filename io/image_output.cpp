#include "io/image_output.h"

#include "core/error.h"


#include <atomic>
#include <filesystem>
#include <unistd.h>

namespace spangle {

namespace fs = std::filesystem;

Channels channelsFromMode(const std::string& mode) {
  if (mode == "rgb") return Channels::RGB;
  if (mode == "rgbaz") return Channels::RGBAZ;
  if (mode == "rgbz") return Channels::RGBZ;
  if (mode == "z") return Channels::Z;
  return Channels::RGBA;
}

std::string temporaryBeside(const std::string& path) {
  static std::atomic<int> counter{0};
  fs::path target(path);
  std::string tmpName = "." + target.stem().string() + ".tmp" + std::to_string(getpid()) + "_" +
                        std::to_string(counter++) + target.extension().string();
  return (target.parent_path() / tmpName).string();
}

void writeAtomically(const std::string& path, const std::function<void(const std::string&)>& write) {
  fs::path target(path);
  fs::path tmp = temporaryBeside(path);
  try {
    write(tmp.string());
    std::error_code ec;
    fs::rename(tmp, target, ec);
    if (ec) throw RenderError("cannot rename " + tmp.string() + " to " + path + ": " + ec.message());
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
}

}  // namespace spangle
