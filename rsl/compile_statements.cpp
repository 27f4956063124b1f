// The RSL compiler: statements and control flow (if, loops, break and
// continue, return, illuminance, illuminate), uniform or varying.
#include "rsl/compiler_internal.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <set>

namespace spangle::rsl::compiler_detail {

void Compiler::statement(const Stmt& s) {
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

void Compiler::warnOnce(const std::string& w) {
  if (std::find(P_.warnings.begin(), P_.warnings.end(), w) == P_.warnings.end()) P_.warnings.push_back(w);
}

V Compiler::condition(const Expr& e) {
  V c = expr(e, Base::Float);
  if (c.type.base != Base::Float || c.type.array)
    err(e.loc, "a condition must be a float or a relation, not " + c.type.str());
  return c;
}

void Compiler::ifStmt(const Stmt& s) {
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

void Compiler::loop(const Stmt& s, const Expr*, const Expr* cond, const Expr* step, const Stmt& body) {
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

int Compiler::varyingFrames() const {
  int n = 0;
  for (const LoopCtx& l : loops_) n += l.varying;
  return n;
}

void Compiler::loopJump(const Stmt& s) {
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

void Compiler::returnStmt(const Stmt& s) {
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

void Compiler::illuminance(const Stmt& s) {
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

void Compiler::illuminate(const Stmt& s) {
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

}  // namespace spangle::rsl::compiler_detail
