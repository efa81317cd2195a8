#include "reconstruct/texture.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <string>
#include <thread>

#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>

#include "core/parallel.h"
#include "reconstruct/mesh.h"

namespace ensemble::reconstruct {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

constexpr float kInfinity = std::numeric_limits<float>::infinity();
constexpr double kNearM = 0.01;  // nothing closer to a camera than this is projected

// Projects world points through one camera's full lens model, refusing points behind it and
// points beyond the radius its distortion model is one-to-one over (the image's corners, with a
// margin), where a strong radial term could fold them back into the image.
class Projector {
 public:
  static Result<Projector> Create(const Camera& camera) {
    ENSEMBLE_RETURN_IF_ERROR(camera.intrinsics.Validate().WithContext(ToString(camera.id)));
    Projector p;
    p.rotation_ = camera.cam_from_world.RotationMatrix();
    p.translation_ = camera.cam_from_world.translation;
    const Intrinsics& k = camera.intrinsics;
    double r2 = 0;
    const double w = k.width_px - 0.5, h = k.height_px - 0.5;
    for (const Eigen::Vector2d& corner : {Eigen::Vector2d(-0.5, -0.5), Eigen::Vector2d(w, -0.5),
                                          Eigen::Vector2d(-0.5, h), Eigen::Vector2d(w, h)}) {
      const Result<Eigen::Vector3d> ray = k.CamRayFromPixel(corner);
      if (!ray.ok()) {
        return InvalidArgument(ToString(camera.id) +
                               ": the lens model does not invert at the image corner (" +
                               ray.status().message() + "); check its distortion coefficients");
      }
      r2 = std::max(r2, ray->head<2>().squaredNorm() / (ray->z() * ray->z()));
    }
    p.max_r2_ = 1.2 * r2;
    p.k_ = k.distortion.coeffs;
    p.rational_ = p.k_[5] != 0 || p.k_[6] != 0 || p.k_[7] != 0;
    p.fx_ = k.fx;
    p.fy_ = k.fy;
    p.cx_ = k.cx;
    p.cy_ = k.cy;
    return p;
  }

  // The pixel and the camera-frame depth of `p_in_world`; false when it cannot be seen. The
  // lens model is Distortion::Distort's (OpenCV's), inlined: this runs for every vertex and
  // camera.
  bool Project(const Eigen::Vector3f& p_in_world, Eigen::Vector2d* pixel, double* z) const {
    const Eigen::Vector3d p = rotation_ * p_in_world.cast<double>() + translation_;
    if (!(p.z() > kNearM)) return false;
    const double inverse_z = 1.0 / p.z();
    const double x = p.x() * inverse_z, y = p.y() * inverse_z;
    const double r2 = x * x + y * y;
    if (r2 > max_r2_) return false;
    // k1 k2 p1 p2 k3 k4 k5 k6
    double radial = 1.0 + r2 * (k_[0] + r2 * (k_[1] + r2 * k_[4]));
    if (rational_) radial /= 1.0 + r2 * (k_[5] + r2 * (k_[6] + r2 * k_[7]));
    const double xd = x * radial + 2.0 * k_[2] * x * y + k_[3] * (r2 + 2.0 * x * x);
    const double yd = y * radial + k_[2] * (r2 + 2.0 * y * y) + 2.0 * k_[3] * x * y;
    *pixel = Eigen::Vector2d(fx_ * xd + cx_, fy_ * yd + cy_);
    *z = p.z();
    return true;
  }

 private:
  Eigen::Matrix3d rotation_;
  Eigen::Vector3d translation_;
  double max_r2_ = 0;
  std::array<double, 8> k_{};
  bool rational_ = false;
  double fx_ = 1, fy_ = 1, cx_ = 0, cy_ = 0;
};

// Floor, ceiling and rounding of floats well inside the int range, without the libm calls that
// baseline x86-64 code makes for std::floor and std::ceil.
inline int FloorToInt(float v) {
  const int i = static_cast<int>(v);
  return i - (static_cast<float>(i) > v ? 1 : 0);
}
inline int CeilToInt(float v) {
  const int i = static_cast<int>(v);
  return i + (static_cast<float>(i) < v ? 1 : 0);
}
inline int RoundToInt(float v) {
  return FloorToInt(v + 0.5f);
}

struct Projected {
  float x = 0, y = 0;  // depth-map coordinates
  float z = -1;        // camera-frame depth; negative where the vertex does not project
};

// The faces turned towards a camera centred at `centre`, by their normals (`face_normals`, any
// length), and the vertices those faces use.
void FacingFaces(const TriangleMesh& mesh, const std::vector<Eigen::Vector3f>& face_normals,
                 const Eigen::Vector3f& centre, std::vector<std::uint8_t>* front_faces,
                 std::vector<std::uint8_t>* front_vertices) {
  front_faces->assign(mesh.faces.size(), 0);
  front_vertices->assign(mesh.vertices_in_world.size(), 0);
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    const auto& face = mesh.faces[f];
    if (face_normals[f].dot(centre - mesh.vertices_in_world[face[0]]) <= 0) continue;
    (*front_faces)[f] = 1;
    for (const std::uint32_t v : face) (*front_vertices)[v] = 1;
  }
}

// Projects the vertices (those marked in `wanted`, when given) into depth-map coordinates.
std::vector<Projected> ProjectVertices(const TriangleMesh& mesh, const Projector& projector,
                                       int downsample, const std::vector<std::uint8_t>* wanted,
                                       std::vector<Eigen::Vector2d>* pixels) {
  std::vector<Projected> out(mesh.vertices_in_world.size());
  if (pixels != nullptr) pixels->resize(mesh.vertices_in_world.size());
  const double scale = 1.0 / downsample;
  for (std::size_t v = 0; v < out.size(); ++v) {
    if (wanted != nullptr && (*wanted)[v] == 0) continue;
    Eigen::Vector2d pixel;
    double z;
    if (!projector.Project(mesh.vertices_in_world[v], &pixel, &z)) continue;
    out[v].x = static_cast<float>((pixel.x() + 0.5) * scale - 0.5);
    out[v].y = static_cast<float>((pixel.y() + 0.5) * scale - 0.5);
    out[v].z = static_cast<float>(z);
    if (pixels != nullptr) (*pixels)[v] = pixel;
  }
  return out;
}

// Fills `map` with the front faces of the mesh (depth interpolated linearly in the image: the
// triangles span a few pixels). Edges are inclusive with a small margin, so neighbouring
// triangles overlap by a hair and leave no cracks.
// `front`, when given, marks the faces turned towards the camera (the others are skipped
// without a look).
void Rasterize(const TriangleMesh& mesh, const std::vector<Projected>& projected,
               const std::vector<std::uint8_t>* front, DepthMap* map) {
  const int width = map->width, height = map->height;
  for (std::size_t face = 0; face < mesh.faces.size(); ++face) {
    if (front != nullptr && (*front)[face] == 0) continue;
    const auto& f = mesh.faces[face];
    const Projected& a = projected[f[0]];
    const Projected& b = projected[f[1]];
    const Projected& c = projected[f[2]];
    if (a.z < 0 || b.z < 0 || c.z < 0) continue;
    // Counter-clockwise from outside; the image's y points down, so a face turned towards the
    // camera has negative signed area here.
    const float area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    if (!(area < 0)) continue;
    const int x0 = std::max(0, CeilToInt(std::min({a.x, b.x, c.x}) - 1e-3f));
    const int x1 = std::min(width - 1, FloorToInt(std::max({a.x, b.x, c.x}) + 1e-3f));
    const int y0 = std::max(0, CeilToInt(std::min({a.y, b.y, c.y}) - 1e-3f));
    const int y1 = std::min(height - 1, FloorToInt(std::max({a.y, b.y, c.y}) + 1e-3f));
    if (x0 > x1 || y0 > y1) continue;
    const float inv_area = 1.0f / area;
    const float margin = 1e-4f * -area;
    for (int y = y0; y <= y1; ++y) {
      const float py = static_cast<float>(y);
      for (int x = x0; x <= x1; ++x) {
        const float px = static_cast<float>(x);
        // Edge functions (negative inside, as the area).
        const float wa = (c.x - b.x) * (py - b.y) - (c.y - b.y) * (px - b.x);
        const float wb = (a.x - c.x) * (py - c.y) - (a.y - c.y) * (px - c.x);
        const float wc = (b.x - a.x) * (py - a.y) - (b.y - a.y) * (px - a.x);
        if (wa > margin || wb > margin || wc > margin) continue;
        const float z = (wa * a.z + wb * b.z + wc * c.z) * inv_area;
        float& depth = map->depth_m[static_cast<std::size_t>(y) * width + x];
        if (z < depth) depth = z;
      }
    }
  }
}

// A camera's colour pipeline: 8-bit samples to the linear response of the reference camera.
struct ColorPipeline {
  std::array<float, 256> linear{};  // per DN
  float ccm[4][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0, 0, 0}};
  bool affine = false;
};

// The reference camera's output curve, linear → DN: a table over sqrt(linear), on which
// x^(1/γ) is nearly straight, so linear interpolation is accurate to a hundredth of a DN.
class OutputCurve {
 public:
  explicit OutputCurve(double gamma) {
    for (int i = 0; i <= kSize; ++i) {
      const double t = static_cast<double>(i) / kSize;  // sqrt(linear)
      table_[i] = static_cast<float>(255.0 * std::pow(t * t, 1.0 / gamma));
    }
  }
  float operator()(float linear) const {
    const float t = std::sqrt(std::clamp(linear, 0.0f, 1.0f)) * kSize;
    const int i = std::min(static_cast<int>(t), kSize - 1);
    const float f = t - static_cast<float>(i);
    return table_[i] + f * (table_[i + 1] - table_[i]);
  }

 private:
  static constexpr int kSize = 1024;
  std::array<float, kSize + 1> table_{};
};

// Per vertex: r g b weight of the clear samples, then of the silhouette-edge ones, and how many
// cameras gave each.
struct Accumulator {
  std::vector<float> sum;
  std::vector<std::uint16_t> clear_cameras, edge_cameras;
};

}  // namespace

Status VertexColorOptions::Validate() const {
  if (depth_downsample < 1 || depth_downsample > 8) {
    return InvalidArgument("vertex colour depth_downsample is " + std::to_string(depth_downsample) +
                           "; use 1 (full resolution) to 8");
  }
  if (!(depth_tolerance_m > 0 && depth_tolerance_m < 1)) {
    return InvalidArgument("vertex colour depth_tolerance_m is " +
                           std::to_string(depth_tolerance_m) +
                           "; it must lie in (0, 1) m (about two voxels works)");
  }
  if (!(min_view_cos >= 0 && min_view_cos < 1)) {
    return InvalidArgument("vertex colour min_view_cos is " + std::to_string(min_view_cos) +
                           "; it must lie in [0, 1)");
  }
  if (!(weight_power > 0 && weight_power <= 64)) {
    return InvalidArgument("vertex colour weight_power is " + std::to_string(weight_power) +
                           "; it must lie in (0, 64]");
  }
  if (threads < 0) {
    return InvalidArgument("vertex colour threads is " + std::to_string(threads) +
                           "; use 0 (one per core) or more");
  }
  return Status::Ok();
}

Result<DepthMap> RenderDepth(const TriangleMesh& mesh, const Camera& camera, int downsample) {
  if (downsample < 1 || downsample > 8) {
    return InvalidArgument("depth downsample is " + std::to_string(downsample) + "; use 1 to 8");
  }
  ENSEMBLE_ASSIGN_OR_RETURN(const Projector projector, Projector::Create(camera));
  DepthMap map;
  map.downsample = downsample;
  map.width = (camera.intrinsics.width_px + downsample - 1) / downsample;
  map.height = (camera.intrinsics.height_px + downsample - 1) / downsample;
  map.depth_m.assign(static_cast<std::size_t>(map.width) * map.height, kInfinity);
  Rasterize(mesh, ProjectVertices(mesh, projector, downsample, nullptr, nullptr), nullptr, &map);
  return map;
}

Result<VertexColorStats> ColorVertices(const std::vector<const Camera*>& cameras,
                                       const std::vector<const Image*>& rgb8_images,
                                       const calib::StudioColorCorrection* corrections,
                                       const VertexColorOptions& options, TriangleMesh* mesh) {
  const Clock::time_point start = Clock::now();
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  ENSEMBLE_CHECK(mesh != nullptr, "ColorVertices needs a mesh");
  ENSEMBLE_RETURN_IF_ERROR(mesh->Validate().WithContext("colouring a mesh"));
  if (cameras.size() != rgb8_images.size()) {
    return InvalidArgument("vertex colouring got " + std::to_string(cameras.size()) +
                           " cameras and " + std::to_string(rgb8_images.size()) +
                           " images; give one RGB8 image per camera");
  }
  std::vector<Projector> projectors;
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    ENSEMBLE_CHECK(cameras[c] != nullptr && rgb8_images[c] != nullptr,
                   "ColorVertices: null camera or image");
    const Camera& camera = *cameras[c];
    const Image& image = *rgb8_images[c];
    if (image.format() != PixelFormat::kRGB8) {
      return InvalidArgument("the image of " + ToString(camera.id) + " is " +
                             std::string(PixelFormatName(image.format())) +
                             "; vertex colouring needs RGB8 (convert with ToRgb8)");
    }
    if (image.width_px() != camera.intrinsics.width_px ||
        image.height_px() != camera.intrinsics.height_px) {
      return InvalidArgument(
          "the image of " + ToString(camera.id) + " is " + std::to_string(image.width_px()) + "x" +
          std::to_string(image.height_px()) + " but its calibration says " +
          std::to_string(camera.intrinsics.width_px) + "x" +
          std::to_string(camera.intrinsics.height_px) + "; is this the right calibration?");
    }
    ENSEMBLE_ASSIGN_OR_RETURN(Projector projector, Projector::Create(camera));
    projectors.push_back(projector);
  }

  // Colour pipelines. Without corrections, "linear" is DN / 255 and the output curve is the
  // identity; with them, every camera maps into the reference camera's linear response.
  double output_gamma = 1.0;
  if (corrections != nullptr) {
    const calib::CameraColorCorrection* reference = corrections->Find(corrections->reference);
    if (reference != nullptr) {
      output_gamma = reference->reference_gamma;
    } else if (!corrections->cameras.empty()) {
      output_gamma = corrections->cameras.front().reference_gamma;
    }
    if (!(output_gamma > 0 && std::isfinite(output_gamma))) {
      return InvalidArgument("the colour corrections' reference gamma is " +
                             std::to_string(output_gamma) + "; re-run the colour calibration");
    }
  }
  std::vector<ColorPipeline> pipelines(cameras.size());
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    ColorPipeline& p = pipelines[c];
    const calib::CameraColorCorrection* correction =
        corrections != nullptr ? corrections->Find(cameras[c]->id) : nullptr;
    const double source_gamma = correction != nullptr ? correction->source_gamma : output_gamma;
    if (correction != nullptr) {
      const cv::Mat& m = correction->ccm;
      if (!((m.rows == 3 || m.rows == 4) && m.cols == 3 && m.type() == CV_64F)) {
        return InvalidArgument("the colour correction of " + ToString(cameras[c]->id) + " has a " +
                               std::to_string(m.rows) + "x" + std::to_string(m.cols) +
                               " matrix; it must be 3x3 or 4x3 (CV_64F)");
      }
      for (int k = 0; k < m.rows; ++k) {
        for (int ch = 0; ch < 3; ++ch) p.ccm[k][ch] = static_cast<float>(m.at<double>(k, ch));
      }
      p.affine = m.rows == 4;
    }
    for (int dn = 0; dn < 256; ++dn) {
      p.linear[dn] = static_cast<float>(std::pow(dn / 255.0, source_gamma));
    }
  }
  const OutputCurve output_curve(output_gamma);

  const std::vector<Eigen::Vector3f> normals = VertexNormals(*mesh);
  std::vector<Eigen::Vector3f> face_normals(mesh->faces.size());
  for (std::size_t f = 0; f < mesh->faces.size(); ++f) {
    const auto& face = mesh->faces[f];
    const Eigen::Vector3f& a = mesh->vertices_in_world[face[0]];
    face_normals[f] =
        (mesh->vertices_in_world[face[1]] - a).cross(mesh->vertices_in_world[face[2]] - a);
  }
  const std::size_t vertex_count = mesh->vertices_in_world.size();
  VertexColorStats stats;
  stats.vertices = static_cast<std::int64_t>(vertex_count);
  stats.vertices_per_camera.assign(cameras.size(), 0);

  const int thread_count =
      std::max(1, std::min(static_cast<int>(cameras.size()), ThreadsOrCores(options.threads)));
  std::vector<Accumulator> accumulators(thread_count);
  std::atomic<std::size_t> next_camera{0};
  std::mutex stats_mutex;
  const float tolerance = static_cast<float>(options.depth_tolerance_m);
  const float gap = static_cast<float>(options.silhouette_gap_m);
  const auto power = static_cast<float>(options.weight_power);
  const int downsample = options.depth_downsample;

  const auto work = [&](int thread) {
    Accumulator& acc = accumulators[thread];
    acc.sum.assign(8 * vertex_count, 0.0f);
    acc.clear_cameras.assign(vertex_count, 0);
    acc.edge_cameras.assign(vertex_count, 0);
    std::vector<Eigen::Vector2d> pixels;
    std::vector<std::uint8_t> front_faces, front_vertices;
    DepthMap map;
    cv::Mat near_silhouette;
    double depth_s = 0, sample_s = 0;
    for (std::size_t c = next_camera++; c < cameras.size(); c = next_camera++) {
      const Clock::time_point depth_start = Clock::now();
      const Camera& camera = *cameras[c];
      const Image& image = *rgb8_images[c];
      // Only faces turned towards the camera can be seen (the mesh is closed), and only their
      // vertices need projecting.
      FacingFaces(*mesh, face_normals, camera.CentreInWorld().cast<float>(), &front_faces,
                  &front_vertices);
      const std::vector<Projected> projected =
          ProjectVertices(*mesh, projectors[c], downsample, &front_vertices, &pixels);
      // Only the region the mesh projects into (with a margin) is cleared and examined: the
      // rest of the buffers is never read.
      float nearest_z = std::numeric_limits<float>::max();
      float x_min = nearest_z, y_min = nearest_z, x_max = -nearest_z, y_max = -nearest_z;
      for (const Projected& q : projected) {
        if (q.z < 0) continue;
        nearest_z = std::min(nearest_z, q.z);
        x_min = std::min(x_min, q.x);
        x_max = std::max(x_max, q.x);
        y_min = std::min(y_min, q.y);
        y_max = std::max(y_max, q.y);
      }
      map.downsample = downsample;
      const int map_width = (camera.intrinsics.width_px + downsample - 1) / downsample;
      const int map_height = (camera.intrinsics.height_px + downsample - 1) / downsample;
      if (map.width != map_width || map.height != map_height) {
        map.width = map_width;
        map.height = map_height;
        map.depth_m.assign(static_cast<std::size_t>(map.width) * map.height, kInfinity);
        near_silhouette = cv::Mat::zeros(map.height, map.width, CV_8U);
      }
      if (x_min > x_max) {
        std::lock_guard<std::mutex> lock(stats_mutex);
        stats.vertices_per_camera[c] = 0;
        continue;  // nothing projects into this camera
      }
      // The silhouette margin in depth samples, at the nearest vertex's depth.
      const double sample_m =
          downsample * nearest_z / std::min(camera.intrinsics.fx, camera.intrinsics.fy);
      const int radius = std::clamp(
          static_cast<int>(std::ceil(options.silhouette_margin_m / std::max(sample_m, 1e-6))), 1,
          8);
      const int pad = radius + 3;
      const int rx0 = std::clamp(FloorToInt(x_min) - pad, 0, map.width - 1);
      const int rx1 = std::clamp(CeilToInt(x_max) + pad, 0, map.width - 1);
      const int ry0 = std::clamp(FloorToInt(y_min) - pad, 0, map.height - 1);
      const int ry1 = std::clamp(CeilToInt(y_max) + pad, 0, map.height - 1);
      for (int y = ry0; y <= ry1; ++y) {
        std::fill_n(map.depth_m.begin() + static_cast<std::ptrdiff_t>(y) * map.width + rx0,
                    rx1 - rx0 + 1, kInfinity);
      }
      Rasterize(*mesh, projected, &front_faces, &map);
      // Silhouettes of the mesh: samples next to one (4-neighbourhood) lying more than the gap
      // behind them, or showing no mesh (outside the region there is none); widened by the
      // margin.
      const cv::Rect region(rx0, ry0, rx1 - rx0 + 1, ry1 - ry0 + 1);
      cv::Mat silhouette_region = near_silhouette(region);
      silhouette_region.setTo(0);
      const auto depth_at = [&](int x, int y) {
        return x < rx0 || x > rx1 || y < ry0 || y > ry1 ? kInfinity : map.at(x, y);
      };
      for (int y = ry0; y <= ry1; ++y) {
        for (int x = rx0; x <= rx1; ++x) {
          const float d = map.at(x, y);
          if (d == kInfinity) continue;
          const float behind = d + gap;
          if (depth_at(x - 1, y) > behind || depth_at(x + 1, y) > behind ||
              depth_at(x, y - 1) > behind || depth_at(x, y + 1) > behind) {
            near_silhouette.at<std::uint8_t>(y, x) = 1;
          }
        }
      }
      cv::dilate(
          silhouette_region, silhouette_region,
          cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * radius + 1, 2 * radius + 1)),
          cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));
      const Clock::time_point sample_start = Clock::now();
      depth_s += std::chrono::duration<double>(sample_start - depth_start).count();

      const Eigen::Vector3f centre = camera.CentreInWorld().cast<float>();
      // Metres per depth sample per metre of depth.
      const auto footprint =
          static_cast<float>(downsample / std::min(camera.intrinsics.fx, camera.intrinsics.fy));
      const ColorPipeline& pipeline = pipelines[c];
      const int width = image.width_px(), height = image.height_px();
      const std::uint8_t* pixels_rgb = image.data();
      const std::size_t stride = image.stride_bytes();
      std::int64_t used = 0;
      for (std::size_t v = 0; v < vertex_count; ++v) {
        const Projected& q = projected[v];
        if (q.z < 0) continue;
        const Eigen::Vector2d& pixel = pixels[v];
        // Bilinear taps inside the image.
        if (!(pixel.x() >= 0 && pixel.y() >= 0 && pixel.x() <= width - 1.001 &&
              pixel.y() <= height - 1.001)) {
          continue;
        }
        const Eigen::Vector3f to_camera = (centre - mesh->vertices_in_world[v]).normalized();
        const float cos_view = normals[v].dot(to_camera);
        if (!(cos_view >= options.min_view_cos) || cos_view <= 0) continue;
        // Visibility: the depth samples round the projection.
        const int mx = std::clamp(FloorToInt(q.x), 0, map.width - 1);
        const int my = std::clamp(FloorToInt(q.y), 0, map.height - 1);
        const int mx1 = std::min(mx + 1, map.width - 1), my1 = std::min(my + 1, map.height - 1);
        const float d00 = map.at(mx, my), d10 = map.at(mx1, my), d01 = map.at(mx, my1),
                    d11 = map.at(mx1, my1);
        const float nearest = std::min(std::min(d00, d10), std::min(d01, d11));
        // The mesh's own surface, seen obliquely, changes depth across the neighbouring samples
        // by up to (sample size) × tan(view angle): allowed on top of the tolerance.
        const float tan_view = std::sqrt(std::max(1.0f - cos_view * cos_view, 0.0f)) / cos_view;
        const float slope = 1.5f * footprint * q.z * std::min(tan_view, 4.0f);
        if (nearest < q.z - tolerance - slope) continue;  // something in front, here or close by
        const int nx = std::clamp(RoundToInt(q.x), 0, map.width - 1);
        const int ny = std::clamp(RoundToInt(q.y), 0, map.height - 1);
        if (map.at(nx, ny) == kInfinity) continue;  // the mesh does not cover its own pixel
        // Near a silhouette of the mesh in this view, the pixels may show what lies behind.
        const bool edge = near_silhouette.at<std::uint8_t>(ny, nx) != 0;

        const int x0 = static_cast<int>(pixel.x()), y0 = static_cast<int>(pixel.y());
        const float fx = static_cast<float>(pixel.x() - x0),
                    fy = static_cast<float>(pixel.y() - y0);
        const std::uint8_t* p00 = pixels_rgb + static_cast<std::size_t>(y0) * stride + 3 * x0;
        const std::uint8_t* p01 = p00 + stride;
        float linear[3];
        for (int ch = 0; ch < 3; ++ch) {
          const float top = pipeline.linear[p00[ch]] +
                            fx * (pipeline.linear[p00[3 + ch]] - pipeline.linear[p00[ch]]);
          const float bottom = pipeline.linear[p01[ch]] +
                               fx * (pipeline.linear[p01[3 + ch]] - pipeline.linear[p01[ch]]);
          linear[ch] = top + fy * (bottom - top);
        }
        const float weight =
            options.weight_power == 2.0 ? cos_view * cos_view : std::pow(cos_view, power);
        float* sum = &acc.sum[8 * v + (edge ? 4 : 0)];
        for (int ch = 0; ch < 3; ++ch) {
          float corrected = linear[0] * pipeline.ccm[0][ch] + linear[1] * pipeline.ccm[1][ch] +
                            linear[2] * pipeline.ccm[2][ch];
          if (pipeline.affine) corrected += pipeline.ccm[3][ch];
          sum[ch] += weight * std::clamp(corrected, 0.0f, 1.0f);
        }
        sum[3] += weight;
        ++(edge ? acc.edge_cameras : acc.clear_cameras)[v];
        ++used;
      }
      sample_s += SecondsSince(sample_start);
      const std::lock_guard<std::mutex> lock(stats_mutex);
      stats.vertices_per_camera[c] = used;
    }
    const std::lock_guard<std::mutex> lock(stats_mutex);
    stats.depth_s += depth_s;
    stats.sample_s += sample_s;
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < thread_count; ++t) pool.emplace_back(work, t);
  if (!cameras.empty()) work(0);
  for (std::thread& thread : pool) thread.join();

  mesh->vertex_colors.assign(vertex_count, options.unseen_color);
  stats.sight.assign(vertex_count, VertexSight::kUnseen);
  std::int64_t camera_samples = 0;
  for (std::size_t v = 0; v < vertex_count; ++v) {
    float clear[4] = {0, 0, 0, 0}, edge[4] = {0, 0, 0, 0};
    int clear_cameras = 0, edge_cameras = 0;
    for (const Accumulator& acc : accumulators) {
      if (acc.sum.empty()) continue;
      for (int k = 0; k < 4; ++k) {
        clear[k] += acc.sum[8 * v + k];
        edge[k] += acc.sum[8 * v + 4 + k];
      }
      clear_cameras += acc.clear_cameras[v];
      edge_cameras += acc.edge_cameras[v];
    }
    // Clear views when there are any; views along a silhouette only when there are none.
    const float* sum = clear_cameras > 0 ? clear : edge;
    const int cameras_used = clear_cameras > 0 ? clear_cameras : edge_cameras;
    if (cameras_used == 0 || !(sum[3] > 0)) {
      ++stats.unseen_vertices;
      continue;
    }
    if (clear_cameras > 0) {
      stats.sight[v] = VertexSight::kClear;
    } else {
      stats.sight[v] = VertexSight::kSilhouetteOnly;
      ++stats.silhouette_only_vertices;
    }
    camera_samples += cameras_used;
    for (int ch = 0; ch < 3; ++ch) {
      const float dn = output_gamma == 1.0 ? 255.0f * std::clamp(sum[ch] / sum[3], 0.0f, 1.0f)
                                           : output_curve(sum[ch] / sum[3]);
      mesh->vertex_colors[v][ch] = static_cast<std::uint8_t>(std::clamp(dn + 0.5f, 0.0f, 255.0f));
    }
  }
  const std::int64_t seen = stats.vertices - stats.unseen_vertices;
  stats.mean_cameras_per_seen_vertex = seen > 0 ? static_cast<double>(camera_samples) / seen : 0;
  stats.total_s = SecondsSince(start);
  return stats;
}

}  // namespace ensemble::reconstruct
