// The RIB lexer's fast paths and RISpec's binary encoding (appendix C.2):
// tokens split across any chunk boundary read as the whole text does;
// numbers parsed in place give the bits std::from_chars gives; a scene
// written in binary (by an encoder written here from the appendix's
// table) renders exactly as its ASCII form; bad encodings are errors with
// their location.

#include "io/rib_lexer.h"
#include "test_util.h"

#include <gtest/gtest.h>

#include <charconv>
#include <cmath>
#include <map>
#include <cstring>
#include <random>

using namespace spangle;
using namespace spangle::test;

namespace {

/// Gives its text a few bytes at a time (sizes cycling through `sizes`).
class ChunkedInput final : public RibInput {
 public:
  ChunkedInput(std::string text, std::vector<size_t> sizes) : text_(std::move(text)), sizes_(std::move(sizes)) {}
  std::string_view more() override {
    if (at_ >= text_.size()) return {};
    const size_t n = std::min(sizes_[k_++ % sizes_.size()], text_.size() - at_);
    chunk_.assign(text_, at_, n);  // a copy: the lexer must not keep a view past the next call
    at_ += n;
    return chunk_;
  }

 private:
  std::string text_, chunk_;
  std::vector<size_t> sizes_;
  size_t at_ = 0, k_ = 0;
};

std::string describe(RibLexer& lex) {
  std::string out;
  for (;;) {
    Token t = lex.next();
    char num[64];
    std::snprintf(num, sizeof num, "%a", t.num);
    out += std::to_string(int(t.kind)) + "@" + std::to_string(t.loc.line) + ":" + std::to_string(t.loc.column) +
           "[" + t.text + "]" + (t.kind == Token::Number ? num : "") + "\n";
    if (t.kind == Token::End) return out;
  }
}

// --- An encoder from RISpec 3.2 appendix C.2's table (octal codes). ---
struct Encoder {
  std::string out;
  int nextRequest = 0;
  std::map<std::string, int> requests;
  void byte(unsigned v) { out += char(v & 0xff); }
  void be(uint64_t v, int n) {
    for (int k = n - 1; k >= 0; --k) byte(unsigned(v >> (8 * k)));
  }
  void request(const std::string& name) {
    auto it = requests.find(name);
    if (it == requests.end()) {  // 0314 code string: define, then use
      it = requests.emplace(name, nextRequest++).first;
      byte(0314);
      byte(unsigned(it->second));
      str(name);
    }
    byte(0246);
    byte(unsigned(it->second));
  }
  void str(const std::string& s) {
    if (s.size() < 16) {
      byte(0220 + unsigned(s.size()));
    } else {
      byte(0240 + 1);  // a 2-byte length
      be(s.size(), 2);
    }
    out += s;
  }
  /// 0200 + 4d + w: a signed integer of w+1 bytes, d of them after the point.
  void fixed(int64_t raw, int bytes, int d) {
    byte(0200 + unsigned(4 * d + bytes - 1));
    be(uint64_t(raw), bytes);
  }
  void f32(float f) {
    uint32_t u;
    std::memcpy(&u, &f, 4);
    byte(0244);
    be(u, 4);
  }
  void f64(double f) {
    uint64_t u;
    std::memcpy(&u, &f, 8);
    byte(0245);
    be(u, 8);
  }
  void floats(const std::vector<float>& v) {  // 0310 + l: an array, its length in l+1 bytes
    byte(0310 + 1);
    be(v.size(), 2);
    for (float f : v) {
      uint32_t u;
      std::memcpy(&u, &f, 4);
      be(u, 4);
    }
  }
  void defineString(int code, const std::string& s) {  // 0315: a 1-byte code
    byte(0315);
    byte(unsigned(code));
    str(s);
  }
  void stringRef(int code) {
    byte(0317);
    byte(unsigned(code));
  }
};

}  // namespace

TEST(RibLexer, TokensSplitAcrossAnyChunkBoundaryReadAsTheWholeText) {
  const std::string text =
      "\xEF\xBB\xBF# a comment that runs past a chunk\nFormat 640 480 1.0 # end\n"
      "Surface \"plas\\\"tic\" \"Kd\" [0.5] \"s\" \"two\nlines\\\n joined\" \"oct\\101\"\n"
      "PointsPolygons [4 3] [0 1 2 3 4 5 6] \"P\" [-1.25e-3 +2 .5 7. 123456789012345678 1e300 -0 1.5e]\n"
      "  Bad-token 1.2.3 ## structure\r\nWorldEnd";
  RibLexer whole(text, "f");
  const std::string expect = describe(whole);
  EXPECT_NE(expect.find("[two\nlines joined]"), std::string::npos) << expect;
  for (std::vector<size_t> sizes : {std::vector<size_t>{1}, {2}, {3}, {1, 5}, {7, 2, 1}, {13}, {64}}) {
    ChunkedInput in(text, sizes);
    RibLexer lex(in, "f");
    EXPECT_EQ(describe(lex), expect) << "chunks of " << sizes[0];
  }
}

TEST(RibLexer, ArraysOfNumbersReadAtOnceAcrossChunks) {
  std::string text = "[";
  std::vector<double> want;
  for (int k = 0; k < 5000; ++k) {
    char b[32];
    std::snprintf(b, sizeof b, k % 7 == 0 ? "%.0f " : "%.3f\n", (k % 7 == 0) ? k : (k - 2500) * 0.001);
    double v = 0;
    std::from_chars(b, b + std::strlen(b) - 1, v);
    want.push_back(v);
    text += b;
  }
  text += "] \"next\"";
  for (size_t chunk : {size_t(1), size_t(3), size_t(4096), size_t(1) << 20}) {
    ChunkedInput in(text, {chunk});
    RibLexer lex(in, "f");
    ASSERT_EQ(lex.next().kind, Token::LBracket);
    std::vector<double> got;
    lex.numbers(got);
    ASSERT_EQ(got.size(), want.size()) << chunk;
    for (size_t k = 0; k < want.size(); ++k) ASSERT_EQ(got[k], want[k]) << k;
    EXPECT_EQ(lex.next().kind, Token::RBracket);
    Token s = lex.next();
    EXPECT_EQ(s.text, "next");
    EXPECT_EQ(s.loc.line, 1 + int(std::count(text.begin(), text.end(), '\n'))) << "lines counted inside the array";
  }
}

// The lexer's short-decimal path must round exactly as the standard library
// does (Clinger's fast path): compare on random decimals of every length.
TEST(RibLexer, NumbersParseToTheBitsFromCharsGives) {
  std::mt19937_64 rng(7);
  int checked = 0;
  for (int k = 0; k < 200000; ++k) {
    std::string s;
    if (rng() % 3 == 0) s += '-';
    const int intDigits = int(rng() % 10), fracDigits = int(rng() % 12);
    for (int i = 0; i < intDigits; ++i) s += char('0' + rng() % 10);
    if (fracDigits > 0 || rng() % 4 == 0) s += '.';
    for (int i = 0; i < fracDigits; ++i) s += char('0' + rng() % 10);
    if (rng() % 8 == 0) s += "e" + std::to_string(int(rng() % 40) - 20);
    double ref = 0;
    const auto r = std::from_chars(s.data() + (s[0] == '-' && s.size() == 1), s.data() + s.size(), ref);
    if (r.ec != std::errc() || r.ptr != s.data() + s.size() || s == "-" || s == "." || s == "-.") continue;
    RibLexer lex(s, "f");
    Token t = lex.next();
    ASSERT_EQ(t.kind, Token::Number) << s;
    uint64_t a, b;
    std::memcpy(&a, &t.num, 8);
    std::memcpy(&b, &ref, 8);
    ASSERT_EQ(a, b) << s << ": " << t.num << " against " << ref;
    ++checked;
  }
  EXPECT_GT(checked, 150000);
}

TEST(BinaryRib, EncodedNumbersStringsAndRequestsDecode) {
  Encoder e;
  e.request("Format");
  e.fixed(-200, 2, 0);    // 0201: a signed 2-byte integer
  e.fixed(0x0180, 2, 1);  // 0205: one byte after the point: 1.5
  e.fixed(-1, 1, 0);      // 0200 0377: -1
  e.fixed(0x40, 1, 3);    // 0214: .__b = 0x40 / 2^24
  e.f32(0.1f);
  e.f64(0.1);
  e.defineString(3, "defined");
  e.stringRef(3);
  e.str(std::string(40, 'x'));
  e.floats({1.f, -2.5f, 3.f});
  e.out += " WorldEnd";  // ASCII mixed in
  RibLexer lex(e.out, "b.rib");
  Token t = lex.next();
  EXPECT_EQ(t.kind, Token::Name);
  EXPECT_EQ(t.text, "Format");
  EXPECT_EQ(lex.next().num, -200);
  EXPECT_EQ(lex.next().num, 1.5);
  EXPECT_EQ(lex.next().num, -1);
  EXPECT_EQ(lex.next().num, 64.0 / 16777216.0);
  EXPECT_EQ(lex.next().num, double(0.1f));
  EXPECT_EQ(lex.next().num, 0.1);
  t = lex.next();
  EXPECT_EQ(t.kind, Token::String);
  EXPECT_EQ(t.text, "defined");
  EXPECT_EQ(lex.next().text, std::string(40, 'x'));
  EXPECT_EQ(lex.next().kind, Token::LBracket);
  std::vector<double> v;
  lex.numbers(v);
  EXPECT_EQ(v, (std::vector<double>{1, -2.5, 3}));
  EXPECT_EQ(lex.next().kind, Token::RBracket);
  t = lex.next();
  EXPECT_EQ(t.text, "WorldEnd");
  EXPECT_EQ(lex.next().kind, Token::End);
}

// A scene in binary renders the same pixels as its ASCII text (values
// chosen exact in float so both forms carry the same numbers).
TEST(BinaryRib, ASceneInBinaryRendersAsItsAsciiForm) {
  const std::string ascii =
      "Format 48 32 1\nPixelSamples 2 2\nProjection \"perspective\" \"fov\" [40]\nTranslate 0 0 5\nWorldBegin\n"
      "LightSource \"distantlight\" 1 \"from\" [0 1 -1] \"to\" [0 0 0]\nColor [1 0.5 0.25]\nSurface \"plastic\"\n"
      "AttributeBegin\nTranslate -1.5 0 0\nSphere 1 -1 1 360\nAttributeEnd\n"
      "Polygon \"P\" [0 -1 0  2 -1 0  2 1 0  0 1 0]\nWorldEnd\n";
  Encoder e;
  e.request("Format"), e.fixed(48, 1, 0), e.fixed(32, 2, 0), e.fixed(1, 1, 0);
  e.request("PixelSamples"), e.fixed(2, 1, 0), e.f32(2);
  e.request("Projection"), e.str("perspective"), e.defineString(1, "fov"), e.stringRef(1), e.floats({40});
  e.request("Translate"), e.fixed(0, 1, 0), e.fixed(0, 1, 0), e.f64(5);
  e.request("WorldBegin");
  e.out += "LightSource \"distantlight\" 1 \"from\" [0 1 -1] \"to\" [0 0 0]\n";  // ASCII between encoded requests
  e.request("Color"), e.floats({1, 0.5f, 0.25f});
  e.request("Surface"), e.str("plastic");
  e.request("AttributeBegin");
  e.request("Translate"), e.fixed(-0x0180, 2, 1), e.fixed(0, 1, 0), e.fixed(0, 1, 0);  // -1.5 in fixed point
  e.request("Sphere"), e.fixed(1, 1, 0), e.fixed(-1, 1, 0), e.fixed(1, 1, 0), e.fixed(360, 2, 0);
  e.request("AttributeEnd");
  e.request("Polygon"), e.str("P"), e.floats({0, -1, 0, 2, -1, 0, 2, 1, 0, 0, 1, 0});
  e.request("WorldEnd");
  const Rendered a = renderRib(ascii, 1), b = renderRib(e.out, 2);
  ASSERT_EQ(a.width(), 48);
  ASSERT_EQ(b.width(), 48);
  ASSERT_EQ(b.height(), 32);
  float lit = 0;
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 48; ++x)
      for (int c = 0; c < 4; ++c) {
        ASSERT_EQ(a.px(x, y)[c], b.px(x, y)[c]) << x << "," << y;
        lit += b.px(x, y)[c];
      }
  EXPECT_GT(lit, 100.f) << "both pictures blank";
  // A different number in the binary form changes the picture (the
  // comparison can fail).
  Encoder f = e;
  const size_t at = f.out.find(std::string("\x81\x01\x68", 3));  // the sphere's 360
  ASSERT_NE(at, std::string::npos);
  f.out[at + 1] = 0, f.out[at + 2] = char(0xb4);  // 180 degrees
  const Rendered c = renderRib(f.out, 1);
  int differ = 0;
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 48; ++x) differ += a.px(x, y)[3] != c.px(x, y)[3];
  EXPECT_GT(differ, 10);
}

TEST(BinaryRib, BadEncodingsAreErrorsWithTheirLocation) {
  auto error = [](const std::string& bytes) {
    try {
      renderRib(bytes, 1);
    } catch (const SceneError& e) {
      return e.loc().str() + " " + e.message();
    }
    return std::string("no error");
  };
  Encoder e;
  e.request("WorldBegin");
  const std::string start = e.out;
  EXPECT_NE(error(start + "\n\244\1\2").find("test.rib:2:1"), std::string::npos) << error(start + "\n\244\1\2");
  EXPECT_NE(error(start + "\n\244\1\2").find("ends inside an encoded float"), std::string::npos);
  EXPECT_NE(error(start + "\n \247").find("reserved byte 0247"), std::string::npos) << error(start + "\n \247");
  EXPECT_NE(error(std::string("\246\7")).find("request code 7 used before it was defined"), std::string::npos);
  EXPECT_NE(error(std::string("\317\11")).find("string code 9 used before"), std::string::npos);
  EXPECT_NE(error(start + "\311\377\377").find("ends inside an encoded float array"), std::string::npos);
  EXPECT_NE(error(std::string("\314\1\223a b")).find("not a request name"), std::string::npos);
  EXPECT_NE(error(start + std::string("\244\177\200\0\0", 5)).find("not finite"), std::string::npos);  // +inf
}

// A mesh's indices are read as the integers they are (half the memory of
// doubles, no conversion); the first number that is not one turns the
// array into doubles of the same values (-0 stays -0).
TEST(RibLexer, IntegerArraysAreReadAsIntegers) {
  auto read = [](const std::string& text, std::vector<double>& d, std::vector<int>& i) {
    RibLexer lex(text, "f");
    EXPECT_EQ(lex.next().kind, Token::LBracket);
    lex.numbers(d, &i);
    EXPECT_EQ(lex.next().kind, Token::RBracket) << text;
  };
  std::vector<double> d;
  std::vector<int> i;
  read("[0 1 -2 123456789 +7]", d, i);
  EXPECT_TRUE(d.empty());
  EXPECT_EQ(i, (std::vector<int>{0, 1, -2, 123456789, 7}));
  d.clear(), i.clear();
  read("[0 1 2.5 3]", d, i);
  EXPECT_TRUE(i.empty());
  EXPECT_EQ(d, (std::vector<double>{0, 1, 2.5, 3}));
  d.clear(), i.clear();
  read("[1 -0 2]", d, i);
  ASSERT_EQ(d.size(), 3u);
  EXPECT_TRUE(std::signbit(d[1])) << "-0 read as an integer lost its sign";
  d.clear(), i.clear();
  read("[1 1234567890 1e2]", d, i);  // 10 digits: not an int for sure; 1e2: a float
  EXPECT_EQ(d, (std::vector<double>{1, 1234567890, 100}));
  Encoder e;  // encoded integers too, and a float array after them
  e.out = "[";
  e.fixed(-300, 2, 0), e.fixed(5, 1, 0);
  e.out += "]";
  d.clear(), i.clear();
  read(e.out, d, i);
  EXPECT_EQ(i, (std::vector<int>{-300, 5}));
}
