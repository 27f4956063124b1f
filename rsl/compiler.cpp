#include "rsl/compiler.h"

#include "rsl/library.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <set>

namespace spangle::rsl {

const char* globalName(Global g) {
  static const char* names[] = {"P",  "N",  "Ng", "I",  "E",  "dPdu", "dPdv", "u",      "v",     "du",    "dv",
                                "s",  "t",  "Cs", "Os", "Ci", "Oi",   "L",    "Cl",     "Ps",    "Ns",    "time",
                                "ncomps", "alpha", "dtime"};
  return names[int(g)];
}

namespace {

struct GlobalInfo {
  Global g;
  Base base;
  bool varying;
};
const GlobalInfo kGlobals[] = {
    {Global::P, Base::Point, true},      {Global::N, Base::Normal, true},     {Global::Ng, Base::Normal, true},
    {Global::I, Base::Vector, true},     {Global::E, Base::Point, false},     {Global::dPdu, Base::Vector, true},
    {Global::dPdv, Base::Vector, true},  {Global::u, Base::Float, true},      {Global::v, Base::Float, true},
    {Global::du, Base::Float, false},    {Global::dv, Base::Float, false},    {Global::s, Base::Float, true},
    {Global::t, Base::Float, true},      {Global::Cs, Base::Color, true},     {Global::Os, Base::Color, true},
    {Global::Ci, Base::Color, true},     {Global::Oi, Base::Color, true},     {Global::L, Base::Vector, true},
    {Global::Cl, Base::Color, true},     {Global::Ps, Base::Point, true},     {Global::Ns, Base::Normal, true},
    {Global::time, Base::Float, false},  {Global::ncomps, Base::Float, false}, {Global::alpha, Base::Float, true},
    {Global::dtime, Base::Float, false},
};

/// The standard variables a kind of shader may write.
bool writable(ShaderKind k, Global g) {
  switch (k) {
    case ShaderKind::Surface: return g == Global::Ci || g == Global::Oi || g == Global::N || g == Global::P;
    case ShaderKind::Displacement: return g == Global::P || g == Global::N;
    case ShaderKind::Light: return g == Global::Cl || g == Global::L;
    case ShaderKind::Volume: return g == Global::Ci || g == Global::Oi;
    case ShaderKind::Imager: return g == Global::Ci || g == Global::Oi || g == Global::alpha;
    default: return false;
  }
}

/// A value in the making: a register and what it holds.
struct V {
  int reg = -1;
  Type type;
  bool varying = false;
};

struct Sym {
  int reg = -1;
  Type type;
  bool varying = false;
  Detail declared = Detail::Default;
  bool readOnly = false;
  int global = -1;
  std::string key;  ///< the declaration's identity in this inlining (for the varying fixpoint)
};

class Compiler {
 public:
  Compiler(const Unit& u, const SourceLines& src, std::set<std::string>& forced)
      : unit_(u), src_(src), forced_(forced) {}

  bool again() const { return again_; }

  Program shader(const Function& f) {
    P_ = Program{};
    P_.name = f.name;
    P_.kind = f.shader;
    P_.source = f.loc.file;
    for (int& r : P_.globalReg) r = -1;
    scopes_.assign(1, {});
    funcs_.assign(1, {});
    for (const auto& fn : unit_.functions)
      if (fn->shader == ShaderKind::None) funcs_[0][fn->name].push_back(fn);
    kind_ = f.shader;
    // Globals, as registers bound to the grid's standard variables.
    for (const GlobalInfo& gi : kGlobals) {
      if (!visible(gi.g)) continue;
      Reg r;
      r.base = gi.base;
      r.comps = components(gi.base);
      r.varying = gi.varying;
      r.global = int(gi.g);
      r.name = globalName(gi.g);
      const int id = addReg(r);
      P_.globalReg[int(gi.g)] = id;
      Sym s;
      s.reg = id;
      s.type.base = gi.base;
      s.varying = gi.varying;
      s.readOnly = !writable(kind_, gi.g);
      s.global = int(gi.g);
      // Inside a surface's illuminance, L and Cl are the light's (read-only).
      if (kind_ != ShaderKind::Light && (gi.g == Global::L || gi.g == Global::Cl)) s.readOnly = true;
      scopes_[0][globalName(gi.g)] = s;
    }
    scopes_.emplace_back();
    // Parameters: registers of their own; defaults computed where not given.
    for (const VarDecl& d : f.params) {
      ParamInfo pi;
      pi.name = d.name;
      pi.type = d.type;
      pi.output = d.output;
      if (d.type.array < 0) err(d.loc, "a shader parameter needs an array length");
      // RISpec: shader parameters are uniform unless declared varying.
      const bool varying = d.detail == Detail::Varying;
      pi.varying = varying;
      Reg r;
      r.base = d.type.base;
      r.comps = components(d.type.base);
      r.elems = std::max(1, d.type.array);
      r.varying = varying;
      r.param = int(P_.params.size());
      r.name = d.name;
      const int reg = addReg(r);
      pi.reg = reg;
      if (scopes_.back().count(d.name)) err(d.loc, "parameter \"" + d.name + "\" is declared twice");
      Sym s;
      s.reg = reg;
      s.type = d.type;
      s.varying = varying;
      s.declared = d.detail == Detail::Default ? Detail::Uniform : d.detail;
      s.key = "param:" + d.name;
      P_.params.push_back(pi);
      // The default: constants where it is one, else computed when the
      // parameter is not given.
      const int p = int(P_.params.size()) - 1;
      const size_t skip = emit(Op::ParamGiven, reg, -1, -1, -1, p, d.loc);
      if (d.init) {
        if (!constantDefault(d, P_.params[size_t(p)])) P_.params[size_t(p)].computedDefault = true;
        initialize(s, d, false, !varying);
      } else {
        P_.params[size_t(p)].constDefault.assign(size_t(r.comps * r.elems), 0.f);
      }
      patch(skip);
      scopes_.back()[d.name] = s;
    }
    // A light without illuminate or solar is an ambient light.
    if (kind_ == ShaderKind::Light && !has(*f.body, Stmt::Illuminate) && !has(*f.body, Stmt::Solar))
      emit(Op::LightEnd, -1, -1, -1, -1, 1, f.loc);  // x = 1: ambient
    body(*f.body, "shader", Type{Base::Void, 0}, -1, "", f.loc);
    for (size_t p = 0; p < P_.params.size(); ++p)
      if (P_.params[p].output) emit(Op::ParamOut, -1, P_.params[p].reg, -1, -1, int(p), f.loc);
    layout();
    pairLighting();
    return std::move(P_);
  }

  /// diffuse(N) and a later specular(N, V, r) of the same registers in one
  /// straight run of code (no jump into or out of it, nothing writing N, V
  /// or r between): the machine lights both in one pass over the lights.
  void pairLighting() {
    const auto& lib = library();
    std::vector<char> target(P_.code.size() + 1, 0);
    for (const Inst& in : P_.code)
      if (in.op == Op::Jmp || in.op == Op::JmpF || in.op == Op::JmpNone || in.op == Op::LoopCond ||
          in.op == Op::IllumNext)
        if (in.x >= 0 && size_t(in.x) < target.size()) target[size_t(in.x)] = 1;
    auto writes = [&](const Inst& in, int reg) {
      if (in.d == reg) return true;
      if (in.op == Op::Call) {
        const LibFunc& f = lib[size_t(in.x)];
        for (size_t k = 0; k < f.args.size(); ++k)
          if (f.args[k].output && P_.args[size_t(in.a) + k] == reg) return true;
        if (f.variadic)  // message passing's outputs
          for (int k = int(f.args.size()); k < in.b; ++k)
            if (P_.args[size_t(in.a + k)] == reg) return true;
      }
      return false;
    };
    for (size_t i = 0; i < P_.code.size(); ++i) {
      Inst& di = P_.code[i];
      if (di.op != Op::Call || lib[size_t(di.x)].name != "diffuse") continue;
      const int nreg = P_.args[size_t(di.a)];
      for (size_t j = i + 1; j < P_.code.size() && j < i + 96; ++j) {
        if (target[j]) break;
        const Inst& in = P_.code[j];
        if (in.op >= Op::Jmp && in.op != Op::Call && in.op != Op::Tuple) break;
        if (in.op == Op::Call && lib[size_t(in.x)].name == "specular" && P_.args[size_t(in.a)] == nreg) {
          const int v = P_.args[size_t(in.a + 1)], r = P_.args[size_t(in.a + 2)];
          bool clean = true;
          for (size_t k = i; k < j && clean; ++k) clean = !writes(P_.code[k], v) && !writes(P_.code[k], r) &&
                                                        (k == i || !writes(P_.code[k], nreg));
          if (clean) di.c = int(j);
          break;
        }
        if (writes(in, nreg)) break;
      }
    }
  }

 private:
  // ------------------------------------------------------------ plumbing

  [[noreturn]] void err(const FileLoc& at, const std::string& msg) const { fail(src_, at, msg); }

  bool visible(Global g) const {
    switch (kind_) {
      case ShaderKind::Imager:
        return g == Global::P || g == Global::Ci || g == Global::Oi || g == Global::alpha || g == Global::u ||
               g == Global::v || g == Global::du || g == Global::dv || g == Global::s || g == Global::t ||
               g == Global::ncomps || g == Global::time;
      default: return true;
    }
  }

  int addReg(Reg r) {
    P_.regs.push_back(std::move(r));
    return int(P_.regs.size()) - 1;
  }

  int newTemp(Base b, bool varying, int elems = 1) {
    const auto key = std::make_tuple(int(b), varying, elems);
    auto& pool = free_[key];
    if (!pool.empty()) {
      const int r = pool.back();
      pool.pop_back();
      live_.push_back(r);
      return r;
    }
    Reg r;
    r.base = b;
    r.comps = components(b);
    r.elems = elems;
    r.varying = varying;
    const int id = addReg(r);
    live_.push_back(id);
    return id;
  }
  /// Temporaries made after `mark` go back to the pool.
  size_t tempMark() const { return live_.size(); }
  void tempRelease(size_t mark) {
    while (live_.size() > mark) {
      const int r = live_.back();
      live_.pop_back();
      const Reg& g = P_.regs[size_t(r)];
      free_[std::make_tuple(int(g.base), g.varying, g.elems)].push_back(r);
    }
  }

  int loc(const FileLoc& l) {
    P_.locs.push_back(l);
    return int(P_.locs.size()) - 1;
  }

  size_t emit(Op op, int d, int a, int b, int c, int x, const FileLoc& at) {
    Inst in;
    in.op = op, in.d = d, in.a = a, in.b = b, in.c = c, in.x = x;
    in.loc = loc(at);
    P_.code.push_back(in);
    return P_.code.size() - 1;
  }
  /// Points a jump (or ParamGiven, IllumNext, LoopCond) at the next instruction.
  void patch(size_t at) {
    Inst& in = P_.code[at];
    if (in.op == Op::ParamGiven) in.a = int(P_.code.size());
    else in.x = int(P_.code.size());
  }
  size_t here() const { return P_.code.size(); }

  int constant(const std::vector<float>& v, Base b) {
    const auto key = std::make_pair(int(b), v);
    if (auto it = consts_.find(key); it != consts_.end()) return it->second;
    Reg r;
    r.base = b;
    r.comps = components(b);
    r.elems = int(v.size()) / std::max(1, r.comps);
    r.name = "";
    // Constants live in the uniform frame, filled once when a frame is set up.
    r.param = -2 - int(P_.constants.size());  // -2 - index: a constant
    P_.constants.insert(P_.constants.end(), v.begin(), v.end());
    const int id = addReg(r);
    consts_[key] = id;
    return id;
  }
  int stringConst(const std::string& s) {
    auto it = std::find(P_.strings.begin(), P_.strings.end(), s);
    const int idx = it == P_.strings.end() ? int(P_.strings.size()) : int(it - P_.strings.begin());
    if (it == P_.strings.end()) P_.strings.push_back(s);
    return constant({float(idx)}, Base::String);
  }
  V num(double x) { return V{constant({float(x)}, Base::Float), Type{Base::Float, 0}, false}; }

  /// Frame offsets: uniform registers, then varying ones (per point).
  void layout() {
    int u = 0, v = 0;
    for (Reg& r : P_.regs) {
      if (r.global >= 0) continue;
      const int size = r.comps * r.elems;
      if (r.varying) r.offset = v, v += size;
      else r.offset = u, u += size;
    }
    P_.uniformFloats = u;
    P_.varyingFloats = v;
  }

  static bool has(const Stmt& s, Stmt::Kind k) {
    if (s.kind == k) return true;
    for (const auto& b : s.body)
      if (b && has(*b, k)) return true;
    return false;
  }

  bool constantDefault(const VarDecl& d, ParamInfo& pi) {
    // Numbers, strings, and numbers in parentheses or a cast without a space.
    std::function<bool(const Expr&, std::vector<float>&)> nums = [&](const Expr& e, std::vector<float>& out) {
      if (e.kind == Expr::Num) return out.push_back(float(e.num)), true;
      if (e.kind == Expr::Unary && e.text == "-" && e.kids[0]->kind == Expr::Num)
        return out.push_back(-float(e.kids[0]->num)), true;
      if (e.kind == Expr::Tuple) {
        for (auto& k : e.kids)
          if (!nums(*k, out)) return false;
        return true;
      }
      if (e.kind == Expr::Cast && (!e.hasSpace || e.space == "rgb" || e.space == "current" || e.space == "camera"))
        return nums(*e.kids[0], out);
      return false;
    };
    if (d.type.base == Base::String) {
      if (d.init->kind != Expr::Str) return false;
      pi.stringDefault = {d.init->text};
      return true;
    }
    std::vector<float> v;
    if (!nums(*d.init, v)) return false;
    const size_t want = size_t(components(d.type.base) * std::max(1, d.type.array));
    if (v.size() == 1 && want > 1 && d.type.array == 0) {
      if (d.type.base == Base::Matrix) {
        std::vector<float> m(16, 0.f);
        m[0] = m[5] = m[10] = m[15] = v[0];
        v = m;
      } else {
        v.assign(want, v[0]);
      }
    }
    if (v.size() != want) return false;
    // Points and vectors without a space are in shader space: the host
    // transforms them like a C++ shader's defaults.
    pi.constDefault = v;
    return true;
  }

  // ---------------------------------------------------------- variables

  const Sym* lookup(const std::string& name) const {
    for (auto it = scopes_.rbegin(); it != scopes_.rend(); ++it)
      if (auto f = it->find(name); f != it->end()) return &f->second;
    return nullptr;
  }

  bool inVarying() const { return varyingDepth_ > 0; }

  /// sym = value (converted already), masked where control varies.
  void store(const Sym& sym, const V& val, const FileLoc& at, bool checkRO = true) {
    if (checkRO && sym.readOnly) err(at, "\"" + P_.regs[size_t(sym.reg)].name + "\" cannot be assigned here");
    const Reg& r = P_.regs[size_t(sym.reg)];
    if (!r.varying && (val.varying || inVarying())) {
      if (sym.declared == Detail::Default && !sym.key.empty()) {
        // Not declared uniform: it varies (compiled again with it varying).
        forced_.insert(sym.key);
        again_ = true;
      } else if (val.varying) {
        err(at, "a value that varies by point is assigned to uniform \"" + r.name + "\"");
      }
    }
    emit(r.varying && inVarying() ? Op::MovM : Op::Mov, sym.reg, val.reg, -1, -1, 0, at);
  }

  /// A declaration's value: an expression, or an array's {list}.
  void initialize(const Sym& sym, const VarDecl& d, bool checkRO = true, bool uniformOnly = false) {
    if (d.type.array && d.init->kind == Expr::Tuple && d.init->text == "{}") {
      const Expr& list = *d.init;
      if (int(list.kids.size()) != d.type.array)
        err(list.loc, "\"" + d.name + "\" has " + std::to_string(d.type.array) + " elements; the list gives " +
                          std::to_string(list.kids.size()));
      for (size_t k = 0; k < list.kids.size(); ++k) {
        const V v = convert(expr(*list.kids[k], d.type.base), Type{d.type.base, 0}, list.kids[k]->loc);
        if (uniformOnly && v.varying) err(list.kids[k]->loc, "the default of uniform \"" + d.name + "\" varies by point");
        // (By value: num() below may add a register, moving P_.regs.)
        const bool varyingTarget = P_.regs[size_t(sym.reg)].varying;
        if (!varyingTarget && (v.varying || inVarying()) && sym.declared == Detail::Default && !sym.key.empty()) {
          forced_.insert(sym.key);
          again_ = true;
        }
        const int index = num(double(k)).reg;
        emit(varyingTarget && inVarying() ? Op::StoreM : Op::Store, sym.reg, index, -1, v.reg, 0, d.loc);
      }
      return;
    }
    const bool wasUniform = uniformTarget_;
    uniformTarget_ = !P_.regs[size_t(sym.reg)].varying && sym.declared == Detail::Uniform;
    const V v = convert(expr(*d.init, d.type.base), d.type, d.init->loc);
    uniformTarget_ = wasUniform;
    if (uniformOnly && v.varying) err(d.init->loc, "the default of uniform \"" + d.name + "\" varies by point");
    store(sym, v, d.init->loc, checkRO);
  }

  Sym declare(const VarDecl& d, bool extern_) {
    if (extern_) {
      // extern: a variable of an enclosing function (or a global).
      const Sym* s = lookup(d.name);
      if (!s) err(d.loc, "extern \"" + d.name + "\": no such variable in an enclosing scope");
      return *s;
    }
    if (scopes_.back().count(d.name)) err(d.loc, "\"" + d.name + "\" is declared twice in this scope");
    Sym s;
    s.type = d.type;
    s.declared = d.detail;
    s.key = inlinePath_ + d.name + "@" + std::to_string(d.loc.line) + ":" + std::to_string(d.loc.column);
    // Strings are uniform; others vary unless declared or found uniform.
    s.varying = d.type.base != Base::String &&
                (d.detail == Detail::Varying || (d.detail == Detail::Default && forced_.count(s.key)));
    Reg r;
    r.base = d.type.base;
    r.comps = components(d.type.base);
    r.elems = std::max(1, d.type.array);
    r.varying = s.varying;
    r.name = d.name;
    s.reg = addReg(r);
    return s;
  }

  // --------------------------------------------------------- statements

  void statement(const Stmt& s) {
    const size_t mark = tempMark();
    switch (s.kind) {
      case Stmt::Block: {
        scopes_.emplace_back();
        funcs_.emplace_back();
        for (const auto& b : s.body) statement(*b);
        funcs_.pop_back();
        scopes_.pop_back();
        break;
      }
      case Stmt::FuncDef: funcs_.back()[s.func->name].push_back(s.func); break;
      case Stmt::Decl:
        for (const VarDecl& d : s.decls) {
          Sym sym = declare(d, d.isExtern);
          if (d.isExtern) {
            scopes_.back()[d.name] = sym;
            continue;
          }
          scopes_.back()[d.name] = sym;
          if (d.init) initialize(sym, d);
        }
        break;
      case Stmt::ExprS: expr(*s.exprs[0], Base::Void, true); break;
      case Stmt::If: ifStmt(s); break;
      case Stmt::While: loop(s, nullptr, s.exprs[0].get(), nullptr, *s.body[0]); break;
      case Stmt::For: {
        scopes_.emplace_back();
        if (s.body[0]) statement(*s.body[0]);
        else if (s.exprs[0]) expr(*s.exprs[0], Base::Void, true);
        loop(s, nullptr, s.exprs[1].get(), s.exprs[2].get(), *s.body[1]);
        scopes_.pop_back();
        break;
      }
      case Stmt::Break:
      case Stmt::Continue: loopJump(s); break;
      case Stmt::Return: returnStmt(s); break;
      case Stmt::Illuminance: illuminance(s); break;
      case Stmt::Illuminate:
      case Stmt::Solar: illuminate(s); break;
      case Stmt::Gather: {
        // No ray tracing yet: every ray misses, so only the else branch runs.
        warnOnce("gather: spangle traces no rays yet; every gather takes its else branch");
        for (auto& e : s.exprs) (void)e;
        if (s.body.size() > 1) statement(*s.body[1]);
        break;
      }
    }
    tempRelease(mark);
  }

  void warnOnce(const std::string& w) {
    if (std::find(P_.warnings.begin(), P_.warnings.end(), w) == P_.warnings.end()) P_.warnings.push_back(w);
  }

  V condition(const Expr& e) {
    V c = expr(e, Base::Float);
    if (c.type.base != Base::Float || c.type.array)
      err(e.loc, "a condition must be a float or a relation, not " + c.type.str());
    return c;
  }

  void ifStmt(const Stmt& s) {
    const V c = condition(*s.exprs[0]);
    const bool hasElse = s.body.size() > 1;
    if (!c.varying) {
      const size_t jf = emit(Op::JmpF, -1, c.reg, -1, -1, 0, s.loc);
      statement(*s.body[0]);
      if (hasElse) {
        const size_t j = emit(Op::Jmp, -1, -1, -1, -1, 0, s.loc);
        patch(jf);
        statement(*s.body[1]);
        patch(j);
      } else {
        patch(jf);
      }
      return;
    }
    // The condition may be overwritten by the branches (a temporary reused,
    // or the variable itself): keep it.
    const int keep = newTemp(Base::Float, true);
    emit(Op::Mov, keep, c.reg, -1, -1, 0, s.loc);
    emit(Op::IfPush, -1, keep, -1, -1, 0, s.loc);
    ++maskDepth_;
    P_.maxMaskDepth = std::max(P_.maxMaskDepth, maskDepth_ + loopMasks());
    const size_t none = emit(Op::JmpNone, -1, -1, -1, -1, 0, s.loc);
    ++varyingDepth_;
    statement(*s.body[0]);
    patch(none);
    if (hasElse) {
      emit(Op::Else, -1, keep, -1, -1, 0, s.loc);
      const size_t none2 = emit(Op::JmpNone, -1, -1, -1, -1, 0, s.loc);
      statement(*s.body[1]);
      patch(none2);
    }
    --varyingDepth_;
    emit(Op::Pop, -1, -1, -1, -1, 0, s.loc);
    --maskDepth_;
  }

  int loopMasks() const { return 2 * int(loops_.size()); }

  struct LoopCtx {
    bool varying;
    std::string key;
    std::vector<size_t> breaks, continues;  // jumps to patch (uniform loops)
    int frame;                               // varying loop frames open outside it
    bool isFunction = false;                 // a function's (or the shader's) body
    int entryVarying = 0;                    // varyingDepth_ where it begins
  };

  void loop(const Stmt& s, const Expr*, const Expr* cond, const Expr* step, const Stmt& body) {
    const std::string key = inlinePath_ + "loop@" + std::to_string(s.loc.line) + ":" + std::to_string(s.loc.column);
    const size_t top = here();
    V c{};
    bool condVarying = false;
    // The condition is compiled first to learn whether it varies; a
    // varying loop compiles it again inside its frame.
    if (cond) {
      const size_t mark = tempMark();
      const size_t codeMark = here();
      c = condition(*cond);
      condVarying = c.varying;
      tempRelease(mark);
      P_.code.resize(codeMark);
    }
    const bool varying = condVarying || forced_.count(key) > 0;
    LoopCtx ctx{varying, key, {}, {}, varyingFrames()};
    ctx.entryVarying = varyingDepth_;
    if (!varying) {
      const size_t condAt = here();
      size_t jf = SIZE_MAX;
      if (cond) {
        const size_t mark = tempMark();
        c = condition(*cond);
        jf = emit(Op::JmpF, -1, c.reg, -1, -1, 0, cond->loc);
        tempRelease(mark);
      }
      loops_.push_back(ctx);
      statement(body);
      LoopCtx done = loops_.back();
      loops_.pop_back();
      for (size_t j : done.continues) patch(j);
      if (step) {
        const size_t mark = tempMark();
        expr(*step, Base::Void, true);
        tempRelease(mark);
      }
      emit(Op::Jmp, -1, -1, -1, -1, int(condAt), s.loc);
      if (jf != SIZE_MAX) patch(jf);
      for (size_t j : done.breaks) patch(j);
      (void)top;
      return;
    }
    // A varying loop: a frame whose mask holds the points still looping.
    emit(Op::LoopBegin, -1, -1, -1, -1, 0, s.loc);
    P_.maxLoopDepth = std::max(P_.maxLoopDepth, varyingFrames() + 1);
    const size_t condAt = here();
    size_t lc = SIZE_MAX;
    if (cond) {
      const size_t mark = tempMark();
      c = condition(*cond);
      lc = emit(Op::LoopCond, -1, c.reg, -1, -1, 0, cond->loc);
      tempRelease(mark);
    } else {
      lc = emit(Op::LoopCond, -1, -1, -1, -1, 0, s.loc);
    }
    loops_.push_back(ctx);
    ++varyingDepth_;
    statement(body);
    loops_.pop_back();
    emit(Op::LoopNext, -1, -1, -1, -1, 0, s.loc);  // the points that continued, back for the step
    if (step) {
      const size_t mark = tempMark();
      expr(*step, Base::Void, true);
      tempRelease(mark);
    }
    --varyingDepth_;
    emit(Op::Jmp, -1, -1, -1, -1, int(condAt), s.loc);
    patch(lc);
    emit(Op::LoopEnd, -1, -1, -1, -1, 0, s.loc);
  }

  int varyingFrames() const {
    int n = 0;
    for (const LoopCtx& l : loops_) n += l.varying;
    return n;
  }

  void loopJump(const Stmt& s) {
    const bool isBreak = s.kind == Stmt::Break;
    // The loops it leaves (or continues the outermost of), innermost first,
    // not counting the frames of inlined functions.
    int need = s.level;
    std::vector<size_t> which;
    for (size_t k = loops_.size(); k-- > 0 && need > 0;) {
      if (loops_[k].isFunction) break;
      which.push_back(k);
      --need;
    }
    if (need > 0) err(s.loc, std::string(isBreak ? "break" : "continue") + " outside a loop" +
                                 (s.level > 1 ? " of that depth" : ""));
    LoopCtx& target = loops_[which.back()];
    bool allUniform = true;
    for (size_t k : which) allUniform &= !loops_[k].varying;
    if (allUniform && varyingDepth_ == target.entryVarying) {
      // Uniform control: a jump (leaving the varying frames in between is
      // not possible here: there are none).
      if (isBreak) target.breaks.push_back(emit(Op::Jmp, -1, -1, -1, -1, 0, s.loc));
      else target.continues.push_back(emit(Op::Jmp, -1, -1, -1, -1, 0, s.loc));
      return;
    }
    // Under varying control: the active points leave by the masks. Every
    // loop left must be a varying frame; if not, compile it so.
    for (size_t k : which)
      if (!loops_[k].varying) {
        forced_.insert(loops_[k].key);
        again_ = true;
      }
    const int frames = int(which.size());
    emit(isBreak ? Op::Break : Op::Continue, -1, -1, frames, -1, 0, s.loc);
  }

  void returnStmt(const Stmt& s) {
    FnCtx& f = fns_.back();
    if (f.ret.base == Base::Void) {
      if (!s.exprs.empty()) err(s.loc, (f.name.empty() ? std::string("a shader") : "function " + f.name) +
                                           " returns no value");
    } else {
      if (s.exprs.empty()) err(s.loc, "function " + f.name + " must return a " + f.ret.str());
      const V v = convert(expr(*s.exprs[0], f.ret.base), f.ret, s.exprs[0]->loc);
      Sym res;
      res.reg = f.result;
      res.declared = Detail::Default;
      res.key = f.resultKey;
      store(res, v, s.loc, false);
    }
    const size_t frame = f.loopIndex;
    bool allUniform = true;
    for (size_t k = frame; k < loops_.size(); ++k) allUniform &= !loops_[k].varying;
    if (allUniform && varyingDepth_ == loops_[frame].entryVarying) {
      // Every point returns: a jump to the function's end.
      f.jumps.push_back(emit(Op::Jmp, -1, -1, -1, -1, 0, s.loc));
      return;
    }
    // Some points return: they leave by the masks, through frames that
    // must all be varying (compiled again so if one is not).
    for (size_t k = frame; k < loops_.size(); ++k)
      if (!loops_[k].varying) {
        forced_.insert(loops_[k].key);
        again_ = true;
      }
    emit(Op::Break, -1, -1, int(loops_.size() - frame), -1, 0, s.loc);
  }

  void illuminance(const Stmt& s) {
    if (kind_ == ShaderKind::Light || kind_ == ShaderKind::Imager)
      err(s.loc, "illuminance belongs in surface, volume or displacement shaders");
    // illuminance([category,] P [, axis, angle])
    std::vector<const Expr*> a;
    for (auto& e : s.exprs) a.push_back(e.get());
    int cat = -1;
    if (!a.empty() && a[0]->kind == Expr::Str) {
      cat = expr(*a[0]).reg;
      a.erase(a.begin());
    } else if (!a.empty()) {
      V first = expr(*a[0]);
      if (first.type.base == Base::String) {
        cat = first.reg;
        a.erase(a.begin());
      }
    }
    if (a.empty() || (a.size() != 1 && a.size() != 3))
      err(s.loc, "illuminance takes ([category,] position [, axis, angle])");
    expr(*a[0]);  // the position: the grid's P (lights are evaluated there)
    std::vector<int> extra;
    if (a.size() == 3) {
      extra.push_back(convert(expr(*a[1], Base::Vector), Type{Base::Vector, 0}, a[1]->loc).reg);
      extra.push_back(convert(expr(*a[2], Base::Float), Type{Base::Float, 0}, a[2]->loc).reg);
    }
    const int args = int(P_.args.size());
    for (int r : extra) P_.args.push_back(r);
    emit(Op::IllumBegin, -1, -1, -1, -1, 0, s.loc);
    const size_t next = emit(Op::IllumNext, -1, cat, args, int(extra.size()), 0, s.loc);
    ++maskDepth_;
    P_.maxMaskDepth = std::max(P_.maxMaskDepth, maskDepth_ + loopMasks());
    ++varyingDepth_;
    statement(*s.body[0]);
    --varyingDepth_;
    emit(Op::Pop, -1, -1, -1, -1, 0, s.loc);
    --maskDepth_;
    emit(Op::Jmp, -1, -1, -1, -1, int(next), s.loc);
    patch(next);
  }

  void illuminate(const Stmt& s) {
    if (kind_ != ShaderKind::Light) err(s.loc, std::string(s.kind == Stmt::Solar ? "solar" : "illuminate") +
                                                   " belongs in light shaders");
    std::vector<int> regs;
    const bool solar = s.kind == Stmt::Solar;
    const size_t n = s.exprs.size();
    if (solar ? (n != 0 && n != 2) : (n != 1 && n != 3))
      err(s.loc, solar ? "solar takes () or (axis, angle)" : "illuminate takes (position [, axis, angle])");
    for (size_t k = 0; k < n; ++k) {
      const Base want = (k == 0 && !solar) ? Base::Point : (k == (solar ? 0u : 1u)) ? Base::Vector : Base::Float;
      regs.push_back(convert(expr(*s.exprs[k], want), Type{want, 0}, s.exprs[k]->loc).reg);
    }
    const int args = int(P_.args.size());
    for (int r : regs) P_.args.push_back(r);
    emit(solar ? Op::Solar : Op::Illuminate, -1, args, int(regs.size()), -1, 0, s.loc);
    ++maskDepth_;
    P_.maxMaskDepth = std::max(P_.maxMaskDepth, maskDepth_ + loopMasks());
    ++varyingDepth_;
    statement(*s.body[0]);
    --varyingDepth_;
    emit(Op::LightEnd, -1, -1, -1, -1, 0, s.loc);
    --maskDepth_;
  }

  // -------------------------------------------------------- expressions

  [[noreturn]] void typeErr(const FileLoc& at, const std::string& op, const V& a, const V& b) {
    err(at, "'" + op + "' cannot combine " + a.type.str() + " and " + b.type.str());
  }

  /// `v` as type `t`: floats widen to triples and matrices; points,
  /// vectors and normals convert freely; nothing else does.
  V convert(const V& v, const Type& t, const FileLoc& at) {
    if (v.type == t || t.base == Base::Void) return v;
    if (t.array || v.type.array) {
      if (t.array == v.type.array && t.base == v.type.base) return v;
      if (t.array == v.type.array && isPointLike(t.base) && isPointLike(v.type.base)) return V{v.reg, t, v.varying};
      err(at, "cannot use " + v.type.str() + " as " + t.str());
    }
    if (v.type.base == Base::Float && (isTriple(t.base) || t.base == Base::Matrix)) {
      const int d = newTemp(t.base, v.varying);
      emit(Op::Promote, d, v.reg, -1, -1, 0, at);
      return V{d, t, v.varying};
    }
    if (isPointLike(v.type.base) && isPointLike(t.base)) return V{v.reg, t, v.varying};
    err(at, "cannot use " + v.type.str() + " as " + t.str());
  }

  /// Widens a and b to a common type for arithmetic.
  void unify(V& a, V& b, const FileLoc& at, const std::string& op) {
    if (a.type == b.type) return;
    if (a.type.array || b.type.array) typeErr(at, op, a, b);
    if (a.type.base == Base::Float) {
      a = convert(a, b.type, at);
    } else if (b.type.base == Base::Float) {
      b = convert(b, a.type, at);
    } else if (isPointLike(a.type.base) && isPointLike(b.type.base)) {
      // point op vector: a point; point - point: a vector (below).
      const Base r = a.type.base == Base::Point || b.type.base == Base::Point ? Base::Point : a.type.base;
      a.type.base = b.type.base = r;
    } else {
      typeErr(at, op, a, b);
    }
  }

  V binop(Op op, const V& a, const V& b, Base result, const FileLoc& at) {
    const bool vary = a.varying || b.varying;
    const int d = newTemp(result, vary);
    emit(op, d, a.reg, b.reg, -1, 0, at);
    return V{d, Type{result, 0}, vary};
  }

  V expr(const Expr& e, Base want = Base::Void, bool statementLevel = false) {
    switch (e.kind) {
      case Expr::Num: return num(e.num);
      case Expr::Str: return V{stringConst(e.text), Type{Base::String, 0}, false};
      case Expr::Var: {
        const Sym* s = lookup(e.text);
        if (!s && e.text == "PI") return num(3.14159265358979323846);  // RSL's constant
        if (!s) {
          std::string hint;
          for (const GlobalInfo& gi : kGlobals)
            if (!visible(gi.g) && e.text == globalName(gi.g))
              hint = " (" + e.text + " is not available in " + shaderKindName(kind_) + " shaders)";
          err(e.loc, "unknown variable \"" + e.text + "\"" + hint);
        }
        return V{s->reg, s->type, P_.regs[size_t(s->reg)].varying};
      }
      case Expr::Tuple: {
        if (e.text == "{}") err(e.loc, "an array's {...} list belongs in its declaration");
        const Base b = e.kids.size() == 16 ? Base::Matrix : isTriple(want) ? want : Base::Point;
        std::vector<int> regs;
        bool vary = false;
        for (auto& k : e.kids) {
          V x = expr(*k, Base::Float);
          if (x.type.base != Base::Float || x.type.array) err(k->loc, "a tuple's values must be floats");
          regs.push_back(x.reg);
          vary |= x.varying;
        }
        const int args = int(P_.args.size());
        for (int r : regs) P_.args.push_back(r);
        const int d = newTemp(b, vary);
        emit(Op::Tuple, d, args, int(regs.size()), -1, 0, e.loc);
        return V{d, Type{b, 0}, vary};
      }
      case Expr::Cast: return cast(e);
      case Expr::Unary: {
        V x = expr(*e.kids[0], want);
        if (x.type.array) err(e.loc, "'" + e.text + "' cannot apply to an array");
        if (e.text == "!") {
          if (x.type.base != Base::Float) err(e.loc, "'!' applies to floats and relations");
          const int d = newTemp(Base::Float, x.varying);
          emit(Op::Not, d, x.reg, -1, -1, 0, e.loc);
          return V{d, x.type, x.varying};
        }
        if (x.type.base == Base::String) err(e.loc, "cannot negate a string");
        const int d = newTemp(x.type.base, x.varying);
        emit(Op::Neg, d, x.reg, -1, -1, 0, e.loc);
        return V{d, x.type, x.varying};
      }
      case Expr::Binary: return binary(e, want);
      case Expr::Ternary: {
        const V c = condition(*e.kids[0]);
        V a = expr(*e.kids[1], want), b = expr(*e.kids[2], want == Base::Void ? a.type.base : want);
        if (a.type.base == Base::String || b.type.base == Base::String) {
          if (a.type != b.type) typeErr(e.loc, "?:", a, b);
          if (c.varying) err(e.loc, "a string cannot be chosen per point");
        } else {
          unify(a, b, e.loc, "?:");
        }
        const bool vary = c.varying || a.varying || b.varying;
        const int d = newTemp(a.type.base, vary, std::max(1, a.type.array));
        emit(Op::Select, d, a.reg, b.reg, c.reg, 0, e.loc);
        return V{d, a.type, vary};
      }
      case Expr::Index: {
        // An array element (a string's [n] is a texture's channel: see call()).
        V arr = expr(*e.kids[0]);
        if (!arr.type.array) err(e.loc, "only an array can be indexed (texture channels go as \"name\"[n])");
        V ix = expr(*e.kids[1], Base::Float);
        if (ix.type.base != Base::Float || ix.type.array) err(e.kids[1]->loc, "an index must be a float");
        const bool vary = arr.varying || ix.varying;
        const int d = newTemp(arr.type.base, vary);
        emit(Op::Load, d, arr.reg, ix.reg, -1, 0, e.loc);
        return V{d, Type{arr.type.base, 0}, vary};
      }
      case Expr::Assign: return assign(e, statementLevel);
      case Expr::Call: return call(e, want);
    }
    err(e.loc, "unexpected expression");
  }

  V binary(const Expr& e, Base want) {
    const std::string& op = e.text;
    if (op == "&&" || op == "||") {
      // Both sides are evaluated (RSL relations have no side effects worth
      // short-circuiting, and per point it would need masks).
      const V a = condition(*e.kids[0]), b = condition(*e.kids[1]);
      return binop(op == "&&" ? Op::And : Op::Or, a, b, Base::Float, e.loc);
    }
    // A literal tuple or number beside a typed value takes its type.
    const bool leftLiteral = e.kids[0]->kind == Expr::Tuple || e.kids[0]->kind == Expr::Num;
    V a, b;
    if (leftLiteral) {
      b = expr(*e.kids[1], want);
      a = expr(*e.kids[0], b.type.base);
    } else {
      a = expr(*e.kids[0], want);
      b = expr(*e.kids[1], a.type.base);
    }
    if (a.type.array || b.type.array) typeErr(e.loc, op, a, b);
    if (op == "==" || op == "!=") {
      if (a.type.base == Base::String || b.type.base == Base::String) {
        if (a.type != b.type) typeErr(e.loc, op, a, b);
      } else {
        unify(a, b, e.loc, op);
      }
      return binop(op == "==" ? Op::Eq : Op::Ne, a, b, Base::Float, e.loc);
    }
    if (a.type.base == Base::String || b.type.base == Base::String) typeErr(e.loc, op, a, b);
    if (op == "<" || op == ">" || op == "<=" || op == ">=") {
      if (a.type.base != Base::Float || b.type.base != Base::Float)
        err(e.loc, "'" + op + "' compares floats, not " + a.type.str() + " and " + b.type.str());
      const Op o = op == "<" ? Op::Lt : op == ">" ? Op::Gt : op == "<=" ? Op::Le : Op::Ge;
      return binop(o, a, b, Base::Float, e.loc);
    }
    if (op == ".") {
      if (!isTriple(a.type.base) || !isTriple(b.type.base) || (a.type.base == Base::Color) != (b.type.base == Base::Color))
        err(e.loc, "'.' (dot product) takes two vectors or two colours, not " + a.type.str() + " and " + b.type.str());
      return binop(Op::Dot, a, b, Base::Float, e.loc);
    }
    if (op == "^") {
      if (!isPointLike(a.type.base) || !isPointLike(b.type.base))
        err(e.loc, "'^' (cross product) takes two vectors, not " + a.type.str() + " and " + b.type.str());
      return binop(Op::Cross, a, b, Base::Vector, e.loc);
    }
    // Matrices.
    if (a.type.base == Base::Matrix || b.type.base == Base::Matrix) {
      if (a.type.base == Base::Matrix && b.type.base == Base::Matrix) {
        if (op == "*") return binop(Op::MatMul, a, b, Base::Matrix, e.loc);
        if (op == "/") return binop(Op::MatDiv, a, b, Base::Matrix, e.loc);
        return binop(op == "+" ? Op::Add : Op::Sub, a, b, Base::Matrix, e.loc);
      }
      if (a.type.base == Base::Float || b.type.base == Base::Float) {
        // Scaled component by component: float * matrix.
        V m = a.type.base == Base::Matrix ? a : b, f = a.type.base == Base::Matrix ? b : a;
        if ((op == "/" && a.type.base != Base::Matrix) || op == "+" || op == "-")
          err(e.loc, "'" + op + "' between a matrix and a float is not defined");
        // Broadcast the float over all 16 (not the diagonal): repeat it.
        std::vector<int> regs(16, f.reg);
        const int args = int(P_.args.size());
        for (int r : regs) P_.args.push_back(r);
        const int t = newTemp(Base::Matrix, f.varying);
        emit(Op::Tuple, t, args, 16, -1, 0, e.loc);
        V fm{t, Type{Base::Matrix, 0}, f.varying};
        return binop(op == "*" ? Op::Mul : Op::Div, m, fm, Base::Matrix, e.loc);
      }
      err(e.loc, "'" + op + "' cannot combine " + a.type.str() + " and " + b.type.str() +
                     " (transform a point by a matrix with transform())");
    }
    const Base before = a.type.base;
    const Base beforeB = b.type.base;
    unify(a, b, e.loc, op);
    Base result = a.type.base;
    if (op == "-" && before == Base::Point && beforeB == Base::Point) result = Base::Vector;
    const Op o = op == "+" ? Op::Add : op == "-" ? Op::Sub : op == "*" ? Op::Mul : Op::Div;
    return binop(o, a, b, result, e.loc);
  }

  V assign(const Expr& e, bool) {
    const Expr& lhs = *e.kids[0];
    const Expr& target = lhs.kind == Expr::Index ? *lhs.kids[0] : lhs;
    if (target.kind != Expr::Var) err(lhs.loc, "only a variable can be assigned to");
    const Sym* s = lookup(target.text);
    if (!s) err(target.loc, "unknown variable \"" + target.text + "\"");
    const Sym sym = *s;
    if (sym.readOnly) {
      std::string why = sym.global >= 0 ? std::string(" in a ") + shaderKindName(kind_) + " shader" : "";
      err(target.loc, "\"" + target.text + "\" cannot be assigned" + why);
    }
    if (sym.global == int(Global::P) || sym.global == int(Global::N)) {
      // A surface shader's P and N are its own copies (the grid's are the
      // hider's); a displacement's are the grid's.
      if (kind_ != ShaderKind::Displacement) P_.regs[size_t(sym.reg)].global = -10 - sym.global;
    }
    const Type elemT{sym.type.base, 0};
    // random() assigned to a uniform variable is one value for the grid.
    const bool wasUniform = uniformTarget_;
    uniformTarget_ = !P_.regs[size_t(sym.reg)].varying && sym.declared == Detail::Uniform;
    V rhs = expr(*e.kids[1], sym.type.base);
    uniformTarget_ = wasUniform;
    if (e.text != "=") {
      V cur;
      if (lhs.kind == Expr::Index) {
        V ix = expr(*lhs.kids[1], Base::Float);
        const bool vary = P_.regs[size_t(sym.reg)].varying || ix.varying;
        const int d = newTemp(sym.type.base, vary);
        emit(Op::Load, d, sym.reg, ix.reg, -1, 0, lhs.loc);
        cur = V{d, elemT, vary};
      } else {
        cur = V{sym.reg, sym.type, P_.regs[size_t(sym.reg)].varying};
      }
      const std::string op(1, e.text[0]);
      V a = cur, b = rhs;
      if (a.type.array) err(e.loc, "'" + e.text + "' cannot apply to a whole array");
      if (a.type.base == Base::Matrix) {
        if (b.type.base != Base::Matrix && b.type.base != Base::Float) typeErr(e.loc, op, a, b);
        if (b.type.base == Base::Float) {
          std::vector<int> regs(16, b.reg);
          const int args = int(P_.args.size());
          for (int r : regs) P_.args.push_back(r);
          const int t = newTemp(Base::Matrix, b.varying);
          emit(Op::Tuple, t, args, 16, -1, 0, e.loc);
          b = V{t, Type{Base::Matrix, 0}, b.varying};
          rhs = binop(op == "*" ? Op::Mul : op == "/" ? Op::Div : op == "+" ? Op::Add : Op::Sub, a, b, Base::Matrix, e.loc);
        } else {
          rhs = binop(op == "*" ? Op::MatMul : op == "/" ? Op::MatDiv : op == "+" ? Op::Add : Op::Sub, a, b,
                      Base::Matrix, e.loc);
        }
      } else {
        if (b.type.base == Base::String || a.type.base == Base::String) typeErr(e.loc, op, a, b);
        if (b.type.base == Base::Float && a.type.base != Base::Float) b = convert(b, a.type, e.loc);
        else if (b.type.base != a.type.base) {
          if (isPointLike(a.type.base) && isPointLike(b.type.base)) b.type = a.type;
          else typeErr(e.loc, op, a, b);
        }
        const Op o = op == "+" ? Op::Add : op == "-" ? Op::Sub : op == "*" ? Op::Mul : Op::Div;
        rhs = binop(o, a, b, a.type.base, e.loc);
      }
    }
    if (lhs.kind == Expr::Index) {
      if (!sym.type.array) err(lhs.loc, "\"" + target.text + "\" is not an array");
      V ix = expr(*lhs.kids[1], Base::Float);
      rhs = convert(rhs, elemT, e.loc);
      Reg& r = P_.regs[size_t(sym.reg)];
      if (!r.varying && (rhs.varying || ix.varying || inVarying())) {
        if (sym.declared == Detail::Default && !sym.key.empty()) {
          forced_.insert(sym.key);
          again_ = true;
        } else if (rhs.varying || ix.varying) {
          err(e.loc, "a value that varies by point is assigned to uniform array \"" + target.text + "\"");
        }
      }
      emit(r.varying && inVarying() ? Op::StoreM : Op::Store, sym.reg, ix.reg, -1, rhs.reg, 0, e.loc);
      return rhs;
    }
    rhs = convert(rhs, sym.type, e.loc);
    store(sym, rhs, e.loc);
    return V{sym.reg, sym.type, P_.regs[size_t(sym.reg)].varying};
  }

  /// type ["space"] expression.
  V cast(const Expr& e) {
    const Base b = e.castBase;
    // A call under a cast picks the overload by the cast's type (float noise(P)).
    V x = expr(*e.kids[0], b);
    if (b == Base::String || b == Base::Float) {
      if (x.type.base != b || x.type.array) err(e.loc, std::string("cannot cast ") + x.type.str() + " to " + baseName(b));
      return x;
    }
    if (x.type.array) err(e.loc, "cannot cast an array");
    if (x.type.base == Base::String) err(e.loc, std::string("cannot cast a string to ") + baseName(b));
    if (b == Base::Color && isPointLike(x.type.base) && e.kids[0]->kind != Expr::Tuple)
      err(e.loc, "cannot cast " + x.type.str() + " to color");
    if (isPointLike(b) && x.type.base == Base::Color) err(e.loc, std::string("cannot cast a colour to ") + baseName(b));
    if (b == Base::Matrix && x.type.base != Base::Matrix && x.type.base != Base::Float)
      err(e.loc, "cannot cast " + x.type.str() + " to matrix");
    V v = x.type.base == b ? x : (isTriple(b) && isTriple(x.type.base)) ? V{x.reg, Type{b, 0}, x.varying}
                                                                       : convert(x, Type{b, 0}, e.loc);
    if (!e.hasSpace) return v;
    // From the named space into "current" (camera): a library call.
    const char* fn = b == Base::Color    ? "__ctransform_from"
                     : b == Base::Point  ? "__transform_from"
                     : b == Base::Vector ? "__vtransform_from"
                     : b == Base::Normal ? "__ntransform_from"
                                         : "__mtransform_from";
    std::vector<V> args = {V{stringConst(e.space), Type{Base::String, 0}, false}, v};
    return callLibrary(fn, args, e.loc, b);
  }

  // -------------------------------------------------------------- calls

  struct FnCtx {
    std::string name;
    Type ret;
    int result = -1;
    std::string resultKey;
    size_t loopIndex = 0;  ///< its frame in loops_
    std::vector<size_t> jumps;
  };

  V call(const Expr& e, Base want) {
    // User functions first (innermost scope), then the library.
    for (auto it = funcs_.rbegin(); it != funcs_.rend(); ++it) {
      auto f = it->find(e.text);
      if (f == it->end()) continue;
      return callUser(e, f->second, want);
    }
    std::vector<V> args;
    // texture("file"[channel], ...): the channel is the name's index.
    const bool texturing = e.text == "texture" || e.text == "environment" || e.text == "shadow" ||
                           e.text == "textureinfo";
    for (size_t k = 0; k < e.kids.size(); ++k) {
      const Expr& a = *e.kids[k];
      if (texturing && k == 0) {
        if (a.kind == Expr::Index) {
          V name = expr(*a.kids[0]);
          V ch = expr(*a.kids[1], Base::Float);
          if (name.type.base != Base::String) err(a.loc, e.text + "'s first argument is the map's name");
          args.push_back(name);
          args.push_back(ch);
        } else {
          args.push_back(expr(a));
          args.push_back(num(0));
        }
        continue;
      }
      // Output arguments of message passing are variables: passed as they are.
      args.push_back(expr(a, Base::Void));
    }
    if (texturing && e.kids.empty()) err(e.loc, e.text + " needs the map's name");
    // Output arguments (message passing, textureinfo, ...): which are variables.
    std::vector<const Expr*> exprs;
    for (size_t k = 0; k < e.kids.size(); ++k) {
      exprs.push_back(e.kids[k].get());
      if (texturing && k == 0) exprs.push_back(nullptr);
    }
    return callLibrary(e.text, args, e.loc, want, &exprs);
  }

  /// Chooses an overload: the fewest conversions, then the wanted result.
  V callLibrary(const std::string& name, std::vector<V> args, const FileLoc& at, Base want,
                const std::vector<const Expr*>* exprs = nullptr) {
    const std::vector<int> cands = overloads(name);
    if (cands.empty()) {
      std::string hint;
      const auto close = similarNames(name);
      if (!close.empty()) {
        hint = " (did you mean ";
        for (size_t k = 0; k < close.size(); ++k) hint += (k ? ", " : "") + close[k];
        hint += "?)";
      }
      err(at, "unknown function \"" + name + "\"" + hint);
    }
    const auto& lib = library();
    int best = -1, bestScore = 1 << 30;
    for (int c : cands) {
      const LibFunc& f = lib[size_t(c)];
      const size_t fixed = f.args.size();
      if (args.size() < fixed || (!f.variadic && args.size() != fixed)) continue;
      int score = 0;
      Base triple = Base::Void;
      bool ok = true;
      for (size_t k = 0; k < fixed && ok; ++k) {
        const ArgSpec& s = f.args[k];
        const V& a = args[k];
        if (s.array != (a.type.array != 0) && s.kind != ArgKind::Any) {
          ok = false;
          break;
        }
        switch (s.kind) {
          case ArgKind::Any: break;
          case ArgKind::Exact:
            if (a.type.base == s.base) break;
            if (a.type.base == Base::Float && (isTriple(s.base) || s.base == Base::Matrix) && !s.output) score += 2;
            else if (isPointLike(a.type.base) && isPointLike(s.base) && !s.output) score += 1;
            else ok = false;
            break;
          case ArgKind::Triple:
          case ArgKind::PointLike:
            if (triple == Base::Void && isTriple(a.type.base)) triple = a.type.base;
            if (isTriple(a.type.base) && (s.kind == ArgKind::Triple || isPointLike(a.type.base))) {
              if (triple != a.type.base && !(isPointLike(triple) && isPointLike(a.type.base))) ok = false;
            } else if (a.type.base == Base::Float && !s.output) {
              score += 2;
            } else {
              ok = false;
            }
            break;
        }
      }
      if (!ok) continue;
      // The result: a wanted type decides between overloads that differ only
      // in what they return (noise: float, point, vector or colour).
      const Base ret = f.retSameAsTriple ? (triple == Base::Void ? Base::Point : triple) : f.ret;
      if (want != Base::Void && ret != want) score += isTriple(want) && isTriple(ret) ? 3 : 4;
      if (score < bestScore) best = c, bestScore = score;
    }
    if (best < 0) {
      std::string have;
      for (size_t k = 0; k < args.size(); ++k) have += (k ? ", " : "") + args[k].type.str();
      std::string list;
      for (int c : cands) list += "\n      " + signature(lib[size_t(c)]);
      err(at, "no " + name + "(" + have + "); there are:" + list);
    }
    const LibFunc& f = lib[size_t(best)];
    Base triple = Base::Void;
    for (size_t k = 0; k < f.args.size(); ++k)
      if ((f.args[k].kind == ArgKind::Triple || f.args[k].kind == ArgKind::PointLike) && isTriple(args[k].type.base)) {
        triple = args[k].type.base;
        break;
      }
    if (triple == Base::Void) triple = isTriple(want) ? want : Base::Point;
    bool vary = f.alwaysVarying && !(uniformTarget_ && name == "random");
    std::vector<int> regs;
    for (size_t k = 0; k < args.size(); ++k) {
      V a = args[k];
      if (k < f.args.size()) {
        const ArgSpec& s = f.args[k];
        if (s.output) {
          // Written by the function: must be a variable.
          const Expr* src = exprs && k < exprs->size() ? (*exprs)[k] : nullptr;
          if (!src || src->kind != Expr::Var) err(at, name + "'s argument " + std::to_string(k + 1) + " must be a variable");
          const Sym* sym = lookup(src->text);
          if (sym->readOnly) err(src->loc, "\"" + src->text + "\" cannot be assigned");
          if (!P_.regs[size_t(sym->reg)].varying && (f.alwaysVarying || inVarying()) && sym->declared == Detail::Default &&
              !sym->key.empty()) {
            forced_.insert(sym->key);
            again_ = true;
          }
        } else if (s.kind == ArgKind::Exact) {
          a = convert(a, Type{s.base, s.array ? a.type.array : 0}, at);
        } else if (s.kind == ArgKind::Triple || s.kind == ArgKind::PointLike) {
          a = convert(a, Type{triple, 0}, at);
        }
        if (!s.output) vary |= a.varying;
      } else {
        // A variadic value; an output of message passing is a variable too.
        vary |= a.varying && !f.lights;
      }
      regs.push_back(a.reg);
    }
    if (f.gridWide) vary = true;
    const Base ret = f.retSameAsTriple ? triple : f.ret;
    int d = -1;
    if (ret != Base::Void) d = newTemp(ret, vary && ret != Base::String);
    const int argsAt = int(P_.args.size());
    for (int r : regs) P_.args.push_back(r);
    emit(Op::Call, d, argsAt, int(regs.size()), -1, best, at);
    if (name == "trace" || name == "transmission" || name == "occlusion" || name == "indirectdiffuse")
      warnOnce(name + "(): spangle traces no rays yet (" +
               (name == "transmission" ? std::string("1, nothing in the way") : name == "occlusion" ? "0, unoccluded: no rays and no occlusion maps yet" : "black") +
               ")");
    return V{d, Type{ret, 0}, vary && ret != Base::String};
  }

  static std::string signature(const LibFunc& f) {
    std::string s = std::string(f.retSameAsTriple ? "T" : baseName(f.ret)) + " " + f.name + "(";
    for (size_t k = 0; k < f.args.size(); ++k) {
      const ArgSpec& a = f.args[k];
      s += k ? ", " : "";
      if (a.output) s += "output ";
      s += a.kind == ArgKind::Exact ? baseName(a.base) : a.kind == ArgKind::Triple ? "T" : a.kind == ArgKind::PointLike ? "point" : "any";
      if (a.array) s += "[]";
    }
    if (f.variadic) s += std::string(f.args.empty() ? "" : ", ") + "...";
    return s + ")";
  }

  V callUser(const Expr& e, const std::vector<std::shared_ptr<Function>>& cands, Base want) {
    // Arguments first, then the overload whose formals take them.
    std::vector<V> args;
    for (auto& k : e.kids) args.push_back(expr(*k));
    const Function* fn = nullptr;
    int bestScore = 1 << 30;
    for (const auto& c : cands) {
      if (c->params.size() != args.size()) continue;
      int score = 0;
      bool ok = true;
      for (size_t k = 0; k < args.size() && ok; ++k) {
        const Type& t = c->params[k].type;
        const Type& a = args[k].type;
        if (t.base == a.base && (t.array == a.array || (t.array < 0 && a.array > 0))) continue;
        if (t.array || a.array) ok = false;
        else if (a.base == Base::Float && (isTriple(t.base) || t.base == Base::Matrix) && !c->params[k].output) score += 2;
        else if (isPointLike(a.base) && isPointLike(t.base)) score += 1;
        else ok = false;
      }
      if (!ok) continue;
      if (want != Base::Void && c->ret.base != want) score += 3;
      if (score < bestScore) fn = c.get(), bestScore = score;
    }
    if (!fn) {
      std::string have;
      for (size_t k = 0; k < args.size(); ++k) have += (k ? ", " : "") + args[k].type.str();
      err(e.loc, "no function " + e.text + "(" + have + ") takes these arguments");
    }
    if (std::count(inlining_.begin(), inlining_.end(), fn))
      err(e.loc, "function " + fn->name + " calls itself: RSL functions cannot recurse");
    if (inlining_.size() > 64) err(e.loc, "functions nested more than 64 calls deep");
    // Inlined: a scope of its own; inputs copied, outputs bound to the
    // caller's variables.
    const std::string path = inlinePath_;
    inlinePath_ += fn->name + "@" + std::to_string(e.loc.line) + ":" + std::to_string(e.loc.column) + "/";
    std::vector<std::map<std::string, Sym>> savedScopes;
    // A function sees the globals and its enclosing functions' variables
    // only through extern; its own scope starts from the globals.
    scopes_.emplace_back();
    for (size_t k = 0; k < args.size(); ++k) {
      const VarDecl& p = fn->params[k];
      Sym s;
      s.type = p.type;
      if (p.type.array < 0) s.type.array = args[k].type.array;
      s.declared = p.detail;
      s.key = inlinePath_ + "param:" + p.name;
      if (p.output) {
        const Expr& src = *e.kids[k];
        const Expr& var = src.kind == Expr::Index ? *src.kids[0] : src;
        if (src.kind != Expr::Var) err(src.loc, "argument " + std::to_string(k + 1) + " of " + fn->name +
                                                      " is an output: it must be a variable");
        const Sym* caller = lookup(var.text);
        if (!caller) err(src.loc, "unknown variable \"" + var.text + "\"");
        if (caller->readOnly) err(src.loc, "\"" + var.text + "\" cannot be assigned");
        if (caller->type.base != p.type.base && !(isPointLike(caller->type.base) && isPointLike(p.type.base)))
          err(src.loc, "output argument " + var.text + " is " + caller->type.str() + "; " + fn->name + " writes a " +
                           p.type.str());
        s = *caller;
        s.type = p.type;
        if (p.detail == Detail::Uniform && P_.regs[size_t(s.reg)].varying)
          err(src.loc, fn->name + "'s output \"" + p.name + "\" is uniform; " + var.text + " varies");
      } else {
        const V a = convert(args[k], s.type, e.kids[k]->loc);
        if (p.detail == Detail::Uniform && a.varying)
          err(e.kids[k]->loc, "argument " + std::to_string(k + 1) + " of " + fn->name + " (\"" + p.name +
                                  "\") is uniform, but this value varies by point");
        s.varying = p.detail == Detail::Varying || a.varying || forced_.count(s.key);
        Reg r;
        r.base = s.type.base;
        r.comps = components(s.type.base);
        r.elems = std::max(1, s.type.array);
        r.varying = s.varying;
        r.name = p.name;
        s.reg = addReg(r);
        emit(r.varying && inVarying() ? Op::MovM : Op::Mov, s.reg, a.reg, -1, -1, 0, e.loc);
      }
      scopes_.back()[p.name] = s;
    }
    FnCtx ctx;
    if (fn->ret.base != Base::Void) {
      ctx.resultKey = inlinePath_ + "result";
      Reg r;
      r.base = fn->ret.base;
      r.comps = components(fn->ret.base);
      r.varying = forced_.count(ctx.resultKey) > 0;
      r.name = fn->name + "()";
      ctx.result = addReg(r);
    }
    body(*fn->body, fn->name, fn->ret, ctx.result, ctx.resultKey, e.loc, fn);
    scopes_.pop_back();
    inlinePath_ = path;
    if (fn->ret.base == Base::Void) return V{-1, Type{Base::Void, 0}, false};
    return V{ctx.result, fn->ret, P_.regs[size_t(ctx.result)].varying};
  }

  /// A function's (or the shader's) body in a frame of its own (a loop run
  /// once), so that a return under a varying condition leaves by the masks.
  void body(const Stmt& b, const std::string& name, const Type& ret, int result, const std::string& resultKey,
            const FileLoc& at, const Function* fn = nullptr) {
    const std::string key = inlinePath_ + "frame:" + name;
    const bool varyingFrame = forced_.count(key) > 0;
    LoopCtx frame{varyingFrame, key, {}, {}, varyingFrames()};
    frame.isFunction = true;
    frame.entryVarying = varyingDepth_;
    if (varyingFrame) {
      emit(Op::LoopBegin, -1, -1, -1, -1, 0, at);
      emit(Op::LoopCond, -1, -1, -1, -1, -1, at);
      P_.maxLoopDepth = std::max(P_.maxLoopDepth, varyingFrames() + 1);
      ++varyingDepth_;
    }
    loops_.push_back(frame);
    FnCtx ctx;
    ctx.name = fn ? name : "";
    ctx.ret = ret;
    ctx.result = result;
    ctx.resultKey = resultKey;
    ctx.loopIndex = loops_.size() - 1;
    fns_.push_back(ctx);
    if (fn) inlining_.push_back(fn);
    funcs_.emplace_back();
    statement(b);
    funcs_.pop_back();
    if (fn) inlining_.pop_back();
    const FnCtx done = fns_.back();
    fns_.pop_back();
    loops_.pop_back();
    for (size_t j : done.jumps) patch(j);
    if (varyingFrame) {
      --varyingDepth_;
      emit(Op::LoopEnd, -1, -1, -1, -1, 0, at);
    }
  }

  const Unit& unit_;
  const SourceLines& src_;
  std::set<std::string>& forced_;
  bool again_ = false;
  Program P_;
  ShaderKind kind_ = ShaderKind::Surface;
  std::vector<std::map<std::string, Sym>> scopes_;
  std::vector<std::map<std::string, std::vector<std::shared_ptr<Function>>>> funcs_;
  std::map<std::tuple<int, bool, int>, std::vector<int>> free_;
  std::vector<int> live_;
  std::map<std::pair<int, std::vector<float>>, int> consts_;
  int varyingDepth_ = 0, maskDepth_ = 0;
  bool uniformTarget_ = false;  ///< compiling a value for a variable declared uniform
  std::vector<LoopCtx> loops_;
  std::vector<FnCtx> fns_;
  std::vector<const Function*> inlining_;
  std::string inlinePath_;
};

}  // namespace

CompileResult compileTokens(const std::vector<Tok>& toks, const SourceLines& lines, std::vector<std::string> files) {
  const Unit u = parse(toks, lines);
  CompileResult out;
  out.files = std::move(files);
  for (const auto& f : u.functions) {
    if (f->shader == ShaderKind::None) continue;
    // Compiled until the uniform/varying choices settle: a variable found
    // to vary is compiled varying from the start.
    std::set<std::string> forced;
    for (int pass = 0;; ++pass) {
      Compiler c(u, lines, forced);
      Program p = c.shader(*f);
      if (!c.again() || pass > 200) {
        out.shaders.push_back(std::move(p));
        break;
      }
    }
  }
  if (out.shaders.empty())
    throw SceneError(FileLoc{out.files.empty() ? std::string() : out.files[0], 1, 1},
                     "no shader in the file (only functions: define a surface, displacement, light, volume or imager)");
  return out;
}

CompileResult compileFile(const std::string& path, const PreprocessOptions& opts) {
  SourceLines lines;
  std::vector<std::string> files;
  const std::vector<Tok> toks = preprocessFile(path, opts, lines, &files);
  return compileTokens(toks, lines, files);
}

CompileResult compileText(const std::string& text, const std::string& name, const PreprocessOptions& opts) {
  SourceLines lines;
  std::vector<std::string> files;
  const std::vector<Tok> toks = preprocessText(text, name, opts, lines, &files);
  return compileTokens(toks, lines, files);
}

}  // namespace spangle::rsl
