#pragma once
/// \file
/// Pixel filters of the RenderMan Interface (appendix E of RISpec 3.2):
/// weights at an offset (dx, dy) in pixels from the pixel centre.

#include "core/options.h"

#include <optional>
#include <string>
#include <vector>

namespace spangle {

float filterWeight(const FilterSpec& f, float dx, float dy);
/// "box", "triangle", "gaussian", "catmull-rom", "separable-catmull-rom",
/// "sinc", "blackman-harris"; nullopt if unknown.
std::optional<FilterType> filterFromName(const std::string& name);
const char* filterName(FilterType t);
/// Filter weights tabulated at the fixed-point sample resolution (1/sub
/// pixel). Sample positions and pixel centres lie on that grid, so a lookup
/// is the filter itself, not an approximation. Separable filters keep two
/// 1-D tables; the radial catmull-rom keeps a quadrant of the 2-D one.
class FilterTable {
 public:
  FilterTable(const FilterSpec& f, int sub);
  /// Weight at a fixed-point offset from the pixel centre.
  float operator()(int dx, int dy) const {
    dx = dx < 0 ? -dx : dx;
    dy = dy < 0 ? -dy : dy;
    if (dx > hx_ || dy > hy_) return 0.f;
    return separable_ ? x_[size_t(dx)] * y_[size_t(dy)] : xy_[size_t(dx) * size_t(hy_ + 1) + size_t(dy)];
  }
  int halfX() const { return hx_; }
  int halfY() const { return hy_; }
  /// Separable filters: weight(dx, dy) = wx(dx) * wy(dy).
  bool separable() const { return separable_; }
  float wx(int dx) const {
    dx = dx < 0 ? -dx : dx;
    return dx > hx_ ? 0.f : x_[size_t(dx)];
  }
  float wy(int dy) const {
    dy = dy < 0 ? -dy : dy;
    return dy > hy_ ? 0.f : y_[size_t(dy)];
  }

 private:
  bool separable_;
  int hx_, hy_;
  std::vector<float> x_, y_, xy_;
};

/// Pixels of overscan a bucket needs on each side for this filter.
inline int filterMargin(float width) { return std::max(0, int(std::ceil(width * 0.5f - 0.5f))); }

}  // namespace spangle
