#include "reconstruct/gaze/gaze_estimator.h"

#include "reconstruct/gaze/clipped_iris.h"
#include "reconstruct/gaze/dark_blob.h"

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <optional>
#include <utility>

namespace ensemble::gaze {

namespace {

class StepTimer {
 public:
  explicit StepTimer(double* seconds)
      : seconds_(seconds), start_(std::chrono::steady_clock::now()) {}
  ~StepTimer() {
    *seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }
  StepTimer(const StepTimer&) = delete;
  StepTimer& operator=(const StepTimer&) = delete;

 private:
  double* seconds_;
  std::chrono::steady_clock::time_point start_;
};

// A frontal pixel to the surface point it shows; the function keeps the image alive.
BackProjection BackProjectionOf(std::shared_ptr<const FrontalImage> frontal) {
  return
      [frontal = std::move(frontal)](const Eigen::Vector2d& px) -> std::optional<Eigen::Vector3d> {
        return frontal->SurfacePointInFace(px.x(), px.y());
      };
}

}  // namespace

Status GazeEstimatorOptions::Validate() const {
  ENSEMBLE_RETURN_IF_ERROR(face_area.Validate());
  ENSEMBLE_RETURN_IF_ERROR(feature_points.Validate());
  ENSEMBLE_RETURN_IF_ERROR(symmetry_plane.Validate());
  ENSEMBLE_RETURN_IF_ERROR(frontal_image.Validate());
  ENSEMBLE_RETURN_IF_ERROR(eye_features.Validate());
  ENSEMBLE_RETURN_IF_ERROR(calibration.Validate());
  ENSEMBLE_RETURN_IF_ERROR(face_grid.Validate());
  if (!(typical_eyeball.radius_m >= calibration.min_radius_m &&
        typical_eyeball.radius_m <= calibration.max_radius_m)) {
    return InvalidArgument(
        "typical_eyeball.radius_m must lie in the calibration's plausible "
        "range [min_radius_m, max_radius_m]");
  }
  if (!(typical_eyeball.t > 0 && typical_eyeball.t < 1)) {
    return InvalidArgument("typical_eyeball.t must lie in (0, 1): the iris between the corners");
  }
  return Status::Ok();
}

Result<GazeEstimator> GazeEstimator::Create(const GazeEstimatorOptions& options) {
  GazeEstimatorOptions checked = options;
  checked.eye_features.px_per_mm = options.frontal_image.pixels_per_mm;
  ENSEMBLE_RETURN_IF_ERROR(checked.Validate());
  ENSEMBLE_ASSIGN_OR_RETURN(FaceAreaFinder finder, FaceAreaFinder::Create(checked.face_area));
  GazeEstimator estimator;
  estimator.options_ = std::move(checked);
  estimator.finder_ = std::make_shared<FaceAreaFinder>(std::move(finder));
  return estimator;
}

std::vector<FaceHint> FaceHintsOf(const FrameObservation& frame) {
  std::vector<FaceHint> hints;
  for (const FaceObservation& o : frame.faces) {
    FaceHint hint{o.face.centre_in_world, o.face.direction_in_world, {0, 0, 0}, {0, 0, 0}};
    if (o.symmetry_plane_found) {
      hint.symmetry_normal_in_world = o.symmetry_plane.normal_in_world;
      hint.symmetry_point_in_world = o.symmetry_plane.point_in_world;
    }
    hints.push_back(hint);
  }
  return hints;
}

Result<FrameObservation> GazeEstimator::Observe(const TriangleMesh& mesh,
                                                const std::vector<GazeView>& views,
                                                const std::vector<FaceHint>& hints) {
  FrameObservation frame;
  FaceAreaResult areas;
  {
    StepTimer timer(&frame.times.face_area_s);
    ENSEMBLE_ASSIGN_OR_RETURN(areas, finder_->Find(mesh, views, hints));
  }
  frame.views_searched = areas.views_searched;
  frame.hinted = areas.hinted;
  const double hint_radius_m = options_.face_area.hint_radius_m;
  for (const FaceArea& face : areas.faces) {
    // The plane of the nearest hint that has one.
    std::optional<SymmetryPlane> prior;
    double nearest_m = hint_radius_m;
    for (const FaceHint& hint : hints) {
      if (!options_.track_symmetry_plane) break;
      const double d = (hint.centre_in_world - face.centre_in_world).norm();
      if (d > nearest_m || hint.symmetry_normal_in_world.squaredNorm() == 0) continue;
      nearest_m = d;
      prior = SymmetryPlane{};
      prior->normal_in_world = hint.symmetry_normal_in_world;
      prior->point_in_world = hint.symmetry_point_in_world;
    }
    frame.faces.push_back(ObserveFace(mesh, views, face, prior ? &*prior : nullptr, &frame.times));
  }
  return frame;
}

FaceObservation GazeEstimator::ObserveFace(const TriangleMesh& mesh,
                                           const std::vector<GazeView>& views, const FaceArea& face,
                                           const SymmetryPlane* plane_prior,
                                           GazeStepTimes* times) const {
  FaceObservation o;
  o.face = face;
  std::vector<FacePoint3d> points;
  {
    StepTimer timer(&times->feature_points_s);
    auto found = TriangulateFacePoints(mesh, face, views, options_.feature_points);
    if (found.ok()) points = std::move(*found);
  }
  o.feature_points = static_cast<int>(points.size());
  {
    StepTimer timer(&times->symmetry_plane_s);
    auto plane =
        EstimateSymmetryPlane(mesh, face, views, points, options_.symmetry_plane, plane_prior);
    if (plane.ok()) {
      o.symmetry_plane_found = true;
      o.symmetry_plane = *plane;
      o.face_frame = FaceFrameFromSymmetryPlane(*plane, face);
      if (options_.use_head_profile) {
        if (auto profile = FaceFrameFromHeadProfile(mesh, *plane, face)) {
          o.face_frame = *profile;
          o.head_profile_found = true;
        }
      }
    } else {
      o.face_frame = FaceFrameFrom(face.centre_in_world, face.direction_in_world);
    }
  }
  // M_c where it can be made; the whole mesh still hides the face from views.
  std::optional<FaceGridSurface> surface;
  if (options_.face_surface) {
    StepTimer timer(&times->face_surface_s);
    auto grid = ReconstructFaceSurface(mesh, o.face_frame, views, options_.face_grid);
    if (grid.ok()) surface = std::move(*grid);
  }
  o.face_surface_used = surface.has_value();
  {
    StepTimer timer(&times->frontal_image_s);
    auto frontal = surface ? RenderFrontalImage(surface->mesh, o.face_frame, views,
                                                options_.frontal_image, &mesh)
                           : RenderFrontalImage(mesh, o.face_frame, views, options_.frontal_image);
    if (!frontal.ok()) {
      o.failure = "frontal image: " + frontal.status().message();
      return o;
    }
    o.frontal = std::make_shared<const FrontalImage>(std::move(*frontal));
  }
  StepTimer timer(&times->eye_features_s);
  const double symmetry_column_px = o.frontal->PixelFromFace(0.0, 0.0).x();
  auto eyes = FindFrontalEyes(o.frontal->image, symmetry_column_px, options_.eye_features);
  if (!eyes.ok()) {
    o.failure = "eye features: " + eyes.status().message();
    return o;
  }
  o.frontal_eyes = *eyes;
  if (!eyes->found) {
    o.failure = "eye features: no pair of eye openings in the frontal image";
    return o;
  }
  // The frontal image's u grows towards the actor's left (frontal_image.h): the eye at the
  // larger column is the left one.
  const BackProjection back_project = BackProjectionOf(o.frontal);
  o.eyes[0] = {eyes->features[1], back_project};
  o.eyes[1] = {eyes->features[0], back_project};
  if (options_.eye_features.locator == EyeLocator::kDarkBlob) {
    for (int side = 0; side < 2; ++side) {
      const double sign = side == 0 ? 1 : -1;  // the left eye at +y
      const double inner_m = 1e-3 * sign * (options_.anchor_offset_mm - options_.anchor_half_mm);
      const double outer_m = 1e-3 * sign * (options_.anchor_offset_mm + options_.anchor_half_mm);
      // corner_a at the smaller u, as FindFrontalEyes orders them; u grows with y.
      const double height_m = 1e-3 * options_.anchor_height_mm;
      o.eyes[side].features.corner_a_px =
          o.frontal->PixelFromFace(std::min(inner_m, outer_m), height_m);
      o.eyes[side].features.corner_e_px =
          o.frontal->PixelFromFace(std::max(inner_m, outer_m), height_m);
    }
  }
  return o;
}

std::optional<FaceFrame> FaceFrameFromHeadProfile(const TriangleMesh& mesh,
                                                  const SymmetryPlane& plane, const FaceArea& face,
                                                  double half_width_m, double head_radius_m) {
  const Eigen::Vector3d y = plane.normal_in_world.normalized();
  const Eigen::Vector3d x =
      (face.direction_in_world - face.direction_in_world.dot(y) * y).normalized();
  const Eigen::Vector3d z = x.cross(y);
  const Eigen::Vector3d centre_guess =
      plane.Mirror(face.centre_in_world) * 0.5 + face.centre_in_world * 0.5 - 0.09 * x;
  // The profile: the mesh's vertices near the plane.
  std::vector<cv::Point2f> profile;
  for (const Eigen::Vector3f& v : mesh.vertices_in_world) {
    const Eigen::Vector3d p = v.cast<double>();
    if (std::abs(plane.SignedDistance(p)) > half_width_m) continue;
    const Eigen::Vector3d d = p - centre_guess;
    // Below the jaw the neck joins the head: those points are not the head's outline.
    if (d.norm() > head_radius_m || d.dot(z) < -0.08) continue;
    profile.emplace_back(static_cast<float>(d.dot(x)), static_cast<float>(d.dot(z)));
  }
  if (profile.size() < 20) return std::nullopt;
  // (Refitting on the points near a first fit, or merging a tessellated head's repeated pole
  // vertices, made the axis worse on the simulator's heads: 12° off instead of 0.2–8°.)
  const cv::RotatedRect ellipse = cv::fitEllipseDirect(profile);
  if (!(ellipse.size.width > 0) || !(ellipse.size.height > 0)) return std::nullopt;
  const double angle = ellipse.angle * std::numbers::pi / 180;
  // The rectangle's width runs along (cos, sin) of its angle, its height across.
  const Eigen::Vector2d axes[2] = {{std::cos(angle), std::sin(angle)},
                                   {-std::sin(angle), std::cos(angle)}};
  const double semi[2] = {0.5 * ellipse.size.width, 0.5 * ellipse.size.height};
  const int forward = std::abs(axes[0].x()) >= std::abs(axes[1].x()) ? 0 : 1;
  Eigen::Vector2d f = axes[forward];
  if (f.x() < 0) f = -f;
  if (f.x() < std::cos(35 * std::numbers::pi / 180)) return std::nullopt;
  const Eigen::Vector3d forward_in_world = (f.x() * x + f.y() * z).normalized();
  const Eigen::Vector3d centre_in_world =
      centre_guess + ellipse.center.x * x + ellipse.center.y * z;
  FaceFrame frame;
  Eigen::Matrix3d r;
  r.col(0) = forward_in_world;
  r.col(1) = y;
  r.col(2) = forward_in_world.cross(y);
  frame.world_from_face =
      Rigid3d(Eigen::Quaterniond(r), centre_in_world + semi[forward] * forward_in_world);
  return frame;
}

Status RegisterEyeAnchors(const FaceObservation& reference, FaceObservation* observation,
                          const EyeAnchorOptions& options) {
  if (!reference.frontal || !reference.eyes_found() || !observation->frontal) {
    return FailedPrecondition(
        "eye anchors: the reference needs a frontal image with both eyes, the observation a "
        "frontal image");
  }
  const double band_half_height_mm = options.band_half_height_mm;
  const double eye_mask_radius_mm = options.eye_mask_radius_mm;
  const double min_correlation = options.min_correlation;
  const FrontalImage& ref = *reference.frontal;
  const FrontalImage& img = *observation->frontal;
  if (ref.image.size() != img.image.size() || ref.pixels_per_m != img.pixels_per_m) {
    return InvalidArgument("eye anchors: the frontal images differ in size or scale");
  }
  const double px_per_mm = ref.pixels_per_m / 1000;
  // The band around the reference's eyes, at about 1 px/mm (the images are that blurred).
  const double eyes_v = 0.5 * (reference.eyes[0].features.iris_centre_px.y() +
                               reference.eyes[1].features.iris_centre_px.y());
  const int top = std::max(0, static_cast<int>(eyes_v - band_half_height_mm * px_per_mm));
  const int bottom =
      std::min(ref.image.rows, static_cast<int>(eyes_v + band_half_height_mm * px_per_mm));
  if (bottom - top < 8) return FailedPrecondition("eye anchors: the eyes' band is off the image");
  const cv::Rect band(0, top, ref.image.cols, bottom - top);
  const double scale = std::min(1.0, 1.0 / px_per_mm);
  auto grey = [&](const FrontalImage& f) {
    cv::Mat g, small;
    cv::cvtColor(f.image(band), g, cv::COLOR_RGB2GRAY);
    g.convertTo(g, CV_32F);
    cv::resize(g, small, cv::Size(), scale, scale, cv::INTER_AREA);
    return small;
  };
  const cv::Mat ref_grey = grey(ref), img_grey = grey(img);
  cv::Mat mask(ref_grey.size(), CV_8UC1, cv::Scalar(0));
  cv::Mat painted;
  cv::resize(ref.state(band), painted, ref_grey.size(), 0, 0, cv::INTER_NEAREST);
  mask.setTo(255, painted != static_cast<int>(FrontalPixelState::kEmpty));
  for (const EyeObservation& eye : reference.eyes) {
    const Eigen::Vector2d c = (eye.features.iris_centre_px - Eigen::Vector2d(0, top)) * scale;
    cv::circle(mask, cv::Point(static_cast<int>(c.x()), static_cast<int>(c.y())),
               static_cast<int>(eye_mask_radius_mm * px_per_mm * scale), cv::Scalar(0), -1);
  }
  if (4 * static_cast<std::size_t>(cv::countNonZero(mask)) < mask.total()) {
    return FailedPrecondition("eye anchors: too little of the face around the eyes to register");
  }
  // ECC finds W with img(W(x)) ≈ ref(x): a reference point x is at x + t in this frame.
  const cv::Point2d coarse = cv::phaseCorrelate(ref_grey, img_grey);
  cv::Mat warp = (cv::Mat_<float>(2, 3) << 1, 0, coarse.x, 0, 1, coarse.y);
  double correlation = 0;
  try {
    correlation = cv::findTransformECC(
        ref_grey, img_grey, warp, cv::MOTION_TRANSLATION,
        cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 60, 1e-4), mask, 3);
  } catch (const cv::Exception& e) {
    return FailedPrecondition(std::string("eye anchors: the registration did not converge: ") +
                              e.what());
  }
  if (correlation < min_correlation) {
    return FailedPrecondition("eye anchors: the frontal images correlate " +
                              std::to_string(correlation) + " after registration, below " +
                              std::to_string(min_correlation));
  }
  const Eigen::Vector2d shift(warp.at<float>(0, 2) / scale, warp.at<float>(1, 2) / scale);
  const double iris_radius_px = options.iris_radius_mm * px_per_mm;
  // The reference's colours, for irises the skin partly hides (clipped_iris.h).
  std::optional<EyeColours> colours;
  observation->iris_fit = "dark blob (clipped_iris off)";
  if (options.clipped_iris) {
    observation->iris_fit = "dark blob";
    cv::Mat skin(ref.image.size(), CV_8UC1, cv::Scalar(0));
    skin(band).setTo(255, ref.state(band) != static_cast<int>(FrontalPixelState::kEmpty));
    for (const EyeObservation& eye : reference.eyes) {
      const Eigen::Vector2d& c = eye.features.iris_centre_px;
      cv::circle(skin, cv::Point(static_cast<int>(c.x()), static_cast<int>(c.y())),
                 static_cast<int>(eye_mask_radius_mm * px_per_mm), cv::Scalar(0), -1);
    }
    Result<EyeColours> learned = LearnEyeColours(
        ref.image, skin,
        {reference.eyes[0].features.iris_centre_px, reference.eyes[1].features.iris_centre_px},
        iris_radius_px, px_per_mm, options.eye_colours);
    if (learned.ok()) {
      colours = std::move(*learned);
    } else {
      observation->iris_fit += " (" + learned.status().message() + ")";
    }
  }
  cv::Mat frame_grey;
  cv::cvtColor(img.image, frame_grey, cv::COLOR_RGB2GRAY);
  const BackProjection back_project = BackProjectionOf(observation->frontal);
  int irises = 0, clipped_fits = 0;
  for (int side = 0; side < 2; ++side) {
    EyeFeatures2d& f = observation->eyes[side].features;
    const EyeFeatures2d& r = reference.eyes[side].features;
    f.corner_a_px = r.corner_a_px + shift;
    f.corner_e_px = r.corner_e_px + shift;
    f.iris_radius_px = options.iris_radius_mm * px_per_mm;
    f.confidence = 0;
    const auto blob = FindDarkBlob(frame_grey, r.iris_centre_px + shift,
                                   options.iris_search_mm * px_per_mm, f.iris_radius_px);
    if (blob && blob->contrast >= options.min_iris_contrast) {
      f.iris_centre_px = blob->centre_px;
      if (colours) {
        const auto fitted =
            FitClippedIris(img.image, *colours, blob->centre_px,
                           options.clipped_iris_search_mm * px_per_mm, iris_radius_px);
        if (fitted) f.iris_centre_px = *fitted;
        clipped_fits += fitted.has_value();
      }
      f.confidence = std::min(1.0, blob->contrast / (2 * options.min_iris_contrast));
      ++irises;
    }
    observation->eyes[side].back_project = back_project;
  }
  if (colours) {
    observation->iris_fit = clipped_fits == 2 ? std::string("clipped disc")
                                              : "clipped disc on " + std::to_string(clipped_fits) +
                                                    " of 2 eyes, else dark blob";
  }
  observation->anchor_shift_px = shift;
  observation->anchor_correlation = correlation;
  observation->failure = irises == 2 ? "" : "eyes: no iris near the reference's after registration";
  return Status::Ok();
}

Result<std::array<EyeballModel, 2>> CalibrateEyeballs(
    const std::vector<const FaceObservation*>& straight_ahead,
    const EyeballCalibrationOptions& options) {
  std::array<EyeballModel, 2> models;
  for (int side = 0; side < 2; ++side) {
    std::vector<EyeObservation> eye;
    std::vector<Eigen::Vector3d> level_gaze_in_face;
    for (const FaceObservation* o : straight_ahead) {
      if (o == nullptr || !o->eyes_found()) continue;
      eye.push_back(o->eyes[side]);
      // Level in the symmetry plane: across both the face's left and the world's up.
      const Eigen::Vector3d forward = o->face_frame.ForwardInWorld();
      Eigen::Vector3d level = o->face_frame.LeftInWorld().cross(Eigen::Vector3d::UnitZ());
      if (level.dot(forward) < 0) level = -level;
      if (!(level.norm() > 0.5)) level = forward;  // a head rolled 60°: not looking ahead
      level_gaze_in_face.push_back(o->face_frame.world_from_face.rotation.conjugate() *
                                   level.normalized());
    }
    auto model = CalibrateEyeball(
        eye, options, options.level_gaze ? level_gaze_in_face : std::vector<Eigen::Vector3d>{});
    if (!model.ok()) {
      return FailedPrecondition(
          std::string(side == 0 ? "left" : "right") + " eye (" + std::to_string(eye.size()) +
          " of " + std::to_string(straight_ahead.size()) +
          " straight-ahead frames with both eyes found): " + model.status().message());
    }
    models[side] = *model;
  }
  return models;
}

Gaze GazeFromObservation(const FaceObservation& observation,
                         const std::array<EyeballModel, 2>& eyeballs, IrisDepth iris_depth) {
  if (!observation.eyes_found()) return Gaze{};
  const EyeGaze left = EstimateEyeGaze(eyeballs[0], observation.eyes[0], iris_depth);
  const EyeGaze right = EstimateEyeGaze(eyeballs[1], observation.eyes[1], iris_depth);
  return CombineEyes(observation.face_frame, left, right);
}

}  // namespace ensemble::gaze
