#pragma once
/// \file
/// The RIB parser: requests and their arguments, turned into calls on an Ri
/// (the RiBuilder, or any other handler).
/// Malformed input throws SceneError with file:line:column; unknown requests
/// are warnings (counted, not repeated) and are skipped.

#include "io/ri.h"

#include <map>
#include <memory>
#include <string>
#include <vector>
#include <string_view>

namespace spangle {

namespace rib_detail {
struct Request;
}

class RibParser {
 public:
  explicit RibParser(Ri& ri);
  ~RibParser();
  /// Parses a file (and the archives it reads), then checks the blocks are
  /// closed; "-" is standard input, read as it comes (frames are handed on
  /// as each ends). Throws SceneError.
  void parseFile(const std::string& path);
  /// Parses text as if it were a file named `name`.
  void parseString(std::string_view src, const std::string& name);
  /// Parses an archive read later (a delayed one) into the current state:
  /// no end-of-input checks. Throws SceneError.
  void parseArchive(const std::string& path);

  /// Executes an object's requests (ObjectInstance's replay) as if read
  /// from file `name`, `depth` archives and instances deep.
  void replayObject(const std::vector<rib_detail::Request>& object, const std::string& name, int depth);
  /// How an object's instances may be deferred until a bucket needs them:
  /// 0 not (it changes more than its own attributes and transform: lights,
  /// coordinate systems, declarations, solids, archives, ...); 1 with a
  /// bound from replaying it in the instance's state; 2 with one bound in
  /// object space for all its instances (relative transforms and shapes
  /// that transform with their points only).
  static int instanceKind(const std::vector<rib_detail::Request>& object, const Ri::ObjectTable& objects);

  static constexpr int kMaxArchiveDepth = 32;
  /// Archive files lexed so far in this process: an archive read again (by
  /// a later frame, or ReadArchive of the same file) reuses its requests.
  static int archivesLexed();

 private:
  void parse(std::string_view src, const std::string& name, int depth);
  void parseCached(const std::string& path, int depth);
  void execute(rib_detail::Request& req, const std::string& name, int depth);
  void runProgram(const rib_detail::Request& req, const std::vector<std::string>& args, const std::vector<double>& bound,
                  int depth);
  Ri& ri_;
  std::string recording_;  ///< the object being defined ("" outside one)
  bool inObject_ = false;
  /// IfBegin ... IfEnd blocks open: whether the block around is read,
  /// whether this branch is, whether a branch of it was taken.
  struct Cond {
    bool outer, active, taken;
    FileLoc loc;
  };
  std::vector<Cond> conds_;
  /// IfBegin, ElseIf, Else, IfEnd: true if `req` was one (or is skipped by one).
  bool conditional(rib_detail::Request& req);
  /// ArchiveBegin ... ArchiveEnd being recorded (nested pairs inside it are
  /// part of it): its name, depth and requests.
  std::string archiveName_;
  int archiveDepth_ = 0;
  std::shared_ptr<std::vector<rib_detail::Request>> archive_;
  /// ReadArchive (and Procedural ReadArchive/DelayedReadArchive) of an
  /// inline archive's name: its requests replayed here; false if none.
  bool readInline(const std::string& name, const rib_detail::Request& req, int depth);
  /// At the end of the main input: no object or inline archive left open.
  void checkClosed(const std::string& name) const;
};

}  // namespace spangle
