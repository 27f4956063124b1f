// sdk_reference: writes the shader SDK's reference page (docs/sdk.md) from
// its headers: every function of <spangle/rsl.hpp> (namespace rsl), the free
// functions of <spangle/sdk.hpp> and the public methods of its Shading, each
// with its declarations, its comment and one example. An example is a block
// of tests/test_sdk.cpp marked `// example: NAME` ... `// end` (compiled and
// checked by that test), else the first line of the given shader sources
// that calls it (sh.NAME( for Shading's methods). A function with neither is
// an error (exit 1, naming it), so the page cannot fall behind the headers.
//
//   sdk_reference INCLUDE_DIR EXAMPLES.cpp [SOURCES...] > docs/sdk.md
#include <cctype>
#include <cstdio>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

namespace {

struct Entry {
  std::string key;   // rsl::mix, sh.Du, unitNoise
  std::string kind;  // "rsl", "Shading", "free"
  std::vector<std::string> decls;
  std::string doc;
};

std::vector<std::string> lines(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> out;
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

std::string trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t");
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(" \t");
  return s.substr(a, b - a + 1);
}

/// The name a declaration declares ("inline float mix(float a, ..." -> mix), or "".
std::string declName(const std::string& decl) {
  static const std::regex fn(R"(([A-Za-z_][A-Za-z0-9_]*)\s*\()");
  std::smatch m;
  if (!std::regex_search(decl, m, fn)) return "";
  const std::string n = m[1];
  if (n == "if" || n == "for" || n == "while" || n == "return" || n == "sizeof" || n == "static_cast") return "";
  return n;
}

/// The declaration without its body: up to "{" or ";" (one line).
std::string signature(std::string d) {
  d = trim(d);
  for (const char* p : {"inline ", "static "})
    if (d.rfind(p, 0) == 0) d = d.substr(std::string(p).size());
  const size_t brace = d.find(" {");
  if (brace != std::string::npos) d = d.substr(0, brace);
  if (!d.empty() && d.back() == ';') d.pop_back();
  if (!d.empty() && d.back() == '{') d.pop_back();
  return trim(d);
}

void add(std::map<std::string, Entry>& all, std::vector<std::string>& order, const std::string& key,
         const std::string& kind, const std::string& decl, const std::string& doc) {
  auto it = all.find(key);
  if (it == all.end()) {
    order.push_back(key);
    it = all.emplace(key, Entry{key, kind, {}, ""}).first;
  }
  it->second.decls.push_back(signature(decl));
  if (!doc.empty() && it->second.doc.find(doc) == std::string::npos)
    it->second.doc += (it->second.doc.empty() ? "" : " ") + doc;
}

/// rsl.hpp: inline functions of namespace rsl outside detail.
void readRsl(const std::string& path, std::map<std::string, Entry>& all, std::vector<std::string>& order) {
  bool inRsl = false, inDetail = false;
  std::string doc;
  for (const std::string& l : lines(path)) {
    if (l.rfind("namespace rsl {", 0) == 0) inRsl = true;
    if (l.rfind("}  // namespace rsl", 0) == 0) inRsl = false;
    if (l.rfind("namespace detail {", 0) == 0) inDetail = true;
    if (l.rfind("}  // namespace detail", 0) == 0) inDetail = false;
    const std::string t = trim(l);
    if (t.rfind("///", 0) == 0) {
      doc += (doc.empty() ? "" : " ") + trim(t.substr(3));
      continue;
    }
    if (inRsl && !inDetail && l.rfind("inline ", 0) == 0) {
      const std::string n = declName(l);
      if (!n.empty()) add(all, order, "rsl::" + n, "rsl", l, doc);
    }
    if (t.rfind("template", 0) != 0) doc.clear();
  }
}

/// sdk.hpp: free inline functions of the namespace and Shading's public methods.
void readSdk(const std::string& path, std::map<std::string, Entry>& all, std::vector<std::string>& order) {
  bool inShading = false, isPublic = false, inOther = false;
  std::string doc;
  int depth = 0;  // braces inside a Shading method's body
  for (const std::string& l : lines(path)) {
    const std::string t = trim(l);
    if (l.rfind("class Shading", 0) == 0) {
      inShading = true;
      isPublic = false;
      continue;
    }
    if ((l.rfind("class ", 0) == 0 || l.rfind("struct ", 0) == 0) && l.find(';') == std::string::npos) inOther = true;
    if (l.rfind("};", 0) == 0) inShading = inOther = false;
    if (inShading && (t == "public:" || t == "private:" || t == "protected:")) {
      isPublic = t == "public:";
      continue;
    }
    if (t.rfind("///", 0) == 0) {
      doc += (doc.empty() ? "" : " ") + trim(t.substr(3));
      continue;
    }
    if (inShading && isPublic) {
      // A method: at the class's indentation (two spaces), outside a body.
      if (depth == 0 && l.rfind("  ", 0) == 0 && l[2] != ' ' && l.find('(') != std::string::npos &&
          t.rfind("//", 0) != 0 && t.rfind("template", 0) != 0 && t.rfind("explicit", 0) != 0 &&
          t.rfind("~", 0) != 0 && t.find("operator") == std::string::npos && t.rfind("Shading(", 0) != 0) {
        const std::string n = declName(t);
        if (!n.empty()) add(all, order, "sh." + n, "Shading", t, doc);
      }
      for (char c : l) depth += c == '{' ? 1 : c == '}' ? -1 : 0;
      if (depth < 0) depth = 0;
    } else if (!inShading && !inOther && l.rfind("inline ", 0) == 0 && l.find("namespace") == std::string::npos) {
      const std::string n = declName(l);
      if (!n.empty() && n != "as") add(all, order, n, "free", l, doc);
    } else if (!inShading && !inOther && l.rfind("[[deprecated", 0) == 0) {
      doc.clear();
      continue;
    }
    if (t.rfind("template", 0) != 0) doc.clear();
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: sdk_reference INCLUDE_DIR EXAMPLES.cpp [SOURCES...]\n");
    return 2;
  }
  const std::string inc = argv[1];
  std::map<std::string, Entry> all;
  std::vector<std::string> order;
  readRsl(inc + "/spangle/rsl.hpp", all, order);
  readSdk(inc + "/spangle/sdk.hpp", all, order);
  // Examples: marked blocks of the test, else a call in the sources.
  std::map<std::string, std::string> examples;
  {
    std::string key, block;
    for (const std::string& l : lines(argv[2])) {
      const std::string t = trim(l);
      if (t.rfind("// example: ", 0) == 0) {
        key = trim(t.substr(12));
        block.clear();
      } else if (t == "// end" && !key.empty()) {
        std::istringstream ks(key);
        for (std::string k; ks >> k;) examples[k] = block;
        key.clear();
      } else if (!key.empty()) {
        block += t + "\n";
      }
    }
  }
  for (int a = 3; a < argc; ++a) {
    for (const std::string& l : lines(argv[a]))
      for (const std::string& k : order) {
        if (examples.count(k)) continue;
        const Entry& e = all[k];
        const std::string call = e.kind == "Shading" ? k + "(" : e.kind == "rsl" ? k + "(" : k + "(";
        const size_t at = l.find(call);
        if (at == std::string::npos) continue;
        // Whole names only (sh.f( is not sh.ff( ...).
        if (e.kind == "free" && at > 0 && (std::isalnum(static_cast<unsigned char>(l[at - 1])) || l[at - 1] == '_'))
          continue;
        std::string src = argv[a];
        const size_t slash = src.rfind("/plugins/");
        if (slash != std::string::npos) src = src.substr(slash + 1);
        examples[k] = trim(l) + "   // " + src + "\n";
      }
  }
  std::vector<std::string> missing;
  for (const std::string& k : order)
    if (!examples.count(k)) missing.push_back(k);
  if (!missing.empty()) {
    std::fprintf(stderr, "sdk_reference: no example for:");
    for (const std::string& k : missing) std::fprintf(stderr, " %s", k.c_str());
    std::fprintf(stderr, "\n(add a `// example: NAME` block to tests/test_sdk.cpp)\n");
    return 1;
  }
  std::printf(
      "# The shader SDK: reference\n\n"
      "Generated from `plugins/include/spangle/rsl.hpp` and `sdk.hpp` by `tests/sdk_reference.cpp` (the test\n"
      "`Sdk.ReferenceIsCurrent` fails when this page is out of date; regenerate with\n"
      "`build/tests/sdk_reference plugins/include tests/test_sdk.cpp plugins/examples/toon/toon.cpp\n"
      "plugins/stdlib/*.cpp > docs/sdk.md`). Each example is compiled: those from `tests/test_sdk.cpp` are checked\n"
      "there, the others are lines of the shaders that ship (the file is named).\n\n"
      "`#include <spangle/rsl.hpp>` (which includes `sdk.hpp`) and `using namespace spangle::sdk;`. `sh` is the\n"
      "grid's `Shading sh(g);`, `i` a point of it.\n");
  const char* titles[][2] = {{"rsl", "RSL's library (`rsl::`): the functions compiled RSL calls"},
                             {"free", "Free functions of `spangle::sdk`"},
                             {"Shading", "The grid: `Shading`'s methods"}};
  for (auto& [kind, title] : titles) {
    std::printf("\n## %s\n", title);
    for (const std::string& k : order) {
      const Entry& e = all[k];
      if (e.kind != kind) continue;
      std::printf("\n### `%s`\n\n```cpp\n", k.c_str());
      for (const std::string& d : e.decls) std::printf("%s\n", d.c_str());
      std::printf("```\n\n");
      if (!e.doc.empty()) std::printf("%s\n\n", e.doc.c_str());
      std::printf("Example:\n\n```cpp\n%s```\n", examples[k].c_str());
    }
  }
  return 0;
}
