// The face frame: where the gaze steps after the face area work (feature points, symmetry plane,
// face surface, frontal image, eyeball model) express the face.
//
// Face frame: origin on the face's symmetry plane at the face area's centre, x out of the face
// (forward), y to the actor's left, z up (the head's up); the symmetry plane is y = 0.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/geometry.h"

namespace ensemble::gaze {

struct FaceFrame {
  Rigid3d world_from_face;

  Eigen::Vector3d OriginInWorld() const { return world_from_face.translation; }
  Eigen::Vector3d ForwardInWorld() const {
    return world_from_face.rotation * Eigen::Vector3d::UnitX();
  }
  Eigen::Vector3d LeftInWorld() const {
    return world_from_face.rotation * Eigen::Vector3d::UnitY();
  }
  Eigen::Vector3d UpInWorld() const { return world_from_face.rotation * Eigen::Vector3d::UnitZ(); }
};

// The frame at `origin_in_world` whose x axis is `forward_in_world` and whose z axis is
// `up_hint_in_world` made orthogonal to it (world up by default: the face area gives only a
// direction; the symmetry plane fixes the roll). `forward` must not be parallel to the hint.
inline FaceFrame FaceFrameFrom(const Eigen::Vector3d& origin_in_world,
                               const Eigen::Vector3d& forward_in_world,
                               const Eigen::Vector3d& up_hint_in_world = Eigen::Vector3d::UnitZ()) {
  const Eigen::Vector3d x = forward_in_world.normalized();
  const Eigen::Vector3d y = up_hint_in_world.cross(x).normalized();
  Eigen::Matrix3d r;
  r.col(0) = x;
  r.col(1) = y;
  r.col(2) = x.cross(y);
  return FaceFrame{Rigid3d(Eigen::Quaterniond(r), origin_in_world)};
}

}  // namespace ensemble::gaze
