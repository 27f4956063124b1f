#pragma once
/// \file
/// The RIB lexer: names, numbers, strings, brackets and comments, each token
/// with its file:line:column. It reads its input as a stream of chunks (a
/// file, a gzip-compressed file, a pipe, or text in memory), so reading a
/// file never holds more of it than a chunk: white space, comments and a
/// gzip bomb of either cost nothing, and a file of NUL bytes (/dev/zero)
/// fails at its first byte.

#include "core/error.h"

#include <memory>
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

/// Bytes of RIB, chunk by chunk.
class RibInput {
 public:
  virtual ~RibInput() = default;
  /// The next chunk (valid until the next call); empty at the end. Throws
  /// SceneError if the input cannot be read (a damaged gzip stream).
  virtual std::string_view more() = 0;
};

/// The input of a file by path: plain or gzip-compressed (by its magic
/// bytes, whatever its name), a regular file, a pipe or a terminal; a
/// directory or a device is refused. `what` names it in errors ("scene
/// file", "archive"). Throws SceneError if it cannot be opened.
std::unique_ptr<RibInput> openRibFile(const std::string& path, const char* what);
/// Text in memory, one chunk (it must outlive the input).
std::unique_ptr<RibInput> ribText(std::string_view text);

class RibLexer {
 public:
  /// `src` must outlive the lexer.
  RibLexer(std::string_view src, std::string file);
  /// Reads `in` (which must outlive the lexer).
  RibLexer(RibInput& in, std::string file);
  ~RibLexer();
  /// The next token. Malformed numbers and stray characters come back as Bad
  /// (the parser decides whether that is an error); an unterminated string or
  /// binary-encoded RIB throws SceneError.
  Token next();

 private:
  FileLoc here() const { return FileLoc{file_, line_, col_}; }
  /// The current byte, '\0' at the end (test atEnd() to tell a NUL apart).
  char peek() { return pos_ < buf_.size() || refill() ? buf_[pos_] : '\0'; }
  bool atEnd() { return pos_ >= buf_.size() && !refill(); }
  bool refill();
  void advance();

  std::unique_ptr<RibInput> own_;  // the text input of the string constructor
  RibInput* in_ = nullptr;
  std::string_view buf_;
  std::string file_;
  size_t pos_ = 0;
  int line_ = 1, col_ = 1;
  bool started_ = false;  // a UTF-8 byte-order mark is skipped at the start
};

}  // namespace spangle
