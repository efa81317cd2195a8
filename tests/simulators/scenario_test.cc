// The choreographies' truth: the parts a key segment names really touch, when the segment says.
#include "simulators/scenario.h"

#include <gtest/gtest.h>

#include "simulators/studio_sim.h"

namespace ensemble::sim {
namespace {

// Whether two parts touch, and how much they overlap, on a 2 mm voxel grid around them.
struct Contact {
  bool touching = false;   // a voxel of one is within one voxel of a voxel of the other
  double overlap_cm3 = 0;  // the volume inside both
};

Contact Between(const Primitive& a, const Primitive& b) {
  Eigen::Vector3d lo_a, hi_a, lo_b, hi_b;
  WorldBounds(a, &lo_a, &hi_a);
  WorldBounds(b, &lo_b, &hi_b);
  const Eigen::Vector3d lo = lo_a.cwiseMax(lo_b).array() - 0.01,
                        hi = hi_a.cwiseMin(hi_b).array() + 0.01;
  Contact contact;
  if ((hi.array() <= lo.array()).any()) return contact;
  const VoxelGridSpec grid = VoxelGridSpec::Covering(lo, hi, 0.002);
  std::vector<std::uint8_t> in(static_cast<std::size_t>(grid.VoxelCount()), 0);
  for (int k = 0; k < grid.dims[2]; ++k)
    for (int j = 0; j < grid.dims[1]; ++j)
      for (int i = 0; i < grid.dims[0]; ++i) {
        const Eigen::Vector3d c = grid.Centre(i, j, k);
        in[grid.Linear(i, j, k)] = (Contains(a, c) ? 1 : 0) | (Contains(b, c) ? 2 : 0);
      }
  for (int k = 1; k + 1 < grid.dims[2]; ++k)
    for (int j = 1; j + 1 < grid.dims[1]; ++j)
      for (int i = 1; i + 1 < grid.dims[0]; ++i) {
        const std::uint8_t v = in[grid.Linear(i, j, k)];
        if (v == 3) contact.overlap_cm3 += 0.008;  // (0.2 cm)³
        if (v & 1) {
          for (int d = 0; d < 27 && !contact.touching; ++d) {
            contact.touching =
                in[grid.Linear(i + d % 3 - 1, j + (d / 3) % 3 - 1, k + d / 9 - 1)] & 2;
          }
        }
      }
  return contact;
}

const Primitive* Find(const PosedActor& actor, BodyPart part) {
  for (const auto& p : actor.parts) {
    if (p.part == static_cast<std::uint8_t>(part)) return &p;
  }
  return nullptr;
}

TEST(Scenarios, EveryListedScenarioIsWellFormed) {
  EXPECT_EQ(ScenarioNames(), "handshake, highfive, chambara, kungfu, charuco, colorchart, empty");
  for (const auto& s : AllScenarios()) {
    if (s.kind != SceneKind::kInteraction) continue;
    EXPECT_GE(s.frame_count, 250) << s.name;
    EXPECT_FALSE(s.key_segments.empty()) << s.name;
    for (const auto& k : s.key_segments) {
      EXPECT_LE(0, k.start_frame);
      EXPECT_LT(k.start_frame, k.end_frame);
      EXPECT_LT(k.end_frame, s.frame_count);
    }
  }
}

TEST(Scenarios, KeySegmentPartsTouchAtContactAndNotDeeply) {
  for (const auto& s : AllScenarios()) {
    if (s.kind != SceneKind::kInteraction) continue;
    TakePlan plan;
    plan.actors = {0, 1};
    plan.frame_count = s.frame_count;
    for (const KeySegment& k : s.key_segments) {
      std::vector<int> frames;
      if (k.type == "0&0a") {
        for (int f = k.start_frame; f <= k.end_frame; f += 10) frames.push_back(f);
      } else {
        frames.push_back(k.contact_frame);
      }
      for (int f : frames) {
        const SceneFrame scene = SampleScene(s, plan, f);
        const Primitive* a = Find(scene.actors[0], k.part_a);
        const Primitive* b = Find(scene.actors[1], k.part_b);
        ASSERT_TRUE(a && b) << s.name;
        const Contact contact = Between(*a, *b);
        EXPECT_TRUE(contact.touching) << s.name << " frame " << f << " " << k.type;
        EXPECT_LE(contact.overlap_cm3, 30.0) << s.name << " frame " << f << " " << k.type;
      }
    }
  }
}

TEST(Scenarios, ActorsDoNotTouchBeforeTheInteraction) {
  for (const auto& s : AllScenarios()) {
    if (s.kind != SceneKind::kInteraction) continue;
    TakePlan plan;
    plan.actors = {0, 1};
    const SceneFrame scene = SampleScene(s, plan, 25);
    const VoxelGridSpec grid = StudioGrid(0.02);
    const OccupancyGrid a = ComputeOccupancy(scene.primitives, 0, grid);
    const OccupancyGrid b = ComputeOccupancy(scene.primitives, 1, grid);
    EXPECT_GT(a.occupied.size(), 3000u);
    EXPECT_EQ(a.IntersectionCount(b), 0) << s.name;
  }
}

TEST(Scenarios, ActorsStandOnTheFloorAndFaceEachOther) {
  const Scenario& s = *FindScenario("handshake");
  for (double t : {0.0, 2.0, 5.0, 9.9}) {
    for (int actor : {0, 1}) {
      const PosedActor posed = PoseActor(s.pose(actor, t), s.appearance[actor], actor);
      double lowest = 1e9;
      for (const auto& p : posed.parts) {
        Eigen::Vector3d lo, hi;
        WorldBounds(p, &lo, &hi);
        lowest = std::min(lowest, lo.z());
      }
      EXPECT_NEAR(lowest, 0.0, 0.02) << "actor " << actor << " t " << t;
      EXPECT_GT(posed.head_centre_in_world.z(), 1.55);
    }
  }
}

}  // namespace
}  // namespace ensemble::sim
