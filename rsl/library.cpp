#include "rsl/library.h"

#include "core/names.h"
#include "rsl/library_internal.h"

#include "rsl/program.h"
#include "rsl/vm.h"

#include <spangle/rsl.hpp>
#include <spangle/sdk.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <mutex>
#include <regex>

namespace spangle::rsl {

namespace lib_detail {

namespace {

// ------------------------------------------------------------------ math

template <float (*F)(float)>
void fn1(Context& c, Val& d, const Val* a, int) {
  const int C = d.comps;
  each(c, d, [&](int i) {
    const float* x = a[0].at(i);
    float* o = d.at(i);
    for (int k = 0; k < C; ++k) o[k] = F(x[k]);
  });
}
template <float (*F)(float, float)>
void fn2(Context& c, Val& d, const Val* a, int) {
  const int C = d.comps;
  each(c, d, [&](int i) {
    const float *x = a[0].at(i), *y = a[1].at(i);
    float* o = d.at(i);
    for (int k = 0; k < C; ++k) o[k] = F(x[k], y[a[1].comps == 1 ? 0 : k]);
  });
}
template <float (*F)(float, float, float)>
void fn3(Context& c, Val& d, const Val* a, int) {
  const int C = d.comps;
  each(c, d, [&](int i) {
    const float *x = a[0].at(i), *y = a[1].at(i), *z = a[2].at(i);
    float* o = d.at(i);
    for (int k = 0; k < C; ++k)
      o[k] = F(x[a[0].comps == 1 ? 0 : k], y[a[1].comps == 1 ? 0 : k], z[a[2].comps == 1 ? 0 : k]);
  });
}

float fsin(float x) { return std::sin(x); }
float fcos(float x) { return std::cos(x); }
float ftan(float x) { return std::tan(x); }
float fasin(float x) { return std::asin(std::clamp(x, -1.f, 1.f)); }
float facos(float x) { return std::acos(std::clamp(x, -1.f, 1.f)); }
float fatan(float x) { return std::atan(x); }
float fatan2(float y, float x) { return std::atan2(y, x); }
float fradians(float x) { return R::radians(x); }
float fdegrees(float x) { return R::degrees(x); }
float fsqrt(float x) { return x > 0.f ? std::sqrt(x) : 0.f; }
float finvsqrt(float x) { return x > 0.f ? 1.f / std::sqrt(x) : 0.f; }
float fexp(float x) { return std::exp(x); }
float flog(float x) { return std::log(x); }
float flogb(float x, float b) { return std::log(x) / std::log(b); }
float fpow(float x, float y) { return std::pow(x, y); }
float fabs_(float x) { return std::abs(x); }
float fsign(float x) { return R::sign(x); }
float ffloor(float x) { return std::floor(x); }
float fceil(float x) { return std::ceil(x); }
float fround(float x) { return R::round(x); }
float fmod_(float a, float b) { return R::mod(a, b); }
float fclamp(float x, float a, float b) { return R::clamp(x, a, b); }
float fmix(float a, float b, float t) { return R::mix(a, b, t); }
float fstep(float e, float x) { return R::step(e, x); }
float fsmooth(float a, float b, float x) { return R::smoothstep(a, b, x); }

void minmaxN(Context& c, Val& d, const Val* a, int na, bool isMax) {
  const int C = d.comps;
  each(c, d, [&](int i) {
    float* o = d.at(i);
    for (int k = 0; k < C; ++k) {
      float v = a[0].at(i)[a[0].comps == 1 ? 0 : k];
      for (int j = 1; j < na; ++j) {
        const float w = a[j].at(i)[a[j].comps == 1 ? 0 : k];
        v = isMax ? std::max(v, w) : std::min(v, w);
      }
      o[k] = v;
    }
  });
}
void lmin(Context& c, Val& d, const Val* a, int na) { minmaxN(c, d, a, na, false); }
void lmax(Context& c, Val& d, const Val* a, int na) { minmaxN(c, d, a, na, true); }

/// filterstep(edge, s1 [, s2] [, "width", w, ...]): box-filtered step. The
/// width of a one-coordinate call is the derivatives' footprint of s1.
void derivUV(const Context& c, const Val& x, int i, int comp, float& du, float& dv);
void lfilterstep(Context& c, Val& d, const Val* a, int na) {
  const bool two = na >= 3 && a[2].base == Base::Float;
  float widthScale = 1.f;
  for (int k = two ? 3 : 2; k + 1 < na; k += 2)
    if (a[k].base == Base::String && c.str(a[k]) == "width") widthScale = a[k + 1].p[0];
  each(c, d, [&](int i) {
    const float e = a[0].at(i)[0], s1 = a[1].at(i)[0];
    float w;
    if (two) {
      w = std::abs(a[2].at(i)[0] - s1);
      d.at(i)[0] = R::filterstep(e, 0.5f * (s1 + a[2].at(i)[0]), w * widthScale);
      return;
    }
    float du = 0, dv = 0;
    if (a[1].varying) derivUV(c, a[1], i, 0, du, dv);
    w = (std::abs(du * c.g->du) + std::abs(dv * c.g->dv)) * widthScale;
    d.at(i)[0] = R::filterstep(e, s1, w);
  });
}

// ----------------------------------------------------------------- noise

/// The domain of a noise call: 1 float, 2 floats, a point, or point and float.
struct NoiseArgs {
  int kind;  // 1, 2, 3, 4
  static NoiseArgs of(const Val* a, int na) {
    if (na == 1) return NoiseArgs{a[0].comps == 1 ? 1 : 3};
    return NoiseArgs{a[0].comps == 1 ? 2 : 4};
  }
};

void lnoise(Context& c, Val& d, const Val* a, int na) {
  const NoiseArgs k = NoiseArgs::of(a, na);
  each(c, d, [&](int i) {
    float* o = d.at(i);
    for (int comp = 0; comp < d.comps; ++comp) {
      const V3f off = sdk::rsl::detail::kOffsets[comp];
      switch (k.kind) {
        case 1: o[comp] = R::noise(V3f(a[0].at(i)[0], sdk::rsl::detail::kUnused, sdk::rsl::detail::kUnused) + off); break;
        case 2: o[comp] = R::noise(V3f(a[0].at(i)[0], a[1].at(i)[0], sdk::rsl::detail::kUnused) + off); break;
        case 3: o[comp] = R::noise(v3(a[0].at(i)) + off); break;
        default: o[comp] = R::noise(v3(a[0].at(i)) + off, a[1].at(i)[0]); break;
      }
    }
  });
}

void lpnoise(Context& c, Val& d, const Val* a, int na) {
  // (f, fp) (f, f, fp, fp) (p, pp) (p, f, pp, fp)
  each(c, d, [&](int i) {
    float* o = d.at(i);
    for (int comp = 0; comp < d.comps; ++comp) {
      const V3f off = sdk::rsl::detail::kOffsets[comp];
      if (na == 2 && a[0].comps == 1) {
        o[comp] = R::pnoise(V3f(a[0].at(i)[0], sdk::rsl::detail::kUnused, sdk::rsl::detail::kUnused) + off,
                            V3f(a[1].at(i)[0], 0, 0));
      } else if (na == 4 && a[0].comps == 1) {
        o[comp] = R::pnoise(V3f(a[0].at(i)[0], a[1].at(i)[0], sdk::rsl::detail::kUnused) + off,
                            V3f(a[2].at(i)[0], a[3].at(i)[0], 0));
      } else if (na == 2) {
        o[comp] = R::pnoise(v3(a[0].at(i)) + off, v3(a[1].at(i)));
      } else {
        o[comp] = R::pnoise(v3(a[0].at(i)) + off, a[1].at(i)[0], v3(a[2].at(i)), a[3].at(i)[0]);
      }
    }
  });
}

void lcellnoise(Context& c, Val& d, const Val* a, int na) {
  each(c, d, [&](int i) {
    float* o = d.at(i);
    V3f p;
    float t = 0.f;
    if (a[0].comps == 1) p = V3f(a[0].at(i)[0], na > 1 ? a[1].at(i)[0] : 0.f, 0.f);
    else p = v3(a[0].at(i)), t = na > 1 ? a[1].at(i)[0] : 0.f;
    for (int comp = 0; comp < d.comps; ++comp) o[comp] = R::cellnoise(p, t, comp);
  });
}

void lrandom(Context& c, Val& d, const Val*, int) {
  // Per point, the same for any thread count: a hash of where the point is
  // and how many random() calls this run of the shader (on this grid) made
  // before.
  const uint32_t call = c.vm->nextRandomCall();
  each(c, d, [&](int i) {
    uint32_t h = 0x9e3779b9u * call;
    const float* P = c.g->P ? &c.g->P[i].x : nullptr;
    for (int k = 0; k < 3 && P; ++k) {
      uint32_t b;
      std::memcpy(&b, P + k, 4);
      h = (h ^ b) * 0x85ebca6bu;
      h ^= h >> 13;
    }
    h ^= uint32_t(i) * 0xc2b2ae35u;
    for (int comp = 0; comp < d.comps; ++comp) {
      h ^= h >> 16;
      h *= 0x7feb352du;
      h ^= h >> 15;
      h *= 0x846ca68bu;
      h ^= h >> 16;
      d.at(i)[comp] = float(h >> 8) * (1.f / 16777216.f);
    }
  });
}

// ------------------------------------------------------------- geometry

void lxcomp(Context& c, Val& d, const Val* a, int) { each(c, d, [&](int i) { d.at(i)[0] = a[0].at(i)[0]; }); }
void lycomp(Context& c, Val& d, const Val* a, int) { each(c, d, [&](int i) { d.at(i)[0] = a[0].at(i)[1]; }); }
void lzcomp(Context& c, Val& d, const Val* a, int) { each(c, d, [&](int i) { d.at(i)[0] = a[0].at(i)[2]; }); }
void setcompN(Context& c, const Val* a, int comp, int valueArg) {
  // setxcomp(output p, f): a[0] is the variable.
  eachActive(c, a[0].varying, [&](int i) { a[0].at(i)[comp] = a[valueArg].at(i)[0]; });
}
void lsetx(Context& c, Val&, const Val* a, int) { setcompN(c, a, 0, 1); }
void lsety(Context& c, Val&, const Val* a, int) { setcompN(c, a, 1, 1); }
void lsetz(Context& c, Val&, const Val* a, int) { setcompN(c, a, 2, 1); }
void lcomp(Context& c, Val& d, const Val* a, int na) {
  each(c, d, [&](int i) {
    const float* x = a[0].at(i);
    if (na == 3) {  // matrix
      const int r = std::clamp(int(a[1].at(i)[0]), 0, 3), col = std::clamp(int(a[2].at(i)[0]), 0, 3);
      d.at(i)[0] = x[r * 4 + col];
    } else {
      d.at(i)[0] = x[std::clamp(int(a[1].at(i)[0]), 0, a[0].comps - 1)];
    }
  });
}
void lsetcomp(Context& c, Val&, const Val* a, int na) {
  eachActive(c, a[0].varying, [&](int i) {
    if (na == 4) {
      const int r = std::clamp(int(a[1].at(i)[0]), 0, 3), col = std::clamp(int(a[2].at(i)[0]), 0, 3);
      a[0].at(i)[r * 4 + col] = a[3].at(i)[0];
    } else {
      a[0].at(i)[std::clamp(int(a[1].at(i)[0]), 0, a[0].comps - 1)] = a[2].at(i)[0];
    }
  });
}
void llength(Context& c, Val& d, const Val* a, int) { each(c, d, [&](int i) { d.at(i)[0] = v3(a[0].at(i)).length(); }); }
void ldistance(Context& c, Val& d, const Val* a, int) {
  each(c, d, [&](int i) { d.at(i)[0] = (v3(a[0].at(i)) - v3(a[1].at(i))).length(); });
}
void lnormalize(Context& c, Val& d, const Val* a, int) {
  each(c, d, [&](int i) {
    const V3f v = v3(a[0].at(i));
    const float l = v.length();
    put(d.at(i), l > 0.f ? v / l : V3f(0.f));
  });
}
void lptlined(Context& c, Val& d, const Val* a, int) {
  each(c, d, [&](int i) { d.at(i)[0] = R::ptlined(v3(a[0].at(i)), v3(a[1].at(i)), v3(a[2].at(i))); });
}
void lrotate(Context& c, Val& d, const Val* a, int na) {
  if (na == 3) {  // rotate(matrix, angle, axis): the matrix rotated
    each(c, d, [&](int i) {
      const V3f ax = sdk::unit(v3(a[2].at(i)));
      const float an = a[1].at(i)[0], co = std::cos(an), si = std::sin(an), t = 1 - co;
      const float r[16] = {t * ax.x * ax.x + co, t * ax.x * ax.y + si * ax.z, t * ax.x * ax.z - si * ax.y, 0,
                           t * ax.x * ax.y - si * ax.z, t * ax.y * ax.y + co, t * ax.y * ax.z + si * ax.x, 0,
                           t * ax.x * ax.z + si * ax.y, t * ax.y * ax.z - si * ax.x, t * ax.z * ax.z + co, 0,
                           0, 0, 0, 1};
      const float* m = a[0].at(i);
      float out[16];
      for (int x = 0; x < 4; ++x)
        for (int y = 0; y < 4; ++y) {
          float s = 0;
          for (int k = 0; k < 4; ++k) s += r[x * 4 + k] * m[k * 4 + y];
          out[x * 4 + y] = s;
        }
      std::memcpy(d.at(i), out, sizeof out);
    });
    return;
  }
  each(c, d, [&](int i) {
    put(d.at(i), R::rotate(v3(a[0].at(i)), a[1].at(i)[0], v3(a[2].at(i)), v3(a[3].at(i))));
  });
}
void lfaceforward(Context& c, Val& d, const Val* a, int na) {
  each(c, d, [&](int i) {
    const V3f n = v3(a[0].at(i)), I = v3(a[1].at(i)), ref = na > 2 ? v3(a[2].at(i)) : (c.g->Ng ? V3f(c.g->Ng[i].x, c.g->Ng[i].y, c.g->Ng[i].z) : n);
    put(d.at(i), R::faceforward(n, I, ref));
  });
}
void lreflect(Context& c, Val& d, const Val* a, int) {
  each(c, d, [&](int i) { put(d.at(i), R::reflect(v3(a[0].at(i)), v3(a[1].at(i)))); });
}
void lrefract(Context& c, Val& d, const Val* a, int) {
  each(c, d, [&](int i) { put(d.at(i), R::refract(v3(a[0].at(i)), v3(a[1].at(i)), a[2].at(i)[0])); });
}
void lfresnel(Context& c, Val&, const Val* a, int na) {
  // fresnel(I, N, eta, output Kr, output Kt [, output R, output T])
  eachActive(c, a[3].varying || a[4].varying, [&](int i) {
    float kr, kt;
    V3f r, t;
    R::fresnel(v3(a[0].at(i)), v3(a[1].at(i)), a[2].at(i)[0], kr, kt, &r, &t);
    a[3].at(i)[0] = kr;
    a[4].at(i)[0] = kt;
    if (na > 6) put(a[5].at(i), r), put(a[6].at(i), t);
  });
}

// ----------------------------------------------------------- derivatives

/// Du and Dv of component `comp` of x at point i: central differences on
/// the grid (one-sided at its edges), per unit of u and v.
void derivUV(const Context& c, const Val& x, int i, int comp, float& du, float& dv) {
  du = dv = 0.f;
  if (!x.varying) return;
  const SpGlobals* g = c.g;
  const int w = g->nu + 1, col = i % w, row = i / w;
  auto at = [&](int k) { return x.p[size_t(k) * size_t(x.comps) + size_t(comp)]; };
  if (g->nu > 0 && g->du != 0.f) {
    const int a = col > 0 ? i - 1 : i, b = col < g->nu ? i + 1 : i;
    if (a != b) du = (at(b) - at(a)) / (float(b - a) * g->du);
  }
  if (g->nv > 0 && g->dv != 0.f) {
    const int a = row > 0 ? i - w : i, b = row < g->nv ? i + w : i;
    if (a != b) dv = (at(b) - at(a)) / (float((b - a) / w) * g->dv);
  }
}
void lDu(Context& c, Val& d, const Val* a, int) {
  each(c, d, [&](int i) {
    for (int k = 0; k < d.comps; ++k) {
      float du, dv;
      derivUV(c, a[0], i, k, du, dv);
      d.at(i)[k] = du;
    }
  });
}
void lDv(Context& c, Val& d, const Val* a, int) {
  each(c, d, [&](int i) {
    for (int k = 0; k < d.comps; ++k) {
      float du, dv;
      derivUV(c, a[0], i, k, du, dv);
      d.at(i)[k] = dv;
    }
  });
}
void lDeriv(Context& c, Val& d, const Val* a, int) {
  // Deriv(num, den) = Du(num) / Du(den) + Dv(num) / Dv(den).
  each(c, d, [&](int i) {
    float bu, bv;
    derivUV(c, a[1], i, 0, bu, bv);
    for (int k = 0; k < d.comps; ++k) {
      float nu, nv;
      derivUV(c, a[0], i, k, nu, nv);
      d.at(i)[k] = (bu != 0.f ? nu / bu : 0.f) + (bv != 0.f ? nv / bv : 0.f);
    }
  });
}
void lArea(Context& c, Val& d, const Val* a, int) {
  each(c, d, [&](int i) {
    V3f u, v;
    for (int k = 0; k < 3; ++k) derivUV(c, a[0], i, k, u[k], v[k]);
    d.at(i)[0] = (u * c.g->du).cross(v * c.g->dv).length();
  });
}
void lCalcNormal(Context& c, Val& d, const Val* a, int) {
  each(c, d, [&](int i) {
    V3f u, v;
    for (int k = 0; k < 3; ++k) derivUV(c, a[0], i, k, u[k], v[k]);
    V3f n = u.cross(v);
    // Oriented like the surface's own normal.
    if (c.g->Ng && n.dot(V3f(c.g->Ng[i].x, c.g->Ng[i].y, c.g->Ng[i].z)) < 0.f) n = -n;
    put(d.at(i), n);
  });
}

// ---------------------------------------------------------------- spaces

/// The matrix from `space` to camera space (toCamera) or back; false if
/// the space is unknown.
bool spaceMatrix(const Context& c, const std::string& space, bool toCamera, float out[16]) {
  const SpGlobals* g = c.g;
  static const float id[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  const float* m = nullptr;
  if (space == "current" || space == "camera" || space.empty()) m = id;
  else if (space == "world") m = toCamera ? g->world_to_camera : g->camera_to_world;
  else if (space == "object") m = toCamera ? g->object_to_camera : g->camera_to_object;
  else if (space == "shader") m = toCamera ? g->shader_to_camera : g->camera_to_shader;
  if (m) return std::memcpy(out, m, sizeof(float) * 16), true;
  auto invert = [](const float* in, float* o) {
    double a[4][8];
    for (int r = 0; r < 4; ++r)
      for (int k = 0; k < 8; ++k) a[r][k] = k < 4 ? in[r * 4 + k] : (k - 4 == r ? 1 : 0);
    for (int col = 0; col < 4; ++col) {
      int p = col;
      for (int r = col + 1; r < 4; ++r)
        if (std::abs(a[r][col]) > std::abs(a[p][col])) p = r;
      if (std::abs(a[p][col]) < 1e-30) return false;
      for (int k = 0; k < 8; ++k) std::swap(a[col][k], a[p][k]);
      const double iv = 1 / a[col][col];
      for (int k = 0; k < 8; ++k) a[col][k] *= iv;
      for (int r = 0; r < 4; ++r)
        if (r != col) {
          const double f = a[r][col];
          for (int k = 0; k < 8; ++k) a[r][k] -= f * a[col][k];
        }
    }
    for (int r = 0; r < 4; ++r)
      for (int k = 0; k < 4; ++k) o[r * 4 + k] = float(a[r][k + 4]);
    return true;
  };
  const float* proj = nullptr;
  float ndc[16];
  if (space == "screen") proj = g->camera_to_screen;
  else if (space == "raster") proj = g->camera_to_raster;
  else if (space == "NDC" && g->camera_to_raster && g->raster_size[0] > 0 && g->raster_size[1] > 0) {
    std::memcpy(ndc, g->camera_to_raster, sizeof ndc);
    for (int r = 0; r < 4; ++r) ndc[r * 4] /= g->raster_size[0], ndc[r * 4 + 1] /= g->raster_size[1];
    proj = ndc;
  }
  if (proj) {
    if (!toCamera) return std::memcpy(out, proj, sizeof(float) * 16), true;
    return invert(proj, out);
  }
  // A coordinate system the scene named.
  float tc[16];
  const SpHost* h = g->host;
  if (h && h->abi_version >= 4 && h->coordinate_system && h->coordinate_system(h, space.c_str(), tc)) {
    if (toCamera) return std::memcpy(out, tc, sizeof tc), true;
    return invert(tc, out);
  }
  return false;
}

V3f xform(const float* m, const V3f& p, float w) {
  const float x = p.x * m[0] + p.y * m[4] + p.z * m[8] + w * m[12];
  const float y = p.x * m[1] + p.y * m[5] + p.z * m[9] + w * m[13];
  const float z = p.x * m[2] + p.y * m[6] + p.z * m[10] + w * m[14];
  if (w == 0.f) return V3f(x, y, z);
  const float ww = p.x * m[3] + p.y * m[7] + p.z * m[11] + m[15];
  return ww != 0.f && ww != 1.f ? V3f(x / ww, y / ww, z / ww) : V3f(x, y, z);
}
/// Normals go through the inverse transpose: n * (M^-1)^T, i.e. the
/// matrix the other way, transposed.
V3f xformNormal(const float* inv, const V3f& n) {
  return V3f(n.x * inv[0] + n.y * inv[1] + n.z * inv[2], n.x * inv[4] + n.y * inv[5] + n.z * inv[6],
             n.x * inv[8] + n.y * inv[9] + n.z * inv[10]);
}

enum class Kind3 { Point, Vector, Normal };

/// The matrix from space `from` to space `to` (through camera space).
bool fromTo(Context& c, const std::string& from, const std::string& to, float m[16]) {
  float a[16], b[16];
  if (!spaceMatrix(c, from, true, a)) return c.warn("unknown coordinate system \"" + from + "\""), false;
  if (!spaceMatrix(c, to, false, b)) return c.warn("unknown coordinate system \"" + to + "\""), false;
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 4; ++k) {
      float s = 0;
      for (int j = 0; j < 4; ++j) s += a[r * 4 + j] * b[j * 4 + k];
      m[r * 4 + k] = s;
    }
  return true;
}

void transformBy(Context& c, Val& d, const Val& x, const float* m, const float* inv, Kind3 k) {
  each(c, d, [&](int i) {
    const V3f p = v3(x.at(i));
    put(d.at(i), k == Kind3::Point ? xform(m, p, 1.f) : k == Kind3::Vector ? xform(m, p, 0.f) : xformNormal(inv, p));
  });
}

/// transform([from,] to, p) / transform(matrix, p) and their v and n forms.
void transformAny(Context& c, Val& d, const Val* a, int na, Kind3 k) {
  float m[16], inv[16];
  const Val& x = a[na - 1];
  if (a[0].base == Base::Matrix) {
    // Per point if the matrix varies.
    each(c, d, [&](int i) {
      const float* mm = a[0].at(i);
      const V3f p = v3(x.at(i));
      if (k == Kind3::Normal) {
        float iv[16];
        // The inverse by cofactors is not needed often: Gauss-Jordan.
        double g[4][8];
        for (int r = 0; r < 4; ++r)
          for (int q = 0; q < 8; ++q) g[r][q] = q < 4 ? mm[r * 4 + q] : (q - 4 == r ? 1 : 0);
        bool ok = true;
        for (int col = 0; col < 4 && ok; ++col) {
          int pv = col;
          for (int r = col + 1; r < 4; ++r)
            if (std::abs(g[r][col]) > std::abs(g[pv][col])) pv = r;
          if (std::abs(g[pv][col]) < 1e-30) ok = false;
          else {
            for (int q = 0; q < 8; ++q) std::swap(g[col][q], g[pv][q]);
            const double s = 1 / g[col][col];
            for (int q = 0; q < 8; ++q) g[col][q] *= s;
            for (int r = 0; r < 4; ++r)
              if (r != col) {
                const double f = g[r][col];
                for (int q = 0; q < 8; ++q) g[r][q] -= f * g[col][q];
              }
          }
        }
        for (int r = 0; r < 4; ++r)
          for (int q = 0; q < 4; ++q) iv[r * 4 + q] = ok ? float(g[r][q + 4]) : 0.f;
        put(d.at(i), xformNormal(iv, p));
      } else {
        put(d.at(i), xform(mm, p, k == Kind3::Point ? 1.f : 0.f));
      }
    });
    return;
  }
  const std::string from = na == 3 ? c.str(a[0]) : "current";
  const std::string to = c.str(a[na == 3 ? 1 : 0]);
  if (!fromTo(c, from, to, m) || !fromTo(c, to, from, inv)) {
    each(c, d, [&](int i) { put(d.at(i), v3(x.at(i))); });
    return;
  }
  transformBy(c, d, x, m, inv, k);
}
void ltransform(Context& c, Val& d, const Val* a, int na) { transformAny(c, d, a, na, Kind3::Point); }
void lvtransform(Context& c, Val& d, const Val* a, int na) { transformAny(c, d, a, na, Kind3::Vector); }
void lntransform(Context& c, Val& d, const Val* a, int na) { transformAny(c, d, a, na, Kind3::Normal); }
/// Casts: point "space" x is x in `space`, in current space.
void castFrom(Context& c, Val& d, const Val* a, Kind3 k) {
  float m[16], inv[16];
  const std::string s = c.str(a[0]);
  if (!fromTo(c, s, "current", m) || !fromTo(c, "current", s, inv)) {
    each(c, d, [&](int i) { put(d.at(i), v3(a[1].at(i))); });
    return;
  }
  transformBy(c, d, a[1], m, inv, k);
}
void lPointFrom(Context& c, Val& d, const Val* a, int) { castFrom(c, d, a, Kind3::Point); }
void lVectorFrom(Context& c, Val& d, const Val* a, int) { castFrom(c, d, a, Kind3::Vector); }
void lNormalFrom(Context& c, Val& d, const Val* a, int) { castFrom(c, d, a, Kind3::Normal); }
void lMatrixFrom(Context& c, Val& d, const Val* a, int) {
  // matrix "space" m: m composed with space-to-current.
  float m[16];
  if (!fromTo(c, c.str(a[0]), "current", m)) std::memcpy(m, a[1].at(0), sizeof m);
  each(c, d, [&](int i) {
    const float* x = a[1].at(i);
    float out[16];
    for (int r = 0; r < 4; ++r)
      for (int k = 0; k < 4; ++k) {
        float s = 0;
        for (int j = 0; j < 4; ++j) s += x[r * 4 + j] * m[j * 4 + k];
        out[r * 4 + k] = s;
      }
    std::memcpy(d.at(i), out, sizeof out);
  });
}
void lColorFrom(Context& c, Val& d, const Val* a, int) {
  const std::string s = c.str(a[0]);
  C3f probe;
  if (!R::toRgb(s.c_str(), C3f(0.f), probe)) c.warn("unknown colour space \"" + s + "\" (rgb, hsv, hsl, xyz, xyY, YIQ)");
  each(c, d, [&](int i) {
    C3f out(a[1].at(i)[0], a[1].at(i)[1], a[1].at(i)[2]);
    R::toRgb(s.c_str(), out, out);
    put(d.at(i), out);
  });
}
void lctransform(Context& c, Val& d, const Val* a, int na) {
  // ctransform([from,] to, c)
  const std::string from = na == 3 ? c.str(a[0]) : "rgb", to = c.str(a[na == 3 ? 1 : 0]);
  each(c, d, [&](int i) {
    const float* x = a[na - 1].at(i);
    C3f v(x[0], x[1], x[2]);
    R::toRgb(from.c_str(), v, v);
    R::fromRgb(to.c_str(), v, v);
    put(d.at(i), v);
  });
}
void ldepth(Context& c, Val& d, const Val* a, int) {
  const float range = c.g->clip_far - c.g->clip_near;
  each(c, d, [&](int i) {
    d.at(i)[0] = range > 0.f && std::isfinite(range) ? (a[0].at(i)[2] - c.g->clip_near) / range : 0.f;
  });
}

// -------------------------------------------------------------- matrices

void ldeterminant(Context& c, Val& d, const Val* a, int) {
  each(c, d, [&](int i) {
    const float* m = a[0].at(i);
    auto det3 = [&](int r0, int r1, int r2, int c0, int c1, int c2) {
      return m[r0 * 4 + c0] * (m[r1 * 4 + c1] * m[r2 * 4 + c2] - m[r1 * 4 + c2] * m[r2 * 4 + c1]) -
             m[r0 * 4 + c1] * (m[r1 * 4 + c0] * m[r2 * 4 + c2] - m[r1 * 4 + c2] * m[r2 * 4 + c0]) +
             m[r0 * 4 + c2] * (m[r1 * 4 + c0] * m[r2 * 4 + c1] - m[r1 * 4 + c1] * m[r2 * 4 + c0]);
    };
    d.at(i)[0] = m[0] * det3(1, 2, 3, 1, 2, 3) - m[1] * det3(1, 2, 3, 0, 2, 3) + m[2] * det3(1, 2, 3, 0, 1, 3) -
                 m[3] * det3(1, 2, 3, 0, 1, 2);
  });
}
void premultiply(float* d, const float* t, const float* m) {
  float out[16];
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 4; ++k) {
      float s = 0;
      for (int j = 0; j < 4; ++j) s += t[r * 4 + j] * m[j * 4 + k];
      out[r * 4 + k] = s;
    }
  std::memcpy(d, out, sizeof out);
}
void ltranslate(Context& c, Val& d, const Val* a, int) {
  each(c, d, [&](int i) {
    const float* v = a[1].at(i);
    const float t[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, v[0], v[1], v[2], 1};
    premultiply(d.at(i), t, a[0].at(i));
  });
}
void lscale(Context& c, Val& d, const Val* a, int) {
  each(c, d, [&](int i) {
    const float* v = a[1].at(i);
    const float t[16] = {v[0], 0, 0, 0, 0, v[1], 0, 0, 0, 0, v[2], 0, 0, 0, 0, 1};
    premultiply(d.at(i), t, a[0].at(i));
  });
}

void lspline(Context& c, Val& d, const Val* a, int na) {
  // spline([basis,] t, knots...) or spline([basis,] t, array)
  int k = 0;
  R::Basis basis = R::Basis::CatmullRom;
  if (a[0].base == Base::String) {
    if (!R::basisFromName(c.str(a[0]).c_str(), basis)) c.warn("unknown spline basis \"" + c.str(a[0]) + "\"");
    k = 1;
  }
  const Val& t = a[k];
  const int stride = d.comps;
  std::vector<float> knots;
  each(c, d, [&](int i) {
    knots.clear();
    for (int j = k + 1; j < na; ++j) {
      const Val& v = a[j];
      for (int e = 0; e < v.elems; ++e) {
        const float* x = v.varying ? v.p + (size_t(e) * c.n + i) * v.comps : v.p + e * v.comps;
        for (int q = 0; q < stride; ++q) knots.push_back(x[v.comps == 1 ? 0 : q]);
      }
    }
    R::spline(basis, t.at(i)[0], knots.data(), int(knots.size()) / stride, stride, d.at(i));
  });
}

}  // namespace

void addComputed(Builder& b) {
  // Math (RISpec 15.1), float and, where RSL has them, triples.
  b.add("sin", "f(f)", W(fn1<fsin>));
  b.add("cos", "f(f)", W(fn1<fcos>));
  b.add("tan", "f(f)", W(fn1<ftan>));
  b.add("asin", "f(f)", W(fn1<fasin>));
  b.add("acos", "f(f)", W(fn1<facos>));
  b.add("atan", "f(f)", W(fn1<fatan>));
  b.add("atan", "f(f,f)", W(fn2<fatan2>));
  b.add("radians", "f(f)", W(fn1<fradians>));
  b.add("degrees", "f(f)", W(fn1<fdegrees>));
  b.add("sqrt", "f(f)", W(fn1<fsqrt>));
  b.add("inversesqrt", "f(f)", W(fn1<finvsqrt>));
  b.add("exp", "f(f)", W(fn1<fexp>));
  b.add("log", "f(f)", W(fn1<flog>));
  b.add("log", "f(f,f)", W(fn2<flogb>));
  b.add("pow", "f(f,f)", W(fn2<fpow>));
  b.add("abs", "f(f)", W(fn1<fabs_>));
  b.add("abs", "T(T)", W(fn1<fabs_>));
  b.add("sign", "f(f)", W(fn1<fsign>));
  b.add("floor", "f(f)", W(fn1<ffloor>));
  b.add("floor", "T(T)", W(fn1<ffloor>));
  b.add("ceil", "f(f)", W(fn1<fceil>));
  b.add("ceil", "T(T)", W(fn1<fceil>));
  b.add("round", "f(f)", W(fn1<fround>));
  b.add("mod", "f(f,f)", W(fn2<fmod_>));
  b.add("mod", "T(T,f)", W(fn2<fmod_>));
  for (const char* nm : {"min", "max"}) {
    const LibFn f = nm[1] == 'i' ? W(lmin) : W(lmax);
    b.add(nm, "f(f,f)", f);
    b.add(nm, "T(T,T)", f);
    b.add(nm, "f(f,f,f)", f);
    b.add(nm, "T(T,T,T)", f);
    b.add(nm, "f(f,f,f,f)", f);
  }
  b.add("clamp", "f(f,f,f)", W(fn3<fclamp>));
  b.add("clamp", "T(T,T,T)", W(fn3<fclamp>));
  b.add("mix", "f(f,f,f)", W(fn3<fmix>));
  b.add("mix", "T(T,T,f)", W(fn3<fmix>));
  b.add("mix", "T(T,T,T)", W(fn3<fmix>));
  b.add("step", "f(f,f)", W(fn2<fstep>));
  b.add("smoothstep", "f(f,f,f)", W(fn3<fsmooth>));
  b.add("filterstep", "f(f,f...)", W(lfilterstep), "G");
  b.add("spline", "f(f...)", W(lspline));
  b.add("spline", "f(s,f...)", W(lspline));
  b.add("spline", "T(f,T...)", W(lspline));
  b.add("spline", "T(s,f,T...)", W(lspline));
  b.add("spline", "f(f,f[])", W(lspline));
  b.add("spline", "f(s,f,f[])", W(lspline));
  b.add("spline", "c(f,c[])", W(lspline));
  b.add("spline", "c(s,f,c[])", W(lspline));
  b.add("spline", "p(f,p[])", W(lspline));
  b.add("spline", "p(s,f,p[])", W(lspline));
  // Noise: the result's type chosen by what the call is assigned to.
  for (const char* r : {"f", "c", "p", "v"}) {
    for (const char* nm : {"noise", "cellnoise"}) {
      const LibFn f = nm[0] == 'n' ? W(lnoise) : W(lcellnoise);
      b.add(nm, (std::string(r) + "(f)").c_str(), f);
      b.add(nm, (std::string(r) + "(f,f)").c_str(), f);
      b.add(nm, (std::string(r) + "(p)").c_str(), f);
      b.add(nm, (std::string(r) + "(p,f)").c_str(), f);
    }
    b.add("pnoise", (std::string(r) + "(f,f)").c_str(), W(lpnoise));
    b.add("pnoise", (std::string(r) + "(f,f,f,f)").c_str(), W(lpnoise));
    b.add("pnoise", (std::string(r) + "(p,p)").c_str(), W(lpnoise));
    b.add("pnoise", (std::string(r) + "(p,f,p,f)").c_str(), W(lpnoise));
    b.add("random", (std::string(r) + "()").c_str(), W(lrandom), "V");
  }
  // Geometry (15.2).
  b.add("xcomp", "f(P)", W(lxcomp));
  b.add("ycomp", "f(P)", W(lycomp));
  b.add("zcomp", "f(P)", W(lzcomp));
  b.add("setxcomp", "0(oP,f)", W(lsetx));
  b.add("setycomp", "0(oP,f)", W(lsety));
  b.add("setzcomp", "0(oP,f)", W(lsetz));
  b.add("comp", "f(T,f)", W(lcomp));
  b.add("comp", "f(m,f,f)", W(lcomp));
  b.add("setcomp", "0(oT,f,f)", W(lsetcomp));
  b.add("setcomp", "0(om,f,f,f)", W(lsetcomp));
  b.add("length", "f(P)", W(llength));
  b.add("distance", "f(P,P)", W(ldistance));
  b.add("normalize", "T(P)", W(lnormalize));
  b.add("ptlined", "f(P,P,P)", W(lptlined));
  b.add("rotate", "T(P,f,P,P)", W(lrotate));
  b.add("rotate", "m(m,f,v)", W(lrotate));
  b.add("faceforward", "T(P,P)", W(lfaceforward));
  b.add("faceforward", "T(P,P,P)", W(lfaceforward));
  b.add("reflect", "T(P,P)", W(lreflect));
  b.add("refract", "T(P,P,f)", W(lrefract));
  b.add("fresnel", "0(v,n,f,of,of)", W(lfresnel));
  b.add("fresnel", "0(v,n,f,of,of,ov,ov)", W(lfresnel));
  b.add("transform", "p(s,p)", W(ltransform));
  b.add("transform", "p(s,s,p)", W(ltransform));
  b.add("transform", "p(m,p)", W(ltransform));
  b.add("vtransform", "v(s,v)", W(lvtransform));
  b.add("vtransform", "v(s,s,v)", W(lvtransform));
  b.add("vtransform", "v(m,v)", W(lvtransform));
  b.add("ntransform", "n(s,n)", W(lntransform));
  b.add("ntransform", "n(s,s,n)", W(lntransform));
  b.add("ntransform", "n(m,n)", W(lntransform));
  b.add("depth", "f(p)", W(ldepth));
  b.add("calculatenormal", "n(p)", W(lCalcNormal), "G");
  b.add("area", "f(p)", W(lArea), "G");
  b.add("Du", "f(f)", W(lDu), "G");
  b.add("Du", "T(T)", W(lDu), "G");
  b.add("Dv", "f(f)", W(lDv), "G");
  b.add("Dv", "T(T)", W(lDv), "G");
  b.add("Deriv", "f(f,f)", W(lDeriv), "G");
  b.add("Deriv", "T(T,f)", W(lDeriv), "G");
  // Colour (15.3) and matrices (15.4).
  b.add("ctransform", "c(s,c)", W(lctransform));
  b.add("ctransform", "c(s,s,c)", W(lctransform));
  b.add("determinant", "f(m)", W(ldeterminant));
  b.add("translate", "m(m,v)", W(ltranslate));
  b.add("scale", "m(m,p)", W(lscale));
  // Casts with a space: "space" value into current space.
  b.add("__transform_from", "p(s,p)", W(lPointFrom));
  b.add("__vtransform_from", "v(s,v)", W(lVectorFrom));
  b.add("__ntransform_from", "n(s,n)", W(lNormalFrom));
  b.add("__mtransform_from", "m(s,m)", W(lMatrixFrom));
  b.add("__ctransform_from", "c(s,c)", W(lColorFrom));
}

}  // namespace lib_detail

using namespace lib_detail;

namespace {

const std::vector<LibFunc>& build() {
  static const std::vector<LibFunc> lib = [] {
    Builder b;
    addComputed(b);
    addHostAndLighting(b);
    return b.fs;
  }();
  return lib;
}

}  // namespace

const std::vector<LibFunc>& library() { return build(); }

std::vector<int> overloads(const std::string& name) {
  static const std::map<std::string, std::vector<int>> byName = [] {
    std::map<std::string, std::vector<int>> m;
    const auto& lib = library();
    for (size_t i = 0; i < lib.size(); ++i) m[lib[i].name].push_back(int(i));
    return m;
  }();
  auto it = byName.find(name);
  return it == byName.end() ? std::vector<int>{} : it->second;
}

std::vector<std::string> similarNames(const std::string& name) {
  std::vector<std::string> names;
  for (const LibFunc& f : library())
    if (f.name.rfind("__", 0) != 0) names.push_back(f.name);
  return spangle::similarNames(name, names);
}

}  // namespace spangle::rsl
