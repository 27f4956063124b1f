#include "shading/shader.h"

#include <spangle/plugin.h>

#include <cmath>

namespace spangle {

const char* kindName(PluginKind k) {
  switch (k) {
    case PluginKind::Surface: return "surface";
    case PluginKind::Displacement: return "displacement";
    case PluginKind::Light: return "light";
    case PluginKind::Display: return "display";
    case PluginKind::Volume: return "volume";
    case PluginKind::Imager: return "imager";
  }
  return "?";
}

int PluginDesc::findParam(const std::string& n) const {
  for (size_t i = 0; i < params.size(); ++i)
    if (params[i].name == n) return int(i);
  return -1;
}

std::string descFromAbi(const SpPluginDesc& in, const std::string& source, PluginDesc& out) {
  if (!in.name || !*in.name) return "a descriptor has no name";
  out = PluginDesc{};
  out.name = in.name;
  out.description = in.description ? in.description : "";
  out.source = source;
  out.abi = &in;
  switch (in.kind) {
    case SP_KIND_SURFACE: out.kind = PluginKind::Surface; break;
    case SP_KIND_DISPLACEMENT: out.kind = PluginKind::Displacement; break;
    case SP_KIND_LIGHT: out.kind = PluginKind::Light; break;
    case SP_KIND_DISPLAY: out.kind = PluginKind::Display; break;
    case SP_KIND_VOLUME: out.kind = PluginKind::Volume; break;
    case SP_KIND_IMAGER: out.kind = PluginKind::Imager; break;
    default: return "\"" + out.name + "\" has an unknown kind " + std::to_string(in.kind);
  }
  if (out.kind == PluginKind::Display ? !(in.display && in.display->open && in.display->write && in.display->close)
                                      : !in.shade)
    return "\"" + out.name + "\" has no entry point for its kind";
  if (in.nparams < 0 || in.nparams > 1024 || (in.nparams > 0 && !in.params))
    return "\"" + out.name + "\" has a bad parameter table";
  for (int i = 0; i < in.nparams; ++i) {
    const SpParamDecl& p = in.params[i];
    if (!p.name || !*p.name) return "\"" + out.name + "\" has a parameter without a name";
    PluginParamDecl d;
    d.name = p.name;
    switch (p.type) {
      case SP_TYPE_FLOAT: d.type = PType::Float; break;
      case SP_TYPE_COLOR: d.type = PType::Color; break;
      case SP_TYPE_POINT: d.type = PType::Point; break;
      case SP_TYPE_VECTOR: d.type = PType::Vector; break;
      case SP_TYPE_NORMAL: d.type = PType::Normal; break;
      case SP_TYPE_STRING: d.type = PType::String; break;
      default: return "parameter \"" + d.name + "\" of \"" + out.name + "\" has an unknown type";
    }
    d.varying = p.storage == SP_STORAGE_VARYING;
    d.output = p.is_output != 0;
    int n = d.components();
    d.def.assign(p.def, p.def + n);
    d.defString = p.def_string ? p.def_string : "";
    out.params.push_back(std::move(d));
  }
  return "";
}

std::shared_ptr<ShaderInstance> bindShader(const PluginDesc& desc, const ParamList& params,
                                           const M44d& toCamera, const FileLoc& loc,
                                           Diagnostics& diag) {
  auto inst = std::make_shared<ShaderInstance>();
  inst->desc = &desc;
  inst->loc = loc;
  inst->space = SpaceXform(toCamera);
  inst->values.resize(desc.params.size());
  inst->strings.resize(desc.params.size());
  for (size_t i = 0; i < desc.params.size(); ++i) {
    std::vector<float> d = desc.params[i].def;
    // Default points and vectors are in shader space too.
    const PluginParamDecl& pd = desc.params[i];
    if (d.size() == 3 && pd.type == PType::Point) {
      V3f x = xformPoint(toCamera, V3f(d[0], d[1], d[2]));
      d = {x.x, x.y, x.z};
    } else if (d.size() == 3 && pd.type == PType::Vector) {
      V3f x = xformVector(toCamera, V3f(d[0], d[1], d[2]));
      d = {x.x, x.y, x.z};
    }
    inst->values[i] = std::move(d);
    inst->strings[i] = pd.defString;
  }
  for (const Param& p : params.items()) {
    int idx = desc.findParam(p.name);
    if (idx < 0) {
      diag.warn("unknown parameter " + desc.name + "." + p.name, p.loc,
                std::string(kindName(desc.kind)) + " \"" + desc.name + "\" has no parameter \"" + p.name +
                    "\"; ignored");
      continue;
    }
    const PluginParamDecl& d = desc.params[size_t(idx)];
    if (d.output) {
      diag.warn("output parameter " + desc.name + "." + p.name, p.loc,
                "\"" + p.name + "\" is an output of \"" + desc.name + "\"; the value given is ignored");
      continue;
    }
    if (d.type == PType::String) {
      if (p.strs.size() != 1) {
        diag.warn("mistyped parameter " + desc.name + "." + p.name, p.loc,
                  "parameter \"" + p.name + "\" of \"" + desc.name + "\" expects one string; default used");
        continue;
      }
      inst->strings[size_t(idx)] = p.strs[0];
      continue;
    }
    size_t n = size_t(d.components());
    bool typeOk = !p.decl || p.decl->type == d.type ||
                  (p.decl->components() == int(n) && p.decl->type != PType::String);
    if (p.nums.size() != n || !typeOk) {
      diag.warn("mistyped parameter " + desc.name + "." + p.name, p.loc,
                "parameter \"" + p.name + "\" of \"" + desc.name + "\" expects " + std::to_string(n) + " " +
                    typeName(d.type) + " value(s), got " + std::to_string(p.nums.size()) +
                    (p.decl ? std::string(" ") + typeName(p.decl->type) : std::string()) + "; default used");
      continue;
    }
    std::vector<float> v(p.nums.begin(), p.nums.end());
    if (n == 3) {
      // From the RIB's doubles: a light's "from" far from the origin keeps
      // its precision in camera space.
      const V3d x(p.nums[0], p.nums[1], p.nums[2]);
      V3f c = toFloat(x);
      if (d.type == PType::Point) c = toFloat(xformPointD(toCamera, x));
      else if (d.type == PType::Vector) c = toFloat(xformVectorD(toCamera, x));
      else if (d.type == PType::Normal) c = xformNormal(toCamera.inverse(), x);
      v = {c.x, c.y, c.z};
    }
    inst->values[size_t(idx)] = std::move(v);
  }
  return inst;
}

}  // namespace spangle
