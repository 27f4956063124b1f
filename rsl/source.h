#pragma once
/// \file
/// RSL source as tokens: the C preprocessor (#include, #define with and
/// without arguments, #undef, #if/#ifdef/#ifndef/#elif/#else/#endif with
/// defined() and integer expressions, #pragma and #line ignored) and the
/// lexer, in one pass. Every token keeps the place it was written (for a
/// token from a macro, the place the macro was used), so errors name
/// file.sl:line:column and show that line.

#include "core/error.h"

#include <map>
#include <memory>
#include <string>
#include <vector>

namespace spangle::rsl {

struct Tok {
  enum Kind { Ident, Number, String, Punct, End };
  Kind kind = End;
  std::string text;  ///< identifier, punctuation, the string's contents, or the number as written
  double num = 0;
  FileLoc loc;
};

/// The source lines of every file read, for error messages with a caret.
class SourceLines {
 public:
  void add(const std::string& file, const std::string& text);
  /// The line (without its newline), "" if unknown.
  std::string line(const FileLoc& loc) const;

 private:
  std::map<std::string, std::vector<std::string>> lines_;
};

/// An error in a shader: its location, the line and a caret under the
/// column (SceneError's message holds all of it).
[[noreturn]] void fail(const SourceLines& src, const FileLoc& loc, const std::string& msg);

struct PreprocessOptions {
  std::vector<std::string> includeDirs;               ///< -I, searched after the including file's folder
  std::vector<std::pair<std::string, std::string>> defines;  ///< -D NAME[=VALUE]
};

/// Reads `path` and everything it includes into tokens (the last one End).
/// Also lists every file read (for the cache key). Throws SceneError.
std::vector<Tok> preprocessFile(const std::string& path, const PreprocessOptions& opts, SourceLines& lines,
                                std::vector<std::string>* filesRead = nullptr);
/// The same for text in memory named `name`.
std::vector<Tok> preprocessText(const std::string& text, const std::string& name, const PreprocessOptions& opts,
                                SourceLines& lines, std::vector<std::string>* filesRead = nullptr);

}  // namespace spangle::rsl
