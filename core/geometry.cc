#include "core/geometry.h"

#include "core/status.h"

namespace ensemble {

Rigid3d CamFromWorldLookAt(const Eigen::Vector3d& eye_in_world,
                           const Eigen::Vector3d& target_in_world,
                           const Eigen::Vector3d& up_in_world) {
  const Eigen::Vector3d forward = target_in_world - eye_in_world;
  ENSEMBLE_CHECK(forward.norm() > 1e-12, "eye and target coincide");
  const Eigen::Vector3d z = forward.normalized();
  Eigen::Vector3d x = z.cross(up_in_world);  // image right = forward × up for a y-down image
  ENSEMBLE_CHECK(x.norm() > 1e-9, "viewing direction is parallel to the up vector");
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d world_from_cam_rotation;
  world_from_cam_rotation << x, y, z;
  const Eigen::Quaterniond cam_from_world_rotation(world_from_cam_rotation.transpose());
  return Rigid3d(cam_from_world_rotation, -(cam_from_world_rotation * eye_in_world));
}

}  // namespace ensemble
