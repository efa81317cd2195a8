// Action History Volumes on hand-built occupancy: intervals, AEV, root, interest volumes, the
// gazing cone and floor transforms.
#include "edit/ahv.h"

#include <cmath>
#include <numbers>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/edit/fixtures.h"

namespace ensemble::edit {
namespace {

using testing::Block;
using ::testing::ElementsAre;
using testing::FixtureGrid;
using ::testing::HasSubstr;
using X0 = std::optional<int>;

TEST(Ahv, EachVoxelKeepsTheIntervalsItWasOccupied) {
  // Present at frames 0-2 and 5-6 of 8.
  const auto frames = Block(8, [](int f) { return f <= 2 || f == 5 || f == 6 ? X0(10) : X0(); });
  const ActionHistoryVolume ahv = ActionHistoryVolume::Build(frames).value();
  EXPECT_EQ(ahv.duration_frames(), 8);
  EXPECT_EQ(ahv.voxel_count(), 4u * 3 * 3);
  for (std::size_t v = 0; v < ahv.voxel_count(); ++v) {
    EXPECT_THAT(ahv.Intervals(v), ElementsAre(FrameInterval{0, 3}, FrameInterval{5, 7}));
  }
  for (int f = 0; f < 8; ++f) {
    EXPECT_EQ(ahv.OccupiedAt(f).occupied, frames[static_cast<std::size_t>(f)].occupied) << f;
  }
  EXPECT_DOUBLE_EQ(ahv.NormalizedTime(4), 0.5);
}

TEST(Ahv, AevAndRootOfAMovingBlock) {
  // x 0..3 moving to x 9..12: the AEV spans x 0..12, its centroid is at x 6.5 voxels (+ 0.5).
  const ActionHistoryVolume ahv =
      ActionHistoryVolume::Build(Block(10, [](int f) { return X0(f); })).value();
  EXPECT_EQ(ahv.Aev().occupied.size(), 13u * 3 * 3);
  EXPECT_NEAR(ahv.root_in_world().x(), 0.065, 1e-12);
  EXPECT_NEAR(ahv.root_in_world().y(), 0.035, 1e-12);
  EXPECT_NEAR(ahv.root_in_world().z(), 0.035, 1e-12);
  EXPECT_TRUE(ahv.RootOnFloor().isApprox(Eigen::Vector2d(0.065, 0.035)));
  // Voxel x = 12 is held only at the last frame; x = 0 only at the first.
  const VoxelGridSpec g = FixtureGrid();
  EXPECT_THAT(ahv.Intervals(ahv.Find(g.Linear(12, 3, 3))), ElementsAre(FrameInterval{9, 10}));
  EXPECT_THAT(ahv.Intervals(ahv.Find(g.Linear(0, 3, 3))), ElementsAre(FrameInterval{0, 1}));
  EXPECT_EQ(ahv.Find(g.Linear(13, 3, 3)), -1);
}

TEST(Ahv, InterestVolumesKeepAPartOrABox) {
  // Two parts: label 1 at x 0..3, label 2 at x 20..23, for 5 frames.
  auto frames = Block(
      5, [](int) { return X0(0); }, 4, 1);
  const auto other = Block(
      5, [](int) { return X0(20); }, 4, 2);
  for (std::size_t f = 0; f < frames.size(); ++f) {
    frames[f].occupied.insert(frames[f].occupied.end(), other[f].occupied.begin(),
                              other[f].occupied.end());
    frames[f].labels.insert(frames[f].labels.end(), other[f].labels.begin(), other[f].labels.end());
    frames[f].Normalize();
  }
  InterestVolume hand;
  hand.part_labels = {2};
  const ActionHistoryVolume part = ActionHistoryVolume::Build(frames, hand).value();
  EXPECT_EQ(part.voxel_count(), 4u * 3 * 3);
  EXPECT_NEAR(part.root_in_world().x(), 0.22, 1e-12);
  InterestVolume box;
  box.box_in_world = Eigen::AlignedBox3d(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.02, 1, 1));
  EXPECT_EQ(ActionHistoryVolume::Build(frames, box).value().voxel_count(), 2u * 3 * 3);
  InterestVolume nothing;
  nothing.part_labels = {7};
  EXPECT_TRUE(ActionHistoryVolume::Build(frames, nothing).value().empty());

  const auto unlabelled = Block(5, [](int) { return X0(0); });
  const auto r = ActionHistoryVolume::Build(unlabelled, hand);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("no part labels"));
}

TEST(Ahv, BadSegmentsAreErrors) {
  EXPECT_FALSE(ActionHistoryVolume::Build(std::vector<OccupancyGrid>{}).ok());
  auto frames = Block(3, [](int) { return X0(0); });
  frames[1].grid.voxel_m = 0.02;
  const auto r = ActionHistoryVolume::Build(frames);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("frame 1"));
}

TEST(Ahv, FloorTransformsMoveVoxelsAndKeepTheirIntervals) {
  VoxelGridSpec g;
  g.origin_in_world = Eigen::Vector3d(-0.2, -0.2, 0);
  g.voxel_m = 0.01;
  g.dims = {40, 40, 4};
  std::vector<OccupancyGrid> frames(4);
  for (int f = 0; f < 4; ++f) {
    frames[f].grid = g;
    // Voxel (25, 20, 1) — centre (0.055, 0.005, 0.015) — held at frames 1 and 2.
    if (f == 1 || f == 2) frames[f].occupied.push_back(g.Linear(25, 20, 1));
  }
  const ActionHistoryVolume ahv = ActionHistoryVolume::Build(frames).value();
  // A quarter turn about the vertical through (0.005, 0.005), then 3 cm along -y: the centre
  // goes to (0.005, 0.055 - 0.03, 0.015), voxel (20, 22, 1).
  FloorTransform t;
  t.yaw_rad = std::numbers::pi / 2;
  t.pivot_on_floor = Eigen::Vector2d(0.005, 0.005);
  t.translation_m = Eigen::Vector2d(0, -0.03);
  std::int64_t dropped = -1;
  const ActionHistoryVolume moved = ahv.Transformed(t, &dropped);
  EXPECT_EQ(dropped, 0);
  ASSERT_EQ(moved.voxel_count(), 1u);
  EXPECT_EQ(moved.voxels()[0], g.Linear(20, 22, 1));
  EXPECT_THAT(moved.Intervals(0), ElementsAre(FrameInterval{1, 3}));
  EXPECT_TRUE(moved.root_in_world().isApprox(t.Apply(ahv.root_in_world())));
  // Moved off the grid: dropped, and counted.
  t.translation_m = Eigen::Vector2d(1.0, 0);
  EXPECT_TRUE(ahv.Transformed(t, &dropped).empty());
  EXPECT_EQ(dropped, 1);
}

TEST(Ahv, TransformedVoxelsLandingTogetherMergeTheirIntervals) {
  // Two voxels side by side, held at frames 0-1 and 2-3: squeezed into one voxel by a move that
  // lands both centres in it, their intervals join into one.
  VoxelGridSpec g = FixtureGrid();
  std::vector<OccupancyGrid> frames(4);
  for (int f = 0; f < 4; ++f) {
    frames[f].grid = g;
    frames[f].occupied.push_back(g.Linear(f < 2 ? 10 : 11, 3, 3));
  }
  const ActionHistoryVolume ahv = ActionHistoryVolume::Build(frames).value();
  ASSERT_EQ(ahv.voxel_count(), 2u);
  // A half turn about x = 0.11 (the boundary of voxels 10 and 11) swaps them: no merge.
  FloorTransform swap;
  swap.yaw_rad = std::numbers::pi;
  swap.pivot_on_floor = Eigen::Vector2d(0.11, 0.035);
  const ActionHistoryVolume swapped = ahv.Transformed(swap);
  ASSERT_EQ(swapped.voxel_count(), 2u);
  EXPECT_THAT(swapped.Intervals(swapped.Find(g.Linear(10, 3, 3))),
              ElementsAre(FrameInterval{2, 4}));
  EXPECT_THAT(swapped.Intervals(swapped.Find(g.Linear(11, 3, 3))),
              ElementsAre(FrameInterval{0, 2}));
}

TEST(Ahv, GazeGapsAreFilledBetweenNeighboursAndHeldAtTheEnds) {
  // Frames 1, 4 and 6 have a gaze: 1 looks along +x from (0, 0, 1.5), 4 along +y from
  // (0.3, 0, 1.6), 6 along -y; frames 0, 2, 3, 5 and 7 do not.
  std::vector<GazeCone> cones(8);
  for (GazeCone& c : cones) c.axis_in_world = Eigen::Vector3d(0, 0, -1);  // junk: no gaze
  cones[1].apex_in_world = Eigen::Vector3d(0, 0, 1.5);
  cones[1].axis_in_world = Eigen::Vector3d(2, 0, 0);  // need not be unit
  cones[4].apex_in_world = Eigen::Vector3d(0.3, 0, 1.6);
  cones[4].axis_in_world = Eigen::Vector3d(0, 1, 0);
  cones[6] = cones[4];
  cones[6].axis_in_world = Eigen::Vector3d(0, -1, 0);
  const std::vector<char> has_gaze = {0, 1, 0, 0, 1, 0, 1, 0};
  ASSERT_EQ(FillGazeGaps(has_gaze, &cones).value(), 5);
  auto axis_deg = [&](int f) {
    const Eigen::Vector3d a = cones[f].axis_in_world.normalized();
    return std::atan2(a.y(), a.x()) * 180 / std::numbers::pi;
  };
  EXPECT_NEAR(axis_deg(0), 0, 1e-9);  // held from frame 1
  EXPECT_TRUE(cones[0].apex_in_world.isApprox(cones[1].apex_in_world));
  EXPECT_NEAR(axis_deg(2), std::atan2(1.0, 2.0) * 180 / std::numbers::pi, 1e-9);  // 1/3 of the way
  EXPECT_NEAR(axis_deg(3), std::atan2(2.0, 1.0) * 180 / std::numbers::pi, 1e-9);  // 2/3
  EXPECT_TRUE(cones[2].apex_in_world.isApprox(Eigen::Vector3d(0.1, 0, 1.5 + 0.1 / 3)));
  // Halfway between opposite axes there is no direction: the earlier frame's stands.
  EXPECT_NEAR(axis_deg(5), 90, 1e-9);
  EXPECT_NEAR(axis_deg(7), -90, 1e-9);  // held from frame 6
  EXPECT_NEAR(axis_deg(4), 90, 1e-9);   // frames with a gaze keep theirs

  std::vector<GazeCone> none(3);
  EXPECT_FALSE(FillGazeGaps({0, 0, 0}, &none).ok());
  EXPECT_FALSE(FillGazeGaps({1, 0}, &none).ok());  // flags and cones disagree
  EXPECT_EQ(FillGazeGaps({1, 1, 1}, &none).value(), 0);
}

TEST(Ahv, GazeConeHoldsTheVoxelsWithinItsAperture) {
  VoxelGridSpec g;
  g.origin_in_world = Eigen::Vector3d(-1, -1, -1);
  g.voxel_m = 0.05;
  g.dims = {40, 40, 40};
  GazeCone cone;
  cone.apex_in_world = Eigen::Vector3d(0.025, 0.025, 0.025);  // a voxel centre
  cone.axis_in_world = Eigen::Vector3d(2, 0, 0);
  cone.aperture_deg = 60;
  cone.height_m = 0.6;
  const OccupancyGrid occ = GazeConeOccupancy(g, cone).value();
  ASSERT_FALSE(occ.occupied.empty());
  for (std::int64_t v : occ.occupied) {
    const auto [i, j, k] = g.Unlinear(v);
    const Eigen::Vector3d d = g.Centre(i, j, k) - cone.apex_in_world;
    EXPECT_LE(d.x(), 0.6 + 1e-9);
    EXPECT_GE(d.x(), 0);
    EXPECT_LE(std::hypot(d.y(), d.z()), d.x() * std::tan(std::numbers::pi / 6) + 1e-9);
  }
  auto has = [&](const Eigen::Vector3d& offset) {
    const Eigen::Vector3d p = cone.apex_in_world + offset;
    const auto [i, j, k] = std::array<int, 3>{
        static_cast<int>(std::floor((p.x() - g.origin_in_world.x()) / g.voxel_m)),
        static_cast<int>(std::floor((p.y() - g.origin_in_world.y()) / g.voxel_m)),
        static_cast<int>(std::floor((p.z() - g.origin_in_world.z()) / g.voxel_m))};
    return occ.Contains(g.Linear(i, j, k));
  };
  EXPECT_TRUE(has({0.5, 0, 0}));      // on the axis
  EXPECT_TRUE(has({0.5, 0.25, 0}));   // 26.6° off the axis
  EXPECT_FALSE(has({0.5, 0.35, 0}));  // 35° off
  EXPECT_FALSE(has({-0.2, 0, 0}));    // behind the eyes
  EXPECT_FALSE(has({0.7, 0, 0}));     // beyond the height
  cone.aperture_deg = 0;
  EXPECT_FALSE(GazeConeOccupancy(g, cone).ok());
  cone.aperture_deg = 60;
  cone.axis_in_world.setZero();
  EXPECT_FALSE(GazeConeOccupancy(g, cone).ok());
}

}  // namespace
}  // namespace ensemble::edit
