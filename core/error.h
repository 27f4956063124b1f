#pragma once
/// \file
/// Scene locations, scene errors and the warning sink.

#include <map>
#include <mutex>
#include <set>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace spangle {

/// `s` with control characters (and DEL) written as \n, \t, \xNN, so
/// that text from a scene (a name, a path) cannot move the cursor, clear the
/// terminal or forge lines when it is quoted in a message.
/// With `keepNewlines` a message's own line breaks and tabs stay.
std::string escapeForMessage(std::string_view s, bool keepNewlines = false);

/// Where something was written in a scene file.
struct FileLoc {
  std::string file;
  int line = 0;
  int column = 0;
  std::string str() const;  ///< "file:line:col"
  bool valid() const { return line > 0; }
};

/// An error in the scene description: reported with its location, exit code 2.
class SceneError : public std::runtime_error {
 public:
  SceneError(FileLoc loc, const std::string& msg);
  const FileLoc& loc() const { return loc_; }
  const std::string& message() const { return msg_; }

 private:
  FileLoc loc_;
  std::string msg_;
};

/// A failure while rendering (I/O, resources): exit code 1.
class RenderError : public std::runtime_error {
 public:
  explicit RenderError(const std::string& msg) : std::runtime_error(escapeForMessage(msg, true)) {}
};

/// Collects warnings. A warning with the same key is printed a few times, then
/// only counted; the summary says how many were suppressed. Thread-safe.
class Diagnostics {
 public:
  enum class Level { Quiet, Error, Warning, Info, Debug };

  void setLevel(Level l) { level_ = l; }
  Level level() const { return level_; }
  /// `key` groups repeats (e.g. "unknown request Patch").
  void warn(const std::string& key, const FileLoc& loc, const std::string& msg) { warn(key, loc, msg, kMaxRepeats); }
  /// The same, printed at most `shown` times (1: once; the rest counted).
  void warn(const std::string& key, const FileLoc& loc, const std::string& msg, int shown);
  void warn(const std::string& key, const std::string& msg) { warn(key, FileLoc{}, msg); }
  /// A message for -v (which file a texture or shader came from): printed
  /// at Level::Info, each text once; sent on to `infoTo` where one is set.
  void info(const std::string& msg);
  /// Where info() goes instead (a quiet check's Diagnostics sends it to the
  /// run's own, so -v says where things came from once).
  void forwardInfo(Diagnostics* to) { infoTo_ = to; }
  /// --strict: every warning is an error. A warning is not thrown where it
  /// is given (a shader's thread, inside a plugin's call); the first one is
  /// kept, the parse or frame stops at its next check (strictFailed()) and
  /// throwIfStrictFailed() makes it the scene error it is.
  void setStrict(bool on) { strict_ = on; }
  bool strict() const { return strict_; }
  bool strictFailed() const {
    std::lock_guard<std::mutex> lock(mu_);
    return !strictFirst_.msg.empty();
  }
  /// Throws the first warning as a SceneError (at its place), if there was one.
  void throwIfStrictFailed() const;
  /// Number of warnings ever issued with `key` (including suppressed ones).
  int count(const std::string& key) const;
  int totalWarnings() const;
  /// Prints "N more warnings of ..." lines for suppressed repeats.
  void printSummary() const;
  /// Every (key, count), for the stats.
  std::map<std::string, int> counts() const;
  /// Messages retained (for tests).
  std::vector<std::string> messages() const;
  /// Recording: every warning is also kept (key, place, text), so that it
  /// can be issued again into another Diagnostics (replay). False once more
  /// than `limit` were recorded (the record is then incomplete).
  void record(size_t limit) { recordLimit_ = limit; }
  bool recordComplete() const {
    std::lock_guard<std::mutex> lock(mu_);
    return !recordFull_;
  }
  bool replay(Diagnostics& into) const;

  static constexpr int kMaxRepeats = 3;

 private:
  mutable std::mutex mu_;
  std::map<std::string, int> counts_;
  std::vector<std::string> messages_;
  struct Event {
    std::string key;
    FileLoc loc;
    std::string msg;
    int shown = kMaxRepeats;
  };
  size_t recordLimit_ = 0;
  std::vector<Event> recorded_;
  std::set<std::string> infoSeen_;
  std::set<std::string> shownOnce_;  // keys printed once (warn with shown 1)
  bool strict_ = false;
  Event strictFirst_;
  Diagnostics* infoTo_ = nullptr;
  bool recordFull_ = false;
  Level level_ = Level::Warning;
};

}  // namespace spangle
