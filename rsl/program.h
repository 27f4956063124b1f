#pragma once
/// \file
/// A compiled shader: what the compiler makes of a checked syntax tree and
/// the grid machine (vm.h) runs. Registers are typed values, one per grid
/// (uniform) or one per point (varying); instructions work on whole
/// registers, so every instruction is a loop over the grid (RSL's SIMD
/// semantics, PRMan's way). Control flow that depends on varying values runs
/// under masks. A program holds no code of the source: names, constants and
/// instructions only, and it can call nothing but the built-in library.
///
/// Programs are written to and read from files (the compiled form,
/// NAME.spsl, and the cache), with a header naming the compiler version.

#include "rsl/ast.h"

#include <cstdint>
#include <string>
#include <vector>

namespace spangle::rsl {

/// Bumped whenever the instruction set, the registers or the library's
/// meaning changes: cached programs of another version are compiled again.
constexpr int kProgramVersion = 2;  // 2: the dPdtime global

/// The standard variables a shader may see (the order is the registers').
enum class Global : uint8_t {
  P, N, Ng, I, E, dPdu, dPdv, u, v, du, dv, s, t, Cs, Os, Ci, Oi, L, Cl, Ps, Ns, time, ncomps, alpha, dtime, dPdtime, Count
};
const char* globalName(Global g);

struct Reg {
  Base base = Base::Float;
  int comps = 1;       ///< floats per value
  int elems = 1;       ///< array elements (1 for a single value)
  bool varying = false;
  int global = -1;     ///< >= 0: bound to a standard variable (Global), not frame storage
  int param = -1;      ///< >= 0: the shader parameter it holds
  int offset = 0;      ///< in the frame: uniform registers first, then varying ones (times n)
  std::string name;    ///< a variable's name, for messages ("" for temporaries)
};

enum class Op : uint16_t {
  Nop,
  // Data: d = a. Mov copies (a uniform into a varying broadcasts); MovM
  // copies where the mask is on. Const: d = constants[x ...]. Str: d = string x.
  Mov, MovM, Const,
  // Arithmetic, component by component (operands have d's components).
  Add, Sub, Mul, Div, Neg,
  // Floats as booleans (1 / 0).
  Lt, Le, Gt, Ge, Eq, Ne, And, Or, Not,
  // d = a . b (triples), d = a ^ b (cross), d = (float) -> triple broadcast
  Dot, Cross, Promote,
  // Matrices: d = a * b (both matrices), d = a / b (a * inverse(b)); a
  // triple through a matrix is a library call.
  MatMul, MatDiv,
  // d = c ? a : b (c a float register)
  Select,
  // Arrays: d = a[b] (b a float index), a[b] = c (Store: d is the array)
  Load, Store, StoreM,
  // Tuple: d = (args) from x registers listed at args[a...]: each a float
  Tuple,
  // A library function: x = function index, its arguments at args[a..a+b)
  Call,
  // Control. Jmp: to x. JmpF: to x if uniform a is 0. JmpNone: to x if no
  // point is active.
  Jmp, JmpF, JmpNone,
  // Masks (varying control flow): IfPush a: push mask & a. Else a: the
  // top becomes the one below & !a. Pop.
  IfPush, Else, Pop,
  // Loops: LoopBegin pushes a loop (its mask the current one). LoopCond a:
  // the loop's points are those where a holds; to x if none. LoopNext:
  // back to the loop's own mask (after continue) for the step. LoopEnd
  // pops it. Break b / Continue b leave b loops.
  LoopBegin, LoopCond, LoopNext, LoopEnd, Break, Continue,
  // Lights. IllumNext: the next light for illuminance (a: category string
  // register or -1; args[b..]: axis, angle registers or none), L and Cl
  // set; to x after the last. Illuminate / Solar: set L and the mask from
  // the arguments at args[a..a+b); LightEnd: write L back (Illuminate's
  // and Solar's body ran).
  IllumBegin, IllumNext, Illuminate, Solar, LightEnd,
  // Parameter defaults: if parameter x was given (or bound), d = its
  // value and jump to a; otherwise run on (the default's code).
  ParamGiven,
  // Output parameters at the end: copy register a to parameter x.
  ParamOut,
  // A run-time failure to count (division by zero is IEEE: not this).
  Count
};

struct Inst {
  Op op = Op::Nop;
  int32_t d = -1, a = -1, b = -1, c = -1;
  int32_t x = 0;
  int32_t loc = -1;  ///< index into Program::locs
};

struct ParamInfo {
  std::string name;
  Type type;
  bool varying = false, output = false;
  int reg = -1;
  /// The default as constants where it is one (for the plugin descriptor
  /// and `spangle shader --info`); computed defaults have none.
  std::vector<float> constDefault;
  std::vector<std::string> stringDefault;
  bool computedDefault = false;
};

struct Program {
  std::string name;
  ShaderKind kind = ShaderKind::Surface;
  std::string source;  ///< the file it was compiled from (messages)
  std::vector<ParamInfo> params;
  std::vector<Reg> regs;
  std::vector<float> constants;
  std::vector<std::string> strings;
  std::vector<int32_t> args;  ///< argument register lists of calls and tuples
  std::vector<Inst> code;
  std::vector<FileLoc> locs;
  int uniformFloats = 0, varyingFloats = 0;  ///< frame sizes (varying: per point)
  int maxMaskDepth = 1, maxLoopDepth = 0;
  int globalReg[int(Global::Count)] = {};    ///< the register of each standard variable, or -1
  std::vector<std::string> warnings;         ///< said at compile time (unsupported features, ...)

  std::string serialize() const;
  /// Reads what serialize() wrote; false if it is not a whole program of
  /// this version (a cache entry is then made again).
  bool deserialize(const std::string& bytes);
};

}  // namespace spangle::rsl
