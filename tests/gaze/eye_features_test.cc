// The eye features (3.3 step 6) and the eyeball model (Eq. 19) on faces rendered by the
// simulator from straight in front, far away and with a long lens (nearly the orthographic
// frontal image of 3.2), back-projected onto the truth surface: the gaze chain without the
// face-surface and frontal-image errors.
#include "reconstruct/gaze/eye_features.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <numbers>
#include <vector>

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "core/geometry.h"
#include "reconstruct/gaze/eyeball.h"
#include "reconstruct/gaze/face_frame.h"
#include "simulators/actor.h"
#include "simulators/renderer.h"
#include "simulators/studio_sim.h"

namespace ensemble::gaze {
namespace {

constexpr double kPxPerMm = 4;
constexpr double kDistanceM = 2.0;
constexpr int kSize = 600;

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180 /
         std::numbers::pi;
}

class FrontalFaces {
 public:
  FrontalFaces() {
    actor_ = sim::PoseActor(sim::NeutralPose({0, 0}, 0.3), sim::ActorAppearance(), 0);
    face_ = FaceFrameFrom(actor_.head_centre_in_world + 0.08 * actor_.head_forward_in_world,
                          actor_.head_forward_in_world);
    const Eigen::Vector3d look_at = face_.OriginInWorld() + 0.02 * face_.UpInWorld();
    camera_.intrinsics.width_px = camera_.intrinsics.height_px = kSize;
    camera_.intrinsics.fx = camera_.intrinsics.fy = kPxPerMm * 1000 * kDistanceM;
    camera_.intrinsics.cx = camera_.intrinsics.cy = kSize / 2 - 0.5;
    camera_.cam_from_world =
        CamFromWorldLookAt(look_at + kDistanceM * face_.ForwardInWorld(), look_at);
    StudioCalibration calibration;
    calibration.cameras.push_back(camera_);
    renderer_ = std::make_unique<sim::Renderer>(calibration, std::vector<sim::ColorResponse>{},
                                                sim::LookOptions(), sim::LoadTextures().value());
  }

  // Both eyes turned by yaw (to the actor's left) and pitch (up) from the head's forward.
  cv::Mat Render(double yaw_rad, double pitch_rad, std::int64_t frame,
                 std::array<Eigen::Vector3d, 2>* gaze_in_face) {
    const Eigen::Vector3d gaze_face(std::cos(pitch_rad) * std::cos(yaw_rad),
                                    std::cos(pitch_rad) * std::sin(yaw_rad), std::sin(pitch_rad));
    parts_ = actor_.parts;
    for (sim::Primitive& part : parts_) {
      if (part.part == static_cast<std::uint8_t>(sim::BodyPart::kLeftEye) ||
          part.part == static_cast<std::uint8_t>(sim::BodyPart::kRightEye)) {
        part.eye_gaze_in_local = part.world_from_local.rotation.conjugate() *
                                 (face_.world_from_face.rotation * gaze_face);
      }
    }
    (*gaze_in_face)[0] = (*gaze_in_face)[1] = gaze_face;
    Image image;
    renderer_->Render(0, parts_, frame, PixelFormat::kRGB8, &image, nullptr);
    return image.AsMat().clone();
  }

  // The truth surface point a pixel shows, in the face frame.
  std::optional<Eigen::Vector3d> BackProject(const Eigen::Vector2d& pixel) const {
    const auto ray = camera_.WorldRayFromPixel(pixel);
    if (!ray.ok()) return std::nullopt;
    double nearest = 1e9;
    for (const sim::Primitive& part : parts_) {
      const auto hit = sim::Intersect(part, ray->origin_in_world, ray->direction_in_world);
      if (hit && hit->t < nearest) nearest = hit->t;
    }
    if (nearest > 1e8) return std::nullopt;
    return face_.world_from_face.Inverse() * ray->At(nearest);
  }

  // The image column of the face's symmetry plane.
  double SymmetryColumn() const { return camera_.PixelFromWorld(face_.OriginInWorld())->x(); }
  // Which of FrontalEyes' two (by column) is the actor's left eye.
  int LeftEyeIndex() const {
    const Eigen::Vector3d left = face_.OriginInWorld() + 0.03 * face_.LeftInWorld();
    return camera_.PixelFromWorld(left)->x() > SymmetryColumn() ? 1 : 0;
  }

 private:
  sim::PosedActor actor_;
  std::vector<sim::Primitive> parts_;
  FaceFrame face_;
  Camera camera_;
  std::unique_ptr<sim::Renderer> renderer_;
};

FrontalFaces& Faces() {
  static FrontalFaces faces;
  return faces;
}

TEST(EyeFeatures, BothOpeningsAreFoundAndStayPutAsTheEyesTurn) {
  FrontalFaces& faces = Faces();
  std::array<Eigen::Vector3d, 2> gaze;
  std::vector<Eigen::Vector2d> centres[2];
  int frame = 0;
  // Within 0.1 rad laterally (the head turns towards what the actor looks at and the eyes do the
  // last 15 %, so scenarios stay there) and down to 0.1 rad: beyond, the simulator's eye
  // opening, which faces 31° outwards (the head ellipsoid's normal at the eye), hides the pupil
  // of an eye turned towards the nose, and the iris locator loses it (eye_centre.h, Weakness).
  for (double yaw : {-0.1, -0.05, 0.0, 0.05, 0.1}) {
    for (double pitch : {-0.1, 0.0, 0.1, 0.2}) {
      const cv::Mat image = faces.Render(yaw, pitch, frame++, &gaze);
      const FrontalEyes eyes = FindFrontalEyes(image, faces.SymmetryColumn()).value();
      ASSERT_TRUE(eyes.found) << "yaw " << yaw << " pitch " << pitch;
      for (int e = 0; e < 2; ++e) centres[e].push_back(eyes.openings[e].centre_px);
    }
  }
  for (int e = 0; e < 2; ++e) {
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (const auto& c : centres[e]) mean += c;
    mean /= centres[e].size();
    double worst = 0;
    for (const auto& c : centres[e]) worst = std::max(worst, (c - mean).norm());
    std::printf("eye %d: opening centre within %.2f px (%.2f mm) of its mean over 20 gazes\n", e,
                worst, worst / kPxPerMm);
    // Measured: 0.5 and 1.0 mm (the eye turned medially, its iris cut by the skin); the iris
    // itself moves 3.6 mm over these gazes.
    EXPECT_LT(worst / kPxPerMm, 1.25);
  }
}

TEST(EyeFeatures, TheGazeChainRecoversEachEyesGaze) {
  FrontalFaces& faces = Faces();
  std::array<Eigen::Vector3d, 2> gaze;
  auto observe = [&](const FrontalEyes& eyes, int side) {
    EyeObservation o;
    o.features = eyes.features[side == 0 ? faces.LeftEyeIndex() : 1 - faces.LeftEyeIndex()];
    o.back_project = [&faces](const Eigen::Vector2d& px) { return faces.BackProject(px); };
    return o;
  };
  std::vector<EyeObservation> ahead[2];
  for (int frame = 0; frame < 5; ++frame) {
    const cv::Mat image = faces.Render(0, 0, 100 + frame, &gaze);
    const FrontalEyes eyes = FindFrontalEyes(image, faces.SymmetryColumn()).value();
    ASSERT_TRUE(eyes.found);
    for (int side = 0; side < 2; ++side) ahead[side].push_back(observe(eyes, side));
  }
  EyeballModel model[2];
  for (int side = 0; side < 2; ++side) {
    model[side] = CalibrateEyeball(ahead[side]).value();
    std::printf("eye %d: d = %.2f mm, t = %.3f, s = %.3f\n", side, 1e3 * model[side].radius_m,
                model[side].t, model[side].s);
    // The simulator's iris is 11.5 mm across on a 12 mm eyeball.
    EXPECT_NEAR(model[side].radius_m, 0.0115, 0.0015);
  }
  std::vector<double> errors[2];
  int frame = 0;
  // Lateral gazes out to 0.3 rad turn one eye towards the nose; the simulator's eye opening faces
  // 31° outwards (the head ellipsoid's normal), so that eye's pupil starts to hide behind the
  // skin: all are measured, those within 0.1 rad laterally and from 0.1 rad down asserted on.
  for (double yaw : {-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3}) {
    for (double pitch : {-0.2, -0.1, 0.0, 0.1, 0.2}) {
      const cv::Mat image = faces.Render(yaw, pitch, frame++, &gaze);
      const FrontalEyes eyes = FindFrontalEyes(image, faces.SymmetryColumn()).value();
      if (!eyes.found) {
        std::printf("yaw %+.1f pitch %+.1f: no eyes\n", yaw, pitch);
        if (std::abs(yaw) <= 0.1 && pitch >= -0.1)
          errors[0].push_back(180), errors[1].push_back(180);
        continue;
      }
      for (int side = 0; side < 2; ++side) {
        const EyeGaze estimate = EstimateEyeGaze(model[side], observe(eyes, side));
        const double error =
            estimate.confidence > 0 ? AngleDeg(estimate.gaze_in_face, gaze[side]) : 180;
        std::printf("yaw %+.1f pitch %+.1f eye %d: %.1f°\n", yaw, pitch, side, error);
        if (std::abs(yaw) <= 0.1 && pitch >= -0.1) errors[side].push_back(error);
      }
    }
  }
  for (int side = 0; side < 2; ++side) {
    std::sort(errors[side].begin(), errors[side].end());
    const double median = errors[side][errors[side].size() / 2];
    const double worst = errors[side].back();
    std::printf("eye %d within 0.1 rad laterally, from 0.1 rad down: median %.2f°, max %.2f°\n",
                side, median, worst);
    // Measured: medians 1.6–2.0°, worst 6.8° (the opening's circle moves a few pixels with the
    // white's shading); a mirrored or mis-scaled chain is off by tens of degrees.
    EXPECT_LT(median, 2.5);
    EXPECT_LT(worst, 8.0);
  }
}

TEST(EyeFeatures, NoEyesInAFaceWithoutThem) {
  cv::Mat skin(400, 400, CV_8UC3, cv::Scalar(200, 140, 110));
  const FrontalEyes eyes = FindFrontalEyes(skin, 200).value();
  EXPECT_FALSE(eyes.found);
  EXPECT_FALSE(FindFrontalEyes(cv::Mat(), 0).ok());
  EXPECT_FALSE(FindFrontalEyes(cv::Mat(10, 10, CV_8UC1), 5).ok());
  EyeFeatureOptions options;
  options.px_per_mm = 0;
  EXPECT_FALSE(FindFrontalEyes(skin, 200, options).ok());
}

}  // namespace
}  // namespace ensemble::gaze
