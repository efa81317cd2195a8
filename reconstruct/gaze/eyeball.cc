#include "reconstruct/gaze/eyeball.h"

#include <cmath>
#include <string>

namespace ensemble::gaze {
namespace {

// The corner line turned 90° counter-clockwise in the image.
Eigen::Vector2d Across(const Eigen::Vector2d& v) {
  return {-v.y(), v.x()};
}

}  // namespace

Status EyeballCalibrationOptions::Validate() const {
  if (!(min_confidence >= 0 && min_confidence <= 1)) {
    return InvalidArgument("eyeball calibration: min_confidence must be in [0, 1]");
  }
  if (min_frames < 1) return InvalidArgument("eyeball calibration: min_frames must be >= 1");
  if (!(min_radius_m > 0 && max_radius_m > min_radius_m)) {
    return InvalidArgument("eyeball calibration: need 0 < min_radius_m < max_radius_m");
  }
  return Status::Ok();
}

Result<EyeballModel> CalibrateEyeball(const std::vector<EyeObservation>& straight_ahead,
                                      const EyeballCalibrationOptions& options,
                                      const std::vector<Eigen::Vector3d>& ahead_gaze_in_face) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  if (!ahead_gaze_in_face.empty() && ahead_gaze_in_face.size() != straight_ahead.size()) {
    return InvalidArgument("eyeball calibration: one ahead gaze per observation, or none");
  }
  struct Usable {
    const EyeFeatures2d* features;
    Eigen::Matrix2d px_from_yz;  // the frontal image's pixels per face-frame (y, z) metre
    Eigen::Vector3d gaze_in_face;
  };
  std::vector<Usable> usable;
  double diameter_sum = 0;
  for (std::size_t i = 0; i < straight_ahead.size(); ++i) {
    const EyeObservation& observation = straight_ahead[i];
    const EyeFeatures2d& f = observation.features;
    const Eigen::Vector2d corner_line = f.corner_e_px - f.corner_a_px;
    if (f.confidence < options.min_confidence || corner_line.norm() < 1 ||
        !(f.iris_radius_px > 0)) {
      continue;
    }
    const Eigen::Vector2d along = corner_line.normalized();
    const auto p_b = observation.back_project(f.iris_centre_px - f.iris_radius_px * along);
    const auto p_d = observation.back_project(f.iris_centre_px + f.iris_radius_px * along);
    if (!p_b || !p_d) continue;
    Eigen::Matrix2d px_from_yz = Eigen::Matrix2d::Identity();
    const Eigen::Vector3d gaze_in_face =
        ahead_gaze_in_face.empty() ? Eigen::Vector3d::UnitX() : ahead_gaze_in_face[i].normalized();
    if (!ahead_gaze_in_face.empty()) {
      // The frontal image's axes on the face (y, z), from back-projections an iris radius apart.
      const double r = f.iris_radius_px;
      const auto p_0 = observation.back_project(f.iris_centre_px);
      const auto p_u = observation.back_project(f.iris_centre_px + Eigen::Vector2d(r, 0));
      const auto p_v = observation.back_project(f.iris_centre_px + Eigen::Vector2d(0, r));
      if (!p_0 || !p_u || !p_v) continue;
      Eigen::Matrix2d yz_from_px;
      yz_from_px << (*p_u - *p_0).tail<2>() / r, (*p_v - *p_0).tail<2>() / r;
      if (!(std::abs(yz_from_px.determinant()) > 0)) continue;
      px_from_yz = yz_from_px.inverse();
    }
    diameter_sum += (*p_d - *p_b).norm();
    usable.push_back({&f, px_from_yz, gaze_in_face});
  }
  const int used = static_cast<int>(usable.size());
  const double d = used > 0 ? diameter_sum / used : 0;
  double t_sum = 0, s_sum = 0;
  for (const Usable& u : usable) {
    const EyeFeatures2d& f = *u.features;
    // Where the iris would be looking along x: d·(x − gaze) from it, on the frontal image.
    const Eigen::Vector2d ahead_px = f.iris_centre_px - d * u.px_from_yz * u.gaze_in_face.tail<2>();
    const Eigen::Vector2d corner_line = f.corner_e_px - f.corner_a_px;
    const Eigen::Vector2d ahead_from_a = ahead_px - f.corner_a_px;
    t_sum += ahead_from_a.dot(corner_line) / corner_line.squaredNorm();
    s_sum += ahead_from_a.dot(Across(corner_line)) / corner_line.squaredNorm();
  }
  if (used < options.min_frames) {
    return FailedPrecondition("eyeball calibration: " + std::to_string(used) + " of " +
                              std::to_string(straight_ahead.size()) +
                              " straight-ahead observations are usable, " +
                              std::to_string(options.min_frames) +
                              " needed; give more frames in which the actor looks ahead");
  }
  EyeballModel model{d, t_sum / used, s_sum / used, used};
  if (model.radius_m < options.min_radius_m || model.radius_m > options.max_radius_m) {
    return FailedPrecondition("eyeball calibration: the iris diameter came out " +
                              std::to_string(1e3 * model.radius_m) + " mm, not a human eye's (" +
                              std::to_string(1e3 * options.min_radius_m) + "–" +
                              std::to_string(1e3 * options.max_radius_m) +
                              " mm); check the frontal images' scale and the iris detections");
  }
  return model;
}

EyeGaze EstimateEyeGaze(const EyeballModel& model, const EyeObservation& observation,
                        IrisDepth iris_depth) {
  EyeGaze gaze;
  const EyeFeatures2d& f = observation.features;
  if (!(f.confidence > 0) || !(model.radius_m > 0)) return gaze;
  const Eigen::Vector2d corner_line = f.corner_e_px - f.corner_a_px;
  const Eigen::Vector2d ahead_px =
      f.corner_a_px + model.t * corner_line + model.s * Across(corner_line);
  const auto p_ahead = observation.back_project(ahead_px);
  const auto p_iris_on_surface = observation.back_project(f.iris_centre_px);
  if (!p_ahead || !p_iris_on_surface) return gaze;
  const double d = model.radius_m;
  gaze.eyeball_centre_in_face = *p_ahead - d * Eigen::Vector3d::UnitX();  // Eq. 19
  if (iris_depth == IrisDepth::kOnSurface) {
    gaze.iris_centre_in_face = *p_iris_on_surface;
  } else {
    // The frontal view is orthographic along −x: the iris keeps its (y, z) and lies on the
    // eyeball's front half.
    const Eigen::Vector2d offset =
        p_iris_on_surface->tail<2>() - gaze.eyeball_centre_in_face.tail<2>();
    if (offset.squaredNorm() >= d * d) return EyeGaze();
    gaze.iris_centre_in_face =
        gaze.eyeball_centre_in_face +
        Eigen::Vector3d(std::sqrt(d * d - offset.squaredNorm()), offset.x(), offset.y());
  }
  const Eigen::Vector3d ray = gaze.iris_centre_in_face - gaze.eyeball_centre_in_face;
  if (!(ray.norm() > 0.1 * d) || ray.x() <= 0) return EyeGaze();
  gaze.gaze_in_face = ray.normalized();
  gaze.confidence = f.confidence;
  return gaze;
}

Gaze CombineEyes(const FaceFrame& face, const EyeGaze& left, const EyeGaze& right) {
  Gaze gaze;
  gaze.eyes[0] = left;
  gaze.eyes[1] = right;
  const Rigid3d& world_from_face = face.world_from_face;
  Eigen::Vector3d direction_sum = Eigen::Vector3d::Zero();
  Eigen::Vector3d centre_sum = Eigen::Vector3d::Zero();
  int eyes = 0;
  for (const EyeGaze& eye : gaze.eyes) {
    if (!(eye.confidence > 0)) continue;
    direction_sum += world_from_face.rotation * eye.gaze_in_face;
    centre_sum += world_from_face * eye.eyeball_centre_in_face;
    gaze.confidence += eye.confidence / 2;
    ++eyes;
  }
  if (eyes == 0 || direction_sum.norm() == 0) {
    gaze.confidence = 0;
    return gaze;
  }
  gaze.mean_gaze_in_world = direction_sum.normalized();
  gaze.eyes_midpoint_in_world = centre_sum / eyes;
  return gaze;
}

}  // namespace ensemble::gaze
