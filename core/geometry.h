// Rigid transforms named target_from_source: `p_in_cam = cam_from_world * p_in_world`.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace ensemble {

// A rotation followed by a translation: maps points of frame `source` into frame `target`.
struct Rigid3d {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Rigid3d() = default;
  Rigid3d(const Eigen::Quaterniond& r, const Eigen::Vector3d& t)
      : rotation(r.normalized()), translation(t) {}

  Eigen::Vector3d operator*(const Eigen::Vector3d& p_in_source) const {
    return rotation * p_in_source + translation;
  }
  // (a_from_b * b_from_c) is a_from_c.
  Rigid3d operator*(const Rigid3d& other) const {
    return Rigid3d(rotation * other.rotation, rotation * other.translation + translation);
  }
  Rigid3d Inverse() const {
    const Eigen::Quaterniond inv = rotation.conjugate();
    return Rigid3d(inv, -(inv * translation));
  }
  Eigen::Matrix3d RotationMatrix() const { return rotation.toRotationMatrix(); }
  // The 3×4 matrix [R | t].
  Eigen::Matrix<double, 3, 4> Matrix3x4() const;
};

inline Eigen::Matrix<double, 3, 4> Rigid3d::Matrix3x4() const {
  Eigen::Matrix<double, 3, 4> m;
  m.leftCols<3>() = RotationMatrix();
  m.col(3) = translation;
  return m;
}

// A camera pose that looks from `eye_in_world` at `target_in_world`, with image "up" as close to
// `up_in_world` as possible, in OpenCV's camera frame (x right, y down, z forward).
// Requires eye != target and the viewing direction not parallel to up.
Rigid3d CamFromWorldLookAt(const Eigen::Vector3d& eye_in_world,
                           const Eigen::Vector3d& target_in_world,
                           const Eigen::Vector3d& up_in_world = Eigen::Vector3d::UnitZ());

}  // namespace ensemble
