// The face area (3.1.1) against the simulator's truth: one face per visible actor, where the
// head points, and none when every camera sees only the back of the head.
#include "reconstruct/gaze/face_area.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <numbers>

#include <gtest/gtest.h>

#include "tests/gaze/sim_views.h"

namespace ensemble::gaze {
namespace {

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180 /
         std::numbers::pi;
}

using testing::AllCameras;
using testing::RenderedScene;

RenderedScene Render(const std::vector<sim::ActorPose>& poses, const std::vector<int>& cameras) {
  return testing::RenderPoses(poses, cameras);
}

FaceAreaFinder Finder() {
  return FaceAreaFinder::Create(FaceAreaOptions()).value();
}

TEST(FaceArea, OneFacePerActorWhereTheHeadPoints) {
  FaceAreaFinder finder = Finder();
  int found = 0, trials = 0;
  for (double facing_deg : {0.0, 50.0, 100.0, 160.0, 215.0, 290.0}) {
    const double facing = facing_deg * std::numbers::pi / 180;
    sim::ActorPose pose = sim::NeutralPose(Eigen::Vector2d(0.3, -0.2), facing);
    pose.gaze_target_in_world = Eigen::Vector3d(0.3, -0.2, 1.6) +
                                3 * Eigen::Vector3d(std::cos(facing), std::sin(facing), 0);
    const RenderedScene scene = Render({pose}, AllCameras());
    const auto start = std::chrono::steady_clock::now();
    const FaceAreaResult result = finder.Find(scene.mesh, scene.views).value();
    std::printf("%.0f ms ",
                std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                    .count());
    ++trials;
    std::printf("facing %5.0f°: %zu faces, %zu detections", facing_deg, result.faces.size(),
                result.detections.size());
    if (!result.faces.empty()) {
      const FaceArea& face = result.faces.front();
      const sim::PosedActor& actor = scene.actors.front();
      const double direction_error = AngleDeg(face.direction_in_world, actor.head_forward_in_world);
      const double centre_error_m =
          (face.centre_in_world - (actor.head_centre_in_world + 0.08 * actor.head_forward_in_world))
              .norm();
      std::printf(", direction error %.1f°, centre error %.3f m, %zu vertices, %d views",
                  direction_error, centre_error_m, face.vertices.size(), face.supporting_views);
      EXPECT_LT(direction_error, 20) << facing_deg;
      EXPECT_LT(centre_error_m, 0.05) << facing_deg;
      found += result.faces.size() == 1;
    }
    std::printf("\n");
  }
  EXPECT_EQ(found, trials);
}

sim::ActorPose LookingAt(const Eigen::Vector2d& root_xy, const Eigen::Vector3d& target) {
  const Eigen::Vector2d to_target = target.head<2>() - root_xy;
  sim::ActorPose pose = sim::NeutralPose(root_xy, std::atan2(to_target.y(), to_target.x()));
  pose.gaze_target_in_world = target;
  return pose;
}

TEST(FaceArea, TwoActorsFacingEachOtherGiveTwoFacesEachOnItsActor) {
  FaceAreaFinder finder = Finder();
  const RenderedScene scene =
      Render({LookingAt({-0.7, 0.1}, {0.7, -0.1, 1.65}), LookingAt({0.7, -0.1}, {-0.7, 0.1, 1.65})},
             AllCameras());
  const FaceAreaResult result = finder.Find(scene.mesh, scene.views).value();
  ASSERT_EQ(result.faces.size(), 2u);
  for (const sim::PosedActor& actor : scene.actors) {
    int matches = 0;
    for (const FaceArea& face : result.faces) {
      const Eigen::Vector3d front = actor.head_centre_in_world + 0.08 * actor.head_forward_in_world;
      if ((face.centre_in_world - front).norm() < 0.05) {
        ++matches;
        EXPECT_LT(AngleDeg(face.direction_in_world, actor.head_forward_in_world), 20);
      }
    }
    EXPECT_EQ(matches, 1);
  }
}

TEST(FaceArea, NoFaceWhenEveryCameraSeesTheBackOfTheHead) {
  FaceAreaFinder finder = Finder();
  // Facing +x; cameras 5..11 stand at 112.5°..247.5° around the ring, behind the actor.
  const RenderedScene scene = Render({LookingAt({0.2, 0}, {3, 0, 1.6})}, {5, 6, 7, 8, 9, 10, 11});
  const FaceAreaResult result = finder.Find(scene.mesh, scene.views).value();
  EXPECT_TRUE(result.faces.empty()) << result.faces.size() << " faces";
  EXPECT_EQ(result.views_searched, 7);
  for (const FaceDetection2d& detection : result.detections) EXPECT_FALSE(detection.supported);
}

TEST(FaceArea, ASingleCameraNeverMakesAFace) {
  FaceAreaFinder finder = Finder();
  const RenderedScene scene = Render({LookingAt({0.2, 0}, {3, 0, 1.6})}, {0});
  const FaceAreaResult result = finder.Find(scene.mesh, scene.views).value();
  EXPECT_TRUE(result.faces.empty());
}

TEST(FaceArea, BadInputIsAnError) {
  FaceAreaOptions options;
  options.cascades = {{"haarcascades/no_such_cascade.xml", false}};
  EXPECT_EQ(FaceAreaFinder::Create(options).status().code(), StatusCode::kNotFound);
  options = FaceAreaOptions();
  options.min_votes = 0;
  EXPECT_FALSE(FaceAreaFinder::Create(options).ok());
  options = FaceAreaOptions();
  options.max_box_scale = options.min_box_scale;
  EXPECT_FALSE(FaceAreaFinder::Create(options).ok());

  FaceAreaFinder finder = Finder();
  const RenderedScene scene = Render({LookingAt({0.2, 0}, {3, 0, 1.6})}, {0});
  EXPECT_FALSE(finder.Find(TriangleMesh(), scene.views).ok());
  std::vector<GazeView> no_pixels = scene.views;
  no_pixels[0].image = cv::Mat();
  EXPECT_FALSE(finder.Find(scene.mesh, no_pixels).ok());
}

TEST(FaceArea, UpperBodyRegionsSeparateActorsStandingApart) {
  const RenderedScene apart =
      Render({LookingAt({-1, 0}, {1, 0, 1.6}), LookingAt({1, 0}, {-1, 0, 1.6})}, {});
  const auto regions = UpperBodyRegions(apart.mesh, 0.7, 0.1);
  ASSERT_EQ(regions.size(), 2u);
  for (const auto& region : regions) {
    float top = -1e9f;
    for (std::uint32_t v : region) top = std::max(top, apart.mesh.vertices_in_world[v].z());
    for (std::uint32_t v : region) EXPECT_GE(apart.mesh.vertices_in_world[v].z(), top - 0.7f);
  }
}

}  // namespace
}  // namespace ensemble::gaze
