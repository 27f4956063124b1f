#pragma once
/// \file
/// PRMan's RIB conditionals (IfBegin "expr" / ElseIf "expr" / Else / IfEnd):
/// the expression language. Values are numbers or strings; `$name` or
/// `$(name)` is a variable (Frame, user:NAME: the attribute's, else the
/// option's), undefined ones the empty string. Operators, loosest first:
/// ||, &&, !, then == != < > <= >= and =~ (the left side matches the
/// regular expression on the right), parentheses; a value is true when a
/// non-zero number or a non-empty string.

#include "core/error.h"

#include <functional>
#include <string>

namespace spangle {

struct CondValue {
  bool isNum = false;
  double num = 0;
  std::string str;
};

/// Looks a variable up: false if it is not defined.
using CondLookup = std::function<bool(const std::string& name, CondValue& out)>;

/// Whether `expr` is true; a malformed expression is a SceneError at `loc`.
bool evaluateCondition(const std::string& expr, const CondLookup& lookup, const FileLoc& loc);

}  // namespace spangle
