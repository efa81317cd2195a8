#include "reconstruct/visual_hull.h"

#include <cmath>

#include <gtest/gtest.h>

#include "simulators/renderer.h"
#include "simulators/studio_rig.h"
#include "simulators/studio_sim.h"

namespace ensemble::reconstruct {
namespace {

// The silhouette of a ball: the pixels whose centre ray meets it.
SilhouetteMask BallSilhouette(const Camera& camera, const Eigen::Vector3d& centre_in_world,
                              double radius_m) {
  SilhouetteMask mask(camera.intrinsics.width_px, camera.intrinsics.height_px);
  for (int y = 0; y < mask.height_px(); ++y) {
    for (int x = 0; x < mask.width_px(); ++x) {
      const Ray3d ray = camera.WorldRayFromPixel(Eigen::Vector2d(x, y)).value();
      const Eigen::Vector3d to_centre = centre_in_world - ray.origin_in_world;
      const double along = to_centre.dot(ray.direction_in_world);
      if (along > 0 && (to_centre - along * ray.direction_in_world).norm() <= radius_m) {
        mask.Set(x, y, true);
      }
    }
  }
  return mask;
}

StudioCalibration SmallRig(int cameras) {
  sim::RingRigOptions options;
  options.camera_count = cameras;
  options.width_px = 320;
  options.height_px = 240;
  return sim::MakeRingRig(options).value();
}

std::vector<const SilhouetteMask*> Pointers(const std::vector<SilhouetteMask>& masks) {
  std::vector<const SilhouetteMask*> out;
  for (const SilhouetteMask& m : masks) out.push_back(&m);
  return out;
}

TEST(VisualHull, CarvesABallLikeTheDenseReferenceAndContainsIt) {
  const StudioCalibration rig = SmallRig(8);
  const Eigen::Vector3d centre(0.1, -0.2, 1.0);
  const double radius_m = 0.3;
  std::vector<SilhouetteMask> masks;
  for (const Camera& camera : rig.cameras)
    masks.push_back(BallSilhouette(camera, centre, radius_m));
  HullOptions options;
  options.grid = HullOptions::DefaultGrid(0.02);
  const VisualHull hull = VisualHull::Create(rig.cameras, options).value();
  HullStats fast_stats, dense_stats;
  const OccupancyGrid fast = hull.Carve(Pointers(masks), &fast_stats).value();
  const OccupancyGrid dense = hull.CarveDense(Pointers(masks), &dense_stats).value();
  EXPECT_EQ(fast.occupied, dense.occupied);
  EXPECT_LT(fast_stats.voxel_tests * 5, dense_stats.voxel_tests);

  // Every voxel whose centre lies in the ball survives (its centre projects inside every
  // silhouette, up to the half-pixel rounding of the silhouette's edge); the hull is not much
  // larger than the ball (8 cameras bound it closely).
  const double pixel_m = 3.0 / rig.cameras[0].intrinsics.fy;  // a pixel at the ring's radius
  std::int64_t inside = 0, inside_kept = 0;
  for (int k = 0; k < fast.grid.dims[2]; ++k) {
    for (int j = 0; j < fast.grid.dims[1]; ++j) {
      for (int i = 0; i < fast.grid.dims[0]; ++i) {
        if ((fast.grid.Centre(i, j, k) - centre).norm() > radius_m - pixel_m) continue;
        ++inside;
        inside_kept += fast.Contains(fast.grid.Linear(i, j, k));
      }
    }
  }
  EXPECT_EQ(inside_kept, inside);
  const double ball_voxels = 4.0 / 3.0 * M_PI * std::pow(radius_m / 0.02, 3);
  EXPECT_GT(fast.occupied.size(), 0.95 * ball_voxels);
  EXPECT_LT(fast.occupied.size(), 1.3 * ball_voxels);
}

TEST(VisualHull, ACameraThatSeesNothingOfTheVolumeCarvesOnlyUnderTheCarvePolicy) {
  StudioCalibration rig = SmallRig(6);
  // The last camera looks away from the volume.
  Camera& away = rig.cameras.back();
  const Eigen::Vector3d eye = away.CentreInWorld();
  away.cam_from_world = CamFromWorldLookAt(eye, eye + (eye - Eigen::Vector3d(0, 0, 1)));
  const Eigen::Vector3d centre(0, 0, 1);
  std::vector<SilhouetteMask> masks;
  for (const Camera& camera : rig.cameras) masks.push_back(BallSilhouette(camera, centre, 0.25));
  EXPECT_EQ(masks.back().CountForeground(), 0);

  HullOptions options;
  options.grid = HullOptions::DefaultGrid(0.04);
  options.outside = OutsideImage::kKeep;
  const VisualHull keep = VisualHull::Create(rig.cameras, options).value();
  const OccupancyGrid kept = keep.Carve(Pointers(masks)).value();
  EXPECT_GT(kept.occupied.size(), 100u);
  EXPECT_EQ(kept.occupied, keep.CarveDense(Pointers(masks)).value().occupied);

  options.outside = OutsideImage::kCarve;
  const VisualHull carve = VisualHull::Create(rig.cameras, options).value();
  EXPECT_TRUE(carve.Carve(Pointers(masks)).value().occupied.empty());
}

TEST(VisualHull, RefusesSilhouettesThatDoNotMatchTheCalibration) {
  const StudioCalibration rig = SmallRig(4);
  const VisualHull hull = VisualHull::Create(rig.cameras, HullOptions()).value();
  std::vector<SilhouetteMask> masks(4, SilhouetteMask(320, 240));
  std::vector<const SilhouetteMask*> three = Pointers(masks);
  three.pop_back();
  const Status count = hull.Carve(three).status();
  EXPECT_NE(count.message().find("set up for 4 cameras but got 3"), std::string::npos)
      << count.message();
  masks[2] = SilhouetteMask(640, 480);
  const Status size = hull.Carve(Pointers(masks)).status();
  EXPECT_NE(size.message().find("silhouette 2 is 640x480 but its camera's calibration is 320x240"),
            std::string::npos)
      << size.message();

  HullOptions empty_volume;
  empty_volume.grid.dims = {0, 10, 10};
  EXPECT_FALSE(VisualHull::Create(rig.cameras, empty_volume).ok());
  EXPECT_FALSE(VisualHull::Create({}, HullOptions()).ok());
  // No foreground anywhere: an empty hull, not an error (the pipeline reports it).
  const std::vector<SilhouetteMask> blank(4, SilhouetteMask(320, 240));
  EXPECT_TRUE(hull.Carve(Pointers(blank)).value().occupied.empty());
}

// The simulated studio: 16 cameras at 1600×1200 and two actors, with the renderer's true
// silhouettes (its label images).
TEST(VisualHull, TrueSilhouettesOfTheSimulatedStudioGiveTheDenseHullAndContainTheActors) {
  const StudioCalibration rig = sim::MakeRingRig(sim::RingRigOptions()).value();
  const sim::Scenario& scenario = *sim::FindScenario("handshake");
  sim::TakePlan plan;
  plan.actors = {0, 1};
  plan.frame_count = scenario.frame_count;
  const int frame = 150;
  const sim::SceneFrame scene = sim::SampleScene(scenario, plan, frame);
  const sim::Renderer renderer(rig, sim::DrawColorResponses(16, 1, false), sim::LookOptions(),
                               sim::LoadTextures().value());
  std::vector<SilhouetteMask> masks(rig.cameras.size());
  sim::ParallelFor(16, 0, [&](int c) {
    Image image;
    std::vector<std::uint8_t> labels;
    renderer.Render(c, scene.primitives, frame, PixelFormat::kMono8, &image, &labels);
    const cv::Mat label_mat(image.height_px(), image.width_px(), CV_8UC1, labels.data());
    masks[c] = SilhouetteMask::FromMat(label_mat);
  });

  HullOptions options;
  options.grid = HullOptions::DefaultGrid(0.01);
  const VisualHull hull = VisualHull::Create(rig.cameras, options).value();
  HullStats fast_stats, dense_stats;
  const OccupancyGrid fast = hull.Carve(Pointers(masks), &fast_stats).value();
  const OccupancyGrid dense = hull.CarveDense(Pointers(masks), &dense_stats).value();
  std::printf(
      "hull 1 cm: %zu voxels; fast %.1f ms (tables %.1f), %lld voxel tests; dense %.1f ms, "
      "%lld voxel tests\n",
      fast.occupied.size(), 1e3 * (fast_stats.tables_s + fast_stats.carve_s),
      1e3 * fast_stats.tables_s, static_cast<long long>(fast_stats.voxel_tests),
      1e3 * dense_stats.carve_s, static_cast<long long>(dense_stats.voxel_tests));
  EXPECT_EQ(fast.occupied, dense.occupied);
  EXPECT_GE(fast.IoU(dense), 0.999);

  // Against the true occupancy on the same grid: the hull holds the actors (their voxels
  // within half a pixel of a silhouette edge may round outside) and is not much more.
  OccupancyGrid truth = sim::ComputeOccupancy(scene.primitives, 0, options.grid);
  const OccupancyGrid b = sim::ComputeOccupancy(scene.primitives, 1, options.grid);
  truth.occupied.insert(truth.occupied.end(), b.occupied.begin(), b.occupied.end());
  truth.labels.clear();
  truth.Normalize();
  const double kept = static_cast<double>(fast.IntersectionCount(truth)) / truth.occupied.size();
  const double iou = fast.IoU(truth);
  std::printf("true voxels kept %.4f, IoU against the truth %.3f\n", kept, iou);
  EXPECT_GE(kept, 0.99);
  EXPECT_GE(iou, 0.9);
}

}  // namespace
}  // namespace ensemble::reconstruct
