#include "simulators/studio_rig.h"

#include <gtest/gtest.h>

namespace ensemble::sim {
namespace {

TEST(RingRig, CamerasSitOnTheRingAndLookAtTheVolumeCentre) {
  const RingRigOptions options;
  const StudioCalibration calib = MakeRingRig(options).value();
  ASSERT_EQ(calib.cameras.size(), 16u);
  for (std::size_t i = 0; i < calib.cameras.size(); ++i) {
    const Camera& cam = calib.cameras[i];
    EXPECT_EQ(cam.id, CameraId(static_cast<std::uint16_t>(i)));
    const Eigen::Vector3d c = cam.CentreInWorld();
    EXPECT_NEAR(std::hypot(c.x(), c.y()), options.radius_m, 1e-9);
    EXPECT_NEAR(c.z(), options.heights_m[i % 2], 1e-9);
    // The volume centre projects near the principal point (distortion is zero on the axis).
    const auto pixel = cam.PixelFromWorld(options.look_at_in_world).value();
    EXPECT_NEAR(pixel.x(), cam.intrinsics.cx, 1e-6);
    EXPECT_NEAR(pixel.y(), cam.intrinsics.cy, 1e-6);
    // An actor's head above the centre appears above it in the image.
    EXPECT_LT(cam.PixelFromWorld({0, 0, 1.8}).value().y(), pixel.y());
    EXPECT_TRUE(cam.intrinsics.Validate().ok());
  }
}

TEST(RingRig, IsDeterministicPerSeedAndVariesAcrossSeeds) {
  RingRigOptions a;
  const auto first = MakeRingRig(a).value();
  const auto again = MakeRingRig(a).value();
  a.seed = 2;
  const auto other = MakeRingRig(a).value();
  EXPECT_EQ(first.cameras[3].intrinsics.fx, again.cameras[3].intrinsics.fx);
  EXPECT_NE(first.cameras[3].intrinsics.fx, other.cameras[3].intrinsics.fx);
}

TEST(RingRig, ValidateRefusesImpossibleRigs) {
  RingRigOptions options;
  options.camera_count = 0;
  EXPECT_FALSE(MakeRingRig(options).ok());
  options = {};
  options.width_px = 1601;
  EXPECT_FALSE(MakeRingRig(options).ok());
  options = {};
  options.heights_m.clear();
  EXPECT_FALSE(MakeRingRig(options).ok());
}

}  // namespace
}  // namespace ensemble::sim
