#include "core/names.h"

#include <algorithm>
#include <cctype>

namespace spangle {

namespace {
size_t editDistance(const std::string& a, const std::string& b) {
  std::vector<size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const bool same = std::tolower(static_cast<unsigned char>(a[i - 1])) ==
                        std::tolower(static_cast<unsigned char>(b[j - 1]));
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (same ? 0 : 1)});
    }
    std::swap(prev, cur);
  }
  return prev[b.size()];
}
}  // namespace

std::vector<std::string> similarNames(const std::string& name, const std::vector<std::string>& candidates,
                                      size_t most) {
  const size_t limit = name.size() > 4 ? 2 : 1;
  std::vector<std::pair<size_t, std::string>> close;
  for (const std::string& c : candidates) {
    const size_t d = editDistance(name, c);
    if (d <= limit && std::none_of(close.begin(), close.end(), [&](const auto& x) { return x.second == c; }))
      close.emplace_back(d, c);
  }
  std::stable_sort(close.begin(), close.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
  std::vector<std::string> out;
  for (size_t i = 0; i < close.size() && i < most; ++i) out.push_back(close[i].second);
  return out;
}

std::string didYouMean(const std::string& name, const std::vector<std::string>& candidates) {
  const std::vector<std::string> close = similarNames(name, candidates);
  if (close.empty()) return "";
  std::string out = " (did you mean ";
  for (size_t i = 0; i < close.size(); ++i)
    out += (i == 0 ? "" : i + 1 == close.size() ? " or " : ", ") + ("\"" + close[i] + "\"");
  return out + "?)";
}

}  // namespace spangle
