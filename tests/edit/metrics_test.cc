// Table 4's metrics (Eq. 38) on hand-built tracks with known answers.
#include <cmath>
#include <numbers>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "edit/metrics.h"

namespace ensemble::edit {
namespace {

using ::testing::HasSubstr;
constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180;

// A walk along +x at `mm_per_frame`, starting at `start`, facing `facing_rad`.
std::vector<FloorPose> Walk(int frames, double mm_per_frame, Eigen::Vector2d start = {0, 0},
                            double facing_rad = 0) {
  std::vector<FloorPose> track;
  for (int t = 0; t < frames; ++t) {
    track.push_back({start + Eigen::Vector2d(t * mm_per_frame / 1000, 0), facing_rad});
  }
  return track;
}

TEST(CompareDynamics, AConstantTranslationMovesPositionsButNotDynamics) {
  const std::vector<FloorPose> baseline = Walk(100, 20);
  const std::vector<FloorPose> edited = Walk(100, 20, {0.3, -0.4}, 0.5);  // 0.5 m away
  const DynamicsMetrics m = CompareDynamics(baseline, edited).value();
  EXPECT_NEAR(m.avg_dop_mm, 500, 1e-9);
  EXPECT_NEAR(m.msd_dop, 250000, 1e-6);
  EXPECT_NEAR(m.avg_tv_baseline, 20, 1e-9);
  EXPECT_NEAR(m.avg_tv_edited, 20, 1e-9);
  EXPECT_NEAR(m.avg_dotv, 0, 1e-9);
  EXPECT_NEAR(m.msd_dotv, 0, 1e-9);
  EXPECT_NEAR(m.avg_rv_baseline, 0, 1e-12);
  EXPECT_NEAR(m.avg_rv_edited, 0, 1e-12);  // a constant facing offset is no rotation speed
  EXPECT_NEAR(m.avg_dorv, 0, 1e-12);
  EXPECT_NEAR(m.msd_dorv, 0, 1e-12);
}

TEST(CompareDynamics, ASpeedChangeIsTheAverageAndMeanSquaredDifferenceOfVelocity) {
  const DynamicsMetrics m = CompareDynamics(Walk(51, 20), Walk(51, 22)).value();
  EXPECT_NEAR(m.avg_tv_baseline, 20, 1e-9);
  EXPECT_NEAR(m.avg_tv_edited, 22, 1e-9);
  EXPECT_NEAR(m.avg_dotv, 2, 1e-9);
  EXPECT_NEAR(m.msd_dotv, 4, 1e-9);
  // The positions drift apart by 2 mm a frame: DOP_t = 2 t, t = 0 … 50.
  EXPECT_NEAR(m.avg_dop_mm, 50, 1e-9);
  double msd = 0;
  for (int t = 0; t <= 50; ++t) msd += 4.0 * t * t;
  EXPECT_NEAR(m.msd_dop, msd / 51, 1e-6);
  // Slower is a signed, negative average difference; its MSD is the same.
  const DynamicsMetrics slower = CompareDynamics(Walk(51, 22), Walk(51, 20)).value();
  EXPECT_NEAR(slower.avg_dotv, -2, 1e-9);
  EXPECT_NEAR(slower.msd_dotv, 4, 1e-9);
}

TEST(CompareDynamics, VelocityDifferencesArePerFrameNotOfAverages) {
  // Edited alternates 18 and 22 mm/frame: the same average speed as the baseline's 20, but each
  // frame differs by 2.
  std::vector<FloorPose> edited{{{0, 0}, 0}};
  for (int t = 1; t <= 40; ++t) {
    edited.push_back({edited.back().root_m + Eigen::Vector2d(t % 2 ? 0.018 : 0.022, 0), 0});
  }
  const DynamicsMetrics m = CompareDynamics(Walk(41, 20), edited).value();
  EXPECT_NEAR(m.avg_tv_edited, 20, 1e-9);
  EXPECT_NEAR(m.avg_dotv, 0, 1e-9);
  EXPECT_NEAR(m.msd_dotv, 4, 1e-9);
}

TEST(CompareDynamics, RotationSpeedWrapsAroundAndDiffersPerFrame) {
  // Baseline turns 2°/frame through ±180° (from 170°), edited 3°/frame from a different facing.
  std::vector<FloorPose> baseline, edited;
  for (int t = 0; t < 30; ++t) {
    baseline.push_back({{0, 0}, std::remainder((170 + 2.0 * t) * kDeg, 2 * kPi)});
    edited.push_back({{1, 1}, (-90 - 3.0 * t) * kDeg});  // clockwise: speed is unsigned
  }
  const DynamicsMetrics m = CompareDynamics(baseline, edited).value();
  EXPECT_NEAR(m.avg_rv_baseline, 2, 1e-9);
  EXPECT_NEAR(m.avg_rv_edited, 3, 1e-9);
  EXPECT_NEAR(m.avg_dorv, 1, 1e-9);
  EXPECT_NEAR(m.msd_dorv, 1, 1e-9);
  EXPECT_NEAR(m.avg_tv_baseline, 0, 1e-12);
}

TEST(CompareDynamics, ToJsonHasTheTableKeys) {
  const DynamicsMetrics m = CompareDynamics(Walk(11, 20), Walk(11, 22)).value();
  const nlohmann::json j = m.ToJson();
  for (const char* key : {"avg_dop_mm", "msd_dop", "avg_tv_baseline", "avg_tv_edited", "avg_dotv",
                          "msd_dotv", "avg_rv_baseline", "avg_rv_edited", "avg_dorv", "msd_dorv"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_EQ(j.size(), 10u);
  EXPECT_NEAR(j["avg_dotv"].get<double>(), 2, 1e-9);
  EXPECT_NEAR(j["avg_tv_edited"].get<double>(), 22, 1e-9);
}

TEST(CompareDynamics, RejectsMismatchedShortOrNonFiniteTracks) {
  const auto mismatch = CompareDynamics(Walk(10, 20), Walk(9, 20));
  ASSERT_FALSE(mismatch.ok());
  EXPECT_EQ(mismatch.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(mismatch.status().message(), HasSubstr("10 frames"));
  EXPECT_THAT(mismatch.status().message(), HasSubstr("edited track 9"));

  const auto one = CompareDynamics(Walk(1, 20), Walk(1, 20));
  ASSERT_FALSE(one.ok());
  EXPECT_THAT(one.status().message(), HasSubstr("at least 2 frames"));
  EXPECT_FALSE(CompareDynamics({}, {}).ok());

  std::vector<FloorPose> bad = Walk(5, 20);
  bad[3].facing_rad = std::nan("");
  const auto nan = CompareDynamics(Walk(5, 20), bad);
  ASSERT_FALSE(nan.ok());
  EXPECT_THAT(nan.status().message(), HasSubstr("edited track's frame 3"));
}

}  // namespace
}  // namespace ensemble::edit
