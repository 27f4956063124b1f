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
  if (persp_) {
    const double t = invTan_, a = f / (f - n);
    return M44d(t, 0, 0, 0, 0, t, 0, 0, 0, 0, a, 1, 0, 0, -a * n, 0);
  }
  const double a = 1.0 / (f - n);
  return M44d(1, 0, 0, 0, 0, 1, 0, 0, 0, 0, a, 0, 0, 0, -a * n, 1);
}

}  // namespace spangle
