#include "core/options.h"

namespace spangle {

Camera::Camera(const Options& o) : persp_(o.projection == Projection::Perspective) {
  xres_ = o.xres;
  yres_ = o.yres;
  float aspect = o.frameAspect ? *o.frameAspect : float(o.xres) * o.pixelAspect / float(o.yres);
  if (o.screenWindow) {
    left_ = o.screenWindow->min.x;
    right_ = o.screenWindow->max.x;
    bottom_ = o.screenWindow->min.y;
    top_ = o.screenWindow->max.y;
  } else if (aspect >= 1.f) {
    left_ = -aspect, right_ = aspect, bottom_ = -1.f, top_ = 1.f;
  } else {
    left_ = -1.f, right_ = 1.f, bottom_ = -1.f / aspect, top_ = 1.f / aspect;
  }
  if (persp_) invTan_ = float(1.0 / std::tan(radians(o.fov) * 0.5));
  sxScale_ = float(xres_) / (right_ - left_);
  syScale_ = float(yres_) / (top_ - bottom_);
  const M44d& m = o.screenTransform;
  if (m != M44d()) {
    pre_ = true;
    pa_ = float(m[0][0]), pb_ = float(m[0][1]), pc_ = float(m[1][0]), pd_ = float(m[1][1]);
    pe_ = float(m[3][0]), pf_ = float(m[3][1]);
    // Largest singular value of [a b; c d]: sqrt of the largest eigenvalue
    // of its Gram matrix.
    const double p = double(pa_) * pa_ + double(pb_) * pb_, q = double(pc_) * pc_ + double(pd_) * pd_,
                 r = double(pa_) * pc_ + double(pb_) * pd_;
    const double mid = 0.5 * (p + q), disc = std::sqrt(std::max(0.0, 0.25 * (p - q) * (p - q) + r * r));
    stretch_ = float(std::sqrt(mid + disc));
  }
  near_ = o.nearClip;
  far_ = o.farClip;
  cropX0 = std::clamp(int(std::ceil(o.crop[0] * xres_)), 0, xres_);
  cropX1 = std::clamp(int(std::ceil(o.crop[1] * xres_)), 0, xres_);
  cropY0 = std::clamp(int(std::ceil(o.crop[2] * yres_)), 0, yres_);
  cropY1 = std::clamp(int(std::ceil(o.crop[3] * yres_)), 0, yres_);
}

bool Camera::boxOutside(const Box3f& b, float rx0, float ry0, float rx1, float ry1) const {
  if (b.isEmpty()) return true;
  if (b.max.z < near_ || b.min.z > far_) return true;
  // Raster bounds back to screen coordinates.
  float sx0 = rx0 / sxScale_ + left_, sx1 = rx1 / sxScale_ + left_;
  float sy1 = top_ - ry0 / syScale_, sy0 = top_ - ry1 / syScale_;
  if (pre_) {
    // Back through the screen transform: the bound of the rectangle's
    // preimage (a parallelogram), conservative.
    const double det = double(pa_) * pd_ - double(pb_) * pc_;
    if (!(std::abs(det) > 1e-30)) return false;
    double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
    for (int k = 0; k < 4; ++k) {
      const double X = ((k & 1) ? sx1 : sx0) - pe_, Y = ((k & 2) ? sy1 : sy0) - pf_;
      const double x = (pd_ * X - pc_ * Y) / det, y = (-pb_ * X + pa_ * Y) / det;
      x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
    }
    sx0 = float(x0), sx1 = float(x1), sy0 = float(y0), sy1 = float(y1);
  }
  // Half-spaces a*x + b*y + c*z >= 0 for the four side planes.
  float k = persp_ ? 1.f / invTan_ : 0.f;
  float planes[4][4];
  // x >= sx0 * k * z (perspective) or x >= sx0 (ortho): x - sx0*k*z - (ortho? sx0 : 0) >= 0
  auto set = [&](int i, float a, float bb, float c, float d) {
    planes[i][0] = a, planes[i][1] = bb, planes[i][2] = c, planes[i][3] = d;
  };
  if (persp_) {
    set(0, 1, 0, -sx0 * k, 0);
    set(1, -1, 0, sx1 * k, 0);
    set(2, 0, 1, -sy0 * k, 0);
    set(3, 0, -1, sy1 * k, 0);
  } else {
    set(0, 1, 0, 0, -sx0);
    set(1, -1, 0, 0, sx1);
    set(2, 0, 1, 0, -sy0);
    set(3, 0, -1, 0, sy1);
  }
  for (auto& p : planes) {
    // Corner that maximises the plane function.
    float x = p[0] >= 0 ? b.max.x : b.min.x;
    float y = p[1] >= 0 ? b.max.y : b.min.y;
    float z = p[2] >= 0 ? b.max.z : b.min.z;
    if (p[0] * x + p[1] * y + p[2] * z + p[3] < 0) return true;
  }
  return false;
}

M44d Camera::cameraToScreen() const {
  // Row vectors: [x y z 1] M = [X Y Z W] with screen x, y = X/W, Y/W and
  // depth Z/W from 0 at the near plane to 1 at the far plane.
  const double n = near_, f = far_;
  M44d proj;
  if (persp_) {
    const double t = invTan_, a = f / (f - n);
    proj = M44d(t, 0, 0, 0, 0, t, 0, 0, 0, 0, a, 1, 0, 0, -a * n, 0);
  } else {
    const double a = 1.0 / (f - n);
    proj = M44d(1, 0, 0, 0, 0, 1, 0, 0, 0, 0, a, 0, 0, 0, -a * n, 1);
  }
  if (!pre_) return proj;
  return proj * M44d(pa_, pb_, 0, 0, pc_, pd_, 0, 0, 0, 0, 1, 0, pe_, pf_, 0, 1);
}

}  // namespace spangle
