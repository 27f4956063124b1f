#pragma once
/// \file
/// RIB parameter lists: "name" value pairs with their declared types.

#include "core/error.h"

#include <optional>
#include <string>
#include <vector>

namespace spangle {

enum class PType { Float, Int, String, Color, Point, Vector, Normal, HPoint, Matrix };
enum class PClass { Constant, Uniform, Varying, Vertex, FaceVarying, FaceVertex };

/// A declared type: "varying color", "uniform float[2]", ...
struct TypeDecl {
  PClass cls = PClass::Uniform;
  PType type = PType::Float;
  int arraySize = 1;
  /// Numbers per element (color 3, point 3, hpoint 4, matrix 16, ...).
  int components() const;
  bool isString() const { return type == PType::String; }
};

const char* typeName(PType t);
const char* className(PClass c);

/// Parses "[class] type[[n]] [name]". The name part is optional (Declare
/// gives it separately). Returns nullopt if `text` is not a declaration.
struct ParsedDecl {
  std::string name;
  TypeDecl decl;
};
std::optional<ParsedDecl> parseDeclaration(const std::string& text);

/// One parameter as written in the RIB.
struct Param {
  std::string name;                ///< without any inline declaration
  std::optional<TypeDecl> decl;    ///< inline or Declare'd type, if known
  std::vector<double> nums;
  std::vector<std::string> strs;
  FileLoc loc;
  bool isString() const { return !strs.empty() || (decl && decl->isString()); }
};

class ParamList {
 public:
  std::vector<Param>& items() { return items_; }
  const std::vector<Param>& items() const { return items_; }
  const Param* find(const std::string& name) const;
  /// Convenience lookups; `def` when absent or of the wrong kind.
  double getFloat(const std::string& name, double def) const;
  std::string getString(const std::string& name, const std::string& def) const;
  bool empty() const { return items_.empty(); }

 private:
  std::vector<Param> items_;
};

}  // namespace spangle
