#include "reconstruct/gaze/feature_points.h"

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

constexpr double kDegToRad = std::numbers::pi / 180;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// The closest point to p on the triangle (a, b, c) (Ericson, Real-Time Collision Detection 5.1.5).
Eigen::Vector3d ClosestOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                  const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + d1 / (d1 - d3) * ab;
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + d2 / (d2 - d6) * ac;
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b);
  }
  const double denom = 1 / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

double Zncc(const std::vector<float>& a, const std::vector<float>& b) {
  double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
  const std::size_t n = a.size();
  for (std::size_t i = 0; i < n; ++i) {
    if (std::isnan(b[i]) || std::isnan(a[i])) return -1;
    sa += a[i];
    sb += b[i];
    saa += a[i] * a[i];
    sbb += b[i] * b[i];
    sab += a[i] * b[i];
  }
  const double va = saa - sa * sa / n, vb = sbb - sb * sb / n;
  if (va <= 1e-9 || vb <= 1e-9) return -1;
  return (sab - sa * sb / n) / std::sqrt(va * vb);
}

// The midpoint of the shortest segment between two rays; nullopt when they are parallel.
std::optional<Eigen::Vector3d> MidpointOfRays(const Ray3d& r1, const Ray3d& r2) {
  const Eigen::Vector3d w = r1.origin_in_world - r2.origin_in_world;
  const double b = r1.direction_in_world.dot(r2.direction_in_world);
  const double d = r1.direction_in_world.dot(w), e = r2.direction_in_world.dot(w);
  const double denom = 1 - b * b;
  if (denom < 1e-9) return std::nullopt;
  const double s = (b * e - d) / denom, t = (e - b * d) / denom;
  if (s <= 0 || t <= 0) return std::nullopt;
  return 0.5 * (r1.At(s) + r2.At(t));
}

// One view's camera and grey image.
struct View {
  const Camera* camera = nullptr;
  GreySampler grey;
  cv::Mat grey8;  // the pixels of `roi`
  cv::Rect roi;   // of the image: around the face
};

// How far outside the face area's projection a view is read.
constexpr int kSearchMarginPx = 64;

// A window of the reference view: its pixels' grey values and world rays.
struct Window {
  std::vector<float> values;  // (2 half + 1)² grey values, (dy, dx) row-major
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  int half = 0;
  // Unit rays from the camera centre through the centre pixel and the edges' midpoints (+dx,
  // −dx, +dy, −dy): all that WarpWindow needs.
  Eigen::Vector3d centre_direction = Eigen::Vector3d::UnitZ();
  std::array<Eigen::Vector3d, 4> edge_directions;

  std::size_t centre_index() const { return values.size() / 2; }
};

std::optional<Window> MakeWindow(const View& view, const Eigen::Vector2d& pixel, int half) {
  Window window;
  window.origin = view.camera->CentreInWorld();
  window.half = half;
  for (int dy = -half; dy <= half; ++dy) {
    for (int dx = -half; dx <= half; ++dx) {
      const float value = view.grey.At(pixel.x() + dx, pixel.y() + dy);
      if (std::isnan(value)) return std::nullopt;
      window.values.push_back(value);
    }
  }
  auto ray = [&](int dx, int dy) {
    return view.camera->WorldRayFromPixel(pixel + Eigen::Vector2d(dx, dy));
  };
  const Result<Ray3d> centre = ray(0, 0);
  if (!centre.ok()) return std::nullopt;
  window.centre_direction = centre->direction_in_world;
  const int offsets[4][2] = {{half, 0}, {-half, 0}, {0, half}, {0, -half}};
  for (int k = 0; k < 4; ++k) {
    const Result<Ray3d> edge = ray(offsets[k][0], offsets[k][1]);
    if (!edge.ok()) return std::nullopt;
    window.edge_directions[k] = edge->direction_in_world;
  }
  return window;
}

double StdDev(const std::vector<float>& values) {
  double s = 0, ss = 0;
  for (float v : values) {
    s += v;
    ss += v * v;
  }
  const double n = static_cast<double>(values.size());
  return std::sqrt(std::max(0.0, ss / n - (s / n) * (s / n)));
}

// Where the window's pixels land in `to` through the plane (x, n); false when its centre or
// edges miss. A window spans a few pixels, over which the plane's homography and the lenses are
// affine: its centre and edge midpoints are mapped exactly, the other pixels between them.
bool WarpWindow(const Window& window, const Eigen::Vector3d& x, const Eigen::Vector3d& n,
                const Camera& to, std::vector<Eigen::Vector2d>* out) {
  const int h = window.half, w = 2 * h + 1;
  const double num = n.dot(x - window.origin);
  auto map = [&](const Eigen::Vector3d& direction) -> std::optional<Eigen::Vector2d> {
    const double den = n.dot(direction);
    if (std::abs(den) < 1e-6) return std::nullopt;
    const double t = num / den;
    if (t <= 0) return std::nullopt;
    return to.PixelFromWorld(window.origin + t * direction);
  };
  const auto centre = map(window.centre_direction);
  if (!centre) return false;
  Eigen::Vector2d per_dx = Eigen::Vector2d::Zero(), per_dy = Eigen::Vector2d::Zero();
  if (h > 0) {
    std::array<Eigen::Vector2d, 4> edge;
    for (int k = 0; k < 4; ++k) {
      const auto pixel = map(window.edge_directions[k]);
      if (!pixel) return false;
      edge[k] = *pixel;
    }
    per_dx = (edge[0] - edge[1]) / (2.0 * h);
    per_dy = (edge[2] - edge[3]) / (2.0 * h);
  }
  out->resize(window.values.size());
  for (int dy = -h; dy <= h; ++dy) {
    for (int dx = -h; dx <= h; ++dx) {
      (*out)[(dy + h) * w + (dx + h)] = *centre + dx * per_dx + dy * per_dy;
    }
  }
  return true;
}

double ScoreAt(const Window& window, const std::vector<Eigen::Vector2d>& warped,
               const Eigen::Vector2d& shift, const View& to, std::vector<float>* scratch) {
  scratch->resize(warped.size());
  for (std::size_t i = 0; i < warped.size(); ++i) {
    (*scratch)[i] = to.grey.At(warped[i].x() + shift.x(), warped[i].y() + shift.y());
  }
  return Zncc(window.values, *scratch);
}

struct Search {
  bool found = false;
  double t = 0;                       // along the reference ray
  double best = -1, second = -1;      // ZNCC of the best and the second-best peak
  Eigen::Vector2d match_px;           // in the other view
  std::vector<Eigen::Vector2d> warp;  // the window's pixels in the other view at the match
};

// Searches the reference window's ray over [t_lo, t_hi] for the best ZNCC in `to`.
Search SearchAlongRay(const Window& window, const Eigen::Vector3d& normal, double t_lo, double t_hi,
                      const View& to, const FacePointOptions& options) {
  Search out;
  const std::size_t centre = window.centre_index();
  const Eigen::Vector3d& d = window.centre_direction;
  const auto lo_px = to.camera->PixelFromWorld(window.origin + t_lo * d);
  const auto hi_px = to.camera->PixelFromWorld(window.origin + t_hi * d);
  if (!lo_px || !hi_px) return out;
  const int steps = std::clamp(
      static_cast<int>(std::ceil((*hi_px - *lo_px).norm() / options.search_step_px)), 4, 2000);
  std::vector<double> scores(steps + 1, -1), ts(steps + 1);
  std::vector<Eigen::Vector2d> centres(steps + 1, Eigen::Vector2d::Zero());
  std::vector<Eigen::Vector2d> warp;
  std::vector<float> scratch;
  for (int i = 0; i <= steps; ++i) {
    ts[i] = t_lo + (t_hi - t_lo) * i / steps;
    const Eigen::Vector3d x = window.origin + ts[i] * d;
    if (!WarpWindow(window, x, normal, *to.camera, &warp)) continue;
    centres[i] = warp[centre];
    scores[i] = ScoreAt(window, warp, Eigen::Vector2d::Zero(), to, &scratch);
  }
  const int best =
      static_cast<int>(std::max_element(scores.begin(), scores.end()) - scores.begin());
  if (best == 0 || best == steps || scores[best] <= -1) return out;  // the peak lies beyond
  out.best = scores[best];
  for (int i = 1; i < steps; ++i) {
    if (scores[i] >= scores[i - 1] && scores[i] >= scores[i + 1] && i != best &&
        (centres[i] - centres[best]).norm() > options.uniqueness_exclusion_px) {
      out.second = std::max(out.second, scores[i]);
    }
  }
  // The ends count as peaks of their own when they rise towards the range's edge.
  for (int i : {0, steps}) {
    if ((centres[i] - centres[best]).norm() > options.uniqueness_exclusion_px) {
      const int inner = i == 0 ? 1 : steps - 1;
      if (scores[i] >= scores[inner]) out.second = std::max(out.second, scores[i]);
    }
  }
  // Sub-step refinement: the parabola through the peak and its neighbours.
  const double s0 = scores[best - 1], s1 = scores[best], s2 = scores[best + 1];
  const double curvature = s0 - 2 * s1 + s2;
  double offset = curvature < 0 ? 0.5 * (s0 - s2) / curvature : 0;
  offset = std::clamp(offset, -0.5, 0.5);
  out.t = ts[best] + offset * (t_hi - t_lo) / steps;
  if (!WarpWindow(window, window.origin + out.t * d, normal, *to.camera, &out.warp)) return out;
  out.match_px = out.warp[centre];
  out.found = true;
  return out;
}

// The 2D shift of the warped window in `to` (within ±1.25 px) that maximizes the ZNCC.
Eigen::Vector2d RefineShift(const Window& window, const std::vector<Eigen::Vector2d>& warp,
                            const View& to, double* score) {
  std::vector<float> scratch;
  constexpr int kHalf = 2;
  constexpr double kStep = 0.5;
  double grid[2 * kHalf + 1][2 * kHalf + 1];
  int bi = kHalf, bj = kHalf;
  for (int j = -kHalf; j <= kHalf; ++j) {
    for (int i = -kHalf; i <= kHalf; ++i) {
      grid[j + kHalf][i + kHalf] =
          ScoreAt(window, warp, Eigen::Vector2d(i, j) * kStep, to, &scratch);
      if (grid[j + kHalf][i + kHalf] > grid[bj][bi]) {
        bi = i + kHalf;
        bj = j + kHalf;
      }
    }
  }
  auto parabola = [](double a, double b, double c) {
    const double curvature = a - 2 * b + c;
    return curvature < 0 ? std::clamp(0.5 * (a - c) / curvature, -0.5, 0.5) : 0.0;
  };
  Eigen::Vector2d shift((bi - kHalf) * kStep, (bj - kHalf) * kStep);
  if (bi > 0 && bi < 2 * kHalf) {
    shift.x() += kStep * parabola(grid[bj][bi - 1], grid[bj][bi], grid[bj][bi + 1]);
  }
  if (bj > 0 && bj < 2 * kHalf) {
    shift.y() += kStep * parabola(grid[bj - 1][bi], grid[bj][bi], grid[bj + 1][bi]);
  }
  *score = ScoreAt(window, warp, shift, to, &scratch);
  if (*score < grid[bj][bi]) {
    shift = Eigen::Vector2d((bi - kHalf) * kStep, (bj - kHalf) * kStep);
    *score = grid[bj][bi];
  }
  return shift;
}

// Whether the surface point x (normal n) is seen by `camera`: facing it and not hidden by the
// face area itself.
bool SeesPoint(const Camera& camera, const FaceSurface& surface, const Eigen::Vector3d& x,
               const Eigen::Vector3d& n, double max_obliquity_deg) {
  const Eigen::Vector3d to_camera = camera.CentreInWorld() - x;
  const double distance = to_camera.norm();
  if (n.dot(to_camera) < std::cos(max_obliquity_deg * kDegToRad) * distance) return false;
  const auto pixel = camera.PixelFromWorld(x);
  if (!pixel || !camera.intrinsics.Contains(*pixel)) return false;
  const auto hit = surface.Intersect({camera.CentreInWorld(), -to_camera / distance});
  return !hit || hit->t > distance - 0.01;
}

// The corners of the face area in one view.
std::vector<Eigen::Vector2d> FaceCorners(const View& view, const TriangleMesh& mesh,
                                         const std::vector<char>& in_face,
                                         const FacePointOptions& options) {
  cv::Mat mask = cv::Mat::zeros(view.grey8.size(), CV_8U);
  const cv::Point offset = view.roi.tl();
  const Eigen::Vector3d centre = view.camera->CentreInWorld();
  for (const auto& f : mesh.faces) {
    if (!in_face[f[0]] || !in_face[f[1]] || !in_face[f[2]]) continue;
    const Eigen::Vector3d a = mesh.vertices_in_world[f[0]].cast<double>();
    const Eigen::Vector3d b = mesh.vertices_in_world[f[1]].cast<double>();
    const Eigen::Vector3d c = mesh.vertices_in_world[f[2]].cast<double>();
    if ((b - a).cross(c - a).dot(centre - a) <= 0) continue;  // facing away
    cv::Point corners[3];
    bool ok = true;
    for (int k = 0; k < 3; ++k) {
      const auto pixel = view.camera->PixelFromWorld(k == 0 ? a : k == 1 ? b : c);
      if (!pixel) {
        ok = false;
        break;
      }
      corners[k] = cv::Point(static_cast<int>(std::lround(pixel->x())),
                             static_cast<int>(std::lround(pixel->y()))) -
                   offset;
    }
    if (ok) cv::fillConvexPoly(mask, corners, 3, cv::Scalar(255));
  }
  std::vector<cv::Point2f> found;
  if (cv::countNonZero(mask) == 0) return {};
  cv::goodFeaturesToTrack(view.grey8, found, options.max_corners_per_view, options.corner_quality,
                          options.corner_min_distance_px, mask, options.corner_block_size);
  std::vector<Eigen::Vector2d> out;
  out.reserve(found.size());
  for (const cv::Point2f& p : found) {
    out.emplace_back(std::round(p.x) + offset.x, std::round(p.y) + offset.y);
  }
  return out;
}

// Matches the corners of view a in view b.
std::vector<FacePoint3d> MatchPair(const std::vector<View>& views, int a, int b,
                                   const std::vector<Eigen::Vector2d>& corners,
                                   const FaceSurface& surface, const FacePointOptions& options) {
  std::vector<FacePoint3d> out;
  const View& va = views[a];
  const View& vb = views[b];
  if (va.camera == nullptr || vb.camera == nullptr) return out;  // the face is not in the view
  const int half = options.patch_half_size_px;
  for (const Eigen::Vector2d& pixel : corners) {
    const auto window = MakeWindow(va, pixel, half);
    if (!window || StdDev(window->values) < options.min_patch_stddev) continue;
    const Ray3d ray{window->origin, window->centre_direction};
    const auto hit = surface.Intersect(ray);
    if (!hit) continue;
    const Eigen::Vector3d on_mesh = ray.At(hit->t);
    if (!SeesPoint(*vb.camera, surface, on_mesh, hit->normal_in_world, 80)) continue;
    const Search forward =
        SearchAlongRay(*window, hit->normal_in_world, hit->t - options.depth_margin_m,
                       hit->t + options.depth_margin_m, vb, options);
    if (!forward.found || forward.best < options.min_zncc ||
        forward.second > options.max_second_ratio * forward.best) {
      continue;
    }
    // A 2D sub-pixel refinement in b, then the reverse search from there.
    double score = 0;
    const Eigen::Vector2d shift = RefineShift(*window, forward.warp, vb, &score);
    const Eigen::Vector2d pixel_b = forward.match_px + shift;
    const auto back_window = MakeWindow(vb, pixel_b, half);
    if (!back_window) continue;
    const Ray3d ray_b{back_window->origin, back_window->centre_direction};
    const auto hit_b = surface.Intersect(ray_b);
    const double t_b = hit_b ? hit_b->t : (on_mesh - ray_b.origin_in_world).norm();
    const Search backward =
        SearchAlongRay(*back_window, hit->normal_in_world, t_b - options.depth_margin_m,
                       t_b + options.depth_margin_m, va, options);
    if (!backward.found || backward.second > options.max_second_ratio * backward.best) continue;
    double back_score = 0;
    const Eigen::Vector2d back_shift = RefineShift(*back_window, backward.warp, va, &back_score);
    if ((backward.match_px + back_shift - pixel).norm() > options.max_back_error_px) continue;

    const auto x = MidpointOfRays(ray, ray_b);
    if (!x) continue;
    const auto pa = va.camera->PixelFromWorld(*x);
    const auto pb = vb.camera->PixelFromWorld(*x);
    if (!pa || !pb) continue;
    const double reprojection = 0.5 * ((*pa - pixel).norm() + (*pb - pixel_b).norm());
    if (reprojection > options.max_reprojection_error_px) continue;
    if (std::abs((*x - ray.origin_in_world).dot(ray.direction_in_world) - hit->t) >
        options.max_mesh_distance_m) {
      continue;
    }
    FacePoint3d point;
    point.position_in_world = *x;
    point.view_a = a;
    point.view_b = b;
    point.pixel_a = pixel;
    point.pixel_b = pixel_b;
    point.zncc = score;
    point.reprojection_error_px = reprojection;
    out.push_back(point);
  }
  return out;
}

}  // namespace

Status FacePointOptions::Validate() const {
  if (!(max_view_obliquity_deg > 0 && max_view_obliquity_deg < 90)) {
    return InvalidArgument("face points: max_view_obliquity_deg must be in (0, 90)");
  }
  if (!(min_pair_angle_deg >= 0 && max_pair_angle_deg > min_pair_angle_deg &&
        max_pair_angle_deg < 120)) {
    return InvalidArgument(
        "face points: the pair angles must satisfy 0 <= min_pair_angle_deg < max_pair_angle_deg "
        "< 120");
  }
  if (max_corners_per_view < 1 || !(corner_quality > 0 && corner_quality < 1) ||
      !(corner_min_distance_px >= 0) || corner_block_size < 2) {
    return InvalidArgument(
        "face points: need max_corners_per_view >= 1, corner_quality in (0, 1), "
        "corner_min_distance_px >= 0 and corner_block_size >= 2");
  }
  if (patch_half_size_px < 1 || patch_half_size_px > 15) {
    return InvalidArgument("face points: patch_half_size_px must be in [1, 15]");
  }
  if (!(min_patch_stddev >= 0))
    return InvalidArgument("face points: min_patch_stddev must be >= 0");
  if (!(depth_margin_m > 0 && depth_margin_m < 1) || !(search_step_px > 0.05)) {
    return InvalidArgument(
        "face points: depth_margin_m must be in (0, 1) m and search_step_px above 0.05");
  }
  if (!(min_zncc > -1 && min_zncc < 1) || !(max_second_ratio > 0 && max_second_ratio <= 1)) {
    return InvalidArgument(
        "face points: min_zncc must be in (-1, 1) and max_second_ratio in (0, 1]");
  }
  if (!(uniqueness_exclusion_px >= 0) || !(max_back_error_px > 0) ||
      !(max_reprojection_error_px > 0) || !(max_mesh_distance_m > 0) || !(merge_distance_m >= 0)) {
    return InvalidArgument(
        "face points: uniqueness_exclusion_px and merge_distance_m must be >= 0, and "
        "max_back_error_px, max_reprojection_error_px and max_mesh_distance_m positive");
  }
  return Status::Ok();
}

GreySampler::GreySampler(const cv::Mat& image)
    : GreySampler(image, cv::Rect(0, 0, image.cols, image.rows)) {}

GreySampler::GreySampler(const cv::Mat& image, const cv::Rect& roi) {
  const cv::Rect clipped = roi & cv::Rect(0, 0, image.cols, image.rows);
  if (clipped.area() == 0) return;
  offset_ = clipped.tl();
  cv::Mat grey8;
  if (image.channels() == 3) {
    cv::cvtColor(image(clipped), grey8, cv::COLOR_RGB2GRAY);
  } else {
    grey8 = image(clipped);
  }
  grey8.convertTo(grey_, CV_32F);
}

cv::Rect ProjectedBox(const Camera& camera, const TriangleMesh& mesh,
                      const std::vector<std::uint32_t>& vertices, int margin_px, cv::Size size) {
  double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
  for (std::uint32_t v : vertices) {
    if (v >= mesh.vertices_in_world.size()) continue;
    const auto pixel = camera.PixelFromWorld(mesh.vertices_in_world[v].cast<double>());
    if (!pixel) continue;
    x0 = std::min(x0, pixel->x());
    y0 = std::min(y0, pixel->y());
    x1 = std::max(x1, pixel->x());
    y1 = std::max(y1, pixel->y());
  }
  if (x1 < x0) return {};
  return cv::Rect(cv::Point(static_cast<int>(std::floor(x0)) - margin_px,
                            static_cast<int>(std::floor(y0)) - margin_px),
                  cv::Point(static_cast<int>(std::ceil(x1)) + margin_px + 1,
                            static_cast<int>(std::ceil(y1)) + margin_px + 1)) &
         cv::Rect(cv::Point(0, 0), size);
}

float GreySampler::At(double x_image, double y_image) const {
  const double x = x_image - offset_.x, y = y_image - offset_.y;
  if (!(x >= 0 && y >= 0 && x <= grey_.cols - 1 && y <= grey_.rows - 1)) return kNaN;
  const int x0 = std::min(static_cast<int>(x), grey_.cols - 2);
  const int y0 = std::min(static_cast<int>(y), grey_.rows - 2);
  const float fx = static_cast<float>(x - x0), fy = static_cast<float>(y - y0);
  const float* r0 = grey_.ptr<float>(y0) + x0;
  const float* r1 = grey_.ptr<float>(y0 + 1) + x0;
  return (1 - fy) * ((1 - fx) * r0[0] + fx * r0[1]) + fy * ((1 - fx) * r1[0] + fx * r1[1]);
}

FaceSurface::FaceSurface(const TriangleMesh& mesh, const FaceArea& face) {
  std::vector<char> in_face(mesh.vertices_in_world.size(), 0);
  for (std::uint32_t v : face.vertices) {
    if (v < in_face.size()) in_face[v] = 1;
  }
  const std::vector<Eigen::Vector3f> normals = VertexNormals(mesh);
  box_min_ = Eigen::Vector3d::Constant(std::numeric_limits<double>::max());
  box_max_ = -box_min_;
  for (const auto& f : mesh.faces) {
    if (!in_face[f[0]] || !in_face[f[1]] || !in_face[f[2]]) continue;
    Triangle t;
    t.a = mesh.vertices_in_world[f[0]].cast<double>();
    t.b = mesh.vertices_in_world[f[1]].cast<double>();
    t.c = mesh.vertices_in_world[f[2]].cast<double>();
    t.na = normals[f[0]].cast<double>();
    t.nb = normals[f[1]].cast<double>();
    t.nc = normals[f[2]].cast<double>();
    const Eigen::Vector3d n = (t.b - t.a).cross(t.c - t.a);
    if (n.norm() <= 0) continue;
    t.normal = n.normalized();
    for (const Eigen::Vector3d* p : {&t.a, &t.b, &t.c}) {
      box_min_ = box_min_.cwiseMin(*p);
      box_max_ = box_max_.cwiseMax(*p);
    }
    triangles_.push_back(t);
  }
}

cv::Mat FaceSurface::DistanceImage(const Camera& camera, const cv::Rect& roi) const {
  cv::Mat distance(roi.size(), CV_32F, cv::Scalar(std::numeric_limits<float>::quiet_NaN()));
  const Eigen::Vector3d centre = camera.CentreInWorld();
  for (const Triangle& tri : triangles_) {
    const Eigen::Vector3d* corners[3] = {&tri.a, &tri.b, &tri.c};
    Eigen::Vector2d pixel[3];
    double inv_z[3];
    bool in_front = true;
    for (int k = 0; k < 3 && in_front; ++k) {
      const double z = (camera.cam_from_world * *corners[k]).z();
      const auto p = camera.PixelFromWorld(*corners[k]);
      in_front = z > 0 && p.has_value();
      if (!in_front) break;
      pixel[k] = *p - Eigen::Vector2d(roi.x, roi.y);
      inv_z[k] = 1 / z;
    }
    if (!in_front) continue;
    RasterizeTriangle(pixel[0], pixel[1], pixel[2], 0, 0, roi.width, roi.height,
                      [&](int x, int y, double w0, double w1, double w2) {
                        // Perspective-correct weights: screen-space ones are affine in 1/z.
                        const double p0 = w0 * inv_z[0], p1 = w1 * inv_z[1], p2 = w2 * inv_z[2];
                        const double sum = p0 + p1 + p2;
                        const Eigen::Vector3d hit = (p0 * tri.a + p1 * tri.b + p2 * tri.c) / sum;
                        const float t = static_cast<float>((hit - centre).norm());
                        float& d = distance.at<float>(y, x);
                        if (!(d <= t)) d = t;
                      });
  }
  return distance;
}

std::optional<FaceSurface::Hit> FaceSurface::Intersect(const Ray3d& ray) const {
  if (triangles_.empty()) return std::nullopt;
  // The slab test against the bounds first.
  double t_min = 0, t_max = std::numeric_limits<double>::max();
  for (int k = 0; k < 3; ++k) {
    const double o = ray.origin_in_world[k], d = ray.direction_in_world[k];
    if (std::abs(d) < 1e-12) {
      if (o < box_min_[k] || o > box_max_[k]) return std::nullopt;
      continue;
    }
    double t0 = (box_min_[k] - o) / d, t1 = (box_max_[k] - o) / d;
    if (t0 > t1) std::swap(t0, t1);
    t_min = std::max(t_min, t0);
    t_max = std::min(t_max, t1);
    if (t_min > t_max + 1e-9) return std::nullopt;
  }
  std::optional<Hit> best;
  for (const Triangle& tri : triangles_) {
    // Möller–Trumbore.
    const Eigen::Vector3d e1 = tri.b - tri.a, e2 = tri.c - tri.a;
    const Eigen::Vector3d p = ray.direction_in_world.cross(e2);
    const double det = e1.dot(p);
    if (std::abs(det) < 1e-14) continue;
    const double inv = 1 / det;
    const Eigen::Vector3d s = ray.origin_in_world - tri.a;
    const double u = s.dot(p) * inv;
    if (u < 0 || u > 1) continue;
    const Eigen::Vector3d q = s.cross(e1);
    const double v = ray.direction_in_world.dot(q) * inv;
    if (v < 0 || u + v > 1) continue;
    const double t = e2.dot(q) * inv;
    if (t <= 0 || (best && t >= best->t)) continue;
    Eigen::Vector3d n = (1 - u - v) * tri.na + u * tri.nb + v * tri.nc;
    n = n.norm() > 0 ? n.normalized() : tri.normal;
    best = Hit{t, n};
  }
  return best;
}

double FaceSurface::Distance(const Eigen::Vector3d& p, Eigen::Vector3d* normal) const {
  double best = std::numeric_limits<double>::infinity();
  for (const Triangle& tri : triangles_) {
    const double d2 = (ClosestOnTriangle(p, tri.a, tri.b, tri.c) - p).squaredNorm();
    if (d2 < best) {
      best = d2;
      if (normal) *normal = tri.normal;
    }
  }
  return std::sqrt(best);
}

Result<std::vector<FacePoint3d>> TriangulateFacePoints(const TriangleMesh& mesh,
                                                       const FaceArea& face,
                                                       const std::vector<GazeView>& views,
                                                       const FacePointOptions& options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  if (face.vertices.empty()) return InvalidArgument("face points: the face area has no vertices");
  for (std::uint32_t v : face.vertices) {
    if (v >= mesh.vertices_in_world.size()) {
      return InvalidArgument("face points: face vertex " + std::to_string(v) +
                             " is not in the mesh (" +
                             std::to_string(mesh.vertices_in_world.size()) +
                             " vertices); pass the mesh the face area was found on");
    }
  }
  for (std::size_t i = 0; i < views.size(); ++i) {
    const cv::Mat& image = views[i].image;
    if (image.empty() || image.depth() != CV_8U ||
        (image.channels() != 1 && image.channels() != 3)) {
      return InvalidArgument("face points: view " + std::to_string(i) +
                             " has no 8-bit grey or RGB image");
    }
  }
  const FaceSurface surface(mesh, face);
  if (surface.empty()) {
    return InvalidArgument("face points: the face area's vertices span no triangle of the mesh");
  }
  std::vector<char> in_face(mesh.vertices_in_world.size(), 0);
  for (std::uint32_t v : face.vertices) in_face[v] = 1;

  // The views that see the face frontally enough.
  const Eigen::Vector3d direction = face.direction_in_world.normalized();
  std::vector<int> usable;
  for (std::size_t i = 0; i < views.size(); ++i) {
    const Camera& camera = views[i].camera;
    const Eigen::Vector3d to_camera = (camera.CentreInWorld() - face.centre_in_world).normalized();
    const auto pixel = camera.PixelFromWorld(face.centre_in_world);
    if (!pixel || !camera.intrinsics.Contains(*pixel)) continue;
    if (direction.dot(to_camera) < std::cos(options.max_view_obliquity_deg * kDegToRad)) continue;
    usable.push_back(static_cast<int>(i));
  }
  std::vector<std::pair<int, int>> pairs;
  for (int a : usable) {
    for (int b : usable) {
      if (a == b) continue;
      const Eigen::Vector3d ra = views[a].camera.CentreInWorld() - face.centre_in_world;
      const Eigen::Vector3d rb = views[b].camera.CentreInWorld() - face.centre_in_world;
      const double angle =
          std::acos(std::clamp(ra.normalized().dot(rb.normalized()), -1.0, 1.0)) / kDegToRad;
      if (angle >= options.min_pair_angle_deg && angle <= options.max_pair_angle_deg) {
        pairs.emplace_back(a, b);
      }
    }
  }
  if (pairs.empty()) return std::vector<FacePoint3d>{};

  std::vector<View> prepared(views.size());
  std::vector<std::vector<Eigen::Vector2d>> corners(views.size());
  ParallelFor(static_cast<int>(usable.size()), 0, [&](int k) {
    const int i = usable[k];
    View& view = prepared[i];
    view.camera = &views[i].camera;
    // The face's pixels and what a search along a ray reaches from them (depth_margin_m: a few
    // pixels in a neighbouring view).
    const cv::Rect roi =
        ProjectedBox(views[i].camera, mesh, face.vertices, kSearchMarginPx, views[i].image.size());
    if (roi.area() == 0) return;
    view.grey = GreySampler(views[i].image, roi);
    view.roi = roi;
    if (views[i].image.channels() == 3) {
      cv::cvtColor(views[i].image(roi), view.grey8, cv::COLOR_RGB2GRAY);
    } else {
      view.grey8 = views[i].image(roi);
    }
    corners[i] = FaceCorners(view, mesh, in_face, options);
  });
  std::vector<std::vector<FacePoint3d>> per_pair(pairs.size());
  ParallelFor(static_cast<int>(pairs.size()), 0, [&](int k) {
    const auto [a, b] = pairs[k];
    per_pair[k] = MatchPair(prepared, a, b, corners[a], surface, options);
  });

  std::vector<FacePoint3d> all;
  for (const auto& points : per_pair) all.insert(all.end(), points.begin(), points.end());
  std::stable_sort(all.begin(), all.end(),
                   [](const FacePoint3d& l, const FacePoint3d& r) { return l.zncc > r.zncc; });
  std::vector<FacePoint3d> kept;
  const double merge2 = options.merge_distance_m * options.merge_distance_m;
  for (const FacePoint3d& p : all) {
    bool near = false;
    for (const FacePoint3d& q : kept) {
      if ((p.position_in_world - q.position_in_world).squaredNorm() < merge2) {
        near = true;
        break;
      }
    }
    if (!near) kept.push_back(p);
  }
  return kept;
}

}  // namespace ensemble::gaze
