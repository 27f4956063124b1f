#include "shading/registry.h"

namespace spangle {

const ShaderRegistry& ShaderRegistry::standard() {
  static const ShaderRegistry r = [] {
    ShaderRegistry x;
    registerStandardShaders(x);
    return x;
  }();
  return r;
}

const ShaderDesc* ShaderRegistry::find(const std::string& name, ShaderKind kind) const {
  for (const ShaderDesc* d : descs_)
    if (d->name == name && d->kind == kind) return d;
  return nullptr;
}

}  // namespace spangle
