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

TEST(FaceArea, HintsFindTheFacesNearThemAndNeverLoseOne) {
  FaceAreaFinder finder = Finder();
  const RenderedScene scene =
      Render({LookingAt({-0.7, 0.1}, {0.7, -0.1, 1.65}), LookingAt({0.7, -0.1}, {-0.7, 0.1, 1.65})},
             AllCameras());
  const FaceAreaResult full = finder.Find(scene.mesh, scene.views).value();
  ASSERT_EQ(full.faces.size(), 2u);
  EXPECT_FALSE(full.hinted);
  auto nearest_m = [](const FaceAreaResult& r, const Eigen::Vector3d& p) {
    double best = 1e9;
    for (const FaceArea& f : r.faces) best = std::min(best, (f.centre_in_world - p).norm());
    return best;
  };
  // Hints a head's motion away from the faces (4 cm, a frame of walking; 10° turned): the faces
  // found with the search narrowed to the hinted heads and the views in front of them. The
  // cascades see other crops, so the areas differ a little: their directions are held to 35°
  // (a first estimate, which the symmetry plane refines; face_area_bench --track measures them
  // over a scenario: median 8°, p90 24°), a face elsewhere on the head would be 90° off.
  std::vector<FaceHint> hints = HintsFrom(full.faces);
  for (FaceHint& h : hints) {
    h.centre_in_world += Eigen::Vector3d(0.03, -0.02, 0.015);
    h.direction_in_world =
        Eigen::AngleAxisd(10 * std::numbers::pi / 180, Eigen::Vector3d::UnitZ()) *
        h.direction_in_world;
  }
  const FaceAreaResult tracked = finder.Find(scene.mesh, scene.views, hints).value();
  EXPECT_TRUE(tracked.hinted);
  ASSERT_EQ(tracked.faces.size(), 2u);
  for (const sim::PosedActor& actor : scene.actors) {
    const Eigen::Vector3d front = actor.head_centre_in_world + 0.08 * actor.head_forward_in_world;
    EXPECT_LT(nearest_m(tracked, front), 0.05);
    for (const FaceArea& face : tracked.faces) {
      if ((face.centre_in_world - front).norm() < 0.05) {
        EXPECT_LT(AngleDeg(face.direction_in_world, actor.head_forward_in_world), 35);
        EXPECT_GE(face.supporting_views, 3);
      }
    }
  }
  std::printf("full search: %zu detections in %d views; near the hints: %zu in %d views\n",
              full.detections.size(), full.views_searched, tracked.detections.size(),
              tracked.views_searched);

  // One hint only: the other actor's head is searched in full and its face kept.
  const FaceAreaResult one = finder.Find(scene.mesh, scene.views, {hints[0]}).value();
  EXPECT_TRUE(one.hinted);
  ASSERT_EQ(one.faces.size(), 2u);
  // A stale hint (the back of the first head, pointing the wrong way): nothing there, so the
  // whole frame is searched again and both faces are found.
  FaceHint stale = hints[0];
  stale.centre_in_world -= 0.16 * full.faces[0].direction_in_world;
  stale.direction_in_world = -stale.direction_in_world;
  const FaceAreaResult again = finder.Find(scene.mesh, scene.views, {stale, hints[1]}).value();
  EXPECT_FALSE(again.hinted);
  ASSERT_EQ(again.faces.size(), 2u);
  for (const FaceArea& f : full.faces) EXPECT_LT(nearest_m(again, f.centre_in_world), 1e-9);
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
  options = FaceAreaOptions();
  options.hint_max_view_deg = options.max_view_obliquity_deg - 1;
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
