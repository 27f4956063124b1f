#include "rsl/ast.h"
#include "rsl/source.h"

#include <cmath>
#include <set>

namespace spangle::rsl {

const char* baseName(Base b) {
  switch (b) {
    case Base::Void: return "void";
    case Base::Float: return "float";
    case Base::String: return "string";
    case Base::Color: return "color";
    case Base::Point: return "point";
    case Base::Vector: return "vector";
    case Base::Normal: return "normal";
    case Base::Matrix: return "matrix";
  }
  return "?";
}

int components(Base b) {
  switch (b) {
    case Base::Void: return 0;
    case Base::Float:
    case Base::String: return 1;
    case Base::Matrix: return 16;
    default: return 3;
  }
}

std::string Type::str() const {
  std::string s = baseName(base);
  if (array > 0) s += "[" + std::to_string(array) + "]";
  if (array < 0) s += "[]";
  return s;
}

const char* shaderKindName(ShaderKind k) {
  switch (k) {
    case ShaderKind::None: return "function";
    case ShaderKind::Surface: return "surface";
    case ShaderKind::Displacement: return "displacement";
    case ShaderKind::Light: return "light";
    case ShaderKind::Volume: return "volume";
    case ShaderKind::Imager: return "imager";
  }
  return "?";
}

namespace {

bool typeName(const std::string& s, Base& b) {
  static const std::pair<const char*, Base> names[] = {
      {"float", Base::Float},   {"string", Base::String}, {"color", Base::Color},   {"point", Base::Point},
      {"vector", Base::Vector}, {"normal", Base::Normal}, {"matrix", Base::Matrix}, {"void", Base::Void}};
  for (auto& [n, v] : names)
    if (s == n) return b = v, true;
  return false;
}

ShaderKind shaderKind(const std::string& s) {
  if (s == "surface") return ShaderKind::Surface;
  if (s == "displacement") return ShaderKind::Displacement;
  if (s == "light") return ShaderKind::Light;
  if (s == "volume" || s == "atmosphere" || s == "interior" || s == "exterior") return ShaderKind::Volume;
  if (s == "imager") return ShaderKind::Imager;
  return ShaderKind::None;
}

/// A declaration of the same type and qualifiers, without a value.
VarDecl like(const VarDecl& p) {
  VarDecl d;
  d.type = p.type;
  d.detail = p.detail;
  d.output = p.output;
  d.isExtern = p.isExtern;
  d.loc = p.loc;
  return d;
}

class Parser {
 public:
  Parser(const std::vector<Tok>& t, const SourceLines& l) : t_(t), lines_(l) {}

  Unit unit() {
    Unit u;
    while (!at(Tok::End)) {
      if (punct(";")) continue;
      u.functions.push_back(definition());
    }
    return u;
  }

 private:
  const Tok& peek(size_t k = 0) const { return t_[std::min(p_ + k, t_.size() - 1)]; }
  bool at(Tok::Kind k) const { return peek().kind == k; }
  bool isPunct(const char* s, size_t k = 0) const { return peek(k).kind == Tok::Punct && peek(k).text == s; }
  bool isIdent(const char* s, size_t k = 0) const { return peek(k).kind == Tok::Ident && peek(k).text == s; }
  bool punct(const char* s) {
    if (!isPunct(s)) return false;
    ++p_;
    return true;
  }
  bool ident(const char* s) {
    if (!isIdent(s)) return false;
    ++p_;
    return true;
  }
  [[noreturn]] void err(const FileLoc& at, const std::string& msg) const { fail(lines_, at, msg); }
  [[noreturn]] void expected(const std::string& what) const {
    const Tok& t = peek();
    err(t.loc, "expected " + what + ", found " +
                   (t.kind == Tok::End ? std::string("the end of the file")
                                       : t.kind == Tok::String ? "a string" : "'" + t.text + "'"));
  }
  void need(const char* s) {
    if (!punct(s)) expected(std::string("'") + s + "'");
  }
  std::string name(const char* what) {
    if (!at(Tok::Ident)) expected(what);
    return t_[p_++].text;
  }
  bool isTypeWord(size_t k = 0) const {
    Base b;
    return peek(k).kind == Tok::Ident && typeName(peek(k).text, b);
  }
  bool startsDecl(size_t k = 0) const {
    const Tok& t = peek(k);
    if (t.kind != Tok::Ident) return false;
    return t.text == "uniform" || t.text == "varying" || t.text == "extern" || t.text == "output" || isTypeWord(k);
  }

  std::shared_ptr<Function> definition() {
    auto f = std::make_shared<Function>();
    f->loc = peek().loc;
    const ShaderKind k = at(Tok::Ident) ? shaderKind(peek().text) : ShaderKind::None;
    if (k != ShaderKind::None && peek(1).kind == Tok::Ident && isPunct("(", 2)) {
      ++p_;
      f->shader = k;
      f->ret.base = Base::Void;
    } else {
      Base b = Base::Void;
      if (isTypeWord()) {
        typeName(peek().text, b);
        ++p_;
      } else if (!(at(Tok::Ident) && isPunct("(", 1))) {
        expected("a shader or function definition (surface, displacement, light, volume, imager, or a type)");
      }
      f->ret.base = b;
    }
    f->loc = peek().loc;
    f->name = name("the shader's or function's name");
    need("(");
    formals(f->params);
    need(")");
    if (!isPunct("{")) expected("'{' to begin the body of " + f->name);
    f->body = block();
    return f;
  }

  /// Formals: definitions separated by ';' (RISpec) or ',' (as C writes them).
  void formals(std::vector<VarDecl>& out) {
    while (!isPunct(")")) {
      if (punct(";")) continue;
      VarDecl proto;
      proto.loc = peek().loc;
      for (;;) {
        if (ident("output")) proto.output = true;
        else if (ident("uniform")) proto.detail = Detail::Uniform;
        else if (ident("varying")) proto.detail = Detail::Varying;
        else break;
      }
      if (!isTypeWord()) expected("a parameter type (float, string, color, point, vector, normal, matrix)");
      typeName(t_[p_++].text, proto.type.base);
      for (;;) {
        VarDecl d = like(proto);
        d.loc = peek().loc;
        d.name = name("a parameter name");
        arraySuffix(d.type, true);
        if (punct("=")) d.init = d.type.array ? arrayInit() : expr();
        out.push_back(std::move(d));
        if (isPunct(",") && !startsDecl(1)) {
          ++p_;
          continue;
        }
        if (isPunct(",")) ++p_;  // a ',' before a new definition, as C writes it
        break;
      }
    }
  }

  void arraySuffix(Type& t, bool formal) {
    if (!punct("[")) return;
    if (punct("]")) {
      if (!formal) err(peek().loc, "an array needs its length");
      t.array = -1;
      return;
    }
    if (!at(Tok::Number)) expected("the array's length");
    const double n = t_[p_].num;
    if (n < 1 || n != std::floor(n) || n > 1e6) err(peek().loc, "an array's length must be a whole number from 1");
    t.array = int(n);
    ++p_;
    need("]");
  }

  ExprP arrayInit() {
    const FileLoc at = peek().loc;
    if (!punct("{")) return expr();
    auto e = std::make_unique<Expr>(Expr::Tuple, at);
    e->text = "{}";
    while (!punct("}")) {
      e->kids.push_back(expr());
      if (!isPunct("}")) need(",");
    }
    return e;
  }

  StmtP block() {
    auto b = std::make_unique<Stmt>(Stmt::Block, peek().loc);
    need("{");
    while (!punct("}")) {
      if (at(Tok::End)) expected("'}'");
      b->body.push_back(statement());
    }
    return b;
  }

  StmtP statement() {
    const FileLoc at = peek().loc;
    if (isPunct("{")) return block();
    if (punct(";")) return std::make_unique<Stmt>(Stmt::Block, at);
    if (peek().kind == Tok::Ident) {
      const std::string& w = peek().text;
      if (w == "if") {
        ++p_;
        auto s = std::make_unique<Stmt>(Stmt::If, at);
        need("(");
        s->exprs.push_back(expr());
        need(")");
        s->body.push_back(statement());
        if (ident("else")) s->body.push_back(statement());
        return s;
      }
      if (w == "while") {
        ++p_;
        auto s = std::make_unique<Stmt>(Stmt::While, at);
        need("(");
        s->exprs.push_back(expr());
        need(")");
        s->body.push_back(statement());
        return s;
      }
      if (w == "for") {
        ++p_;
        auto s = std::make_unique<Stmt>(Stmt::For, at);
        need("(");
        // init; cond; step (each may be empty; init may declare)
        if (startsDecl()) {
          s->body.push_back(declaration());  // ends with ';'
        } else {
          if (!isPunct(";")) s->exprs.push_back(expr());
          else s->exprs.push_back(nullptr);
          need(";");
        }
        if (s->body.empty()) s->body.push_back(nullptr);
        s->exprs.push_back(isPunct(";") ? nullptr : expr());
        need(";");
        s->exprs.push_back(isPunct(")") ? nullptr : expr());
        need(")");
        s->body.push_back(statement());
        return s;
      }
      if (w == "break" || w == "continue") {
        ++p_;
        auto s = std::make_unique<Stmt>(w == "break" ? Stmt::Break : Stmt::Continue, at);
        if (Parser::at(Tok::Number)) {
          s->level = int(t_[p_].num);
          if (s->level < 1) err(peek().loc, w + " needs a level of 1 or more");
          ++p_;
        }
        need(";");
        return s;
      }
      if (w == "return") {
        ++p_;
        auto s = std::make_unique<Stmt>(Stmt::Return, at);
        if (!isPunct(";")) s->exprs.push_back(expr());
        need(";");
        return s;
      }
      if ((w == "illuminance" || w == "illuminate" || w == "solar" || w == "gather") && isPunct("(", 1)) {
        ++p_;
        auto s = std::make_unique<Stmt>(w == "illuminance"  ? Stmt::Illuminance
                                        : w == "illuminate" ? Stmt::Illuminate
                                        : w == "solar"      ? Stmt::Solar
                                                            : Stmt::Gather,
                                        at);
        need("(");
        while (!punct(")")) {
          s->exprs.push_back(expr());
          if (!isPunct(")")) need(",");
        }
        s->body.push_back(statement());
        if (s->kind == Stmt::Gather && ident("else")) s->body.push_back(statement());
        return s;
      }
      // A function defined inside another: type name ( ...
      if ((isTypeWord() && peek(1).kind == Tok::Ident && isPunct("(", 2))) {
        auto s = std::make_unique<Stmt>(Stmt::FuncDef, at);
        s->func = definition();
        return s;
      }
      if (startsDecl()) return declaration();
    }
    auto s = std::make_unique<Stmt>(Stmt::ExprS, at);
    s->exprs.push_back(expr());
    need(";");
    return s;
  }

  StmtP declaration() {
    auto s = std::make_unique<Stmt>(Stmt::Decl, peek().loc);
    VarDecl proto;
    proto.loc = peek().loc;
    for (;;) {
      if (ident("extern")) proto.isExtern = true;
      else if (ident("uniform")) proto.detail = Detail::Uniform;
      else if (ident("varying")) proto.detail = Detail::Varying;
      else if (ident("output")) proto.output = true;
      else break;
    }
    if (!isTypeWord()) expected("a type");
    typeName(t_[p_++].text, proto.type.base);
    if (proto.type.base == Base::Void) err(proto.loc, "a variable cannot be void");
    for (;;) {
      VarDecl d = like(proto);
      d.loc = peek().loc;
      d.name = name("a variable name");
      arraySuffix(d.type, false);
      if (punct("=")) d.init = d.type.array ? arrayInit() : expr();
      s->decls.push_back(std::move(d));
      if (!punct(",")) break;
    }
    need(";");
    return s;
  }

  // ----------------------------------------------------------- expressions

  ExprP expr() { return assignment(); }

  ExprP assignment() {
    ExprP lhs = ternary();
    static const char* ops[] = {"=", "+=", "-=", "*=", "/="};
    for (const char* op : ops)
      if (isPunct(op)) {
        const FileLoc at = peek().loc;
        ++p_;
        if (lhs->kind != Expr::Var && lhs->kind != Expr::Index) err(lhs->loc, "only a variable can be assigned to");
        auto e = std::make_unique<Expr>(Expr::Assign, at);
        e->text = op;
        e->kids.push_back(std::move(lhs));
        e->kids.push_back(assignment());
        return e;
      }
    return lhs;
  }

  ExprP ternary() {
    ExprP c = binary(0);
    if (!isPunct("?")) return c;
    const FileLoc at = peek().loc;
    ++p_;
    auto e = std::make_unique<Expr>(Expr::Ternary, at);
    e->kids.push_back(std::move(c));
    e->kids.push_back(assignment());
    need(":");
    e->kids.push_back(assignment());
    return e;
  }

  /// RISpec's precedence, loosest first: || && (== !=) (< > <= >=) (+ -) ^ (* /) .
  static int prec(const std::string& op) {
    if (op == "||") return 0;
    if (op == "&&") return 1;
    if (op == "==" || op == "!=") return 2;
    if (op == "<" || op == ">" || op == "<=" || op == ">=") return 3;
    if (op == "+" || op == "-") return 4;
    if (op == "^") return 5;
    if (op == "*" || op == "/") return 6;
    if (op == ".") return 7;
    return -1;
  }

  ExprP binary(int minPrec) {
    ExprP lhs = unary();
    for (;;) {
      if (peek().kind != Tok::Punct) return lhs;
      const int pr = prec(peek().text);
      if (pr < 0 || pr < minPrec) return lhs;
      const FileLoc at = peek().loc;
      const std::string op = t_[p_++].text;
      ExprP rhs = binary(pr + 1);
      auto e = std::make_unique<Expr>(Expr::Binary, at);
      e->text = op;
      e->kids.push_back(std::move(lhs));
      e->kids.push_back(std::move(rhs));
      lhs = std::move(e);
    }
  }

  ExprP unary() {
    const FileLoc at = peek().loc;
    if (isPunct("-") || isPunct("!") || isPunct("+")) {
      const std::string op = t_[p_++].text;
      ExprP x = unary();
      if (op == "+") return x;
      auto e = std::make_unique<Expr>(Expr::Unary, at);
      e->text = op;
      e->kids.push_back(std::move(x));
      return e;
    }
    // A type cast: type ["space"] expression (not a declaration: those are
    // statements, and a function-style type name (float(x)) is a cast too).
    Base b;
    if (peek().kind == Tok::Ident && typeName(peek().text, b) && b != Base::Void) {
      ++p_;
      auto e = std::make_unique<Expr>(Expr::Cast, at);
      e->castBase = b;
      if (Parser::at(Tok::String) && b != Base::Float && b != Base::String) {
        e->space = t_[p_++].text;
        e->hasSpace = true;
      }
      e->kids.push_back(unary());
      return e;
    }
    return postfix(primary());
  }

  ExprP postfix(ExprP e) {
    while (isPunct("[")) {
      const FileLoc at = peek().loc;
      ++p_;
      auto ix = std::make_unique<Expr>(Expr::Index, at);
      ix->kids.push_back(std::move(e));
      ix->kids.push_back(expr());
      need("]");
      e = std::move(ix);
    }
    // x++ and x-- as statements some shaders use: x += 1.
    if (isPunct("++") || isPunct("--")) {
      const FileLoc at = peek().loc;
      const std::string op = t_[p_++].text == "++" ? "+=" : "-=";
      if (e->kind != Expr::Var && e->kind != Expr::Index) err(at, "only a variable can be incremented");
      auto a = std::make_unique<Expr>(Expr::Assign, at);
      a->text = op;
      a->kids.push_back(std::move(e));
      auto one = std::make_unique<Expr>(Expr::Num, at);
      one->num = 1;
      a->kids.push_back(std::move(one));
      return a;
    }
    return e;
  }

  ExprP primary() {
    const Tok& t = peek();
    const FileLoc at = t.loc;
    if (t.kind == Tok::Number) {
      ++p_;
      auto e = std::make_unique<Expr>(Expr::Num, at);
      e->num = t.num;
      return e;
    }
    if (t.kind == Tok::String) {
      ++p_;
      auto e = std::make_unique<Expr>(Expr::Str, at);
      e->text = t.text;
      // Adjacent string literals join, as in C.
      while (Parser::at(Tok::String)) e->text += t_[p_++].text;
      return e;
    }
    if (isPunct("++") || isPunct("--")) {
      const std::string op = t_[p_++].text == "++" ? "+=" : "-=";
      ExprP x = postfix(primary());
      auto a = std::make_unique<Expr>(Expr::Assign, at);
      a->text = op;
      a->kids.push_back(std::move(x));
      auto one = std::make_unique<Expr>(Expr::Num, at);
      one->num = 1;
      a->kids.push_back(std::move(one));
      return a;
    }
    if (t.kind == Tok::Ident) {
      static const std::set<std::string> reserved = {"if", "else", "while", "for", "break", "continue", "return",
                                                     "uniform", "varying", "output", "extern", "illuminance",
                                                     "illuminate", "solar", "gather"};
      if (reserved.count(t.text)) err(at, "'" + t.text + "' cannot be used in an expression");
      ++p_;
      if (isPunct("(")) {
        ++p_;
        auto e = std::make_unique<Expr>(Expr::Call, at);
        e->text = t.text;
        while (!punct(")")) {
          e->kids.push_back(expr());
          if (!isPunct(")")) need(",");
        }
        return e;
      }
      auto e = std::make_unique<Expr>(Expr::Var, at);
      e->text = t.text;
      return e;
    }
    if (isPunct("(")) {
      ++p_;
      ExprP first = expr();
      if (punct(")")) return first;
      // A tuple: (a, b, c) or sixteen numbers.
      auto e = std::make_unique<Expr>(Expr::Tuple, at);
      e->kids.push_back(std::move(first));
      while (punct(",")) e->kids.push_back(expr());
      need(")");
      if (e->kids.size() != 3 && e->kids.size() != 16)
        err(at, "a parenthesised list must have 3 values (a point or colour) or 16 (a matrix), not " +
                    std::to_string(e->kids.size()));
      return e;
    }
    expected("an expression");
  }

  const std::vector<Tok>& t_;
  const SourceLines& lines_;
  size_t p_ = 0;
};

}  // namespace

Unit parse(const std::vector<Tok>& toks, const SourceLines& lines) { return Parser(toks, lines).unit(); }

}  // namespace spangle::rsl
