// Temporal alignment (Eq. 22-23), relative placements and the placement search.
#include <cmath>
#include <cstdio>
#include <numbers>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "edit/placement.h"
#include "edit/search.h"

namespace ensemble::edit {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
constexpr double kPi = std::numbers::pi;

TEST(Alignment, TheLongerSegmentIsResampledToTheShorter) {
  const AlignedSegments s = AlignSegments(10, 4).value();
  EXPECT_THAT(s.frames_a, ElementsAre(0, 3, 6, 9));  // m · 9 / 3: both ends kept
  EXPECT_THAT(s.frames_b, ElementsAre(0, 1, 2, 3));
  const AlignedSegments t = AlignSegments(3, 5).value();
  EXPECT_THAT(t.frames_a, ElementsAre(0, 1, 2));
  EXPECT_THAT(t.frames_b, ElementsAre(0, 2, 4));
  EXPECT_THAT(AlignSegments(17, 15).value().frames_a.back(), 16);
  EXPECT_THAT(AlignSegments(1, 3).value().frames_b, ElementsAre(0));
  EXPECT_THAT(AlignSegments(6, 6).value().frames_b, ElementsAre(0, 1, 2, 3, 4, 5));
  const auto bad = AlignSegments(0, 5);
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.status().message(), HasSubstr("at least one frame"));
}

TEST(Placement, PlacingBGivesBackThePlacementAskedFor) {
  const FloorPose a{Eigen::Vector2d(0.3, -0.2), 0.4};
  const FloorPose b{Eigen::Vector2d(-1.0, 2.0), -2.5};
  for (const RelativePlacement& want :
       {RelativePlacement{1.0, 0.0, 0.0}, RelativePlacement{0.8, 0.3, -0.2},
        RelativePlacement{1.4, -0.6, 0.5}}) {
    const FloorTransform t = PlaceB(a, b, want);
    const Eigen::Vector3d root = t.Apply(Eigen::Vector3d(b.root_m.x(), b.root_m.y(), 0.9));
    const Eigen::Vector3d ahead = t.Apply(Eigen::Vector3d(
        b.root_m.x() + std::cos(b.facing_rad), b.root_m.y() + std::sin(b.facing_rad), 0.9));
    EXPECT_DOUBLE_EQ(root.z(), 0.9);
    const FloorPose placed{root.head<2>(), std::atan2(ahead.y() - root.y(), ahead.x() - root.x())};
    const RelativePlacement got = PlacementOf(a, placed);
    EXPECT_NEAR(got.distance_m, want.distance_m, 1e-12);
    EXPECT_NEAR(got.theta_a_rad, want.theta_a_rad, 1e-12);
    EXPECT_NEAR(got.theta_b_rad, want.theta_b_rad, 1e-12);
  }
  // Face to face along x, 1 m apart: both angles zero.
  const RelativePlacement p = PlacementOf({Eigen::Vector2d(0, 0), 0}, {Eigen::Vector2d(1, 0), kPi});
  EXPECT_NEAR(p.distance_m, 1, 1e-12);
  EXPECT_NEAR(p.theta_a_rad, 0, 1e-12);
  EXPECT_NEAR(p.theta_b_rad, 0, 1e-12);
  EXPECT_NEAR(WrapAngle(3 * kPi), kPi, 1e-12);
  EXPECT_NEAR(WrapAngle(-kPi), kPi, 1e-12);
}

TEST(Placement, MeanFacingOfDirections) {
  EXPECT_NEAR(MeanFacingRad({{1, 0, 0.3}, {0, 1, -0.2}}).value(), kPi / 4, 1e-12);
  EXPECT_FALSE(MeanFacingRad({{0, 0, 1}}).ok());
  EXPECT_FALSE(MeanFacingRad({{1, 0, 0}, {-1, 0, 0}}).ok());
  EXPECT_FALSE(MeanFacingRad({}).ok());
}

// An accepted region shaped like the ones constraints give: an ellipsoid in P.
bool InEllipsoid(const RelativePlacement& p) {
  const double dl = (p.distance_m - 0.93) / 0.06, da = (p.theta_a_rad - 0.12) / 0.11,
               db = (p.theta_b_rad + 0.2) / 0.09;
  return dl * dl + da * da + db * db <= 1;
}

TEST(Search, CoarseToFineFindsWhatTheExhaustiveSearchFindsWithFarFewerTests) {
  PlacementSpace space;
  space.distance_m = {0.5, 1.5, 0.01};
  space.theta_a_rad = {-0.6, 0.6, 0.01};
  space.theta_b_rad = {-0.6, 0.6, 0.01};
  space.levels = 4;
  ASSERT_TRUE(space.Validate().ok());
  const SearchResult all = SearchExhaustive(space, InEllipsoid);
  const SearchResult fast = SearchCoarseToFine(space, InEllipsoid);
  EXPECT_EQ(all.tests_run, space.SampleCount());
  EXPECT_EQ(all.tests_run, 101 * 121 * 121);
  ASSERT_GT(all.accepted.size(), 1000u);
  EXPECT_EQ(fast.accepted, all.accepted);
  std::printf("%zu accepted; coarse to fine %lld tests, exhaustive %lld (%.0f x fewer)\n",
              all.accepted.size(), static_cast<long long>(fast.tests_run),
              static_cast<long long>(all.tests_run), double(all.tests_run) / fast.tests_run);
  EXPECT_GE(all.tests_run, 10 * fast.tests_run)
      << fast.tests_run << " tests against " << all.tests_run;
  std::int64_t per_level = 0;
  for (std::int64_t t : fast.tests_per_level) per_level += t;
  EXPECT_EQ(per_level, fast.tests_run);
  EXPECT_EQ(fast.tests_per_level.size(), 4u);
}

TEST(Search, AnEmptyAcceptedSetStopsAtTheCoarsestLevel) {
  PlacementSpace space;
  space.levels = 3;
  const SearchResult r = SearchCoarseToFine(space, [](const RelativePlacement&) { return false; });
  EXPECT_TRUE(r.accepted.empty());
  EXPECT_EQ(r.tests_run, r.tests_per_level.back());
  EXPECT_EQ(r.tests_per_level[0], 0);
}

TEST(Search, BadSpacesAreRefusedWithTheReason) {
  PlacementSpace space;
  space.theta_a_rad.step = 0;
  EXPECT_THAT(space.Validate().message(), HasSubstr("theta_a resolution"));
  space = {};
  space.distance_m = {1.0, 0.5, 0.1};
  EXPECT_THAT(space.Validate().message(), HasSubstr("distance range"));
  space = {};
  space.distance_m.step = 1e-6;
  EXPECT_THAT(space.Validate().message(), HasSubstr("samples"));
}

}  // namespace
}  // namespace ensemble::edit
