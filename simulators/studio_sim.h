// The simulated studio end to end: a scenario performed in front of the rig, rendered into a
// take in the project's take format, with the truth of every stage written beside it.
//
//   DIR/take.json, DIR/calibration.yaml, DIR/cameras/*.frames   the take (core/take.h)
//   DIR/truth/truth.json            scenario, actors, offsets, key segments, per-frame roots,
//                                   facing, head, eye centres and gaze per eye
//   DIR/truth/calibration.yaml      the true calibration
//   DIR/truth/color_response.json   each camera's true colour response
//   DIR/truth/silhouettes/camN/F.png   per-pixel labels (0 background, owner*32 + part)
//   DIR/truth/occupancy/ACTOR/F.occ    occupancy with part labels (core/occupancy.h)
//   DIR/truth/meshes/ACTOR/F.ply       a labelled triangle mesh per actor
// With --actors separate, DIR/A and DIR/B are two such takes, each actor alone, each with its
// own spatial offset and temporal warp (in truth.json).
#pragma once

#include <array>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/occupancy.h"
#include "simulators/renderer.h"
#include "simulators/scenario.h"
#include "simulators/studio_rig.h"

namespace ensemble::sim {

enum class ActorsMode { kBoth, kA, kB, kSeparate };
std::optional<ActorsMode> ActorsModeFromName(std::string_view name);

// Where and when a separately captured actor performed, against the joint scenario.
struct CaptureOffset {
  double rotation_rad = 0;  // about the world Z axis through the origin
  Eigen::Vector2d translation_m = Eigen::Vector2d::Zero();
  double offset_s = 0;  // the drawn time offset (−1..1 s)
  double speed = 1;     // scenario seconds per take second (1 ± stretch)
  double lead_s = 0;    // the action starts this far into the take (separate takes: 1 + offset_s)

  double ScenarioTime(double take_time_s) const { return (take_time_s - lead_s) * speed; }
  double TakeTime(double scenario_time_s) const { return scenario_time_s / speed + lead_s; }
  Rigid3d world_from_scenario() const;
  bool IsIdentity() const;
};

// One take to render.
struct TakePlan {
  std::string name;         // "both", "A" or "B"
  std::vector<int> actors;  // which actors appear (0 = A, 1 = B)
  std::array<CaptureOffset, 2> offsets;
  int frame_count = 0;
  int frame_step = 1;  // take frame i is the full-rate take's frame i × frame_step
};

struct SimOptions {
  std::string scenario = "handshake";
  ActorsMode actors = ActorsMode::kBoth;
  int frames = 0;  // 0: the scenario's length (separate takes: plus lead and tail)
  // Every frame_step-th frame only, at fps / frame_step: a lighter take of the same board path or
  // performance (e.g. spread-out frames for the gaze); its frame i is the full-rate take's
  // frame i × frame_step, whose offsets it shares.
  int frame_step = 1;
  RingRigOptions rig;
  PixelFormat pixel_format = PixelFormat::kBayerGR8;
  LookOptions look;
  bool color_variation = false;  // per-camera gain, gamma, channel mix and vignetting
  double voxel_m = 0.01;         // the truth occupancy's voxel size
  bool write_silhouettes = true;
  bool write_occupancy = true;
  bool write_meshes = true;
  std::uint32_t seed = 1;
  int threads = 0;  // 0: one per core
  // Offsets of separately captured takes given by the user (A, B); drawn from the seed if absent.
  std::array<std::optional<CaptureOffset>, 2> given_offsets;

  Status Validate() const;
};

// A light take of the colorchart scene for colour-calibration tests and benches: `cameras` on
// the ring with the per-camera responses of `seed`, at half the studio's resolution with half
// its field of view, centred on the chart's height (the chart is as many pixels wide as in the
// full studio, at a quarter of the cost); no silhouettes, occupancy or meshes.
SimOptions ColorChartTakeOptions(int cameras, std::uint32_t seed);

// Draws the takes of a run: one joint take, one single actor, or two separate takes whose
// offsets come from `seed` (translation up to ±1.5 m per axis while the actor stays within
// 1.7 m of the centre, any rotation, time offset ±1 s, stretch ±15 %).
std::vector<TakePlan> PlanTakes(const Scenario& scenario, const SimOptions& options);

// The scene of take frame `frame`.
struct SceneFrame {
  std::vector<Primitive> primitives;
  std::vector<int> actor_ids;  // parallel to `actors`
  std::vector<PosedActor> actors;
  std::vector<double> scenario_time_s;  // per actor
  std::optional<BoardPose> board;
};
SceneFrame SampleScene(const Scenario& scenario, const TakePlan& plan, int frame);

// The board primitive of board scenes (texture 0: ChArUco, 1: colour chart).
Primitive BoardPrimitive(SceneKind kind, const BoardPose& pose);
// The textures a render needs (face photo, ChArUco, chart).
Result<std::shared_ptr<const Textures>> LoadTextures();

std::vector<ColorResponse> DrawColorResponses(int camera_count, std::uint32_t seed, bool vary);

// Voxels whose centres lie inside a part of owner `owner`, labelled by part.
OccupancyGrid ComputeOccupancy(const std::vector<Primitive>& primitives, std::uint8_t owner,
                               const VoxelGridSpec& grid);
// The studio's truth grid: 4 × 4 m of floor, 2.2 m high, at `voxel_m`.
VoxelGridSpec StudioGrid(double voxel_m);

TriangleMesh ActorMesh(const PosedActor& actor);

struct RenderSummary {
  std::vector<std::string> take_dirs;
  std::int64_t frames_written = 0;
  double seconds = 0;
};

// Renders every take of `options` under `out_dir`. `progress(done, total)` is called per frame.
Result<RenderSummary> RenderTakes(const SimOptions& options, const std::string& out_dir,
                                  const std::function<void(std::int64_t, std::int64_t)>& progress);

}  // namespace ensemble::sim
