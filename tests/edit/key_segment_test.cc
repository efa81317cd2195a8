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
#include "simulators/studio_sim.h"

namespace ensemble::edit {
namespace {

using ::testing::HasSubstr;

// The part's arm (a hand and its forearm and upper arm), or the part alone.
std::set<std::uint8_t> ArmOf(sim::BodyPart part) {
  using sim::BodyPart;
  auto labels = [](std::initializer_list<BodyPart> parts) {
    std::set<std::uint8_t> out;
    for (BodyPart p : parts) out.insert(static_cast<std::uint8_t>(p));
    return out;
  };
  switch (part) {
    case BodyPart::kRightHand:
      return labels({BodyPart::kRightHand, BodyPart::kRightForearm, BodyPart::kRightUpperArm});
    case BodyPart::kLeftHand:
      return labels({BodyPart::kLeftHand, BodyPart::kLeftForearm, BodyPart::kLeftUpperArm});
    case BodyPart::kSword:  // held in the right hand
      return labels({BodyPart::kSword, BodyPart::kRightHand, BodyPart::kRightForearm,
                     BodyPart::kRightUpperArm});
    default: return labels({part});
  }
}
std::set<std::uint8_t> AllBut(const std::set<std::uint8_t>& excluded) {
  std::set<std::uint8_t> out;
  for (int p = 1; p < sim::kBodyPartCount; ++p) {
    if (!excluded.contains(static_cast<std::uint8_t>(p))) out.insert(static_cast<std::uint8_t>(p));
  }
  return out;
}

struct SeparateSegment {
  ActorSegment a, b;
  KeySegmentSpec spec;
  FloorTransform b_true;  // moves B's take into A's
};

// Key segment `index` of `scenario`, captured separately (seed 1's offsets), at 2 cm voxels.
SeparateSegment Capture(const std::string& scenario_name, std::size_t index) {
  const sim::Scenario& scenario = *sim::FindScenario(scenario_name);
  sim::SimOptions options;
  options.scenario = scenario_name;
  options.actors = sim::ActorsMode::kSeparate;
  options.seed = 1;
  const std::vector<sim::TakePlan> plans = sim::PlanTakes(scenario, options);
  EXPECT_EQ(plans.size(), 2u);
  const sim::KeySegment& key = scenario.key_segments.at(index);
  const VoxelGridSpec grid = sim::StudioGrid(0.02);
  std::array<std::vector<int>, 2> take_frames;
  for (int actor = 0; actor < 2; ++actor) {
    const sim::CaptureOffset& o = plans[actor].offsets[actor];
    auto take_frame = [&](int f) {
      return static_cast<int>(std::lround(o.TakeTime(f / scenario.fps) * scenario.fps));
    };
    for (int f = take_frame(key.start_frame); f <= take_frame(key.end_frame); ++f) {
      take_frames[actor].push_back(f);
    }
  }
  const AlignedSegments aligned = AlignSegments(static_cast<int>(take_frames[0].size()),
                                                static_cast<int>(take_frames[1].size()))
                                      .value();
  SeparateSegment s;
  for (int actor = 0; actor < 2; ++actor) {
    ActorSegment& seg = actor == 0 ? s.a : s.b;
    for (int m : actor == 0 ? aligned.frames_a : aligned.frames_b) {
      const sim::SceneFrame scene = sim::SampleScene(scenario, plans[actor], take_frames[actor][m]);
      seg.occupancy.push_back(
          sim::ComputeOccupancy(scene.primitives, static_cast<std::uint8_t>(actor), grid));
      const sim::PosedActor& p = scene.actors.at(0);
      GazeCone cone;
      cone.apex_in_world = 0.5 * (p.eye_centre_in_world[0] + p.eye_centre_in_world[1]);
      cone.axis_in_world = p.gaze_in_world[0] + p.gaze_in_world[1];
      seg.gaze.push_back(cone);
    }
  }
  const InteractionRoles roles = ParseInteraction(key.type).value();
  s.spec.type = roles.type;
  s.spec.b_first = roles.b_first;
  if (s.spec.type != InteractionType::kContactThroughout &&
      s.spec.type != InteractionType::kContactAtSomeMoment) {
    // The blades cross the space the other swept a moment before (kSpatial fails there), and
    // strikes ease in to a stop on their target: the parts are within a voxel (2 cm) for the
    // last 4-5 frames of a segment (0.2 s; measured on chambara's second exchange, 4 fail).
    s.spec.tolerances.pairs = ContactPairs::kSimultaneous;
    s.spec.tolerances.same_time_frames = 5;
  }
  s.spec.interest_a.part_labels = {static_cast<std::uint8_t>(key.part_a)};
  s.spec.interest_b.part_labels = {static_cast<std::uint8_t>(key.part_b)};
  InterestVolume rest_a, rest_b;
  rest_a.part_labels = AllBut(ArmOf(key.part_a));
  rest_b.part_labels = AllBut(ArmOf(key.part_b));
  s.spec.never_touch.emplace_back(rest_a, rest_b);
  // World from A's take, then B's take from the world: W_A W_B⁻¹ is a turn about B's
  // translation followed by the move from it to A's.
  const sim::CaptureOffset& oa = plans[0].offsets[0];
  const sim::CaptureOffset& ob = plans[1].offsets[1];
  s.b_true.yaw_rad = oa.rotation_rad - ob.rotation_rad;
  s.b_true.pivot_on_floor = ob.translation_m;
  s.b_true.translation_m = oa.translation_m - ob.translation_m;
  return s;
}

RelativePlacement TruePlacement(const KeySegmentConstraints& k, const FloorTransform& b_true) {
  const FloorPose& b = k.pose_b();
  const Eigen::Vector3d root = b_true.Apply(Eigen::Vector3d(b.root_m.x(), b.root_m.y(), 0));
  return PlacementOf(k.pose_a(), {root.head<2>(), b.facing_rad + b_true.yaw_rad});
}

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
}

INSTANTIATE_TEST_SUITE_P(Scenarios, SeparateTakes,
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
