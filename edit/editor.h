// The editor end to end (Section 4): two separately captured takes and an edit spec in, one
// synchronized interaction out.
//
//   1. Load each take's per-frame occupancy and gaze; per frame, the actor's pose on the floor
//      (body root, gaze facing). B's take is put in A's world by the spec's baseline.
//   2. Segments: the key segments of the spec and the transitional segments around them, each
//      pair aligned to a common length (Eq. 22–23); their concatenation is the output's frames.
//   3. Per key segment, the editor's constraints searched coarse to fine (Section 4.1.3).
//   4. One accepted placement per key segment by dynamic programming (Eq. 26–28).
//   5. Transitional segments by path optimization (Eq. 29–37); the head and tail, with one
//      neighbour only, keep their neighbour's transform (Eq. 29's optimum there).
//   6. Per output frame and actor, the floor transform from its take to the combined world.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/status.h"
#include "edit/ahv.h"
#include "edit/metrics.h"
#include "edit/placement.h"
#include "edit/spec.h"

namespace ensemble::edit {

struct EditOptions {
  int threads = 2;
  // Also run the exhaustive search per key segment, for the coarse-to-fine test ratio.
  bool exhaustive_too = false;
  // Only test the baseline's placement of every key segment (KeySegmentOutcome's baseline
  // fields): no search, no output frames.
  bool baseline_only = false;
  // (stage, done, total), now and then.
  std::function<void(const std::string&, int, int)> progress;
};

struct KeySegmentOutcome {
  std::string name, type;
  int first_output_frame = 0, last_output_frame = 0;  // inclusive
  std::int64_t accepted_samples = 0, tests_run = 0;
  std::int64_t exhaustive_tests = 0, exhaustive_accepted = 0;  // when asked
  bool exhaustive_same = true;  // coarse to fine accepted what the exhaustive search did
  RelativePlacement baseline, chosen;
  bool baseline_satisfied = false;
  std::string baseline_failed;  // what the baseline violates
  // Re-tested at the output's placement (the transforms applied), not taken from the search.
  bool constraints_satisfied = false;
  std::string failed;
};

// One output frame of one actor.
struct ActorFrame {
  int take_frame = 0;
  FloorPose baseline, edited;      // in the combined world
  FloorTransform world_from_take;  // edited: moves the take's data into the combined world
};

struct EditResult {
  std::vector<KeySegmentOutcome> key_segments;
  std::vector<ActorFrame> a, b;  // one per output frame
  DynamicsMetrics metrics_a, metrics_b;
  double seconds_load = 0, seconds_search = 0, seconds_optimize = 0;
  std::int64_t tests_run = 0;
  // Frames of each take whose gaze had confidence 0 (`ensemble gaze` output) and that took a
  // cone interpolated between their neighbours' instead (FillGazeGaps).
  int gaze_frames_held_a = 0, gaze_frames_held_b = 0;
};

// Runs the edit. Fails with the segment and the reason for a frame range outside its take, an
// interest volume that keeps no voxel, missing inputs, or a key segment with no placement that
// satisfies its constraints (naming the constraint that failed at the baseline's placement).
Result<EditResult> RunEdit(const EditSpec& spec, const EditOptions& options = {});

// Writes DIR/transforms.json, DIR/metrics.json, DIR/meshes/NNNNN.ply (the combined meshes, when
// the spec names meshes), DIR/frames/NNNNN.png (rendered every `render_every` frames) and
// DIR/report.html.
struct EditOutputOptions {
  int render_every = 50;
  bool write_meshes = true;
};
Status WriteEditOutputs(const EditSpec& spec, const EditResult& result, const std::string& out_dir,
                        const EditOutputOptions& options = {});

}  // namespace ensemble::edit
