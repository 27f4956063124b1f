#pragma once
// The RSL compiler's parts (internal to rsl/compile*.cpp): the values and
// symbols of compilation and the Compiler, whose work is in three files:
// compiler.cpp (the shader, plumbing, variables), compile_statements.cpp
// (statements and control flow), compile_expressions.cpp (expressions and
// calls).

#include "rsl/compiler.h"
#include "rsl/library.h"

#include <map>
#include <memory>
#include <set>
#include <string>
#include <tuple>
#include <vector>

namespace spangle::rsl::compiler_detail {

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
    {Global::dtime, Base::Float, false},  {Global::dPdtime, Base::Vector, true},
};

/// The standard variables a kind of shader may write.
inline bool writable(ShaderKind k, Global g) {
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

  Program shader(const Function& f);

  /// diffuse(N) and a later specular(N, V, r) of the same registers in one
  /// straight run of code (no jump into or out of it, nothing writing N, V
  /// or r between): the machine lights both in one pass over the lights.
  void pairLighting();

 private:
  // ------------------------------------------------------------ plumbing

  [[noreturn]] void err(const FileLoc& at, const std::string& msg) const { fail(src_, at, msg); }

  bool visible(Global g) const;

  int addReg(Reg r);

  int newTemp(Base b, bool varying, int elems = 1);
  /// Temporaries made after `mark` go back to the pool.
  size_t tempMark() const { return live_.size(); }
  void tempRelease(size_t mark);

  int loc(const FileLoc& l);

  size_t emit(Op op, int d, int a, int b, int c, int x, const FileLoc& at);
  /// Points a jump (or ParamGiven, IllumNext, LoopCond) at the next instruction.
  void patch(size_t at);
  size_t here() const { return P_.code.size(); }

  int constant(const std::vector<float>& v, Base b);
  int stringConst(const std::string& s);
  V num(double x) { return V{constant({float(x)}, Base::Float), Type{Base::Float, 0}, false}; }

  /// Frame offsets: uniform registers, then varying ones (per point).
  void layout();

  static bool has(const Stmt& s, Stmt::Kind k);

  bool constantDefault(const VarDecl& d, ParamInfo& pi);

  // ---------------------------------------------------------- variables

  const Sym* lookup(const std::string& name) const;

  bool inVarying() const { return varyingDepth_ > 0; }

  /// sym = value (converted already), masked where control varies.
  void store(const Sym& sym, const V& val, const FileLoc& at, bool checkRO = true);

  /// A declaration's value: an expression, or an array's {list}.
  void initialize(const Sym& sym, const VarDecl& d, bool checkRO = true, bool uniformOnly = false);

  Sym declare(const VarDecl& d, bool extern_);

  // --------------------------------------------------------- statements

  void statement(const Stmt& s);

  void warnOnce(const std::string& w);

  V condition(const Expr& e);

  void ifStmt(const Stmt& s);

  int loopMasks() const { return 2 * int(loops_.size()); }

  struct LoopCtx {
    bool varying;
    std::string key;
    std::vector<size_t> breaks, continues;  // jumps to patch (uniform loops)
    int frame;                               // varying loop frames open outside it
    bool isFunction = false;                 // a function's (or the shader's) body
    int entryVarying = 0;                    // varyingDepth_ where it begins
  };

  void loop(const Stmt& s, const Expr*, const Expr* cond, const Expr* step, const Stmt& body);

  int varyingFrames() const;

  void loopJump(const Stmt& s);

  void returnStmt(const Stmt& s);

  void illuminance(const Stmt& s);

  void illuminate(const Stmt& s);

  // -------------------------------------------------------- expressions

  [[noreturn]] void typeErr(const FileLoc& at, const std::string& op, const V& a, const V& b);

  /// `v` as type `t`: floats widen to triples and matrices; points,
  /// vectors and normals convert freely; nothing else does.
  V convert(const V& v, const Type& t, const FileLoc& at);

  /// Widens a and b to a common type for arithmetic.
  void unify(V& a, V& b, const FileLoc& at, const std::string& op);

  V binop(Op op, const V& a, const V& b, Base result, const FileLoc& at);

  V expr(const Expr& e, Base want = Base::Void, bool statementLevel = false);

  V binary(const Expr& e, Base want);

  V assign(const Expr& e, bool);

  /// type ["space"] expression.
  V cast(const Expr& e);

  // -------------------------------------------------------------- calls

  struct FnCtx {
    std::string name;
    Type ret;
    int result = -1;
    std::string resultKey;
    size_t loopIndex = 0;  ///< its frame in loops_
    std::vector<size_t> jumps;
  };

  V call(const Expr& e, Base want);

  /// Chooses an overload: the fewest conversions, then the wanted result.
  V callLibrary(const std::string& name, std::vector<V> args, const FileLoc& at, Base want,
                const std::vector<const Expr*>* exprs = nullptr);

  static std::string signature(const LibFunc& f);

  V callUser(const Expr& e, const std::vector<std::shared_ptr<Function>>& cands, Base want);

  /// A function's (or the shader's) body in a frame of its own (a loop run
  /// once), so that a return under a varying condition leaves by the masks.
  void body(const Stmt& b, const std::string& name, const Type& ret, int result, const std::string& resultKey,
            const FileLoc& at, const Function* fn = nullptr);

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


}  // namespace spangle::rsl::compiler_detail
