#include "benchmarks/reference.h"

#include "core/filter.h"
#include "dicing/polygons.h"
#include "dicing/quadrics.h"
#include "shading/host.h"
#include "shading/shader.h"
#include "shading/shading_system.h"
#include "shading/color.h"

#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <chrono>
#include <cmath>
#include <optional>

namespace spangle::bench {

namespace {

struct Hit {
  float t;
  float u, v;
  const Surface* surf;
};

/// Ray-quadric in object space (double). Appends every hit within range.
bool hitQuadric(const Quadric& q, const V3d& o, const V3d& d, std::vector<Hit>& hits, std::string& why) {
  const QuadricParams& p = q.params();
  const double* a = p.a;
  auto keep = [&](double t, const V3d& P, double thetamax, double u, double v) {
    if (t <= 1e-9) return;
    double th = std::atan2(P.y, P.x);
    if (th < 0) th += 2 * kPi;
    if (th > thetamax + 1e-12) return;
    hits.push_back(Hit{float(t), float(u >= 0 ? u : th / thetamax), float(v), &q});
  };
  auto quadratic = [](double A, double B, double C, double& t0, double& t1) {
    double disc = B * B - 4 * A * C;
    if (disc < 0 || A == 0) return false;
    double s = std::sqrt(disc), qq = B < 0 ? -0.5 * (B - s) : -0.5 * (B + s);
    t0 = qq / A, t1 = C / qq;
    if (t0 > t1) std::swap(t0, t1);
    return true;
  };
  switch (p.kind) {
    case QuadricKind::Sphere: {
      double r = std::abs(a[0]), zmin = std::max(std::min(a[1], a[2]), -r), zmax = std::min(std::max(a[1], a[2]), r);
      double t0, t1;
      if (!quadratic(d.length2(), 2 * o.dot(d), o.length2() - r * r, t0, t1)) return true;
      double p0 = std::asin(zmin / r), p1 = std::asin(zmax / r);
      for (double t : {t0, t1}) {
        V3d P = o + d * t;
        if (P.z < zmin || P.z > zmax) continue;
        double ph = std::asin(std::clamp(P.z / r, -1.0, 1.0));
        keep(t, P, radians(a[3]), -1, (ph - p0) / (p1 - p0));
      }
      return true;
    }
    case QuadricKind::Cylinder: {
      double r = a[0], t0, t1;
      if (!quadratic(d.x * d.x + d.y * d.y, 2 * (o.x * d.x + o.y * d.y), o.x * o.x + o.y * o.y - r * r, t0, t1))
        return true;
      for (double t : {t0, t1}) {
        V3d P = o + d * t;
        double zl = std::min(a[1], a[2]), zh = std::max(a[1], a[2]);
        if (P.z < zl || P.z > zh) continue;
        keep(t, P, radians(a[3]), -1, (P.z - a[1]) / (a[2] - a[1]));
      }
      return true;
    }
    case QuadricKind::Disk: {
      if (d.z == 0) return true;
      double t = (a[0] - o.z) / d.z;
      V3d P = o + d * t;
      double rr = std::hypot(P.x, P.y);
      if (rr > a[1]) return true;
      keep(t, P, radians(a[2]), -1, 1 - rr / a[1]);
      return true;
    }
    case QuadricKind::Cone: {
      // x^2 + y^2 = (r (1 - z/h))^2
      double h = a[0], r = a[1], k = r / h;
      double A = d.x * d.x + d.y * d.y - k * k * d.z * d.z;
      double B = 2 * (o.x * d.x + o.y * d.y) + 2 * k * k * (h - o.z) * d.z;
      double C = o.x * o.x + o.y * o.y - k * k * (h - o.z) * (h - o.z);
      double t0, t1;
      if (!quadratic(A, B, C, t0, t1)) return true;
      for (double t : {t0, t1}) {
        V3d P = o + d * t;
        double v = P.z / h;
        if (v < 0 || v > 1) continue;
        keep(t, P, radians(a[2]), -1, v);
      }
      return true;
    }
    default:
      why = q.typeName();
      return false;
  }
}

bool hitPatch(const BilinearPatch& b, const V3d& o, const V3d& d, std::vector<Hit>& hits, std::string&) {
  // Exact ray / bilinear patch: for the line from A(u) = lerp(P00, P10, u) to
  // B(u) = lerp(P01, P11, u) to meet the ray, (A - o, B - A, d) must be
  // coplanar: a quadratic in u. Then v and t by least squares.
  const V3d P00(b.corner(0).P), P10(b.corner(1).P), P01(b.corner(2).P), P11(b.corner(3).P);
  const V3d a0 = P00 - o, a1 = P10 - P00, b0 = P01 - P00, b1 = P11 - P01 - P10 + P00;
  const double c0 = a0.cross(b0).dot(d), c1 = (a0.cross(b1) + a1.cross(b0)).dot(d), c2 = a1.cross(b1).dot(d);
  double us[2];
  int nu = 0;
  const double scale = std::abs(c0) + std::abs(c1) + std::abs(c2);
  if (std::abs(c2) <= 1e-12 * scale) {
    if (std::abs(c1) > 1e-300) us[nu++] = -c0 / c1;
  } else {
    double disc = c1 * c1 - 4 * c2 * c0;
    if (disc >= 0) {
      double sq = std::sqrt(disc), q = c1 < 0 ? -0.5 * (c1 - sq) : -0.5 * (c1 + sq);
      us[nu++] = q / c2;
      if (q != 0) us[nu++] = c0 / q;
    }
  }
  const double eps = 1e-9;
  for (int k = 0; k < nu; ++k) {
    double u = us[k];
    if (u < -eps || u > 1 + eps) continue;
    V3d A = a0 + a1 * u, E = b0 + b1 * u;
    // o + t d = o + A + v E
    double dd = d.dot(d), de = d.dot(E), ee = E.dot(E), da = d.dot(A), ea = E.dot(A);
    double det = dd * ee - de * de;
    if (std::abs(det) < 1e-30) continue;
    double t = (da * ee - de * ea) / det, v = (de * da - dd * ea) / det;
    if (v < -eps || v > 1 + eps || t <= 1e-9) continue;
    hits.push_back(Hit{float(t), float(std::clamp(u, 0.0, 1.0)), float(std::clamp(v, 0.0, 1.0)), &b});
  }
  return true;
}

}  // namespace

ReferenceResult renderReference(const Scene& scene, int spp, int threads, Diagnostics& diag) {
  auto t0 = std::chrono::steady_clock::now();
  const Options& opts = scene.options;
  const Camera cam(opts);
  ReferenceResult res;
  FrameBuffer& fb = res.image;
  fb.width = opts.xres, fb.height = opts.yres;
  const size_t npix = size_t(fb.width) * size_t(fb.height);
  std::vector<double> acc(npix * 4, 0.0), wsum(npix, 0.0);

  // Camera-space rays through raster points; object-space per quadric.
  const bool persp = cam.perspective();
  auto ray = [&](double rx, double ry, V3d& o, V3d& d) {
    double sx = cam.left() + rx / cam.xres() * (cam.right() - cam.left());
    double sy = cam.top() - ry / cam.yres() * (cam.top() - cam.bottom());
    if (persp) {
      double t = std::tan(radians(opts.fov) * 0.5);
      o = V3d(0, 0, 0);
      d = V3d(sx * t, sy * t, 1);
    } else {
      o = V3d(sx, sy, 0);
      d = V3d(0, 0, 1);
    }
  };
  std::vector<M44d> inv(scene.surfaces.size());
  for (size_t i = 0; i < scene.surfaces.size(); ++i)
    if (auto* q = dynamic_cast<const Quadric*>(scene.surfaces[i].get())) inv[i] = q->objectToCamera().inverse();

  // Which surfaces can a ray through row y, column x hit: raster bounds of
  // each surface (everything, for a surface crossing the eye plane).
  std::vector<std::vector<int>> rows(size_t(fb.height));
  std::vector<Box2f> rbox(scene.surfaces.size());
  for (size_t k = 0; k < scene.surfaces.size(); ++k) {
    Box3f b = scene.surfaces[k]->bound(0, 1, 0, 1);
    Box2f r;
    if (persp && b.min.z <= 1e-6f) {
      r = Box2f(V2f(-1e30f), V2f(1e30f));
    } else {
      for (int c = 0; c < 8; ++c) {
        V3f q((c & 1) ? b.max.x : b.min.x, (c & 2) ? b.max.y : b.min.y, (c & 4) ? b.max.z : b.min.z);
        V3f p = cam.toRaster(q);
        r.extendBy(V2f(p.x, p.y));
      }
      r.min -= V2f(1.f), r.max += V2f(1.f);
    }
    rbox[k] = r;
    int y0 = std::max(0, int(std::floor(std::max(r.min.y, -1.f)))), y1 = std::min(fb.height - 1, int(std::min(r.max.y, 1e9f)));
    for (int y = y0; y <= y1; ++y) rows[size_t(y)].push_back(int(k));
  }

  ShadingHost host(ColorManager::fromFile(""), diag, {});
  const float near = cam.nearClip(), far = cam.farClip();
  const int mx = filterMargin(opts.filter.xwidth), my = filterMargin(opts.filter.ywidth);
  struct Local {
    Grid g;
    ShadingSystem::Scratch scratch;
    Stats st;
    std::vector<Hit> hits;
  };
  tbb::enumerable_thread_specific<Local> locals;
  std::atomic<bool> unsupported{false};
  std::string why;
  std::mutex whyMu;
  tbb::task_arena arena(threads > 0 ? threads : tbb::this_task_arena::max_concurrency());
  // Rows are independent: each writes the splats of its own pixel row into
  // a per-row buffer, merged afterwards in order (deterministic).
  std::vector<std::vector<double>> rowAcc(size_t(fb.height)), rowW(size_t(fb.height));
  arena.execute([&] {
    tbb::parallel_for(0, fb.height, [&](int py) {
      Local& L = locals.local();
      auto& ra = rowAcc[size_t(py)];
      auto& rw = rowW[size_t(py)];
      ra.assign(size_t(fb.width) * size_t(2 * my + 1) * 4, 0.0);
      rw.assign(size_t(fb.width) * size_t(2 * my + 1), 0.0);
      for (int px = 0; px < fb.width; ++px)
        for (int j = 0; j < spp; ++j)
          for (int i = 0; i < spp; ++i) {
            double rx = px + (i + 0.5) / spp, ry = py + (j + 0.5) / spp;
            V3d o, d;
            ray(rx, ry, o, d);
            L.hits.clear();
            for (int kk : rows[size_t(py)]) {
              const size_t k = size_t(kk);
              if (rx < rbox[k].min.x || rx > rbox[k].max.x) continue;
              const Surface* s = scene.surfaces[k].get();
              std::string w;
              bool ok = true;
              if (auto* q = dynamic_cast<const Quadric*>(s)) {
                V3d oo, dd;
                inv[k].multVecMatrix(o, oo);
                inv[k].multDirMatrix(d, dd);
                size_t before = L.hits.size();
                ok = hitQuadric(*q, oo, dd, L.hits, w);
                // t is shared between object and camera space (affine map).
                (void)before;
              } else if (auto* b = dynamic_cast<const BilinearPatch*>(s)) {
                ok = hitPatch(*b, o, d, L.hits, w);
              } else {
                ok = false;
                w = s->typeName();
              }
              if (!ok && !unsupported.exchange(true)) {
                std::lock_guard<std::mutex> lock(whyMu);
                why = w;
              }
            }
            std::sort(L.hits.begin(), L.hits.end(), [](const Hit& a, const Hit& b) { return a.t < b.t; });
            C3f col(0.f), op(0.f);
            for (const Hit& h : L.hits) {
              V3d P = o + d * double(h.t);
              if (P.z < near || P.z > far) continue;
              // Shade the hit: a two-point grid (the SDK wants neighbours).
              Grid& g = L.g;
              g.resize(1, 0);
              const Surface& s = *h.surf;
              for (int k = 0; k < 2; ++k) {
                V3f Pq, du, dv;
                s.eval(h.u, h.v, Pq, du, dv);
                g.P[size_t(k)] = V3f(float(P.x), float(P.y), float(P.z));
                g.dPdu[size_t(k)] = du;
                g.dPdv[size_t(k)] = dv;
                g.u[size_t(k)] = h.u;
                g.v[size_t(k)] = h.v;
              }
              s.fillVariables(g);
              const Attributes& a = s.attributes();
              g.twoSided = a.sides != 1;
              g.matte = a.matte;
              g.flipFacing = s.flipNormals();
              g.orthographic = !persp;
              // Sides 1: a back-facing hit is not seen.
              if (!g.twoSided && g.Ng[0].dot(V3f(float(d.x), float(d.y), float(d.z))) > 0) continue;
              ShadingSystem::shade(g, a, scene.defaultSurface.get(), host.abi(), L.scratch, L.st);
              C3f ci = g.Ci[0], oi = g.Oi[0];
              col += (C3f(1.f) - op) * ci;
              op += (C3f(1.f) - op) * (g.matte ? C3f(0.f) : oi);
              if (std::min({op.x, op.y, op.z}) >= opts.limits.opacityThreshold) break;
            }
            float alpha = (op.x + op.y + op.z) / 3.f;
            // Splat through the pixel filter into this row's window.
            for (int qy = -my; qy <= my; ++qy)
              for (int qx = px - mx; qx <= px + mx; ++qx) {
                if (qx < 0 || qx >= fb.width) continue;
                float wgt = filterWeight(opts.filter, float(rx - (qx + 0.5)), float(ry - (py + qy + 0.5)));
                if (wgt == 0.f) continue;
                size_t idx = size_t(qy + my) * size_t(fb.width) + size_t(qx);
                ra[idx * 4 + 0] += wgt * col.x;
                ra[idx * 4 + 1] += wgt * col.y;
                ra[idx * 4 + 2] += wgt * col.z;
                ra[idx * 4 + 3] += wgt * alpha;
                rw[idx] += wgt;
              }
          }
    });
  });
  for (int py = 0; py < fb.height; ++py)
    for (int qy = -my; qy <= my; ++qy) {
      int y = py + qy;
      if (y < 0 || y >= fb.height) continue;
      for (int x = 0; x < fb.width; ++x) {
        size_t idx = size_t(qy + my) * size_t(fb.width) + size_t(x), pix = size_t(y) * size_t(fb.width) + size_t(x);
        for (int c = 0; c < 4; ++c) acc[pix * 4 + size_t(c)] += rowAcc[size_t(py)][idx * 4 + size_t(c)];
        wsum[pix] += rowW[size_t(py)][idx];
      }
    }
  fb.rgba.resize(npix * 4);
  fb.z.assign(npix, 0.f);
  for (size_t p = 0; p < npix; ++p)
    for (int c = 0; c < 4; ++c) fb.rgba[p * 4 + size_t(c)] = wsum[p] != 0 ? float(acc[p * 4 + size_t(c)] / wsum[p]) : 0.f;
  res.supported = !unsupported.load();
  res.unsupported = why;
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace spangle::bench
