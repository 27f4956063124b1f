#pragma once
/// \file
/// The grid machine: runs a Program over a grid of points (SpGlobals), each
/// instruction a loop over the points, under masks where control varies.
/// Its frames are kept per thread and reused from grid to grid.

#include "rsl/library.h"
#include "rsl/program.h"

#include <string>
#include <vector>

struct SpGlobals;

namespace spangle::rsl {

class Machine {
 public:
  /// Runs `prog` on the grid `g` (parameters bound in g->params). Returns 0,
  /// or 1 after a run-time failure (reported through the host's warning).
  static int run(const Program& prog, SpGlobals* g);

  // For library functions.
  const std::string& string(float index) const;
  float addString(std::string s);
  void warn(const std::string& msg);
  const Program& program() const { return *prog_; }
  /// The light being visited by illuminance (-1 outside it).
  int light() const { return illum_.empty() ? -1 : illum_.back(); }
  /// A register as a function sees it.
  Val value(int reg) const { return val(reg); }
  /// Lighting computed ahead for a later instruction (diffuse() computes
  /// the specular() of the same normal with it: one pass over the lights).
  std::vector<float>& aheadBuffer() { return ahead_; }
  int aheadFor() const { return aheadPc_; }
  /// random(): how many calls this run has made, this one included (so a
  /// grid's numbers do not depend on what the thread shaded before).
  uint32_t nextRandomCall() { return ++randomCalls_; }
  void setAheadFor(int pc) { aheadPc_ = pc; }

 private:
  Machine() = default;
  int exec(const Program& prog, SpGlobals* g);
  int execWide(const Program& prog, SpGlobals* g);
  Val val(int reg) const;
  /// Binds the registers of a run: uniform and varying frames, constants,
  /// and the standard variables on the grid's arrays.
  void bindFrame(const Program& P, SpGlobals* g);
  /// A new mask on top (its values the caller's to set).
  uint8_t* pushMask();
  bool anyOn(const uint8_t* m) const;
  /// Register reg as a condition at point i.
  bool truth(int reg, int i) const;
  // The instructions too long to stand in exec's switch.
  void opMove(const Inst& in);
  void opArith(const Inst& in);
  void opEquals(const Inst& in);
  void opPromote(const Inst& in);
  void opDotCross(const Inst& in);
  void opMatrix(const Inst& in);
  void opSelect(const Inst& in);
  void opArray(const Inst& in);
  void opTuple(const Inst& in);
  void opCall(const Inst& in, size_t& pc);
  void opBreak(const Inst& in);
  void opIllumNext(const Inst& in, size_t& pc);
  void opIlluminate(const Inst& in);
  void opLightEnd(const Inst& in);
  void opParamGiven(const Inst& in, size_t& pc);
  float* ptr(int reg) const { return ptrs_[size_t(reg)]; }

  const Program* prog_ = nullptr;
  SpGlobals* g_ = nullptr;
  uint32_t randomCalls_ = 0;
  int n_ = 0;
  float* scratchL_ = nullptr;  // a light's own L (when the program has no L register)
  std::vector<float> uniform_, varying_;
  std::vector<float*> ptrs_;
  std::vector<std::vector<uint8_t>> masks_;
  std::vector<uint8_t> active_;      // Break's copy of the points that leave
  size_t top_ = 0;                   // masks_[top_] is the current mask
  std::vector<size_t> loops_;        // mask index of each open loop's loop mask
  std::vector<int> illum_;           // illuminance: the light being visited
  std::vector<std::string> strings_;  // made at run time (after the program's own)
  std::vector<Val> args_;
  std::vector<float> ahead_;
  int aheadPc_ = -1;
  std::vector<std::string> warned_;
  friend struct Context;
};

}  // namespace spangle::rsl
