#pragma once
/// \file
/// The built-in functions of RISpec 3.2 section 15, as the compiler sees
/// them (names, overloads by argument and result type, whether the result
/// varies by point) and as the grid machine runs them (a function over
/// whole registers). The numerical work is the SDK's (spangle/sdk.hpp and
/// spangle/rsl.hpp): the same noise, the same lighting, the same spline as
/// C++ shaders get.

#include "rsl/ast.h"

#include <cstdint>
#include <string>
#include <vector>

struct SpGlobals;

namespace spangle::rsl {

struct Program;

/// A register as a function sees it: `p` points at its first float; a
/// varying register has a value per point (comps * elems floats each,
/// element-major for arrays: element e of point i at p[(e * n + i) * comps]).
struct Val {
  float* p = nullptr;
  Base base = Base::Float;
  int comps = 1, elems = 1;
  bool varying = false;
  float* at(int i) const { return varying ? p + size_t(i) * size_t(comps) : p; }
};

class Machine;

/// What a library function may use: the grid, the current mask (1 where a
/// point runs), the host's services, the strings.
struct Context {
  int n = 0;
  SpGlobals* g = nullptr;
  const uint8_t* mask = nullptr;
  Machine* vm = nullptr;
  int pc = -1;  ///< the Call instruction running
  /// Points a result is computed for: all of them for a varying result,
  /// one for a uniform one.
  int count(const Val& d) const { return d.varying ? n : 1; }
  const std::string& str(const Val& v) const;  ///< a string value (uniform)
  float newString(std::string s) const;        ///< a string made at run time, as a value
  void warn(const std::string& msg) const;     ///< once per shader and message
};

using LibFn = void (*)(Context& c, Val& d, const Val* a, int na);

/// An argument's type in a signature: a base, or a class of them.
enum class ArgKind : uint8_t {
  Exact,      ///< exactly `base`
  Triple,     ///< any of color, point, vector, normal ("T": the result is the same)
  PointLike,  ///< point, vector or normal
  Any,        ///< anything (printf's values, message passing's outputs)
};

struct ArgSpec {
  ArgKind kind = ArgKind::Exact;
  Base base = Base::Float;
  bool output = false;  ///< written by the function (message passing)
  bool array = false;   ///< an array (spline's knots)
};

struct LibFunc {
  std::string name;
  Base ret = Base::Float;       ///< Void: a statement; with retTriple the argument's triple type
  bool retSameAsTriple = false; ///< the result has the type of the first Triple argument
  std::vector<ArgSpec> args;
  bool variadic = false;        ///< then "name", value pairs (or printf's values)
  bool alwaysVarying = false;   ///< varies by point even with uniform arguments (lighting, random)
  bool effects = false;         ///< has effects (printf, bake): runs only where the mask is on
  bool gridWide = false;        ///< reads neighbours (derivatives): its arguments must be varying
  bool lights = false;          ///< surface lighting (ambient, diffuse, ...)
  LibFn fn = nullptr;
};

/// Every library function, overloads adjacent.
const std::vector<LibFunc>& library();
/// The overloads of `name` (empty if none): indices into library().
std::vector<int> overloads(const std::string& name);
/// Names of functions close to `name` (misspellings), for messages.
std::vector<std::string> similarNames(const std::string& name);

}  // namespace spangle::rsl
