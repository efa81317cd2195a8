#include "edit/render.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

#include <opencv2/imgcodecs.hpp>

namespace ensemble::edit {
namespace {

constexpr double kNearM = 1e-3;
constexpr double kAmbient = 0.3;
constexpr double kPi = std::numbers::pi;

// A pinhole camera: p_in_cam = cam_from_world * (p_in_world − eye), OpenCV axes.
struct Pinhole {
  Eigen::Matrix3d cam_from_world;  // rows: right, down, forward
  Eigen::Vector3d eye;
  double focal_px, cx, cy;
  int width, height;

  explicit Pinhole(const RenderView& v)
      : eye(v.eye_in_world), width(v.width_px), height(v.height_px) {
    const Eigen::Vector3d forward = (v.target_in_world - v.eye_in_world).normalized();
    const Eigen::Vector3d right = forward.cross(v.up_in_world).normalized();
    cam_from_world.row(0) = right;
    cam_from_world.row(1) = forward.cross(right);
    cam_from_world.row(2) = forward;
    focal_px = 0.5 * height / std::tan(0.5 * v.vertical_fov_deg * kPi / 180);
    cx = 0.5 * (width - 1);
    cy = 0.5 * (height - 1);
  }
};

double Square(double v) {
  return v * v;
}

struct ScreenPoint {
  double u, v, inv_z;
};

class Rasterizer {
 public:
  Rasterizer(const Pinhole& camera, cv::Mat3b& image, cv::Mat1f& inv_depth)
      : camera_(camera), image_(image), inv_depth_(inv_depth) {}

  // A triangle in camera coordinates, clipped at the near plane (Sutherland–Hodgman).
  void Draw(const std::array<Eigen::Vector3d, 3>& p, const cv::Vec3b& bgr) {
    std::array<Eigen::Vector3d, 4> poly;
    int n = 0;
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d& a = p[i];
      const Eigen::Vector3d& b = p[(i + 1) % 3];
      const bool a_in = a.z() >= kNearM, b_in = b.z() >= kNearM;
      if (a_in) poly[n++] = a;
      if (a_in != b_in) poly[n++] = a + (kNearM - a.z()) / (b.z() - a.z()) * (b - a);
    }
    for (int k = 1; k + 1 < n; ++k)
      Fill(Project(poly[0]), Project(poly[k]), Project(poly[k + 1]), bgr);
  }

 private:
  ScreenPoint Project(const Eigen::Vector3d& p) const {
    const double iz = 1 / p.z();
    return {camera_.focal_px * p.x() * iz + camera_.cx, camera_.focal_px * p.y() * iz + camera_.cy,
            iz};
  }

  // Barycentric fill over the bounding box; 1/z is affine in the image, so is interpolated as such.
  void Fill(const ScreenPoint& a, const ScreenPoint& b, const ScreenPoint& c,
            const cv::Vec3b& bgr) {
    const double area = (b.u - a.u) * (c.v - a.v) - (b.v - a.v) * (c.u - a.u);
    if (!(std::abs(area) > 1e-12)) return;
    const int x0 =
        int(std::ceil(std::clamp(std::min({a.u, b.u, c.u}), -1.0, double(camera_.width))));
    const int x1 =
        int(std::floor(std::clamp(std::max({a.u, b.u, c.u}), -1.0, camera_.width - 1.0)));
    const int y0 =
        int(std::ceil(std::clamp(std::min({a.v, b.v, c.v}), -1.0, double(camera_.height))));
    const int y1 =
        int(std::floor(std::clamp(std::max({a.v, b.v, c.v}), -1.0, camera_.height - 1.0)));
    if (x0 > x1 || y0 > y1) return;
    // Weight of the vertex opposite edge (p, q): w = A u + B v + C, 1 at the vertex, 0 on the edge.
    struct Linear {
      double a, b, c;
    };
    auto opposite = [area](const ScreenPoint& p, const ScreenPoint& q) {
      const double ca = -(q.v - p.v) / area, cb = (q.u - p.u) / area;
      return Linear{ca, cb, -(ca * p.u + cb * p.v)};
    };
    const std::array<Linear, 3> w{opposite(b, c), opposite(c, a), opposite(a, b)};
    const Linear iz{w[0].a * a.inv_z + w[1].a * b.inv_z + w[2].a * c.inv_z,
                    w[0].b * a.inv_z + w[1].b * b.inv_z + w[2].b * c.inv_z,
                    w[0].c * a.inv_z + w[1].c * b.inv_z + w[2].c * c.inv_z};
    constexpr double kEps = -1e-9;
    for (int y = y0; y <= y1; ++y) {
      double w0 = w[0].a * x0 + w[0].b * y + w[0].c, w1 = w[1].a * x0 + w[1].b * y + w[1].c;
      double w2 = w[2].a * x0 + w[2].b * y + w[2].c, z = iz.a * x0 + iz.b * y + iz.c;
      float* depth = inv_depth_[y];
      cv::Vec3b* pixel = image_[y];
      for (int x = x0; x <= x1; ++x) {
        if (w0 >= kEps && w1 >= kEps && w2 >= kEps && float(z) > depth[x]) {
          depth[x] = float(z);
          pixel[x] = bgr;
        }
        w0 += w[0].a, w1 += w[1].a, w2 += w[2].a, z += iz.a;
      }
    }
  }

  const Pinhole& camera_;
  cv::Mat3b& image_;
  cv::Mat1f& inv_depth_;
};

// The floor tile z = 0 over [lo, hi], ray cast per pixel; grid lines at whole metres, about a
// pixel wide (distance to the line over the gradient of the floor coordinate in the image).
void DrawFloor(const Pinhole& cam, const Eigen::Vector2d& lo, const Eigen::Vector2d& hi,
               cv::Mat3b& image, cv::Mat1f& inv_depth) {
  const Eigen::Vector3d right = cam.cam_from_world.row(0).transpose() / cam.focal_px;
  const Eigen::Vector3d down = cam.cam_from_world.row(1).transpose() / cam.focal_px;
  const Eigen::Vector3d forward = cam.cam_from_world.row(2).transpose();
  const double ex = cam.eye.x(), ey = cam.eye.y(), ez = cam.eye.z(), neg_inv_ez = -1 / ez;
  for (int y = 0; y < cam.height; ++y) {
    const Eigen::Vector3d row = forward + (y - cam.cy) * down - cam.cx * right;
    float* depth = inv_depth[y];
    cv::Vec3b* pixel = image[y];
    for (int x = 0; x < cam.width; ++x) {
      const double rx = row.x() + x * right.x(), ry = row.y() + x * right.y();
      const double rz = row.z() + x * right.z();
      const double inv_rz = 1 / rz;
      const double t = -ez * inv_rz;  // the hit's depth along the optical axis
      if (!(t > kNearM) || !std::isfinite(t)) continue;
      const double hx = ex + t * rx, hy = ey + t * ry;
      if (hx < lo.x() || hx > hi.x() || hy < lo.y() || hy > hi.y()) continue;
      // d hit / d pixel = t d(ray) + d(t) ray, with d(t) = ez d(ray.z) / ray.z²; pixels a metre.
      const double su = ez * inv_rz * inv_rz * right.z(), sv = ez * inv_rz * inv_rz * down.z();
      const float px_x =
          1 / std::sqrt(float(Square(t * right.x() + su * rx) + Square(t * down.x() + sv * rx)));
      const float px_y =
          1 / std::sqrt(float(Square(t * right.y() + su * ry) + Square(t * down.y() + sv * ry)));
      // The coverage of a line about a pixel wide; lines under 9 pixels apart fade out.
      const float cover_x = std::max(0.f, 1 - float(std::abs(hx - std::floor(hx + 0.5))) * px_x) *
                            std::clamp((px_x - 3) / 6, 0.f, 1.f);
      const float cover_y = std::max(0.f, 1 - float(std::abs(hy - std::floor(hy + 0.5))) * px_y) *
                            std::clamp((px_y - 3) / 6, 0.f, 1.f);
      const float coverage = std::max(cover_x, cover_y);
      depth[x] = float(rz * neg_inv_ez);
      for (int ch = 0; ch < 3; ++ch) {
        pixel[x][ch] = uchar(kRenderFloorBgr[ch] +
                             coverage * (kRenderGridBgr[ch] - kRenderFloorBgr[ch]) + 0.5);
      }
    }
  }
}

}  // namespace

Status RenderView::Validate() const {
  if (!eye_in_world.allFinite() || !target_in_world.allFinite() || !up_in_world.allFinite() ||
      !std::isfinite(vertical_fov_deg)) {
    return InvalidArgument("render view: eye, target, up and field of view must be finite");
  }
  const Eigen::Vector3d sight = target_in_world - eye_in_world;
  if (sight.norm() < 1e-9) return InvalidArgument("render view: the eye is at the target");
  if (up_in_world.norm() < 1e-12 ||
      sight.normalized().cross(up_in_world.normalized()).norm() < 1e-6) {
    return InvalidArgument("render view: `up` is zero or along the line of sight");
  }
  if (!(vertical_fov_deg > 0 && vertical_fov_deg < 180)) {
    return InvalidArgument("render view: vertical_fov_deg must be in (0, 180), got " +
                           std::to_string(vertical_fov_deg));
  }
  if (width_px < 1 || height_px < 1 || width_px > 16384 || height_px > 16384) {
    return InvalidArgument("render view: image size must be 1 to 16384 pixels a side, got " +
                           std::to_string(width_px) + "x" + std::to_string(height_px));
  }
  return Status::Ok();
}

Eigen::AlignedBox3d BoundsOf(const std::vector<ColoredMesh>& meshes) {
  Eigen::AlignedBox3d box;  // empty
  for (const ColoredMesh& m : meshes) {
    if (m.mesh == nullptr) continue;
    for (const Eigen::Vector3f& v : m.mesh->vertices_in_world) {
      if (v.allFinite()) box.extend(v.cast<double>());
    }
  }
  return box;
}

cv::Mat RenderMeshes(const std::vector<ColoredMesh>& meshes, const RenderView& view) {
  const Status valid = view.Validate();
  ENSEMBLE_CHECK(valid.ok(), valid.message());
  const Pinhole camera(view);
  cv::Mat3b image(view.height_px, view.width_px, kRenderBackgroundBgr);
  cv::Mat1f inv_depth(view.height_px, view.width_px, 0.0f);  // 0: nothing drawn

  const Eigen::AlignedBox3d bounds = BoundsOf(meshes);
  Eigen::Vector2d lo = view.target_in_world.head<2>(), hi = lo;
  if (bounds.isEmpty()) {
    lo.array() -= 5, hi.array() += 5;
  } else {
    lo = lo.cwiseMin(bounds.min().head<2>()).array() - 2;
    hi = hi.cwiseMax(bounds.max().head<2>()).array() + 2;
  }
  DrawFloor(camera, lo.array().floor(), hi.array().ceil(), image, inv_depth);

  // A light from behind the camera and above it (camera axes: y down), two-sided.
  const Eigen::Vector3d light = Eigen::Vector3d(0.3, -0.6, -1).normalized();
  Rasterizer rasterizer(camera, image, inv_depth);
  std::vector<Eigen::Vector3d> in_cam;
  std::vector<char> finite;
  for (const ColoredMesh& m : meshes) {
    ENSEMBLE_CHECK(m.mesh != nullptr, "RenderMeshes: a ColoredMesh without a mesh");
    const auto& vertices = m.mesh->vertices_in_world;
    in_cam.resize(vertices.size());
    finite.resize(vertices.size());
    for (std::size_t i = 0; i < vertices.size(); ++i) {
      in_cam[i] = camera.cam_from_world * (vertices[i].cast<double>() - camera.eye);
      finite[i] = in_cam[i].allFinite();
    }
    for (const auto& face : m.mesh->faces) {
      if (face[0] >= vertices.size() || face[1] >= vertices.size() || face[2] >= vertices.size() ||
          !finite[face[0]] || !finite[face[1]] || !finite[face[2]]) {
        continue;
      }
      const std::array<Eigen::Vector3d, 3> p{in_cam[face[0]], in_cam[face[1]], in_cam[face[2]]};
      if (p[0].z() < kNearM && p[1].z() < kNearM && p[2].z() < kNearM) continue;
      const Eigen::Vector3d normal = (p[1] - p[0]).cross(p[2] - p[0]);
      const double norm = normal.norm();
      if (!(norm > 0)) continue;
      const double shade = kAmbient + (1 - kAmbient) * std::abs(normal.dot(light)) / norm;
      rasterizer.Draw(p, cv::Vec3b(cv::saturate_cast<uchar>(m.bgr[0] * shade),
                                   cv::saturate_cast<uchar>(m.bgr[1] * shade),
                                   cv::saturate_cast<uchar>(m.bgr[2] * shade)));
    }
  }
  return image;
}

RenderView ViewOf(const Eigen::AlignedBox3d& scene_in_world, int width_px, int height_px,
                  double azimuth_deg, double elevation_deg) {
  const Eigen::AlignedBox3d box =
      scene_in_world.isEmpty()
          ? Eigen::AlignedBox3d(Eigen::Vector3d(-1, -1, 0), Eigen::Vector3d(1, 1, 2))
          : scene_in_world;
  RenderView view;
  view.width_px = width_px;
  view.height_px = height_px;
  view.target_in_world = box.center();
  const double radius = std::max(0.5 * box.diagonal().norm(), 0.1);
  const double half_v = 0.5 * view.vertical_fov_deg * kPi / 180;
  const double half_h = std::atan(std::tan(half_v) * width_px / std::max(1, height_px));
  const double distance = 1.05 * radius / std::sin(std::min(half_v, half_h));
  const double az = azimuth_deg * kPi / 180, el = elevation_deg * kPi / 180;
  view.eye_in_world =
      view.target_in_world + distance * Eigen::Vector3d(std::cos(el) * std::cos(az),
                                                        std::cos(el) * std::sin(az), std::sin(el));
  return view;
}

Status WritePng(const cv::Mat& image, const std::string& path) {
  if (image.empty() || image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3)) {
    return InvalidArgument("cannot write " + path +
                           ": expected a non-empty 8-bit grey or BGR image");
  }
  bool written = false;
  try {
    written = cv::imwrite(path, image);
  } catch (const cv::Exception& e) {
    return IoError("cannot write " + path + ": " + e.what());
  }
  if (!written) {
    return IoError("cannot write " + path + " (does its directory exist, and is it writable?)");
  }
  return Status::Ok();
}

}  // namespace ensemble::edit
