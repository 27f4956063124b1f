#include "dicing/teapot.h"

namespace spangle {

namespace {

using Patch = std::array<V3d, 16>;

/// A row of a surface of revolution: radius, height and the ratio of the
/// quarter arc's inner control points (Newell's data uses 0.56 mostly).
struct Ring {
  double r, z, k;
};

/// Four quarter patches of revolution from four rings: each row runs from
/// angle 0 towards -90 degrees; quadrant q is turned by -90 q degrees.
void revolve(const Ring (&rings)[4], std::vector<Patch>& out) {
  for (int q = 0; q < 4; ++q) {
    Patch p;
    for (int j = 0; j < 4; ++j) {
      const Ring& g = rings[j];
      const double x[4] = {g.r, g.r, g.k * g.r, 0}, y[4] = {0, -g.k * g.r, -g.r, -g.r};
      for (int i = 0; i < 4; ++i) {
        double a = x[i], b = y[i];
        for (int t = 0; t < q; ++t) {
          const double na = b, nb = -a;  // turn by -90 degrees
          a = na, b = nb;
        }
        p[size_t(j * 4 + i)] = V3d(a, b, g.z);
      }
    }
    out.push_back(p);
  }
}

/// A patch given for y <= 0 and its mirror in y (rows reversed in u so the
/// two face the same way).
void mirrored(const double (&pts)[16][3], std::vector<Patch>& out) {
  Patch a, b;
  for (int j = 0; j < 4; ++j)
    for (int i = 0; i < 4; ++i) {
      const double* s = pts[j * 4 + i];
      a[size_t(j * 4 + i)] = V3d(s[0], s[1], s[2]);
      b[size_t(j * 4 + 3 - i)] = V3d(s[0], -s[1], s[2]);
    }
  out.push_back(a);
  out.push_back(b);
}

}  // namespace

std::vector<std::array<V3d, 16>> newellTeapot() {
  std::vector<Patch> out;
  const Ring rim[4] = {{1.4, 2.4, 0.56}, {1.3375, 2.53125, 0.56}, {1.4375, 2.53125, 0.56}, {1.5, 2.4, 0.56}};
  const Ring upper[4] = {{1.5, 2.4, 0.56}, {1.75, 1.875, 0.56}, {2.0, 1.35, 0.56}, {2.0, 0.9, 0.56}};
  const Ring lower[4] = {{2.0, 0.9, 0.56}, {2.0, 0.45, 0.56}, {1.5, 0.225, 0.56}, {1.5, 0.15, 0.56}};
  const Ring lidTop[4] = {{0, 3.15, 0.56}, {0.8, 3.15, 0.5625}, {0, 2.85, 0.56}, {0.2, 2.7, 0.56}};
  const Ring lidBottom[4] = {{0.2, 2.7, 0.56}, {0.4, 2.55, 0.56}, {1.3, 2.55, 0.56}, {1.3, 2.4, 0.56}};
  for (const auto* r : {&rim, &upper, &lower, &lidTop, &lidBottom}) revolve(*r, out);
  const double handleUpper[16][3] = {
      {-1.6, 0, 2.025}, {-1.6, -0.3, 2.025}, {-1.5, -0.3, 2.25}, {-1.5, 0, 2.25},
      {-2.3, 0, 2.025}, {-2.3, -0.3, 2.025}, {-2.5, -0.3, 2.25}, {-2.5, 0, 2.25},
      {-2.7, 0, 2.025}, {-2.7, -0.3, 2.025}, {-3.0, -0.3, 2.25}, {-3.0, 0, 2.25},
      {-2.7, 0, 1.8},   {-2.7, -0.3, 1.8},   {-3.0, -0.3, 1.8},  {-3.0, 0, 1.8}};
  const double handleLower[16][3] = {
      {-2.7, 0, 1.8},   {-2.7, -0.3, 1.8},   {-3.0, -0.3, 1.8},     {-3.0, 0, 1.8},
      {-2.7, 0, 1.575}, {-2.7, -0.3, 1.575}, {-3.0, -0.3, 1.35},    {-3.0, 0, 1.35},
      {-2.5, 0, 1.125}, {-2.5, -0.3, 1.125}, {-2.65, -0.3, 0.9375}, {-2.65, 0, 0.9375},
      {-2.0, 0, 0.9},   {-2.0, -0.3, 0.9},   {-1.9, -0.3, 0.6},     {-1.9, 0, 0.6}};
  const double spoutLower[16][3] = {
      {1.7, 0, 1.425}, {1.7, -0.66, 1.425}, {1.7, -0.66, 0.6},   {1.7, 0, 0.6},
      {2.6, 0, 1.425}, {2.6, -0.66, 1.425}, {3.1, -0.66, 0.825}, {3.1, 0, 0.825},
      {2.3, 0, 2.1},   {2.3, -0.25, 2.1},   {2.4, -0.25, 2.025}, {2.4, 0, 2.025},
      {2.7, 0, 2.4},   {2.7, -0.25, 2.4},   {3.3, -0.25, 2.4},   {3.3, 0, 2.4}};
  const double spoutUpper[16][3] = {
      {2.7, 0, 2.4},   {2.7, -0.25, 2.4},   {3.3, -0.25, 2.4},       {3.3, 0, 2.4},
      {2.8, 0, 2.475}, {2.8, -0.25, 2.475}, {3.525, -0.25, 2.49375}, {3.525, 0, 2.49375},
      {2.9, 0, 2.475}, {2.9, -0.15, 2.475}, {3.45, -0.15, 2.5125},   {3.45, 0, 2.5125},
      {2.8, 0, 2.4},   {2.8, -0.15, 2.4},   {3.2, -0.15, 2.4},       {3.2, 0, 2.4}};
  for (const auto* p : {&handleUpper, &handleLower, &spoutLower, &spoutUpper}) mirrored(*p, out);
  for (Patch& p : out)
    for (V3d& q : p) q.z -= 0.15;
  return out;
}

}  // namespace spangle
