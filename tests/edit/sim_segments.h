// Key segments of the simulator's scenarios captured separately (truth occupancy and gaze,
// computed in memory, no rendering), for the editor's tests and benchmarks.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <set>
#include <string>
#include <vector>

#include "edit/key_segment.h"
#include "edit/placement.h"
#include "simulators/edit_spec_writer.h"
#include "simulators/studio_sim.h"

namespace ensemble::edit::testing {

// The part's arm (a hand and its forearm and upper arm; the sword and the arm holding it), or
// the part alone: the simulator's rule (sim::InteractingArm), as labels.
inline std::set<std::uint8_t> ArmOf(sim::BodyPart part) {
  std::set<std::uint8_t> out;
  for (sim::BodyPart p : sim::InteractingArm(part)) out.insert(static_cast<std::uint8_t>(p));
  return out;
}
inline std::set<std::uint8_t> AllBut(const std::set<std::uint8_t>& excluded) {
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

// Key segment `index` of `scenario`, captured separately (seed 1's offsets), at `voxel_m`.
inline SeparateSegment Capture(const std::string& scenario_name, std::size_t index,
                               double voxel_m = 0.02) {
  const sim::Scenario& scenario = *sim::FindScenario(scenario_name);
  sim::SimOptions options;
  options.scenario = scenario_name;
  options.actors = sim::ActorsMode::kSeparate;
  options.seed = 1;
  const std::vector<sim::TakePlan> plans = sim::PlanTakes(scenario, options);
  ENSEMBLE_CHECK(plans.size() == 2, "separate capture plans two takes");
  const sim::KeySegment& key = scenario.key_segments.at(index);
  const VoxelGridSpec grid = sim::StudioGrid(voxel_m);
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
  // As the simulator's edit spec asks (simulators/edit_spec_writer.cc): each sees the other's
  // head in a 20° cone.
  s.spec.visible_a.part_labels = {static_cast<std::uint8_t>(sim::BodyPart::kHead)};
  s.spec.visible_b = s.spec.visible_a;
  s.spec.cone_aperture_deg = 20;
  // World from A's take, then B's take from the world: W_A W_B⁻¹ is a turn about B's
  // translation followed by the move from it to A's.
  const sim::CaptureOffset& oa = plans[0].offsets[0];
  const sim::CaptureOffset& ob = plans[1].offsets[1];
  s.b_true.yaw_rad = oa.rotation_rad - ob.rotation_rad;
  s.b_true.pivot_on_floor = ob.translation_m;
  s.b_true.translation_m = oa.translation_m - ob.translation_m;
  return s;
}

inline RelativePlacement TruePlacement(const KeySegmentConstraints& k,
                                       const FloorTransform& b_true) {
  const FloorPose& b = k.pose_b();
  const Eigen::Vector3d root = b_true.Apply(Eigen::Vector3d(b.root_m.x(), b.root_m.y(), 0));
  return PlacementOf(k.pose_a(), {root.head<2>(), b.facing_rad + b_true.yaw_rad});
}

}  // namespace ensemble::edit::testing
