#include "shading/shader.h"

#include "core/names.h"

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

namespace {
thread_local const ShaderInstance* tlsRunning = nullptr;

/// A parameter as RSL declares it: "varying color specularcolor[2]".
std::string declString(const PluginParamDecl& d) {
  std::string out = d.output ? "output " : "";
  if (d.varying) out += "varying ";
  out += std::string(typeName(d.type)) + " " + d.name;
  if (d.arrayLength > 0) out += "[" + std::to_string(d.arrayLength) + "]";
  return out;
}
}

const ShaderInstance* runningShader() { return tlsRunning; }
RunningShader::RunningShader(const ShaderInstance* s) : previous(tlsRunning) { tlsRunning = s; }
RunningShader::~RunningShader() { tlsRunning = previous; }

std::string describeShader(const ShaderInstance& s, bool withPlace) {
  std::string out = std::string(kindName(s.desc->kind)) + " shader \"" + s.desc->name + "\"";
  if (withPlace && s.loc.valid()) out += " (" + s.loc.str() + ")";
  return out;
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
      case SP_TYPE_MATRIX: d.type = PType::Matrix; break;
      default: return "parameter \"" + d.name + "\" of \"" + out.name + "\" has an unknown type";
    }
    if (p.array_length < 0 || p.array_length > 65536)
      return "parameter \"" + d.name + "\" of \"" + out.name + "\" has a bad array length";
    d.arrayLength = p.array_length;
    d.varying = p.storage == SP_STORAGE_VARYING;
    d.output = p.is_output != 0;
    const int n = d.components();
    if (p.def_data) d.def.assign(p.def_data, p.def_data + n);
    else if (d.type == PType::Matrix) d.def = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    else if (d.arrayLength == 0) d.def.assign(p.def, p.def + n);
    else d.def.assign(size_t(n), 0.f);
    d.defString = p.def_string ? p.def_string : "";
    if (d.type == PType::String && d.arrayLength > 0)
      for (int k = 0; k < d.arrayLength; ++k)
        d.defStrings.push_back(p.def_strings && p.def_strings[k] ? p.def_strings[k] : "");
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
  inst->stringArrays.resize(desc.params.size());
  inst->given.assign(desc.params.size(), 0);
  for (size_t i = 0; i < desc.params.size(); ++i) {
    std::vector<float> d = desc.params[i].def;
    // Default points and vectors are in shader space too.
    const PluginParamDecl& pd = desc.params[i];
    inst->stringArrays[i] = pd.defStrings;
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
      std::vector<std::string> names;
      std::string list;
      for (const PluginParamDecl& q : desc.params)
        if (q.name.rfind("__", 0) != 0 || p.name.rfind("__", 0) == 0) {
          names.push_back(q.name);
          list += (list.empty() ? "" : ", ") + declString(q);
        }
      diag.warn("unknown parameter " + desc.name + "." + p.name, p.loc,
                std::string(kindName(desc.kind)) + " \"" + desc.name + "\" has no parameter \"" + p.name + "\"" +
                    didYouMean(p.name, names) + "; ignored. Its parameters: " + (list.empty() ? "none" : list));
      continue;
    }
    const PluginParamDecl& d = desc.params[size_t(idx)];
    if (d.output) {
      diag.warn("output parameter " + desc.name + "." + p.name, p.loc,
                "\"" + p.name + "\" is an output of \"" + desc.name + "\"; the value given is ignored");
      continue;
    }
    if (d.type == PType::String) {
      const size_t want = size_t(d.elements());
      if (p.strs.size() != want) {
        diag.warn("mistyped parameter " + desc.name + "." + p.name, p.loc,
                  "parameter \"" + p.name + "\" of \"" + desc.name + "\" expects " + std::to_string(want) +
                      " string" + (want == 1 ? "" : "s") + " (it is declared " + declString(d) + "); default used");
        continue;
      }
      inst->strings[size_t(idx)] = p.strs[0];
      if (d.arrayLength > 0) inst->stringArrays[size_t(idx)] = p.strs;
      inst->given[size_t(idx)] = 1;
      continue;
    }
    size_t n = size_t(d.components());
    bool typeOk = !p.decl || p.decl->type == d.type ||
                  (p.decl->components() == int(n) && p.decl->type != PType::String);
    if (p.nums.size() != n || !typeOk) {
      diag.warn("mistyped parameter " + desc.name + "." + p.name, p.loc,
                "parameter \"" + p.name + "\" of \"" + desc.name + "\" expects " + std::to_string(n) + " " +
                    typeName(d.type) + " value(s), got " + std::to_string(p.nums.size()) +
                    (p.decl ? std::string(" ") + typeName(p.decl->type) : std::string()) + " (it is declared " +
                    declString(d) + "); default used");
      continue;
    }
    std::vector<float> v(p.nums.begin(), p.nums.end());
    if (d.elementComponents() == 3) {
      // From the RIB's doubles: a light's "from" far from the origin keeps
      // its precision in camera space. Each element of an array alike.
      for (size_t e = 0; e + 2 < v.size(); e += 3) {
        const V3d x(p.nums[e], p.nums[e + 1], p.nums[e + 2]);
        V3f c = toFloat(x);
        if (d.type == PType::Point) c = toFloat(xformPointD(toCamera, x));
        else if (d.type == PType::Vector) c = toFloat(xformVectorD(toCamera, x));
        else if (d.type == PType::Normal) c = xformNormal(toCamera.inverse(), x);
        v[e] = c.x, v[e + 1] = c.y, v[e + 2] = c.z;
      }
    } else if (d.type == PType::Matrix) {
      // A matrix given in shader space, composed into camera space.
      for (size_t e = 0; e + 15 < v.size(); e += 16) {
        M44d m;
        for (int k = 0; k < 16; ++k) m[k / 4][k % 4] = p.nums[e + size_t(k)];
        const M44d c = m * toCamera;
        for (int k = 0; k < 16; ++k) v[e + size_t(k)] = float(c[k / 4][k % 4]);
      }
    }
    inst->values[size_t(idx)] = std::move(v);
    inst->given[size_t(idx)] = 1;
  }
  // PRMan's light conventions, from the parameters of those names.
  if (int c = desc.findParam("__category"); c >= 0 && desc.params[size_t(c)].type == PType::String)
    inst->category = inst->strings[size_t(c)];
  for (const char* nm : {"__nondiffuse", "__nonspecular"})
    if (int c = desc.findParam(nm); c >= 0 && desc.params[size_t(c)].type == PType::Float &&
                                    desc.params[size_t(c)].arrayLength == 0)
      (std::string(nm) == "__nondiffuse" ? inst->nondiffuse : inst->nonspecular) = inst->values[size_t(c)][0];
  return inst;
}

}  // namespace spangle
