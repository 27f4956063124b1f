#pragma once
/// \file
/// The Newell teapot (Geometry "teapot") as bicubic Bezier patches.

#include "core/math.h"

#include <array>
#include <vector>

namespace spangle {

/// The teapot's 28 bicubic Bezier patches (16 control points each, u
/// fastest): rim, body, lid, handle and spout of Martin Newell's 1975 data,
/// standing on z = 0 with z up (as Aqsis's Geometry "teapot": the data moved
/// down by 0.15, no bottom), 3 units tall, spout along +x.
std::vector<std::array<V3d, 16>> newellTeapot();

}  // namespace spangle
