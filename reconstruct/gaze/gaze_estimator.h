// The gaze steps of Section 3 joined: one frame's mesh and views in, each actor's face, face
// frame, frontal image, eye features and gaze out; and the per-actor eyeball calibration from
// frames in which the actor looks straight ahead.
//
//   mesh + views ──FaceAreaFinder (3.1.1)──► face areas M_f
//     per face ──TriangulateFacePoints (3.1.3)──► feature points
//              ──EstimateSymmetryPlane (3.1.4)──► symmetry plane ──► face frame
//              ──RenderFrontalImage (3.2)──► virtual frontal image (the mesh as M_c)
//              ──FindFrontalEyes (3.3)──► eye corners and iris centres
//   per actor: straight-ahead observations ──CalibrateEyeballs──► eyeball models (d, t, s)
//   per frame: observation + models ──GazeFromObservation (Eq. 19)──► gaze per eye, mean, apex
//
// Nothing is made up. A step that fails ends that face's chain with its reason in `failure`,
// and its gaze has confidence 0; a symmetry plane that cannot be estimated (too few feature
// points) falls back to the face area's direction with world up, and says so.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "core/status.h"
#include "reconstruct/gaze/clipped_iris.h"
#include "reconstruct/gaze/eye_features.h"
#include "reconstruct/gaze/eyeball.h"
#include "reconstruct/gaze/face_area.h"
#include "reconstruct/gaze/face_frame.h"
#include "reconstruct/gaze/face_grid.h"
#include "reconstruct/gaze/feature_points.h"
#include "reconstruct/gaze/frontal_image.h"
#include "reconstruct/gaze/symmetry_plane.h"

namespace ensemble::gaze {

inline EyeFeatureOptions DarkBlobEyeFeatures() {
  EyeFeatureOptions options;
  options.locator = EyeLocator::kDarkBlob;
  return options;
}

struct GazeEstimatorOptions {
  FaceAreaOptions face_area;
  FacePointOptions feature_points;
  SymmetryPlaneOptions symmetry_plane;
  FrontalImageOptions frontal_image;
  // Its px_per_mm is set from frontal_image's; the frontal image from the studio's views is
  // too blurred for the edge locator.
  EyeFeatureOptions eye_features = DarkBlobEyeFeatures();
  EyeballCalibrationOptions calibration;
  IrisDepth iris_depth = IrisDepth::kOnEyeball;
  // The eyeball before an actor is calibrated: an average adult's (iris diameter 11.5 mm, the
  // iris halfway between the corners looking ahead).
  EyeballModel typical_eyeball{0.0115, 0.5, 0.0, 0};
  // The frontal image is rendered from the face surface M_c of 3.1.5 (face_grid.h; 0.6–1.4 s
  // per face) when true, from the input mesh when false (the ablation's "no symmetry prior").
  bool face_surface = false;
  FaceGridOptions face_grid;
  // The head's profile (FaceFrameFromHeadProfile) fixes the face frame's pitch and origin;
  // false keeps the face area's.
  bool use_head_profile = true;
  // A hint's symmetry plane seeds the face's (EstimateSymmetryPlane's prior). For hints a frame
  // or two old: a plane a second old may be far from the face's, and the seeded search, which
  // draws fewer pairs, then missed it (a frame without eyes in the demo's every-25th take).
  bool track_symmetry_plane = true;
  // The oldest hint, in 25 Hz frames, whose plane seeds the search: callers that skip frames
  // (ensemble gaze --step, a gaze worker that sees every n-th frame set) clear older planes.
  static constexpr int kMaxTrackedPlaneAgeFrames = 2;
  // With EyeLocator::kDarkBlob the frontal image has no eye corners; these fixed points of the
  // face frame stand in for them (the eyeball model's t and s are then the eyeball's place in
  // the face frame): per eye, at height z = anchor_height_mm and y = ±(anchor_offset_mm ∓
  // anchor_half_mm). The defaults are where the eyes of the simulator's heads are (an adult's
  // eyes are 31 ± 2 mm from the midline), so the typical eyeball is near them uncalibrated.
  double anchor_offset_mm = 31;
  double anchor_half_mm = 15;
  double anchor_height_mm = 20;

  Status Validate() const;
};

// Seconds per step for one frame (all faces of it).
struct GazeStepTimes {
  double face_area_s = 0;
  double feature_points_s = 0;
  double symmetry_plane_s = 0;
  double face_surface_s = 0;
  double frontal_image_s = 0;
  double eye_features_s = 0;
  double Total() const {
    return face_area_s + feature_points_s + symmetry_plane_s + face_surface_s + frontal_image_s +
           eye_features_s;
  }
};

// One face of one frame, up to the eye features.
struct FaceObservation {
  FaceArea face;
  int feature_points = 0;
  bool symmetry_plane_found = false;  // false: the frame is the face area's direction + world up
  bool head_profile_found = false;    // the frame's pitch and origin are the head profile's
  SymmetryPlane symmetry_plane;
  FaceFrame face_frame;
  bool face_surface_used = false;               // the frontal image shows M_c (else the input mesh)
  std::shared_ptr<const FrontalImage> frontal;  // null when it could not be rendered
  FrontalEyes frontal_eyes;
  // The eyes by side: [0] the actor's left, [1] the right; their back-projections read `frontal`.
  std::array<EyeObservation, 2> eyes;
  Eigen::Vector2d anchor_shift_px = Eigen::Vector2d::Zero();  // RegisterEyeAnchors' shift
  double anchor_correlation = 0;  // RegisterEyeAnchors' ECC correlation; 0: not registered
  // How RegisterEyeAnchors found the irises: "clipped disc", or "dark blob" with the reason.
  std::string iris_fit;
  std::string failure;  // empty when both eyes were found; else the step that failed and why

  bool eyes_found() const { return failure.empty(); }
};

struct FrameObservation {
  std::vector<FaceObservation> faces;  // largest face area first
  int views_searched = 0;
  bool hinted = false;  // the faces were found near the hints alone (FaceAreaResult::hinted)
  GazeStepTimes times;
};

// Hints for the next frame's search: where this frame's faces are.
std::vector<FaceHint> FaceHintsOf(const FrameObservation& frame);

// The face frame with the pitch and origin of the head's profile: the mesh's vertices within
// `half_width_m` of the symmetry plane and `head_radius_m` of the head's centre (the face area's
// centre moved 9 cm back), above the jaw, fitted by an ellipse in the plane. Its axis nearest the
// face area's direction is x; the origin is where that axis leaves the profile at the front.
// nullopt when too few vertices lie on the profile or the axis is more than 35° from the face
// area's direction (then the profile is not a head's).
std::optional<FaceFrame> FaceFrameFromHeadProfile(const TriangleMesh& mesh,
                                                  const SymmetryPlane& plane, const FaceArea& face,
                                                  double half_width_m = 0.004,
                                                  double head_radius_m = 0.16);

struct EyeAnchorOptions {
  // The band of the face registered: this far above and below the reference's eyes, less a disc
  // of eye_mask_radius_mm around each of its irises (the eyes move against the skin).
  double band_half_height_mm = 25;
  double eye_mask_radius_mm = 10;
  double min_correlation = 0.9;  // ECC's, after registration
  // Each iris is the dark blob (dark_blob.h) of iris_radius_mm within iris_search_mm of where
  // the reference's iris is after the shift, at least min_iris_contrast grey levels dark.
  double iris_radius_mm = 5.75;
  double iris_search_mm = 6;
  double min_iris_contrast = 20;
  // With clipped_iris the blob's centre is refined, within clipped_iris_search_mm, to the disc
  // that best explains the colours with the skin hiding part of it (clipped_iris.h), the colours
  // learned on the reference; for an actor whose limbus is the skin's colour the blob's centre
  // stands. Off by default: over the handshake it brings B's left eye from 4.6° / 12.2° to
  // 4.1° / 6.7° (median / p90), but on B's separately captured take in `ensemble demo` B's mean
  // gaze goes from 1.9° / 4.0° to 6.0° / 7.7° (the right eye's disc slides about 9° down).
  bool clipped_iris = false;
  double clipped_iris_search_mm = 3;
  EyeColourOptions eye_colours;
};

// The eyes of `observation` followed from `reference` (an observation of the same actor with
// both eyes found, e.g. its first straight-ahead one), for EyeLocator::kDarkBlob: the
// translation that registers the frontal images over the skin around the eyes (phase
// correlation refined by ECC) moves the reference's anchors, and each iris is looked for near
// the reference's, moved likewise. The face frame's origin and pitch wander by millimetres
// between frames; the skin around the eyes does not move against the eyeballs. With
// options.clipped_iris each iris's blob is then refined as a disc the skin partly hides
// (clipped_iris.h), on colours learned from the reference. On success the observation's eyes,
// anchor_shift_px, anchor_correlation and iris_fit are set (failure cleared when both irises are
// found); an error (the images do not register) leaves them as they were.
Status RegisterEyeAnchors(const FaceObservation& reference, FaceObservation* observation,
                          const EyeAnchorOptions& options = {});

// Runs the steps on frames. Not for several threads at once (the face detector keeps state);
// use one estimator per thread.
class GazeEstimator {
 public:
  static Result<GazeEstimator> Create(const GazeEstimatorOptions& options);

  // Every face of the frame, observed. No face is an empty result; a mesh or views the steps
  // cannot use (no triangles, no views, a view without pixels) is an error. `hints` (the faces
  // of a recent frame, FaceHintsOf) narrow the face detection's search (see FaceAreaFinder) and,
  // with track_symmetry_plane, the symmetry plane's: a face within the face area's hint_radius_m
  // of a hint with a plane searches near that plane (EstimateSymmetryPlane's prior).
  Result<FrameObservation> Observe(const TriangleMesh& mesh, const std::vector<GazeView>& views,
                                   const std::vector<FaceHint>& hints = {});

  const GazeEstimatorOptions& options() const { return options_; }

 private:
  GazeEstimator() = default;
  FaceObservation ObserveFace(const TriangleMesh& mesh, const std::vector<GazeView>& views,
                              const FaceArea& face, const SymmetryPlane* plane_prior,
                              GazeStepTimes* times) const;

  GazeEstimatorOptions options_;
  std::shared_ptr<FaceAreaFinder> finder_;
};

// The eyeball models of one actor, [0] left and [1] right, from observations of frames in which
// the actor looks straight ahead (with options.level_gaze: level, in the face's symmetry plane).
// Fails (FailedPrecondition, saying which eye and why) when an eye has too few usable observations
// or an implausible model.
Result<std::array<EyeballModel, 2>> CalibrateEyeballs(
    const std::vector<const FaceObservation*>& straight_ahead,
    const EyeballCalibrationOptions& options = {});

// The gaze of a face from its observation and the actor's eyeball models: confidence 0 when
// the eyes were not found (or neither eye's gaze could be estimated).
Gaze GazeFromObservation(const FaceObservation& observation,
                         const std::array<EyeballModel, 2>& eyeballs,
                         IrisDepth iris_depth = IrisDepth::kOnEyeball);

}  // namespace ensemble::gaze
