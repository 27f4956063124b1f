#include "core/params.h"

#include <sstream>

namespace spangle {

int TypeDecl::components() const {
  switch (type) {
    case PType::Color:
    case PType::Point:
    case PType::Vector:
    case PType::Normal: return 3;
    case PType::HPoint: return 4;
    case PType::Matrix: return 16;
    default: return 1;
  }
}

const char* typeName(PType t) {
  switch (t) {
    case PType::Float: return "float";
    case PType::Int: return "int";
    case PType::String: return "string";
    case PType::Color: return "color";
    case PType::Point: return "point";
    case PType::Vector: return "vector";
    case PType::Normal: return "normal";
    case PType::HPoint: return "hpoint";
    case PType::Matrix: return "matrix";
  }
  return "?";
}

const char* className(PClass c) {
  switch (c) {
    case PClass::Constant: return "constant";
    case PClass::Uniform: return "uniform";
    case PClass::Varying: return "varying";
    case PClass::Vertex: return "vertex";
    case PClass::FaceVarying: return "facevarying";
    case PClass::FaceVertex: return "facevertex";
  }
  return "?";
}

std::optional<ParsedDecl> parseDeclaration(const std::string& text) {
  std::istringstream in(text);
  std::vector<std::string> words;
  for (std::string w; in >> w;) words.push_back(w);
  if (words.empty()) return std::nullopt;
  ParsedDecl out;
  size_t i = 0;
  static const std::pair<const char*, PClass> classes[] = {
      {"constant", PClass::Constant}, {"uniform", PClass::Uniform},
      {"varying", PClass::Varying},   {"vertex", PClass::Vertex},
      {"facevarying", PClass::FaceVarying}, {"facevertex", PClass::FaceVertex}};
  for (auto& [n, c] : classes)
    if (words[0] == n) {
      out.decl.cls = c;
      i = 1;
    }
  if (i >= words.size()) return std::nullopt;
  std::string type = words[i++];
  // "float[2]" or "float [2]"
  std::string arr;
  if (auto b = type.find('['); b != std::string::npos) {
    arr = type.substr(b);
    type = type.substr(0, b);
  } else if (i < words.size() && words[i].front() == '[') {
    arr = words[i++];
  }
  static const std::pair<const char*, PType> types[] = {
      {"float", PType::Float},   {"integer", PType::Int},   {"int", PType::Int},
      {"string", PType::String}, {"color", PType::Color},   {"point", PType::Point},
      {"vector", PType::Vector}, {"normal", PType::Normal}, {"hpoint", PType::HPoint},
      {"matrix", PType::Matrix}};
  bool found = false;
  for (auto& [n, t] : types)
    if (type == n) {
      out.decl.type = t;
      found = true;
    }
  if (!found) return std::nullopt;
  if (!arr.empty()) {
    if (arr.size() < 3 || arr.back() != ']') return std::nullopt;
    try {
      int n = std::stoi(arr.substr(1, arr.size() - 2));
      if (n < 1 || n > 1 << 16) return std::nullopt;
      out.decl.arraySize = n;
    } catch (...) {
      return std::nullopt;
    }
  }
  if (i < words.size()) out.name = words[i++];
  if (i < words.size()) return std::nullopt;
  return out;
}

const Param* ParamList::find(const std::string& name) const {
  for (const Param& p : items_)
    if (p.name == name) return &p;
  return nullptr;
}

double ParamList::getFloat(const std::string& name, double def) const {
  const Param* p = find(name);
  return (p && !p->nums.empty()) ? p->nums[0] : def;
}

std::string ParamList::getString(const std::string& name, const std::string& def) const {
  const Param* p = find(name);
  return (p && !p->strs.empty()) ? p->strs[0] : def;
}

}  // namespace spangle
