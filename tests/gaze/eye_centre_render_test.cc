// The iris locator on eyes rendered by the simulated studio's renderer: one actor's left eye,
// seen by a camera straight in front of the face (as the virtual frontal face image sees it),
// turned to known gaze directions. The truth is the eyeball's surface point on the gaze ray
// (eyeball centre + 12 mm · gaze) projected into the image: the point Eq. 19's eyeball model
// back-projects as the iris centre.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <vector>

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "core/geometry.h"
#include "reconstruct/gaze/eye_centre.h"
#include "simulators/actor.h"
#include "simulators/renderer.h"

namespace ensemble::gaze {
namespace {

struct RenderedEye {
  cv::Mat region;  // CV_8UC1
  Eigen::Vector2d truth_px;
};

class RenderedEyes {
 public:
  // A camera `distance_m` in front of the left eye, at `px_per_mm` on the eye.
  RenderedEyes(double px_per_mm, double distance_m) : px_per_mm_(px_per_mm) {
    actor_ = sim::PoseActor(sim::NeutralPose({0, 0}, 0), sim::ActorAppearance(), 0);
    const Eigen::Vector3d eye = actor_.eye_centre_in_world[sim::kLeft];
    camera_.intrinsics.width_px = 2 * kHalfWidth;
    camera_.intrinsics.height_px = 2 * kHalfHeight;
    camera_.intrinsics.fx = camera_.intrinsics.fy = px_per_mm * 1000 * distance_m;
    camera_.intrinsics.cx = kHalfWidth - 0.5;
    camera_.intrinsics.cy = kHalfHeight - 0.5;
    camera_.cam_from_world =
        CamFromWorldLookAt(eye + distance_m * actor_.head_forward_in_world, eye);
    StudioCalibration calibration;
    calibration.cameras.push_back(camera_);
    auto textures = std::make_shared<sim::Textures>();
    auto face = sim::LoadFaceTexture();
    if (face.ok()) textures->face = *face;
    has_face_ = face.ok();
    renderer_ = std::make_unique<sim::Renderer>(calibration, std::vector<sim::ColorResponse>{},
                                                sim::LookOptions(), textures);
  }

  bool has_face() const { return has_face_; }

  // The eye turned by `yaw_rad` (towards the actor's left) and `pitch_rad` (up) from the
  // head's forward direction; the region is 26 mm × 18 mm around the eyeball's centre.
  RenderedEye Render(double yaw_rad, double pitch_rad, std::int64_t frame) const {
    sim::PosedActor actor = actor_;
    const Eigen::Vector3d forward = actor.head_forward_in_world;
    const Eigen::Vector3d left = actor.head_left_in_world;
    const Eigen::Vector3d up = forward.cross(left);
    const Eigen::Vector3d gaze =
        (std::cos(pitch_rad) * (std::cos(yaw_rad) * forward + std::sin(yaw_rad) * left) +
         std::sin(pitch_rad) * up)
            .normalized();
    for (sim::Primitive& part : actor.parts) {
      if (part.part == static_cast<std::uint8_t>(sim::BodyPart::kLeftEye)) {
        part.eye_gaze_in_local = part.world_from_local.rotation.conjugate() * gaze;
      }
    }
    const Eigen::Vector3d eye = actor.eye_centre_in_world[sim::kLeft];
    Image image;
    renderer_->Render(0, actor.parts, frame, PixelFormat::kRGB8, &image, nullptr);
    cv::Mat grey;
    cv::cvtColor(image.AsMat(), grey, cv::COLOR_RGB2GRAY);
    const Eigen::Vector2d centre = *camera_.PixelFromWorld(eye);
    const int half_w = static_cast<int>(std::lround(13 * px_per_mm_));
    const int half_h = static_cast<int>(std::lround(9 * px_per_mm_));
    const int x0 = static_cast<int>(std::lround(centre.x())) - half_w;
    const int y0 = static_cast<int>(std::lround(centre.y())) - half_h;
    RenderedEye out;
    out.region = grey(cv::Rect(x0, y0, 2 * half_w + 1, 2 * half_h + 1)).clone();
    out.truth_px =
        *camera_.PixelFromWorld(eye + sim::body::kEyeRadius * gaze) - Eigen::Vector2d(x0, y0);
    return out;
  }

 private:
  static constexpr int kHalfWidth = 120;
  static constexpr int kHalfHeight = 90;
  double px_per_mm_;
  sim::PosedActor actor_;
  Camera camera_;
  std::unique_ptr<sim::Renderer> renderer_;
  bool has_face_ = false;
};

double Quantile(std::vector<double> values, double q) {
  std::sort(values.begin(), values.end());
  return values[std::min(values.size() - 1, static_cast<std::size_t>(q * values.size()))];
}

// Gaze directions from the head's forward direction to 0.35 rad laterally (towards the outer
// corner), ±0.25 rad vertically. The simulator's eyeball opening is not centred on the eyeball:
// it lies about 4 mm towards the outer corner, so the iris is fully in the opening at about
// 0.1–0.3 rad laterally and hidden behind the skin on the inner side as the eye turns medially.
// Medial gazes are left out here: from 0.1 rad medially the pupil itself is cut by the skin and
// the locator fits the visible dark lens instead (errors of 2–5 px at 1.4 px/mm; see
// eye_centre.h, "Weakness").
void MeasureAt(double px_per_mm, const IrisLocatorOptions& options, double max_median_px,
               double max_p95_px) {
  RenderedEyes eyes(px_per_mm, 0.4);
  if (!eyes.has_face()) GTEST_SKIP() << "no face texture (scripts/install-deps extracts it)";
  std::vector<double> errors;
  int found = 0, frame = 0;
  for (double yaw = 0.0; yaw <= 0.351; yaw += 0.0875) {
    for (double pitch = -0.25; pitch <= 0.251; pitch += 0.125) {
      const RenderedEye eye = eyes.Render(yaw, pitch, frame++);
      const auto estimate = LocateIrisCentre(eye.region, options);
      ASSERT_TRUE(estimate.ok()) << estimate.status().ToString();
      if (!estimate->found()) {
        errors.push_back(std::numeric_limits<double>::infinity());
        continue;
      }
      ++found;
      errors.push_back((estimate->centre_px - eye.truth_px).norm());
      EXPECT_GT(estimate->confidence, 0.5) << "yaw " << yaw << " pitch " << pitch;
    }
  }
  const double median = Quantile(errors, 0.5), p95 = Quantile(errors, 0.95);
  std::printf(
      "%.1f px/mm: found %d/%zu, error median %.3f px (%.3f mm), p95 %.3f px, max %.3f px\n",
      px_per_mm, found, errors.size(), median, median / px_per_mm, p95, Quantile(errors, 1.0));
  EXPECT_EQ(found, static_cast<int>(errors.size()));
  EXPECT_LE(median, max_median_px);
  EXPECT_LE(p95, max_p95_px);
}

// The default options' scale: the iris is 8 px. Measured: median 0.17 px, p95 1.29 px (the
// eye looking down by 0.25 rad, the lower limbus and the pupil's lower edge blurred into the
// skin: the pupil is not resolved and the limbus fit is used).
TEST(EyeCentreRendered, FindsTheGazePointAtTheDefaultScale) {
  MeasureAt(1.4, IrisLocatorOptions(), /*max_median_px=*/0.5, /*max_p95_px=*/1.5);
}

// Measured: median 0.28 px, p95 0.36 px; most of it the pupil outline's depth behind the
// eyeball's surface (0.24 mm · sin α, 0.25 px at α = 0.35 rad).
TEST(EyeCentreRendered, FindsTheGazePointAtThreePixelsPerMillimetre) {
  MeasureAt(3.0, IrisLocatorOptions::ForScale(3.0), /*max_median_px=*/0.4, /*max_p95_px=*/0.6);
}

}  // namespace
}  // namespace ensemble::gaze
