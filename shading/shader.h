#pragma once
/// \file
/// The shader interface: a shader is a descriptor (kind, name, parameters
/// with types and defaults) and a function over a whole grid (structure of
/// arrays). This is the shape the plugin ABI exposes; the standard shaders
/// are written against it.

#include "core/error.h"
#include "core/grid.h"
#include "core/math.h"
#include "core/params.h"

#include <memory>
#include <string>
#include <vector>

namespace spangle {

class Diagnostics;
class ShadeContext;
struct ShaderInstance;

enum class ShaderKind { Surface, Displacement, Light };
const char* kindName(ShaderKind k);

struct ShaderParamDecl {
  std::string name;
  PType type = PType::Float;     ///< Float, Color, Point, Vector, Normal or String
  std::vector<float> def;        ///< default numbers (1 or 3)
  std::string defString;         ///< default for strings
};

/// Output of a light shader for every grid point: L points from the surface
/// towards the light (unnormalized), Cl is the light's colour arriving there.
struct LightOutput {
  std::vector<V3f> L;
  std::vector<C3f> Cl;
  bool ambient = false;  ///< no direction: contributes to ambient() only
};

using SurfaceFn = void (*)(ShadeContext& ctx, const ShaderInstance& self);
using LightFn = void (*)(const Grid& g, const ShaderInstance& self, LightOutput& out);

struct ShaderDesc {
  ShaderKind kind = ShaderKind::Surface;
  std::string name;
  std::vector<ShaderParamDecl> params;
  SurfaceFn surface = nullptr;  ///< surface and displacement
  LightFn light = nullptr;      ///< lights
  int findParam(const std::string& n) const;
};

/// A shader with its parameter values bound (RIB values over defaults),
/// points/vectors/normals already in camera space. Immutable once built.
struct ShaderInstance {
  const ShaderDesc* desc = nullptr;
  std::vector<std::vector<float>> values;  ///< per parameter
  std::vector<std::string> strings;        ///< per parameter (string params)
  FileLoc loc;
  float f(int i) const { return values[size_t(i)][0]; }
  C3f c(int i) const {
    auto& v = values[size_t(i)];
    return C3f(v[0], v[1], v[2]);
  }
  V3f p(int i) const {
    auto& v = values[size_t(i)];
    return V3f(v[0], v[1], v[2]);
  }
  const std::string& name() const { return desc->name; }
};

/// Binds a RIB parameter list to a shader: unknown or mistyped parameters are
/// warnings with their location, and the default is used. `toCamera` is the
/// shader space (current transform) to camera space.
std::shared_ptr<ShaderInstance> bindShader(const ShaderDesc& desc, const ParamList& params,
                                           const M44d& toCamera, const FileLoc& loc,
                                           Diagnostics& diag);

/// What a surface shader sees: the grid and the lights that reach it.
class ShadeContext {
 public:
  ShadeContext(Grid& g, const std::vector<LightOutput>& lights) : grid(g), lights_(lights) {}
  Grid& grid;
  int size() const { return grid.verts(); }

  /// RenderMan's ambient(): sum of ambient lights' Cl at point i.
  C3f ambient(int i) const;
  /// diffuse(N): sum of Cl * max(0, N . normalize(L)). N must be unit.
  C3f diffuse(int i, const V3f& N) const;
  /// specular(N, V, roughness), RISpec 3.2: sum of
  /// Cl * pow(max(0, N . H), 1/roughness), H = normalize(normalize(L) + V).
  C3f specular(int i, const V3f& N, const V3f& V, float roughness) const;
  /// The unit shading normal facing the viewer: faceforward(normalize(N), I).
  V3f Nf(int i) const;
  /// -normalize(I)
  V3f V(int i) const;

 private:
  const std::vector<LightOutput>& lights_;
};

}  // namespace spangle
