// A calibration judged against the truth (the simulated studio's, or a reference calibration):
// the figures of the acceptance and whether the reported uncertainty covers the error.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "calib/calibrate.h"

namespace ensemble::calib {

struct TruthComparison {
  // Worst over the cameras. Poses are compared after the rigid transform that best maps the
  // estimated camera centres onto the true ones: the world frame's own error is the floor's.
  double worst_focal_relative = 0;      // |f / f_true − 1| of fx and fy
  double worst_principal_point_px = 0;  // |(cx, cy) − truth|
  double worst_rotation_deg = 0;
  double worst_centre_m = 0;
  // The estimated floor (z = 0) in the true world: its tilt from the true floor, and its height
  // above it at the world origin.
  double floor_tilt_deg = 0;
  double floor_height_m = 0;
  // Parameters (estimated intrinsics, and poses relative to the reference camera: the gauge the
  // covariance is in) whose true error lies within 3σ of the report's uncertainty.
  int parameters = 0;
  int covered_3sigma = 0;
  // (estimate − truth) / σ of each of those parameters, by kind: "fx" "fy" "cx" "cy" "k1" "k2"
  // "p1" "p2" "k3", and "rx" "ry" "rz" (angle-axis) "tx" "ty" "tz" of the poses. Where σ is
  // honest their RMS is about 1; above 1, the report is overconfident by that factor.
  std::map<std::string, std::vector<double>> normalized_errors;
};

// Fails when a calibrated camera is not in `truth`.
Result<TruthComparison> CompareWithTruth(const CalibrationReport& report,
                                         const StudioCalibration& truth);

}  // namespace ensemble::calib
