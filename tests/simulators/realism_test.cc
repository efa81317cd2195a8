// The simulator is realistic enough for OpenCV's detectors (subsets of bench/sim/realism_bench).
#include "simulators/realism_checks.h"

#include <gtest/gtest.h>

namespace ensemble::sim {
namespace {

TEST(Realism, HaarFindsTheFacesThatFaceACamera) {
  for (const char* scenario : {"handshake", "chambara"}) {
    const auto r = EvaluateFaceDetection(scenario, /*frame_step=*/10, /*max_angle_deg=*/30,
                                         /*upsample=*/2, "");
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_GT(r->views, 60) << scenario;
    EXPECT_GE(r->detected, 0.9 * r->views) << scenario;
  }
}

TEST(Realism, ChArUcoCornersAreFoundWhereTheyAre) {
  const auto r = EvaluateCharucoDetection(/*frame_step=*/25, /*max_angle_deg=*/45,
                                          /*camera_count=*/16, /*refine=*/true);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_GT(r->views, 8);
  EXPECT_GE(r->corners_found, 0.9 * r->corners_expected);
  EXPECT_EQ(r->wrong_ids, 0);
  EXPECT_LE(r->median_error_px, 0.3);
  EXPECT_LT(r->mean_offset_px.norm(), 0.1);  // no bias
}

TEST(Realism, VisualHullOfTrueSilhouettesContainsTheTrueOccupancy) {
  const auto r =
      CheckHullContainsOccupancy("kungfu", /*frame=*/100, /*voxel_m=*/0.02, /*camera_count=*/16);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_GT(r->true_voxels, 10000);
  // Voxel centres within half a pixel of a silhouette's edge may round outside it; allowing the
  // one-pixel margin that rounding needs, no true voxel may be carved.
  EXPECT_EQ(r->carved_with_one_pixel_margin, 0);
  EXPECT_LT(r->carved_true_voxels, 0.02 * r->true_voxels);
}

}  // namespace
}  // namespace ensemble::sim
