// Studio calibration from board views: per-camera intrinsics (OpenCV as the initializer),
// extrinsics initialized over the camera co-visibility graph (a maximum spanning tree over shared
// board views, robust pose averaging along its edges), then one joint bundle adjustment in Ceres
// over every camera and board pose, with outlier rejection and per-parameter uncertainty, and
// finally the world frame from the floor.
//
// Frames: the bundle adjustment works in the reference camera's frame ("reference"); the result is
// moved into the world frame (z = 0 on the floor, Z up, metres) when floor views are given.
#pragma once

#include <array>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "calib/board.h"
#include "calib/detection.h"
#include "core/calibration_io.h"

namespace ensemble::calib {

struct CalibrateOptions {
  BoardSpec board;
  // Views with fewer detected corners are not used (a pose from few corners is weak).
  int min_corners_per_view = 8;
  // Distortion terms estimated: 4 (k1 k2 p1 p2) or 5 (adds k3). Written as 5 either way.
  int distortion_terms = 4;
  // Views that show the board more obliquely than this (angle between the board's normal and the
  // line of sight, from the view's first pose) are not used. Oblique views constrain focal length
  // and principal point best, but their corners are noisier (each view is weighted by its own
  // residual spread) and beyond about 80° mostly wrong.
  double max_view_angle_deg = 80.0;
  // At most this many views per camera go into OpenCV's intrinsics initialization (spread over
  // the take); the bundle adjustment uses them all.
  int max_init_views = 30;
  // Huber loss scale of the bundle adjustment, pixels.
  double robust_loss_px = 1.0;
  // After the first solve, corners whose residual exceeds max(outlier_min_px, outlier_sigmas × σ)
  // (σ: robust spread of all residuals) are removed and the problem solved again.
  double outlier_sigmas = 5.0;
  double outlier_min_px = 1.0;
  // The camera whose frame the bundle adjustment is held in; none: the best-connected camera.
  std::optional<CameraId> reference_camera;
  // Views (keys of CameraObservations::views) in which the board lies flat on the floor; they
  // define the world frame. Empty: the result stays in the reference camera's frame.
  std::vector<std::string> floor_views;
  int threads = 0;  // 0: one per core
  // Called with a line of progress text during long stages.
  std::function<void(const std::string&)> progress;

  Status Validate() const;
};

// One parameter of a camera with its 1σ uncertainty.
struct Uncertain {
  double value = 0;
  double sigma = 0;
};

struct CameraReport {
  CameraId id;
  std::string name;
  int width_px = 0;
  int height_px = 0;
  int views = 0;                     // views with the board found (>= min_corners_per_view corners)
  int corners = 0;                   // corners used in the final solve
  int outliers = 0;                  // corners removed as outliers
  double rms_px = 0;                 // reprojection RMS of the final solve
  std::vector<double> residuals_px;  // norm of every final residual
  std::vector<Eigen::Vector2d> corners_px;  // every corner used (board coverage)
  // fx fy cx cy k1 k2 p1 p2 k3 with 1σ (σ = 0 for a term held fixed).
  std::array<Uncertain, 9> intrinsics;
  // cam_from_reference as angle-axis (rad) and translation (m), and its 6×6 covariance (the
  // reference camera's is zero: it fixes the gauge).
  Eigen::Matrix<double, 6, 1> pose_in_reference = Eigen::Matrix<double, 6, 1>::Zero();
  Eigen::Matrix<double, 6, 6> pose_covariance = Eigen::Matrix<double, 6, 6>::Zero();
  // The covariance of the camera centre in the world frame, m².
  Eigen::Matrix3d centre_covariance_m2 = Eigen::Matrix3d::Zero();
};

struct CovisibilityEdge {
  CameraId a;
  CameraId b;
  int shared_views = 0;
  bool in_spanning_tree = false;
};

struct Outlier {
  CameraId camera;
  std::string view;
  int corner_id = 0;
  double residual_px = 0;
};

struct CalibrationReport {
  StudioCalibration calibration;  // the cameras that calibrated, in the world frame
  std::vector<CameraReport> cameras;
  std::vector<CovisibilityEdge> covisibility;
  std::vector<Outlier> outliers;
  // Cameras that share no board view with the rest, by name: not in `calibration`.
  std::vector<std::string> unconnected_cameras;
  // One line each: why a camera was left out, and other things the operator should know.
  std::vector<std::string> warnings;
  CameraId reference_camera;
  int board_poses = 0;
  double rms_px = 0;
  double residual_sigma_px = 0;  // the residuals' standard deviation, which scales the covariance
  // How the world frame was set, in words, and the floor fit's RMS (m; 0 without a floor).
  std::string world_frame;
  double floor_rms_m = 0;
  Rigid3d world_from_reference;
  // Seconds per stage and Ceres' own account of the bundle adjustment.
  double init_seconds = 0;
  double bundle_adjustment_seconds = 0;
  double covariance_seconds = 0;
  std::string ceres_summary;  // ceres::Solver::Summary::BriefReport() of the final solve
  double ceres_total_seconds = 0;
};

// Calibrates the cameras of `observations` (two or more: intrinsics and extrinsics; one:
// intrinsics only). Fails when no camera has enough views; cameras that share no view with the
// reference camera's group are left out and named in `unconnected_cameras`.
Result<CalibrationReport> Calibrate(const std::vector<CameraObservations>& observations,
                                    const CalibrateOptions& options);

}  // namespace ensemble::calib
