#pragma once
/// \file
/// A RIB request as the parser hands it over (its name, location and
/// arguments, read positionally), and the table of handlers that turn each
/// request into a call of the Ri interface. Internal to io/rib_parser.cpp
/// and io/rib_requests.cpp.

#include "core/error.h"
#include "io/ri.h"

#include <functional>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

namespace spangle::rib_detail {

struct Request;

struct Arg {
  enum Kind { Num, Str, NumArr, StrArr } kind = Num;
  double num = 0;                  ///< a Num
  std::string str;                 ///< a Str
  std::vector<double> nums;        ///< a NumArr (or, with ints, what follows them)
  std::vector<int> ints;           ///< a NumArr of integers only, as read (nums empty then)
  std::vector<std::string> strs;   ///< a StrArr
  size_t count() const { return ints.empty() ? nums.size() : ints.size(); }
  double element(size_t i) const { return ints.empty() ? nums[i] : double(ints[i]); }
  /// The array as doubles (ints converted, the same values).
  std::vector<double> takeDoubles() {
    if (ints.empty()) return std::move(nums);
    std::vector<double> d(ints.begin(), ints.end());
    std::vector<int>().swap(ints);
    return d;
  }
  int line = 0, column = 0;  ///< where it starts in its request's file
};

inline const char* argKindName(Arg::Kind k) {
  switch (k) {
    case Arg::Num: return "a number";
    case Arg::Str: return "a string";
    case Arg::NumArr: return "a number array";
    case Arg::StrArr: return "a string array";
  }
  return "?";
}

using Handler = std::function<void(Request&, Ri&)>;

/// What the parser knows of a request's name, looked up once as it is read.
struct RequestInfo {
  /// The requests the parser executes itself.
  enum Own { None, ObjectBegin, ObjectEnd, ObjectInstance, ReadArchive, Procedural, Version, ArchiveBegin, ArchiveEnd };
  Own own = None;
  const Handler* handler = nullptr;  ///< null: the parser's own or unsupported
  int instanceKind = 0;              ///< see RibParser::instanceKind
  /// False for a request that may change what later archives and instances
  /// are read with beyond the attributes and transform (a light, a
  /// declaration, an object, ...): the builder's shared snapshot is retaken.
  bool stateLocal = false;
  bool known = false;                ///< rendered, or the parser's own (not unsupported or unknown)
};
/// Null for a name spangle does not know.
const RequestInfo* requestInfo(const std::string& name);

/// One request with its arguments, read positionally.
struct Request {
  std::string name;
  const RequestInfo* info = nullptr;  ///< requestInfo(name)
  const Request* origin = nullptr;    ///< the object's request this is a copy of (replayed), or null
  FileLoc loc;
  std::vector<Arg> args;
  size_t pos = 0, sub = 0;  // next argument, and next element within an array
  const Ri* ri = nullptr;

  [[noreturn]] void fail(const FileLoc& at, const std::string& msg) const { throw SceneError(at, name + ": " + msg); }
  /// Where an argument starts (its request's file: an argument does not
  /// copy the file's name).
  FileLoc at(const Arg& a) const { return FileLoc{loc.file, a.line, a.column}; }
  FileLoc hereLoc() const { return pos < args.size() ? at(args[pos]) : loc; }

  /// The next number; arrays of numbers are read element by element.
  double num() {
    if (pos >= args.size()) fail(loc, "too few arguments");
    Arg& a = args[pos];
    if (a.kind == Arg::Num) {
      ++pos;
      return a.num;
    }
    if (a.kind == Arg::NumArr && sub < a.count()) {
      double v = a.element(sub++);
      if (sub == a.count()) ++pos, sub = 0;
      return v;
    }
    fail(at(a), std::string("expected a number, got ") + argKindName(a.kind));
  }
  int integer() {
    const FileLoc where = hereLoc();
    double v = num();
    if (v != std::floor(v) || std::abs(v) > 2e9) fail(where, "expected an integer");
    return int(v);
  }
  void nums(double* out, int n) {
    for (int i = 0; i < n; ++i) out[i] = num();
  }
  std::string str() {
    if (pos >= args.size()) fail(loc, "too few arguments: expected a string");
    Arg& a = args[pos];
    if (sub != 0) fail(at(a), "expected a string");
    if (a.kind == Arg::Str) return ++pos, a.str;
    if (a.kind == Arg::StrArr && a.strs.size() == 1) return ++pos, a.strs[0];
    fail(at(a), std::string("expected a string, got ") + argKindName(a.kind));
  }
  /// A light handle: a number or a string.
  std::string handle() {
    if (pos < args.size() && (args[pos].kind == Arg::Num) && sub == 0) {
      double v = num();
      std::ostringstream s;
      s << v;
      return s.str();
    }
    return str();
  }
  std::vector<int> intArray(size_t maxLen = size_t(1) << 26) {
    if (pos >= args.size()) fail(loc, "too few arguments: expected an integer array");
    Arg& a = args[pos];
    if (sub != 0 || (a.kind != Arg::NumArr && a.kind != Arg::Num))
      fail(at(a), std::string("expected an integer array, got ") + argKindName(a.kind));
    if (a.kind == Arg::Num) a.nums.assign(1, a.num);
    if (a.count() > maxLen) fail(at(a), "array too long");
    if (!a.ints.empty()) return ++pos, std::move(a.ints);  // read as integers: moved, not converted
    std::vector<int> out;
    out.reserve(a.nums.size());
    for (double v : a.nums) {
      if (v != std::floor(v) || std::abs(v) > 2e9) fail(at(a), "expected integers in the array");
      out.push_back(int(v));
    }
    std::vector<double>().swap(a.nums);  // read once: its memory back now (a mesh's indices)
    ++pos;
    return out;
  }
  /// A number array (or a single number).
  std::vector<double> numArray(size_t maxLen = size_t(1) << 26) {
    if (pos >= args.size()) fail(loc, "too few arguments: expected a number array");
    Arg& a = args[pos];
    if (sub != 0 || (a.kind != Arg::NumArr && a.kind != Arg::Num))
      fail(at(a), std::string("expected a number array, got ") + argKindName(a.kind));
    if (a.kind == Arg::Num) a.nums.assign(1, a.num);
    if (a.count() > maxLen) fail(at(a), "array too long");
    ++pos;
    return a.takeDoubles();  // read once
  }
  /// Whether the next argument is an array of strings (not a parameter name).
  bool nextIsStringArray() const { return pos < args.size() && sub == 0 && args[pos].kind == Arg::StrArr; }
  /// Whether the next argument is an array (of anything, or empty).
  bool nextIsArray() const {
    return pos < args.size() && sub == 0 && (args[pos].kind == Arg::StrArr || args[pos].kind == Arg::NumArr);
  }
  /// A string array; an empty [] reads as one.
  std::vector<std::string> strArray() {
    if (nextIsArray() && args[pos].kind == Arg::NumArr && args[pos].count() == 0) return ++pos, std::vector<std::string>{};
    if (!nextIsStringArray()) fail(hereLoc(), "expected a string array");
    return args[pos++].strs;
  }
  /// A basis: a name (bezier, b-spline, ...) or 16 numbers.
  PatchBasis basis() {
    PatchBasis b;
    const FileLoc where = hereLoc();
    if (pos < args.size() && (args[pos].kind == Arg::Str || args[pos].kind == Arg::StrArr)) {
      std::string n = str();
      if (!basisFromName(n, b)) fail(where, "unknown basis \"" + n + "\" (bezier, b-spline, catmull-rom, hermite, power)");
      return b;
    }
    std::vector<double> m = numArray();
    if (m.size() != 16) fail(where, "a basis matrix needs 16 numbers, got " + std::to_string(m.size()));
    std::copy(m.begin(), m.end(), b.m);
    return b;
  }
  /// The rest: "name" value pairs. Arguments are read once: arrays are
  /// moved out of the request, not copied.
  ParamList params() {
    ParamList pl;
    if (sub != 0) fail(at(args[pos]), "unexpected extra numbers");
    while (pos < args.size()) {
      Arg& a = args[pos];
      if (a.kind != Arg::Str) fail(at(a), std::string("expected a parameter name, got ") + argKindName(a.kind));
      if (pos + 1 >= args.size()) fail(at(a), "parameter \"" + a.str + "\" has no value");
      Arg& v = args[pos + 1];
      Param p;
      p.loc = at(a);
      // An inline declaration ("uniform float Ks") has at least two words.
      const bool oneWord = a.str.find_first_of(" \t\n\r") == std::string::npos;
      auto inl = oneWord ? std::nullopt : parseDeclaration(a.str);
      if (inl && !inl->name.empty()) {
        p.name = inl->name;
        p.decl = inl->decl;
      } else {
        p.name = a.str;
        if (const TypeDecl* d = ri->declaration(p.name)) p.decl = *d;
      }
      bool isStr = v.kind == Arg::Str || v.kind == Arg::StrArr;
      if (p.decl && p.decl->isString() != isStr)
        fail(at(v), "parameter \"" + p.name + "\" is declared " + typeName(p.decl->type) + " but has " +
                        argKindName(v.kind));
      // Read once: the values move (a mesh's points are not copied).
      if (v.kind == Arg::Str) p.strs.push_back(std::move(v.str));
      else if (v.kind == Arg::Num) p.nums.assign(1, v.num);
      else if (isStr) p.strs = std::move(v.strs);
      else p.nums = v.takeDoubles();
      pl.items().push_back(std::move(p));
      pos += 2;
    }
    return pl;
  }
  void end() {
    if (pos < args.size()) fail(at(args[pos]), "unexpected extra arguments");
  }
};

/// Every request spangle renders, by name.
const std::unordered_map<std::string, Handler>& handlers();
/// Requests spangle knows but does not render yet: a warning, then skipped.
const std::unordered_set<std::string>& unsupported();

}  // namespace spangle::rib_detail
