// What `ensemble gaze` (apps/cmd_gaze.cc, offline) and the live gaze job of `ensemble
// reconstruct worker --job gaze` (apps/cmd_reconstruct_worker.cc) share: a recorded take's
// frames observed for gaze, the per-actor calibration from its straight-ahead frames (reference
// faces, eye anchors registered on them, eyeballs), and gaze.json's per-actor schema.
//
//   straight-ahead frames ──ObserveTakeFrame──► faces named by truth / take.json / order
//     ──CalibrateGazeActors──► per actor: reference face (first with both eyes) + eyeballs
//   a live frame set ──FrameSetReconstructor──► mesh ──GazeEstimator::Observe──► faces
//     ──each face to the actor whose reference registers best (RegisterEyeAnchors' correlation)
//     ──► GazeOf ──► ActorGazeJson, the schema of gaze.json's frames[f].actors[]
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/mesh.h"
#include "core/status.h"
#include "core/take.h"
#include "reconstruct/dispatch.h"
#include "reconstruct/gaze/gaze_estimator.h"
#include "reconstruct/pipeline.h"

namespace ensemble::apps {

// `ensemble gaze`'s flags (see its --help), and the command itself: OUT/gaze.json of a take.
struct GazeFlags {
  std::string take_dir;
  std::string recon_dir;
  std::string calib_path;
  std::string out_dir;
  std::int64_t first = 0;
  std::int64_t last = -1;
  int step = 1;
  std::string straight_ahead = "0-19";
  double px_per_mm = gaze::FrontalImageOptions().pixels_per_mm;
  std::string iris_depth = "eyeball";
};
int RunGaze(const GazeFlags& flags);  // an exit code (apps/commands.h); progress on stderr

// "FIRST-LAST", both frame numbers, FIRST <= LAST; errors name `flag`.
Result<std::pair<std::int64_t, std::int64_t>> ParseFrameRange(const std::string& text,
                                                              const std::string& flag);

// Where a recorded take's meshes come from: OUT/meshes/FFFFF.ply of `ensemble reconstruct`, or
// the simulator's per-actor truth meshes, appended. `recon_flag` names the flag that gave
// `recon_dir`, for the messages.
class GazeMeshSource {
 public:
  static Result<GazeMeshSource> Create(const std::string& take_dir, const std::string& recon_dir,
                                       const std::string& recon_flag = "--recon");
  Result<TriangleMesh> Load(std::int64_t frame) const;
  const std::string& description() const { return description_; }

 private:
  std::vector<std::filesystem::path> dirs_;
  std::string description_;
};

// Per frame, where each actor's head front is (from the simulator's truth.json), when known.
struct ActorTruth {
  std::map<std::int64_t, std::map<std::string, Eigen::Vector3d>> head_front;  // frame → actor
  std::vector<std::string> actors;
};
std::optional<ActorTruth> ReadActorTruth(const std::string& take_dir);

// Who the faces of a recorded take are: the truth's actors ("truth", matched by head position),
// take.json's single actor ("single"), else named A, B, ... by face order ("order").
struct TakeActors {
  std::optional<ActorTruth> truth;
  std::vector<std::string> actors;
  std::string naming;

  void Add(const std::string& name);
};
TakeActors ChooseTakeActors(const std::string& take_dir, const TakeManifest& manifest);

// One frame of a recorded take observed, or why not.
struct Observed {
  Status status;  // of reading the frame or observing it
  gaze::FrameObservation observation;
  // Actor name → index into observation.faces.
  std::map<std::string, std::size_t> assigned;
  std::optional<double> read_s;  // reading the mesh and views, when the mesh was there
};

// Frame `frame` of `reader` observed with `estimator`: its mesh from `meshes`, a view per camera
// of `cameras` that has the frame (Bayer demosaiced), faces assigned to `actors` (which grows
// when faces are named by order). `hints` (the previous frame's faces, or empty) narrow the
// face search and are replaced by this frame's faces.
Observed ObserveTakeFrame(const TakeReader& reader, const std::vector<const Camera*>& cameras,
                          const GazeMeshSource& meshes, gaze::GazeEstimator& estimator,
                          TakeActors* actors, std::int64_t frame,
                          std::vector<gaze::FaceHint>* hints);

// One actor's eyeball models: calibrated, or the typical eyeball standing in (`message` why).
struct ActorEyeballs {
  std::array<gaze::EyeballModel, 2> models;
  bool calibrated = false;
  int observations = 0;
  std::string message;
  std::string iris_fit;  // how the reference's irises were found (FaceObservation::iris_fit)
};

// Steps 1–3 of `ensemble gaze`: the straight-ahead frames observed, each actor's reference face
// (its first straight-ahead face with both eyes), every straight-ahead face's eye anchors
// registered on its actor's reference, and each actor's eyeballs calibrated from them.
struct GazeActorCalibration {
  std::map<std::int64_t, Observed> ahead_observed;  // the straight-ahead frames, registered
  std::map<std::string, gaze::FaceObservation> references;
  std::map<std::string, ActorEyeballs> eyeballs;
  std::array<gaze::EyeballModel, 2> typical;  // for actors not calibrated

  // Registers `face`'s eye anchors on `actor`'s reference; a face that cannot follow it (no
  // reference, no registration) gets the reason as its failure, hence no gaze.
  void RegisterAnchors(const std::string& actor, gaze::FaceObservation* face) const;
  // The actor's eyeballs; an actor first seen after the calibration gets the typical ones.
  const ActorEyeballs& EyeballsOf(const std::string& actor);
};

// `observe(f)` observes frame f; `observed(f, o)` is told of each (progress, errors) before the
// calibration goes on. `actors` is read after every frame is observed (order naming adds
// actors). Messages (eyeballs calibrated, or the warning why not) go to stderr, warnings
// prefixed with `who`.
GazeActorCalibration CalibrateGazeActors(
    const std::vector<std::int64_t>& ahead_frames,
    const std::function<Observed(std::int64_t)>& observe,
    const std::function<void(std::int64_t, const Observed&)>& observed, const TakeActors& actors,
    const gaze::GazeEstimatorOptions& options, std::int64_t ahead_first, std::int64_t ahead_last,
    const std::string& who);

// One actor in one frame, as written.
struct ActorGaze {
  double confidence = 0;
  std::array<double, 2> eye_confidence = {0, 0};
  std::optional<std::array<Eigen::Vector3d, 2>> eye_centres, gaze;
  std::optional<Eigen::Vector3d> mean_gaze, eyes_midpoint, face_centre;
  std::string failure;
};

// The gaze of an observed face (eye anchors already registered, when they are to be).
ActorGaze GazeOf(const gaze::FaceObservation& o, const std::array<gaze::EyeballModel, 2>& eyeballs,
                 gaze::IrisDepth iris_depth);

// gaze.json's frames[f].actors[i]: actor, confidence, eye_confidence, eye_centres, gaze,
// mean_gaze, eyes_midpoint, face_centre (world frame, metres), failure.
nlohmann::json ActorGazeJson(const std::string& actor, const ActorGaze& a);
nlohmann::json EyeballJson(const gaze::EyeballModel& m);

// ---------------------------------------------------------------------------------------------
// The live gaze job.

// Who the live faces are. With a calibration take: its actors' reference faces and eyeballs
// (CalibrateGazeActors); without (`actors` empty): faces named face0, face1, ... by size, the
// typical eyeball, no eye-anchor registration.
struct LiveGazeCalibration {
  std::string source;  // the calibration take, or empty
  std::vector<std::string> actors;
  std::map<std::string, gaze::FaceObservation> references;
  std::map<std::string, ActorEyeballs> eyeballs;
  std::array<gaze::EyeballModel, 2> typical;

  bool calibrated() const { return !actors.empty(); }
};

struct LiveGazeCalibrationFlags {
  std::string take_dir;   // the calibration take; empty: uncalibrated
  std::string recon_dir;  // its meshes (`ensemble reconstruct`); empty: the simulator's truth
  std::string straight_ahead = "0-19";
};

// Steps 1–3 of `ensemble gaze` on the calibration take (its own calibration.yaml).
Result<LiveGazeCalibration> MakeLiveGazeCalibration(const LiveGazeCalibrationFlags& flags,
                                                    const gaze::GazeEstimatorOptions& options);

// The worker's "gaze" job: the frame set reconstructed into a mesh by `reconstructor`, its
// frames as the views, GazeEstimator::Observe, faces named (LiveGazeCalibration). The result is
// kind "gaze/json": {"trigger_index", "calibrated", "actors": [ActorGazeJson...], "identity":
// [{actor, face, correlation, runner_up_correlation, ambiguous}]} with every calibrated actor
// (confidence 0 and the failure when it has no face) and every face that is none of theirs
// ("faceI"); `identity` says how each calibrated actor's face was chosen (ambiguous: another
// actor's reference correlates almost as well, e.g. actors with the same face texture). Stats
// {trigger_index, faces, actors_with_gaze, compute_ms: {...}}.
reconstruct::JobFunction MakeGazeJobFunction(
    std::shared_ptr<const reconstruct::FrameSetReconstructor> reconstructor,
    std::shared_ptr<const LiveGazeCalibration> calibration,
    const gaze::GazeEstimatorOptions& options);

}  // namespace ensemble::apps
