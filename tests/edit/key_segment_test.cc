// The key-segment constraints on the simulator's separately captured actors (truth occupancy
// and gaze, computed in memory): at the true relative placement every constraint holds; moved
// away from it, the constraint that breaks is named.
#include "edit/key_segment.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "edit/search.h"
#include "tests/edit/sim_segments.h"

namespace ensemble::edit {
namespace {

using ::testing::HasSubstr;

using testing::Capture;
using testing::SeparateSegment;
using testing::TruePlacement;

class SeparateTakes : public ::testing::TestWithParam<std::pair<const char*, int>> {};

TEST_P(SeparateTakes, TheTruePlacementSatisfiesEveryConstraintAndAFarOneDoesNot) {
  const auto [scenario, index] = GetParam();
  const SeparateSegment s = Capture(scenario, static_cast<std::size_t>(index));
  const KeySegmentConstraints k = KeySegmentConstraints::Create(s.a, s.b, s.spec).value();
  const RelativePlacement truth = TruePlacement(k, s.b_true);
  std::printf("%s segment %d (%s, %d frames): true placement L %.3f m, θA %.1f°, θB %.1f°\n",
              scenario, index, std::string(InteractionTypeName(s.spec.type)).c_str(),
              k.duration_frames(), truth.distance_m, truth.theta_a_rad * 180 / M_PI,
              truth.theta_b_rad * 180 / M_PI);
  const PlacementVerdict at_truth = k.Test(truth);
  EXPECT_TRUE(at_truth.satisfied) << at_truth.failed;

  RelativePlacement far = truth;
  far.distance_m += 0.5;  // the parts no longer meet
  const PlacementVerdict apart = k.Test(far);
  EXPECT_FALSE(apart.satisfied);
  EXPECT_THAT(apart.failed, HasSubstr("body-action type"));

  RelativePlacement turned = truth;
  turned.theta_a_rad += 1.6;  // B beside A, out of A's sight
  const PlacementVerdict unseen = k.Test(turned);
  EXPECT_FALSE(unseen.satisfied);

  // The actors look each other in the face, so the gaze misfit vanishes at the truth. Turning B
  // by 0.1 rad about its root turns its gaze 0.1 rad, and its eyes, ahead of the root, move
  // the other way across A's: 0.01 rad² and more (0.019 on the handshake).
  EXPECT_LT(k.GazeMisfit(truth), 1e-4);
  RelativePlacement looks_away = truth;
  looks_away.theta_b_rad += 0.1;
  EXPECT_GT(k.GazeMisfit(looks_away), 0.009);
  EXPECT_LT(k.GazeMisfit(looks_away), 0.04);
}

INSTANTIATE_TEST_SUITE_P(EveryKeySegment, SeparateTakes,
                         ::testing::Values(std::pair{"handshake", 0}, std::pair{"highfive", 0},
                                           std::pair{"chambara", 0}, std::pair{"chambara", 1},
                                           std::pair{"chambara", 2}, std::pair{"chambara", 3},
                                           std::pair{"kungfu", 0}, std::pair{"kungfu", 1},
                                           std::pair{"kungfu", 2}, std::pair{"kungfu", 3}),
                         [](const auto& param_info) {
                           return std::string(param_info.param.first) + "_" +
                                  std::to_string(param_info.param.second);
                         });

// Around the true placement of the handshake, coarse to fine accepts what the exhaustive search
// accepts, with the sample nearest the truth among them, in far fewer tests.
TEST(KeySegment, CoarseToFineMatchesTheExhaustiveSearchAndKeepsTheTruth) {
  const SeparateSegment s = Capture("handshake", 0);
  const KeySegmentConstraints k = KeySegmentConstraints::Create(s.a, s.b, s.spec).value();
  const RelativePlacement truth = TruePlacement(k, s.b_true);
  PlacementSpace space;
  // 9 × 9 × 9 samples (the full-size search, 30 000 samples, takes minutes: bench/ material).
  space.distance_m = {truth.distance_m - 0.32, truth.distance_m + 0.32, 0.08};
  space.theta_a_rad = {truth.theta_a_rad - 0.48, truth.theta_a_rad + 0.48, 0.12};
  space.theta_b_rad = {truth.theta_b_rad - 0.48, truth.theta_b_rad + 0.48, 0.12};
  space.levels = 2;
  auto test = [&](const RelativePlacement& p) { return k.Test(p).satisfied; };
  const SearchResult fast = SearchCoarseToFine(space, test);
  const SearchResult all = SearchExhaustive(space, test);
  std::printf(
      "handshake: %zu of %lld placements accepted; coarse to fine %lld tests (%.1f x fewer)\n",
      all.accepted.size(), static_cast<long long>(all.tests_run),
      static_cast<long long>(fast.tests_run), double(all.tests_run) / fast.tests_run);
  EXPECT_EQ(fast.accepted, all.accepted);
  EXPECT_LT(fast.tests_run, all.tests_run);
  EXPECT_LT(all.accepted.size(), all.tests_run / 2);  // the constraints do reject
  const std::array<int, 3> nearest{4, 4, 4};          // the truth is the centre of the space
  EXPECT_TRUE(std::binary_search(all.accepted.begin(), all.accepted.end(), nearest));
}

// At the truth the high five's hands first share a voxel within a frame of the scripted moment
// of contact (frame 12 of the segment; within a voxel of each other they are 4 frames sooner);
// 12 cm closer, which the constraints accept as well, they meet 5 frames early.
TEST(KeySegment, TheContactMomentMisfitIsLeastAtTheTruth) {
  SeparateSegment s = Capture("highfive", 0);
  const sim::KeySegment& key = sim::FindScenario("highfive")->key_segments[0];
  s.spec.contact_frames = {key.contact_frame - key.start_frame};
  const KeySegmentConstraints k = KeySegmentConstraints::Create(s.a, s.b, s.spec).value();
  const RelativePlacement truth = TruePlacement(k, s.b_true);
  RelativePlacement closer = truth;
  closer.distance_m -= 0.12;
  ASSERT_TRUE(k.Test(closer).satisfied) << k.Test(closer).failed;
  std::printf("contact-moment misfit: truth %.1f, 12 cm closer %.1f frames²\n",
              k.ContactMomentMisfit(truth), k.ContactMomentMisfit(closer));
  EXPECT_LE(k.ContactMomentMisfit(truth), 4.0);   // within 2 frames
  EXPECT_GE(k.ContactMomentMisfit(closer), 9.0);  // 3 frames early or more
  s.spec.contact_frames = {static_cast<int>(s.a.occupancy.size())};
  EXPECT_FALSE(KeySegmentConstraints::Create(s.a, s.b, s.spec).ok());
}

// The handshake's hands touch from 4 cm closer than the truth to 12 cm farther (they slide along
// each other): the grip misfit is least within a centimetre or two of the truth, and it is 0 for
// a type whose parts are not held throughout.
TEST(KeySegment, TheGripMisfitIsLeastNearTheTruth) {
  const SeparateSegment s = Capture("handshake", 0);
  const KeySegmentConstraints k = KeySegmentConstraints::Create(s.a, s.b, s.spec).value();
  const RelativePlacement truth = TruePlacement(k, s.b_true);
  double least = 1e9, least_at_cm = 0;
  for (int cm = -4; cm <= 12; ++cm) {
    RelativePlacement p = truth;
    p.distance_m += cm * 0.01;
    ASSERT_TRUE(k.Test(p).satisfied) << cm << " cm: " << k.Test(p).failed;
    if (k.GripMisfit(p) < least) {
      least = k.GripMisfit(p);
      least_at_cm = cm;
    }
  }
  RelativePlacement far = truth;
  far.distance_m += 0.12;
  std::printf("grip misfit: truth %.5f, least %.5f m² at %+.0f cm, 12 cm farther %.5f m²\n",
              k.GripMisfit(truth), least, least_at_cm, k.GripMisfit(far));
  EXPECT_LE(std::abs(least_at_cm), 2.0);
  EXPECT_GE(k.GripMisfit(far), 4 * k.GripMisfit(truth));
  const SeparateSegment high_five = Capture("highfive", 0);
  const KeySegmentConstraints h =
      KeySegmentConstraints::Create(high_five.a, high_five.b, high_five.spec).value();
  EXPECT_EQ(h.GripMisfit(TruePlacement(h, high_five.b_true)), 0.0);
}

TEST(KeySegment, BadSegmentsAreRefusedWithTheReason) {
  SeparateSegment s = Capture("highfive", 0);
  KeySegmentSpec spec = s.spec;
  spec.interest_a.part_labels = {static_cast<std::uint8_t>(sim::BodyPart::kSword)};  // no sword
  const auto empty = KeySegmentConstraints::Create(s.a, s.b, spec);
  ASSERT_FALSE(empty.ok());
  EXPECT_THAT(empty.status().message(), HasSubstr("A's interest volume is empty"));
  ActorSegment shorter = s.b;
  shorter.occupancy.pop_back();
  shorter.gaze.pop_back();
  EXPECT_THAT(KeySegmentConstraints::Create(s.a, shorter, s.spec).status().message(),
              HasSubstr("align them"));
  ActorSegment blind = s.b;
  blind.gaze.clear();
  EXPECT_THAT(KeySegmentConstraints::Create(s.a, blind, s.spec).status().message(),
              HasSubstr("gazing cone"));
}

}  // namespace
}  // namespace ensemble::edit
