#include "rsl/program.h"

#include "rsl/library.h"

#include <algorithm>
#include <cstring>

namespace spangle::rsl {

namespace {

constexpr char kMagic[8] = {'S', 'P', 'S', 'L', '\r', '\n', '\x1a', '\n'};

uint64_t fnv1a(const char* p, size_t n) {
  uint64_t h = 1469598103934665603ull;
  for (size_t i = 0; i < n; ++i) h = (h ^ uint8_t(p[i])) * 1099511628211ull;
  return h;
}

struct Writer {
  std::string out;
  void i32(int32_t v) { out.append(reinterpret_cast<const char*>(&v), 4); }
  void f32(float v) { out.append(reinterpret_cast<const char*>(&v), 4); }
  void str(const std::string& s) {
    i32(int32_t(s.size()));
    out += s;
  }
};

struct Reader {
  const std::string& in;
  size_t p = 0;
  bool ok = true;
  int32_t i32() {
    if (p + 4 > in.size()) return ok = false, 0;
    int32_t v;
    std::memcpy(&v, in.data() + p, 4);
    p += 4;
    return v;
  }
  float f32() {
    if (p + 4 > in.size()) return ok = false, 0.f;
    float v;
    std::memcpy(&v, in.data() + p, 4);
    p += 4;
    return v;
  }
  /// A count that must be plausible for what remains.
  size_t count(size_t each) {
    const int32_t n = i32();
    if (n < 0 || size_t(n) * std::max<size_t>(each, 1) > in.size() - std::min(p, in.size())) return ok = false, 0;
    return size_t(n);
  }
  std::string str() {
    const size_t n = count(1);
    if (!ok) return "";
    std::string s = in.substr(p, n);
    p += n;
    return s;
  }
};

/// Whether every instruction's registers have the shapes the machine
/// assumes of them (components, elements, uniform or varying): a program
/// read from a file is data, and one that disagrees would read or write
/// outside its registers.
bool shapesAgree(const Program& P) {
  auto R = [&](int r) -> const Reg& { return P.regs[size_t(r)]; };
  auto size = [&](int r) { return R(r).comps * R(r).elems; };
  auto fits = [&](int d, int a) { return R(d).varying || !R(a).varying; };  // a varying value needs a varying home
  const auto& lib = library();
  for (const Inst& in : P.code) {
    switch (in.op) {
      case Op::Mov:
      case Op::MovM:
        if (in.a < 0 || in.d < 0 || size(in.d) != size(in.a) || R(in.d).comps != R(in.a).comps || !fits(in.d, in.a))
          return false;
        break;
      case Op::Add: case Op::Sub: case Op::Mul: case Op::Div:
        if (in.a < 0 || in.b < 0 || in.d < 0 || R(in.a).comps != R(in.b).comps || R(in.d).comps != R(in.a).comps ||
            R(in.d).elems != 1 || R(in.a).elems != 1 || R(in.b).elems != 1 || !fits(in.d, in.a) || !fits(in.d, in.b))
          return false;
        break;
      case Op::Lt: case Op::Le: case Op::Gt: case Op::Ge: case Op::And: case Op::Or:
        if (in.a < 0 || in.b < 0 || in.d < 0 || size(in.a) != 1 || size(in.b) != 1 || size(in.d) != 1 ||
            !fits(in.d, in.a) || !fits(in.d, in.b))
          return false;
        break;
      case Op::Eq: case Op::Ne:
        if (in.a < 0 || in.b < 0 || in.d < 0 || size(in.a) != size(in.b) || size(in.d) != 1 || !fits(in.d, in.a) ||
            !fits(in.d, in.b))
          return false;
        break;
      case Op::Neg:
        if (in.a < 0 || in.d < 0 || size(in.d) != size(in.a) || !fits(in.d, in.a)) return false;
        break;
      case Op::Not:
        if (in.a < 0 || in.d < 0 || size(in.a) != 1 || size(in.d) != 1 || !fits(in.d, in.a)) return false;
        break;
      case Op::Promote:
        if (in.a < 0 || in.d < 0 || size(in.a) != 1 || (size(in.d) != 3 && size(in.d) != 16) || !fits(in.d, in.a))
          return false;
        break;
      case Op::Dot: case Op::Cross:
        if (in.a < 0 || in.b < 0 || in.d < 0 || size(in.a) != 3 || size(in.b) != 3 ||
            size(in.d) != (in.op == Op::Dot ? 1 : 3) || !fits(in.d, in.a) || !fits(in.d, in.b))
          return false;
        break;
      case Op::MatMul: case Op::MatDiv:
        if (in.a < 0 || in.b < 0 || in.d < 0 || size(in.a) != 16 || size(in.b) != 16 || size(in.d) != 16 ||
            !fits(in.d, in.a) || !fits(in.d, in.b))
          return false;
        break;
      case Op::Select:
        if (in.a < 0 || in.b < 0 || in.c < 0 || in.d < 0 || size(in.c) != 1 || size(in.a) != size(in.d) ||
            size(in.b) != size(in.d) || !fits(in.d, in.a) || !fits(in.d, in.b) || !fits(in.d, in.c))
          return false;
        break;
      case Op::Load:
        if (in.a < 0 || in.b < 0 || in.d < 0 || size(in.b) != 1 || R(in.d).comps != R(in.a).comps ||
            R(in.d).elems != 1 || !fits(in.d, in.a) || !fits(in.d, in.b))
          return false;
        break;
      case Op::Store:
      case Op::StoreM:
        if (in.a < 0 || in.c < 0 || in.d < 0 || size(in.a) != 1 || R(in.c).comps != R(in.d).comps ||
            R(in.c).elems != 1 || !fits(in.d, in.c) || !fits(in.d, in.a))
          return false;
        break;
      case Op::Tuple:
        if (in.d < 0 || size(in.d) != in.b) return false;
        for (int k = 0; k < in.b; ++k) {
          const int r = P.args[size_t(in.a + k)];
          if (size(r) != 1 || !fits(in.d, r)) return false;
        }
        break;
      case Op::Call: {
        const LibFunc& f = lib[size_t(in.x)];
        if (f.ret != Base::Void && !f.retSameAsTriple && (in.d < 0 || R(in.d).comps != components(f.ret))) return false;
        if (f.retSameAsTriple && (in.d < 0 || R(in.d).comps != 3)) return false;
        if (size_t(in.b) < f.args.size() || (!f.variadic && size_t(in.b) != f.args.size())) return false;
        for (size_t k = 0; k < f.args.size(); ++k) {
          const Reg& a = R(P.args[size_t(in.a) + k]);
          const ArgSpec& s = f.args[k];
          if (s.kind == ArgKind::Exact && a.comps != components(s.base)) return false;
          if ((s.kind == ArgKind::Triple || s.kind == ArgKind::PointLike) && a.comps != 3) return false;
          if (s.array != (a.elems > 1) && s.kind != ArgKind::Any && s.array) return false;
          if (!s.array && s.kind != ArgKind::Any && a.elems != 1) return false;
        }
        break;
      }
      case Op::JmpF:
      case Op::IfPush:
      case Op::Else:
      case Op::LoopCond:
        if (in.a >= 0 && size(in.a) != 1) return false;
        break;
      case Op::IllumNext:
        if (in.c == 2 && (size(P.args[size_t(in.b)]) != 3 || size(P.args[size_t(in.b + 1)]) != 1)) return false;
        break;
      case Op::Illuminate:
      case Op::Solar:
        for (int k = 0; k < in.b; ++k) {
          const int want = (in.op == Op::Illuminate ? (k == 2 ? 1 : 3) : (k == 1 ? 1 : 3));
          if (size(P.args[size_t(in.a + k)]) != want) return false;
        }
        break;
      case Op::ParamGiven: {
        const ParamInfo& pi = P.params[size_t(in.x)];
        if (in.d != pi.reg) return false;
        break;
      }
      default: break;
    }
  }
  for (const ParamInfo& pi : P.params) {
    const Reg& r = R(pi.reg);
    if (r.comps != components(pi.type.base) || r.elems != std::max(1, pi.type.array)) return false;
  }
  for (int g = 0; g < int(Global::Count); ++g)
    if (P.globalReg[g] >= 0 && R(P.globalReg[g]).global != g && R(P.globalReg[g]).global != -10 - g) return false;
  // A standard variable's register has that variable's shape (the machine
  // points it at the grid's array).
  for (const Reg& r : P.regs) {
    const int g = r.global >= 0 ? r.global : r.global <= -10 ? -10 - r.global : -1;
    if (g < 0) continue;
    const Global G = Global(g);
    const bool one = G == Global::u || G == Global::v || G == Global::s || G == Global::t || G == Global::alpha ||
                     G == Global::du || G == Global::dv || G == Global::time || G == Global::ncomps || G == Global::dtime;
    const bool uniform = G == Global::E || G == Global::du || G == Global::dv || G == Global::time ||
                         G == Global::ncomps || G == Global::dtime;
    if (r.comps != (one ? 1 : 3) || r.elems != 1 || r.varying == uniform) return false;
  }
  return true;
}

}  // namespace

std::string Program::serialize() const {
  Writer w;
  w.out.append(kMagic, 8);
  w.i32(kProgramVersion);
  w.str(name);
  w.i32(int(kind));
  w.str(source);
  w.i32(int32_t(params.size()));
  for (const ParamInfo& p : params) {
    w.str(p.name);
    w.i32(int(p.type.base));
    w.i32(p.type.array);
    w.i32(p.varying);
    w.i32(p.output);
    w.i32(p.reg);
    w.i32(p.computedDefault);
    w.i32(int32_t(p.constDefault.size()));
    for (float f : p.constDefault) w.f32(f);
    w.i32(int32_t(p.stringDefault.size()));
    for (auto& s : p.stringDefault) w.str(s);
  }
  w.i32(int32_t(regs.size()));
  for (const Reg& r : regs) {
    w.i32(int(r.base));
    w.i32(r.comps);
    w.i32(r.elems);
    w.i32(r.varying);
    w.i32(r.global);
    w.i32(r.param);
    w.i32(r.offset);
    w.str(r.name);
  }
  w.i32(int32_t(constants.size()));
  for (float f : constants) w.f32(f);
  w.i32(int32_t(strings.size()));
  for (auto& s : strings) w.str(s);
  w.i32(int32_t(args.size()));
  for (int32_t a : args) w.i32(a);
  w.i32(int32_t(code.size()));
  for (const Inst& in : code) {
    w.i32(int(in.op));
    w.i32(in.d);
    w.i32(in.a);
    w.i32(in.b);
    w.i32(in.c);
    w.i32(in.x);
    w.i32(in.loc);
  }
  w.i32(int32_t(locs.size()));
  for (const FileLoc& l : locs) {
    w.str(l.file);
    w.i32(l.line);
    w.i32(l.column);
  }
  w.i32(uniformFloats);
  w.i32(varyingFloats);
  w.i32(maxMaskDepth);
  w.i32(maxLoopDepth);
  for (int g : globalReg) w.i32(g);
  w.i32(int32_t(warnings.size()));
  for (auto& s : warnings) w.str(s);
  const uint64_t h = fnv1a(w.out.data(), w.out.size());
  w.out.append(reinterpret_cast<const char*>(&h), 8);
  return w.out;
}

bool Program::deserialize(const std::string& bytes) {
  if (bytes.size() < 8 + 4 + 8 || std::memcmp(bytes.data(), kMagic, 8) != 0) return false;
  uint64_t h;
  std::memcpy(&h, bytes.data() + bytes.size() - 8, 8);
  if (h != fnv1a(bytes.data(), bytes.size() - 8)) return false;  // cut short or changed
  const std::string body = bytes.substr(0, bytes.size() - 8);
  Reader r{body};
  r.p = 8;
  if (r.i32() != kProgramVersion) return false;
  Program P;
  P.name = r.str();
  P.kind = ShaderKind(r.i32());
  P.source = r.str();
  const size_t np = r.count(28);
  for (size_t k = 0; k < np && r.ok; ++k) {
    ParamInfo p;
    p.name = r.str();
    p.type.base = Base(r.i32());
    p.type.array = r.i32();
    p.varying = r.i32() != 0;
    p.output = r.i32() != 0;
    p.reg = r.i32();
    p.computedDefault = r.i32() != 0;
    const size_t nd = r.count(4);
    for (size_t j = 0; j < nd && r.ok; ++j) p.constDefault.push_back(r.f32());
    const size_t ns = r.count(4);
    for (size_t j = 0; j < ns && r.ok; ++j) p.stringDefault.push_back(r.str());
    P.params.push_back(std::move(p));
  }
  const size_t nr = r.count(32);
  for (size_t k = 0; k < nr && r.ok; ++k) {
    Reg g;
    g.base = Base(r.i32());
    g.comps = r.i32();
    g.elems = r.i32();
    g.varying = r.i32() != 0;
    g.global = r.i32();
    g.param = r.i32();
    g.offset = r.i32();
    g.name = r.str();
    P.regs.push_back(std::move(g));
  }
  const size_t nc = r.count(4);
  for (size_t k = 0; k < nc && r.ok; ++k) P.constants.push_back(r.f32());
  const size_t nstr = r.count(4);
  for (size_t k = 0; k < nstr && r.ok; ++k) P.strings.push_back(r.str());
  const size_t na = r.count(4);
  for (size_t k = 0; k < na && r.ok; ++k) P.args.push_back(r.i32());
  const size_t ni = r.count(28);
  for (size_t k = 0; k < ni && r.ok; ++k) {
    Inst in;
    const int32_t op = r.i32();
    if (op < 0 || op > int32_t(Op::Count)) return false;
    in.op = Op(op);
    in.d = r.i32(), in.a = r.i32(), in.b = r.i32(), in.c = r.i32(), in.x = r.i32(), in.loc = r.i32();
    P.code.push_back(in);
  }
  const size_t nl = r.count(12);
  for (size_t k = 0; k < nl && r.ok; ++k) {
    FileLoc l;
    l.file = r.str();
    l.line = r.i32();
    l.column = r.i32();
    P.locs.push_back(std::move(l));
  }
  P.uniformFloats = r.i32();
  P.varyingFloats = r.i32();
  P.maxMaskDepth = r.i32();
  P.maxLoopDepth = r.i32();
  for (int& g : P.globalReg) g = r.i32();
  const size_t nw = r.count(4);
  for (size_t k = 0; k < nw && r.ok; ++k) P.warnings.push_back(r.str());
  if (!r.ok || r.p != body.size()) return false;

  // Everything the machine will index must be in range: a program is data,
  // and a damaged one must not reach memory it does not own.
  const int R = int(P.regs.size());
  auto reg = [&](int x, bool optional) { return (optional && x == -1) || (x >= 0 && x < R); };
  if (P.uniformFloats < 0 || P.varyingFloats < 0 || P.uniformFloats > (1 << 24) || P.varyingFloats > (1 << 20))
    return false;
  for (const Reg& g : P.regs) {
    if (g.comps != components(g.base) || g.comps < 1 || g.elems < 1 || g.elems > 65536) return false;
    const bool bound = g.global >= 0 && g.global < int(Global::Count);
    const bool copyIn = g.global <= -10 && -10 - g.global < int(Global::Count);
    if (g.global != -1 && !bound && !copyIn) return false;
    if (!bound) {
      const long size = long(g.comps) * g.elems;
      if (g.offset < 0 || g.offset + size > (g.varying ? P.varyingFloats : P.uniformFloats)) return false;
    }
    if (g.param <= -2 && size_t(-2 - g.param) + size_t(g.comps * g.elems) > P.constants.size()) return false;
    if (g.param >= int(P.params.size())) return false;
  }
  for (int g : P.globalReg)
    if (!reg(g, true)) return false;
  for (const ParamInfo& p : P.params)
    if (!reg(p.reg, false)) return false;
  for (int32_t a : P.args)
    if (!reg(a, false)) return false;
  const int nlib = int(library().size());
  for (const Inst& in : P.code) {
    if (!reg(in.d, true) || in.loc < -1 || in.loc >= int(P.locs.size())) return false;
    switch (in.op) {
      case Op::Call:
      case Op::Tuple:
        if (in.a < 0 || in.b < 0 || size_t(in.a) + size_t(in.b) > P.args.size()) return false;
        if (in.op == Op::Call && (in.x < 0 || in.x >= nlib)) return false;
        if (in.op == Op::Call && in.c != -1) {
          // diffuse() paired with a later specular() of the same normal.
          if (library()[size_t(in.x)].name != "diffuse" || in.c <= 0 || in.c >= int(P.code.size())) return false;
          const Inst& sp = P.code[size_t(in.c)];
          if (sp.op != Op::Call || sp.x < 0 || sp.x >= nlib || library()[size_t(sp.x)].name != "specular" || sp.b < 3 ||
              sp.a < 0 || size_t(sp.a) + 3 > P.args.size())
            return false;
        }
        break;
      case Op::Illuminate:
      case Op::Solar:
        if (in.a < 0 || in.b < 0 || size_t(in.a) + size_t(in.b) > P.args.size()) return false;
        break;
      case Op::IllumNext:
        if (!reg(in.a, true) || in.b < 0 || (in.c != 0 && in.c != 2) || size_t(in.b) + size_t(in.c) > P.args.size())
          return false;
        if (in.x < 0 || in.x > int(P.code.size())) return false;
        break;
      case Op::Jmp:
      case Op::JmpF:
      case Op::JmpNone:
        if (in.x < 0 || in.x > int(P.code.size())) return false;
        if (in.op == Op::JmpF && !reg(in.a, false)) return false;
        break;
      case Op::LoopCond:
        if (!reg(in.a, true) || in.x < -1 || in.x > int(P.code.size())) return false;
        break;
      case Op::ParamGiven:
        if (in.x < 0 || in.x >= int(P.params.size()) || in.a < 0 || in.a > int(P.code.size())) return false;
        break;
      case Op::ParamOut:
        if (in.x < 0 || in.x >= int(P.params.size()) || !reg(in.a, false)) return false;
        break;
      case Op::Break:
      case Op::Continue:
        if (in.b < 0 || in.b > 4096) return false;
        break;
      default:
        if (!reg(in.a, true) || !reg(in.b, true) || !reg(in.c, true)) return false;
    }
  }
  if (!shapesAgree(P)) return false;
  *this = std::move(P);
  return true;
}

}  // namespace spangle::rsl
