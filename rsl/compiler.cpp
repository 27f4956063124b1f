#include "rsl/compiler.h"
#include "rsl/compiler_internal.h"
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
                                "ncomps", "alpha", "dtime", "dPdtime"};
  return names[int(g)];
}

using namespace compiler_detail;

namespace compiler_detail {

Program Compiler::shader(const Function& f) {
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

void Compiler::pairLighting() {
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

bool Compiler::visible(Global g) const {
  switch (kind_) {
    case ShaderKind::Imager:
      return g == Global::P || g == Global::Ci || g == Global::Oi || g == Global::alpha || g == Global::u ||
             g == Global::v || g == Global::du || g == Global::dv || g == Global::s || g == Global::t ||
             g == Global::ncomps || g == Global::time;
    default: return true;
  }
}

int Compiler::addReg(Reg r) {
  P_.regs.push_back(std::move(r));
  return int(P_.regs.size()) - 1;
}

int Compiler::newTemp(Base b, bool varying, int elems) {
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

void Compiler::tempRelease(size_t mark) {
  while (live_.size() > mark) {
    const int r = live_.back();
    live_.pop_back();
    const Reg& g = P_.regs[size_t(r)];
    free_[std::make_tuple(int(g.base), g.varying, g.elems)].push_back(r);
  }
}

int Compiler::loc(const FileLoc& l) {
  P_.locs.push_back(l);
  return int(P_.locs.size()) - 1;
}

size_t Compiler::emit(Op op, int d, int a, int b, int c, int x, const FileLoc& at) {
  Inst in;
  in.op = op, in.d = d, in.a = a, in.b = b, in.c = c, in.x = x;
  in.loc = loc(at);
  P_.code.push_back(in);
  return P_.code.size() - 1;
}

void Compiler::patch(size_t at) {
  Inst& in = P_.code[at];
  if (in.op == Op::ParamGiven) in.a = int(P_.code.size());
  else in.x = int(P_.code.size());
}

int Compiler::constant(const std::vector<float>& v, Base b) {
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

int Compiler::stringConst(const std::string& s) {
  auto it = std::find(P_.strings.begin(), P_.strings.end(), s);
  const int idx = it == P_.strings.end() ? int(P_.strings.size()) : int(it - P_.strings.begin());
  if (it == P_.strings.end()) P_.strings.push_back(s);
  return constant({float(idx)}, Base::String);
}

void Compiler::layout() {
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

bool Compiler::has(const Stmt& s, Stmt::Kind k) {
  if (s.kind == k) return true;
  for (const auto& b : s.body)
    if (b && has(*b, k)) return true;
  return false;
}

bool Compiler::constantDefault(const VarDecl& d, ParamInfo& pi) {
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

const Sym* Compiler::lookup(const std::string& name) const {
  for (auto it = scopes_.rbegin(); it != scopes_.rend(); ++it)
    if (auto f = it->find(name); f != it->end()) return &f->second;
  return nullptr;
}

void Compiler::store(const Sym& sym, const V& val, const FileLoc& at, bool checkRO) {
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

void Compiler::initialize(const Sym& sym, const VarDecl& d, bool checkRO, bool uniformOnly) {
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

Sym Compiler::declare(const VarDecl& d, bool extern_) {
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

}  // namespace compiler_detail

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
