// The 3D eyeball model and the gaze of each eye (the paper's Section 3.3, Eq. 19).
//
// Everything here is in the face frame (reconstruct/gaze/face_frame.h: x out of the face, y to
// the actor's left, z up) and in pixels of the virtual frontal face image, an orthographic view
// along −x. A `BackProjection` takes such a pixel to the face surface M_c.
//
// The model: the eyeball, of radius d (assumed equal to the iris diameter), rotates about its
// centre p_o; the gaze is the ray from p_o through the iris centre. Calibrated once per actor
// from frames in which the actor looks straight ahead:
//   d = mean 3D distance between p_b and p_d, the back-projections of the iris border's
//       intersections q_b, q_d with the line through the eye corners q_a, q_e;
//   t = mean |q_c − q_a| / |q_e − q_a|, where the iris centre q_c sits between the corners,
//   and s, its offset across the corner line in the same units (the paper has s = 0: it puts
//   the iris on that line, which would bias p_o by up to a millimetre on a tilted eye).
// Per frame: q_c̃ = q_a + t (q_e − q_a) + s (q_e − q_a)⊥ is where the iris would be looking
// ahead; its
// back-projection p_c̃, moved d into the head, is the eyeball centre (Eq. 19: p_o = p_c̃ − d x).
// The iris centre p_c is then
//   kOnSurface:  the back-projection of q_c onto M_c (the paper), which flattens the angle
//                (tan of the estimate ≈ sin of the truth: 1° short at 20°, 7° at 40°);
//   kOnEyeball:  where the frontal ray through q_c meets the eyeball sphere (|p_c − p_o| = d),
//                exact for an orthographic frontal image. The default.
#pragma once

#include <functional>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "core/status.h"
#include "reconstruct/gaze/face_frame.h"

namespace ensemble::gaze {

// A frontal-image pixel (u to the right of the picture, v down) → the face surface point it
// shows, in the face frame; nullopt where the surface has no point.
using BackProjection = std::function<std::optional<Eigen::Vector3d>(const Eigen::Vector2d& pixel)>;

// One eye's features in the frontal image (pixels).
struct EyeFeatures2d {
  Eigen::Vector2d corner_a_px = Eigen::Vector2d::Zero();     // q_a
  Eigen::Vector2d corner_e_px = Eigen::Vector2d::Zero();     // q_e
  Eigen::Vector2d iris_centre_px = Eigen::Vector2d::Zero();  // q_c
  double iris_radius_px = 0;
  double confidence = 0;  // of the detections, in [0, 1]; 0: nothing usable was found
};

// One eye seen in one frame: its features and the frame's back-projection.
struct EyeObservation {
  EyeFeatures2d features;
  BackProjection back_project;
};

struct EyeballModel {
  double radius_m = 0;  // d
  // Where the iris sits when looking ahead, in units of the corner line q_a → q_e: t along it,
  // s across it (90° counter-clockwise in the image).
  double t = 0;
  double s = 0;
  int frames = 0;  // straight-ahead frames it was estimated from
};

struct EyeballCalibrationOptions {
  double min_confidence = 0.5;  // observations below it are left out
  int min_frames = 3;
  // A plausible human eyeball: radius (m) and iris position between the corners.
  double min_radius_m = 0.008, max_radius_m = 0.016;
  // CalibrateEyeballs: the straight-ahead frames' gaze is level (world z up), in the face's
  // symmetry plane: the actor looks at a mark ahead at eye height. Else it is taken along the
  // face frame's x, whose pitch comes from the face area's direction and was 2–10° off the
  // head's on the simulator. (CalibrateEyeball takes the gazes themselves.)
  bool level_gaze = true;

  Status Validate() const;
};

// d and t from straight-ahead observations of one eye. Fails (FailedPrecondition) with fewer
// than `min_frames` usable observations, or when the estimate is not a plausible eyeball.
// `ahead_gaze_in_face` is the gaze on each observation (unit, face frame), when known; empty:
// along the face frame's x.
Result<EyeballModel> CalibrateEyeball(const std::vector<EyeObservation>& straight_ahead,
                                      const EyeballCalibrationOptions& options = {},
                                      const std::vector<Eigen::Vector3d>& ahead_gaze_in_face = {});

enum class IrisDepth { kOnSurface, kOnEyeball };

struct EyeGaze {
  Eigen::Vector3d eyeball_centre_in_face = Eigen::Vector3d::Zero();  // p_o
  Eigen::Vector3d iris_centre_in_face = Eigen::Vector3d::Zero();     // p_c
  Eigen::Vector3d gaze_in_face = Eigen::Vector3d::UnitX();           // unit, p_o → p_c
  double confidence = 0;  // 0: no gaze (the other fields mean nothing)
};

// The gaze of one eye in one frame. Never made up: confidence 0 when the features have none,
// a pixel does not back-project, or the iris lies outside the eyeball's disc.
EyeGaze EstimateEyeGaze(const EyeballModel& model, const EyeObservation& observation,
                        IrisDepth iris_depth = IrisDepth::kOnEyeball);

// Both eyes together, in the world frame.
struct Gaze {
  EyeGaze eyes[2];  // left, right (face frame)
  // The gazing cone's apex: the eyeball centres' midpoint (one eye alone: its centre).
  Eigen::Vector3d eyes_midpoint_in_world = Eigen::Vector3d::Zero();
  Eigen::Vector3d mean_gaze_in_world = Eigen::Vector3d::UnitX();  // the cone's axis
  double confidence = 0;  // the mean of the eyes' (one eye alone: half of its own)
};

Gaze CombineEyes(const FaceFrame& face, const EyeGaze& left, const EyeGaze& right);

}  // namespace ensemble::gaze
