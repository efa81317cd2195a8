// The edit spec (edit/spec.h) that matches two separately captured takes: what
// `ensemble sim render --actors separate --write-edit-spec` writes as DIR/edit.yaml beside
// DIR/A and DIR/B, so that `ensemble edit DIR/edit.yaml` composes them at the truth's key
// segments. Written as YAML text; the simulators do not depend on the editor.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/status.h"
#include "simulators/actor.h"
#include "simulators/scenario.h"
#include "simulators/studio_sim.h"

namespace ensemble::sim {

// The spec's initial placement of B's take in A's world (its `baseline`): a turn about B's take
// origin, then a floor translation. Identity by default: each take as captured.
struct EditSpecBaseline {
  double yaw_deg = 0;
  Eigen::Vector2d translation_m = Eigen::Vector2d::Zero();
};

// The parts that may touch the other actor when `part` interacts: a hand with its forearm and
// upper arm, the sword with the right arm that holds it, any other part alone. The spec's
// never-touch pair is every other part of each actor.
std::vector<BodyPart> InteractingArm(BodyPart part);

// The spec's text for `plans` (PlanTakes with ActorsMode::kSeparate: takes "A" and "B"), paths
// relative to the directory that holds A/ and B/: one key segment per scenario key segment, at
// the take frames truth.json gives (lround(TakeTime(frame / fps) * fps), inclusive). Fails on
// other plans, and when a key segment ends beyond its take's frames (a take cut by --frames).
Result<std::string> EditSpecYaml(const Scenario& scenario, const std::vector<TakePlan>& plans,
                                 const EditSpecBaseline& baseline = {});

// The baseline that puts B's take where the truth has it in A's (W_A W_B⁻¹ on the floor), then
// turned by `off_yaw_deg` about the scenario's origin (the middle of the action) and shifted by
// `off_m`: an editor's guess that far from the truth. Plans as for EditSpecYaml.
EditSpecBaseline TrueEditSpecBaseline(const std::vector<TakePlan>& plans, double off_yaw_deg = 0,
                                      const Eigen::Vector2d& off_m = Eigen::Vector2d::Zero());

// Writes EditSpecYaml to `dir`/edit.yaml (`dir` must exist); returns the path written.
Result<std::string> WriteEditSpec(const Scenario& scenario, const std::vector<TakePlan>& plans,
                                  const std::string& dir, const EditSpecBaseline& baseline = {});

}  // namespace ensemble::sim
