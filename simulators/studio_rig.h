// The simulated studio's camera rig: a ring of calibrated cameras at mixed heights, all looking
// at the capture volume. Its calibration is the truth every later stage is checked against.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/calibration_io.h"
#include "core/status.h"

namespace ensemble::sim {

struct RingRigOptions {
  int camera_count = 16;
  double radius_m = 3.0;
  // Camera heights cycle through this list around the ring (mixed heights see the floor and the
  // tops of heads).
  std::vector<double> heights_m = {1.0, 2.3};
  // The point every camera looks at: the centre of the capture volume.
  Eigen::Vector3d look_at_in_world = Eigen::Vector3d(0.0, 0.0, 1.0);
  int width_px = 1600;
  int height_px = 1200;
  double vertical_fov_deg = 60.0;
  // Radial distortion k1 of the nominal lens (barrel when negative); k2 = -k1 / 4.
  double nominal_k1 = -0.08;
  // Per-camera deviations from the nominal lens, as a real rig has: focal length (relative),
  // principal point (pixels), k1 (absolute). Drawn from `seed`.
  double focal_spread = 0.01;
  double principal_point_spread_px = 8.0;
  double k1_spread = 0.02;
  std::uint32_t seed = 1;

  Status Validate() const;
};

// The calibration of the ring: camera i sits at angle 2πi/N, its id is i.
Result<StudioCalibration> MakeRingRig(const RingRigOptions& options);

}  // namespace ensemble::sim
