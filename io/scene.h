#pragma once
/// \file
/// One frame, as an immutable description: options and the surfaces, each
/// bound to a shared attribute state (which holds its shaders and lights).

#include "core/options.h"
#include "dicing/surface.h"

#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

namespace spangle {

struct ShaderInstance;

struct Scene {
  Options options;
  std::vector<std::unique_ptr<Surface>> surfaces;
  /// The surface shader used where none is set.
  std::shared_ptr<const ShaderInstance> defaultSurface;
  /// RIB primitive requests, counted by name ("Sphere": 3, ...).
  std::map<std::string, int> requestCounts;
  /// Shaders named by the scene: "surface plastic", "light distantlight", ...
  std::set<std::string> shadersNamed;
  FileLoc worldLoc;
};

}  // namespace spangle
