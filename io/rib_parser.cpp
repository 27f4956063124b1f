#include "io/rib_parser.h"
#include "io/rib_conditions.h"

#include "io/rib_lexer.h"
#include "io/rib_requests.h"

#include "core/checkpoint.h"

#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cerrno>
#include <csignal>
#include <poll.h>
#include <pthread.h>
#include <unistd.h>
#include <sys/wait.h>
#include <cstring>
#include <cstdint>
#include <mutex>
#include <memory>
#include <map>
#include <atomic>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

namespace spangle {


namespace rib_detail {
void lexRequests(RibInput& src, const std::string& name, Ri* ri, const std::function<void(Request&)>& onRequest);
}

using namespace rib_detail;

void RibParser::parseFile(const std::string& path) {
  const auto in = openRibFile(path, "scene file");
  // Standard input is named so in messages; what it reads is found from
  // the working folder.
  const std::string name = path == "-" ? "<stdin>" : path;
  lexRequests(*in, name, &ri_, [&](Request& req) { execute(req, name, 0); });
  checkClosed(name);
  ri_.finish();
}

void RibParser::parseArchive(const std::string& path) { parseCached(path, 1); }

void RibParser::parseString(std::string_view src, const std::string& name) {
  parse(src, name, 0);
  checkClosed(name);
  ri_.finish();
}

void RibParser::checkClosed(const std::string& name) const {
  if (inObject_) throw SceneError(FileLoc{name, 0, 0}, "end of input inside ObjectBegin \"" + recording_ + "\" (missing ObjectEnd)");
  if (archiveDepth_ > 0)
    throw SceneError(FileLoc{name, 0, 0}, "end of input inside ArchiveBegin \"" + archiveName_ + "\" (missing ArchiveEnd)");
  if (!conds_.empty()) throw SceneError(conds_.back().loc, "IfBegin without IfEnd before the end of input");
}

namespace rib_detail {

/// Lexes a RIB text into its requests, handing each over as it is complete
/// (arguments up to the next request name).
void lexRequests(RibInput& src, const std::string& name, Ri* ri, const std::function<void(Request&)>& onRequest) {
  RibLexer lex(src, name);
  Token tok = lex.next();
  while (tok.kind != Token::End) {
    checkpoint("reading RIB");
    if (tok.kind != Token::Name) {
      if (tok.kind == Token::Bad)
        throw SceneError(lex.at(tok.loc), "malformed token \"" + tok.text + "\" where a request was expected");
      throw SceneError(lex.at(tok.loc), std::string("expected a request name, got ") + tokenKindName(tok.kind));
    }
    Request req;
    req.name = std::move(tok.text);
    req.loc = lex.at(tok.loc);
    req.ri = ri;
    req.info = requestInfo(req.name);
    const bool known = req.info && req.info->known;
    // Arguments up to the next request name.
    tok = lex.next();
    while (tok.kind != Token::Name && tok.kind != Token::End) {
      Arg a;
      a.line = tok.loc.line;
      a.column = tok.loc.column;
      if (tok.kind == Token::Number) {
        a.kind = Arg::Num;
        a.num = tok.num;
      } else if (tok.kind == Token::String) {
        a.kind = Arg::Str;
        a.str = std::move(tok.text);
      } else if (tok.kind == Token::LBracket) {
        a.kind = Arg::NumArr;
        bool any = false;
        for (;;) {
          if (!any || a.kind == Arg::NumArr) {
            lex.numbers(a.nums, &a.ints);  // a mesh's numbers at once, integers as integers
            any = any || a.count() > 0;
          }
          Token e = lex.next();
          if (e.kind == Token::RBracket) break;
          if (e.kind == Token::End) throw SceneError(req.at(a), "unterminated array");
          if (e.kind == Token::Number && (!any || a.kind == Arg::NumArr)) {
            if (!a.ints.empty()) a.nums = a.takeDoubles();
            a.nums.push_back(e.num);
          } else if (e.kind == Token::String && (!any || a.kind == Arg::StrArr)) {
            a.kind = Arg::StrArr;
            a.strs.push_back(std::move(e.text));
            if ((a.strs.size() & 0xffff) == 0xffff) checkpoint("reading RIB");
          } else if (e.kind == Token::Bad) {
            if (known) throw SceneError(lex.at(e.loc), "malformed number \"" + e.text + "\"");
          } else if (e.kind == Token::Number || e.kind == Token::String) {
            throw SceneError(lex.at(e.loc), "array mixes numbers and strings");
          } else if (e.kind == Token::Name) {
            throw SceneError(req.at(a), "unterminated array: no ']' before request \"" + e.text + "\" at " +
                                            std::to_string(e.loc.line) + ":" + std::to_string(e.loc.column));
          } else {
            throw SceneError(lex.at(e.loc), std::string("unexpected ") + tokenKindName(e.kind) + " inside an array");
          }
          any = true;
        }
      } else if (tok.kind == Token::RBracket) {
        throw SceneError(lex.at(tok.loc), "']' without '['");
      } else if (tok.kind == Token::Bad) {
        if (known) throw SceneError(lex.at(tok.loc), "malformed number \"" + tok.text + "\"");
        tok = lex.next();
        continue;
      }
      if (req.args.empty()) req.args.reserve(8);
      req.args.push_back(std::move(a));
      tok = lex.next();
    }
    onRequest(req);
  }
}

/// Archives read once per process: their requests, by path, size and time.
struct ArchiveCache {
  std::mutex mu;
  std::map<std::string, std::shared_ptr<const std::vector<Request>>> byKey;
  size_t bytes = 0;
};
constexpr size_t kArchiveCacheBytes = size_t(256) << 20;

/// About what a request takes in memory.
size_t requestBytes(const Request& r) {
  size_t n = sizeof(Request) + r.name.size() + r.loc.file.size();
  for (const Arg& a : r.args) {
    n += sizeof(Arg) + a.nums.size() * sizeof(double) + a.ints.size() * sizeof(int) + a.str.size();
    for (const std::string& s : a.strs) n += sizeof(std::string) + s.size();
  }
  return n;
}

ArchiveCache& archiveCache() {
  static ArchiveCache c;
  return c;
}
std::atomic<int> g_archivesLexed{0};

}  // namespace rib_detail

using namespace rib_detail;

int RibParser::archivesLexed() { return g_archivesLexed.load(); }

void RibParser::parse(std::string_view src, const std::string& name, int depth) {
  const auto in = ribText(src);
  lexRequests(*in, name, &ri_, [&](Request& req) { execute(req, name, depth); });
}

void RibParser::parseCached(const std::string& path, int depth) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  const auto mtime = fs::last_write_time(path, ec).time_since_epoch().count();
  const std::string key = path + "|" + std::to_string(size) + "|" + std::to_string(mtime);
  std::shared_ptr<const std::vector<Request>> reqs;
  ArchiveCache& cache = archiveCache();
  {
    std::lock_guard<std::mutex> lock(cache.mu);
    if (auto it = cache.byKey.find(key); it != cache.byKey.end()) reqs = it->second;
  }
  if (!reqs) {
    // Read as it is lexed; its requests are kept for the next frame or
    // instance that reads it while they fit in the cache (256 MB of
    // requests in all), else dropped as they are executed.
    const auto in = openRibFile(path, "archive");
    auto v = std::make_shared<std::vector<Request>>();
    size_t bytes = 0, budget = 0;
    {
      std::lock_guard<std::mutex> lock(cache.mu);
      budget = kArchiveCacheBytes - std::min(cache.bytes, kArchiveCacheBytes);
    }
    bool keep = budget > 0;
    lexRequests(*in, path, &ri_, [&](Request& r) {
      if (keep) {
        bytes += requestBytes(r);
        if (bytes > budget) keep = false, std::vector<Request>().swap(*v);
        else v->push_back(r);
      }
      r.ri = &ri_;
      execute(r, path, depth);
    });
    ++g_archivesLexed;
    if (keep) {
      std::lock_guard<std::mutex> lock(cache.mu);
      if (cache.bytes + bytes <= kArchiveCacheBytes && !cache.byKey.count(key)) {
        cache.bytes += bytes;
        cache.byKey[key] = v;
      }
    }
    return;
  }
  for (const Request& r : *reqs) {
    checkpoint("reading an archive");
    Request req = r;
    req.ri = &ri_;
    execute(req, path, depth);
  }
}

RibParser::RibParser(Ri& ri) : ri_(ri) {}
RibParser::~RibParser() = default;

void RibParser::runProgram(const Request& req, const std::vector<std::string>& args, const std::vector<double>& b,
                           int depth) {
  // RISpec's protocol: the program reads "detail data" lines on its
  // standard input and answers each with RIB on its standard output, ended
  // by a byte 0377. Run only where the user allows it: a scene from
  // elsewhere must not run programs.
  if (!ri_.runProgramAllowed()) {
    ri_.diag().warn("RunProgram not allowed", req.loc,
                    "Procedural \"RunProgram\" was not run: pass --allow-run-program to let the scene run programs");
    return;
  }
  if (args.empty() || b.size() != 6) throw SceneError(req.loc, "Procedural \"RunProgram\" needs [program data] and a bound");
  if (depth + 1 > kMaxArchiveDepth) throw SceneError(req.loc, "RunProgram nested too deep");
  std::vector<std::string> argv;
  {
    std::istringstream ss(args[0]);
    for (std::string w; ss >> w;) argv.push_back(w);
  }
  if (argv.empty()) throw SceneError(req.loc, "Procedural \"RunProgram\": no program named");
  int in[2], out[2];
  if (pipe(in) != 0 || pipe(out) != 0) throw SceneError(req.loc, "RunProgram: cannot make pipes");
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(in[0], 0), dup2(out[1], 1);
    close(in[0]), close(in[1]), close(out[0]), close(out[1]);
    std::vector<char*> a;
    for (auto& s : argv) a.push_back(const_cast<char*>(s.c_str()));
    a.push_back(nullptr);
    execvp(a[0], a.data());
    _exit(127);
  }
  close(in[0]), close(out[1]);
  // Whatever the program does (exit without reading, hang, write for
  // ever), spangle goes on: no SIGPIPE, no endless wait, no endless read.
  auto stop = [&](int sig) {
    if (sig) kill(pid, sig);
    close(in[1]), close(out[0]);
    int st = 0;
    waitpid(pid, &st, 0);
    return st;
  };
  char detail[64];
  std::snprintf(detail, sizeof detail, "%g ", ri_.detailOf(b.data()));
  const std::string line = detail + (args.size() > 1 ? args[1] : std::string()) + "\n";
  bool wrote;
  {
    sigset_t pipeSig, old;
    sigemptyset(&pipeSig);
    sigaddset(&pipeSig, SIGPIPE);
    pthread_sigmask(SIG_BLOCK, &pipeSig, &old);
    const ssize_t n = ::write(in[1], line.data(), line.size());
    wrote = n == ssize_t(line.size());
    if (n < 0 && errno == EPIPE) {
      const struct timespec zero {};
      sigtimedwait(&pipeSig, nullptr, &zero);  // the SIGPIPE it raised, taken here
    }
    pthread_sigmask(SIG_SETMASK, &old, nullptr);
  }
  std::string rib;
  bool answered = false;  // its answer ended with byte 0377
  char buf[65536];
  constexpr size_t kMaxOutput = size_t(1) << 30;
  for (;;) {
    struct pollfd pfd {out[0], POLLIN, 0};
    const int r = poll(&pfd, 1, 100);
    if (interruptRequested()) {
      stop(SIGKILL);
      throw Interrupted();
    }
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) continue;
    const ssize_t n = ::read(out[0], buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    const char* end = static_cast<const char*>(std::memchr(buf, '\377', size_t(n)));
    rib.append(buf, end ? size_t(end - buf) : size_t(n));
    if (end) {
      answered = true;
      break;
    }
    if (rib.size() > kMaxOutput) {
      stop(SIGKILL);
      throw SceneError(req.loc, "Procedural \"RunProgram\": \"" + args[0] + "\" wrote more than " +
                                    std::to_string(kMaxOutput >> 20) + " MB without ending its answer (byte 0377)");
    }
    checkpoint("reading RunProgram's output");
  }
  // The program sees the end of its input and exits; one that does not is
  // stopped after a second.
  close(in[1]), close(out[0]);
  int status = 0;
  for (int waited = 0;; waited += 10) {
    const pid_t w = waitpid(pid, &status, WNOHANG);
    if (w == pid || (w < 0 && errno != EINTR)) break;
    if (interruptRequested() || waited >= 1000) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      if (interruptRequested()) throw Interrupted();
      break;
    }
    usleep(10000);
  }
  const bool succeeded = WIFEXITED(status) && WEXITSTATUS(status) == 0;
  if (!answered && (!wrote || (rib.empty() && !succeeded)))
    throw SceneError(req.loc, "Procedural \"RunProgram\": \"" + args[0] + "\" failed (" +
                                  (!wrote ? std::string("it did not read its input; ") : std::string()) +
                                  (WIFEXITED(status) ? "exit status " + std::to_string(WEXITSTATUS(status))
                                                     : "killed by signal " + std::to_string(WTERMSIG(status))) +
                                  ")");
  ri_.AttributeBegin();
  parse(rib, "RunProgram \"" + argv[0] + "\"", depth + 1);
  ri_.AttributeEnd();
}

namespace {
/// Why a known request is ignored: those a REYES renderer without rays or
/// adaptive sampling has no use for say why; the rest are not done yet.
std::string unsupportedWhy(const std::string& name) {
  if (name == "PixelVariance")
    return " is ignored: spangle takes PixelSamples in every pixel (no adaptive sampling to stop early)";
  if (name == "Interior" || name == "Exterior")
    return " is ignored: volume shaders inside and outside surfaces are run along rays, which spangle does not "
           "trace (Atmosphere runs)";
  if (name == "Camera")
    return " is ignored: spangle renders from the one camera of the frame (a named camera is for other views "
           "and rays)";
  return " is not supported yet; ignored";
}

/// The file an archive request names: beside the file that names it, then
/// as given. A directory is not an archive; a missing one names every
/// place searched.
std::string findArchive(const std::string& file, const std::string& from, const FileLoc& loc, const std::string& who,
                        const std::vector<std::string>& searchPath, Diagnostics& diag) {
  namespace fs = std::filesystem;
  std::vector<fs::path> tried;
  const fs::path p(file);
  auto add = [&](const fs::path& c) {
    if (std::find_if(tried.begin(), tried.end(), [&](const fs::path& t) { return t.lexically_normal() == c.lexically_normal(); }) ==
        tried.end())
      tried.push_back(c);
  };
  if (p.is_relative()) add(fs::path(from).parent_path() / p);
  if (p.is_relative())
    for (const std::string& d : searchPath) add(fs::path(d) / p);
  add(p);
  std::string where;
  for (const fs::path& c : tried) {
    std::error_code ec;
    const fs::file_status st = fs::status(c, ec);
    if (fs::is_directory(st)) throw SceneError(loc, who + ": \"" + c.string() + "\" is a directory, not a RIB file");
    if (fs::exists(st)) {
      std::error_code aec;
      diag.info("archive \"" + file + "\": " + fs::absolute(c, aec).lexically_normal().string());
      return c.lexically_normal().string();
    }
    where += (where.empty() ? "" : ", ") + c.string();
  }
  throw SceneError(loc, who + ": cannot open \"" + file + "\" (searched: " + where + ")");
}
}  // namespace

namespace {
/// Requests that change no more than the graphics state's attributes and
/// transform, or make geometry: what an object's instance may defer (its
/// instances read with a snapshot of the rest). 2: also relative to the
/// current transform only, so an object made of them transforms with its
/// points (its object-space bound, through an instance's transform, bounds
/// the instance); 1: not (absolute transforms, widths measured in camera
/// space, motion, detail); 0: neither (lights, coordinate systems,
/// declarations, solids, archives, options: eager).
int requestKind(const std::string& n) {
  static const std::unordered_map<std::string, int> kinds = [] {
    std::unordered_map<std::string, int> k;
    for (const char* r : {"AttributeBegin", "AttributeEnd", "TransformBegin", "TransformEnd", "ConcatTransform",
                          "Translate", "Rotate", "Scale", "Skew", "Attribute", "Color", "Opacity", "ShadingRate",
                          "GeometricApproximation", "ShadingInterpolation", "Sides", "Orientation",
                          "ReverseOrientation", "Matte", "TextureCoordinates", "Surface", "Displacement", "Atmosphere",
                          "Illuminate", "Basis",
                          "Sphere", "Cylinder", "Cone", "Disk", "Paraboloid", "Hyperboloid", "Torus", "Polygon",
                          "GeneralPolygon", "PointsPolygons", "PointsGeneralPolygons", "Patch", "PatchMesh", "NuPatch",
                          "TrimCurve", "SubdivisionMesh", "Geometry", "ObjectInstance"})
      k[r] = 2;
    for (const char* r : {"Identity", "Transform", "Perspective", "CoordSysTransform", "Points", "Curves",
                          "MotionBegin", "MotionEnd", "Detail", "DetailRange", "RelativeDetail"})
      k[r] = 1;
    return k;
  }();
  auto it = kinds.find(n);
  return it == kinds.end() ? 0 : it->second;
}
bool localRequest(const std::string& n) {
  return requestKind(n) > 0 || n == "version" || n == "Procedural" || n == "ReadArchive";
}
}  // namespace

namespace rib_detail {
namespace {
/// Every request name spangle knows, in an open-addressed table (FNV-1a
/// hash, linear probing): a name read costs one hash and one compare.
class RequestTable {
 public:
  RequestTable() {
    auto add = [&](const std::string& n, const Handler* h, RequestInfo::Own own, bool known) {
      RequestInfo i;
      i.own = own;
      i.handler = h;
      i.instanceKind = requestKind(n);
      i.stateLocal = localRequest(n);
      i.known = known;
      size_t k = hash(n) & kMask;
      while (!slots_[k].first.empty()) k = (k + 1) & kMask;
      slots_[k] = {n, i};
    };
    for (const auto& [n, h] : handlers()) add(n, &h, RequestInfo::None, true);
    const std::pair<const char*, RequestInfo::Own> own[] = {
        {"ObjectBegin", RequestInfo::ObjectBegin}, {"ObjectEnd", RequestInfo::ObjectEnd},
        {"ObjectInstance", RequestInfo::ObjectInstance}, {"ReadArchive", RequestInfo::ReadArchive},
        {"Procedural", RequestInfo::Procedural}, {"version", RequestInfo::Version},
        {"ArchiveBegin", RequestInfo::ArchiveBegin}, {"ArchiveEnd", RequestInfo::ArchiveEnd}};
    for (const auto& [n, o] : own) add(n, nullptr, o, true);
    for (const std::string& n : unsupported())
      if (!find(n)) add(n, nullptr, RequestInfo::None, false);
  }
  const RequestInfo* find(const std::string& n) const {
    for (size_t k = hash(n) & kMask;; k = (k + 1) & kMask) {
      if (slots_[k].first.empty()) return nullptr;
      if (slots_[k].first == n) return &slots_[k].second;
    }
  }

 private:
  static constexpr size_t kMask = 1023;  // far more slots than names: short probes
  static uint32_t hash(const std::string& n) {
    uint32_t h = 2166136261u;
    for (unsigned char c : n) h = (h ^ c) * 16777619u;
    return h;
  }
  std::pair<std::string, RequestInfo> slots_[kMask + 1];
};
}  // namespace

const RequestInfo* requestInfo(const std::string& name) {
  static const RequestTable table;
  return table.find(name);
}
}  // namespace rib_detail


namespace {
int kindOf(const std::vector<Request>& object, const Ri::ObjectTable& objects, std::map<const void*, int>& memo,
           int depth) {
  if (depth > RibParser::kMaxArchiveDepth) return 0;
  if (auto m = memo.find(&object); m != memo.end()) return m->second;  // (an object instanced twice: once)
  int kind = 2;
  for (const Request& r : object) {
    int k = r.info ? r.info->instanceKind : 0;
    if (k == 2 && r.name == "Attribute" && !r.args.empty() && r.args[0].kind == Arg::Str &&
        r.args[0].str == "displacementbound")
      k = 1;  // a bound given in some space: not the instance's to transform
    if (k > 0 && r.name == "ObjectInstance") {
      Request h = r;
      auto it = objects.find(h.handle());
      k = it == objects.end() ? 0 : kindOf(*it->second, objects, memo, depth + 1);
    }
    kind = std::min(kind, k);
    if (kind == 0) break;
  }
  memo[&object] = kind;
  return kind;
}
}  // namespace

int RibParser::instanceKind(const std::vector<Request>& object, const Ri::ObjectTable& objects) {
  std::map<const void*, int> memo;
  return kindOf(object, objects, memo, 0);
}

void RibParser::replayObject(const std::vector<Request>& object, const std::string& name, int depth) {
  for (const Request& r : object) {
    checkpoint("instancing objects");
    Request copy = r;
    copy.ri = &ri_;
    copy.origin = &r;
    execute(copy, name, depth);
  }
}

bool RibParser::readInline(const std::string& archive, const Request& req, int depth) {
  auto it = ri_.inlineArchives().find(archive);
  if (it == ri_.inlineArchives().end()) return false;
  if (depth + 1 > kMaxArchiveDepth)
    throw SceneError(req.loc, "ReadArchive nested deeper than " + std::to_string(kMaxArchiveDepth));
  const std::shared_ptr<const std::vector<Request>> keep = it->second;  // (it may redefine itself)
  replayObject(*keep, "ArchiveBegin \"" + archive + "\"", depth + 1);
  ri_.setLoc(req.loc);
  return true;
}

bool RibParser::conditional(Request& req) {
  const std::string& n = req.name;
  const bool active = conds_.empty() || conds_.back().active;
  auto eval = [&](const std::string& expr) {
    return evaluateCondition(expr, [&](const std::string& v, CondValue& out) {
      bool isNum = false;
      if (!ri_.conditionValue(v, &out.str, &out.num, &isNum)) return false;
      out.isNum = isNum;
      return true;
    }, req.loc);
  };
  if (n == "IfBegin") {
    const std::string expr = req.str();
    req.end();
    const bool take = active && eval(expr);
    conds_.push_back(Cond{active, take, take, req.loc});
    return true;
  }
  if (n == "ElseIf" || n == "Else" || n == "IfEnd") {
    if (conds_.empty()) throw SceneError(req.loc, n + " without IfBegin");
    Cond& c = conds_.back();
    if (n == "IfEnd") {
      req.end();
      conds_.pop_back();
    } else if (n == "ElseIf") {
      const std::string expr = req.str();
      req.end();
      c.active = !c.taken && c.outer && eval(expr);
      c.taken = c.taken || c.active;
    } else {
      req.end();
      c.active = !c.taken && c.outer;
      c.taken = true;
    }
    return true;
  }
  return !active;  // a request in a branch not taken: skipped
}

void RibParser::execute(Request& req, const std::string& name, int depth) {
  // RIB conditionals, where a request is not being recorded for later.
  if (!inObject_ && archiveDepth_ == 0 && conditional(req)) return;
  // Object definitions: recorded, replayed by ObjectInstance.
  if (inObject_ && !(req.info && req.info->own == RequestInfo::ObjectEnd)) {
    if (req.info && req.info->own == RequestInfo::ObjectBegin) throw SceneError(req.loc, "ObjectBegin inside ObjectBegin (missing ObjectEnd)");
    if (req.name == "WorldEnd" || req.name == "FrameEnd" || req.name == "WorldBegin" || req.name == "FrameBegin")
      throw SceneError(req.loc, req.name + " inside ObjectBegin (missing ObjectEnd)");
    ri_.objects()[recording_]->push_back(req);
    return;
  }
  // Inline archives: recorded, replayed by ReadArchive of their name.
  const RequestInfo::Own own0 = req.info ? req.info->own : RequestInfo::None;
  if (archiveDepth_ > 0) {
    if (own0 == RequestInfo::ArchiveBegin) ++archiveDepth_;
    if (own0 == RequestInfo::ArchiveEnd && --archiveDepth_ == 0) {
      req.end();
      ri_.stateChanged();
      ri_.inlineArchives()[archiveName_] = std::move(archive_);  // a name used again is redefined
      return;
    }
    archive_->push_back(req);
    return;
  }
  if (own0 == RequestInfo::ArchiveBegin) {
    archiveName_ = req.str();
    req.params();  // (no parameters it uses)
    archiveDepth_ = 1;
    archive_ = std::make_shared<std::vector<Request>>();
    return;
  }
  if (own0 == RequestInfo::ArchiveEnd) throw SceneError(req.loc, "ArchiveEnd without ArchiveBegin");
  if (!req.info || !req.info->stateLocal) ri_.stateChanged();
  const RequestInfo::Own own = req.info ? req.info->own : RequestInfo::None;
  if (own == RequestInfo::ObjectBegin) {
    const std::string h = req.handle();
    req.end();
    inObject_ = true;
    recording_ = h;
    ri_.objects()[h] = std::make_shared<std::vector<Request>>();  // a handle used again is redefined
    return;
  }
  if (own == RequestInfo::ObjectEnd) {
    req.end();
    if (!inObject_) throw SceneError(req.loc, "ObjectEnd without ObjectBegin");
    inObject_ = false;
    return;
  }
  if (own == RequestInfo::ObjectInstance) {
    const std::string h = req.handle();
    req.end();
    auto it = ri_.objects().find(h);
    if (it == ri_.objects().end()) throw SceneError(req.loc, "ObjectInstance of \"" + h + "\": no object of that handle");
    if (depth + 1 > kMaxArchiveDepth) throw SceneError(req.loc, "ObjectInstance nested too deep");
    ri_.setLoc(req.loc);
    if (ri_.deferInstance(h, it->second, depth + 1)) return;
    // The object in the current state, which its own changes do not outlive.
    ri_.AttributeBegin();
    replayObject(*it->second, name, depth + 1);
    ri_.setLoc(req.loc);
    ri_.AttributeEnd();
    return;
  }
  ri_.setLoc(req.loc);
  ri_.setOrigin(req.origin);
    if (req.info && req.info->handler) {
      (*req.info->handler)(req, ri_);
    } else if (own == RequestInfo::Version) {
      // "version 3.03": accepted.
    } else if (own == RequestInfo::Procedural) {
      // Procedural "DelayedReadArchive" ["file"] [bound]: read when a bucket
      // needs it; "ReadArchive": read now, as the request of that name.
      const std::string kind = req.str();
      std::vector<std::string> pargs = req.strArray();
      std::vector<double> b = req.numArray();
      req.end();
      if (kind == "DelayedReadArchive" || kind == "ReadArchive") {
        if (pargs.empty()) throw SceneError(req.loc, "Procedural \"" + kind + "\" needs the archive's name");
        if (b.size() != 6) throw SceneError(req.loc, "Procedural needs a bound of 6 numbers [xmin xmax ymin ymax zmin zmax]");
        for (double x : b)
          if (!std::isfinite(x)) throw SceneError(req.loc, "Procedural bound is not finite");
        if (ri_.inlineArchives().count(pargs[0])) {
          // An inline archive is in memory already: read now (a delayed one
          // in a block of its own, as a delayed archive is read).
          if (kind == "DelayedReadArchive") ri_.AttributeBegin();
          readInline(pargs[0], req, depth);
          if (kind == "DelayedReadArchive") ri_.AttributeEnd();
          return;
        }
        const std::string found =
            findArchive(pargs[0], name, req.loc, "Procedural \"" + kind + "\"", ri_.archiveSearchPath(), ri_.diag());
        if (kind == "DelayedReadArchive") {
          ri_.DelayedReadArchive(found, b.data());
        } else {
          if (depth + 1 > kMaxArchiveDepth)
            throw SceneError(req.loc, "ReadArchive nested deeper than " + std::to_string(kMaxArchiveDepth));
          parseCached(found, depth + 1);
        }
      } else if (kind == "RunProgram") {
        runProgram(req, pargs, b, depth);
      } else {
        ri_.diag().warn("unsupported procedural " + kind, req.loc,
                        "Procedural \"" + kind + "\" is not supported yet; ignored");
      }
    } else if (own == RequestInfo::ReadArchive) {
      std::string file = req.str();
      req.end();
      if (depth + 1 > kMaxArchiveDepth)
        throw SceneError(req.loc, "ReadArchive nested deeper than " + std::to_string(kMaxArchiveDepth));
      if (!readInline(file, req, depth))
        parseCached(findArchive(file, name, req.loc, "ReadArchive", ri_.archiveSearchPath(), ri_.diag()), depth + 1);
    } else if (req.info) {  // known, not supported (yet, or here)
      ri_.diag().warn("unsupported request " + req.name, req.loc, req.name + unsupportedWhy(req.name), 1);
    } else {
      ri_.diag().warn("unknown request " + req.name, req.loc, "unknown request \"" + req.name + "\"; skipped");
    }
}

}  // namespace spangle
