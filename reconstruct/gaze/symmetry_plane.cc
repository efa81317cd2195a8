#include "reconstruct/gaze/symmetry_plane.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <optional>
#include <random>
#include <string>

#include <Eigen/Geometry>

#include "core/parallel.h"

namespace ensemble::gaze {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180;
// A point counts as seen by a camera when it lies at most this far behind M_f along the ray.
constexpr double kVisibilityToleranceM = 0.006;

// One camera that sees the face: its grey image and M_f's depth (distance along each pixel's
// ray) over the face's bounding box.
struct DepthView {
  const Camera* camera = nullptr;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  GreySampler grey;
  cv::Rect roi;
  cv::Mat depth;  // CV_32F, NaN where the ray misses M_f

  float DepthAt(const Eigen::Vector2d& pixel) const {
    const int x = static_cast<int>(std::lround(pixel.x())) - roi.x;
    const int y = static_cast<int>(std::lround(pixel.y())) - roi.y;
    if (x < 0 || y < 0 || x >= roi.width || y >= roi.height) {
      return std::numeric_limits<float>::quiet_NaN();
    }
    return depth.at<float>(y, x);
  }
  // Bilinear; NaN unless all four neighbours lie on M_f.
  float DepthBilinear(const Eigen::Vector2d& pixel) const {
    const double px = pixel.x() - roi.x, py = pixel.y() - roi.y;
    if (!(px >= 0 && py >= 0 && px < roi.width - 1 && py < roi.height - 1)) {
      return std::numeric_limits<float>::quiet_NaN();
    }
    const int x0 = static_cast<int>(px), y0 = static_cast<int>(py);
    const float fx = static_cast<float>(px - x0), fy = static_cast<float>(py - y0);
    const float* r0 = depth.ptr<float>(y0) + x0;
    const float* r1 = depth.ptr<float>(y0 + 1) + x0;
    return (1 - fy) * ((1 - fx) * r0[0] + fx * r0[1]) + fy * ((1 - fx) * r1[0] + fx * r1[1]);
  }
};

struct Plane {
  Eigen::Vector3d n;  // unit
  double d = 0;       // n · x = d on the plane
  Eigen::Vector3d Mirror(const Eigen::Vector3d& p) const { return p - 2 * (n.dot(p) - d) * n; }
  Eigen::Vector3d MirrorDirection(const Eigen::Vector3d& v) const { return v - 2 * n.dot(v) * n; }
};

struct GridPoint {
  Eigen::Vector3d position;
  Eigen::Vector3d normal;
  // The L × L grid on the tangent plane: point (i, j) is position + (i − h) step_a + (j − h)
  // step_b, h = (L − 1) / 2.
  Eigen::Vector3d step_a, step_b;
  std::vector<float> values;  // normalized grey values; NaN where outside
  float residual = 0;         // distance along the ray behind M_f (NaN: unknown)
};

struct Samples {
  std::vector<float> values;
  float residual = std::numeric_limits<float>::quiet_NaN();
};

// Eq. 12 and 13 over a fixed set of points.
class Scorer {
 public:
  Scorer(const TriangleMesh& mesh, const FaceSurface& surface, const FaceArea& face,
         const std::vector<GazeView>& views, const std::vector<FacePoint3d>& points,
         const SymmetryPlaneOptions& options)
      : options_(options) {
    const Eigen::Vector3d forward = face.direction_in_world.normalized();
    left_ = Eigen::Vector3d::UnitZ().cross(forward);
    if (left_.norm() < 1e-6) left_ = Eigen::Vector3d::UnitY();
    left_.normalize();
    // The views that see the face, with M_f's depth over its bounding box.
    for (const GazeView& view : views) {
      const Eigen::Vector3d to_camera = view.camera.CentreInWorld() - face.centre_in_world;
      if (forward.dot(to_camera.normalized()) < 0.1) continue;
      DepthView dv;
      dv.camera = &view.camera;
      dv.centre = view.camera.CentreInWorld();
      dv.roi = ProjectedBox(view.camera, mesh, face.vertices, /*margin_px=*/4, view.image.size());
      if (dv.roi.area() == 0) continue;
      dv.grey = GreySampler(view.image, dv.roi);  // a grid point outside has no depth either
      views_.push_back(std::move(dv));
    }
    ParallelFor(static_cast<int>(views_.size()), 0, [&](int i) {
      DepthView& dv = views_[i];
      dv.depth = surface.DistanceImage(*dv.camera, dv.roi);
    });
    // Each point's normal (interpolated, from the ray of the view it was found in) and grid.
    for (const FacePoint3d& p : points) {
      GridPoint g;
      g.position = p.position_in_world;
      surface.Distance(p.position_in_world, &g.normal);
      if (p.view_a >= 0 && p.view_a < static_cast<int>(views.size())) {
        const Eigen::Vector3d c = views[p.view_a].camera.CentreInWorld();
        const auto hit = surface.Intersect({c, (p.position_in_world - c).normalized()});
        if (hit) g.normal = hit->normal_in_world;
      }
      Eigen::Vector3d a = left_ - left_.dot(g.normal) * g.normal;
      if (a.norm() < 1e-6) a = g.normal.unitOrthogonal();
      a.normalize();
      g.step_a = options.grid_spacing_m * a;
      g.step_b = options.grid_spacing_m * g.normal.cross(a);
      Samples samples = Sample(g.position, g.normal, g.step_a, g.step_b);
      g.values = std::move(samples.values);
      g.residual = samples.residual;
      points_.push_back(std::move(g));
    }
  }

  bool empty() const { return views_.empty(); }
  int size() const { return static_cast<int>(points_.size()); }
  const Eigen::Vector3d& left() const { return left_; }
  const std::vector<GridPoint>& points() const { return points_; }

  // d_pk of point k against its mirror image across the plane.
  double PointCost(int k, const Plane& plane, bool with_shape = true) const {
    const GridPoint& g = points_[k];
    const Samples mirrored =
        Sample(plane.Mirror(g.position), plane.MirrorDirection(g.normal),
               plane.MirrorDirection(g.step_a), plane.MirrorDirection(g.step_b));
    double sum = 0;
    for (std::size_t i = 0; i < g.values.size(); ++i) {
      if (std::isnan(g.values[i]) || std::isnan(mirrored.values[i])) {
        sum += options_.outside_cost;
      } else {
        sum += std::abs(g.values[i] - mirrored.values[i]);
      }
    }
    double cost = sum / static_cast<double>(g.values.size());
    if (with_shape && options_.shape_weight > 0) {
      const double shape =
          std::isnan(g.residual) || std::isnan(mirrored.residual)
              ? 1.0
              : std::min(std::abs(mirrored.residual - g.residual) / options_.shape_scale_m, 1.0);
      cost += options_.shape_weight * shape;
    }
    return cost;
  }

  // Eq. 13 as a mean over the points other than `skip_i` and `skip_j` (every `stride`-th).
  double Cost(const Plane& plane, int skip_i = -1, int skip_j = -1,
              std::vector<double>* per_point = nullptr, int stride = 1) const {
    double sum = 0;
    int count = 0;
    if (per_point) per_point->assign(points_.size(), 0);
    for (int k = 0; k < size(); k += stride) {
      if (k == skip_i || k == skip_j) continue;
      const double cost = PointCost(k, plane);
      if (per_point) (*per_point)[k] = cost;
      sum += cost;
      ++count;
    }
    return count > 0 ? sum / count : options_.outside_cost;
  }

 private:
  // The grey values of the grid about `centre` (steps `step_a`, `step_b`; see GridPoint) in the
  // best-observing camera of the point with normal `normal`, normalized to zero mean and unit
  // spread; NaN where a grid point is off M_f or unseen. The grid spans a centimetre or two, a
  // few pixels: its pixels are the centre's plus the projection's differences along the steps.
  Samples Sample(const Eigen::Vector3d& centre, const Eigen::Vector3d& normal,
                 const Eigen::Vector3d& step_a, const Eigen::Vector3d& step_b) const {
    Samples out;
    const int l = options_.grid_size;
    std::vector<float>& values = out.values;
    values.assign(static_cast<std::size_t>(l) * l, std::numeric_limits<float>::quiet_NaN());
    const DepthView* best = nullptr;
    Eigen::Vector2d best_pixel;
    double best_cos = std::cos(options_.max_view_obliquity_deg * kDegToRad);
    for (const DepthView& view : views_) {
      const Eigen::Vector3d to_camera = view.centre - centre;
      const double distance = to_camera.norm();
      const double c = normal.dot(to_camera) / distance;
      if (c <= best_cos) continue;
      const auto pixel = view.camera->PixelFromWorld(centre);
      if (!pixel) continue;
      const float depth = view.DepthAt(*pixel);
      if (std::isnan(depth) || distance > depth + kVisibilityToleranceM) continue;
      best = &view;
      best_pixel = *pixel;
      best_cos = c;
    }
    if (!best) return out;
    out.residual =
        static_cast<float>((centre - best->centre).norm()) - best->DepthBilinear(best_pixel);
    const double h = (l - 1) / 2.0;
    const auto pa = best->camera->PixelFromWorld(centre + h * step_a);
    const auto ma = best->camera->PixelFromWorld(centre - h * step_a);
    const auto pb = best->camera->PixelFromWorld(centre + h * step_b);
    const auto mb = best->camera->PixelFromWorld(centre - h * step_b);
    if (!pa || !ma || !pb || !mb) return out;
    const Eigen::Vector2d pixel_a = (*pa - *ma) / (2 * h), pixel_b = (*pb - *mb) / (2 * h);
    double sum = 0, sum2 = 0;
    int n = 0;
    for (int j = 0; j < l; ++j) {
      for (int i = 0; i < l; ++i) {
        const Eigen::Vector3d x = centre + (i - h) * step_a + (j - h) * step_b;
        const Eigen::Vector2d pixel = best_pixel + (i - h) * pixel_a + (j - h) * pixel_b;
        const float depth = best->DepthAt(pixel);
        if (std::isnan(depth) ||
            std::abs((x - best->centre).norm() - depth) > options_.outside_distance_m) {
          continue;
        }
        const float value = best->grey.At(pixel.x(), pixel.y());
        if (std::isnan(value)) continue;
        values[j * l + i] = value;
        sum += value;
        sum2 += value * value;
        ++n;
      }
    }
    if (n < 2) {
      std::fill(values.begin(), values.end(), std::numeric_limits<float>::quiet_NaN());
      return out;
    }
    const double mean = sum / n;
    const double spread = std::sqrt(std::max(sum2 / n - mean * mean, 0.0));
    const double scale = 1 / std::max(spread, 2.0);
    for (float& v : values) {
      if (!std::isnan(v)) v = static_cast<float>((v - mean) * scale);
    }
    return out;
  }

  SymmetryPlaneOptions options_;
  Eigen::Vector3d left_;
  std::vector<DepthView> views_;
  std::vector<GridPoint> points_;
};

// The plane's parameters relative to a base plane: two tilts (radians) and an offset (metres).
struct PlaneParameterization {
  Eigen::Vector3d n0, e1, e2, anchor;
  Plane At(const Eigen::Vector3d& x) const {
    Plane plane;
    plane.n = (n0 + x[0] * e1 + x[1] * e2).normalized();
    plane.d = plane.n.dot(anchor) + x[2];
    return plane;
  }
};

// Nelder–Mead on the three parameters (standard coefficients).
Eigen::Vector3d NelderMead(const std::function<double(const Eigen::Vector3d&)>& f,
                           const Eigen::Vector3d& start, const Eigen::Vector3d& step,
                           int max_evaluations, double* best_value) {
  std::array<Eigen::Vector3d, 4> x;
  std::array<double, 4> fx;
  x[0] = start;
  for (int i = 0; i < 3; ++i) {
    x[i + 1] = start;
    x[i + 1][i] += step[i];
  }
  int evaluations = 0;
  for (int i = 0; i < 4; ++i) {
    fx[i] = f(x[i]);
    ++evaluations;
  }
  while (evaluations < max_evaluations) {
    std::array<int, 4> order = {0, 1, 2, 3};
    std::sort(order.begin(), order.end(), [&](int a, int b) { return fx[a] < fx[b]; });
    std::array<Eigen::Vector3d, 4> sx;
    std::array<double, 4> sf;
    for (int i = 0; i < 4; ++i) {
      sx[i] = x[order[i]];
      sf[i] = fx[order[i]];
    }
    x = sx;
    fx = sf;
    if ((x[3] - x[0]).cwiseQuotient(step).cwiseAbs().maxCoeff() < 1e-3) break;
    const Eigen::Vector3d centroid = (x[0] + x[1] + x[2]) / 3;
    const Eigen::Vector3d reflected = centroid + (centroid - x[3]);
    const double fr = f(reflected);
    ++evaluations;
    if (fr < fx[0]) {
      const Eigen::Vector3d expanded = centroid + 2 * (centroid - x[3]);
      const double fe = f(expanded);
      ++evaluations;
      if (fe < fr) {
        x[3] = expanded;
        fx[3] = fe;
      } else {
        x[3] = reflected;
        fx[3] = fr;
      }
    } else if (fr < fx[2]) {
      x[3] = reflected;
      fx[3] = fr;
    } else {
      const bool outside = fr < fx[3];
      const Eigen::Vector3d contracted =
          outside ? centroid + 0.5 * (reflected - centroid) : centroid + 0.5 * (x[3] - centroid);
      const double fc = f(contracted);
      ++evaluations;
      if (fc < (outside ? fr : fx[3])) {
        x[3] = contracted;
        fx[3] = fc;
      } else {
        for (int i = 1; i < 4; ++i) {
          x[i] = x[0] + 0.5 * (x[i] - x[0]);
          fx[i] = f(x[i]);
          ++evaluations;
        }
      }
    }
  }
  const int best = static_cast<int>(std::min_element(fx.begin(), fx.end()) - fx.begin());
  *best_value = fx[best];
  return x[best];
}

Status CheckInput(const TriangleMesh& mesh, const FaceArea& face,
                  const std::vector<GazeView>& views) {
  if (face.vertices.empty())
    return InvalidArgument("symmetry plane: the face area has no vertices");
  for (std::uint32_t v : face.vertices) {
    if (v >= mesh.vertices_in_world.size()) {
      return InvalidArgument("symmetry plane: face vertex " + std::to_string(v) +
                             " is not in the mesh; pass the mesh the face area was found on");
    }
  }
  for (std::size_t i = 0; i < views.size(); ++i) {
    const cv::Mat& image = views[i].image;
    if (image.empty() || image.depth() != CV_8U ||
        (image.channels() != 1 && image.channels() != 3)) {
      return InvalidArgument("symmetry plane: view " + std::to_string(i) +
                             " has no 8-bit grey or RGB image");
    }
  }
  return Status::Ok();
}

// M_f widened to the mesh within `proxy_radius_m` of its centre (mirror images of points near
// M_f's edge land on the head, not off the face area, when M_f is lopsided).
FaceArea ShapeProxy(const TriangleMesh& mesh, const FaceArea& face,
                    const SymmetryPlaneOptions& options) {
  FaceArea proxy = face;
  if (options.proxy_radius_m <= 0) return proxy;
  std::vector<char> in(mesh.vertices_in_world.size(), 0);
  for (std::uint32_t v : face.vertices) in[v] = 1;
  const float r2 = static_cast<float>(options.proxy_radius_m * options.proxy_radius_m);
  const Eigen::Vector3f centre = face.centre_in_world.cast<float>();
  for (std::uint32_t v = 0; v < mesh.vertices_in_world.size(); ++v) {
    if (!in[v] && (mesh.vertices_in_world[v] - centre).squaredNorm() <= r2) {
      proxy.vertices.push_back(v);
    }
  }
  return proxy;
}

SymmetryPlane ToResult(const Plane& plane, const Eigen::Vector3d& left,
                       const Eigen::Vector3d& centre) {
  SymmetryPlane out;
  out.normal_in_world = plane.n.dot(left) < 0 ? Eigen::Vector3d(-plane.n) : plane.n;
  out.point_in_world = centre - (plane.n.dot(centre) - plane.d) * plane.n;
  return out;
}

}  // namespace

Status SymmetryPlaneOptions::Validate() const {
  if (hypotheses < 1) return InvalidArgument("symmetry plane: hypotheses must be >= 1");
  if (!(min_pair_distance_m >= 0 && max_pair_distance_m > min_pair_distance_m)) {
    return InvalidArgument("symmetry plane: need 0 <= min_pair_distance_m < max_pair_distance_m");
  }
  if (!(max_normal_tilt_deg > 0 && max_normal_tilt_deg <= 90) ||
      !(max_roll_deg > 0 && max_roll_deg <= 90)) {
    return InvalidArgument(
        "symmetry plane: max_normal_tilt_deg and max_roll_deg must be in (0, 90]");
  }
  if (!(max_centre_offset_m > 0) || !(max_pair_dissimilarity > 0)) {
    return InvalidArgument(
        "symmetry plane: max_centre_offset_m and max_pair_dissimilarity must be positive");
  }
  if (grid_size < 2 || grid_size > 31 || !(grid_spacing_m > 0 && grid_spacing_m < 0.05)) {
    return InvalidArgument(
        "symmetry plane: grid_size must be in [2, 31] and grid_spacing_m in (0, 0.05) m");
  }
  if (!(max_view_obliquity_deg > 0 && max_view_obliquity_deg < 90)) {
    return InvalidArgument("symmetry plane: max_view_obliquity_deg must be in (0, 90)");
  }
  if (!(outside_distance_m > 0) || !(outside_cost >= 0) || !(inlier_dissimilarity > 0)) {
    return InvalidArgument(
        "symmetry plane: outside_distance_m and inlier_dissimilarity must be positive and "
        "outside_cost >= 0");
  }
  if (!(shape_weight >= 0) || !(shape_scale_m > 0)) {
    return InvalidArgument("symmetry plane: shape_weight must be >= 0 and shape_scale_m positive");
  }
  if (!(sweep_yaw_deg >= 0 && sweep_yaw_deg < 90) || !(sweep_yaw_step_deg >= 0) ||
      !(sweep_offset_step_m >= 0)) {
    return InvalidArgument(
        "symmetry plane: sweep_yaw_deg must be in [0, 90), the sweep's other sizes >= 0");
  }
  if (refine_candidates < 0 || refine_evaluations < 4 || !(refine_step_deg > 0) ||
      !(refine_step_m > 0)) {
    return InvalidArgument(
        "symmetry plane: refine_candidates must be >= 0, refine_evaluations >= 4 and the "
        "refinement steps positive");
  }
  if (tracked_hypotheses < 1 || tracked_refine_candidates < 0 ||
      !(tracked_sweep_yaw_deg >= 0 && tracked_sweep_yaw_deg < 90) ||
      !(tracked_sweep_offset_m >= 0)) {
    return InvalidArgument(
        "symmetry plane: tracked_hypotheses must be >= 1, tracked_refine_candidates >= 0, "
        "tracked_sweep_yaw_deg in [0, 90) and tracked_sweep_offset_m >= 0");
  }
  return Status::Ok();
}

Result<SymmetryPlane> EstimateSymmetryPlane(const TriangleMesh& mesh, const FaceArea& face,
                                            const std::vector<GazeView>& views,
                                            const std::vector<FacePoint3d>& points,
                                            const SymmetryPlaneOptions& options,
                                            const SymmetryPlane* prior) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  ENSEMBLE_RETURN_IF_ERROR(CheckInput(mesh, face, views));
  if (points.size() < 4) {
    return FailedPrecondition("symmetry plane: " + std::to_string(points.size()) +
                              " feature points; need at least 4 (is the face seen by two "
                              "neighbouring cameras?)");
  }
  const FaceArea proxy = ShapeProxy(mesh, face, options);
  const FaceSurface surface(mesh, proxy);
  if (surface.empty()) {
    return InvalidArgument("symmetry plane: the face area's vertices span no triangle");
  }
  const Scorer scorer(mesh, surface, proxy, views, points, options);
  if (scorer.empty()) {
    return FailedPrecondition("symmetry plane: no view sees the face area");
  }
  const int n = scorer.size();
  const Eigen::Vector3d forward = face.direction_in_world.normalized();
  const double max_forward = std::sin(options.max_normal_tilt_deg * kDegToRad);
  const double max_up = std::sin(options.max_roll_deg * kDegToRad);

  // Candidate pairs: all of them when there are few, else random draws.
  std::vector<std::pair<int, int>> pairs;
  const long all_pairs = static_cast<long>(n) * (n - 1) / 2;
  auto admissible = [&](int i, int j, Plane* plane) {
    const Eigen::Vector3d& pi = scorer.points()[i].position;
    const Eigen::Vector3d& pj = scorer.points()[j].position;
    const double distance = (pi - pj).norm();
    if (distance < options.min_pair_distance_m || distance > options.max_pair_distance_m) {
      return false;
    }
    plane->n = (pi - pj) / distance;
    if (std::abs(plane->n.dot(forward)) > max_forward || std::abs(plane->n.z()) > max_up) {
      return false;
    }
    plane->d = plane->n.dot(0.5 * (pi + pj));
    return std::abs(plane->n.dot(face.centre_in_world) - plane->d) <= options.max_centre_offset_m;
  };
  auto admissible_plane = [&](const Plane& plane) {
    return std::abs(plane.n.dot(forward)) <= max_forward && std::abs(plane.n.z()) <= max_up &&
           std::abs(plane.n.dot(face.centre_in_world) - plane.d) <= options.max_centre_offset_m;
  };
  std::optional<Plane> tracked;
  if (prior != nullptr && prior->normal_in_world.norm() > 0) {
    Plane plane;
    plane.n = prior->normal_in_world.normalized();
    plane.d = plane.n.dot(prior->point_in_world);
    if (admissible_plane(plane)) tracked = plane;
  }
  const int hypotheses = tracked ? options.tracked_hypotheses : options.hypotheses;
  const int refine_candidates =
      tracked ? options.tracked_refine_candidates : options.refine_candidates;
  std::vector<Plane> planes;
  std::vector<std::pair<int, int>> plane_pairs;
  auto consider = [&](int i, int j) {
    Plane plane;
    if (!admissible(i, j, &plane)) return;
    if (scorer.PointCost(i, plane, /*with_shape=*/false) > options.max_pair_dissimilarity) return;
    planes.push_back(plane);
    plane_pairs.emplace_back(i, j);
  };
  if (all_pairs <= hypotheses * 4L) {
    for (int i = 0; i < n && static_cast<int>(planes.size()) < hypotheses; ++i) {
      for (int j = i + 1; j < n && static_cast<int>(planes.size()) < hypotheses; ++j) {
        consider(i, j);
      }
    }
  } else {
    std::mt19937 random(options.seed);
    std::uniform_int_distribution<int> pick(0, n - 1);
    const long max_draws = 50L * hypotheses;
    for (long draw = 0; draw < max_draws && static_cast<int>(planes.size()) < hypotheses; ++draw) {
      const int i = pick(random), j = pick(random);
      if (i != j) consider(std::min(i, j), std::max(i, j));
    }
  }
  const std::size_t pair_planes = planes.size();
  // The sweep, scored on every third point; its best planes join the pairs'.
  std::vector<Plane> sweep;
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d left = up.cross(forward);
  if (tracked) {
    planes.push_back(*tracked);
    plane_pairs.emplace_back(-1, -1);
    // About the prior: its normal turned about world up, its offset from the face centre kept.
    const double offset_at_centre = tracked->n.dot(face.centre_in_world) - tracked->d;
    const int yaw_steps =
        options.sweep_yaw_step_deg > 0
            ? static_cast<int>(options.tracked_sweep_yaw_deg / options.sweep_yaw_step_deg)
            : 0;
    const int offset_steps =
        options.sweep_offset_step_m > 0
            ? static_cast<int>(options.tracked_sweep_offset_m / options.sweep_offset_step_m)
            : 0;
    for (int y = -yaw_steps; y <= yaw_steps; ++y) {
      Plane plane;
      plane.n = Eigen::AngleAxisd(y * options.sweep_yaw_step_deg * kDegToRad, up) * tracked->n;
      for (int o = -offset_steps; o <= offset_steps; ++o) {
        plane.d =
            plane.n.dot(face.centre_in_world) - offset_at_centre + o * options.sweep_offset_step_m;
        if (admissible_plane(plane)) sweep.push_back(plane);
      }
    }
  } else if (options.sweep_yaw_step_deg > 0 && options.sweep_offset_step_m > 0 &&
             left.norm() > 1e-6) {
    const int yaw_steps = static_cast<int>(options.sweep_yaw_deg / options.sweep_yaw_step_deg);
    const int offset_steps =
        static_cast<int>(options.max_centre_offset_m / options.sweep_offset_step_m);
    for (int y = -yaw_steps; y <= yaw_steps; ++y) {
      const double yaw = y * options.sweep_yaw_step_deg * kDegToRad;
      Plane plane;
      plane.n = (std::cos(yaw) * left.normalized() + std::sin(yaw) * up.cross(left).normalized())
                    .normalized();
      if (std::abs(plane.n.dot(forward)) > max_forward) continue;
      for (int o = -offset_steps; o <= offset_steps; ++o) {
        plane.d = plane.n.dot(face.centre_in_world) + o * options.sweep_offset_step_m;
        sweep.push_back(plane);
      }
    }
  }
  std::vector<double> sweep_costs(sweep.size());
  ParallelFor(static_cast<int>(sweep.size()), 0, [&](int s) {
    sweep_costs[s] = scorer.Cost(sweep[s], -1, -1, nullptr, /*stride=*/3);
  });
  std::vector<int> sweep_order(sweep.size());
  for (std::size_t s = 0; s < sweep.size(); ++s) sweep_order[s] = static_cast<int>(s);
  const std::size_t kept = std::min<std::size_t>(sweep.size(), 8);
  std::partial_sort(sweep_order.begin(), sweep_order.begin() + kept, sweep_order.end(),
                    [&](int a, int b) { return sweep_costs[a] < sweep_costs[b]; });
  for (std::size_t s = 0; s < kept; ++s) {
    planes.push_back(sweep[sweep_order[s]]);
    plane_pairs.emplace_back(-1, -1);
  }
  if (pair_planes == 0) {
    return FailedPrecondition(
        "symmetry plane: no pair of the " + std::to_string(n) +
        " feature points makes an admissible plane (normal across the face, a face's width "
        "apart, alike textures); are they on one face?");
  }
  std::vector<double> costs(planes.size());
  ParallelFor(static_cast<int>(planes.size()), 0, [&](int h) {
    costs[h] = scorer.Cost(planes[h], plane_pairs[h].first, plane_pairs[h].second);
  });
  std::vector<int> order(planes.size());
  for (std::size_t h = 0; h < order.size(); ++h) order[h] = static_cast<int>(h);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return costs[a] < costs[b]; });

  // The best distinct hypotheses, refined.
  std::vector<int> candidates;
  for (int h : order) {
    if (static_cast<int>(candidates.size()) >= std::max(refine_candidates, 1)) break;
    bool distinct = true;
    for (int c : candidates) {
      if (std::abs(planes[h].n.dot(planes[c].n)) > std::cos(2 * kDegToRad) &&
          std::abs(planes[h].d - planes[c].d * planes[h].n.dot(planes[c].n)) < 0.003) {
        distinct = false;
      }
    }
    if (distinct) candidates.push_back(h);
  }
  std::vector<Plane> refined(candidates.size());
  std::vector<double> refined_cost(candidates.size());
  ParallelFor(static_cast<int>(candidates.size()), 0, [&](int c) {
    const Plane& start = planes[candidates[c]];
    refined[c] = start;
    refined_cost[c] = scorer.Cost(start);
    if (refine_candidates == 0) return;
    PlaneParameterization param;
    param.n0 = start.n;
    param.e1 = start.n.cross(forward).normalized();
    param.e2 = start.n.cross(param.e1).normalized();
    param.anchor = face.centre_in_world - (start.n.dot(face.centre_in_world) - start.d) * start.n;
    double value = 0;
    const Eigen::Vector3d step(options.refine_step_deg * kDegToRad,
                               options.refine_step_deg * kDegToRad, options.refine_step_m);
    const Eigen::Vector3d x = NelderMead(
        [&](const Eigen::Vector3d& p) {
          const Plane plane = param.At(p);
          // Planes outside the hypotheses' constraints are not symmetry planes of this face.
          if (!admissible_plane(plane)) return 10.0 + options.outside_cost;
          return scorer.Cost(plane);
        },
        Eigen::Vector3d::Zero(), step, options.refine_evaluations, &value);
    if (value < refined_cost[c]) {
      refined[c] = param.At(x);
      refined_cost[c] = value;
    }
  });
  const int best = static_cast<int>(std::min_element(refined_cost.begin(), refined_cost.end()) -
                                    refined_cost.begin());
  SymmetryPlane out = ToResult(refined[best], scorer.left(), face.centre_in_world);
  std::vector<double> per_point;
  out.score = scorer.Cost(refined[best], -1, -1, &per_point);
  out.hypothesis_score = costs[order.front()];
  out.points = n;
  out.hypotheses = static_cast<int>(pair_planes + sweep.size() + (tracked ? 1 : 0));
  out.inliers = static_cast<int>(std::count_if(per_point.begin(), per_point.end(), [&](double d) {
    return d < options.inlier_dissimilarity;
  }));
  return out;
}

Result<double> SymmetryDissimilarity(const TriangleMesh& mesh, const FaceArea& face,
                                     const std::vector<GazeView>& views,
                                     const std::vector<FacePoint3d>& points,
                                     const SymmetryPlane& plane,
                                     const SymmetryPlaneOptions& options,
                                     std::vector<double>* per_point) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  ENSEMBLE_RETURN_IF_ERROR(CheckInput(mesh, face, views));
  const FaceArea proxy = ShapeProxy(mesh, face, options);
  const FaceSurface surface(mesh, proxy);
  if (surface.empty()) {
    return InvalidArgument("symmetry plane: the face area's vertices span no triangle");
  }
  const Scorer scorer(mesh, surface, proxy, views, points, options);
  if (scorer.empty()) return FailedPrecondition("symmetry plane: no view sees the face area");
  Plane p;
  p.n = plane.normal_in_world.normalized();
  p.d = p.n.dot(plane.point_in_world);
  return scorer.Cost(p, -1, -1, per_point);
}

FaceFrame FaceFrameFromSymmetryPlane(const SymmetryPlane& plane, const FaceArea& face) {
  const Eigen::Vector3d y = plane.normal_in_world.normalized();
  Eigen::Vector3d x = face.direction_in_world - face.direction_in_world.dot(y) * y;
  if (x.norm() < 1e-9) x = y.unitOrthogonal();
  x.normalize();
  Eigen::Matrix3d r;
  r.col(0) = x;
  r.col(1) = y;
  r.col(2) = x.cross(y);
  const Eigen::Vector3d origin =
      face.centre_in_world - y.dot(face.centre_in_world - plane.point_in_world) * y;
  return FaceFrame{Rigid3d(Eigen::Quaterniond(r), origin)};
}

}  // namespace ensemble::gaze
