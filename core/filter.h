#pragma once
/// \file
/// Pixel filters of the RenderMan Interface (appendix E of RISpec 3.2):
/// weights at an offset (dx, dy) in pixels from the pixel centre.

#include "core/options.h"

#include <optional>
#include <string>

namespace spangle {

float filterWeight(const FilterSpec& f, float dx, float dy);
/// "box", "triangle", "gaussian", "catmull-rom", "separable-catmull-rom",
/// "sinc", "blackman-harris"; nullopt if unknown.
std::optional<FilterType> filterFromName(const std::string& name);
const char* filterName(FilterType t);
/// Pixels of overscan a bucket needs on each side for this filter.
inline int filterMargin(float width) { return std::max(0, int(std::ceil(width * 0.5f - 0.5f))); }

}  // namespace spangle
