#include "rsl/shaders.h"

#include "rsl/compiler.h"
#include "rsl/vm.h"
#include "spangle_version.h"

#include <spangle/plugin.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <sys/stat.h>
#include <unistd.h>

namespace spangle::rsl {

namespace fs = std::filesystem;

namespace {

/// A compiled shader as a plugin: its program and the ABI descriptor
/// (names, parameters) pointing at it. Never moved once made.
struct Compiled {
  Program prog;
  SpPluginDesc abi{};
  std::vector<SpParamDecl> decls;
  std::vector<std::vector<float>> defData;
  std::vector<std::vector<const char*>> defStrs;
  PluginDesc desc;
};

int shade(SpGlobals* g) { return Machine::run(*static_cast<const Program*>(g->userdata), g); }

int spType(Base b) {
  switch (b) {
    case Base::Float: return SP_TYPE_FLOAT;
    case Base::String: return SP_TYPE_STRING;
    case Base::Color: return SP_TYPE_COLOR;
    case Base::Point: return SP_TYPE_POINT;
    case Base::Vector: return SP_TYPE_VECTOR;
    case Base::Normal: return SP_TYPE_NORMAL;
    case Base::Matrix: return SP_TYPE_MATRIX;
    default: return SP_TYPE_FLOAT;
  }
}

int spKind(ShaderKind k) {
  switch (k) {
    case ShaderKind::Surface: return SP_KIND_SURFACE;
    case ShaderKind::Displacement: return SP_KIND_DISPLACEMENT;
    case ShaderKind::Light: return SP_KIND_LIGHT;
    case ShaderKind::Volume: return SP_KIND_VOLUME;
    case ShaderKind::Imager: return SP_KIND_IMAGER;
    default: return SP_KIND_SURFACE;
  }
}

struct Registry {
  std::mutex mu;
  CompileStats stats;
  std::deque<Compiled> all;
  std::map<std::string, Loaded> byKey;  // a source's content key, or a .spsl path and time
};
Registry& registry() {
  static Registry r;
  return r;
}

/// Makes a program a plugin (under the registry's lock).
Compiled& publish(Program p, const std::string& source) {
  Registry& r = registry();
  r.all.emplace_back();
  Compiled& c = r.all.back();
  c.prog = std::move(p);
  const Program& P = c.prog;
  c.decls.resize(P.params.size());
  c.defData.resize(P.params.size());
  c.defStrs.resize(P.params.size());
  for (size_t k = 0; k < P.params.size(); ++k) {
    const ParamInfo& pi = P.params[k];
    SpParamDecl& d = c.decls[k];
    d.name = pi.name.c_str();
    d.type = spType(pi.type.base);
    d.storage = pi.varying ? SP_STORAGE_VARYING : SP_STORAGE_UNIFORM;
    d.is_output = pi.output;
    d.array_length = std::max(0, pi.type.array);
    const size_t n = size_t(components(pi.type.base) * std::max(1, pi.type.array));
    std::vector<float> def = pi.constDefault;
    if (pi.type.base == Base::String) def.clear();
    else def.resize(n, 0.f);
    c.defData[k] = def;
    for (size_t j = 0; j < 3 && j < def.size(); ++j) d.def[j] = def[j];
    if (pi.type.base != Base::String && !def.empty()) d.def_data = c.defData[k].data();
    if (pi.type.base == Base::String) {
      d.def_string = pi.stringDefault.empty() ? "" : pi.stringDefault[0].c_str();
      for (auto& s : pi.stringDefault) c.defStrs[k].push_back(s.c_str());
      if (!c.defStrs[k].empty()) d.def_strings = c.defStrs[k].data();
    }
  }
  c.abi.kind = spKind(P.kind);
  c.abi.name = P.name.c_str();
  c.abi.description = "compiled from RSL";
  c.abi.nparams = int(c.decls.size());
  c.abi.params = c.decls.data();
  c.abi.shade = &shade;
  c.abi.userdata = &c.prog;
  const std::string err = descFromAbi(c.abi, source, c.desc);
  if (!err.empty()) throw SceneError(FileLoc{source, 0, 0}, "compiled shader: " + err);
  return c;
}

std::string readAll(const std::string& path, bool* ok = nullptr) {
  std::ifstream in(path, std::ios::binary);
  if (ok) *ok = bool(in);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string hex(uint64_t h) {
  char b[17];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(h));
  return b;
}
uint64_t fnv(const std::string& s, uint64_t h = 1469598103934665603ull) {
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

std::string cacheDirectory(const ShaderSearch& s) {
  if (!s.cacheDir.empty()) return s.cacheDir;
  if (const char* e = std::getenv("SPANGLE_SHADER_CACHE"); e && *e) return e;
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) return (fs::path(x) / "spangle/shaders").string();
  if (const char* h = std::getenv("HOME"); h && *h) return (fs::path(h) / ".cache/spangle/shaders").string();
  return (fs::temp_directory_path() / ("spangle-shaders-" + std::to_string(geteuid()))).string();
}

/// Owned by this user and writable by nobody else (a cache entry or its folder).
bool trusted(const fs::path& p, bool dir) {
  struct stat st {};
  if (lstat(p.c_str(), &st) != 0) return false;
  if (dir ? !S_ISDIR(st.st_mode) : !S_ISREG(st.st_mode)) return false;
  return st.st_uid == geteuid() && !(st.st_mode & (S_IWGRP | S_IWOTH));
}

/// A cache entry: the programs, and the files they were compiled from with
/// a hash of each (an include that changed makes the entry stale).
struct Entry {
  std::vector<std::pair<std::string, uint64_t>> files;
  std::vector<Program> programs;
};

std::string serializeEntry(const Entry& e) {
  std::string out = "SPSLCACHE1\n";
  out += std::to_string(e.files.size()) + "\n";
  for (auto& [f, h] : e.files) out += hex(h) + " " + std::to_string(f.size()) + " " + f + "\n";
  for (const Program& p : e.programs) {
    const std::string b = p.serialize();
    out += std::to_string(b.size()) + "\n" + b;
  }
  return out;
}

bool parseEntry(const std::string& s, Entry& e) {
  std::istringstream in(s);
  std::string magic;
  std::getline(in, magic);
  if (magic != "SPSLCACHE1") return false;
  size_t nf = 0;
  if (!(in >> nf) || nf > 10000) return false;
  in.get();
  for (size_t k = 0; k < nf; ++k) {
    std::string h;
    size_t len = 0;
    if (!(in >> h >> len) || len > 4096) return false;
    in.get();
    std::string f(len, '\0');
    in.read(f.data(), std::streamsize(len));
    in.get();
    if (!in) return false;
    e.files.emplace_back(f, std::strtoull(h.c_str(), nullptr, 16));
  }
  while (in.peek() != EOF) {
    size_t len = 0;
    if (!(in >> len) || len > (size_t(64) << 20)) return false;
    in.get();
    std::string b(len, '\0');
    in.read(b.data(), std::streamsize(len));
    if (!in) return false;
    Program p;
    if (!p.deserialize(b)) return false;
    e.programs.push_back(std::move(p));
  }
  return !e.programs.empty();
}

std::string optionsKey(const ShaderSearch& s) {
  std::string k = "v" + std::to_string(kProgramVersion) + "|" + kVersion + "|";
  for (auto& [n, v] : s.pp.defines) k += "D" + n + "=" + v + "|";
  for (auto& d : s.pp.includeDirs) k += "I" + fs::absolute(d).lexically_normal().string() + "|";
  return k;
}

}  // namespace

CompileStats compileStats() {
  Registry& r = registry();
  std::lock_guard<std::mutex> lock(r.mu);
  return r.stats;
}

PluginKind pluginKind(ShaderKind k) {
  switch (k) {
    case ShaderKind::Displacement: return PluginKind::Displacement;
    case ShaderKind::Light: return PluginKind::Light;
    case ShaderKind::Volume: return PluginKind::Volume;
    case ShaderKind::Imager: return PluginKind::Imager;
    default: return PluginKind::Surface;
  }
}

std::vector<std::string> environmentShaderPath() {
  std::vector<std::string> out;
  if (const char* e = std::getenv("SPANGLE_SHADER_PATH")) {
    std::stringstream ss(e);
    for (std::string d; std::getline(ss, d, ':');)
      if (!d.empty()) out.push_back(d);
  }
  return out;
}

Loaded loadSource(const std::string& pathIn, const ShaderSearch& search) {
  const std::string path = fs::absolute(pathIn).lexically_normal().string();
  bool ok = false;
  const std::string text = readAll(path, &ok);
  if (!ok) throw SceneError(FileLoc{path, 0, 0}, "cannot read shader source " + path);
  // Known by content: the source, the options, the compiler.
  const std::string key = hex(fnv(text, fnv(optionsKey(search)))) + "|" + path;
  Registry& reg = registry();
  {
    std::lock_guard<std::mutex> lock(reg.mu);
    if (auto it = reg.byKey.find(key); it != reg.byKey.end()) return it->second;
  }
  const fs::path dir = search.cache ? fs::path(cacheDirectory(search)) : fs::path();
  const fs::path entryPath = search.cache ? dir / (fs::path(path).stem().string() + "-" + key.substr(0, 16) + ".spslc")
                                          : fs::path();
  Loaded out;
  std::vector<Program> programs;
  // 1. The cache: this user's, private, whole, and its includes unchanged.
  if (search.cache && trusted(dir, true) && trusted(entryPath, false)) {
    Entry e;
    if (parseEntry(readAll(entryPath.string()), e)) {
      bool fresh = true;
      for (auto& [f, h] : e.files) {
        bool readable = false;
        const std::string content = readAll(f, &readable);
        fresh &= readable && fnv(content) == h;
      }
      if (fresh) programs = std::move(e.programs), out.fromCache = true;
    }
  }
  // 2. Else compile, and keep it for the next run.
  if (!out.fromCache) {
    const auto t0 = std::chrono::steady_clock::now();
    CompileResult r = compileFile(path, search.pp);
    out.compileSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    programs = std::move(r.shaders);
    if (search.cache) {
      Entry e;
      for (const std::string& f : r.files) e.files.emplace_back(fs::absolute(f).lexically_normal().string(), fnv(readAll(f)));
      e.programs = programs;
      std::error_code ec;
      if (!fs::exists(dir, ec)) {
        fs::create_directories(dir, ec);
        ::chmod(dir.c_str(), 0700);
      }
      if (trusted(dir, true)) {
        // Written whole under a temporary name, then renamed: a reader
        // never sees half an entry (and checks the programs' hashes anyway).
        const fs::path tmp = dir / ("." + entryPath.filename().string() + "." + std::to_string(getpid()) + ".tmp");
        {
          std::ofstream o(tmp, std::ios::binary);
          o << serializeEntry(e);
          o.flush();
          if (!o) fs::remove(tmp, ec);
        }
        if (fs::exists(tmp, ec)) {
          ::chmod(tmp.c_str(), 0644);
          fs::rename(tmp, entryPath, ec);
          if (ec) fs::remove(tmp, ec);
        }
      }
    }
  }
  std::lock_guard<std::mutex> lock(reg.mu);
  if (auto it = reg.byKey.find(key); it != reg.byKey.end()) return it->second;  // another thread was first
  if (out.fromCache) ++reg.stats.cached;
  else ++reg.stats.compiled, reg.stats.seconds += out.compileSeconds;
  for (Program& p : programs) {
    Compiled& c = publish(std::move(p), path);
    out.descs.push_back(&c.desc);
    out.programs.push_back(&c.prog);
  }
  reg.byKey[key] = out;
  return out;
}

Loaded loadCompiled(const std::string& pathIn) {
  const std::string path = fs::absolute(pathIn).lexically_normal().string();
  bool ok = false;
  const std::string bytes = readAll(path, &ok);
  if (!ok) throw SceneError(FileLoc{path, 0, 0}, "cannot read compiled shader " + path);
  const std::string key = "spsl|" + hex(fnv(bytes)) + "|" + path;
  Registry& reg = registry();
  std::lock_guard<std::mutex> lock(reg.mu);
  if (auto it = reg.byKey.find(key); it != reg.byKey.end()) return it->second;
  Program p;
  if (!p.deserialize(bytes))
    throw SceneError(FileLoc{path, 0, 0}, "not a compiled shader of this spangle (or damaged): " + path +
                                              "; compile its .sl again with spangle shader");
  Loaded out;
  Compiled& c = publish(std::move(p), path);
  out.descs.push_back(&c.desc);
  out.programs.push_back(&c.prog);
  out.fromCache = true;
  reg.byKey[key] = out;
  return out;
}

const PluginDesc* findShader(const std::string& name, PluginKind kind, const ShaderSearch& search,
                             std::string* searched) {
  std::string list;
  for (size_t k = 0; k < search.dirs.size(); ++k) {
    const std::string& d = search.dirs[k];
    const bool compiled = k < search.compiledAllowed.size() && search.compiledAllowed[k];
    for (const char* ext : {".sl", ".spsl"}) {
      if (!compiled && std::string(ext) == ".spsl") continue;
      const fs::path p = fs::path(d.empty() ? "." : d) / (name + ext);
      std::error_code ec;
      list += (list.empty() ? "" : ", ") + p.lexically_normal().string();
      if (!fs::is_regular_file(p, ec)) continue;
      const Loaded l = std::string(ext) == ".sl" ? loadSource(p.string(), search) : loadCompiled(p.string());
      for (const PluginDesc* desc : l.descs)
        if (desc->name == name && desc->kind == kind) return desc;
      // The file of that name holds another shader (or kind): said.
      std::string have;
      for (const PluginDesc* desc : l.descs) have += (have.empty() ? "" : ", ") + std::string(kindName(desc->kind)) + " " + desc->name;
      throw SceneError(FileLoc{p.string(), 0, 0}, p.string() + " defines " + have + ", not the " + kindName(kind) +
                                                     " shader \"" + name + "\"");
    }
  }
  if (searched) *searched = list;
  return nullptr;
}

std::string describe(const Program& p) {
  std::string s = std::string(shaderKindName(p.kind)) + " \"" + p.name + "\"\n";
  for (const ParamInfo& pi : p.params) {
    s += "    \"" + pi.name + "\" \"" + (pi.output ? "output " : "") + (pi.varying ? "varying " : "uniform ") +
         pi.type.str() + "\"\n\t\tDefault value: ";
    if (pi.type.base == Base::String) {
      s += pi.stringDefault.empty() ? "\"\"" : "\"" + escapeForMessage(pi.stringDefault[0]) + "\"";
    } else if (pi.computedDefault || pi.constDefault.empty()) {
      s += "(computed when the shader runs)";
    } else {
      std::ostringstream o;
      if (pi.constDefault.size() > 1) o << "[";
      for (size_t k = 0; k < pi.constDefault.size(); ++k) o << (k ? " " : "") << pi.constDefault[k];
      if (pi.constDefault.size() > 1) o << "]";
      s += o.str();
    }
    s += "\n";
  }
  return s;
}

}  // namespace spangle::rsl
