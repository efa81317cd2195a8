// The pinhole camera with OpenCV's lens distortion, and a calibrated camera in the world.
//
// Conventions (docs/conventions.md): camera frame x right, y down, z forward; pixel centres at
// integer coordinates, so the top-left pixel covers [-0.5, 0.5]²; distortion coefficients in
// OpenCV's order k1 k2 p1 p2 k3 [k4 k5 k6] (radial rational model when k4..k6 are present).
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/geometry.h"
#include "core/ids.h"
#include "core/status.h"

namespace ensemble {

// OpenCV's distortion model: 0, 4, 5 or 8 coefficients (k1 k2 p1 p2 [k3 [k4 k5 k6]]).
struct Distortion {
  // Always 8 slots; the ones past `count` are zero.
  std::array<double, 8> coeffs{};
  int count = 0;

  static Result<Distortion> FromVector(const std::vector<double>& coeffs);
  std::vector<double> ToVector() const { return {coeffs.begin(), coeffs.begin() + count}; }
  bool IsZero() const;

  // Distorted normalized coordinates of the undistorted normalized point (x/z, y/z).
  Eigen::Vector2d Distort(const Eigen::Vector2d& undistorted) const;
  // The 2×2 Jacobian of Distort at `undistorted`.
  Eigen::Matrix2d DistortJacobian(const Eigen::Vector2d& undistorted) const;
  // Inverts Distort by Newton's method. Fails where the model is not invertible (far outside the
  // image, where strong radial terms fold the lens over itself).
  Result<Eigen::Vector2d> Undistort(const Eigen::Vector2d& distorted) const;
};

// Focal lengths and principal point in pixels, the lens distortion and the image size.
struct Intrinsics {
  double fx = 1.0;
  double fy = 1.0;
  double cx = 0.0;
  double cy = 0.0;
  Distortion distortion;
  int width_px = 0;
  int height_px = 0;

  // Checks that the focal lengths are positive and finite, and the image size is positive.
  Status Validate() const;

  // The 3×3 camera matrix K.
  Eigen::Matrix3d K() const;

  // The pixel at which a point in the camera frame appears; nullopt when it is not in front of
  // the camera (z <= 0). The pixel may lie outside the image: see Contains().
  std::optional<Eigen::Vector2d> PixelFromCam(const Eigen::Vector3d& p_in_cam) const;

  // The unit-length ray (camera frame) of the light that lands at `pixel`.
  Result<Eigen::Vector3d> CamRayFromPixel(const Eigen::Vector2d& pixel) const;

  // Whether `pixel` lies on the image (within the outer edges of the border pixels).
  bool Contains(const Eigen::Vector2d& pixel) const;
};

// A ray in the world frame: origin at the camera centre, unit direction.
struct Ray3d {
  Eigen::Vector3d origin_in_world;
  Eigen::Vector3d direction_in_world;

  Eigen::Vector3d At(double distance_m) const {
    return origin_in_world + distance_m * direction_in_world;
  }
};

// A calibrated camera: its id, intrinsics and pose.
struct Camera {
  CameraId id;
  Intrinsics intrinsics;
  Rigid3d cam_from_world;

  Eigen::Vector3d CentreInWorld() const { return cam_from_world.Inverse().translation; }
  // The unit viewing direction (the camera's +z axis) in the world frame.
  Eigen::Vector3d OpticalAxisInWorld() const;

  std::optional<Eigen::Vector2d> PixelFromWorld(const Eigen::Vector3d& p_in_world) const {
    return intrinsics.PixelFromCam(cam_from_world * p_in_world);
  }
  Result<Ray3d> WorldRayFromPixel(const Eigen::Vector2d& pixel) const;

  // The 3×4 projection matrix P = K [R | t] (meaningful when there is no distortion).
  Eigen::Matrix<double, 3, 4> ProjectionMatrix() const;
};

}  // namespace ensemble
