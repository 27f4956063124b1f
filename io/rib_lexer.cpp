#include "io/rib_lexer.h"

#include "core/checkpoint.h"

#include <zlib.h>

#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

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

namespace {

/// A file descriptor's bytes, 1 MB at a time.
class FdInput final : public RibInput {
 public:
  FdInput(int fd, std::string path) : fd_(fd), path_(std::move(path)), buf_(size_t(1) << 20, '\0') {}
  ~FdInput() override { ::close(fd_); }
  std::string_view more() override {
    for (;;) {
      const ssize_t n = ::read(fd_, buf_.data(), buf_.size());
      if (n >= 0) return std::string_view(buf_.data(), size_t(n));
      if (errno != EINTR) throw SceneError(FileLoc{path_, 0, 0}, std::string("cannot read: ") + std::strerror(errno));
      checkpoint("reading RIB");  // a signal: interrupted?
    }
  }
  /// Puts bytes already read back in front (the magic-number test).
  std::string pending;

 private:
  int fd_;
  std::string path_;
  std::string buf_;
};

/// What an FdInput gives, inflated (gzip, concatenated members too).
class GzipInput final : public RibInput {
 public:
  GzipInput(std::unique_ptr<FdInput> raw, std::string first, std::string path, const char* what)
      : raw_(std::move(raw)), first_(std::move(first)), path_(std::move(path)), what_(what),
        out_(size_t(1) << 20, '\0') {
    if (inflateInit2(&z_, 16 + MAX_WBITS) != Z_OK) throw SceneError(FileLoc{path_, 0, 0}, "cannot start zlib");
    in_ = first_;
  }
  ~GzipInput() override { inflateEnd(&z_); }
  std::string_view more() override {
    for (;;) {
      if (done_) return {};
      if (z_.avail_in == 0) {
        if (in_.empty()) in_ = raw_->more();
        if (in_.empty()) {
          if (!ended_) damaged();
          done_ = true;  // the end of the last member, at the end of the file
          return {};
        }
        z_.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(in_.data()));
        z_.avail_in = uInt(in_.size());
        in_ = {};
      }
      if (ended_) {  // another member follows
        if (inflateReset(&z_) != Z_OK) damaged();
        ended_ = false;
      }
      z_.next_out = reinterpret_cast<Bytef*>(out_.data());
      z_.avail_out = uInt(out_.size());
      const int rc = inflate(&z_, Z_NO_FLUSH);
      if (rc == Z_STREAM_END) ended_ = true;
      else if (rc != Z_OK && rc != Z_BUF_ERROR) damaged();
      const size_t n = out_.size() - z_.avail_out;
      if (n > 0) return std::string_view(out_.data(), n);
    }
  }

 private:
  [[noreturn]] void damaged() {
    throw SceneError(FileLoc{path_, 0, 0}, std::string("the gzip-compressed ") + what_ + " is damaged or truncated" +
                                               (z_.msg ? std::string(" (") + z_.msg + ")" : std::string()));
  }
  std::unique_ptr<FdInput> raw_;
  std::string first_;
  std::string_view in_;
  std::string path_;
  const char* what_;
  std::string out_;
  z_stream z_{};
  bool ended_ = false, done_ = false;
};

/// The first chunk of a file again, then the rest.
class PrefixedInput final : public RibInput {
 public:
  PrefixedInput(std::unique_ptr<FdInput> raw, std::string first) : raw_(std::move(raw)), first_(std::move(first)) {}
  std::string_view more() override {
    if (!gaveFirst_) {
      gaveFirst_ = true;
      if (!first_.empty()) return first_;
    }
    return raw_->more();
  }

 private:
  std::unique_ptr<FdInput> raw_;
  std::string first_;
  bool gaveFirst_ = false;
};

class TextInput final : public RibInput {
 public:
  explicit TextInput(std::string_view t) : text_(t) {}
  std::string_view more() override {
    std::string_view t = text_;
    text_ = {};
    return t;
  }

 private:
  std::string_view text_;
};

}  // namespace

std::unique_ptr<RibInput> ribText(std::string_view text) { return std::make_unique<TextInput>(text); }

std::unique_ptr<RibInput> openRibFile(const std::string& path, const char* what) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw SceneError(FileLoc{path, 0, 0}, std::string("cannot open ") + what + ": " + std::strerror(errno));
  struct stat st {};
  if (fstat(fd, &st) != 0 || S_ISDIR(st.st_mode) || S_ISBLK(st.st_mode)) {
    ::close(fd);
    throw SceneError(FileLoc{path, 0, 0}, std::string("cannot read ") + what + ": " +
                                              (S_ISDIR(st.st_mode) ? "it is a directory" : "it is not a file"));
  }
  auto raw = std::make_unique<FdInput>(fd, path);
  // gzip by its magic bytes (the first two, which the first chunk holds
  // unless the input is a pipe that gave one byte: then read on).
  std::string first(raw->more());
  while (first.size() == 1) {
    const std::string_view more = raw->more();
    if (more.empty()) break;
    first += more;
  }
  if (first.size() >= 2 && uint8_t(first[0]) == 0x1f && uint8_t(first[1]) == 0x8b)
    return std::make_unique<GzipInput>(std::move(raw), std::move(first), path, what);
  return std::make_unique<PrefixedInput>(std::move(raw), std::move(first));
}

RibLexer::RibLexer(std::string_view src, std::string file)
    : own_(ribText(src)), in_(own_.get()), file_(std::move(file)) {}

RibLexer::RibLexer(RibInput& in, std::string file) : in_(&in), file_(std::move(file)) {}

RibLexer::~RibLexer() = default;

bool RibLexer::refill() {
  for (;;) {
    buf_ = in_->more();
    pos_ = 0;
    if (buf_.empty()) return false;
    if (!started_) {
      started_ = true;
      // A UTF-8 byte-order mark (editors write one) is not binary RIB.
      if (buf_.size() >= 3 && buf_.substr(0, 3) == "\xEF\xBB\xBF") buf_.remove_prefix(3);
      if (buf_.empty()) continue;
    }
    return true;
  }
}

void RibLexer::advance() {
  if (atEnd()) return;
  if (buf_[pos_] == '\n') {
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
      while (!atEnd() && peek() != '\n') advance();
    } else {
      break;
    }
  }
  Token t;
  t.loc = here();
  if (atEnd()) {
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
      if (atEnd()) throw SceneError(t.loc, "unterminated string (no closing quote before the end of the input)");
      char d = peek();
      if (d == '"') {
        advance();
        break;
      }
      if (d == '\\') {
        advance();
        if (atEnd()) throw SceneError(t.loc, "unterminated string (no closing quote before the end of the input)");
        char e = peek();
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
      // A string may span lines (Aqsis and PRMan read them so): the
      // newline is part of it.
      s += d;
      if (s.size() > (size_t(64) << 20))
        throw SceneError(t.loc, "a string longer than 64 MB (an unterminated string?)");
      advance();
    }
    t.kind = Token::String;
    t.text = std::move(s);
    return t;
  }
  // A run of non-delimiter characters: a name or a number.
  while (!atEnd() && !isDelim(peek())) {
    t.text += peek();
    if (t.text.size() > 4096) throw SceneError(t.loc, "a token longer than 4096 characters");
    advance();
  }
  if (t.text.empty()) throw SceneError(t.loc, "unexpected character");  // cannot happen; never loop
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
