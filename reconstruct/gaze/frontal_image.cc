#include "reconstruct/gaze/frontal_image.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

#include <opencv2/imgproc.hpp>

#include "core/parallel.h"
#include "reconstruct/gaze/rasterize.h"

namespace ensemble::gaze {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// One view prepared for painting: its camera as matrices and its z-buffer over the image region
// where the face appears.
struct PreparedView {
  bool usable = false;
  Eigen::Matrix3d rotation;
  Eigen::Vector3d translation;
  Eigen::Vector3d centre_in_world;
  const Intrinsics* intrinsics = nullptr;
  const cv::Mat* image = nullptr;
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;              // the z-buffer's region, [x0, x1) × [y0, y1)
  std::vector<float> zbuffer;                      // camera-frame z (m), +inf where nothing
  std::vector<Eigen::Vector3d> surface_projected;  // the surface's vertices: (u, v, z)
  float ZAt(int x, int y) const {
    if (x < x0 || y < y0 || x >= x1 || y >= y1) return kInf;
    return zbuffer[static_cast<std::size_t>(y - y0) * (x1 - x0) + (x - x0)];
  }
};

// Every vertex of `mesh` in `view`'s pixels and depth: (u, v, z), z <= 0 behind the camera.
std::vector<Eigen::Vector3d> Project(const TriangleMesh& mesh, const Intrinsics& intrinsics,
                                     const PreparedView& view) {
  std::vector<Eigen::Vector3d> projected(mesh.vertices_in_world.size());
  for (std::size_t i = 0; i < projected.size(); ++i) {
    const Eigen::Vector3d p_in_cam =
        view.rotation * mesh.vertices_in_world[i].cast<double>() + view.translation;
    const auto pixel = intrinsics.PixelFromCam(p_in_cam);
    projected[i] =
        pixel ? Eigen::Vector3d(pixel->x(), pixel->y(), p_in_cam.z()) : Eigen::Vector3d(0, 0, -1);
  }
  return projected;
}

void AddToZBuffer(const TriangleMesh& mesh, const std::vector<Eigen::Vector3d>& projected,
                  PreparedView* view) {
  const int width = view->x1 - view->x0;
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3d& a = projected[f[0]];
    const Eigen::Vector3d& b = projected[f[1]];
    const Eigen::Vector3d& c = projected[f[2]];
    // A triangle that reaches behind the camera is not clipped but left out: nothing stands
    // within centimetres of a studio camera.
    if (a.z() <= 0.01 || b.z() <= 0.01 || c.z() <= 0.01) continue;
    if (std::max({a.x(), b.x(), c.x()}) < view->x0 - 1 ||
        std::min({a.x(), b.x(), c.x()}) > view->x1 ||
        std::max({a.y(), b.y(), c.y()}) < view->y0 - 1 ||
        std::min({a.y(), b.y(), c.y()}) > view->y1) {
      continue;
    }
    RasterizeTriangle(
        a.head<2>(), b.head<2>(), c.head<2>(), view->x0, view->y0, view->x1, view->y1,
        [&](int x, int y, double w0, double w1, double w2) {
          const float z = static_cast<float>(w0 * a.z() + w1 * b.z() + w2 * c.z());
          float& slot =
              view->zbuffer[static_cast<std::size_t>(y - view->y0) * width + (x - view->x0)];
          slot = std::min(slot, z);
        });
  }
}

// Bilinear sample of an 8-bit image (1 or 3 channels) at (x, y); the caller keeps (x, y) at
// least one pixel inside.
Eigen::Vector3f Sample(const cv::Mat& image, double x, double y) {
  const int ix = static_cast<int>(std::floor(x)), iy = static_cast<int>(std::floor(y));
  const float fx = static_cast<float>(x - ix), fy = static_cast<float>(y - iy);
  const int channels = image.channels();
  const std::uint8_t* r0 = image.ptr<std::uint8_t>(iy) + ix * channels;
  const std::uint8_t* r1 = image.ptr<std::uint8_t>(iy + 1) + ix * channels;
  Eigen::Vector3f out;
  for (int c = 0; c < 3; ++c) {
    const int k = channels == 1 ? 0 : c;
    const float top = r0[k] + fx * (r0[channels + k] - r0[k]);
    const float bottom = r1[k] + fx * (r1[channels + k] - r1[k]);
    out[c] = top + fy * (bottom - top);
  }
  return out;
}

// Push-pull interpolation (Gortler et al.'s Lumigraph hole filling): the weighted colours are
// averaged down a pyramid until every coarse pixel has some weight, and holes take the coarser
// level's colour on the way back up. `weight` is 1 at known pixels, 0 at holes.
cv::Mat PushPull(const cv::Mat& colour /*CV_32FC3*/, const cv::Mat& weight /*CV_32FC1*/) {
  if (colour.rows <= 1 && colour.cols <= 1) return colour.clone();
  cv::Mat weight3;
  cv::merge(std::vector<cv::Mat>{weight, weight, weight}, weight3);
  cv::Mat premultiplied;
  cv::multiply(colour, weight3, premultiplied);
  // Area averages of the premultiplied colour and of the weight: their ratio is the weighted
  // mean colour of each coarse pixel.
  const cv::Size coarse_size((colour.cols + 1) / 2, (colour.rows + 1) / 2);
  cv::Mat coarse_premultiplied, coarse_weight;
  cv::resize(premultiplied, coarse_premultiplied, coarse_size, 0, 0, cv::INTER_AREA);
  cv::resize(weight, coarse_weight, coarse_size, 0, 0, cv::INTER_AREA);
  cv::Mat coarse_weight3, coarse_colour;
  cv::merge(std::vector<cv::Mat>{coarse_weight, coarse_weight, coarse_weight}, coarse_weight3);
  cv::divide(coarse_premultiplied, cv::max(coarse_weight3, 1e-12), coarse_colour);
  // Confidence of a coarse pixel: 1 once a quarter of it is known.
  cv::Mat coarse_confidence = cv::min(coarse_weight * 4, 1.0);
  const cv::Mat filled_coarse = PushPull(coarse_colour, coarse_confidence);
  cv::Mat up;
  cv::resize(filled_coarse, up, colour.size(), 0, 0, cv::INTER_LINEAR);
  cv::Mat out = premultiplied + up.mul(cv::Scalar::all(1) - weight3);
  return out;
}

}  // namespace

Status FrontalImageOptions::Validate() const {
  if (!(pixels_per_mm > 0 && pixels_per_mm <= 50)) {
    return InvalidArgument("frontal image: pixels_per_mm must be in (0, 50], e.g. 4");
  }
  if (!(width_mm > 0 && height_mm > 0 && width_mm <= 1000 && height_mm <= 1000)) {
    return InvalidArgument(
        "frontal image: width_mm and height_mm must be in (0, 1000] mm, e.g. 140 × 160");
  }
  const double pixels = width_mm * pixels_per_mm * height_mm * pixels_per_mm;
  if (!(width_mm * pixels_per_mm >= 8 && height_mm * pixels_per_mm >= 8)) {
    return InvalidArgument(
        "frontal image: the window must be at least 8 × 8 pixels; raise "
        "pixels_per_mm or the window's size");
  }
  if (pixels > 64e6) {
    return InvalidArgument("frontal image: the window would have " +
                           std::to_string(static_cast<long long>(pixels)) +
                           " pixels (at most 64 million); lower pixels_per_mm or the window");
  }
  if (!std::isfinite(centre_y_mm) || !std::isfinite(centre_z_mm)) {
    return InvalidArgument("frontal image: centre_y_mm and centre_z_mm must be finite");
  }
  if (!(slab_front_mm > 0 && slab_behind_mm > 0 && std::isfinite(slab_front_mm) &&
        std::isfinite(slab_behind_mm))) {
    return InvalidArgument(
        "frontal image: slab_front_mm and slab_behind_mm must be positive and finite");
  }
  if (!(max_obliquity_deg > 0 && max_obliquity_deg < 90)) {
    return InvalidArgument("frontal image: max_obliquity_deg must be in (0, 90), e.g. 70");
  }
  if (min_views < 1 || min_views > 255) {
    return InvalidArgument("frontal image: min_views must be in [1, 255]");
  }
  if (!(obliquity_power >= 0 && obliquity_power <= 32)) {
    return InvalidArgument("frontal image: obliquity_power must be in [0, 32], e.g. 2");
  }
  if (!(occlusion_tolerance_mm >= 0 && occlusion_tolerance_mm <= 500)) {
    return InvalidArgument("frontal image: occlusion_tolerance_mm must be in [0, 500], e.g. 5");
  }
  if (!(max_fill_distance_mm >= 0 && std::isfinite(max_fill_distance_mm))) {
    return InvalidArgument("frontal image: max_fill_distance_mm must be >= 0 and finite");
  }
  if (!(min_coverage >= 0 && min_coverage <= 1)) {
    return InvalidArgument("frontal image: min_coverage must be in [0, 1], e.g. 0.2");
  }
  if (threads < 0) return InvalidArgument("frontal image: threads must be >= 0 (0: one per core)");
  return Status::Ok();
}

std::optional<Eigen::Vector3d> FrontalImage::SurfacePointInFace(double u, double v) const {
  const int x = static_cast<int>(std::lround(u)), y = static_cast<int>(std::lround(v));
  if (x_in_face_m.empty() || x < 0 || y < 0 || x >= x_in_face_m.cols || y >= x_in_face_m.rows) {
    return std::nullopt;
  }
  const float depth = x_in_face_m.at<float>(y, x);
  if (!std::isfinite(depth)) return std::nullopt;
  const Eigen::Vector2d yz = FaceFromPixel(u, v);
  return Eigen::Vector3d(depth, yz.x(), yz.y());
}

std::optional<Eigen::Vector3d> FrontalImage::SurfacePointInWorld(double u, double v) const {
  const auto p = SurfacePointInFace(u, v);
  if (!p) return std::nullopt;
  return face.world_from_face * *p;
}

Result<FrontalImage> RenderFrontalImage(const TriangleMesh& surface, const FaceFrame& face,
                                        const std::vector<GazeView>& views,
                                        const FrontalImageOptions& options,
                                        const TriangleMesh* occluders) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  if (surface.faces.empty()) return InvalidArgument("frontal image: the surface has no faces");
  if (views.empty()) return InvalidArgument("frontal image: no views given");
  for (std::size_t i = 0; i < views.size(); ++i) {
    const cv::Mat& image = views[i].image;
    if (image.empty() || image.depth() != CV_8U ||
        (image.channels() != 1 && image.channels() != 3)) {
      return InvalidArgument("frontal image: view " + std::to_string(i) +
                             " has no pixels or is not 8-bit grey or RGB");
    }
    if (image.cols != views[i].camera.intrinsics.width_px ||
        image.rows != views[i].camera.intrinsics.height_px) {
      return InvalidArgument("frontal image: view " + std::to_string(i) + "'s image is " +
                             std::to_string(image.cols) + "×" + std::to_string(image.rows) +
                             " but its camera's is " +
                             std::to_string(views[i].camera.intrinsics.width_px) + "×" +
                             std::to_string(views[i].camera.intrinsics.height_px));
    }
  }

  FrontalImage out;
  out.face = face;
  out.pixels_per_m = options.pixels_per_mm * 1000;
  out.left_m = (options.centre_y_mm - options.width_mm / 2) / 1000;
  out.top_m = (options.centre_z_mm + options.height_mm / 2) / 1000;
  const int cols =
      std::max(1, static_cast<int>(std::lround(options.width_mm * options.pixels_per_mm)));
  const int rows =
      std::max(1, static_cast<int>(std::lround(options.height_mm * options.pixels_per_mm)));
  const int threads = options.threads;

  // 1. The surface along −x: per pixel the nearest (largest x) front-facing surface in the slab,
  // and its interpolated normal.
  const Rigid3d face_from_world = face.world_from_face.Inverse();
  const Eigen::Matrix3d r_face = face_from_world.RotationMatrix();
  std::vector<Eigen::Vector3d> in_face(surface.vertices_in_world.size());
  std::vector<Eigen::Vector2d> in_pixels(in_face.size());
  for (std::size_t i = 0; i < in_face.size(); ++i) {
    in_face[i] = r_face * surface.vertices_in_world[i].cast<double>() + face_from_world.translation;
    in_pixels[i] = out.PixelFromFace(in_face[i]);
  }
  const std::vector<Eigen::Vector3f> normals = VertexNormals(surface);
  const double x_min = -options.slab_behind_mm / 1000, x_max = options.slab_front_mm / 1000;
  cv::Mat depth(rows, cols, CV_32FC1, cv::Scalar::all(-kInf));
  cv::Mat normal_in_face(rows, cols, CV_32FC3, cv::Scalar::all(0));
  cv::Mat triangle_of(rows, cols, CV_32SC1, cv::Scalar::all(-1));
  cv::Mat barycentric(rows, cols, CV_32FC2, cv::Scalar::all(0));
  for (std::size_t t = 0; t < surface.faces.size(); ++t) {
    const auto& f = surface.faces[t];
    const Eigen::Vector3d& a = in_face[f[0]];
    const Eigen::Vector3d& b = in_face[f[1]];
    const Eigen::Vector3d& c = in_face[f[2]];
    if ((b - a).cross(c - a).x() <= 0) continue;  // faces away from the frontal camera
    if (std::max({a.x(), b.x(), c.x()}) < x_min || std::min({a.x(), b.x(), c.x()}) > x_max) {
      continue;
    }
    const Eigen::Vector3f na = r_face.cast<float>() * normals[f[0]];
    const Eigen::Vector3f nb = r_face.cast<float>() * normals[f[1]];
    const Eigen::Vector3f nc = r_face.cast<float>() * normals[f[2]];
    RasterizeTriangle(in_pixels[f[0]], in_pixels[f[1]], in_pixels[f[2]], 0, 0, cols, rows,
                      [&](int x, int y, double w0, double w1, double w2) {
                        const double px = w0 * a.x() + w1 * b.x() + w2 * c.x();
                        if (px < x_min || px > x_max) return;
                        float& slot = depth.at<float>(y, x);
                        if (px <= slot) return;
                        slot = static_cast<float>(px);
                        const Eigen::Vector3f n =
                            (static_cast<float>(w0) * na + static_cast<float>(w1) * nb +
                             static_cast<float>(w2) * nc)
                                .normalized();
                        normal_in_face.at<cv::Vec3f>(y, x) = cv::Vec3f(n.x(), n.y(), n.z());
                        triangle_of.at<std::int32_t>(y, x) = static_cast<std::int32_t>(t);
                        barycentric.at<cv::Vec2f>(y, x) =
                            cv::Vec2f(static_cast<float>(w0), static_cast<float>(w1));
                      });
  }
  out.x_in_face_m = cv::Mat(rows, cols, CV_32FC1);
  std::vector<Eigen::Vector3d> hits;  // a sparse sample of the surface points, for view regions
  int surface_pixels = 0;
  for (int y = 0; y < rows; ++y) {
    for (int x = 0; x < cols; ++x) {
      const float d = depth.at<float>(y, x);
      const bool hit = d > -kInf;
      out.x_in_face_m.at<float>(y, x) = hit ? d : std::numeric_limits<float>::quiet_NaN();
      if (!hit) continue;
      ++surface_pixels;
      const bool border = x == 0 || y == 0 || x == cols - 1 || y == rows - 1;
      if (border || (x % 4 == 0 && y % 4 == 0)) {
        const Eigen::Vector2d yz = out.FaceFromPixel(x, y);
        hits.push_back(face.world_from_face * Eigen::Vector3d(d, yz.x(), yz.y()));
      }
    }
  }
  out.stats.surface_pixels = surface_pixels;
  out.stats.pixels_per_view.assign(views.size(), 0);
  if (surface_pixels == 0) {
    return NotFound("frontal image: no surface in the window (face-frame y–z window " +
                    std::to_string(options.width_mm) + "×" + std::to_string(options.height_mm) +
                    " mm, x in the slab); check the face frame and the window against the surface");
  }

  // 2. Each view's z-buffer over the region where the face's points appear.
  std::vector<PreparedView> prepared(views.size());
  ParallelFor(static_cast<int>(views.size()), threads, [&](int i) {
    const Camera& camera = views[i].camera;
    PreparedView& view = prepared[i];
    view.rotation = camera.cam_from_world.RotationMatrix();
    view.translation = camera.cam_from_world.translation;
    view.centre_in_world = camera.CentreInWorld();
    view.intrinsics = &camera.intrinsics;
    view.image = &views[i].image;
    double u0 = 1e30, v0 = 1e30, u1 = -1e30, v1 = -1e30;
    for (const Eigen::Vector3d& p : hits) {
      const auto pixel = camera.intrinsics.PixelFromCam(view.rotation * p + view.translation);
      if (!pixel) continue;
      u0 = std::min(u0, pixel->x());
      v0 = std::min(v0, pixel->y());
      u1 = std::max(u1, pixel->x());
      v1 = std::max(v1, pixel->y());
    }
    if (u1 < u0) return;
    constexpr double kMargin = 4;
    view.x0 = static_cast<int>(std::max(0.0, std::floor(u0 - kMargin)));
    view.y0 = static_cast<int>(std::max(0.0, std::floor(v0 - kMargin)));
    view.x1 =
        static_cast<int>(std::min<double>(camera.intrinsics.width_px, std::ceil(u1 + kMargin)));
    view.y1 =
        static_cast<int>(std::min<double>(camera.intrinsics.height_px, std::ceil(v1 + kMargin)));
    if (view.x1 - view.x0 < 2 || view.y1 - view.y0 < 2) return;
    view.usable = true;
    view.surface_projected = Project(surface, camera.intrinsics, view);
    if (!options.test_occlusion) return;
    view.zbuffer.assign(static_cast<std::size_t>(view.x1 - view.x0) * (view.y1 - view.y0), kInf);
    AddToZBuffer(surface, view.surface_projected, &view);
    if (occluders != nullptr) {
      AddToZBuffer(*occluders, Project(*occluders, camera.intrinsics, view), &view);
    }
  });

  // 3. Paint: every surface pixel blends the views that see its point.
  const double cos_max = std::cos(options.max_obliquity_deg * std::numbers::pi / 180);
  const double tan_max = std::tan(options.max_obliquity_deg * std::numbers::pi / 180);
  const double tolerance_m = options.occlusion_tolerance_mm / 1000;
  cv::Mat colour(rows, cols, CV_32FC3, cv::Scalar::all(0));
  cv::Mat painted(rows, cols, CV_32FC1, cv::Scalar::all(0));
  out.view_count = cv::Mat(rows, cols, CV_8UC1, cv::Scalar::all(0));
  const int view_n = static_cast<int>(views.size());
  std::vector<std::vector<int>> row_pixels_per_view(rows, std::vector<int>(view_n, 0));
  const int power = static_cast<int>(options.obliquity_power);
  const bool integer_power = power == options.obliquity_power;
  // The views each imaged triangle may be seen by (a vertex normal within the obliquity limit,
  // with some slack, and the triangle in front of the camera), so that a pixel tries only
  // those: a face is seen by 5–7 of 16 views.
  std::vector<char> triangle_used(surface.faces.size(), 0);
  for (int y = 0; y < rows; ++y) {
    for (int x = 0; x < cols; ++x) {
      const int t = triangle_of.at<std::int32_t>(y, x);
      if (t >= 0) triangle_used[t] = 1;
    }
  }
  std::vector<int> candidate_begin(surface.faces.size() + 1, 0);
  std::vector<int> candidates;
  const double cos_slack =
      std::cos(std::min(89.9, options.max_obliquity_deg + 5) * std::numbers::pi / 180);
  for (std::size_t t = 0; t < surface.faces.size(); ++t) {
    candidate_begin[t] = static_cast<int>(candidates.size());
    if (!triangle_used[t]) continue;
    const auto& f = surface.faces[t];
    for (int i = 0; i < view_n; ++i) {
      const PreparedView& view = prepared[i];
      if (!view.usable) continue;
      bool in_front = true, facing = false;
      for (int k = 0; k < 3; ++k) {
        in_front = in_front && view.surface_projected[f[k]].z() > 0;
        const Eigen::Vector3d v = surface.vertices_in_world[f[k]].cast<double>();
        const Eigen::Vector3d n = normals[f[k]].cast<double>();
        facing = facing || n.dot((view.centre_in_world - v).normalized()) >= cos_slack;
      }
      if (in_front && facing) candidates.push_back(i);
    }
  }
  candidate_begin[surface.faces.size()] = static_cast<int>(candidates.size());
  ParallelFor(rows, threads, [&](int y) {
    std::vector<int>& per_view = row_pixels_per_view[y];
    std::vector<int> contributing;
    for (int x = 0; x < cols; ++x) {
      const float d = depth.at<float>(y, x);
      if (!(d > -kInf)) continue;
      const Eigen::Vector2d yz = out.FaceFromPixel(x, y);
      const Eigen::Vector3d p = face.world_from_face * Eigen::Vector3d(d, yz.x(), yz.y());
      const cv::Vec3f nf = normal_in_face.at<cv::Vec3f>(y, x);
      const int triangle = triangle_of.at<std::int32_t>(y, x);
      const cv::Vec2f bary = barycentric.at<cv::Vec2f>(y, x);
      const double w0 = bary[0], w1 = bary[1], w2 = 1.0 - w0 - w1;
      const Eigen::Vector3d n =
          face.world_from_face.rotation * Eigen::Vector3d(nf[0], nf[1], nf[2]);
      Eigen::Vector3f sum = Eigen::Vector3f::Zero();
      double weight_sum = 0;
      contributing.clear();
      for (int k = candidate_begin[triangle]; k < candidate_begin[triangle + 1]; ++k) {
        const int i = candidates[k];
        const PreparedView& view = prepared[i];
        const Eigen::Vector3d to_camera = view.centre_in_world - p;
        const double distance = to_camera.norm();
        const double cos_theta = n.dot(to_camera) / distance;
        if (cos_theta < cos_max) continue;
        // The point's pixel and depth, interpolated from its triangle's projected corners (a
        // triangle of the face spans a few view pixels: lens and perspective are affine there).
        const auto& f = surface.faces[triangle];
        const Eigen::Vector3d& a = view.surface_projected[f[0]];
        const Eigen::Vector3d& b = view.surface_projected[f[1]];
        const Eigen::Vector3d& c = view.surface_projected[f[2]];
        const Eigen::Vector3d projected = w0 * a + w1 * b + w2 * c;
        const double u = projected.x(), v = projected.y(), z = projected.z();
        if (u < view.x0 || v < view.y0 || u >= view.x1 - 1 || v >= view.y1 - 1) continue;
        const double footprint_m = z / view.intrinsics->fx;  // one view pixel, at the point
        if (options.test_occlusion) {
          const int iu = static_cast<int>(u), iv = static_cast<int>(v);
          const float nearest = std::min({view.ZAt(iu, iv), view.ZAt(iu + 1, iv),
                                          view.ZAt(iu, iv + 1), view.ZAt(iu + 1, iv + 1)});
          const double tan_theta =
              std::min(tan_max, std::sqrt(std::max(0.0, 1 - cos_theta * cos_theta)) / cos_theta);
          if (z > nearest + tolerance_m + 1.5 * footprint_m * tan_theta) continue;
        }
        double weight = 1 / footprint_m;
        if (integer_power) {
          for (int m = 0; m < power; ++m) weight *= cos_theta;
        } else {
          weight *= std::pow(cos_theta, options.obliquity_power);
        }
        sum += static_cast<float>(weight) * Sample(*view.image, u, v);
        weight_sum += weight;
        contributing.push_back(i);
      }
      if (static_cast<int>(contributing.size()) < options.min_views || !(weight_sum > 0)) continue;
      const Eigen::Vector3f c = sum / static_cast<float>(weight_sum);
      colour.at<cv::Vec3f>(y, x) = cv::Vec3f(c.x(), c.y(), c.z());
      painted.at<float>(y, x) = 1;
      out.view_count.at<std::uint8_t>(y, x) =
          static_cast<std::uint8_t>(std::min<std::size_t>(255, contributing.size()));
      for (int i : contributing) ++per_view[i];
    }
  });

  int painted_pixels = 0;
  long long view_sum = 0;
  for (int y = 0; y < rows; ++y) {
    for (int i = 0; i < view_n; ++i) out.stats.pixels_per_view[i] += row_pixels_per_view[y][i];
    for (int x = 0; x < cols; ++x) {
      if (painted.at<float>(y, x) > 0) {
        ++painted_pixels;
        view_sum += out.view_count.at<std::uint8_t>(y, x);
      }
    }
  }
  out.stats.painted_pixels = painted_pixels;
  out.stats.coverage = static_cast<double>(painted_pixels) / surface_pixels;
  out.stats.mean_views = painted_pixels > 0 ? static_cast<double>(view_sum) / painted_pixels : 0;
  for (int n : out.stats.pixels_per_view) out.stats.views_used += n > 0 ? 1 : 0;
  if (out.stats.coverage < options.min_coverage || painted_pixels == 0) {
    return FailedPrecondition(
        "frontal image: the views paint " + std::to_string(painted_pixels) + " of the " +
        std::to_string(surface_pixels) + " surface pixels (" +
        std::to_string(static_cast<int>(100 * out.stats.coverage)) + " %, at least " +
        std::to_string(static_cast<int>(100 * options.min_coverage)) +
        " % needed): no view sees the face within max_obliquity_deg, unoccluded; it is seen from "
        "behind, or the face frame points the wrong way");
  }

  // 4. Holes.
  out.state = cv::Mat(rows, cols, CV_8UC1, cv::Scalar::all(0));
  cv::Mat filled = colour;
  cv::Mat fill_mask(rows, cols, CV_8UC1, cv::Scalar::all(0));
  if (options.fill_holes && painted_pixels < rows * cols) {
    cv::Mat holes;  // 255 at unpainted pixels, for the distance to the nearest painted one
    cv::compare(painted, 0, holes, cv::CMP_EQ);
    cv::Mat distance_px;
    cv::distanceTransform(holes, distance_px, cv::DIST_L2, cv::DIST_MASK_PRECISE);
    const double max_px = options.max_fill_distance_mm * options.pixels_per_mm;
    cv::compare(distance_px, max_px, fill_mask, cv::CMP_LE);
    cv::bitwise_and(fill_mask, holes, fill_mask);
    if (cv::countNonZero(fill_mask) > 0) filled = PushPull(colour, painted);
  }
  out.image = cv::Mat(rows, cols, CV_8UC3, cv::Scalar::all(0));
  int filled_pixels = 0;
  for (int y = 0; y < rows; ++y) {
    for (int x = 0; x < cols; ++x) {
      const bool is_painted = painted.at<float>(y, x) > 0;
      const bool is_filled = !is_painted && fill_mask.at<std::uint8_t>(y, x) != 0;
      if (!is_painted && !is_filled) continue;
      const cv::Vec3f c = filled.at<cv::Vec3f>(y, x);
      out.image.at<cv::Vec3b>(y, x) =
          cv::Vec3b(cv::saturate_cast<std::uint8_t>(c[0]), cv::saturate_cast<std::uint8_t>(c[1]),
                    cv::saturate_cast<std::uint8_t>(c[2]));
      out.state.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(
          is_painted ? FrontalPixelState::kPainted : FrontalPixelState::kFilled);
      filled_pixels += is_filled ? 1 : 0;
    }
  }
  out.stats.filled_pixels = filled_pixels;
  return out;
}

}  // namespace ensemble::gaze
