#include "io/rib_conditions.h"

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <regex>

namespace spangle {

namespace {

class Eval {
 public:
  Eval(const std::string& s, const CondLookup& lookup, const FileLoc& loc) : s_(s), lookup_(lookup), loc_(loc) {}

  bool run() {
    const CondValue v = orExpr();
    space();
    if (p_ != s_.size()) fail("unexpected \"" + s_.substr(p_) + "\"");
    return truth(v);
  }

 private:
  [[noreturn]] void fail(const std::string& why) const {
    throw SceneError(loc_, "IfBegin/ElseIf \"" + s_ + "\": " + why);
  }
  void space() {
    while (p_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[p_]))) ++p_;
  }
  bool eat(const char* op) {
    space();
    const size_t n = std::char_traits<char>::length(op);
    if (s_.compare(p_, n, op) != 0) return false;
    p_ += n;
    return true;
  }
  static bool truth(const CondValue& v) { return v.isNum ? v.num != 0 : !v.str.empty(); }
  static CondValue boolean(bool b) { return CondValue{true, b ? 1.0 : 0.0, ""}; }
  static std::string text(const CondValue& v) {
    if (!v.isNum) return v.str;
    char b[32];
    std::snprintf(b, sizeof b, "%g", v.num);
    return b;
  }

  CondValue orExpr() {
    CondValue v = andExpr();
    while (eat("||")) {
      const CondValue r = andExpr();
      v = boolean(truth(v) || truth(r));
    }
    return v;
  }
  CondValue andExpr() {
    CondValue v = notExpr();
    while (eat("&&")) {
      const CondValue r = notExpr();
      v = boolean(truth(v) && truth(r));
    }
    return v;
  }
  CondValue notExpr() {
    space();
    if (p_ < s_.size() && s_[p_] == '!' && (p_ + 1 >= s_.size() || s_[p_ + 1] != '=')) {
      ++p_;
      return boolean(!truth(notExpr()));
    }
    return compare();
  }
  CondValue compare() {
    const CondValue a = primary();
    for (const char* op : {"==", "!=", "<=", ">=", "=~", "<", ">"}) {
      if (!eat(op)) continue;
      const CondValue b = primary();
      const std::string o = op;
      if (o == "=~") {
        try {
          return boolean(std::regex_search(text(a), std::regex(text(b))));
        } catch (const std::regex_error&) {
          fail("\"" + text(b) + "\" is not a regular expression");
        }
      }
      // Numbers compare as numbers, anything else as text.
      const bool nums = a.isNum && b.isNum;
      const int c = nums ? (a.num < b.num ? -1 : a.num > b.num ? 1 : 0) : text(a).compare(text(b));
      if (o == "==") return boolean(c == 0);
      if (o == "!=") return boolean(c != 0);
      if (o == "<") return boolean(c < 0);
      if (o == ">") return boolean(c > 0);
      if (o == "<=") return boolean(c <= 0);
      return boolean(c >= 0);
    }
    return a;
  }
  CondValue primary() {
    space();
    if (p_ >= s_.size()) fail("ends where a value was expected");
    const char c = s_[p_];
    if (c == '(') {
      ++p_;
      const CondValue v = orExpr();
      if (!eat(")")) fail("a ( without its )");
      return v;
    }
    if (c == '\'' || c == '"') {
      const size_t end = s_.find(c, p_ + 1);
      if (end == std::string::npos) fail("an unterminated string");
      CondValue v{false, 0, s_.substr(p_ + 1, end - p_ - 1)};
      p_ = end + 1;
      return v;
    }
    if (c == '$') {
      ++p_;
      std::string name;
      if (p_ < s_.size() && s_[p_] == '(') {
        const size_t end = s_.find(')', p_);
        if (end == std::string::npos) fail("a $( without its )");
        name = s_.substr(p_ + 1, end - p_ - 1);
        p_ = end + 1;
      } else {
        while (p_ < s_.size() && (std::isalnum(static_cast<unsigned char>(s_[p_])) || s_[p_] == '_' || s_[p_] == ':'))
          name += s_[p_++];
      }
      if (name.empty()) fail("a $ without a name");
      CondValue v;
      if (!lookup_(name, v)) v = CondValue{};
      return v;
    }
    if (std::isdigit(static_cast<unsigned char>(c)) || c == '-' || c == '+' || c == '.') {
      char* end = nullptr;
      const double d = std::strtod(s_.c_str() + p_, &end);
      if (end == s_.c_str() + p_) fail("a malformed number");
      p_ = size_t(end - s_.c_str());
      return CondValue{true, d, ""};
    }
    // A bare word: true and false, else text.
    std::string w;
    while (p_ < s_.size() && (std::isalnum(static_cast<unsigned char>(s_[p_])) || s_[p_] == '_')) w += s_[p_++];
    if (w.empty()) fail("unexpected \"" + s_.substr(p_) + "\"");
    if (w == "true") return boolean(true);
    if (w == "false") return boolean(false);
    return CondValue{false, 0, w};
  }

  const std::string& s_;
  const CondLookup& lookup_;
  const FileLoc& loc_;
  size_t p_ = 0;
};

}  // namespace

bool evaluateCondition(const std::string& expr, const CondLookup& lookup, const FileLoc& loc) {
  return Eval(expr, lookup, loc).run();
}

}  // namespace spangle
