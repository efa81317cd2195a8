// Triangle rasterization shared by the gaze steps that z-buffer a mesh (frontal_image.cc,
// face_grid.cc).
#pragma once

#include <algorithm>
#include <cmath>

#include <Eigen/Core>

namespace ensemble::gaze {

// A triangle's 2D rasterization over integer points (pixel centres) in [x0, x1) × [y0, y1):
// calls fn(x, y, b0, b1, b2) with the barycentric weights of every point inside it.
template <typename Fn>
void RasterizeTriangle(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c,
                       int x0, int y0, int x1, int y1, Fn&& fn) {
  const double area = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
  if (!(std::abs(area) > 1e-12)) return;
  const int bx0 = std::max(x0, static_cast<int>(std::ceil(std::min({a.x(), b.x(), c.x()}))));
  const int bx1 = std::min(x1 - 1, static_cast<int>(std::floor(std::max({a.x(), b.x(), c.x()}))));
  const int by0 = std::max(y0, static_cast<int>(std::ceil(std::min({a.y(), b.y(), c.y()}))));
  const int by1 = std::min(y1 - 1, static_cast<int>(std::floor(std::max({a.y(), b.y(), c.y()}))));
  const double inv = 1.0 / area;
  for (int y = by0; y <= by1; ++y) {
    for (int x = bx0; x <= bx1; ++x) {
      const double w0 = ((b.x() - x) * (c.y() - y) - (b.y() - y) * (c.x() - x)) * inv;
      const double w1 = ((c.x() - x) * (a.y() - y) - (c.y() - y) * (a.x() - x)) * inv;
      const double w2 = 1.0 - w0 - w1;
      if (w0 < -1e-9 || w1 < -1e-9 || w2 < -1e-9) continue;
      fn(x, y, w0, w1, w2);
    }
  }
}

}  // namespace ensemble::gaze
