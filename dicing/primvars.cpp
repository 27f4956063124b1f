#include "dicing/primvars.h"

#include "core/error.h"

namespace spangle {

size_t ClassCounts::of(PClass c) const {
  switch (c) {
    case PClass::Constant: return 1;
    case PClass::Uniform: return uniform;
    case PClass::FaceVarying: return faceVarying;
    case PClass::FaceVertex: return faceVertex;
    case PClass::Varying: return varying;
    default: return vertex;
  }
}

int standardComponents(const std::string& name) {
  if (name == "N" || name == "Cs" || name == "Os") return 3;
  if (name == "st") return 2;
  if (name == "s" || name == "t") return 1;
  return 0;
}

std::optional<CheckedVar> checkVar(const Param& p, const ClassCounts& n, const char* onWhat, UserComps allowed,
                                   Diagnostics& diag) {
  CheckedVar v;
  v.p = &p;
  if (const int named = standardComponents(p.name)) {
    v.standard = true;
    v.comps = named;
    v.cls = p.decl ? p.decl->cls : PClass::Varying;
  } else {
    const int comps = p.decl && !p.decl->isString() && p.decl->arraySize == 1 ? p.decl->components() : 0;
    const bool ok = allowed == UserComps::FloatsAndTriples ? comps == 1 || comps == 3 : comps >= 1 && comps <= 16;
    if (!ok) {
      diag.warn("primvar undeclared " + p.name, p.loc,
                "primitive variable \"" + p.name + "\" needs " +
                    (allowed == UserComps::FloatsAndTriples ? "a float, color, point, vector or normal"
                                                            : "a numeric") +
                    " declaration; ignored");
      return std::nullopt;
    }
    v.comps = comps;
    v.cls = p.decl->cls;
  }
  const size_t want = n.of(v.cls) * size_t(v.comps);
  if (p.nums.size() != want) {
    diag.warn("primvar size " + p.name, p.loc,
              "\"" + p.name + "\" (" + className(v.cls) + ") needs " + std::to_string(want) + " values on this " +
                  onWhat + ", got " + std::to_string(p.nums.size()) + "; ignored");
    return std::nullopt;
  }
  return v;
}

}  // namespace spangle
