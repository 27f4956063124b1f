#include "io/image_output.h"

#include "core/error.h"
#include "shading/exr_check.h"
#include "plugins/oiio/loader.h"


#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>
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

namespace {
std::string hostName() {
  char h[256] = {0};
  if (gethostname(h, sizeof h - 1) != 0 || !h[0]) return "host";
  std::string s = h;
  for (char& c : s)
    if (c == '/' || c == '.') c = '_';
  return s;
}

/// Removes ".STEM.spangle-tmp.HOST.PID.*" beside `target` whose process
/// (of this host) is gone.
void removeStaleTemporaries(const fs::path& target, const std::string& host) {
  const std::string prefix = "." + target.stem().string() + ".spangle-tmp." + host + ".";
  std::error_code ec;
  const fs::path dir = target.parent_path().empty() ? fs::path(".") : target.parent_path();
  for (auto it = fs::directory_iterator(dir, ec); !ec && it != fs::directory_iterator(); it.increment(ec)) {
    const std::string n = it->path().filename().string();
    if (n.compare(0, prefix.size(), prefix) != 0) continue;
    const long pid = std::strtol(n.c_str() + prefix.size(), nullptr, 10);
    if (pid <= 0 || pid == long(getpid())) continue;
    if (kill(pid_t(pid), 0) == 0 || errno != ESRCH) continue;  // still running (or not ours to tell)
    std::error_code rm;
    fs::remove(it->path(), rm);
  }
}
}  // namespace

std::string temporaryBeside(const std::string& path) {
  static std::atomic<int> counter{0};
  static const std::string host = hostName();
  static std::mutex mu;
  static std::set<std::string> cleaned;
  fs::path target(path);
  {
    std::lock_guard<std::mutex> lock(mu);
    if (cleaned.insert(fs::absolute(target).string()).second) removeStaleTemporaries(target, host);
  }
  std::string tmpName = "." + target.stem().string() + ".spangle-tmp." + host + "." + std::to_string(getpid()) +
                        "." + std::to_string(counter++) + target.extension().string();
  return (target.parent_path() / tmpName).string();
}

bool isImageKindSpangleWrites(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char m[9] = {0};
  in.read(m, 9);
  const size_t n = size_t(in.gcount());
  const auto is = [&](const char* magic, size_t len) { return n >= len && std::memcmp(m, magic, len) == 0; };
  return is("\x76\x2f\x31\x01", 4)                          // OpenEXR, flat or deep
         || is("\x89PNG\r\n\x1a\n", 8)                         // PNG
         || is("II*\0", 4) || is("MM\0*", 4)                    // TIFF
         || is("II+\0", 4) || is("MM\0+", 4)                    // BigTIFF
         || is("/* XPM */", 9);                               // XPM
}

void checkReplaceable(const std::string& path, bool overwriteAny, const FileLoc& loc, const char* what) {
  if (overwriteAny) return;
  std::error_code ec;
  const fs::file_status st = fs::symlink_status(path, ec);
  if (!fs::exists(st)) return;
  if (fs::is_regular_file(fs::status(path, ec)) && isImageKindSpangleWrites(path)) return;
  throw SceneError(loc, std::string(what) + " \"" + path + "\" would replace a file that is not an image spangle "
                        "writes (OpenEXR, PNG, TIFF or XPM): refused; pass --overwrite-any to allow it");
}

bool imageFileWhole(const std::string& path, std::string* why) {
  std::string local;
  std::string& w = why ? *why : local;
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return w = "not a file", false;
  const auto size = fs::file_size(path, ec);
  if (ec || size == 0) return w = "empty", false;
  std::ifstream in(path, std::ios::binary);
  char m[9] = {0};
  in.read(m, 9);
  if (std::memcmp(m, "\x76\x2f\x31\x01", 4) == 0) return exrFileWhole(path, &w);
  if (std::memcmp(m, "/* XPM */", 9) == 0) {
    // Its last line closes the array.
    in.clear();
    in.seekg(std::streamoff(size) - std::min<std::streamoff>(std::streamoff(size), 4));
    std::string tail(4, '\0');
    in.read(tail.data(), 4);
    tail.resize(size_t(in.gcount()));
    if (tail.find("};") == std::string::npos) return w = "the XPM text ends before its last row", false;
    return true;
  }
  const SpOiio* oiio = oiioModule(&w);
  if (!oiio) return false;
  char err[1024] = {0};
  if (oiio->verify_image(path.c_str(), err, int(sizeof err)) != 0) return w = err, false;
  return true;
}

void writeTextFile(const std::string& path, const std::string& text) {
  auto put = [&](const std::string& to) {
    FILE* f = std::fopen(to.c_str(), "wb");
    if (!f) throw RenderError("cannot write " + path + ": " + std::strerror(errno));
    const bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size() && std::fflush(f) == 0;
    const int err = errno;
    if (std::fclose(f) != 0 || !ok) throw RenderError("cannot write " + path + ": " + std::strerror(ok ? errno : err));
  };
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (fs::exists(st) && !fs::is_regular_file(st)) return put(path);
  writeAtomically(path, put);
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
