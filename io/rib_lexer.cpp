#include "io/rib_lexer.h"

#include <cctype>
#include <charconv>
#include <cmath>

namespace spangle {

const char* tokenKindName(Token::Kind k) {
  switch (k) {
    case Token::Name: return "request name";
    case Token::Number: return "number";
    case Token::String: return "string";
    case Token::LBracket: return "'['";
    case Token::RBracket: return "']'";
    case Token::Bad: return "malformed token";
    case Token::End: return "end of file";
  }
  return "?";
}

RibLexer::RibLexer(std::string_view src, std::string file) : src_(src), file_(std::move(file)) {}

void RibLexer::advance() {
  if (pos_ >= src_.size()) return;
  if (src_[pos_] == '\n') {
    ++line_;
    col_ = 1;
  } else {
    ++col_;
  }
  ++pos_;
}

static bool isDelim(char c) {
  return c == '\0' || c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v' || c == '[' ||
         c == ']' || c == '"' || c == '#';
}

Token RibLexer::next() {
  // Skip white space and comments.
  for (;;) {
    char c = peek();
    if (c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v') {
      advance();
    } else if (c == '#') {
      while (pos_ < src_.size() && peek() != '\n') advance();
    } else {
      break;
    }
  }
  Token t;
  t.loc = here();
  if (pos_ >= src_.size()) {
    t.kind = Token::End;
    return t;
  }
  char c = peek();
  if (static_cast<unsigned char>(c) >= 0x80 || static_cast<unsigned char>(c) < 0x20) {  // NUL included
    throw SceneError(t.loc, "binary or non-ASCII data: binary RIB (the encoded form of RISpec 3.2, appendix C) is not supported; write it as ASCII RIB (catrib, or your exporter's ASCII option)");
  }
  if (c == '[') {
    advance();
    t.kind = Token::LBracket;
    return t;
  }
  if (c == ']') {
    advance();
    t.kind = Token::RBracket;
    return t;
  }
  if (c == '"') {
    advance();
    std::string s;
    for (;;) {
      if (pos_ >= src_.size()) throw SceneError(t.loc, "unterminated string");
      char d = peek();
      if (d == '"') {
        advance();
        break;
      }
      if (d == '\\') {
        advance();
        char e = peek();
        if (pos_ >= src_.size()) throw SceneError(t.loc, "unterminated string");
        switch (e) {
          case 'n': s += '\n'; break;
          case 't': s += '\t'; break;
          case 'r': s += '\r'; break;
          case 'b': s += '\b'; break;
          case 'f': s += '\f'; break;
          case '\n': break;  // line continuation inside a string
          default:
            if (e >= '0' && e <= '7') {
              int v = 0;
              for (int k = 0; k < 3 && peek() >= '0' && peek() <= '7'; ++k) {
                v = v * 8 + (peek() - '0');
                advance();
              }
              s += char(v);
              continue;
            }
            s += e;
        }
        advance();
        continue;
      }
      if (d == '\n') throw SceneError(t.loc, "unterminated string (newline before closing quote)");
      s += d;
      advance();
    }
    t.kind = Token::String;
    t.text = std::move(s);
    return t;
  }
  // A run of non-delimiter characters: a name or a number.
  size_t start = pos_;
  while (pos_ < src_.size() && !isDelim(peek())) advance();
  if (pos_ == start) throw SceneError(t.loc, "unexpected character");  // cannot happen; never loop
  t.text = std::string(src_.substr(start, pos_ - start));
  unsigned char first = static_cast<unsigned char>(t.text[0]);
  if (std::isalpha(first) || first == '_') {
    bool ok = true;
    for (char ch : t.text)
      if (!std::isalnum(static_cast<unsigned char>(ch)) && ch != '_') ok = false;
    t.kind = ok ? Token::Name : Token::Bad;
    return t;
  }
  // Numbers: [+-]digits[.digits][e[+-]digits], or .digits...
  const char* b = t.text.data();
  const char* e = b + t.text.size();
  if (*b == '+') ++b;
  double v = 0;
  auto r = std::from_chars(b, e, v);
  if (b == e || r.ec != std::errc() || r.ptr != e || *b == '+' || *b == 'i' || *b == 'n' || *b == 'I' ||
      *b == 'N') {
    if (r.ec == std::errc::result_out_of_range) throw SceneError(t.loc, "number out of range: " + t.text);
    t.kind = Token::Bad;
    return t;
  }
  if (!std::isfinite(v)) {
    t.kind = Token::Bad;
    return t;
  }
  t.kind = Token::Number;
  t.num = v;
  return t;
}

}  // namespace spangle
