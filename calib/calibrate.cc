#include "calib/calibrate.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iterator>
#include <numeric>
#include <set>
#include <thread>

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

namespace ensemble::calib {

namespace {

using Pose6 = std::array<double, 6>;        // angle-axis (rad), translation (m)
using Intrinsics9 = std::array<double, 9>;  // fx fy cx cy k1 k2 p1 p2 k3

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

Pose6 PoseFromRigid(const Rigid3d& r) {
  const Eigen::AngleAxisd aa(r.rotation);
  const Eigen::Vector3d v = aa.angle() * aa.axis();
  return {v.x(), v.y(), v.z(), r.translation.x(), r.translation.y(), r.translation.z()};
}

Rigid3d RigidFromPose(const double* p) {
  const Eigen::Vector3d v(p[0], p[1], p[2]);
  const double angle = v.norm();
  const Eigen::Quaterniond q = angle < 1e-15
                                   ? Eigen::Quaterniond::Identity()
                                   : Eigen::Quaterniond(Eigen::AngleAxisd(angle, v / angle));
  return Rigid3d(q, Eigen::Vector3d(p[3], p[4], p[5]));
}

Rigid3d RigidFromCv(const cv::Mat& rvec, const cv::Mat& tvec) {
  const double p[6] = {rvec.at<double>(0), rvec.at<double>(1), rvec.at<double>(2),
                       tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)};
  return RigidFromPose(p);
}

double AngleBetween(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return a.angularDistance(b);
}

// OpenCV's pinhole with k1 k2 p1 p2 k3 (core/camera_model.h), templated for autodiff.
template <typename T>
void ProjectToPixel(const T* intr, const T* p_in_cam, T* pixel) {
  const T x = p_in_cam[0] / p_in_cam[2];
  const T y = p_in_cam[1] / p_in_cam[2];
  const T r2 = x * x + y * y;
  const T radial = T(1) + intr[4] * r2 + intr[5] * r2 * r2 + intr[8] * r2 * r2 * r2;
  const T xd = x * radial + T(2) * intr[6] * x * y + intr[7] * (r2 + T(2) * x * x);
  const T yd = y * radial + intr[6] * (r2 + T(2) * y * y) + T(2) * intr[7] * x * y;
  pixel[0] = intr[0] * xd + intr[2];
  pixel[1] = intr[1] * yd + intr[3];
}

// A board corner seen by a camera: board pose (reference_from_board), camera pose
// (cam_from_reference) and intrinsics.
struct ReprojectionError {
  Eigen::Vector3d corner_in_board;
  Eigen::Vector2d observed_px;
  double weight = 1.0;  // the view's noise relative to all views' (see ViewWeights)

  template <typename T>
  bool operator()(const T* intr, const T* cam_from_ref, const T* ref_from_board,
                  T* residual) const {
    const T p[3] = {T(corner_in_board.x()), T(corner_in_board.y()), T(corner_in_board.z())};
    T p_ref[3], p_cam[3];
    ceres::AngleAxisRotatePoint(ref_from_board, p, p_ref);
    for (int i = 0; i < 3; ++i) p_ref[i] += ref_from_board[3 + i];
    ceres::AngleAxisRotatePoint(cam_from_ref, p_ref, p_cam);
    for (int i = 0; i < 3; ++i) p_cam[i] += cam_from_ref[3 + i];
    T pixel[2];
    ProjectToPixel(intr, p_cam, pixel);
    residual[0] = T(weight) * (pixel[0] - T(observed_px.x()));
    residual[1] = T(weight) * (pixel[1] - T(observed_px.y()));
    return true;
  }
};

// One observed corner.
struct Observation {
  int camera = 0;  // index into the working cameras
  int board = 0;   // index into the board poses
  int corner_id = 0;
  Eigen::Vector2d pixel;
  bool outlier = false;
  Eigen::Vector2d residual = Eigen::Vector2d::Zero();  // unweighted, pixels
  double weight = 1.0;
};

// Corners of steeply foreshortened views are noisier than face-on ones; least squares that
// treats them alike both loses precision and understates the uncertainty. Each view (camera and
// board pose) gets the weight σ_all / σ_view, with σ_view its residuals' spread shrunk towards
// σ_all by a prior worth 20 corners (a view of 8 corners says little about its own noise).
void ViewWeights(std::vector<Observation>* observations) {
  constexpr double kPriorComponents = 40;
  std::map<std::pair<int, int>, std::pair<double, int>> per_view;  // sum of squares, components
  double all_sq = 0;
  int all_n = 0;
  for (const Observation& o : *observations) {
    if (o.outlier) continue;
    auto& v = per_view[{o.camera, o.board}];
    v.first += o.residual.squaredNorm();
    v.second += 2;
    all_sq += o.residual.squaredNorm();
    all_n += 2;
  }
  if (all_n == 0) return;
  const double all_var = all_sq / all_n;
  for (Observation& o : *observations) {
    const auto it = per_view.find({o.camera, o.board});
    if (it == per_view.end()) continue;
    const double view_var =
        (it->second.first + kPriorComponents * all_var) / (it->second.second + kPriorComponents);
    o.weight = std::sqrt(all_var / view_var);
  }
}

// A camera being calibrated.
struct WorkingCamera {
  const CameraObservations* source = nullptr;
  Intrinsics9 intrinsics{};
  Pose6 cam_from_ref{};
  std::map<std::string, Rigid3d> cam_from_board;  // per usable view, from PnP
  bool connected = false;
};

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(int n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int Find(int i) { return parent[i] == i ? i : parent[i] = Find(parent[i]); }
  bool Join(int a, int b) {
    a = Find(a), b = Find(b);
    if (a == b) return false;
    parent[b] = a;
    return true;
  }
};

// Robust mean of rigid transforms: the rotation medoid, the mean of the rotations near it, and
// the component-wise median translation of those.
Rigid3d RobustAverage(const std::vector<Rigid3d>& samples) {
  const std::size_t n = samples.size();
  std::size_t medoid = 0;
  double best = 1e300;
  for (std::size_t i = 0; i < n; ++i) {
    double sum = 0;
    for (std::size_t j = 0; j < n; ++j)
      sum += AngleBetween(samples[i].rotation, samples[j].rotation);
    if (sum < best) best = sum, medoid = i;
  }
  std::vector<double> angles;
  for (const auto& s : samples)
    angles.push_back(AngleBetween(s.rotation, samples[medoid].rotation));
  std::vector<double> sorted = angles;
  std::nth_element(sorted.begin(), sorted.begin() + n / 2, sorted.end());
  const double limit = std::max(3.0 * sorted[n / 2], 0.2 / kRadToDeg);
  Eigen::Vector4d sum = Eigen::Vector4d::Zero();
  std::array<std::vector<double>, 3> t;
  const Eigen::Vector4d ref = samples[medoid].rotation.coeffs();
  for (std::size_t i = 0; i < n; ++i) {
    if (angles[i] > limit) continue;
    Eigen::Vector4d q = samples[i].rotation.coeffs();
    if (q.dot(ref) < 0) q = -q;
    sum += q;
    for (int k = 0; k < 3; ++k) t[k].push_back(samples[i].translation[k]);
  }
  Eigen::Vector3d median;
  for (int k = 0; k < 3; ++k) {
    std::nth_element(t[k].begin(), t[k].begin() + t[k].size() / 2, t[k].end());
    median[k] = t[k][t[k].size() / 2];
  }
  Eigen::Quaterniond q;
  q.coeffs() = sum.normalized();
  return Rigid3d(q, median);
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

struct InitSummary {
  int views = 0;  // views in OpenCV's initialization
  double rms_px = 0;
  int oblique = 0;  // views left out as too oblique
};

// OpenCV's planar initialization of the intrinsics, then every usable view's board pose by PnP.
// Twice: the second time from the views the first found not too oblique, because steep views
// carry the worst corners and can pull the initialization far enough off to misjudge the angles.
InitSummary InitializeCamera(const CameraObservations& obs, const std::vector<std::string>& usable,
                             const CalibrateOptions& options,
                             const std::vector<Eigen::Vector3d>& corners_in_board,
                             WorkingCamera* cam, std::string* failure) {
  const double max_view_cos = std::cos(options.max_view_angle_deg / kRadToDeg);
  auto object_points = [&](const BoardDetection& d) {
    std::vector<cv::Point3f> pts;
    for (int id : d.ids) {
      const Eigen::Vector3d& p = corners_in_board[id];
      pts.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()), 0.f);
    }
    return pts;
  };
  auto image_points = [](const BoardDetection& d) {
    std::vector<cv::Point2f> pts;
    for (const auto& p : d.pixels)
      pts.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()));
    return pts;
  };
  // Views whose corners span at least three rows and three columns of the board: OpenCV's
  // homography-based start fails on nearly collinear corners ("fabs(sc) > DBL_EPSILON").
  auto spread_out = [&](const std::string& view) {
    std::set<int> rows, cols;
    for (int id : obs.views.at(view).ids) {
      rows.insert(id / (options.board.cols - 1));
      cols.insert(id % (options.board.cols - 1));
    }
    return rows.size() >= 3 && cols.size() >= 3;
  };
  InitSummary summary;
  std::vector<std::string> candidates;
  std::copy_if(usable.begin(), usable.end(), std::back_inserter(candidates), spread_out);
  if (candidates.size() < 3) {
    *failure = "fewer than 3 views show the board across at least 3 rows and 3 columns of corners";
    return summary;
  }
  for (int round = 0; round < 2; ++round) {
    std::vector<std::vector<cv::Point3f>> obj;
    std::vector<std::vector<cv::Point2f>> img;
    const std::size_t n_init = std::min<std::size_t>(candidates.size(), options.max_init_views);
    for (std::size_t k = 0; k < n_init; ++k) {
      const BoardDetection& d = obs.views.at(candidates[k * candidates.size() / n_init]);
      obj.push_back(object_points(d));
      img.push_back(image_points(d));
    }
    cv::Mat K = cv::Mat::eye(3, 3, CV_64F), dist;  // fx/fy = 1, which FIX_ASPECT_RATIO keeps
    std::vector<cv::Mat> rvecs, tvecs;
    // Square pixels, no tangential terms and no k3 for the start: with a small board near the
    // image centre, the full model can wander off (fx 4452 and fy 2020 in a sim camera); the
    // bundle adjustment frees every term.
    const int flags = cv::CALIB_FIX_ASPECT_RATIO | cv::CALIB_ZERO_TANGENT_DIST | cv::CALIB_FIX_K3 |
                      cv::CALIB_FIX_K4 | cv::CALIB_FIX_K5 | cv::CALIB_FIX_K6;
    try {
      summary.rms_px = cv::calibrateCamera(obj, img, cv::Size(obs.width_px, obs.height_px), K, dist,
                                           rvecs, tvecs, flags);
    } catch (const cv::Exception& e) {
      *failure = "OpenCV could not initialize the intrinsics (" + e.err + ")";
      return summary;
    }
    summary.views = static_cast<int>(n_init);
    cam->intrinsics = {K.at<double>(0, 0),
                       K.at<double>(1, 1),
                       K.at<double>(0, 2),
                       K.at<double>(1, 2),
                       0,
                       0,
                       0,
                       0,
                       0};
    for (int i = 0; i < std::min(5, dist.cols * dist.rows); ++i)
      cam->intrinsics[4 + i] = dist.at<double>(i);
    cam->cam_from_board.clear();
    summary.oblique = 0;
    for (const std::string& view : usable) {
      const BoardDetection& d = obs.views.at(view);
      cv::Mat rvec, tvec;
      const auto o = object_points(d);
      const auto p = image_points(d);
      if (!cv::solvePnP(o, p, K, dist, rvec, tvec, false, cv::SOLVEPNP_IPPE)) continue;
      cv::solvePnPRefineLM(o, p, K, dist, rvec, tvec);
      if (!cv::checkRange(rvec) || !cv::checkRange(tvec) || tvec.at<double>(2) <= 0) continue;
      std::vector<cv::Point2f> back;
      cv::projectPoints(o, rvec, tvec, K, dist, back);
      double sq = 0;
      for (std::size_t k = 0; k < back.size(); ++k) sq += std::pow(cv::norm(back[k] - p[k]), 2);
      // A view the initial intrinsics can't explain at all is a mis-detection; it would spoil
      // the pose averaging.
      if (std::sqrt(sq / back.size()) > std::max(10.0, 10 * summary.rms_px)) continue;
      const Rigid3d cam_from_board = RigidFromCv(rvec, tvec);
      const Eigen::Vector3d towards_viewer = cam_from_board.rotation * -Eigen::Vector3d::UnitZ();
      const Eigen::Vector3d centre_in_cam =
          cam_from_board * (0.5 * (corners_in_board.front() + corners_in_board.back()));
      if (towards_viewer.dot(-centre_in_cam.normalized()) < max_view_cos) {
        ++summary.oblique;
        continue;
      }
      cam->cam_from_board[view] = cam_from_board;
    }
    std::vector<std::string> kept;
    for (const auto& [view, pose] : cam->cam_from_board)
      if (spread_out(view)) kept.push_back(view);
    if (kept.size() < 3) break;  // keep the first round's judgement
    candidates = kept;
  }
  return summary;
}
}  // namespace

Status CalibrateOptions::Validate() const {
  ENSEMBLE_RETURN_IF_ERROR(board.Validate());
  if (min_corners_per_view < 6) {
    return InvalidArgument("min_corners_per_view must be at least 6 (a pose from fewer is weak)");
  }
  if (distortion_terms != 4 && distortion_terms != 5) {
    return InvalidArgument("distortion_terms must be 4 (k1 k2 p1 p2) or 5 (k1 k2 p1 p2 k3)");
  }
  if (max_init_views < 3) return InvalidArgument("max_init_views must be at least 3");
  if (!(max_view_angle_deg > 0 && max_view_angle_deg <= 90)) {
    return InvalidArgument("max_view_angle_deg must be in (0, 90]");
  }
  if (!(robust_loss_px > 0)) return InvalidArgument("robust_loss_px must be positive");
  if (!(outlier_sigmas >= 2)) return InvalidArgument("outlier_sigmas must be at least 2");
  if (!(outlier_min_px > 0)) return InvalidArgument("outlier_min_px must be positive");
  if (threads < 0) return InvalidArgument("threads must be >= 0 (0: one per core)");
  return Status::Ok();
}

Result<CalibrationReport> Calibrate(const std::vector<CameraObservations>& observations,
                                    const CalibrateOptions& options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  if (observations.empty()) return InvalidArgument("no cameras to calibrate");
  auto say = [&](const std::string& line) {
    if (options.progress) options.progress(line);
  };
  const auto start = std::chrono::steady_clock::now();
  const std::vector<Eigen::Vector3d> corners_in_board = options.board.CornersInBoard();
  const int threads = options.threads > 0
                          ? options.threads
                          : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  CalibrationReport report;

  // 1. Intrinsics per camera (OpenCV's planar initialization), then every view's board pose.
  std::vector<WorkingCamera> cams;
  for (const CameraObservations& obs : observations) {
    std::vector<std::string> usable;
    for (const auto& [view, d] : obs.views) {
      if (static_cast<int>(d.size()) >= options.min_corners_per_view) usable.push_back(view);
    }
    if (usable.size() < 3) {
      report.unconnected_cameras.push_back(obs.name);
      report.warnings.push_back(obs.name + ": the board was found (with at least " +
                                std::to_string(options.min_corners_per_view) + " corners) in " +
                                std::to_string(usable.size()) +
                                " images; at least 3 are needed. Show it the board more often, "
                                "nearer and at several angles.");
      continue;
    }
    WorkingCamera cam;
    cam.source = &obs;
    std::string failure;
    const InitSummary init =
        InitializeCamera(obs, usable, options, corners_in_board, &cam, &failure);
    if (!failure.empty()) {
      report.unconnected_cameras.push_back(obs.name);
      report.warnings.push_back(obs.name + ": " + failure);
      continue;
    }
    say(obs.name + ": initial intrinsics from " + std::to_string(init.views) + " of " +
        std::to_string(usable.size()) + " views, RMS " + std::to_string(init.rms_px) + " px; " +
        std::to_string(cam.cam_from_board.size()) + " views used, " + std::to_string(init.oblique) +
        " too oblique");
    cams.push_back(std::move(cam));
  }
  if (cams.empty()) {
    std::string lines;
    for (const auto& w : report.warnings) lines += "\n  " + w;
    return FailedPrecondition("no camera has enough board views to calibrate:" + lines);
  }

  // 2. The co-visibility graph and its maximum spanning tree.
  const int n = static_cast<int>(cams.size());
  std::vector<std::vector<int>> shared(n, std::vector<int>(n, 0));
  struct Edge {
    int a, b, weight;
  };
  std::vector<Edge> edges;
  for (int a = 0; a < n; ++a) {
    for (int b = a + 1; b < n; ++b) {
      for (const auto& [view, pose] : cams[a].cam_from_board)
        shared[a][b] += cams[b].cam_from_board.count(view) ? 1 : 0;
      shared[b][a] = shared[a][b];
      if (shared[a][b] > 0) edges.push_back({a, b, shared[a][b]});
    }
  }
  std::sort(edges.begin(), edges.end(), [](const Edge& x, const Edge& y) {
    return x.weight != y.weight ? x.weight > y.weight : std::tie(x.a, x.b) < std::tie(y.a, y.b);
  });
  UnionFind components(n);
  std::vector<std::vector<int>> tree(n);
  std::set<std::pair<int, int>> tree_edges;
  for (const Edge& e : edges) {
    if (components.Join(e.a, e.b)) {
      tree[e.a].push_back(e.b);
      tree[e.b].push_back(e.a);
      tree_edges.insert({e.a, e.b});
    }
  }
  int ref = -1;
  if (options.reference_camera) {
    for (int i = 0; i < n; ++i)
      if (cams[i].source->id == *options.reference_camera) ref = i;
    if (ref < 0) {
      return InvalidArgument("reference camera " + ToString(*options.reference_camera) +
                             " has no usable board views (or is not in the input)");
    }
  } else {
    // The best-connected camera of the largest group.
    std::map<int, int> group_size;
    for (int i = 0; i < n; ++i) ++group_size[components.Find(i)];
    auto score = [&](int i) {
      return std::make_pair(group_size[components.Find(i)],
                            std::accumulate(shared[i].begin(), shared[i].end(), 0));
    };
    ref = 0;
    for (int i = 1; i < n; ++i)
      if (score(i) > score(ref)) ref = i;
  }
  for (const Edge& e : edges) {
    report.covisibility.push_back(
        {cams[e.a].source->id, cams[e.b].source->id, e.weight, tree_edges.count({e.a, e.b}) > 0});
  }
  report.reference_camera = cams[ref].source->id;

  // 3. Camera poses along the tree from the reference camera, robustly averaged per edge.
  cams[ref].connected = true;
  cams[ref].cam_from_ref = PoseFromRigid(Rigid3d());
  std::vector<int> queue = {ref};
  for (std::size_t qi = 0; qi < queue.size(); ++qi) {
    const int parent = queue[qi];
    const Rigid3d parent_from_ref = RigidFromPose(cams[parent].cam_from_ref.data());
    for (int child : tree[parent]) {
      if (cams[child].connected) continue;
      std::vector<Rigid3d> samples;
      for (const auto& [view, child_from_board] : cams[child].cam_from_board) {
        const auto it = cams[parent].cam_from_board.find(view);
        if (it != cams[parent].cam_from_board.end())
          samples.push_back(child_from_board * it->second.Inverse());
      }
      const Rigid3d child_from_parent = RobustAverage(samples);
      cams[child].cam_from_ref = PoseFromRigid(child_from_parent * parent_from_ref);
      cams[child].connected = true;
      queue.push_back(child);
    }
  }
  std::vector<int> working;  // indices of the connected cameras
  for (int i = 0; i < n; ++i) {
    if (cams[i].connected) {
      working.push_back(i);
    } else {
      report.unconnected_cameras.push_back(cams[i].source->name);
      report.warnings.push_back(cams[i].source->name + ": shares no board view with " +
                                cams[ref].source->name +
                                "'s group of cameras, so its pose can't be related to theirs. "
                                "Show the board to it and a neighbour at the same time.");
    }
  }

  // 4. Board poses: from the camera that saw most of the board.
  std::map<std::string, int> board_index;
  std::vector<Pose6> boards;
  std::vector<std::string> board_views;
  {
    std::map<std::string, std::pair<std::size_t, Rigid3d>> best;
    for (int i : working) {
      const Rigid3d ref_from_cam = RigidFromPose(cams[i].cam_from_ref.data()).Inverse();
      for (const auto& [view, cam_from_board] : cams[i].cam_from_board) {
        const std::size_t corners = cams[i].source->views.at(view).size();
        auto it = best.find(view);
        if (it == best.end() || corners > it->second.first)
          best[view] = {corners, ref_from_cam * cam_from_board};
      }
    }
    for (const auto& [view, b] : best) {
      board_index[view] = static_cast<int>(boards.size());
      boards.push_back(PoseFromRigid(b.second));
      board_views.push_back(view);
    }
  }
  std::vector<Observation> obs_all;
  for (int w = 0; w < static_cast<int>(working.size()); ++w) {
    const WorkingCamera& cam = cams[working[w]];
    for (const auto& [view, pose] : cam.cam_from_board) {
      const BoardDetection& d = cam.source->views.at(view);
      for (std::size_t k = 0; k < d.size(); ++k)
        obs_all.push_back({w, board_index.at(view), d.ids[k], d.pixels[k]});
    }
  }
  report.board_poses = static_cast<int>(boards.size());
  report.init_seconds = Seconds(start);
  say("initialized " + std::to_string(working.size()) + " cameras and " +
      std::to_string(boards.size()) + " board poses from " + std::to_string(obs_all.size()) +
      " corners");

  // 5. Bundle adjustment: a robust pass, outliers out, then plain least squares (whose
  // covariance is the honest one) until no more outliers are found.
  const auto ba_start = std::chrono::steady_clock::now();
  ceres::Problem::Options problem_options;
  std::unique_ptr<ceres::Problem> problem;
  auto build = [&](bool robust) {
    problem = std::make_unique<ceres::Problem>(problem_options);
    for (const Observation& o : obs_all) {
      if (o.outlier) continue;
      WorkingCamera& cam = cams[working[o.camera]];
      auto* cost = new ceres::AutoDiffCostFunction<ReprojectionError, 2, 9, 6, 6>(
          new ReprojectionError{corners_in_board[o.corner_id], o.pixel, o.weight});
      problem->AddResidualBlock(
          cost, robust ? new ceres::HuberLoss(options.robust_loss_px) : nullptr,
          cam.intrinsics.data(), cam.cam_from_ref.data(), boards[o.board].data());
    }
    for (int i : working) {
      if (options.distortion_terms == 4)
        problem->SetManifold(cams[i].intrinsics.data(), new ceres::SubsetManifold(9, {8}));
    }
    problem->SetParameterBlockConstant(cams[ref].cam_from_ref.data());
  };
  auto solve = [&]() -> ceres::Solver::Summary {
    ceres::Solver::Options solver;
    solver.linear_solver_type = ceres::SPARSE_SCHUR;
    auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
    for (auto& b : boards) ordering->AddElementToGroup(b.data(), 0);  // eliminated first
    for (int i : working) {
      ordering->AddElementToGroup(cams[i].intrinsics.data(), 1);
      ordering->AddElementToGroup(cams[i].cam_from_ref.data(), 1);
    }
    solver.linear_solver_ordering = ordering;
    solver.num_threads = threads;
    solver.max_num_iterations = 200;
    solver.function_tolerance = 1e-12;
    solver.gradient_tolerance = 1e-12;
    solver.parameter_tolerance = 1e-12;
    ceres::Solver::Summary summary;
    ceres::Solve(solver, problem.get(), &summary);
    report.ceres_total_seconds += summary.total_time_in_seconds;
    return summary;
  };
  auto update_residuals = [&] {
    for (Observation& o : obs_all) {
      const WorkingCamera& cam = cams[working[o.camera]];
      ReprojectionError e{corners_in_board[o.corner_id], o.pixel};
      double r[2];
      e(cam.intrinsics.data(), cam.cam_from_ref.data(), boards[o.board].data(), r);
      o.residual = Eigen::Vector2d(r[0], r[1]);
    }
  };
  // Marks the corners beyond the threshold; returns how many were newly marked.
  auto reject = [&] {
    std::vector<double> abs_components;
    for (const Observation& o : obs_all) {
      if (o.outlier) continue;
      abs_components.push_back(std::abs(o.residual.x()));
      abs_components.push_back(std::abs(o.residual.y()));
    }
    const double sigma = 1.4826 * Median(abs_components);
    const double limit = std::max(options.outlier_min_px, options.outlier_sigmas * sigma);
    int marked = 0;
    for (Observation& o : obs_all) {
      if (!o.outlier && o.residual.norm() > limit) {
        o.outlier = true;
        ++marked;
      }
    }
    return marked;
  };
  build(/*robust=*/true);
  ceres::Solver::Summary summary = solve();
  if (summary.termination_type == ceres::FAILURE) {
    return Internal("the bundle adjustment failed: " + summary.message);
  }
  update_residuals();
  int rejected = reject();
  say("bundle adjustment (robust): " + summary.BriefReport() + "; " + std::to_string(rejected) +
      " outlier corners");
  for (int round = 0; round < 4; ++round) {
    ViewWeights(&obs_all);
    build(/*robust=*/false);
    summary = solve();
    update_residuals();
    const int more = reject();
    if (more == 0) break;
    rejected += more;
    say("bundle adjustment: " + std::to_string(more) + " more outlier corners; solving again");
  }
  if (summary.termination_type == ceres::FAILURE) {
    return Internal("the bundle adjustment failed: " + summary.message);
  }
  report.ceres_summary = summary.BriefReport();
  report.bundle_adjustment_seconds = Seconds(ba_start);
  say("bundle adjustment: " + report.ceres_summary);

  // 6. Residual statistics and the covariance, scaled by the residuals' variance.
  double sum_sq = 0, weighted_sum_sq = 0;
  std::size_t inliers = 0;
  for (const Observation& o : obs_all) {
    if (o.outlier) continue;
    sum_sq += o.residual.squaredNorm();
    weighted_sum_sq += o.weight * o.weight * o.residual.squaredNorm();
    ++inliers;
  }
  int free_parameters = 6 * static_cast<int>(boards.size()) +
                        (6 + 4 + options.distortion_terms) * static_cast<int>(working.size()) - 6;
  const double dof = std::max(1.0, 2.0 * inliers - free_parameters);
  // The covariance of the weighted problem, scaled by its residuals' variance.
  const double variance = weighted_sum_sq / dof;
  report.residual_sigma_px = std::sqrt(sum_sq / dof);
  report.rms_px = std::sqrt(sum_sq / std::max<std::size_t>(1, inliers));

  const auto cov_start = std::chrono::steady_clock::now();
  ceres::Covariance::Options cov_options;
  cov_options.algorithm_type = ceres::SPARSE_QR;
  cov_options.num_threads = threads;
  ceres::Covariance covariance(cov_options);
  std::vector<std::pair<const double*, const double*>> blocks;
  for (int i : working) {
    blocks.emplace_back(cams[i].intrinsics.data(), cams[i].intrinsics.data());
    if (i != ref) blocks.emplace_back(cams[i].cam_from_ref.data(), cams[i].cam_from_ref.data());
  }
  const bool have_covariance = covariance.Compute(blocks, problem.get());
  if (!have_covariance) {
    report.warnings.push_back(
        "the uncertainty could not be computed (the problem is rank deficient: too few or too "
        "similar board views); the calibration itself is still the least-squares solution");
  }
  report.covariance_seconds = Seconds(cov_start);

  // 7. The world frame: the floor board's plane is z = 0, Z up.
  Rigid3d world_from_ref;
  std::vector<Eigen::Vector3d> floor_points_in_ref;
  Eigen::Vector3d up_in_ref = Eigen::Vector3d::Zero();
  for (const std::string& view : options.floor_views) {
    const auto it = board_index.find(view);
    if (it == board_index.end()) continue;
    const Rigid3d ref_from_board = RigidFromPose(boards[it->second].data());
    for (const auto& c : corners_in_board) floor_points_in_ref.push_back(ref_from_board * c);
    up_in_ref += ref_from_board.rotation * -Eigen::Vector3d::UnitZ();  // printed side up
  }
  if (!options.floor_views.empty() && floor_points_in_ref.size() < 3) {
    return FailedPrecondition(
        "none of the " + std::to_string(options.floor_views.size()) +
        " floor views shows the board to a calibrated camera: lay the board flat on the floor "
        "where "
        "the cameras see it, or calibrate without a floor (the result stays in the reference "
        "camera's frame)");
  }
  if (!floor_points_in_ref.empty()) {
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const auto& p : floor_points_in_ref) centroid += p;
    centroid /= static_cast<double>(floor_points_in_ref.size());
    Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
    for (const auto& p : floor_points_in_ref)
      scatter += (p - centroid) * (p - centroid).transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
    Eigen::Vector3d z = eig.eigenvectors().col(0);  // the plane's normal
    if (z.dot(up_in_ref) < 0) z = -z;
    double sq = 0;
    for (const auto& p : floor_points_in_ref) sq += std::pow((p - centroid).dot(z), 2);
    report.floor_rms_m = std::sqrt(sq / floor_points_in_ref.size());
    // The floor lies the board's thickness below its printed face.
    const Eigen::Vector3d on_floor = centroid - options.board.thickness_m * z;
    // Origin below the cameras' centroid; X towards the first camera.
    Eigen::Vector3d centres = Eigen::Vector3d::Zero();
    for (int i : working)
      centres += RigidFromPose(cams[i].cam_from_ref.data()).Inverse().translation;
    centres /= static_cast<double>(working.size());
    const Eigen::Vector3d origin = centres - (centres - on_floor).dot(z) * z;
    const int first = *std::min_element(working.begin(), working.end(), [&](int a, int b) {
      return cams[a].source->id < cams[b].source->id;
    });
    Eigen::Vector3d x =
        RigidFromPose(cams[first].cam_from_ref.data()).Inverse().translation - origin;
    x -= x.dot(z) * z;
    if (x.norm() < 1e-6) {  // the first camera stands right above the origin: any X will do
      x = z.unitOrthogonal();
    }
    x.normalize();
    Eigen::Matrix3d ref_from_world_r;
    ref_from_world_r << x, z.cross(x), z;
    const Rigid3d ref_from_world(Eigen::Quaterniond(ref_from_world_r), origin);
    world_from_ref = ref_from_world.Inverse();
    report.world_frame =
        "floor: the board on the floor in " + std::to_string(options.floor_views.size()) +
        " views defines z = 0 (Z up, board thickness " +
        std::to_string(options.board.thickness_m * 1000) +
        " mm); origin below the cameras' centroid, X towards " + cams[first].source->name;
  } else {
    report.world_frame = "the reference camera " + cams[ref].source->name +
                         "'s frame (no floor views given: x right, y down, z forward, metres)";
  }
  report.world_from_reference = world_from_ref;

  // 8. The result.
  for (int w = 0; w < static_cast<int>(working.size()); ++w) {
    const int i = working[w];
    const WorkingCamera& cam = cams[i];
    CameraReport cr;
    cr.id = cam.source->id;
    cr.name = cam.source->name;
    cr.width_px = cam.source->width_px;
    cr.height_px = cam.source->height_px;
    cr.views = static_cast<int>(cam.cam_from_board.size());
    double sq = 0;
    for (const Observation& o : obs_all) {
      if (o.camera != w) continue;
      if (o.outlier) {
        ++cr.outliers;
        report.outliers.push_back({cr.id, board_views[o.board], o.corner_id, o.residual.norm()});
        continue;
      }
      ++cr.corners;
      sq += o.residual.squaredNorm();
      cr.residuals_px.push_back(o.residual.norm());
      cr.corners_px.push_back(o.pixel);
    }
    cr.rms_px = std::sqrt(sq / std::max(1, cr.corners));
    Eigen::Matrix<double, 9, 9, Eigen::RowMajor> intr_cov = Eigen::Matrix<double, 9, 9>::Zero();
    if (have_covariance) {
      covariance.GetCovarianceBlock(cam.intrinsics.data(), cam.intrinsics.data(), intr_cov.data());
      intr_cov *= variance;
    }
    for (int k = 0; k < 9; ++k)
      cr.intrinsics[k] = {cam.intrinsics[k], std::sqrt(std::max(0.0, intr_cov(k, k)))};
    for (int k = 0; k < 6; ++k) cr.pose_in_reference[k] = cam.cam_from_ref[k];
    if (have_covariance && i != ref) {
      Eigen::Matrix<double, 6, 6, Eigen::RowMajor> pose_cov;
      covariance.GetCovarianceBlock(cam.cam_from_ref.data(), cam.cam_from_ref.data(),
                                    pose_cov.data());
      cr.pose_covariance = pose_cov * variance;
      // The centre -Rᵀt as a function of the pose, differentiated numerically.
      auto centre_of = [](const Pose6& p) { return RigidFromPose(p.data()).Inverse().translation; };
      Eigen::Matrix<double, 3, 6> jacobian;
      for (int k = 0; k < 6; ++k) {
        Pose6 plus = cam.cam_from_ref, minus = cam.cam_from_ref;
        const double h = 1e-6;
        plus[k] += h;
        minus[k] -= h;
        jacobian.col(k) = (centre_of(plus) - centre_of(minus)) / (2 * h);
      }
      const Eigen::Matrix3d r_world_from_ref = world_from_ref.RotationMatrix();
      cr.centre_covariance_m2 = r_world_from_ref * jacobian * cr.pose_covariance *
                                jacobian.transpose() * r_world_from_ref.transpose();
    }
    Camera out;
    out.id = cr.id;
    out.intrinsics.fx = cam.intrinsics[0];
    out.intrinsics.fy = cam.intrinsics[1];
    out.intrinsics.cx = cam.intrinsics[2];
    out.intrinsics.cy = cam.intrinsics[3];
    out.intrinsics.width_px = cr.width_px;
    out.intrinsics.height_px = cr.height_px;
    ENSEMBLE_ASSIGN_OR_RETURN(
        out.intrinsics.distortion,
        Distortion::FromVector({cam.intrinsics[4], cam.intrinsics[5], cam.intrinsics[6],
                                cam.intrinsics[7], cam.intrinsics[8]}));
    out.cam_from_world = RigidFromPose(cam.cam_from_ref.data()) * world_from_ref.Inverse();
    report.calibration.cameras.push_back(out);
    report.cameras.push_back(std::move(cr));
  }
  std::sort(report.outliers.begin(), report.outliers.end(),
            [](const Outlier& a, const Outlier& b) { return a.residual_px > b.residual_px; });
  say("calibrated " + std::to_string(working.size()) + " cameras: reprojection RMS " +
      std::to_string(report.rms_px) + " px over " + std::to_string(inliers) + " corners, " +
      std::to_string(rejected) + " outliers removed");
  return report;
}

}  // namespace ensemble::calib
