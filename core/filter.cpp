#include "core/filter.h"

#include <cmath>

namespace spangle {

static float catmullRom1(float x) {
  x = std::abs(x);
  if (x < 1.f) return 1.5f * x * x * x - 2.5f * x * x + 1.f;
  if (x < 2.f) return -0.5f * x * x * x + 2.5f * x * x - 4.f * x + 2.f;
  return 0.f;
}

static float sinc1(float x) {
  x = std::abs(x);
  if (x < 1e-4f) return 1.f;
  float px = float(kPi) * x;
  return std::sin(px) / px;
}

static float blackmanHarris1(float x, float width) {
  // Window over [-width/2, width/2].
  float n = x / width + 0.5f;
  if (n < 0.f || n > 1.f) return 0.f;
  const float a0 = 0.35875f, a1 = 0.48829f, a2 = 0.14128f, a3 = 0.01168f;
  float w = 2.f * float(kPi) * n;
  return a0 - a1 * std::cos(w) + a2 * std::cos(2 * w) - a3 * std::cos(3 * w);
}

float filterWeight(const FilterSpec& f, float dx, float dy) {
  const float hx = f.xwidth * 0.5f, hy = f.ywidth * 0.5f;
  if (std::abs(dx) > hx || std::abs(dy) > hy) return 0.f;
  // A width too small for a float half (1e-45): a point at the centre.
  if (!(hx > 0.f) || !(hy > 0.f)) return dx == 0.f && dy == 0.f ? 1.f : 0.f;
  switch (f.type) {
    case FilterType::Box: return 1.f;
    case FilterType::Triangle: return (1.f - std::abs(dx) / hx) * (1.f - std::abs(dy) / hy);
    case FilterType::Gaussian: {
      float x = dx / hx, y = dy / hy;
      return std::exp(-2.f * (x * x + y * y));
    }
    case FilterType::CatmullRom: {
      // RISpec: radial, in pixel units (support radius 2).
      float r = std::sqrt(dx * dx + dy * dy);
      return catmullRom1(r);
    }
    case FilterType::SeparableCatmullRom: return catmullRom1(dx) * catmullRom1(dy);
    case FilterType::Sinc: return sinc1(dx) * sinc1(dy);
    case FilterType::BlackmanHarris: return blackmanHarris1(dx, f.xwidth) * blackmanHarris1(dy, f.ywidth);
  }
  return 0.f;
}

FilterTable::FilterTable(const FilterSpec& f, int sub) : separable_(f.type != FilterType::CatmullRom) {
  hx_ = int(std::floor(f.xwidth * 0.5f * float(sub)));
  hy_ = int(std::floor(f.ywidth * 0.5f * float(sub)));
  const float inv = 1.f / float(sub);
  if (separable_) {
    // w(x, y) = w(x, 0) * w(0, y) / w(0, 0) for the separable filters.
    float w00 = filterWeight(f, 0.f, 0.f);
    x_.resize(size_t(hx_ + 1));
    y_.resize(size_t(hy_ + 1));
    for (int i = 0; i <= hx_; ++i) x_[size_t(i)] = filterWeight(f, float(i) * inv, 0.f) / w00;
    for (int j = 0; j <= hy_; ++j) y_[size_t(j)] = filterWeight(f, 0.f, float(j) * inv);
  } else {
    xy_.resize(size_t(hx_ + 1) * size_t(hy_ + 1));
    for (int i = 0; i <= hx_; ++i)
      for (int j = 0; j <= hy_; ++j)
        xy_[size_t(i) * size_t(hy_ + 1) + size_t(j)] = filterWeight(f, float(i) * inv, float(j) * inv);
  }
}

std::optional<FilterType> filterFromName(const std::string& n) {
  if (n == "box") return FilterType::Box;
  if (n == "triangle") return FilterType::Triangle;
  if (n == "gaussian") return FilterType::Gaussian;
  if (n == "catmull-rom") return FilterType::CatmullRom;
  if (n == "separable-catmull-rom") return FilterType::SeparableCatmullRom;
  if (n == "sinc") return FilterType::Sinc;
  if (n == "blackman-harris") return FilterType::BlackmanHarris;
  return std::nullopt;
}

const char* filterName(FilterType t) {
  switch (t) {
    case FilterType::Box: return "box";
    case FilterType::Triangle: return "triangle";
    case FilterType::Gaussian: return "gaussian";
    case FilterType::CatmullRom: return "catmull-rom";
    case FilterType::SeparableCatmullRom: return "separable-catmull-rom";
    case FilterType::Sinc: return "sinc";
    case FilterType::BlackmanHarris: return "blackman-harris";
  }
  return "?";
}

}  // namespace spangle
