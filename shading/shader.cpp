#include "shading/shader.h"

#include <cmath>

namespace spangle {

const char* kindName(ShaderKind k) {
  switch (k) {
    case ShaderKind::Surface: return "surface";
    case ShaderKind::Displacement: return "displacement";
    case ShaderKind::Light: return "light";
  }
  return "?";
}

int ShaderDesc::findParam(const std::string& n) const {
  for (size_t i = 0; i < params.size(); ++i)
    if (params[i].name == n) return int(i);
  return -1;
}

std::shared_ptr<ShaderInstance> bindShader(const ShaderDesc& desc, const ParamList& params,
                                           const M44d& toCamera, const FileLoc& loc,
                                           Diagnostics& diag) {
  auto inst = std::make_shared<ShaderInstance>();
  inst->desc = &desc;
  inst->loc = loc;
  inst->values.resize(desc.params.size());
  inst->strings.resize(desc.params.size());
  for (size_t i = 0; i < desc.params.size(); ++i) {
    inst->values[i] = desc.params[i].def;
    inst->strings[i] = desc.params[i].defString;
  }
  for (const Param& p : params.items()) {
    int idx = desc.findParam(p.name);
    if (idx < 0) {
      diag.warn("unknown parameter " + desc.name + "." + p.name, p.loc,
                "shader \"" + desc.name + "\" has no parameter \"" + p.name + "\"; ignored");
      continue;
    }
    const ShaderParamDecl& d = desc.params[size_t(idx)];
    if (d.type == PType::String) {
      if (p.strs.size() != 1) {
        diag.warn("mistyped parameter " + desc.name + "." + p.name, p.loc,
                  "parameter \"" + p.name + "\" of \"" + desc.name +
                      "\" expects one string; default used");
        continue;
      }
      inst->strings[size_t(idx)] = p.strs[0];
      continue;
    }
    size_t n = d.def.size();
    bool typeOk = !p.decl || p.decl->type == d.type ||
                  (p.decl->components() == int(n) && p.decl->type != PType::String);
    if (p.nums.size() != n || !typeOk) {
      diag.warn("mistyped parameter " + desc.name + "." + p.name, p.loc,
                "parameter \"" + p.name + "\" of \"" + desc.name + "\" expects " +
                    std::to_string(n) + " " + typeName(d.type) + " value(s), got " +
                    std::to_string(p.nums.size()) + "; default used");
      continue;
    }
    std::vector<float> v(p.nums.begin(), p.nums.end());
    if (n == 3) {
      V3f x(v[0], v[1], v[2]);
      if (d.type == PType::Point) x = xformPoint(toCamera, x);
      else if (d.type == PType::Vector) x = xformVector(toCamera, x);
      else if (d.type == PType::Normal) x = xformNormal(toCamera.inverse(), x);
      v = {x.x, x.y, x.z};
    }
    inst->values[size_t(idx)] = std::move(v);
  }
  return inst;
}

C3f ShadeContext::ambient(int i) const {
  C3f c(0.f);
  for (const LightOutput& l : lights_)
    if (l.ambient) c += l.Cl[size_t(i)];
  return c;
}

C3f ShadeContext::diffuse(int i, const V3f& N) const {
  C3f c(0.f);
  for (const LightOutput& l : lights_) {
    if (l.ambient) continue;
    V3f L = normalizeOr(l.L[size_t(i)], V3f(0.f));
    float d = N.dot(L);
    if (d > 0.f) c += l.Cl[size_t(i)] * d;
  }
  return c;
}

C3f ShadeContext::specular(int i, const V3f& N, const V3f& V, float roughness) const {
  C3f c(0.f);
  float invr = 1.f / std::max(roughness, 1e-4f);
  for (const LightOutput& l : lights_) {
    if (l.ambient) continue;
    V3f L = normalizeOr(l.L[size_t(i)], V3f(0.f));
    if (N.dot(L) <= 0.f) continue;  // illuminance cone: the hemisphere around N
    V3f H = normalizeOr(L + V, N);
    float d = N.dot(H);
    if (d > 0.f) c += l.Cl[size_t(i)] * std::pow(d, invr);
  }
  return c;
}

V3f ShadeContext::Nf(int i) const {
  V3f n = normalizeOr(grid.N[size_t(i)], normalizeOr(grid.Ng[size_t(i)], V3f(0, 0, -1)));
  // faceforward(N, I): flip N so that it faces against I.
  const V3f& I = grid.I[size_t(i)];
  const V3f& ng = grid.Ng[size_t(i)];
  float s = ng.dot(I);
  if (s > 0.f || (s == 0.f && n.dot(I) > 0.f)) n = -n;
  return n;
}

V3f ShadeContext::V(int i) const {
  return -normalizeOr(grid.I[size_t(i)], V3f(0, 0, 1));
}

}  // namespace spangle
