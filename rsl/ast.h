#pragma once
/// \file
/// The syntax tree of RenderMan Shading Language (RISpec 3.2, chapters
/// 11-13 and appendix B): shaders and functions, statements, expressions.
/// The parser makes it; the compiler checks it and lowers it to a program.

#include "core/error.h"

#include <memory>
#include <string>
#include <vector>

namespace spangle::rsl {

enum class Base : uint8_t { Void, Float, String, Color, Point, Vector, Normal, Matrix };
const char* baseName(Base b);
/// Floats per value: 1 (float, string: an index), 3, 16 (matrix).
int components(Base b);
inline bool isTriple(Base b) { return b == Base::Color || b == Base::Point || b == Base::Vector || b == Base::Normal; }
inline bool isPointLike(Base b) { return b == Base::Point || b == Base::Vector || b == Base::Normal; }

struct Type {
  Base base = Base::Float;
  int array = 0;  ///< 0: one value; n > 0: a fixed array of n; -1: an array of any length (a formal)
  bool operator==(const Type& o) const { return base == o.base && array == o.array; }
  bool operator!=(const Type& o) const { return !(*this == o); }
  std::string str() const;
};

enum class Detail : uint8_t { Default, Uniform, Varying };
enum class ShaderKind : uint8_t { None, Surface, Displacement, Light, Volume, Imager };
const char* shaderKindName(ShaderKind k);

struct Expr {
  enum Kind { Num, Str, Var, Index, Call, Unary, Binary, Ternary, Assign, Cast, Tuple };
  Kind kind;
  FileLoc loc;
  double num = 0;
  std::string text;  ///< string literal, variable or function name, operator
  std::vector<std::unique_ptr<Expr>> kids;
  // Cast: the type cast to, and its space ("" for none).
  Base castBase = Base::Float;
  std::string space;
  bool hasSpace = false;
  explicit Expr(Kind k, FileLoc l) : kind(k), loc(std::move(l)) {}
};
using ExprP = std::unique_ptr<Expr>;

struct VarDecl {
  std::string name;
  Type type;
  Detail detail = Detail::Default;
  bool output = false, isExtern = false;
  ExprP init;                       ///< = expression (or an array's {list}: a Tuple)
  FileLoc loc;
};

struct Function;

struct Stmt {
  enum Kind { Block, Decl, ExprS, If, While, For, Break, Continue, Return, Illuminance, Illuminate, Solar, Gather, FuncDef };
  Kind kind;
  FileLoc loc;
  std::vector<std::unique_ptr<Stmt>> body;  ///< Block's statements; If: then [else]; loops: their body
  std::vector<VarDecl> decls;               ///< Decl
  std::vector<ExprP> exprs;                 ///< condition, arguments, for's init/step, return value
  int level = 1;                            ///< break/continue N
  std::shared_ptr<Function> func;           ///< FuncDef: a function defined inside another
  explicit Stmt(Kind k, FileLoc l) : kind(k), loc(std::move(l)) {}
};
using StmtP = std::unique_ptr<Stmt>;

struct Function {
  std::string name;
  Type ret;                       ///< Void for shaders
  ShaderKind shader = ShaderKind::None;
  std::vector<VarDecl> params;
  StmtP body;
  FileLoc loc;
};

struct Unit {
  std::vector<std::shared_ptr<Function>> functions;  ///< in order, shaders among them
};

class SourceLines;
struct Tok;
/// Parses preprocessed tokens. Throws SceneError (with the line and caret).
Unit parse(const std::vector<Tok>& toks, const SourceLines& lines);

}  // namespace spangle::rsl
