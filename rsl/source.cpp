#include "rsl/source.h"

#include <cctype>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <sstream>

namespace spangle::rsl {

namespace fs = std::filesystem;

void SourceLines::add(const std::string& file, const std::string& text) {
  std::vector<std::string>& v = lines_[file];
  v.clear();
  std::string cur;
  for (char c : text) {
    if (c == '\n') {
      v.push_back(cur);
      cur.clear();
    } else if (c != '\r') {
      cur += c;
    }
  }
  v.push_back(cur);
}

std::string SourceLines::line(const FileLoc& loc) const {
  auto it = lines_.find(loc.file);
  if (it == lines_.end() || loc.line < 1 || size_t(loc.line) > it->second.size()) return "";
  return it->second[size_t(loc.line - 1)];
}

void fail(const SourceLines& src, const FileLoc& loc, const std::string& msg) {
  std::string text = msg;
  const std::string line = src.line(loc);
  if (!line.empty() && loc.column >= 1) {
    // The line, and a caret under the column (tabs kept so it lines up).
    std::string caret;
    for (int i = 0; i < loc.column - 1 && size_t(i) < line.size(); ++i) caret += line[size_t(i)] == '\t' ? '\t' : ' ';
    text += "\n    " + line + "\n    " + caret + "^";
  }
  throw SceneError(loc, text);
}

namespace {

constexpr int kMaxIncludeDepth = 64;
constexpr size_t kMaxTokens = size_t(1) << 24;   // a macro bomb ends here
constexpr size_t kMaxSourceBytes = size_t(64) << 20;

struct Macro {
  bool function = false;
  std::vector<std::string> params;
  bool variadic = false;
  std::vector<Tok> body;
  FileLoc loc;
};

/// One logical line of raw tokens (continuations joined).
struct Line {
  std::vector<Tok> toks;
  bool directive = false;  // began with '#'
  FileLoc loc;             // where the line begins
};

class Preprocessor {
 public:
  Preprocessor(const PreprocessOptions& o, SourceLines& lines, std::vector<std::string>* read)
      : opts_(o), lines_(lines), read_(read) {
    for (auto& [name, value] : o.defines) {
      Macro m;
      std::vector<Line> ls = lexText(value.empty() ? "1" : value, "<-D " + name + ">");
      for (auto& l : ls)
        for (auto& t : l.toks) m.body.push_back(t);
      macros_[name] = m;
    }
    // What every RSL compiler predefines, so shaders may test for it.
    Macro one;
    one.body.push_back(Tok{Tok::Number, "1", 1, FileLoc{}});
    macros_["SPANGLE"] = one;
  }

  void runFile(const std::string& path, int depth) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw SceneError(FileLoc{path, 0, 0}, "cannot open shader source " + path);
    std::stringstream ss;
    ss << in.rdbuf();
    runText(ss.str(), path, depth);
  }

  void runText(const std::string& text, const std::string& name, int depth) {
    total_ += text.size();
    if (total_ > kMaxSourceBytes) throw SceneError(FileLoc{name, 0, 0}, "shader sources larger than 64 MB in all");
    if (read_) read_->push_back(name);
    lines_.add(name, text);
    const std::vector<Line> ls = lexText(text, name);
    const size_t condDepth = conds_.size();
    std::vector<Tok> pending;
    auto flush = [&] {
      if (pending.empty()) return;
      std::set<std::string> off;
      expand(pending, 0, pending.size(), off, out_);
      pending.clear();
      if (out_.size() > kMaxTokens) fail(lines_, out_.back().loc, "the shader expands to more than 16M tokens");
    };
    for (const Line& l : ls) {
      if (!l.directive) {
        if (active()) pending.insert(pending.end(), l.toks.begin(), l.toks.end());
        continue;
      }
      flush();
      directive(l, name, depth);
    }
    flush();
    if (conds_.size() != condDepth) err(conds_.back().loc, "#if without #endif");
  }

  std::vector<Tok> take() {
    Tok end;
    end.kind = Tok::End;
    end.loc = lastLoc_;
    out_.push_back(end);
    return std::move(out_);
  }

 private:
  struct Cond {
    bool active;    // this branch is taken
    bool taken;     // some branch of this #if was taken
    bool parentOn;  // the enclosing text is active
    FileLoc loc;
  };

  bool active() const { return conds_.empty() || conds_.back().active; }

  [[noreturn]] void err(const FileLoc& loc, const std::string& msg) const { fail(lines_, loc, msg); }

  /// Raw tokens of a text, line by line (comments removed, continuations joined).
  std::vector<Line> lexText(const std::string& s, const std::string& file) {
    std::vector<Line> out;
    Line cur;
    int line = 1, col = 1;
    size_t i = 0;
    bool atLineStart = true;
    auto here = [&] { return FileLoc{file, line, col}; };
    auto adv = [&](size_t k = 1) {
      for (size_t j = 0; j < k && i < s.size(); ++j, ++i) {
        if (s[i] == '\n') ++line, col = 1;
        else ++col;
      }
    };
    auto endLine = [&] {
      if (!cur.toks.empty() || cur.directive) out.push_back(std::move(cur));
      cur = Line{};
      atLineStart = true;
    };
    while (i < s.size()) {
      const char c = s[i];
      if (c == '\\' && i + 1 < s.size() && (s[i + 1] == '\n' || (s[i + 1] == '\r' && i + 2 < s.size() && s[i + 2] == '\n'))) {
        adv(s[i + 1] == '\r' ? 3 : 2);  // a continued line
        continue;
      }
      if (c == '\n') {
        adv();
        endLine();
        continue;
      }
      if (c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v') {
        adv();
        continue;
      }
      if (c == '/' && i + 1 < s.size() && s[i + 1] == '/') {
        while (i < s.size() && s[i] != '\n') adv();
        continue;
      }
      if (c == '/' && i + 1 < s.size() && s[i + 1] == '*') {
        const FileLoc at = here();
        adv(2);
        while (i < s.size() && !(s[i] == '*' && i + 1 < s.size() && s[i + 1] == '/')) adv();
        if (i >= s.size()) {
          lines_.add(file, s);
          err(at, "unterminated comment");
        }
        adv(2);
        continue;
      }
      if (c == '#' && atLineStart) {
        cur.directive = true;
        cur.loc = here();
        atLineStart = false;
        adv();
        continue;
      }
      atLineStart = false;
      Tok t;
      t.loc = here();
      if (cur.toks.empty() && !cur.directive) cur.loc = t.loc;
      if (std::isalpha(static_cast<unsigned char>(c)) || c == '_') {
        size_t j = i;
        while (j < s.size() && (std::isalnum(static_cast<unsigned char>(s[j])) || s[j] == '_')) ++j;
        t.kind = Tok::Ident;
        t.text = s.substr(i, j - i);
        adv(j - i);
      } else if (std::isdigit(static_cast<unsigned char>(c)) ||
                 (c == '.' && i + 1 < s.size() && std::isdigit(static_cast<unsigned char>(s[i + 1])))) {
        size_t j = i;
        while (j < s.size() && std::isdigit(static_cast<unsigned char>(s[j]))) ++j;
        if (j < s.size() && s[j] == '.') {
          ++j;
          while (j < s.size() && std::isdigit(static_cast<unsigned char>(s[j]))) ++j;
        }
        if (j < s.size() && (s[j] == 'e' || s[j] == 'E')) {
          size_t k = j + 1;
          if (k < s.size() && (s[k] == '+' || s[k] == '-')) ++k;
          if (k < s.size() && std::isdigit(static_cast<unsigned char>(s[k]))) {
            j = k;
            while (j < s.size() && std::isdigit(static_cast<unsigned char>(s[j]))) ++j;
          }
        }
        t.kind = Tok::Number;
        t.text = s.substr(i, j - i);
        t.num = std::strtod(t.text.c_str(), nullptr);
        // A suffix some compilers allow (1.0f): dropped.
        if (j < s.size() && (s[j] == 'f' || s[j] == 'F')) ++j;
        adv(j - i);
      } else if (c == '"') {
        t.kind = Tok::String;
        adv();
        std::string v;
        for (;;) {
          if (i >= s.size() || s[i] == '\n') {
            lines_.add(file, s);
            err(t.loc, "unterminated string");
          }
          if (s[i] == '"') {
            adv();
            break;
          }
          if (s[i] == '\\' && i + 1 < s.size()) {
            const char e = s[i + 1];
            adv(2);
            switch (e) {
              case 'n': v += '\n'; break;
              case 't': v += '\t'; break;
              case 'r': v += '\r'; break;
              case '\\': v += '\\'; break;
              case '"': v += '"'; break;
              case '\n': break;
              default: v += '\\', v += e;
            }
            continue;
          }
          v += s[i];
          adv();
        }
        t.text = v;
      } else {
        static const char* two[] = {"==", "!=", "<=", ">=", "&&", "||", "+=", "-=", "*=", "/=", "++", "--", "##"};
        t.kind = Tok::Punct;
        t.text = std::string(1, c);
        for (const char* p : two)
          if (i + 1 < s.size() && c == p[0] && s[i + 1] == p[1]) t.text = p;
        if (std::string("+-*/^.,;(){}[]<>=!?:%&|~#").find(c) == std::string::npos) {
          lines_.add(file, s);
          err(t.loc, std::string("unexpected character '") + (std::isprint(static_cast<unsigned char>(c)) ? std::string(1, c)
                                                                  : escapeForMessage(std::string(1, c))) + "'");
        }
        adv(t.text.size());
      }
      cur.toks.push_back(std::move(t));
    }
    endLine();
    lastLoc_ = FileLoc{file, line, col};
    return out;
  }

  /// Expands macros in toks[b, e) into out; `off` are the macros being
  /// expanded (not expanded again inside themselves).
  void expand(const std::vector<Tok>& toks, size_t b, size_t e, std::set<std::string>& off, std::vector<Tok>& out) {
    for (size_t i = b; i < e; ++i) {
      const Tok& t = toks[i];
      if (out.size() > kMaxTokens) err(t.loc, "the shader expands to more than 16M tokens (a recursive macro?)");
      auto m = t.kind == Tok::Ident && !off.count(t.text) ? macros_.find(t.text) : macros_.end();
      if (m == macros_.end()) {
        out.push_back(t);
        continue;
      }
      const Macro mac = m->second;  // a copy: expansion may not change it, but keep it simple and safe
      if (!mac.function) {
        std::vector<Tok> body = mac.body;
        for (Tok& x : body) x.loc = t.loc;
        off.insert(t.text);
        expand(body, 0, body.size(), off, out);
        off.erase(t.text);
        continue;
      }
      if (i + 1 >= e || toks[i + 1].kind != Tok::Punct || toks[i + 1].text != "(") {
        out.push_back(t);  // a function-like macro's name alone is just a name
        continue;
      }
      // Arguments: balanced parentheses, split at top-level commas.
      std::vector<std::vector<Tok>> args(1);
      int level = 0;
      size_t j = i + 2;
      for (; j < e; ++j) {
        const Tok& a = toks[j];
        if (a.kind == Tok::Punct && a.text == "(") ++level;
        if (a.kind == Tok::Punct && a.text == ")") {
          if (level == 0) break;
          --level;
        }
        if (a.kind == Tok::Punct && a.text == "," && level == 0 &&
            !(mac.variadic && args.size() > mac.params.size())) {
          args.emplace_back();
          continue;
        }
        args.back().push_back(a);
      }
      if (j >= e) err(t.loc, "macro " + t.text + ": no ')' closes its arguments");
      if (args.size() == 1 && args[0].empty() && mac.params.empty()) args.clear();
      const size_t want = mac.params.size() + (mac.variadic ? 1 : 0);
      if (args.size() < want && mac.variadic && args.size() + 1 == want) args.emplace_back();
      if (args.size() != want)
        err(t.loc, "macro " + t.text + " takes " + std::to_string(mac.params.size()) + " argument" +
                       (mac.params.size() == 1 ? "" : "s") + ", given " + std::to_string(args.size()));
      std::vector<std::vector<Tok>> expanded(args.size());
      for (size_t k = 0; k < args.size(); ++k) expand(args[k], 0, args[k].size(), off, expanded[k]);
      std::vector<Tok> body;
      for (size_t k = 0; k < mac.body.size(); ++k) {
        const Tok& x = mac.body[k];
        // #param: the argument as a string.
        if (x.kind == Tok::Punct && x.text == "#" && k + 1 < mac.body.size() && mac.body[k + 1].kind == Tok::Ident) {
          const auto p = std::find(mac.params.begin(), mac.params.end(), mac.body[k + 1].text);
          if (p != mac.params.end()) {
            std::string s;
            for (const Tok& a : args[size_t(p - mac.params.begin())]) s += (s.empty() ? "" : " ") + a.text;
            body.push_back(Tok{Tok::String, s, 0, t.loc});
            ++k;
            continue;
          }
        }
        if (x.kind == Tok::Ident) {
          auto p = std::find(mac.params.begin(), mac.params.end(), x.text);
          if (p != mac.params.end()) {
            for (Tok a : expanded[size_t(p - mac.params.begin())]) body.push_back(a);
            continue;
          }
          if (mac.variadic && x.text == "__VA_ARGS__") {
            for (Tok a : expanded.back()) body.push_back(a);
            continue;
          }
        }
        Tok y = x;
        y.loc = t.loc;
        body.push_back(y);
      }
      off.insert(t.text);
      expand(body, 0, body.size(), off, out);
      off.erase(t.text);
      i = j;
    }
  }

  void directive(const Line& l, const std::string& file, int depth) {
    if (l.toks.empty()) return;  // a lone '#'
    const std::string d = l.toks[0].text;
    const FileLoc& at = l.toks[0].loc;
    auto rest = [&] { return std::vector<Tok>(l.toks.begin() + 1, l.toks.end()); };
    if (d == "if" || d == "ifdef" || d == "ifndef") {
      const bool parentOn = active();
      bool v = false;
      if (parentOn) {
        if (d == "if") v = evalCondition(rest(), at);
        else if (l.toks.size() < 2 || l.toks[1].kind != Tok::Ident) err(at, "#" + d + " needs a name");
        else v = macros_.count(l.toks[1].text) == (d == "ifdef" ? 1u : 0u);
      }
      conds_.push_back(Cond{parentOn && v, v, parentOn, at});
      return;
    }
    if (d == "elif") {
      if (conds_.empty()) err(at, "#elif without #if");
      Cond& c = conds_.back();
      if (c.taken || !c.parentOn) {
        c.active = false;
      } else {
        c.active = evalCondition(rest(), at);
        c.taken = c.active;
      }
      return;
    }
    if (d == "else") {
      if (conds_.empty()) err(at, "#else without #if");
      Cond& c = conds_.back();
      c.active = c.parentOn && !c.taken;
      c.taken = true;
      return;
    }
    if (d == "endif") {
      if (conds_.empty()) err(at, "#endif without #if");
      conds_.pop_back();
      return;
    }
    if (!active()) return;
    if (d == "define") {
      if (l.toks.size() < 2 || l.toks[1].kind != Tok::Ident) err(at, "#define needs a name");
      Macro m;
      m.loc = at;
      size_t k = 2;
      // A '(' right after the name (no space) makes a function-like macro.
      if (k < l.toks.size() && l.toks[k].text == "(" && l.toks[k].kind == Tok::Punct &&
          l.toks[k].loc.line == l.toks[1].loc.line &&
          l.toks[k].loc.column == l.toks[1].loc.column + int(l.toks[1].text.size())) {
        m.function = true;
        ++k;
        while (k < l.toks.size() && l.toks[k].text != ")") {
          if (l.toks[k].kind == Tok::Ident) m.params.push_back(l.toks[k].text);
          else if (l.toks[k].text == ".") m.variadic = true;  // ...
          else if (l.toks[k].text != ",") err(l.toks[k].loc, "#define: expected a parameter name");
          ++k;
        }
        if (k >= l.toks.size()) err(at, "#define: no ')' after the parameters");
        ++k;
      }
      m.body.assign(l.toks.begin() + long(k), l.toks.end());
      macros_[l.toks[1].text] = m;
      return;
    }
    if (d == "undef") {
      if (l.toks.size() >= 2) macros_.erase(l.toks[1].text);
      return;
    }
    if (d == "include") {
      if (l.toks.size() < 2) err(at, "#include needs a file");
      std::string name;
      if (l.toks[1].kind == Tok::String) {
        name = l.toks[1].text;
      } else if (l.toks[1].text == "<") {
        for (size_t k = 2; k < l.toks.size() && l.toks[k].text != ">"; ++k) name += l.toks[k].text;
      } else {
        err(l.toks[1].loc, "#include expects \"file\" or <file>");
      }
      if (depth + 1 > kMaxIncludeDepth) err(at, "#include nested more than 64 deep");
      std::vector<fs::path> tried;
      tried.push_back(fs::path(file).parent_path() / name);
      for (auto& dir : opts_.includeDirs) tried.push_back(fs::path(dir) / name);
      for (auto& p : tried) {
        std::error_code ec;
        if (fs::is_regular_file(p, ec)) return runFile(p.lexically_normal().string(), depth + 1);
      }
      std::string where;
      for (auto& p : tried) where += (where.empty() ? "" : ", ") + p.lexically_normal().string();
      err(l.toks[1].loc, "#include \"" + name + "\": not found (searched: " + where + ")");
    }
    if (d == "error") {
      std::string msg;
      for (size_t k = 1; k < l.toks.size(); ++k) msg += (k > 1 ? " " : "") + l.toks[k].text;
      err(at, "#error " + msg);
    }
    if (d == "pragma" || d == "line" || d == "warning" || d == "ident") return;
    err(at, "unknown preprocessor directive #" + d);
  }

  /// An #if expression: defined(), macros, integers (other names are 0).
  bool evalCondition(const std::vector<Tok>& in, const FileLoc& at) {
    std::vector<Tok> toks;
    for (size_t k = 0; k < in.size(); ++k) {
      if (in[k].kind == Tok::Ident && in[k].text == "defined") {
        std::string name;
        if (k + 1 < in.size() && in[k + 1].text == "(") {
          if (k + 3 >= in.size() || in[k + 3].text != ")") err(in[k].loc, "defined( needs a name and ')'");
          name = in[k + 2].text;
          k += 3;
        } else if (k + 1 < in.size()) {
          name = in[++k].text;
        }
        toks.push_back(Tok{Tok::Number, "", macros_.count(name) ? 1.0 : 0.0, in[k].loc});
        continue;
      }
      toks.push_back(in[k]);
    }
    std::vector<Tok> ex;
    std::set<std::string> off;
    expand(toks, 0, toks.size(), off, ex);
    CondParser cp{ex, 0, at, *this};
    const double v = cp.ternary();
    if (cp.p != ex.size()) err(ex[cp.p].loc, "#if: unexpected '" + ex[cp.p].text + "'");
    return v != 0;
  }

  /// #if's integer expressions, by precedence climbing (C's operators).
  struct CondParser {
    const std::vector<Tok>& ex;
    size_t p;
    FileLoc at;
    const Preprocessor& pp;
    bool is(const char* s) const { return p < ex.size() && ex[p].kind == Tok::Punct && ex[p].text == s; }
    double ternary() {
      const double c = binary(1);
      if (!is("?")) return c;
      ++p;
      const double a = ternary();
      if (!is(":")) pp.err(at, "#if: '?' without ':'");
      ++p;
      const double b = ternary();
      return c != 0 ? a : b;
    }
    static int prec(const std::string& op) {
      if (op == "||") return 1;
      if (op == "&&") return 2;
      if (op == "==" || op == "!=") return 3;
      if (op == "<" || op == ">" || op == "<=" || op == ">=") return 4;
      if (op == "+" || op == "-") return 5;
      if (op == "*" || op == "/" || op == "%") return 6;
      return -1;
    }
    double binary(int minPrec) {
      double lhs = unary();
      while (p < ex.size() && ex[p].kind == Tok::Punct && prec(ex[p].text) >= minPrec) {
        const std::string op = ex[p].text;
        const int pr = prec(op);
        ++p;
        const double rhs = binary(pr + 1);
        if (op == "||") lhs = (lhs != 0 || rhs != 0);
        else if (op == "&&") lhs = (lhs != 0 && rhs != 0);
        else if (op == "==") lhs = lhs == rhs;
        else if (op == "!=") lhs = lhs != rhs;
        else if (op == "<") lhs = lhs < rhs;
        else if (op == ">") lhs = lhs > rhs;
        else if (op == "<=") lhs = lhs <= rhs;
        else if (op == ">=") lhs = lhs >= rhs;
        else if (op == "+") lhs += rhs;
        else if (op == "-") lhs -= rhs;
        else if (op == "*") lhs *= rhs;
        else if (op == "/") lhs = rhs != 0 ? std::trunc(lhs / rhs) : 0;
        else lhs = rhs != 0 ? std::fmod(lhs, rhs) : 0;
      }
      return lhs;
    }
    double unary() {
      if (is("!")) return ++p, unary() == 0 ? 1.0 : 0.0;
      if (is("-")) return ++p, -unary();
      if (is("+")) return ++p, unary();
      if (p >= ex.size()) pp.err(at, "#if: the expression ends early");
      const Tok& t = ex[p++];
      if (t.kind == Tok::Number) return t.num;
      if (t.kind == Tok::Ident) return 0;  // an undefined name
      if (t.text == "(") {
        const double v = ternary();
        if (!is(")")) pp.err(t.loc, "#if: missing ')'");
        ++p;
        return v;
      }
      pp.err(t.loc, "#if: unexpected '" + t.text + "'");
    }
  };

  const PreprocessOptions& opts_;
  SourceLines& lines_;
  std::vector<std::string>* read_;
  std::map<std::string, Macro> macros_;
  std::vector<Cond> conds_;
  std::vector<Tok> out_;
  FileLoc lastLoc_;
  size_t total_ = 0;
};

}  // namespace

std::vector<Tok> preprocessFile(const std::string& path, const PreprocessOptions& opts, SourceLines& lines,
                                std::vector<std::string>* filesRead) {
  Preprocessor pp(opts, lines, filesRead);
  pp.runFile(path, 0);
  return pp.take();
}

std::vector<Tok> preprocessText(const std::string& text, const std::string& name, const PreprocessOptions& opts,
                                SourceLines& lines, std::vector<std::string>* filesRead) {
  Preprocessor pp(opts, lines, filesRead);
  pp.runText(text, name, 0);
  return pp.take();
}

}  // namespace spangle::rsl
