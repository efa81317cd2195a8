// The edit spec (YAML): what an editor asks of `ensemble edit`. Two separately captured takes,
// the initial placement of B in A's world (the baseline), the key segments with their
// interaction and interest volumes, the placement search and the weights of the optimization.
//
//   takes:
//     A: {occupancy: A/truth/occupancy/A, gaze: A/truth/truth.json, meshes: A/truth/meshes/A}
//     B: {occupancy: B/truth/occupancy/B, gaze: B/truth/truth.json, meshes: B/truth/meshes/B}
//   baseline: {yaw_deg: 0, translation_m: [0, 0]}   # B's take into A's world, about B's origin
//   search:                                         # defaults for every key segment
//     distance_m: [0.4, 1.6, 0.04]                  # min, max, step
//     theta_a_deg: [-30, 30, 2]
//     theta_b_deg: [-30, 30, 2]
//     levels: 3
//   weights: {lambda: 1, delta: 0.5, alpha: 100, v_k_m_per_frame: 0.02,
//             r_k_rad_per_frame: 0.02, heading_step_deg: 1, prior: 0.1, gaze: 10,
//             contact_moment: 0.01, grip: 100}
//   key_segments:
//     - name: handshake
//       type: "0&0b"                 # or its alias (touch; contact is 0&0a), "0&+" when B acts
//       frames_A: [40, 62]           # first and last frame, inclusive, in take A
//       frames_B: [35, 60]
//       interest_A: {parts: [right_hand]}
//       interest_B: {parts: [right_hand]}
//       never_touch:                 # optional: pairs that must never share a voxel
//         - A: {parts_except: [right_hand, right_forearm, right_upper_arm]}
//           B: {parts_except: [right_hand, right_forearm, right_upper_arm]}
//       contact_frame_A: 51          # optional: the frame of each take where the parts first
//       contact_frame_B: 48          #   meet, inside frames_A/_B (ranks, not a constraint)
//       mutual_visibility: true
//       visible_A: {parts: [head]}   # optional: what of A B's gaze must hold (default the body)
//       visible_B: {parts: [head]}   # and of B A's
//       gaze_cone: {aperture_deg: 60, height_m: 5}   # optional, these by default
//       tolerances: {same_time_frames: 1, contact_voxels: 1, pairs: spatial,
//                    augmented_no_contact: false}
//       search: {...}                # optional: overrides the defaults above
//
// Paths are relative to the spec's directory. The frames between and around key segments are
// the transitional segments. Key segments are in order in both takes and do not overlap, but
// consecutive ones may share their boundary frame (an attack's last frame, where the blades
// meet, is the first of the after-attack). `name` is optional (unnamed: "key_segments[i]") and
// unique; `takes.X.actor` names the actor in truth.json (default: A for take A, B for take B);
// `baseline.pivot_m` is the point of B's take the yaw turns about (default [0, 0]); `search`
// fields a segment does not give come from the top-level `search` (itself defaulting to
// PlacementSpace's). Interest volumes: {parts: [...]}, {parts_except: [...]} or {} (the body).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "core/status.h"
#include "edit/ahv.h"
#include "edit/key_segment.h"
#include "edit/search.h"

namespace ensemble::edit {

// Where one take's editor inputs are.
struct TakeInputs {
  std::string occupancy_dir;  // per-frame occupancy, NNNNN.occ (frame index), labelled or not
  // Per-frame eye centres and gaze: the simulator's truth.json, or `ensemble gaze`'s gaze.json
  // (frames whose confidence is 0 take the nearest confident frame's gaze).
  std::string gaze_path;
  std::string meshes_dir;   // per-frame meshes NNNNN.ply; empty: no combined meshes
  std::string actor = "A";  // the actor's name in truth.json
};

// An inclusive range of a take's frames.
struct TakeFrames {
  int first = 0, last = 0;
  int Count() const { return last - first + 1; }
};

// An interest volume by part names, resolved against the take's part labels (truth.json's
// "part_labels") by the editor: `parts`, or every part but `parts_except`; neither: the body.
struct InterestByName {
  std::vector<std::string> parts;
  std::vector<std::string> parts_except;
  bool IsBody() const { return parts.empty() && parts_except.empty(); }
};

struct KeySegmentEdit {
  std::string name;
  TakeFrames frames_a, frames_b;
  // type, b_first, mutual visibility and tolerances; the interest and visible volumes are
  // resolved from the names below.
  KeySegmentSpec constraints;
  InterestByName interest_a, interest_b;
  InterestByName visible_a, visible_b;  // for mutual visibility; the body by default
  // The take frames at which the interest volumes first meet (-1: not given).
  int contact_frame_a = -1, contact_frame_b = -1;
  std::vector<std::pair<InterestByName, InterestByName>> never_touch;
  PlacementSpace search;
};

// Weights of the inter-key optimization (Eq. 26) and of path optimization (Eq. 29–37).
struct EditWeights {
  double lambda = 1.0;  // rotation against translation (Eq. 26, 29)
  double delta = 0.5;   // acceleration against speed (Eq. 29)
  double alpha = 100;   // steepness of the speed weights (Eq. 34–35), per m/frame or rad/frame
  double v_k_m_per_frame = 0.02;    // Eq. 34: speeds above it keep their acceleration only
  double r_k_rad_per_frame = 0.02;  // Eq. 35
  double heading_step_deg = 1;      // the pair headings the dynamic programme tries
  // Eq. 26 does not choose among a key segment's accepted samples when it has no neighbour.
  // Terms of ours do (edit/inter_key.h): the gaze misfit (per rad²: each actor's gaze against
  // the line to the other's eyes), the contact-moment misfit (per frame²: the parts first meet
  // away from contact_frame_A/_B), the grip misfit (per m²: for 0&0a, the parts' centroids
  // apart), and a pull towards the baseline's relative position (m⁻²).
  double prior = 0.1;
  double gaze = 10.0;
  double contact_moment = 0.01;
  double grip = 100.0;

  Status Validate() const;
};

struct EditSpec {
  std::string source;  // the spec's path, for messages
  TakeInputs take_a, take_b;
  FloorTransform baseline_b;                 // B's take into A's world: the initial placement
  std::vector<KeySegmentEdit> key_segments;  // in order, not overlapping in either take
  EditWeights weights;
};

// The interest volume of `names` against a take's part labels (truth.json's "part_labels": part
// name to label): `parts`, or every label but `parts_except`, or the body. An unknown name is an
// error that lists the known ones.
Result<InterestVolume> ResolveInterestByName(
    const InterestByName& names, const std::map<std::string, std::uint8_t>& part_labels);

// Reads and validates a spec (every mistake reported with its file:line), paths resolved
// against the spec's directory. Frame ranges are checked against the takes by the editor.
Result<EditSpec> ReadEditSpec(const std::string& path);
Result<EditSpec> ParseEditSpec(const std::string& yaml_text, const std::string& source_name,
                               const std::string& base_dir);

}  // namespace ensemble::edit
