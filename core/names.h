#pragma once
/// \file
/// Names close to a misspelt one, for "did you mean" in messages.

#include <string>
#include <vector>

namespace spangle {

/// The candidates within a small edit distance of `name` (case aside: at
/// most 1 edit for names of up to 4 letters, 2 beyond), nearest first, at
/// most `most` of them, each once.
std::vector<std::string> similarNames(const std::string& name, const std::vector<std::string>& candidates,
                                      size_t most = 5);

/// " (did you mean \"a\" or \"b\"?)", or "" when nothing is close.
std::string didYouMean(const std::string& name, const std::vector<std::string>& candidates);

}  // namespace spangle
