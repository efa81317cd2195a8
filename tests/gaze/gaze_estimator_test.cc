// The gaze steps joined (GazeEstimator) on the simulated studio: the chain on a face the ring
// sees well, and the bad inputs of issue 8 (no face visible, a single camera, a mesh that does
// not match the images), which must give no gaze rather than a made-up one.
#include "reconstruct/gaze/gaze_estimator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

#include <gtest/gtest.h>

#include "tests/gaze/sim_views.h"

namespace ensemble::gaze {
namespace {

using testing::AllCameras;
using testing::Facing;
using testing::RenderedScene;
using testing::RenderPoses;

GazeEstimator Estimator() {
  return GazeEstimator::Create(GazeEstimatorOptions()).value();
}

// No face, or faces whose gaze has no confidence, with the typical eyeball.
void ExpectNoGaze(const FrameObservation& frame) {
  const GazeEstimatorOptions options;
  for (const FaceObservation& face : frame.faces) {
    const Gaze gaze = GazeFromObservation(face, {options.typical_eyeball, options.typical_eyeball});
    EXPECT_EQ(gaze.confidence, 0) << "a gaze from a face area of " << face.face.area_m2 << " m²";
  }
}

TEST(GazeEstimator, TheChainFindsTheFaceItsFrameAndBothIrises) {
  GazeEstimator estimator = Estimator();
  const RenderedScene scene = RenderPoses({Facing(20, {3, 0, 0})}, AllCameras());
  const FrameObservation frame = estimator.Observe(scene.mesh, scene.views).value();
  ASSERT_EQ(frame.faces.size(), 1u);
  const FaceObservation& face = frame.faces[0];
  const sim::PosedActor& actor = scene.actors[0];
  ASSERT_TRUE(face.symmetry_plane_found) << face.feature_points << " feature points";
  const double normal_deg =
      std::acos(
          std::clamp(face.face_frame.LeftInWorld().dot(actor.head_left_in_world), -1.0, 1.0)) *
      180 / std::numbers::pi;
  EXPECT_LT(normal_deg, 1.0);
  ASSERT_NE(face.frontal, nullptr);
  ASSERT_TRUE(face.eyes_found()) << face.failure;
  // Looking straight ahead, each iris centre is in front of its eyeball's centre.
  const double px_per_mm = face.frontal->pixels_per_m / 1000;
  for (int side = 0; side < 2; ++side) {
    const Eigen::Vector2d truth_px = face.frontal->PixelFromWorld(actor.eye_centre_in_world[side]);
    const double off_mm = (face.eyes[side].features.iris_centre_px - truth_px).norm() / px_per_mm;
    std::printf("%s iris %.2f mm from the truth; frame %.0f ms in all\n",
                side == 0 ? "left" : "right", off_mm, 1e3 * frame.times.Total());
    EXPECT_LT(off_mm, 2.5);  // the eyes are 62 mm apart, the iris 11.5 mm across
    EXPECT_GT(face.eyes[side].features.confidence, 0);
  }
}

TEST(GazeEstimator, TheNextFrameSearchesNearTheLastOnesFaceAndPlane) {
  // The head turned 4° since the last frame: the face search stays near the hint, the symmetry
  // plane near the last one. Measured: 294 hypotheses against 2035, the normal 0.08° off.
  GazeEstimator estimator = Estimator();
  const RenderedScene last = RenderPoses({Facing(20, {3, 0, 0})}, AllCameras());
  const FrameObservation last_frame = estimator.Observe(last.mesh, last.views).value();
  ASSERT_EQ(last_frame.faces.size(), 1u);
  ASSERT_TRUE(last_frame.faces[0].symmetry_plane_found);
  const RenderedScene scene = RenderPoses({Facing(24, {3, 0, 0})}, AllCameras());
  const FrameObservation frame =
      estimator.Observe(scene.mesh, scene.views, FaceHintsOf(last_frame)).value();
  ASSERT_EQ(frame.faces.size(), 1u);
  EXPECT_TRUE(frame.hinted);
  const FaceObservation& face = frame.faces[0];
  ASSERT_TRUE(face.symmetry_plane_found);
  const double normal_deg =
      std::acos(std::clamp(face.face_frame.LeftInWorld().dot(scene.actors[0].head_left_in_world),
                           -1.0, 1.0)) *
      180 / std::numbers::pi;
  std::printf("symmetry plane: %d hypotheses (the last frame's %d), normal %.2f° off\n",
              face.symmetry_plane.hypotheses, last_frame.faces[0].symmetry_plane.hypotheses,
              normal_deg);
  EXPECT_LT(face.symmetry_plane.hypotheses, last_frame.faces[0].symmetry_plane.hypotheses / 3);
  EXPECT_LT(normal_deg, 1.0);
}

TEST(GazeEstimator, NoFaceWhenEveryCameraSeesTheBackOfTheHead) {
  GazeEstimator estimator = Estimator();
  // Facing +x; cameras 5..11 stand behind the actor.
  const RenderedScene scene = RenderPoses({Facing(0, {3, 0, 0})}, {5, 6, 7, 8, 9, 10, 11});
  const FrameObservation frame = estimator.Observe(scene.mesh, scene.views).value();
  EXPECT_TRUE(frame.faces.empty());
}

TEST(GazeEstimator, ASingleCameraGivesNoFace) {
  GazeEstimator estimator = Estimator();
  const RenderedScene scene = RenderPoses({Facing(0, {3, 0, 0})}, {0});
  const FrameObservation frame = estimator.Observe(scene.mesh, scene.views).value();
  EXPECT_TRUE(frame.faces.empty());
}

TEST(GazeEstimator, AMeshThatDoesNotMatchTheImagesGivesNoGaze) {
  GazeEstimator estimator = Estimator();
  RenderedScene scene = RenderPoses({Facing(0, {3, 0, 0})}, {14, 15, 0, 1, 2});
  for (Eigen::Vector3f& v : scene.mesh.vertices_in_world) v += Eigen::Vector3f(0, 0.5f, 0);
  const FrameObservation frame = estimator.Observe(scene.mesh, scene.views).value();
  ExpectNoGaze(frame);
}

TEST(GazeEstimator, BadInputIsAnError) {
  GazeEstimatorOptions options;
  options.typical_eyeball.radius_m = 0.1;
  EXPECT_EQ(GazeEstimator::Create(options).status().code(), StatusCode::kInvalidArgument);
  options = GazeEstimatorOptions();
  options.frontal_image.pixels_per_mm = 0;
  EXPECT_FALSE(GazeEstimator::Create(options).ok());
  GazeEstimator estimator = Estimator();
  EXPECT_FALSE(estimator.Observe(TriangleMesh(), {}).ok());
}

}  // namespace
}  // namespace ensemble::gaze
