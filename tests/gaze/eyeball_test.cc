// The eyeball model (3.3, Eq. 19) on an exactly known synthetic face: a flat face surface x = 0
// in the face frame, eyeballs of radius 12 mm centred 12 mm behind it, a frontal image of
// 4 px/mm, and irises placed by known gazes.
#include "reconstruct/gaze/eyeball.h"

#include <cmath>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

namespace ensemble::gaze {
namespace {

constexpr double kPxPerM = 4000;
constexpr double kRadius = 0.012;
constexpr double kDeg = std::numbers::pi / 180;

// Frontal image pixel of face point (y, z): u grows to the picture's right (the actor's right,
// −y), v down (−z); the image's origin is at face (y, z) = (0.08, 0.1).
Eigen::Vector2d PixelOf(const Eigen::Vector3d& p) {
  return {(0.08 - p.y()) * kPxPerM, (0.1 - p.z()) * kPxPerM};
}
std::optional<Eigen::Vector3d> FlatFace(const Eigen::Vector2d& px) {
  if (px.x() < 0 || px.y() < 0 || px.x() > 640 || px.y() > 800) return std::nullopt;
  return Eigen::Vector3d(0, 0.08 - px.x() / kPxPerM, 0.1 - px.y() / kPxPerM);
}

Eigen::Vector3d EyeballCentre(int side) {
  return {-kRadius, side == 0 ? 0.031 : -0.031, 0.03};
}

// The features a perfect detector reports for an eye looking along `gaze` (face frame).
EyeObservation Observe(int side, const Eigen::Vector3d& gaze, double noise_px = 0,
                       std::mt19937* rng = nullptr) {
  const Eigen::Vector3d centre = EyeballCentre(side);
  EyeObservation observation;
  observation.back_project = FlatFace;
  EyeFeatures2d& f = observation.features;
  f.corner_a_px = PixelOf(centre + Eigen::Vector3d(0, 0.016, 0.0015));
  f.corner_e_px = PixelOf(centre + Eigen::Vector3d(0, -0.014, 0.0015));
  f.iris_centre_px = PixelOf(centre + kRadius * gaze.normalized());
  f.iris_radius_px = kRadius / 2 * kPxPerM;
  f.confidence = 0.9;
  if (rng != nullptr) {
    std::normal_distribution<double> noise(0, noise_px);
    for (Eigen::Vector2d* q : {&f.corner_a_px, &f.corner_e_px, &f.iris_centre_px}) {
      *q += Eigen::Vector2d(noise(*rng), noise(*rng));
    }
  }
  return observation;
}

Eigen::Vector3d GazeAt(double yaw_deg, double pitch_deg) {
  return {std::cos(pitch_deg * kDeg) * std::cos(yaw_deg * kDeg),
          std::cos(pitch_deg * kDeg) * std::sin(yaw_deg * kDeg), std::sin(pitch_deg * kDeg)};
}

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) / kDeg;
}

EyeballModel Calibrated(int side) {
  std::vector<EyeObservation> ahead(5, Observe(side, Eigen::Vector3d::UnitX()));
  return CalibrateEyeball(ahead).value();
}

TEST(Eyeball, CalibrationRecoversTheRadiusAndTheIrisPositionBetweenTheCorners) {
  for (int side : {0, 1}) {
    const EyeballModel model = Calibrated(side);
    EXPECT_NEAR(model.radius_m, kRadius, 1e-6);
    // The iris sits 16 of the 30 mm from corner a, 1.5 mm (0.05 corner lines) below the line
    // between the corners.
    EXPECT_NEAR(model.t, 16.0 / 30, 1e-6);
    EXPECT_NEAR(std::abs(model.s), 0.05, 1e-6);
    EXPECT_EQ(model.frames, 5);
  }
}

TEST(Eyeball, GazeOnTheEyeballIsExactForAnOrthographicFrontalImage) {
  const EyeballModel model = Calibrated(0);
  for (double yaw : {-40.0, -20.0, 0.0, 10.0, 35.0}) {
    for (double pitch : {-25.0, 0.0, 15.0}) {
      const Eigen::Vector3d truth = GazeAt(yaw, pitch);
      const EyeGaze gaze = EstimateEyeGaze(model, Observe(0, truth));
      ASSERT_GT(gaze.confidence, 0) << yaw << " " << pitch;
      EXPECT_LT(AngleDeg(gaze.gaze_in_face, truth), 0.01) << yaw << " " << pitch;
      EXPECT_LT((gaze.eyeball_centre_in_face - EyeballCentre(0)).norm(), 1e-6);
    }
  }
}

TEST(Eyeball, AKnownAheadGazeCalibratesTheEyeballThoughTheFaceFrameIsPitched) {
  // The actor looks level while the face frame is pitched 8° up: in the frame, the gaze points
  // 8° down. Calibrated with that gaze the model is exact; taken along x it is 8° off.
  const Eigen::Vector3d ahead = GazeAt(0, -8);
  for (int side : {0, 1}) {
    const std::vector<EyeObservation> observations(5, Observe(side, ahead));
    const std::vector<Eigen::Vector3d> gazes(5, ahead);
    const EyeballModel known = CalibrateEyeball(observations, {}, gazes).value();
    const EyeballModel along_x = CalibrateEyeball(observations).value();
    for (const Eigen::Vector3d& truth : {ahead, GazeAt(25, 10), GazeAt(-15, -20)}) {
      const EyeGaze gaze = EstimateEyeGaze(known, Observe(side, truth));
      ASSERT_GT(gaze.confidence, 0);
      EXPECT_LT(AngleDeg(gaze.gaze_in_face, truth), 0.01) << side;
      EXPECT_LT((gaze.eyeball_centre_in_face - EyeballCentre(side)).norm(), 1e-6);
      EXPECT_GT(AngleDeg(EstimateEyeGaze(along_x, Observe(side, truth)).gaze_in_face, truth), 6);
    }
  }
  const std::vector<EyeObservation> five(5, Observe(0, ahead));
  EXPECT_EQ(CalibrateEyeball(five, {}, {ahead}).status().code(), StatusCode::kInvalidArgument);
}

TEST(Eyeball, TheIrisOnTheSurfaceFlattensTheAngleAsThePaperModelDoes) {
  const EyeballModel model = Calibrated(1);
  for (double yaw : {10.0, 20.0, 40.0}) {
    const EyeGaze gaze = EstimateEyeGaze(model, Observe(1, GazeAt(yaw, 0)), IrisDepth::kOnSurface);
    ASSERT_GT(gaze.confidence, 0);
    const double estimated_yaw = std::atan2(gaze.gaze_in_face.y(), gaze.gaze_in_face.x()) / kDeg;
    EXPECT_NEAR(estimated_yaw, std::atan(std::sin(yaw * kDeg)) / kDeg, 0.01) << yaw;
  }
}

TEST(Eyeball, HalfAPixelOfNoiseCostsAboutADegree) {
  std::mt19937 rng(7);
  std::vector<EyeObservation> ahead;
  for (int i = 0; i < 20; ++i) ahead.push_back(Observe(0, Eigen::Vector3d::UnitX(), 0.5, &rng));
  const EyeballModel model = CalibrateEyeball(ahead).value();
  EXPECT_NEAR(model.radius_m, kRadius, 0.0005);
  std::vector<double> errors;
  std::uniform_real_distribution<double> yaw(-35, 35), pitch(-20, 20);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector3d truth = GazeAt(yaw(rng), pitch(rng));
    const EyeGaze gaze = EstimateEyeGaze(model, Observe(0, truth, 0.5, &rng));
    ASSERT_GT(gaze.confidence, 0);
    errors.push_back(AngleDeg(gaze.gaze_in_face, truth));
  }
  std::sort(errors.begin(), errors.end());
  std::printf("0.5 px noise at 4 px/mm: median %.2f°, p90 %.2f°\n", errors[100], errors[180]);
  EXPECT_LT(errors[100], 1.5);
  EXPECT_LT(errors[180], 3.0);
}

TEST(Eyeball, NoGazeIsMadeUp) {
  const EyeballModel model = Calibrated(0);
  EyeObservation observation = Observe(0, GazeAt(10, 0));
  observation.features.confidence = 0;
  EXPECT_EQ(EstimateEyeGaze(model, observation).confidence, 0);

  observation = Observe(0, GazeAt(10, 0));
  observation.back_project = [](const Eigen::Vector2d&) { return std::nullopt; };
  EXPECT_EQ(EstimateEyeGaze(model, observation).confidence, 0);

  // An "iris" two eyeball radii from where it looks ahead lies off the eyeball.
  observation = Observe(0, GazeAt(0, 0));
  observation.features.iris_centre_px.x() += 2 * kRadius * kPxPerM;
  EXPECT_EQ(EstimateEyeGaze(model, observation).confidence, 0);
}

TEST(Eyeball, CalibrationRefusesTooFewFramesAndImplausibleEyes) {
  std::vector<EyeObservation> two(2, Observe(0, Eigen::Vector3d::UnitX()));
  EXPECT_EQ(CalibrateEyeball(two).status().code(), StatusCode::kFailedPrecondition);
  std::vector<EyeObservation> huge(5, Observe(0, Eigen::Vector3d::UnitX()));
  for (EyeObservation& o : huge) o.features.iris_radius_px *= 3;
  EXPECT_EQ(CalibrateEyeball(huge).status().code(), StatusCode::kFailedPrecondition);
  std::vector<EyeObservation> unsure(5, Observe(0, Eigen::Vector3d::UnitX()));
  for (EyeObservation& o : unsure) o.features.confidence = 0.2;
  EXPECT_FALSE(CalibrateEyeball(unsure).ok());
  EyeballCalibrationOptions options;
  options.max_radius_m = options.min_radius_m;
  EXPECT_EQ(CalibrateEyeball(huge, options).status().code(), StatusCode::kInvalidArgument);
}

TEST(Eyeball, BothEyesGiveTheMeanGazeAndTheMidpointInTheWorld) {
  const FaceFrame face =
      FaceFrameFrom(Eigen::Vector3d(1, 2, 1.6), Eigen::Vector3d(0, 1, 0));  // facing +y
  const Eigen::Vector3d truth = GazeAt(15, -5);
  const EyeGaze left = EstimateEyeGaze(Calibrated(0), Observe(0, truth));
  const EyeGaze right = EstimateEyeGaze(Calibrated(1), Observe(1, truth));
  const Gaze both = CombineEyes(face, left, right);
  EXPECT_NEAR(both.confidence, 0.9, 1e-9);
  EXPECT_LT(AngleDeg(both.mean_gaze_in_world, face.world_from_face.rotation * truth), 0.01);
  // The eyes' midpoint is 12 mm behind the face surface, 3 cm above the frame's origin.
  EXPECT_LT((both.eyes_midpoint_in_world - face.world_from_face * Eigen::Vector3d(-0.012, 0, 0.03))
                .norm(),
            1e-6);

  const Gaze one = CombineEyes(face, left, EyeGaze());
  EXPECT_NEAR(one.confidence, 0.45, 1e-9);
  EXPECT_EQ(CombineEyes(face, EyeGaze(), EyeGaze()).confidence, 0);
}

}  // namespace
}  // namespace ensemble::gaze
