#pragma once
/// \file
/// Finds shaders by name. Today the standard library is compiled in; the
/// plugin loader registers more descriptors through the same table.

#include "shading/shader.h"

#include <string>
#include <vector>

namespace spangle {

class ShaderRegistry {
 public:
  /// The registry with the standard shaders (plugins/stdlib).
  static const ShaderRegistry& standard();
  const ShaderDesc* find(const std::string& name, ShaderKind kind) const;
  const std::vector<const ShaderDesc*>& all() const { return descs_; }
  void add(const ShaderDesc* d) { descs_.push_back(d); }

 private:
  std::vector<const ShaderDesc*> descs_;
};

/// Registers the standard library shaders into `r` (plugins/stdlib).
void registerStandardShaders(ShaderRegistry& r);

}  // namespace spangle
