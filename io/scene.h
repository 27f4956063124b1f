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

/// Procedural "DelayedReadArchive": a RIB file read only when a bucket first
/// needs its bound, with the graphics state of the request (readDelayedArchive
/// in io/ri.h).
struct DelayedArchive {
  /// What it makes: an archive's or an instance's surfaces (read or
  /// replayed with the builder's state), or a run of a polygon mesh's faces.
  enum Kind { Requests, Faces } kind = Requests;
  std::string path;   ///< the file, resolved against the including file's folder (or what it is)
  Box3f bound;        ///< camera space: the request's bound through its transform
  FileLoc loc;        ///< the Procedural request
  int depth = 1;      ///< 1 in the scene file, 2 in an archive it reads, ...
  std::shared_ptr<const void> state;  ///< the builder's state at the request (io's own type)
};

struct Scene {
  Options options;
  std::vector<std::unique_ptr<Surface>> surfaces;
  /// Archives to read when a bucket first needs them.
  std::vector<DelayedArchive> delayed;
  /// The surface shader used where none is set.
  std::shared_ptr<const ShaderInstance> defaultSurface;
  std::shared_ptr<const ShaderInstance> imager;  ///< Imager: runs on the final pixels (may be null)
  /// RIB primitive requests, counted by name ("Sphere": 3, ...).
  std::map<std::string, int> requestCounts;
  /// Shaders named by the scene: "surface plastic", "light distantlight", ...
  std::set<std::string> shadersNamed;
  FileLoc worldLoc;
};

}  // namespace spangle
