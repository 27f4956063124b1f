#include "render/frames.h"

#include "core/error.h"

#include <algorithm>
#include <cctype>
#include <set>

namespace spangle {

namespace {

[[noreturn]] void bad(const std::string& spec, const std::string& part, const std::string& why) {
  throw SceneError(FileLoc{}, "--frames \"" + spec + "\": \"" + part + "\" " + why);
}

long number(const std::string& spec, const std::string& part, const std::string& s) {
  if (s.empty() || s.size() > 9) bad(spec, part, "is not a frame number");
  size_t i = 0;
  if (s[0] == '-') i = 1;
  if (i == s.size()) bad(spec, part, "is not a frame number");
  for (size_t k = i; k < s.size(); ++k)
    if (!std::isdigit(static_cast<unsigned char>(s[k]))) bad(spec, part, "is not a frame number");
  return std::stol(s);
}

}  // namespace

std::vector<int> parseFrameList(const std::string& spec) {
  std::set<int> out;
  size_t start = 0;
  if (spec.empty()) bad(spec, spec, "is empty");
  while (start <= spec.size()) {
    size_t comma = spec.find(',', start);
    const std::string part = spec.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    if (part.empty()) bad(spec, part, "is an empty part");
    // a, a-b, a-bxs (the dash after the first character: "-3" is a number).
    const size_t dash = part.find('-', 1);
    if (dash == std::string::npos) {
      out.insert(int(number(spec, part, part)));
    } else {
      const size_t x = part.find('x', dash);
      const long a = number(spec, part, part.substr(0, dash));
      const long b = number(spec, part, part.substr(dash + 1, x == std::string::npos ? std::string::npos : x - dash - 1));
      const long step = x == std::string::npos ? 1 : number(spec, part, part.substr(x + 1));
      if (b < a) bad(spec, part, "runs backwards");
      if (step < 1) bad(spec, part, "has a step below 1");
      if ((b - a) / step > 10000000) bad(spec, part, "names too many frames");
      for (long f = a; f <= b; f += step) out.insert(int(f));
    }
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return std::vector<int>(out.begin(), out.end());
}

std::vector<int> selectFrames(const std::vector<int>& all, const std::vector<int>& frames) {
  std::vector<int> missing;
  for (int f : frames)
    if (std::find(all.begin(), all.end(), f) == all.end()) missing.push_back(f);
  if (!missing.empty()) {
    std::string m, have;
    for (size_t i = 0; i < missing.size() && i < 10; ++i) m += (i ? "," : "") + std::to_string(missing[i]);
    if (missing.size() > 10) m += ",...";
    if (all.empty()) have = "none";
    else have = std::to_string(*std::min_element(all.begin(), all.end())) + "-" +
                std::to_string(*std::max_element(all.begin(), all.end())) + " (" + std::to_string(all.size()) + " frames)";
    throw SceneError(FileLoc{}, "--frames: the scene has no frame " + m + "; it has " + have);
  }
  std::vector<int> out;
  for (int f : all)
    if (std::find(frames.begin(), frames.end(), f) != frames.end()) out.push_back(f);
  return out;
}

std::vector<int> chunkOf(const std::vector<int>& frames, int task, int count) {
  std::vector<int> out;
  if (count < 1 || task < 0 || task >= count) return out;
  for (size_t i = size_t(task); i < frames.size(); i += size_t(count)) out.push_back(frames[i]);
  return out;
}

}  // namespace spangle
