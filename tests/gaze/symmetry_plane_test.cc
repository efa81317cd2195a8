// The symmetry plane (3.1.4, Eq. 12–13) against the simulator's truth: over head poses around
// the ring (facings, heads turned, pitched up and down by their gaze targets) the plane's
// normal lies within 2° (median) of the head's left axis.
#include "reconstruct/gaze/symmetry_plane.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <numbers>
#include <optional>
#include <random>

#include <gtest/gtest.h>

#include "simulators/scenario.h"
#include "tests/gaze/sim_views.h"

namespace ensemble::gaze {
namespace {

using testing::Facing;

using testing::AllCameras;
using testing::RenderedScene;

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180 /
         std::numbers::pi;
}

// The angle between two plane normals, sign aside.
double PlaneAngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(std::abs(a.normalized().dot(b.normalized())), 0.0, 1.0)) * 180 /
         std::numbers::pi;
}

struct Case {
  std::string name;
  RenderedScene rendered;
  FaceArea face;
  std::vector<FacePoint3d> points;
};

Case Prepare(const std::string& name, const sim::ActorPose& pose) {
  static FaceAreaFinder finder = FaceAreaFinder::Create(FaceAreaOptions()).value();
  Case c{name, testing::RenderPoses({pose}, AllCameras()), {}, {}};
  const FaceAreaResult faces = finder.Find(c.rendered.mesh, c.rendered.views).value();
  EXPECT_EQ(faces.faces.size(), 1u) << name;
  if (faces.faces.empty()) return c;
  c.face = faces.faces.front();
  c.points =
      TriangulateFacePoints(c.rendered.mesh, c.face, c.rendered.views, FacePointOptions()).value();
  return c;
}

// The head poses, each rendered and prepared on first use (ctest runs every test in a process
// of its own, so a test pays only for the cases it reads).
struct Pose {
  const char* name;
  sim::ActorPose pose;
};
const std::vector<Pose>& Poses() {
  static const std::vector<Pose> poses = {{"facing 0", Facing(0, {3, 0, 0})},
                                          {"facing 70", Facing(70, {3, 0, 0})},
                                          {"facing 140", Facing(140, {3, 0, 0})},
                                          {"facing 215", Facing(215, {3, 0, 0})},
                                          {"facing 290", Facing(290, {3, 0, 0})},
                                          {"facing 20, head left", Facing(20, {2, 2, 0})},
                                          {"facing 160, head right", Facing(160, {2, -2.5, 0})},
                                          {"facing 250, head up", Facing(250, {2, 0, 1.2})},
                                          {"facing 330, head down", Facing(330, {2, 0, -1.2})},
                                          {"facing 110, left and down", Facing(110, {2, 1.5, -1})}};
  return poses;
}

const Case& CaseAt(std::size_t i) {
  static std::vector<std::optional<Case>> cases(Poses().size());
  if (!cases[i]) cases[i] = Prepare(Poses()[i].name, Poses()[i].pose);
  return *cases[i];
}

struct Errors {
  double median = 0, max = 0;
  double median_hypotheses = 0;
};

// Estimates every case's plane with `options` and prints the errors (yaw: about the head's up
// axis, roll: about its forward axis), the timing and the scores.
Errors RunCases(std::size_t case_count, const SymmetryPlaneOptions& options, const char* label,
                const std::function<TriangleMesh(const Case&)>& mesh_of = nullptr,
                const std::function<SymmetryPlane(const Case&)>& prior_of = nullptr) {
  std::vector<double> errors, hypotheses;
  std::printf("%s\n", label);
  for (std::size_t i = 0; i < case_count; ++i) {
    const Case& c = CaseAt(i);
    EXPECT_FALSE(c.face.vertices.empty()) << c.name;
    if (c.face.vertices.empty()) continue;
    const TriangleMesh mesh = mesh_of ? mesh_of(c) : c.rendered.mesh;
    const sim::PosedActor& actor = c.rendered.actors.front();
    std::optional<SymmetryPlane> prior;
    if (prior_of) prior = prior_of(c);
    const auto start = std::chrono::steady_clock::now();
    const auto plane = EstimateSymmetryPlane(mesh, c.face, c.rendered.views, c.points, options,
                                             prior ? &*prior : nullptr);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    EXPECT_TRUE(plane.ok()) << c.name << ": " << plane.status().ToString();
    if (!plane.ok()) continue;
    const double error = PlaneAngleDeg(plane->normal_in_world, actor.head_left_in_world);
    errors.push_back(error);
    hypotheses.push_back(plane->hypotheses);
    SymmetryPlane truth;
    truth.normal_in_world = actor.head_left_in_world;
    truth.point_in_world = actor.head_centre_in_world;
    const double truth_score =
        SymmetryDissimilarity(mesh, c.face, c.rendered.views, c.points, truth, options).value();
    const Eigen::Vector3d f = actor.head_forward_in_world, l = actor.head_left_in_world;
    const Eigen::Vector3d u = f.cross(l), n = plane->normal_in_world;
    std::printf(
        "  %-26s %4zu points, %3d hypotheses, %5.0f ms: error %5.2f° (yaw %+5.2f°, roll %+5.2f°), "
        "offset %+5.1f mm, score %.3f (best hypothesis %.3f, truth plane %.3f), %d inliers\n",
        c.name.c_str(), c.points.size(), plane->hypotheses, ms, error,
        std::atan2(n.dot(f), n.dot(l)) * 180 / std::numbers::pi,
        std::atan2(n.dot(u), n.dot(l)) * 180 / std::numbers::pi,
        1e3 * plane->SignedDistance(actor.head_centre_in_world), plane->score,
        plane->hypothesis_score, truth_score, plane->inliers);
    // The normal points to the actor's left.
    EXPECT_GT(plane->normal_in_world.dot(actor.head_left_in_world), 0) << c.name;
  }
  Errors out;
  if (errors.empty()) return out;
  std::sort(errors.begin(), errors.end());
  out.median = errors[errors.size() / 2];
  out.max = errors.back();
  std::sort(hypotheses.begin(), hypotheses.end());
  out.median_hypotheses = hypotheses[hypotheses.size() / 2];
  std::printf("  plane normal error: median %.2f°, max %.2f°; hypotheses median %.0f\n", out.median,
              out.max, out.median_hypotheses);
  return out;
}

TEST(SymmetryPlane, NormalWithinTwoDegreesOfTheTruthOverHeadPoses) {
  // Measured: median 0.13°, max 1.06° (head pitched down) over the ten poses; 0.6–1.1 s each.
  const Errors errors =
      RunCases(Poses().size(), SymmetryPlaneOptions(), "texture and shape (the defaults)");
  EXPECT_LE(errors.median, 2.0);
  EXPECT_LE(errors.max, 3.0);
}

TEST(SymmetryPlane, FindsThePlaneOfAFaceSeenFromOneSide) {
  // Handshake frame 0: actor A faces B, and the cameras see A's face from one side, so its face
  // area leans that way (direction 32° off the head's, centre 32 mm off the head's plane). The
  // 600 random pairs alone found a plane 31.9° off (score 1.34 against the truth plane's 0.87);
  // the sweep finds it: measured 0.0°.
  const sim::Scenario* scenario = sim::FindScenario("handshake");
  ASSERT_NE(scenario, nullptr);
  sim::TakePlan plan;
  plan.actors = {0, 1};
  plan.frame_count = scenario->frame_count;
  const RenderedScene scene =
      testing::RenderActors(sim::SampleScene(*scenario, plan, 0).actors, AllCameras(), 0);
  const sim::PosedActor& actor = scene.actors.front();
  FaceAreaFinder finder = FaceAreaFinder::Create(FaceAreaOptions()).value();
  const FaceAreaResult faces = finder.Find(scene.mesh, scene.views).value();
  const FaceArea* face = nullptr;
  for (const FaceArea& f : faces.faces) {
    if ((f.centre_in_world - actor.head_centre_in_world).norm() < 0.15) face = &f;
  }
  ASSERT_NE(face, nullptr) << "no face area on actor A";
  const auto points =
      TriangulateFacePoints(scene.mesh, *face, scene.views, FacePointOptions()).value();
  const auto plane =
      EstimateSymmetryPlane(scene.mesh, *face, scene.views, points, SymmetryPlaneOptions());
  ASSERT_TRUE(plane.ok()) << plane.status().ToString();
  std::printf("face direction %.1f° off the head's; plane %.2f° off, %d hypotheses\n",
              AngleDeg(face->direction_in_world, actor.head_forward_in_world),
              PlaneAngleDeg(plane->normal_in_world, actor.head_left_in_world), plane->hypotheses);
  EXPECT_LE(PlaneAngleDeg(plane->normal_in_world, actor.head_left_in_world), 2.0);
  EXPECT_LE(std::abs(plane->SignedDistance(actor.head_centre_in_world)), 0.003);
}

TEST(SymmetryPlane, TextureAloneFindsThePhotographsOwnSymmetry) {
  // The paper's texture-only measure. The simulator's face photograph shows a head tilted by
  // about 3° in the picture, so its texture is symmetric about a plane rolled that much from
  // the head's geometric one: measured over the ten poses median 3.4°, max 3.7°, every case
  // rolled 2.2–3.5° the same way; the five facings around the ring are run here.
  SymmetryPlaneOptions options;
  options.shape_weight = 0;
  const Errors errors = RunCases(5, options, "texture alone (the paper's Eq. 12–13)");
  EXPECT_LE(errors.median, 4.5);
  EXPECT_LE(errors.max, 6.0);
}

TEST(SymmetryPlane, SurvivesANoisyMesh) {
  // A reconstructed mesh is not the truth: jitter every vertex by 1.5 mm (σ per axis).
  // Measured: median 1.1°, max 2.3° over the ten poses; median 1.1°, max 1.9° over the five
  // facings run here.
  const Errors errors = RunCases(
      5, SymmetryPlaneOptions(), "defaults on a mesh jittered by 1.5 mm", [](const Case& c) {
        TriangleMesh mesh = c.rendered.mesh;
        std::mt19937 random(7);
        std::normal_distribution<float> noise(0.0f, 0.0015f);
        for (Eigen::Vector3f& v : mesh.vertices_in_world) {
          v += Eigen::Vector3f(noise(random), noise(random), noise(random));
        }
        return mesh;
      });
  EXPECT_LE(errors.median, 2.0);
  EXPECT_LE(errors.max, 5.0);
}

// The truth plane turned about world up (through the face area's centre) and shifted: a prior
// as a recent frame's would be.
SymmetryPlane TurnedTruth(const Case& c, double yaw_deg, double shift_m) {
  const sim::PosedActor& actor = c.rendered.actors.front();
  const Eigen::Vector3d n = actor.head_left_in_world;
  const Eigen::Vector3d on_truth =
      c.face.centre_in_world - n.dot(c.face.centre_in_world - actor.head_centre_in_world) * n;
  SymmetryPlane plane;
  plane.normal_in_world =
      Eigen::AngleAxisd(yaw_deg * std::numbers::pi / 180, Eigen::Vector3d::UnitZ()) * n;
  plane.point_in_world = on_truth + shift_m * plane.normal_in_world;
  return plane;
}

TEST(SymmetryPlane, APriorNearThePlaneFindsItWithAThirdOfTheHypotheses) {
  // A tracked face: the prior 6° and 4 mm off the truth, as a frame a few steps before.
  // Measured over the five facings: median 0.08°, max 0.21° (without: 0.09°, 0.20°), 294
  // hypotheses against 2035, 26 ms against 89 facing 0.
  const Errors untracked = RunCases(5, SymmetryPlaneOptions(), "no prior");
  const Errors tracked = RunCases(5, SymmetryPlaneOptions(), "a prior 6° and 4 mm off the truth",
                                  nullptr, [](const Case& c) { return TurnedTruth(c, 6, 0.004); });
  EXPECT_LE(tracked.median, 2.0);
  EXPECT_LE(tracked.max, 3.0);
  EXPECT_LE(tracked.median_hypotheses, untracked.median_hypotheses / 3);
}

TEST(SymmetryPlane, APriorFarFromThePlaneStillFindsIt) {
  // A stale prior 25° off (a head turned fast, or frames far apart), searched as a prior (fewer
  // hypotheses): the pairs' planes are still drawn, and they hold the face's. Measured: median
  // 0.09°, max 0.21°.
  const Errors untracked = RunCases(5, SymmetryPlaneOptions(), "no prior");
  const Errors errors = RunCases(5, SymmetryPlaneOptions(), "a prior 25° and 10 mm off the truth",
                                 nullptr, [](const Case& c) { return TurnedTruth(c, 25, 0.01); });
  EXPECT_LT(errors.median_hypotheses, untracked.median_hypotheses / 3);
  EXPECT_LE(errors.median, 2.0);
  EXPECT_LE(errors.max, 3.0);
}

TEST(SymmetryPlane, APriorAcrossTheFaceIsIgnored) {
  // A "plane" whose normal is the face's direction is no symmetry plane of it: the search runs
  // as without a prior.
  const Case& c = CaseAt(0);
  ASSERT_FALSE(c.points.empty());
  SymmetryPlane across;
  across.normal_in_world = c.rendered.actors.front().head_forward_in_world;
  across.point_in_world = c.face.centre_in_world;
  const auto without = EstimateSymmetryPlane(c.rendered.mesh, c.face, c.rendered.views, c.points,
                                             SymmetryPlaneOptions());
  const auto with = EstimateSymmetryPlane(c.rendered.mesh, c.face, c.rendered.views, c.points,
                                          SymmetryPlaneOptions(), &across);
  ASSERT_TRUE(without.ok() && with.ok());
  EXPECT_EQ(with->normal_in_world, without->normal_in_world);
  EXPECT_EQ(with->hypotheses, without->hypotheses);
}

TEST(SymmetryPlane, DeterministicForASeed) {
  const Case& c = CaseAt(0);
  ASSERT_FALSE(c.points.empty());
  SymmetryPlaneOptions options;
  const auto a =
      EstimateSymmetryPlane(c.rendered.mesh, c.face, c.rendered.views, c.points, options);
  const auto b =
      EstimateSymmetryPlane(c.rendered.mesh, c.face, c.rendered.views, c.points, options);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->normal_in_world, b->normal_in_world);
  EXPECT_EQ(a->point_in_world, b->point_in_world);
  EXPECT_EQ(a->score, b->score);
  options.seed = 12345;
  const auto other =
      EstimateSymmetryPlane(c.rendered.mesh, c.face, c.rendered.views, c.points, options);
  ASSERT_TRUE(other.ok());
  EXPECT_LE(PlaneAngleDeg(other->normal_in_world, c.rendered.actors.front().head_left_in_world),
            2.0);
}

TEST(SymmetryPlane, FaceFrameFromThePlane) {
  const Case& c = CaseAt(1);
  const sim::PosedActor& actor = c.rendered.actors.front();
  const auto plane = EstimateSymmetryPlane(c.rendered.mesh, c.face, c.rendered.views, c.points,
                                           SymmetryPlaneOptions());
  ASSERT_TRUE(plane.ok());
  const FaceFrame frame = FaceFrameFromSymmetryPlane(*plane, c.face);
  EXPECT_NEAR((frame.LeftInWorld() - plane->normal_in_world).norm(), 0, 1e-9);
  EXPECT_NEAR(frame.ForwardInWorld().dot(frame.LeftInWorld()), 0, 1e-9);
  EXPECT_NEAR(frame.ForwardInWorld().cross(frame.LeftInWorld()).dot(frame.UpInWorld()), 1, 1e-9);
  EXPECT_NEAR(plane->SignedDistance(frame.OriginInWorld()), 0, 1e-9);
  // The face area's direction is within 20° of the head's; the frame inherits that.
  EXPECT_LT(AngleDeg(frame.ForwardInWorld(), actor.head_forward_in_world), 20);
  EXPECT_LT(
      AngleDeg(frame.UpInWorld(), actor.head_forward_in_world.cross(actor.head_left_in_world)), 20);
  // Mirroring a point twice returns it.
  const Eigen::Vector3d p(0.3, -0.1, 1.7);
  EXPECT_NEAR((plane->Mirror(plane->Mirror(p)) - p).norm(), 0, 1e-12);
}

TEST(SymmetryPlane, BadInputIsAnError) {
  const Case& c = CaseAt(0);
  ASSERT_GE(c.points.size(), 4u);
  const std::vector<FacePoint3d> three(c.points.begin(), c.points.begin() + 3);
  const auto too_few = EstimateSymmetryPlane(c.rendered.mesh, c.face, c.rendered.views, three,
                                             SymmetryPlaneOptions());
  EXPECT_EQ(too_few.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_FALSE(EstimateSymmetryPlane(c.rendered.mesh, FaceArea(), c.rendered.views, c.points,
                                     SymmetryPlaneOptions())
                   .ok());
  std::vector<GazeView> no_pixels = c.rendered.views;
  no_pixels[0].image = cv::Mat();
  EXPECT_EQ(
      EstimateSymmetryPlane(c.rendered.mesh, c.face, no_pixels, c.points, SymmetryPlaneOptions())
          .status()
          .code(),
      StatusCode::kInvalidArgument);
  SymmetryPlaneOptions options;
  options.grid_size = 1;
  EXPECT_FALSE(options.Validate().ok());
  options = SymmetryPlaneOptions();
  options.max_pair_distance_m = options.min_pair_distance_m;
  EXPECT_FALSE(
      EstimateSymmetryPlane(c.rendered.mesh, c.face, c.rendered.views, c.points, options).ok());
  EXPECT_TRUE(SymmetryPlaneOptions().Validate().ok());
}

}  // namespace
}  // namespace ensemble::gaze
