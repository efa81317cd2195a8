#include "simulators/studio_rig.h"

#include <cmath>
#include <numbers>
#include <random>

namespace ensemble::sim {

Status RingRigOptions::Validate() const {
  if (camera_count < 1 || camera_count > 256) {
    return InvalidArgument("camera_count is " + std::to_string(camera_count) + "; expected 1..256");
  }
  if (!(radius_m > 0.5 && radius_m < 50)) return InvalidArgument("radius_m must be in (0.5, 50) m");
  if (heights_m.empty()) return InvalidArgument("heights_m must list at least one camera height");
  for (double h : heights_m) {
    if (!(h > 0 && h < 20)) return InvalidArgument("camera heights must be in (0, 20) m");
    if (std::hypot(radius_m, h - look_at_in_world.z()) < 0.1) {
      return InvalidArgument("a camera would sit on the look-at point");
    }
  }
  if (width_px < 16 || height_px < 16 || width_px > 16384 || height_px > 16384 ||
      width_px % 2 != 0 || height_px % 2 != 0) {
    return InvalidArgument("image size must be even and within 16..16384 pixels per side");
  }
  if (!(vertical_fov_deg > 5 && vertical_fov_deg < 150)) {
    return InvalidArgument("vertical_fov_deg must be in (5, 150)");
  }
  if (!(std::abs(nominal_k1) <= 0.3 && k1_spread >= 0 && k1_spread <= 0.1 && focal_spread >= 0 &&
        focal_spread <= 0.2 && principal_point_spread_px >= 0)) {
    return InvalidArgument(
        "lens spreads out of range (|k1| <= 0.3, k1_spread <= 0.1, focal_spread <= 0.2)");
  }
  return Status::Ok();
}

Result<StudioCalibration> MakeRingRig(const RingRigOptions& options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  std::mt19937 rng(options.seed);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  const double nominal_f =
      0.5 * options.height_px / std::tan(0.5 * options.vertical_fov_deg * std::numbers::pi / 180.0);
  StudioCalibration calibration;
  for (int i = 0; i < options.camera_count; ++i) {
    const double angle = 2.0 * std::numbers::pi * i / options.camera_count;
    const double height = options.heights_m[i % options.heights_m.size()];
    const Eigen::Vector3d eye(options.radius_m * std::cos(angle),
                              options.radius_m * std::sin(angle), height);
    Camera cam;
    cam.id = CameraId(static_cast<std::uint16_t>(i));
    Intrinsics& in = cam.intrinsics;
    in.width_px = options.width_px;
    in.height_px = options.height_px;
    in.fx = nominal_f * (1.0 + options.focal_spread * unit(rng));
    in.fy = in.fx * (1.0 + 0.001 * unit(rng));  // square pixels, to manufacturing tolerance
    in.cx = 0.5 * (options.width_px - 1) + options.principal_point_spread_px * unit(rng);
    in.cy = 0.5 * (options.height_px - 1) + options.principal_point_spread_px * unit(rng);
    const double k1 = options.nominal_k1 + options.k1_spread * unit(rng);
    in.distortion =
        Distortion::FromVector({k1, -0.25 * k1, 2e-4 * unit(rng), 2e-4 * unit(rng), 0.0}).value();
    cam.cam_from_world = CamFromWorldLookAt(eye, options.look_at_in_world);
    calibration.cameras.push_back(cam);
  }
  return calibration;
}

}  // namespace ensemble::sim
