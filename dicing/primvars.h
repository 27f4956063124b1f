#pragma once
/// \file
/// Primitive variables, checked in one place for the mesh-like primitives
/// (polygons, patch meshes, subdivision meshes, curves; issue 24, item 2):
/// which names are standard and how many components they have, how many
/// values each storage class holds on a primitive, and the warning for a
/// variable that cannot be used. Typed values (point, vector, normal,
/// hpoint) arrive here in camera space already (RiBuilder::inCamera).

#include "core/params.h"

#include <optional>
#include <string>

namespace spangle {

class Diagnostics;

/// How many values of each storage class a primitive holds (constant: one).
struct ClassCounts {
  size_t uniform = 1, varying = 1, vertex = 1, faceVarying = 1, faceVertex = 1;
  size_t of(PClass c) const;
};

/// The variables typed by their names, whatever their declaration: N, Cs
/// and Os (3 components), st (2), s and t (1). Their components; 0 for
/// any other name.
int standardComponents(const std::string& name);

/// A variable a primitive can use: its class (a standard one is varying
/// unless declared otherwise) and components.
struct CheckedVar {
  const Param* p = nullptr;
  PClass cls = PClass::Varying;
  int comps = 0;
  bool standard = false;
};

/// What a primitive's user variables may be: floats and triples, or any
/// numeric type of up to 16 components (a matrix).
enum class UserComps { FloatsAndTriples, AnyNumeric };

/// p checked against a primitive whose classes hold n values ("mesh",
/// "patch mesh", "curves": what the warning calls it): a user variable
/// needs a numeric declaration (`allowed`), and every variable the values
/// its class asks for. What cannot be used is warned once, located, and
/// left out (nullopt). Positions (P, Pw, Pz) are the caller's.
std::optional<CheckedVar> checkVar(const Param& p, const ClassCounts& n, const char* onWhat, UserComps allowed,
                                   Diagnostics& diag);

}  // namespace spangle
