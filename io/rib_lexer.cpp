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
  // "-": standard input (a pipe, a file redirected in), read as it comes.
  const int fd = path == "-" ? ::fcntl(0, F_DUPFD_CLOEXEC, 0) : ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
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

namespace {

constexpr size_t kMaxToken = 4096;
constexpr size_t kMaxString = size_t(64) << 20;

/// A name or number ends at white space, a bracket, a quote, a comment, a
/// control character or an encoded token (a byte with its top bit set).
inline bool isDelim(unsigned char c) {
  return c <= ' ' || c >= 0x80 || c == '[' || c == ']' || c == '"' || c == '#' || c == 127;
}
inline bool isSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }
inline bool isNameStart(unsigned char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_'; }
inline bool isNameChar(unsigned char c) { return isNameStart(c) || (c >= '0' && c <= '9'); }

}  // namespace

bool RibLexer::ensure(size_t n) {
  while (size_t(end_ - p_) < n && !eof_) {
    // The chunk the window points into is valid only until the next
    // more(): what is left of it is kept first.
    std::string left(p_, end_);
    const std::string_view more = in_->more();
    base_ = abs(p_);
    if (more.empty()) {
      eof_ = true;
      carry_ = std::move(left);
    } else if (left.empty()) {
      carry_.clear();
      buf_ = p_ = more.data();
      end_ = p_ + more.size();
      continue;
    } else {
      carry_ = std::move(left);
      carry_.append(more);
    }
    buf_ = p_ = carry_.data();
    end_ = p_ + carry_.size();
  }
  return p_ < end_;
}

void RibLexer::skipSpace() {
  bool comment = false;
  for (;;) {
    if (p_ == end_ && !ensure(1)) return;
    if (comment) {
      const void* nl = std::memchr(p_, '\n', size_t(end_ - p_));
      p_ = nl ? static_cast<const char*>(nl) : end_;
      comment = !nl;
      continue;
    }
    const char c = *p_;
    if (c == '\n') {
      ++p_;
      ++line_;
      lineStart_ = abs(p_);
    } else if (isSpace(c)) {
      ++p_;
    } else if (c == '#') {
      comment = true;
    } else {
      return;
    }
  }
}

/// A number at p_ ending at a delimiter, parsed in place: true and p_
/// past it, or false (p_ unchanged) for anything else (word() reads it).
bool RibLexer::fastNumber(double& v, bool* integer) {
  const char f = *p_;
  if (!((f >= '0' && f <= '9') || f == '-' || f == '.' || f == '+')) return false;
  const char* q = p_;
  for (;;) {
    while (q < end_ && !isDelim(static_cast<unsigned char>(*q))) ++q;
    if (q < end_ || eof_) break;
    const size_t k = size_t(q - p_);
    if (k > kMaxToken || !ensure(k + 1)) break;  // (the window moved)
    q = p_ + k;
  }
  if (q == end_ && !eof_) return false;  // longer than any number
  const char* b = p_;
  if (b < q && *b == '+') ++b;
  if (b == q || !((*b >= '0' && *b <= '9') || *b == '.' || (*b == '-' && b == p_))) return false;
  // Most numbers in RIB are short decimals: digits, a point, digits. With at
  // most 15 digits the digits are an exact double and 10^k (k <= 15) too,
  // so one division rounds exactly as from_chars would (Clinger's fast
  // path): the same bits, without its general machinery.
  {
    const char* c = b;
    const bool neg = c < q && *c == '-';
    if (neg) ++c;
    uint64_t m = 0;
    int digits = 0, frac = -1;
    for (; c < q; ++c) {
      if (*c >= '0' && *c <= '9') {
        m = m * 10 + uint64_t(*c - '0');
        ++digits;
        if (frac >= 0) ++frac;
      } else if (*c == '.' && frac < 0) {
        frac = 0;
      } else {
        break;
      }
    }
    if (c == q && digits > 0 && digits <= 15) {
      static constexpr double kPow10[] = {1e0, 1e1, 1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                          1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15};
      const double x = frac > 0 ? double(m) / kPow10[frac] : double(m);
      v = neg ? -x : x;
      if (integer) *integer = frac < 0 && digits <= 9 && !(neg && m == 0);
      p_ = q;
      return true;
    }
  }
  const auto r = std::from_chars(b, q, v);
  if (r.ec != std::errc() || r.ptr != q || !std::isfinite(v)) return false;
  if (integer) *integer = false;
  p_ = q;
  return true;
}

/// A run of non-delimiters: a name, a number, or a bad token.
Token RibLexer::word() {
  Token t;
  t.loc = here();
  if (fastNumber(t.num)) {
    t.kind = Token::Number;
    return t;
  }
  const char* q = p_;
  for (;;) {
    while (q < end_ && !isDelim(static_cast<unsigned char>(*q))) ++q;
    if (size_t(q - p_) > kMaxToken) throw SceneError(at(t.loc), "a token longer than 4096 characters");
    if (q < end_ || eof_) break;
    const size_t k = size_t(q - p_);
    if (!ensure(k + 1)) break;
    q = p_ + k;
  }
  t.text.assign(p_, q);
  p_ = q;
  if (isNameStart(static_cast<unsigned char>(t.text[0]))) {
    bool ok = true;
    for (char ch : t.text) ok = ok && isNameChar(static_cast<unsigned char>(ch));
    t.kind = ok ? Token::Name : Token::Bad;
    return t;
  }
  // Not a number fastNumber could read: out of range is an error, the rest
  // (1.2.3, -x, nan, inf) bad tokens.
  const char* b = t.text.data();
  const char* e = b + t.text.size();
  if (*b == '+') ++b;
  double v = 0;
  if (b != e && *b != '+' && std::from_chars(b, e, v).ec == std::errc::result_out_of_range)
    throw SceneError(at(t.loc), "number out of range: " + t.text);
  t.kind = Token::Bad;
  return t;
}

Token RibLexer::quoted() {
  Token t;
  t.loc = here();
  t.kind = Token::String;
  ++p_;
  std::string& s = t.text;
  auto unterminated = [&] {
    throw SceneError(at(t.loc), "unterminated string (no closing quote before the end of the input)");
  };
  for (;;) {
    if (p_ == end_ && !ensure(1)) unterminated();
    // Plain bytes up to a quote, a backslash or a newline, at once.
    const char* q = p_;
    while (q < end_ && *q != '"' && *q != '\\' && *q != '\n') ++q;
    s.append(p_, q);
    if (s.size() > kMaxString) throw SceneError(at(t.loc), "a string longer than 64 MB (an unterminated string?)");
    p_ = q;
    if (p_ == end_) continue;
    const char c = *p_++;
    if (c == '"') return t;
    if (c == '\n') {  // a string may span lines (Aqsis and PRMan read them so)
      s += '\n';
      ++line_;
      lineStart_ = abs(p_);
      continue;
    }
    // A backslash escape.
    if (p_ == end_ && !ensure(1)) unterminated();
    const char e = *p_;
    switch (e) {
      case 'n': s += '\n'; break;
      case 't': s += '\t'; break;
      case 'r': s += '\r'; break;
      case 'b': s += '\b'; break;
      case 'f': s += '\f'; break;
      case '\n':  // a line continued inside a string
        ++line_;
        lineStart_ = abs(p_ + 1);
        break;
      default:
        if (e >= '0' && e <= '7') {
          int v = 0;
          for (int k = 0; k < 3 && (p_ < end_ || ensure(1)) && *p_ >= '0' && *p_ <= '7'; ++k) v = v * 8 + (*p_++ - '0');
          s += char(v);
          continue;
        }
        s += e;
    }
    ++p_;
  }
}

void RibLexer::need(size_t n, const char* what) {
  if (size_t(end_ - p_) < n && (ensure(n), size_t(end_ - p_) < n))
    throw SceneError(at(code_), std::string("binary RIB: the input ends inside ") + what);
}

uint32_t RibLexer::bytesBE(int n) {
  uint32_t v = 0;
  for (int k = 0; k < n; ++k) v = (v << 8) | static_cast<unsigned char>(*p_++);
  return v;
}

double RibLexer::floatBE() {
  const uint32_t u = bytesBE(4);
  float f;
  std::memcpy(&f, &u, 4);
  if (!std::isfinite(f)) throw SceneError(at(code_), "binary RIB: an encoded number is not finite");
  return f;
}

std::string RibLexer::encodedString(size_t n) {
  if (n > kMaxString) throw SceneError(at(code_), "binary RIB: a string longer than 64 MB");
  std::string s;
  s.reserve(n);
  while (s.size() < n) {
    if (p_ == end_ && !ensure(1)) throw SceneError(at(code_), "binary RIB: the input ends inside an encoded string");
    const size_t k = std::min(n - s.size(), size_t(end_ - p_));
    s.append(p_, k);
    p_ += k;
  }
  return s;
}

/// An encoded token at p_ (RISpec 3.2, appendix C.2; codes in octal).
/// Definitions of requests and strings are kept and the next token read.
Token RibLexer::binary() {
  for (;;) {
    Token t;
    t.loc = code_ = here();
    const unsigned c = static_cast<unsigned char>(*p_);
    ++p_;
    if (c <= 0217) {
      // 0200 + 4d + w: a signed integer of w+1 bytes, most significant
      // first, its last d bytes after the point.
      const int w = int(c & 3) + 1, d = int(c >> 2) & 3;
      need(size_t(w), "an encoded number");
      const uint32_t u = bytesBE(w);
      const int64_t sv = (u & (uint32_t(1) << (8 * w - 1))) ? int64_t(u) - (int64_t(1) << (8 * w)) : int64_t(u);
      t.kind = Token::Number;
      t.num = double(sv) / double(uint64_t(1) << (8 * d));
      return t;
    }
    if (c <= 0243) {
      // 0220 + w: a string of w < 16 bytes; 0240 + l: its length in l+1
      // bytes first. No escapes.
      size_t n = c - 0220;
      if (c >= 0240) {
        need(c - 0240 + 1, "an encoded string's length");
        n = bytesBE(int(c - 0240) + 1);
      }
      t.kind = Token::String;
      t.text = encodedString(n);
      return t;
    }
    if (c == 0244 || c == 0245) {  // IEEE single or double, most significant byte first
      t.kind = Token::Number;
      if (c == 0244) {
        need(4, "an encoded float");
        t.num = floatBE();
        return t;
      }
      need(8, "an encoded double");
      const uint64_t hi = bytesBE(4), lo = bytesBE(4);
      const uint64_t u = (hi << 32) | lo;
      std::memcpy(&t.num, &u, 8);
      if (!std::isfinite(t.num)) throw SceneError(at(t.loc), "binary RIB: an encoded number is not finite");
      return t;
    }
    if (c == 0246) {  // a request by its code
      need(1, "an encoded request");
      const unsigned code = static_cast<unsigned char>(*p_++);
      if (code >= requests_.size() || requests_[code].empty())
        throw SceneError(at(t.loc), "binary RIB: request code " + std::to_string(code) + " used before it was defined");
      t.kind = Token::Name;
      t.text = requests_[code];
      return t;
    }
    if (c >= 0310 && c <= 0313) {  // an array of IEEE singles, its length in l+1 bytes
      need(c - 0310 + 1, "an encoded array's length");
      arrayLeft_ = bytesBE(int(c - 0310) + 1);
      t.kind = Token::LBracket;
      return t;
    }
    if (c == 0314 || c == 0315 || c == 0316) {
      // 0314 code string: defines a request; 0315 + w code string: a string
      // by a code of w+1 bytes.
      uint32_t code = 0;
      if (c == 0314) {
        need(1, "a request definition");
        code = static_cast<unsigned char>(*p_++);
      } else {
        need(c - 0315 + 1, "a string definition");
        code = bytesBE(int(c - 0315) + 1);
      }
      skipSpace();
      Token s = p_ < end_ && *p_ == '"' ? quoted() : (p_ < end_ && static_cast<unsigned char>(*p_) >= 0220 &&
                                                          static_cast<unsigned char>(*p_) <= 0243)
                                                             ? binary()
                                                             : Token{};
      if (s.kind != Token::String)
        throw SceneError(at(t.loc), std::string("binary RIB: a ") + (c == 0314 ? "request" : "string") +
                                        " definition without its string");
      if (c == 0314) {
        bool name = !s.text.empty() && isNameStart(static_cast<unsigned char>(s.text[0]));
        for (char ch : s.text) name = name && isNameChar(static_cast<unsigned char>(ch));
        if (!name) throw SceneError(at(t.loc), "binary RIB: request code " + std::to_string(code) + " defined as \"" + s.text + "\", not a request name");
        if (requests_.size() <= code) requests_.resize(256);
        requests_[code] = std::move(s.text);
      } else {
        if (code > 65535) throw SceneError(at(t.loc), "binary RIB: string code out of range");
        if (strings_.size() <= code) strings_.resize(code + 1);
        strings_[code] = std::move(s.text);
      }
      skipSpace();  // then the next token, encoded or not
      if (p_ == end_ || static_cast<unsigned char>(*p_) < 0200) return next();
      continue;
    }
    if (c == 0317 || c == 0320) {  // a string by its code
      need(c - 0317 + 1, "an encoded string reference");
      const uint32_t code = bytesBE(int(c - 0317) + 1);
      if (code >= strings_.size())
        throw SceneError(at(t.loc), "binary RIB: string code " + std::to_string(code) + " used before it was defined");
      t.kind = Token::String;
      t.text = strings_[code];
      return t;
    }
    char hex[8];
    std::snprintf(hex, sizeof hex, "%03o", c);
    throw SceneError(at(t.loc), std::string("binary RIB: reserved byte 0") + hex +
                                    " (not a code of RISpec 3.2, appendix C.2; a non-ASCII character outside a string?)");
  }
}

Token RibLexer::next() {
  if (arrayLeft_ >= 0) {  // inside an encoded float array
    Token t;
    t.loc = code_ = here();
    if (arrayLeft_ == 0) {
      arrayLeft_ = -1;
      t.kind = Token::RBracket;
      return t;
    }
    need(4, "an encoded float array");
    --arrayLeft_;
    t.kind = Token::Number;
    t.num = floatBE();
    return t;
  }
  if (!started_) {
    started_ = true;
    // A UTF-8 byte-order mark (editors write one) is neither binary RIB nor a token.
    if (ensure(3) && end_ - p_ >= 3 && std::memcmp(p_, "\xEF\xBB\xBF", 3) == 0) {
      p_ += 3;
      lineStart_ = 3;
    }
  }
  skipSpace();
  Token t;
  t.loc = here();
  if (p_ == end_) {
    t.kind = Token::End;
    return t;
  }
  const unsigned char c = static_cast<unsigned char>(*p_);
  if (c >= 0x80) return binary();
  if (c < 0x20 || c == 127) {  // NUL included: /dev/zero fails at its first byte
    char hex[8];
    std::snprintf(hex, sizeof hex, "0x%02x", c);
    throw SceneError(at(t.loc), std::string("control character ") + hex +
                                    " where a token was expected: this is not RIB (ASCII or binary)");
  }
  if (c == '[') {
    ++p_;
    t.kind = Token::LBracket;
    return t;
  }
  if (c == ']') {
    ++p_;
    t.kind = Token::RBracket;
    return t;
  }
  if (c == '"') return quoted();
  return word();
}

void RibLexer::numbers(std::vector<double>& out, std::vector<int>* ints) {
  auto toDoubles = [&] {
    if (!ints || ints->empty()) return;
    out.assign(ints->begin(), ints->end());
    std::vector<int>().swap(*ints);
  };
  for (;;) {
    if (arrayLeft_ > 0) {  // an encoded array: its floats at once
      toDoubles();
      const size_t n = size_t(arrayLeft_);
      out.reserve(out.size() + std::min(n, size_t(1) << 20));  // (the length is the input's word)
      code_ = here();
      for (size_t k = 0; k < n;) {
        checkpoint("reading RIB");
        need(4, "an encoded float array");
        const size_t m = std::min(n - k, size_t(end_ - p_) / 4);
        for (size_t i = 0; i < m; ++i) out.push_back(floatBE());
        k += m;
      }
      arrayLeft_ = 0;
      return;
    }
    if (arrayLeft_ == 0) return;
    if (((out.size() + (ints ? ints->size() : 0)) & 0xffff) == 0xffff) checkpoint("reading RIB");
    skipSpace();
    if (p_ == end_) return;
    const unsigned char c = static_cast<unsigned char>(*p_);
    double v;
    bool integer = false;
    if (c >= 0x80) {
      if (c > 0217 && c != 0244 && c != 0245) return;
      integer = c <= 0203;  // (0200-0203: integers of 1-4 bytes)
      v = binary().num;
      integer = integer && std::abs(v) < 2e9;
    } else if (!fastNumber(v, &integer)) {
      return;
    }
    if (ints && integer && out.empty()) {
      ints->push_back(int(v));
    } else {
      toDoubles();
      out.push_back(v);
    }
  }
}

}  // namespace spangle
