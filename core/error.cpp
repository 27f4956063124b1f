#include "core/error.h"

#include <cstdio>

namespace spangle {

namespace {
/// Escapes control characters; newlines are kept where `keepNewlines` (a
/// message's own line structure).
std::string escapeControls(std::string_view s, bool keepNewlines) {
  std::string out;
  out.reserve(s.size());
  for (unsigned char c : s) {
    if (c >= 0x20 && c != 0x7f) {
      out += char(c);
    } else if (c == '\n') {
      out += keepNewlines ? "\n" : "\\n";
    } else if (c == '\t') {
      out += keepNewlines ? "\t" : "\\t";
    } else {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", c);
      out += buf;
    }
  }
  return out;
}
}  // namespace

std::string escapeForMessage(std::string_view s, bool keepNewlines) { return escapeControls(s, keepNewlines); }

std::string FileLoc::str() const {
  if (!valid()) return file.empty() ? std::string("<unknown>") : file;
  return file + ":" + std::to_string(line) + ":" + std::to_string(column);
}

SceneError::SceneError(FileLoc loc, const std::string& msg)
    : std::runtime_error(escapeControls(
          (loc.file.empty() && !loc.valid() ? std::string("spangle") : loc.str()) + ": error: " + msg, true)),
      loc_(std::move(loc)),
      msg_(msg) {}

void Diagnostics::warn(const std::string& key, const FileLoc& loc, const std::string& msg, int shown) {
  std::lock_guard<std::mutex> lock(mu_);
  if (recordLimit_) {
    if (recorded_.size() < recordLimit_) recorded_.push_back(Event{key, loc, msg, shown});
    else recordFull_ = true;
  }
  int n = ++counts_[key];
  if (strict_) {
    if (strictFirst_.msg.empty()) {
      strictFirst_ = Event{key, loc, msg, shown};
      return;  // said once, as the error it becomes
    }
  }
  if (n > shown) {
    if (shown < kMaxRepeats && n == shown + 1) shownOnce_.insert(key);  // its summary counts from `shown`
    return;
  }
  std::string text = escapeControls(
      (loc.valid() || !loc.file.empty() ? loc.str() + ": " : std::string()) + "warning: " + msg, true);
  if (messages_.size() < 10000) messages_.push_back(text);
  if (level_ >= Level::Warning) std::fprintf(stderr, "%s\n", text.c_str());
}

void Diagnostics::throwIfStrictFailed() const {
  Event e;
  {
    std::lock_guard<std::mutex> lock(mu_);
    e = strictFirst_;
  }
  if (!e.msg.empty()) throw SceneError(e.loc, e.msg + " (--strict: a warning is an error)");
}

bool Diagnostics::replay(Diagnostics& into) const {
  std::vector<Event> events;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (recordFull_) return false;
    events = recorded_;
  }
  for (const Event& e : events) into.warn(e.key, e.loc, e.msg, e.shown);
  return true;
}

void Diagnostics::info(const std::string& msg) {
  if (infoTo_) return infoTo_->info(msg);
  if (level_ < Level::Info) return;
  std::lock_guard<std::mutex> lock(mu_);
  if (!infoSeen_.insert(msg).second) return;
  std::fprintf(stderr, "%s\n", escapeControls(msg, true).c_str());
}

int Diagnostics::count(const std::string& key) const {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = counts_.find(key);
  return it == counts_.end() ? 0 : it->second;
}

int Diagnostics::totalWarnings() const {
  std::lock_guard<std::mutex> lock(mu_);
  int t = 0;
  for (auto& [k, n] : counts_) t += n;
  return t;
}

void Diagnostics::printSummary() const {
  if (level_ < Level::Warning) return;
  std::lock_guard<std::mutex> lock(mu_);
  for (auto& [k, n] : counts_) {
    const int shown = shownOnce_.count(k) ? 1 : kMaxRepeats;
    if (n > shown) std::fprintf(stderr, "warning: %d more of \"%s\" not shown\n", n - shown, k.c_str());
  }
}

std::map<std::string, int> Diagnostics::counts() const {
  std::lock_guard<std::mutex> lock(mu_);
  return counts_;
}

std::vector<std::string> Diagnostics::messages() const {
  std::lock_guard<std::mutex> lock(mu_);
  return messages_;
}

}  // namespace spangle
