// Checks that the simulated studio is realistic enough for the real algorithms to work on it
// unchanged: OpenCV's face detector on the rendered faces, OpenCV's ChArUco detector on the
// rendered board (against the true corners), and the visual hull of the true silhouettes
// against the true occupancy; and the charuco scene's board views as the calibration detects
// them. Shared by the tests (on a subset) and bench/ (in full).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "calib/board.h"
#include "calib/observations.h"
#include "core/calibration_io.h"
#include "core/status.h"

namespace ensemble::sim {

struct FaceDetectionResult {
  int views = 0;     // (frame, camera, actor) with the face towards the camera and not occluded
  int detected = 0;  // of those, where the Haar cascade found a face over the eyes
};
// Every `frame_step`-th frame of `scenario`, the full 16-camera UXGA BayerGR8 studio. The head's
// region is searched as rendered (`upsample` 1) or enlarged (2: faces are 40–60 px tall at 3 m).
// `dump_dir` (if not empty) receives the searched regions as PNG.
Result<FaceDetectionResult> EvaluateFaceDetection(const std::string& scenario, int frame_step,
                                                  double max_angle_deg, int upsample,
                                                  const std::string& dump_dir);

struct CharucoDetectionResult {
  int views = 0;  // (frame, camera) with the board facing the camera within the angle
  int corners_expected = 0;
  int corners_found = 0;  // detected with the right id within 3 px of the truth
  int wrong_ids = 0;      // detected ids more than 3 px from their true corner
  double median_error_px = 0;
  double p90_error_px = 0;
  Eigen::Vector2d mean_offset_px = Eigen::Vector2d::Zero();  // detected − true, over found corners
};
// `refine`: detect with the calibration's detector (calib/detection.h), which re-refines OpenCV
// 4.6's ChArUco corners with cv::cornerSubPix; otherwise OpenCV's corners as they come.
Result<CharucoDetectionResult> EvaluateCharucoDetection(int frame_step, double max_angle_deg,
                                                        int camera_count, bool refine);

// The sim's ChArUco board (textures.h CharucoSpec) as a board file describes it.
calib::BoardSpec SimCharucoBoard();

// Every `frame_step`-th frame of the charuco scene seen by `rig`, rendered (noise seed `seed`,
// BayerGR8) and detected with the calibration's detector, in memory: what a take of the scene
// holds without its 8 GB of frames on disk. Only the views in which the printed side faces the
// camera are rendered, and only the board's part of each image. Views are named by frame index.
struct RenderedBoardViews {
  std::vector<calib::CameraObservations> observations;  // one per camera of `rig`
  std::vector<std::string> floor_views;                 // the frames with the board on the floor
};
Result<RenderedBoardViews> ObserveRenderedCharuco(const StudioCalibration& rig, std::uint32_t seed,
                                                  int frame_step);

struct HullCheckResult {
  long long true_voxels = 0;
  long long carved_true_voxels = 0;            // true voxels some silhouette rejects
  long long carved_with_one_pixel_margin = 0;  // same, allowing a 1-pixel margin
};
// Carves the truth occupancy of `scenario` frame `frame` with the true silhouettes.
Result<HullCheckResult> CheckHullContainsOccupancy(const std::string& scenario, int frame,
                                                   double voxel_m, int camera_count);

}  // namespace ensemble::sim
