#pragma once
/// \file
/// The RIB lexer: names, numbers, strings, brackets and comments, ASCII or
/// binary-encoded (RISpec 3.2 appendix C.2), each token with its
/// file:line:column. It reads its input as a stream of chunks (a
/// file, a gzip-compressed file, a pipe, or text in memory), so reading a
/// file never holds more of it than a chunk: white space, comments and a
/// gzip bomb of either cost nothing, and a file of NUL bytes (/dev/zero)
/// fails at its first byte.

#include "core/error.h"

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace spangle {

struct Token {
  enum Kind { Name, Number, String, LBracket, RBracket, Bad, End };
  Kind kind = End;
  std::string text;  ///< name, string contents, or the raw text of a bad token
  double num = 0;
  /// Where the token starts in the lexer's file (the file is the lexer's:
  /// a token does not copy its name).
  struct Pos {
    int line = 0, column = 0;
  } loc;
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

/// ASCII RIB and RISpec's binary encoding (appendix C.2: bytes with the top
/// bit set are encoded numbers, strings, float arrays and requests, freely
/// mixed with ASCII), token by token. Numbers are parsed in place (no
/// locale, no allocation); a file's bytes are scanned a chunk at a time,
/// with a token that straddles two chunks carried over whole.
class RibLexer {
 public:
  /// `src` must outlive the lexer.
  RibLexer(std::string_view src, std::string file);
  /// Reads `in` (which must outlive the lexer).
  RibLexer(RibInput& in, std::string file);
  ~RibLexer();
  /// The next token. Malformed numbers and stray characters come back as Bad
  /// (the parser decides whether that is an error); an unterminated string,
  /// a control character, a reserved or truncated binary code throws
  /// SceneError.
  Token next();
  /// Inside an array: appends the numbers that come next (ASCII or
  /// encoded) and stops before anything else, which next() then reads. The
  /// fast path for a mesh's arrays. With `ints`, integers (written without
  /// a point or exponent, 9 digits at most, not -0) go there for as long as
  /// `out` is empty; the first other number moves them into `out` as
  /// doubles (the same values) and the rest follows there: a mesh's
  /// indices are read as the integers they are.
  void numbers(std::vector<double>& out, std::vector<int>* ints = nullptr);
  const std::string& file() const { return file_; }
  FileLoc at(const Token::Pos& p) const { return FileLoc{file_, p.line, p.column}; }

 private:
  Token::Pos here() const { return Token::Pos{line_, int(abs(p_) - lineStart_) + 1}; }
  uint64_t abs(const char* q) const { return base_ + uint64_t(q - buf_); }
  /// Makes at least `n` bytes available from p_ unless the input ends
  /// first; false if none are left.
  bool ensure(size_t n);
  void skipSpace();
  bool fastNumber(double& v, bool* integer = nullptr);
  Token word();
  Token quoted();
  Token binary();
  uint32_t bytesBE(int n);
  double floatBE();  ///< an IEEE single, most significant byte first (finite)
  std::string encodedString(size_t n);
  void need(size_t n, const char* what);

  std::unique_ptr<RibInput> own_;  // the text input of the string constructor
  RibInput* in_ = nullptr;
  std::string file_;
  std::string carry_;          // the window when a token straddles chunks
  const char* buf_ = nullptr;  // the window [buf_, end_), p_ the next byte
  const char* p_ = nullptr;
  const char* end_ = nullptr;
  uint64_t base_ = 0;       // the window's offset in the input
  uint64_t lineStart_ = 0;  // the current line's first byte's offset
  int line_ = 1;
  bool eof_ = false, started_ = false;
  Token::Pos code_;          // where the encoded token being read starts
  int64_t arrayLeft_ = -1;  // floats left in an encoded array (-1: none)
  std::vector<std::string> requests_;  // encoded requests, by code
  std::vector<std::string> strings_;   // encoded strings, by code
};

}  // namespace spangle
