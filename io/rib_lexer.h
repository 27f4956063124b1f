#pragma once
/// \file
/// The RIB lexer: names, numbers, strings, brackets and comments, each token
/// with its file:line:column.

#include "core/error.h"

#include <string>
#include <string_view>

namespace spangle {

struct Token {
  enum Kind { Name, Number, String, LBracket, RBracket, Bad, End };
  Kind kind = End;
  std::string text;  ///< name, string contents, or the raw text of a number/bad token
  double num = 0;
  FileLoc loc;
};

const char* tokenKindName(Token::Kind k);

class RibLexer {
 public:
  /// `src` must outlive the lexer.
  RibLexer(std::string_view src, std::string file);
  /// The next token. Malformed numbers and stray characters come back as Bad
  /// (the parser decides whether that is an error); an unterminated string or
  /// binary-encoded RIB throws SceneError.
  Token next();

 private:
  FileLoc here() const { return FileLoc{file_, line_, col_}; }
  char peek(size_t k = 0) const { return pos_ + k < src_.size() ? src_[pos_ + k] : '\0'; }
  void advance();

  std::string_view src_;
  std::string file_;
  size_t pos_ = 0;
  int line_ = 1, col_ = 1;
};

}  // namespace spangle
