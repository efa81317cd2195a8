#include "core/geometry.h"

#include <gtest/gtest.h>

namespace ensemble {
namespace {

TEST(Geometry, LookAtPutsTheTargetOnTheOpticalAxisWithImageUpAlongWorldUp) {
  const Eigen::Vector3d eye(3, 1, 2), target(0, 0, 1);
  const Rigid3d cam_from_world = CamFromWorldLookAt(eye, target);
  const Eigen::Vector3d target_in_cam = cam_from_world * target;
  EXPECT_NEAR(target_in_cam.x(), 0, 1e-12);
  EXPECT_NEAR(target_in_cam.y(), 0, 1e-12);
  EXPECT_NEAR(target_in_cam.z(), (eye - target).norm(), 1e-12);
  EXPECT_NEAR((cam_from_world * eye).norm(), 0, 1e-12);
  // A point above the target appears above the image centre (y down in the camera frame).
  EXPECT_LT((cam_from_world * Eigen::Vector3d(0, 0, 2)).y(), 0);
  EXPECT_NEAR(cam_from_world.RotationMatrix().determinant(), 1.0, 1e-12);
}

TEST(Geometry, InverseAndCompositionAreConsistent) {
  const Rigid3d a(Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized())),
                  Eigen::Vector3d(0.5, -1, 2));
  const Rigid3d b(Eigen::Quaterniond(Eigen::AngleAxisd(-1.1, Eigen::Vector3d::UnitZ())),
                  Eigen::Vector3d(-3, 0.2, 0.1));
  const Eigen::Vector3d p(0.3, 0.7, -0.2);
  EXPECT_LT(((a * b) * p - a * (b * p)).norm(), 1e-12);
  EXPECT_LT((a.Inverse() * (a * p) - p).norm(), 1e-12);
}

}  // namespace
}  // namespace ensemble
