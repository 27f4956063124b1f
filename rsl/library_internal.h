#pragma once
// What the RSL library's files share (internal to rsl/library*.cpp): the
// loops over a grid's points, the AVX2 build of a function (W), and the
// Builder that registers functions with their signatures. library.cpp has
// what computes (math, noise, geometry, derivatives, spaces, matrices);
// library_host.cpp what asks the host or lights (strings, lighting,
// textures, message passing).

#include "rsl/library.h"
#include "rsl/program.h"
#include "rsl/vm.h"

#include <spangle/rsl.hpp>
#include <spangle/sdk.hpp>

#include <cstdlib>
#include <cstring>
#include <vector>

namespace spangle::rsl::lib_detail {

using sdk::C3f;
using sdk::V3f;
namespace R = sdk::rsl;

inline V3f v3(const float* p) { return V3f(p[0], p[1], p[2]); }
inline void put(float* d, const V3f& v) { d[0] = v.x, d[1] = v.y, d[2] = v.z; }
inline void put(float* d, const C3f& v) { d[0] = v.x, d[1] = v.y, d[2] = v.z; }

/// Runs f(i) for the points a result is computed for.
template <class F>
void each(const Context& c, const Val& d, F f) {
  const int N = c.count(d);
  for (int i = 0; i < N; ++i) f(i);
}
/// The points that run (the mask), for functions with effects; a uniform
/// call runs once if any point does.
template <class F>
void eachActive(const Context& c, bool varying, F f) {
  if (!varying) {
    for (int i = 0; i < c.n; ++i)
      if (c.mask[i]) return f(0);
    return;
  }
  for (int i = 0; i < c.n; ++i)
    if (c.mask[i]) f(i);
}
inline bool anyVarying(const Val* a, int na) {
  for (int k = 0; k < na; ++k)
    if (a[k].varying) return true;
  return false;
}

// ------------------------------------------------------------ signatures

/// Every function that computes (math, noise, geometry, the lighting loops)
/// has an AVX2 build (everything it calls inlined, not FMA: the same IEEE
/// operations, the same bits), taken where the CPU has it, as the SDK's
/// shaders are (sdk::wide). Those whose time is in the host (textures,
/// message passing, rays, printing) do not: flattening them bought nothing
/// and cost minutes of compile.
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
template <LibFn F>
__attribute__((target("avx2"), flatten)) void wideAvx2(Context& c, Val& d, const Val* a, int na) {
  F(c, d, a, na);
}
template <LibFn F>
void wide(Context& c, Val& d, const Val* a, int na) {
  if (sdk::wideShading()) wideAvx2<F>(c, d, a, na);
  else F(c, d, a, na);
}
#define W(f) (&wide<f>)
#else
#define W(f) (f)
#endif

struct Builder {
  std::vector<LibFunc> fs;
  static Base base(char c) {
    switch (c) {
      case 'f': return Base::Float;
      case 's': return Base::String;
      case 'c': return Base::Color;
      case 'p': return Base::Point;
      case 'v': return Base::Vector;
      case 'n': return Base::Normal;
      case 'm': return Base::Matrix;
      default: return Base::Void;
    }
  }
  /// sig: "R(args)": R a type letter (or T: the triple of the arguments, 0:
  /// void); args: f s c p v n m, T (any triple), P (point-like), a (any),
  /// o before one for an output, [] after one for an array, ... at the end.
  /// flags: V varies always, E effects, G neighbours, L lights.
  void add(const char* name, const char* sig, LibFn fn, const char* flags = "") {
    LibFunc f;
    f.name = name;
    f.fn = fn;
    const char* p = sig;
    if (*p == 'T') f.retSameAsTriple = true, f.ret = Base::Point;
    else if (*p == '0') f.ret = Base::Void;
    else f.ret = base(*p);
    ++p;
    if (*p++ != '(') std::abort();
    while (*p && *p != ')') {
      if (*p == ',' || *p == ' ') {
        ++p;
        continue;
      }
      if (std::strncmp(p, "...", 3) == 0) {
        f.variadic = true;
        p += 3;
        continue;
      }
      ArgSpec a;
      if (*p == 'o') a.output = true, ++p;
      switch (*p) {
        case 'T': a.kind = ArgKind::Triple; break;
        case 'P': a.kind = ArgKind::PointLike; break;
        case 'a': a.kind = ArgKind::Any; break;
        default: a.kind = ArgKind::Exact, a.base = base(*p);
      }
      ++p;
      if (p[0] == '[' && p[1] == ']') a.array = true, p += 2;
      f.args.push_back(a);
    }
    for (const char* q = flags; *q; ++q) {
      if (*q == 'V') f.alwaysVarying = true;
      if (*q == 'E') f.effects = true;
      if (*q == 'G') f.gridWide = true;
      if (*q == 'L') f.lights = true, f.alwaysVarying = true;
    }
    fs.push_back(std::move(f));
  }
};

/// The functions that compute, registered in RISpec's order (library.cpp).
void addComputed(Builder& b);
/// Strings, lighting, textures, message passing (library_host.cpp).
void addHostAndLighting(Builder& b);

}  // namespace spangle::rsl::lib_detail
