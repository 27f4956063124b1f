#pragma once
/// \file
/// The host side of the plugin ABI: a loaded shader or display driver (its
/// descriptor and parameters) and a shader instance (a descriptor with its
/// parameter values bound from RIB). Shaders run through the C ABI of
/// plugins/include/spangle/plugin.h, built-in ones included.

#include "core/error.h"
#include "core/math.h"
#include "core/params.h"

#include <memory>
#include <string>
#include <vector>

struct SpPluginDesc;

namespace spangle {

class Diagnostics;

enum class PluginKind { Surface, Displacement, Light, Display, Volume, Imager };
const char* kindName(PluginKind k);

struct PluginParamDecl {
  std::string name;
  PType type = PType::Float;  ///< Float, Color, Point, Vector, Normal, Matrix or String
  bool varying = false;       ///< may be bound per point to a primitive variable
  bool output = false;        ///< written by the shader
  int arrayLength = 0;        ///< 0: one value; n: a fixed array of n
  std::vector<float> def;     ///< default numbers (components() of them)
  std::string defString;      ///< default for strings
  std::vector<std::string> defStrings;  ///< default of a string array
  /// Floats of one element: 1, 3, or 16 (matrix); 0 for strings.
  int elementComponents() const {
    return type == PType::Float ? 1 : type == PType::String ? 0 : type == PType::Matrix ? 16 : 3;
  }
  /// Floats of the whole value (elements times their components).
  int components() const { return elementComponents() * (arrayLength > 0 ? arrayLength : 1); }
  int elements() const { return arrayLength > 0 ? arrayLength : 1; }
};

struct PluginDesc {
  PluginKind kind = PluginKind::Surface;
  std::string name, description;
  std::string source;  ///< the plugin file, or "built-in"
  std::vector<PluginParamDecl> params;
  const SpPluginDesc* abi = nullptr;
  int findParam(const std::string& n) const;
};

/// Converts an ABI descriptor; returns an error message if it is malformed.
std::string descFromAbi(const SpPluginDesc& in, const std::string& source, PluginDesc& out);

/// A shader with its parameter values bound (RIB values over defaults),
/// points/vectors/normals already in camera space. Immutable once built.
struct ShaderInstance {
  const PluginDesc* desc = nullptr;
  std::vector<std::vector<float>> values;  ///< per parameter
  std::vector<std::string> strings;        ///< per parameter (string params)
  std::vector<std::vector<std::string>> stringArrays;  ///< per parameter (string arrays)
  std::vector<char> given;                 ///< per parameter: the scene gave it
  std::string category;                    ///< lights: the "__category" given or declared ("" if none)
  float nondiffuse = 0, nonspecular = 0;   ///< lights: "__nondiffuse", "__nonspecular"
  FileLoc loc;
  SpaceXform space;                        ///< shader space (the transform current at the declaration)
  float f(int i) const { return values[size_t(i)][0]; }
  C3f c(int i) const {
    auto& v = values[size_t(i)];
    return C3f(v[0], v[1], v[2]);
  }
  const std::string& name() const { return desc->name; }
};

/// Binds a RIB parameter list to a shader: unknown or mistyped parameters are
/// warnings with their location, and the default is used. `toCamera` is the
/// shader space (current transform) to camera space.
std::shared_ptr<ShaderInstance> bindShader(const PluginDesc& desc, const ParamList& params,
                                           const M44d& toCamera, const FileLoc& loc,
                                           Diagnostics& diag);

/// The shader instance this thread is running (set around each call of a
/// shader's function), so that what the host says on its behalf names it
/// and the RIB line that bound it; nullptr outside a call.
const ShaderInstance* runningShader();
struct RunningShader {
  explicit RunningShader(const ShaderInstance* s);
  ~RunningShader();
  RunningShader(const RunningShader&) = delete;
  RunningShader& operator=(const RunningShader&) = delete;
  const ShaderInstance* previous;
};
/// "surface shader \"plastic\" (scene.rib:12:1)": a shader as messages name it.
/// (Without `withPlace`: the name alone, for a message that is located already.)
std::string describeShader(const ShaderInstance& s, bool withPlace = true);

}  // namespace spangle
