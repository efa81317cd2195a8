// 3D feature points (3.1.3) against the simulator's truth: the points found on a face lie on the
// head's surface (the ellipsoid the simulator renders), without a depth bias.
#include "reconstruct/gaze/feature_points.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numbers>

#include <gtest/gtest.h>

#include "tests/gaze/sim_views.h"

namespace ensemble::gaze {
namespace {

using testing::Facing;

using testing::AllCameras;
using testing::RenderedScene;

const sim::Primitive& HeadOf(const sim::PosedActor& actor) {
  for (const sim::Primitive& part : actor.parts) {
    if (part.part == static_cast<std::uint8_t>(sim::BodyPart::kHead)) return part;
  }
  ADD_FAILURE() << "no head";
  return actor.parts.front();
}

// Signed distance (outside positive) from p to the ellipsoid, to first order.
double EllipsoidDistance(const sim::Primitive& ellipsoid, const Eigen::Vector3d& p_in_world) {
  const Eigen::Vector3d p = ellipsoid.world_from_local.Inverse() * p_in_world;
  const Eigen::Vector3d q = p.cwiseQuotient(ellipsoid.size);
  const double r = q.norm();
  const Eigen::Vector3d gradient = p.cwiseQuotient(ellipsoid.size.cwiseProduct(ellipsoid.size));
  return (r - 1) * r / gradient.norm();
}

double Quantile(std::vector<double> values, double q) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  return values[static_cast<std::size_t>(q * (values.size() - 1))];
}

struct Case {
  const char* name;
  sim::ActorPose pose;
};

struct Scene {
  RenderedScene rendered;
  FaceArea face;
};

Scene FindFace(const sim::ActorPose& pose);

// The actor facing camera 0 (+x), rendered once for the tests that only need some face.
const Scene& FrontalScene() {
  static const Scene scene = FindFace(Facing(0, {3, 0, 0}));
  return scene;
}

Scene FindFace(const sim::ActorPose& pose) {
  static FaceAreaFinder finder = FaceAreaFinder::Create(FaceAreaOptions()).value();
  Scene scene{testing::RenderPoses({pose}, AllCameras()), {}};
  const FaceAreaResult result = finder.Find(scene.rendered.mesh, scene.rendered.views).value();
  EXPECT_EQ(result.faces.size(), 1u);
  if (!result.faces.empty()) scene.face = result.faces.front();
  return scene;
}

TEST(FeaturePoints, PointsLieOnTheHeadSurface) {
  const std::vector<Case> cases = {
      {"facing 0", Facing(0, {3, 0, 0})},
      {"facing 100", Facing(100, {3, 0, 0})},
      {"facing 215", Facing(215, {3, 0, 0})},
      {"facing 290, head turned left", Facing(290, {2, 2, 0})},
      {"facing 40, head down", Facing(40, {2, 0, -1.2})},
  };
  for (const Case& c : cases) {
    const Scene scene = FindFace(c.pose);
    if (scene.face.vertices.empty()) continue;
    const auto start = std::chrono::steady_clock::now();
    const auto points = TriangulateFacePoints(scene.rendered.mesh, scene.face, scene.rendered.views,
                                              FacePointOptions());
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    ASSERT_TRUE(points.ok()) << points.status().ToString();
    const sim::Primitive& head = HeadOf(scene.rendered.actors.front());
    std::vector<double> distances, signed_distances, reprojection;
    for (const FacePoint3d& p : *points) {
      const double d = EllipsoidDistance(head, p.position_in_world);
      signed_distances.push_back(d);
      distances.push_back(std::abs(d));
      reprojection.push_back(p.reprojection_error_px);
    }
    double mean_signed = 0;
    for (double d : signed_distances) mean_signed += d / signed_distances.size();
    const double median = Quantile(distances, 0.5), p95 = Quantile(distances, 0.95);
    std::printf(
        "%-30s %4zu points in %6.0f ms: |d| median %.2f mm, p95 %.2f mm, max %.2f mm, signed "
        "mean %+.2f mm, median %+.2f mm; reprojection median %.2f px\n",
        c.name, points->size(), ms, 1e3 * median, 1e3 * p95, 1e3 * Quantile(distances, 1.0),
        1e3 * mean_signed, 1e3 * Quantile(signed_distances, 0.5), Quantile(reprojection, 0.5));
    // Measured (UXGA ring, 3 m): 108–194 points, median 0.6–0.9 mm, p95 1.4–3.1 mm, a signed
    // mean of −0.5 to −1.0 mm (the points sit slightly inside the ellipsoid).
    EXPECT_GE(points->size(), 60u) << c.name;
    EXPECT_LE(median, 0.0015) << c.name;
    EXPECT_LE(p95, 0.004) << c.name;
    EXPECT_LE(std::abs(mean_signed), 0.0015) << c.name;
  }
}

TEST(FeaturePoints, ASingleViewGivesNoPoints) {
  const Scene& scene = FrontalScene();
  ASSERT_FALSE(scene.face.vertices.empty());
  // Camera 0 stands in front of the actor (facing +x): alone, it has no partner.
  std::vector<GazeView> one = {scene.rendered.views[0]};
  const auto points =
      TriangulateFacePoints(scene.rendered.mesh, scene.face, one, FacePointOptions());
  ASSERT_TRUE(points.ok()) << points.status().ToString();
  EXPECT_TRUE(points->empty());
  // Two views too far apart (camera 0 and camera 4, 90° around the ring) pair up neither.
  const std::vector<GazeView> apart = {scene.rendered.views[0], scene.rendered.views[4]};
  const auto apart_points =
      TriangulateFacePoints(scene.rendered.mesh, scene.face, apart, FacePointOptions());
  ASSERT_TRUE(apart_points.ok());
  EXPECT_TRUE(apart_points->empty());
}

TEST(FeaturePoints, BadInputIsAnError) {
  const Scene& scene = FrontalScene();
  ASSERT_FALSE(scene.face.vertices.empty());
  EXPECT_FALSE(TriangulateFacePoints(scene.rendered.mesh, FaceArea(), scene.rendered.views,
                                     FacePointOptions())
                   .ok());
  EXPECT_FALSE(
      TriangulateFacePoints(TriangleMesh(), scene.face, scene.rendered.views, FacePointOptions())
          .ok());
  std::vector<GazeView> no_pixels = scene.rendered.views;
  no_pixels[3].image = cv::Mat();
  EXPECT_FALSE(
      TriangulateFacePoints(scene.rendered.mesh, scene.face, no_pixels, FacePointOptions()).ok());
  FacePointOptions options;
  options.max_pair_angle_deg = options.min_pair_angle_deg;
  EXPECT_FALSE(options.Validate().ok());
  options = FacePointOptions();
  options.min_zncc = 1.5;
  EXPECT_FALSE(
      TriangulateFacePoints(scene.rendered.mesh, scene.face, scene.rendered.views, options).ok());
  EXPECT_TRUE(FacePointOptions().Validate().ok());
}

TEST(FaceSurface, RaysHitTheFaceAreaAndDistancesAreToItsTriangles) {
  TriangleMesh mesh;
  mesh.vertices_in_world = {{0, -1, -1}, {0, 1, -1}, {0, 1, 1}, {0, -1, 1}};
  mesh.faces = {{0, 1, 2}, {0, 2, 3}};
  FaceArea face;
  face.vertices = {0, 1, 2, 3};
  const FaceSurface surface(mesh, face);
  ASSERT_EQ(surface.size(), 2u);
  const auto hit = surface.Intersect({Eigen::Vector3d(3, 0.2, 0.1), -Eigen::Vector3d::UnitX()});
  ASSERT_TRUE(hit.has_value());
  EXPECT_NEAR(hit->t, 3, 1e-12);
  EXPECT_NEAR(std::abs(hit->normal_in_world.x()), 1, 1e-6);
  EXPECT_FALSE(surface.Intersect({Eigen::Vector3d(3, 2, 0), -Eigen::Vector3d::UnitX()}));
  EXPECT_NEAR(surface.Distance(Eigen::Vector3d(0.5, 0, 0)), 0.5, 1e-12);
  EXPECT_NEAR(surface.Distance(Eigen::Vector3d(0, 2, 0)), 1, 1e-12);
}

}  // namespace
}  // namespace ensemble::gaze
