#include "rsl/vm.h"

#include <spangle/plugin.h>
#include <spangle/sdk.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>

namespace spangle::rsl {

namespace {

/// The grid's arrays as the machine's registers see them.
float* vec(const SpVec3* p) { return reinterpret_cast<float*>(const_cast<SpVec3*>(p)); }
float* fl(const float* p) { return const_cast<float*>(p); }

// ---------------------------------------------------------------- kernels
// Every instruction is one of these loops over the grid. The operands'
// strides are 0 (uniform) or their components (varying); the common shapes
// (1 and 3 components, both varying or one uniform) are instantiated so
// the compiler vectorises them.

template <int C, bool AV, bool BV, class F>
void loop2(float* __restrict d, const float* __restrict a, const float* __restrict b, int n, F f) {
  for (int i = 0; i < n; ++i)
    for (int c = 0; c < C; ++c) d[i * C + c] = f(a[(AV ? i * C : 0) + c], b[(BV ? i * C : 0) + c]);
}

template <bool AV, bool BV, class F>
void loop2n(float* __restrict d, const float* __restrict a, const float* __restrict b, int n, int C, F f) {
  for (int i = 0; i < n; ++i)
    for (int c = 0; c < C; ++c) d[i * C + c] = f(a[(AV ? i * C : 0) + c], b[(BV ? i * C : 0) + c]);
}

template <class F>
void binary(float* d, bool dv, const float* a, bool av, const float* b, bool bv, int comps, int n, F f) {
  if (!dv) n = 1, av = bv = false;
  if (comps == 1) {
    if (av && bv) loop2<1, true, true>(d, a, b, n, f);
    else if (av) loop2<1, true, false>(d, a, b, n, f);
    else if (bv) loop2<1, false, true>(d, a, b, n, f);
    else loop2<1, false, false>(d, a, b, n, f);
  } else if (comps == 3) {
    if (av && bv) loop2<3, true, true>(d, a, b, n, f);
    else if (av) loop2<3, true, false>(d, a, b, n, f);
    else if (bv) loop2<3, false, true>(d, a, b, n, f);
    else loop2<3, false, false>(d, a, b, n, f);
  } else {
    if (av && bv) loop2n<true, true>(d, a, b, n, comps, f);
    else if (av) loop2n<true, false>(d, a, b, n, comps, f);
    else if (bv) loop2n<false, true>(d, a, b, n, comps, f);
    else loop2n<false, false>(d, a, b, n, comps, f);
  }
}

template <class F>
void unary(float* d, bool dv, const float* a, bool av, int comps, int n, F f) {
  if (!dv) n = 1, av = false;
  const int sa = av ? comps : 0;
  for (int i = 0; i < n; ++i)
    for (int c = 0; c < comps; ++c) d[i * comps + c] = f(a[i * sa + c]);
}

void matMul(const float* a, const float* b, float* d) {
  float r[16];
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) {
      float s = 0;
      for (int k = 0; k < 4; ++k) s += a[i * 4 + k] * b[k * 4 + j];
      r[i * 4 + j] = s;
    }
  std::memcpy(d, r, sizeof r);
}

bool matInverse(const float* m, float* out) {
  // Gauss-Jordan with partial pivoting, in double.
  double a[4][8];
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 8; ++j) a[i][j] = j < 4 ? m[i * 4 + j] : (j - 4 == i ? 1.0 : 0.0);
  for (int c = 0; c < 4; ++c) {
    int p = c;
    for (int r = c + 1; r < 4; ++r)
      if (std::abs(a[r][c]) > std::abs(a[p][c])) p = r;
    if (std::abs(a[p][c]) < 1e-30) return false;
    for (int j = 0; j < 8; ++j) std::swap(a[c][j], a[p][j]);
    const double inv = 1.0 / a[c][c];
    for (int j = 0; j < 8; ++j) a[c][j] *= inv;
    for (int r = 0; r < 4; ++r)
      if (r != c) {
        const double f = a[r][c];
        for (int j = 0; j < 8; ++j) a[r][j] -= f * a[c][j];
      }
  }
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) out[i * 4 + j] = float(a[i][j + 4]);
  return true;
}

const float kZeros[64] = {};

/// illuminance's category: a comma-separated list of names, each one the
/// light must be in (any of them), or "-name" it must not be in.
bool categoryMatch(const std::string& want, const std::string& have) {
  auto split = [](const std::string& s) {
    std::vector<std::string> out;
    std::string cur;
    for (char c : s + ",") {
      if (c == ',') {
        if (!cur.empty()) out.push_back(cur);
        cur.clear();
      } else if (c != ' ' && c != '\t') {
        cur += c;
      }
    }
    return out;
  };
  const std::vector<std::string> mine = split(have);
  auto in = [&](const std::string& x) { return std::find(mine.begin(), mine.end(), x) != mine.end(); };
  bool positive = false, matched = false;
  for (const std::string& t : split(want)) {
    if (t[0] == '-') {
      if (in(t.substr(1))) return false;
    } else {
      positive = true;
      matched |= in(t);
    }
  }
  return !positive || matched;
}

}  // namespace

// ------------------------------------------------------------------ context

const std::string& Context::str(const Val& v) const { return vm->string(v.p[0]); }
float Context::newString(std::string s) const { return vm->addString(std::move(s)); }
void Context::warn(const std::string& msg) const { vm->warn(msg); }

const std::string& Machine::string(float index) const {
  static const std::string empty;
  const long k = long(index);
  const size_t own = prog_->strings.size();
  if (k >= 0 && size_t(k) < own) return prog_->strings[size_t(k)];
  return k >= 0 && size_t(k) - own < strings_.size() ? strings_[size_t(k) - own] : empty;
}

float Machine::addString(std::string s) {
  // Strings made per point would grow without end: reuse equal ones.
  const size_t own = prog_->strings.size();
  for (size_t k = 0; k < strings_.size(); ++k)
    if (strings_[k] == s) return float(own + k);
  if (strings_.size() > 100000) return 0.f;
  strings_.push_back(std::move(s));
  return float(own + strings_.size() - 1);
}

void Machine::warn(const std::string& msg) {
  if (std::find(warned_.begin(), warned_.end(), msg) != warned_.end()) return;
  warned_.push_back(msg);
  if (g_ && g_->host && g_->host->warning) {
    const std::string text = "shader \"" + prog_->name + "\": " + msg;
    g_->host->warning(g_->host, text.c_str());
  }
}

Val Machine::val(int reg) const {
  const Reg& r = prog_->regs[size_t(reg)];
  Val v;
  v.p = ptrs_[size_t(reg)];
  v.base = r.base;
  v.comps = r.comps;
  v.elems = r.elems;
  v.varying = r.varying;
  return v;
}

int Machine::run(const Program& prog, SpGlobals* g) {
  thread_local Machine m;
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  if (sdk::wideShading()) return m.execWide(prog, g);
#endif
  return m.exec(prog, g);
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
/// The machine's AVX2 build: every loop over the grid 8 floats a vector, the
/// same IEEE operations (not FMA), the same bits (as the SDK's wide<F>).
__attribute__((target("avx2"), flatten)) int Machine::execWide(const Program& prog, SpGlobals* g) {
  return exec(prog, g);
}
#else
int Machine::execWide(const Program& prog, SpGlobals* g) { return exec(prog, g); }
#endif

void Machine::bindFrame(const Program& P, SpGlobals* g) {
  // The frame: uniform registers, varying ones, and the standard variables
  // bound to the grid's arrays.
  uniform_.resize(size_t(P.uniformFloats) + 64);
  varying_.resize(size_t(P.varyingFloats) * size_t(n_) + 3 * size_t(n_) * 3);
  scratchL_ = varying_.data() + size_t(P.varyingFloats) * size_t(n_);  // a light's own L
  float* zeros3 = scratchL_ + 3 * size_t(n_);  // a missing triple
  std::memset(scratchL_, 0, sizeof(float) * 3 * size_t(n_) * 2);
  float* uniformGlobals = uniform_.data() + P.uniformFloats;  // du, dv, time, E, ...
  ptrs_.resize(P.regs.size());
  const bool light = P.kind == ShaderKind::Light;
  for (size_t k = 0; k < P.regs.size(); ++k) {
    const Reg& r = P.regs[k];
    int gl = r.global;
    const bool copyIn = gl <= -10;
    if (copyIn) gl = -10 - gl;
    if (gl < 0 || copyIn) {
      ptrs_[k] = r.varying ? varying_.data() + size_t(r.offset) * size_t(n_) : uniform_.data() + r.offset;
      if (r.param <= -2) {
        const size_t c = size_t(-2 - r.param);
        std::memcpy(ptrs_[k], P.constants.data() + c, sizeof(float) * size_t(r.comps * r.elems));
      }
      if (!copyIn) continue;
    }
    float* src = nullptr;
    switch (Global(gl)) {
      case Global::P: src = vec(g->P); break;
      case Global::N: src = vec(g->N); break;
      case Global::Ng: src = vec(g->Ng); break;
      case Global::I: src = vec(g->I); break;
      case Global::dPdu: src = vec(g->dPdu); break;
      case Global::dPdv: src = vec(g->dPdv); break;
      case Global::u: src = fl(g->u); break;
      case Global::v: src = fl(g->v); break;
      case Global::s: src = fl(g->s); break;
      case Global::t: src = fl(g->t); break;
      case Global::Cs: src = vec(g->Cs); break;
      case Global::Os: src = vec(g->Os); break;
      case Global::Ci: src = vec(g->Ci); break;
      case Global::Oi: src = vec(g->Oi); break;
      case Global::Cl: src = light ? vec(g->Cl) : zeros3; break;
      case Global::L: src = light ? scratchL_ : zeros3; break;
      case Global::Ps: src = vec(g->P); break;
      case Global::Ns: src = vec(g->N); break;
      case Global::alpha: src = g->alpha; break;
      case Global::E: src = uniformGlobals + 0, src[0] = src[1] = src[2] = 0; break;
      case Global::du: src = uniformGlobals + 3, *src = g->du; break;
      case Global::dv: src = uniformGlobals + 4, *src = g->dv; break;
      case Global::time: src = uniformGlobals + 5, *src = g->time; break;
      case Global::ncomps: src = uniformGlobals + 6, *src = 3; break;
      case Global::dtime: src = uniformGlobals + 7, *src = g->dtime; break;
      case Global::dPdtime: src = g->dPdtime ? vec(g->dPdtime) : nullptr; break;
      default: break;
    }
    if (!src) src = zeros3;  // not given to this kind of shader: zeros
    if (copyIn) std::memcpy(ptrs_[k], src, sizeof(float) * size_t(r.comps) * size_t(r.varying ? n_ : 1));
    else ptrs_[k] = src;
  }
}

uint8_t* Machine::pushMask() {
  if (++top_ >= masks_.size()) masks_.emplace_back(size_t(n_));
  masks_[top_].resize(size_t(n_));
  return masks_[top_].data();
}

bool Machine::anyOn(const uint8_t* m) const {
  for (int i = 0; i < n_; ++i)
    if (m[i]) return true;
  return false;
}

bool Machine::truth(int reg, int i) const {
  const Reg& r = prog_->regs[size_t(reg)];
  return ptrs_[size_t(reg)][r.varying ? i : 0] != 0.f;
}

/// Mov, MovM: d = a, masked or not.
void Machine::opMove(const Inst& in) {
  const Program& P = *prog_;
  const int n = n_;
  const Reg& rd = P.regs[size_t(in.d)];
  const Reg& ra = P.regs[size_t(in.a)];
  float* d = ptrs_[size_t(in.d)];
  const float* a = ptrs_[size_t(in.a)];
  const int C = rd.comps * rd.elems;
  if (d == a) return;
  if (!rd.varying) {
    std::memmove(d, a, sizeof(float) * size_t(C));
    return;
  }
  const uint8_t* m = masks_[top_].data();
  if (ra.varying) {
    if (in.op == Op::Mov) std::memmove(d, a, sizeof(float) * size_t(C) * size_t(n));
    else if (rd.elems == 1) {
      for (int i = 0; i < n; ++i)
        if (m[i])
          for (int c = 0; c < C; ++c) d[i * C + c] = a[i * C + c];
    } else {
      // Arrays: element-major.
      const int ec = rd.comps;
      for (int e = 0; e < rd.elems; ++e)
        for (int i = 0; i < n; ++i)
          if (m[i])
            for (int c = 0; c < ec; ++c)
              d[(size_t(e) * n + i) * ec + c] = a[(size_t(e) * n + i) * ec + c];
    }
  } else {
    const int ec = rd.comps;
    for (int e = 0; e < rd.elems; ++e)
      for (int i = 0; i < n; ++i)
        if (in.op == Op::Mov || m[i])
          for (int c = 0; c < ec; ++c) d[(size_t(e) * n + i) * ec + c] = a[e * ec + c];
  }
}

/// Arithmetic and comparisons, component by component.
void Machine::opArith(const Inst& in) {
  const Program& P = *prog_;
  const int n = n_;
  const Reg& rd = P.regs[size_t(in.d)];
  const Reg& ra = P.regs[size_t(in.a)];
  const Reg& rb = P.regs[size_t(in.b)];
  float* d = ptrs_[size_t(in.d)];
  const float *a = ptrs_[size_t(in.a)], *b = ptrs_[size_t(in.b)];
  const int C = ra.comps;
  switch (in.op) {
    case Op::Add: binary(d, rd.varying, a, ra.varying, b, rb.varying, C, n, [](float x, float y) { return x + y; }); break;
    case Op::Sub: binary(d, rd.varying, a, ra.varying, b, rb.varying, C, n, [](float x, float y) { return x - y; }); break;
    case Op::Mul: binary(d, rd.varying, a, ra.varying, b, rb.varying, C, n, [](float x, float y) { return x * y; }); break;
    case Op::Div: binary(d, rd.varying, a, ra.varying, b, rb.varying, C, n, [](float x, float y) { return x / y; }); break;
    case Op::Lt: binary(d, rd.varying, a, ra.varying, b, rb.varying, 1, n, [](float x, float y) { return x < y ? 1.f : 0.f; }); break;
    case Op::Le: binary(d, rd.varying, a, ra.varying, b, rb.varying, 1, n, [](float x, float y) { return x <= y ? 1.f : 0.f; }); break;
    case Op::Gt: binary(d, rd.varying, a, ra.varying, b, rb.varying, 1, n, [](float x, float y) { return x > y ? 1.f : 0.f; }); break;
    case Op::Ge: binary(d, rd.varying, a, ra.varying, b, rb.varying, 1, n, [](float x, float y) { return x >= y ? 1.f : 0.f; }); break;
    case Op::And: binary(d, rd.varying, a, ra.varying, b, rb.varying, 1, n, [](float x, float y) { return (x != 0.f && y != 0.f) ? 1.f : 0.f; }); break;
    default: binary(d, rd.varying, a, ra.varying, b, rb.varying, 1, n, [](float x, float y) { return (x != 0.f || y != 0.f) ? 1.f : 0.f; }); break;
  }
}

/// Eq, Ne: every component equal (strings by value).
void Machine::opEquals(const Inst& in) {
  const Program& P = *prog_;
  const int n = n_;
  const Reg& rd = P.regs[size_t(in.d)];
  const Reg& ra = P.regs[size_t(in.a)];
  const Reg& rb = P.regs[size_t(in.b)];
  float* d = ptrs_[size_t(in.d)];
  const float *a = ptrs_[size_t(in.a)], *b = ptrs_[size_t(in.b)];
  const bool eq = in.op == Op::Eq;
  if (ra.base == Base::String) {
    d[0] = (string(a[0]) == string(b[0])) == eq ? 1.f : 0.f;
    return;
  }
  const int C = ra.comps, N = rd.varying ? n : 1;
  const int sa = ra.varying ? C : 0, sb = rb.varying ? C : 0;
  for (int i = 0; i < N; ++i) {
    bool same = true;
    for (int c = 0; c < C; ++c) same &= a[i * sa + c] == b[i * sb + c];
    d[i] = same == eq ? 1.f : 0.f;
  }
}

/// A float to a triple (or a matrix: its diagonal).
void Machine::opPromote(const Inst& in) {
  const Program& P = *prog_;
  const int n = n_;
  const Reg& rd = P.regs[size_t(in.d)];
  const Reg& ra = P.regs[size_t(in.a)];
  float* d = ptrs_[size_t(in.d)];
  const float* a = ptrs_[size_t(in.a)];
  const int N = rd.varying ? n : 1, sa = ra.varying ? 1 : 0;
  if (rd.comps == 16) {
    for (int i = 0; i < N; ++i)
      for (int c = 0; c < 16; ++c) d[i * 16 + c] = (c % 5 == 0) ? a[i * sa] : 0.f;
  } else {
    for (int i = 0; i < N; ++i) d[i * 3] = d[i * 3 + 1] = d[i * 3 + 2] = a[i * sa];
  }
}

/// Dot, Cross of triples.
void Machine::opDotCross(const Inst& in) {
  const Program& P = *prog_;
  const int n = n_;
  const Reg& rd = P.regs[size_t(in.d)];
  const Reg& ra = P.regs[size_t(in.a)];
  const Reg& rb = P.regs[size_t(in.b)];
  float* d = ptrs_[size_t(in.d)];
  const float *a = ptrs_[size_t(in.a)], *b = ptrs_[size_t(in.b)];
  const int N = rd.varying ? n : 1, sa = ra.varying ? 3 : 0, sb = rb.varying ? 3 : 0;
  if (in.op == Op::Dot) {
    for (int i = 0; i < N; ++i) {
      const float* x = a + i * sa;
      const float* y = b + i * sb;
      d[i] = x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
    }
  } else {
    for (int i = 0; i < N; ++i) {
      const float* x = a + i * sa;
      const float* y = b + i * sb;
      const float cx = x[1] * y[2] - x[2] * y[1], cy = x[2] * y[0] - x[0] * y[2], cz = x[0] * y[1] - x[1] * y[0];
      d[i * 3] = cx, d[i * 3 + 1] = cy, d[i * 3 + 2] = cz;
    }
  }
}

/// MatMul, MatDiv (a times the inverse of b).
void Machine::opMatrix(const Inst& in) {
  const Program& P = *prog_;
  const int n = n_;
  const Reg& rd = P.regs[size_t(in.d)];
  const Reg& ra = P.regs[size_t(in.a)];
  const Reg& rb = P.regs[size_t(in.b)];
  const int N = rd.varying ? n : 1, sa = ra.varying ? 16 : 0, sb = rb.varying ? 16 : 0;
  for (int i = 0; i < N; ++i) {
    float inv[16];
    const float* bm = ptrs_[size_t(in.b)] + i * sb;
    if (in.op == Op::MatDiv) {
      if (!matInverse(bm, inv)) std::fill(inv, inv + 16, 0.f);
      bm = inv;
    }
    matMul(ptrs_[size_t(in.a)] + i * sa, bm, ptrs_[size_t(in.d)] + i * 16);
  }
}

/// d = c ? a : b.
void Machine::opSelect(const Inst& in) {
  const Program& P = *prog_;
  const int n = n_;
  const Reg& rd = P.regs[size_t(in.d)];
  const Reg& ra = P.regs[size_t(in.a)];
  const Reg& rb = P.regs[size_t(in.b)];
  const Reg& rc = P.regs[size_t(in.c)];
  float* d = ptrs_[size_t(in.d)];
  const float *a = ptrs_[size_t(in.a)], *b = ptrs_[size_t(in.b)], *c = ptrs_[size_t(in.c)];
  const int C = rd.comps * rd.elems, N = rd.varying ? n : 1;
  const int sa = ra.varying ? C : 0, sb = rb.varying ? C : 0, sc = rc.varying ? 1 : 0;
  for (int i = 0; i < N; ++i) {
    const float* src = c[i * sc] != 0.f ? a + i * sa : b + i * sb;
    for (int k = 0; k < C; ++k) d[i * C + k] = src[k];
  }
}

/// Load: d = a[b]; Store, StoreM: d[a] = c (indices clamped, warned).
void Machine::opArray(const Inst& in) {
  const Program& P = *prog_;
  const int n = n_;
  // Load: d = a[b]. Store (and StoreM, masked): d[a] = c.
  const bool load = in.op == Op::Load;
  const int arrReg = load ? in.a : in.d, ixReg = load ? in.b : in.a, valReg = load ? in.d : in.c;
  const Reg& rarr = P.regs[size_t(arrReg)];
  const Reg& rix = P.regs[size_t(ixReg)];
  const Reg& rval = P.regs[size_t(valReg)];
  float* arr = ptrs_[size_t(arrReg)];
  const float* ix = ptrs_[size_t(ixReg)];
  float* v = ptrs_[size_t(valReg)];
  const int C = rarr.comps, E = rarr.elems;
  const bool vary = rarr.varying || rix.varying || (load ? P.regs[size_t(in.d)].varying : rval.varying);
  const int N = vary ? n : 1;
  const uint8_t* m = masks_[top_].data();
  bool bad = false;
  for (int i = 0; i < N; ++i) {
    if (in.op == Op::StoreM && !m[i]) continue;
    long e = long(std::floor(ix[rix.varying ? i : 0]));
    if (e < 0 || e >= E) bad = true, e = std::clamp(e, 0L, long(E - 1));
    float* slot = rarr.varying ? arr + (size_t(e) * size_t(n) + size_t(i)) * size_t(C) : arr + size_t(e) * size_t(C);
    float* other = v + (rval.varying ? size_t(i) * size_t(C) : 0);
    if (load) std::memcpy(other, slot, sizeof(float) * size_t(C));
    else if (rarr.varying || i == 0) std::memcpy(slot, other, sizeof(float) * size_t(C));
  }
  if (bad) warn("an array index is outside its array (clamped) at " + P.locs[size_t(in.loc)].str());
}

/// d = (args).
void Machine::opTuple(const Inst& in) {
  const Program& P = *prog_;
  const int n = n_;
  const Reg& rd = P.regs[size_t(in.d)];
  float* d = ptrs_[size_t(in.d)];
  const int N = rd.varying ? n : 1, C = in.b;
  for (int k = 0; k < C; ++k) {
    const int r = P.args[size_t(in.a + k)];
    const float* s = ptrs_[size_t(r)];
    const int ss = P.regs[size_t(r)].varying ? 1 : 0;
    for (int i = 0; i < N; ++i) d[i * C + k] = s[i * ss];
  }
}

/// A library function.
void Machine::opCall(const Inst& in, size_t& pc) {
  const Program& P = *prog_;
  const int n = n_;
  SpGlobals* g = g_;
  std::vector<Val>& args = args_;
  const LibFunc& f = library()[size_t(in.x)];
  args.resize(size_t(in.b));
  for (int k = 0; k < in.b; ++k) args[size_t(k)] = val(P.args[size_t(in.a + k)]);
  Val d = in.d >= 0 ? val(in.d) : Val{};
  Context c;
  c.n = n;
  c.g = g;
  c.mask = masks_[top_].data();
  c.vm = this;
  c.pc = int(pc - 1);
  f.fn(c, d, args.data(), in.b);
}

/// Break, Continue: the active points leave b loops (or this pass of one).
void Machine::opBreak(const Inst& in) {
  const int n = n_;
  const int k = std::min<int>(in.b, int(loops_.size()));
  if (k <= 0) return;
  const size_t outer = loops_[loops_.size() - size_t(k)];
  active_.assign(masks_[top_].begin(), masks_[top_].end());
  const std::vector<uint8_t>& active = active_;
  for (size_t s = outer + (in.op == Op::Continue ? 1 : 0); s <= top_; ++s) {
    uint8_t* m = masks_[s].data();
    for (int i = 0; i < n; ++i) m[i] = m[i] && !active[size_t(i)];
  }
}

/// illuminance: the next light of the category (L, Cl bound, the mask its cone); to x after the last.
void Machine::opIllumNext(const Inst& in, size_t& pc) {
  const Program& P = *prog_;
  const int n = n_;
  SpGlobals* g = g_;
  int l = illum_.back() + 1;
  const std::string cat = in.a >= 0 ? string(ptrs_[size_t(in.a)][0]) : std::string();
  for (; l < g->nlights; ++l) {
    if (g->light_ambient && g->light_ambient[l]) continue;
    if (!cat.empty() && !categoryMatch(cat, g->lights ? g->lights[l].category : "")) continue;
    break;
  }
  if (l >= g->nlights) {
    illum_.pop_back();
    pc = size_t(in.x);
    return;
  }
  illum_.back() = l;
  const int Lreg = P.globalReg[int(Global::L)], Clreg = P.globalReg[int(Global::Cl)];
  const float* Lp = vec(g->light_L[l]);
  if (Lreg >= 0) ptrs_[size_t(Lreg)] = const_cast<float*>(Lp);
  if (Clreg >= 0) ptrs_[size_t(Clreg)] = vec(g->light_Cl[l]);
  const uint8_t* parent = masks_[top_].data();
  uint8_t* m = pushMask();
  parent = masks_[top_ - 1].data();
  const bool cone = in.c == 2;
  const float* axis = cone ? ptrs_[size_t(P.args[size_t(in.b)])] : nullptr;
  const float* angle = cone ? ptrs_[size_t(P.args[size_t(in.b + 1)])] : nullptr;
  const int sAxis = cone && P.regs[size_t(P.args[size_t(in.b)])].varying ? 3 : 0;
  const int sAngle = cone && P.regs[size_t(P.args[size_t(in.b + 1)])].varying ? 1 : 0;
  for (int i = 0; i < n; ++i) {
    const float* L = Lp + 3 * i;
    const float l2 = L[0] * L[0] + L[1] * L[1] + L[2] * L[2];
    bool on = parent[i] && l2 > 0.f;
    if (on && cone) {
      const float* a = axis + i * sAxis;
      const float a2 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
      const float cosang = (L[0] * a[0] + L[1] * a[1] + L[2] * a[2]) / std::sqrt(l2 * a2);
      on = a2 > 0.f && cosang >= std::cos(angle[i * sAngle]) - 1e-6f;
    }
    m[i] = on;
  }
}

/// Illuminate, Solar: L and the mask from the arguments.
void Machine::opIlluminate(const Inst& in) {
  const Program& P = *prog_;
  const int n = n_;
  SpGlobals* g = g_;
  // L: from the light to the surface (RSL's light shaders).
  const int Lreg = P.globalReg[int(Global::L)];
  float* L = Lreg >= 0 ? ptrs_[size_t(Lreg)] : scratchL_;
  const float* Ps = vec(g->P);
  const uint8_t* parent = masks_[top_].data();
  uint8_t* m = pushMask();
  parent = masks_[top_ - 1].data();
  auto argp = [&](int k) { return ptrs_[size_t(P.args[size_t(in.a + k)])]; };
  auto argv = [&](int k) { return P.regs[size_t(P.args[size_t(in.a + k)])].varying; };
  const bool solar = in.op == Op::Solar;
  for (int i = 0; i < n; ++i) {
    float* l = L + 3 * i;
    if (solar) {
      if (in.b == 0) {
        const float* N = g->N ? vec(g->N) + 3 * i : kZeros;
        l[0] = -N[0], l[1] = -N[1], l[2] = -N[2];
      } else {
        const float* a = argp(0) + (argv(0) ? 3 * i : 0);
        l[0] = a[0], l[1] = a[1], l[2] = a[2];
      }
      m[i] = parent[i];
      continue;
    }
    const float* from = argp(0) + (argv(0) ? 3 * i : 0);
    l[0] = Ps[3 * i] - from[0], l[1] = Ps[3 * i + 1] - from[1], l[2] = Ps[3 * i + 2] - from[2];
    bool on = parent[i];
    if (on && in.b == 3) {
      const float* a = argp(1) + (argv(1) ? 3 * i : 0);
      const float ang = argp(2)[argv(2) ? i : 0];
      const float l2 = l[0] * l[0] + l[1] * l[1] + l[2] * l[2], a2 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
      const float cosang = l2 > 0 && a2 > 0 ? (l[0] * a[0] + l[1] * a[1] + l[2] * a[2]) / std::sqrt(l2 * a2) : 1.f;
      on = cosang >= std::cos(ang) - 1e-6f;
    }
    m[i] = on;
  }
}

/// The end of a light's Illuminate or Solar: L back to the host.
void Machine::opLightEnd(const Inst& in) {
  const Program& P = *prog_;
  const int n = n_;
  SpGlobals* g = g_;
  if (in.x == 1) {
    if (g->ambient) *g->ambient = 1;
    return;
  }
  // The host's L points from the surface to the light.
  const int Lreg = P.globalReg[int(Global::L)];
  const float* L = Lreg >= 0 ? ptrs_[size_t(Lreg)] : scratchL_;
  const uint8_t* m = masks_[top_].data();
  if (g->L)
    for (int i = 0; i < n; ++i)
      if (m[i]) g->L[i] = SpVec3{-L[3 * i], -L[3 * i + 1], -L[3 * i + 2]};
  if (top_ > 0) --top_;
}

/// A parameter given (or bound): its value, and past the default's code.
void Machine::opParamGiven(const Inst& in, size_t& pc) {
  const Program& P = *prog_;
  const int n = n_;
  SpGlobals* g = g_;
  const SpParamValue& pv = g->params[in.x];
  if (!pv.given) return;  // run the default's code
  const Reg& r = P.regs[size_t(in.d)];
  float* d = ptrs_[size_t(in.d)];
  if (r.base == Base::String) {
    if (r.elems > 1 && pv.strs)
      for (int e = 0; e < r.elems; ++e) d[e] = addString(pv.strs[e] ? pv.strs[e] : "");
    else d[0] = addString(pv.str ? pv.str : "");
  } else {
    const int C = r.comps, E = r.elems;
    for (int e = 0; e < E; ++e) {
      const int N = r.varying ? n : 1;
      for (int i = 0; i < N; ++i) {
        const float* src = pv.data + size_t(pv.stride) * size_t(i) + size_t(e * C);
        float* dst = r.varying ? d + (size_t(e) * size_t(n) + size_t(i)) * size_t(C) : d + size_t(e * C);
        std::memcpy(dst, src, sizeof(float) * size_t(C));
      }
    }
  }
  pc = size_t(in.a);
}

int Machine::exec(const Program& P, SpGlobals* g) {
  prog_ = &P;
  g_ = g;
  n_ = g->n;
  strings_.clear();
  aheadPc_ = -1;
  randomCalls_ = 0;
  if (warned_.size() > 256) warned_.clear();
  bindFrame(P, g);
  const int n = n_;
  // Masks: one to begin with, every point on.
  if (masks_.empty()) masks_.resize(8);
  for (auto& m : masks_) m.resize(size_t(n));
  std::fill(masks_[0].begin(), masks_[0].end(), uint8_t(1));
  top_ = 0;
  loops_.clear();
  illum_.clear();
  const Inst* code = P.code.data();
  const size_t ncode = P.code.size();
  size_t pc = 0;
  long budget = 0;
  while (pc < ncode) {
    const Inst& in = code[pc++];
    // A loop that never ends (a varying while whose condition stays true).
    if (++budget > 50000000) {
      warn("stopped: a loop ran more than 50 million instructions on one grid");
      return 1;
    }
    switch (in.op) {
      case Op::Nop: break;
      case Op::Mov:
      case Op::MovM: opMove(in); break;
      case Op::Const: break;
      case Op::Add:
      case Op::Sub:
      case Op::Mul:
      case Op::Div:
      case Op::Lt:
      case Op::Le:
      case Op::Gt:
      case Op::Ge:
      case Op::And:
      case Op::Or: opArith(in); break;
      case Op::Eq:
      case Op::Ne: opEquals(in); break;
      case Op::Neg:
      case Op::Not: {
        const Reg& rd = P.regs[size_t(in.d)];
        const Reg& ra = P.regs[size_t(in.a)];
        if (in.op == Op::Neg)
          unary(ptrs_[size_t(in.d)], rd.varying, ptrs_[size_t(in.a)], ra.varying, ra.comps, n, [](float x) { return -x; });
        else
          unary(ptrs_[size_t(in.d)], rd.varying, ptrs_[size_t(in.a)], ra.varying, 1, n,
                [](float x) { return x == 0.f ? 1.f : 0.f; });
        break;
      }
      case Op::Promote: opPromote(in); break;
      case Op::Dot:
      case Op::Cross: opDotCross(in); break;
      case Op::MatMul:
      case Op::MatDiv: opMatrix(in); break;
      case Op::Select: opSelect(in); break;
      case Op::Load:
      case Op::Store:
      case Op::StoreM: opArray(in); break;
      case Op::Tuple: opTuple(in); break;
      case Op::Call: opCall(in, pc); break;
      case Op::Jmp: pc = size_t(in.x); break;
      case Op::JmpF:
        if (ptrs_[size_t(in.a)][0] == 0.f) pc = size_t(in.x);
        break;
      case Op::JmpNone:
        if (!anyOn(masks_[top_].data())) pc = size_t(in.x);
        break;
      case Op::IfPush: {
        const uint8_t* parent = masks_[top_].data();
        uint8_t* m = pushMask();
        parent = masks_[top_ - 1].data();
        for (int i = 0; i < n; ++i) m[i] = parent[i] && truth(in.a, i);
        break;
      }
      case Op::Else: {
        const uint8_t* parent = masks_[top_ - 1].data();
        uint8_t* m = masks_[top_].data();
        for (int i = 0; i < n; ++i) m[i] = parent[i] && !truth(in.a, i);
        break;
      }
      case Op::Pop:
        if (top_ > 0) --top_;
        break;
      case Op::LoopBegin: {
        uint8_t* loopMask = pushMask();
        std::memcpy(loopMask, masks_[top_ - 1].data(), size_t(n));
        loops_.push_back(top_);
        uint8_t* iter = pushMask();
        std::memcpy(iter, masks_[top_ - 1].data(), size_t(n));
        break;
      }
      case Op::LoopCond: {
        const size_t lm = loops_.back();
        uint8_t* loopMask = masks_[lm].data();
        if (in.a >= 0)
          for (int i = 0; i < n; ++i) loopMask[i] = loopMask[i] && truth(in.a, i);
        top_ = lm + 1;
        std::memcpy(masks_[top_].data(), loopMask, size_t(n));
        if (in.x >= 0 && in.x != 0 && !anyOn(loopMask)) pc = size_t(in.x);
        break;
      }
      case Op::LoopNext: {
        const size_t lm = loops_.back();
        top_ = lm + 1;
        std::memcpy(masks_[top_].data(), masks_[lm].data(), size_t(n));
        break;
      }
      case Op::LoopEnd:
        top_ = loops_.back() - 1;
        loops_.pop_back();
        break;
      case Op::Break:
      case Op::Continue: opBreak(in); break;
      case Op::IllumBegin: illum_.push_back(-1); break;
      case Op::IllumNext: opIllumNext(in, pc); break;
      case Op::Illuminate:
      case Op::Solar: opIlluminate(in); break;
      case Op::LightEnd: opLightEnd(in); break;
      case Op::ParamGiven: opParamGiven(in, pc); break;
      case Op::ParamOut: {
        const SpParamValue& pv = g->params[in.x];
        const Reg& r = P.regs[size_t(in.a)];
        if (!pv.data || r.base == Base::String) break;
        const float* s = ptrs_[size_t(in.a)];
        const int C = r.comps * r.elems;
        for (int i = 0; i < n; ++i) std::memcpy(pv.data + size_t(i) * size_t(C), s + (r.varying ? size_t(i) * size_t(C) : 0),
                                                sizeof(float) * size_t(C));
        break;
      }
      case Op::Count: break;
    }
  }
  return 0;
}

}  // namespace spangle::rsl
