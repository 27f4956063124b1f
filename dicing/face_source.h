#pragma once
/// \file
/// A large mesh held once whose pieces (polygon faces, subdivision
/// sub-faces) become surfaces only where a bucket needs them (issue 24):
/// the scene keeps runs of its pieces, each with a bound, and a run is made
/// into surfaces when the first bucket its bound reaches needs it.

#include "dicing/surface.h"

#include <memory>
#include <vector>

namespace spangle {

class Diagnostics;

class FaceSource {
 public:
  virtual ~FaceSource() = default;
  /// Pieces in a run are bounded block by block.
  static constexpr size_t kBlock = 64;
  /// How many pieces, in the order runs take them (a region of the mesh
  /// should be a stretch of it).
  virtual size_t size() const = 0;
  virtual const Attributes& attributes() const = 0;
  /// The camera-space box of pieces [i0, i1) (it holds every surface they
  /// make, before displacement and motion): whole blocks from their boxes,
  /// the ends piece by piece.
  Box3f bound(size_t i0, size_t i1) const;
  /// Appends the surfaces of pieces [i0, i1).
  virtual void make(size_t i0, size_t i1, Diagnostics& diag, std::vector<std::unique_ptr<Surface>>& out) const = 0;

 protected:
  /// The box of pieces [i0, i1), piece by piece.
  virtual Box3f piecesBound(size_t i0, size_t i1) const = 0;
  /// Boxes every block: the last step of a source's constructor.
  void boxBlocks();

 private:
  std::vector<Box3f> blocks_;
};

/// 0 .. n-1 in the Morton order of points[i] (10 bits an axis within box;
/// ties by index): a stretch of that order is a region.
std::vector<uint32_t> mortonOrder(const std::vector<V3d>& points, const Imath::Box3d& box);

}  // namespace spangle
