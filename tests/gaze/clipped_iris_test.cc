// The clipped-iris fit against truth: eyes drawn at the frontal image's 2 px/mm with the
// simulator's eye opening (it reaches 3.7 mm from the eye's axis towards the nose, 12 mm away
// from it, 10 mm up and 5.3 mm down; the iris radius is 5.75 mm), blurred and noisy, the iris
// turned so that the skin hides up to half of it.
#include "reconstruct/gaze/clipped_iris.h"

#include <cmath>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "reconstruct/gaze/dark_blob.h"

namespace ensemble::gaze {
namespace {

using ::testing::HasSubstr;

constexpr double kPxPerMm = 2;
constexpr double kIrisRadiusPx = 5.75 * kPxPerMm;
constexpr double kBlurPx = 2;  // about the frontal image's softness at the limbus

struct Look {
  cv::Vec3d skin{165, 128, 104}, sclera{215, 210, 205}, iris{40, 75, 120}, pupil{15, 15, 15};
  bool open = true;
};

// The eye's axis (its iris centre looking ahead) is at the image centre; the nose to the left.
const Eigen::Vector2d kAhead(60, 50);

// Inside the opening: an ellipse 3.7 mm to the nasal side of the axis, 12 mm to the other,
// 10 mm up and 5.3 mm down.
bool InOpening(const Eigen::Vector2d& p) {
  const double left = 3.7 * kPxPerMm, right = 12 * kPxPerMm, up = 10 * kPxPerMm,
               down = 5.3 * kPxPerMm;
  const Eigen::Vector2d centre = kAhead + Eigen::Vector2d((right - left) / 2, (down - up) / 2);
  const double a = (left + right) / 2, b = (up + down) / 2;
  const Eigen::Vector2d d = p - centre;
  return (d.x() / a) * (d.x() / a) + (d.y() / b) * (d.y() / b) < 1;
}

// RGB, 4 × 4 samples per pixel, then blurred and with noise of 2 grey levels; the texture and
// the noise come from `rng`, so each test draws the same eyes however the tests are run.
cv::Mat Draw(const Look& look, const Eigen::Vector2d& iris_px, cv::RNG& rng) {
  const cv::Size size(120, 100);
  cv::Mat coarse(size.height / 6 + 2, size.width / 6 + 2, CV_32F), texture;
  rng.fill(coarse, cv::RNG::UNIFORM, -1.0, 1.0);
  cv::resize(coarse, texture, size, 0, 0, cv::INTER_CUBIC);
  cv::Mat image(size, CV_32FC3);
  constexpr int kSub = 4;
  for (int y = 0; y < size.height; ++y) {
    for (int x = 0; x < size.width; ++x) {
      cv::Vec3d sum(0, 0, 0);
      for (int sy = 0; sy < kSub; ++sy) {
        for (int sx = 0; sx < kSub; ++sx) {
          const Eigen::Vector2d p(x + (sx + 0.5) / kSub - 0.5, y + (sy + 0.5) / kSub - 0.5);
          const double r = (p - iris_px).norm();
          if (!look.open || !InOpening(p)) {
            sum += look.skin * (1 + 0.08 * texture.at<float>(y, x));
          } else if (r < 0.42 * kIrisRadiusPx) {
            sum += look.pupil;
          } else if (r < kIrisRadiusPx) {
            sum += look.iris * (r > 0.9 * kIrisRadiusPx ? 0.7 : 1.0);  // the limbal ring
          } else {
            sum += look.sclera;
          }
        }
      }
      const cv::Vec3d v = sum / (kSub * kSub);
      image.at<cv::Vec3f>(y, x) = cv::Vec3f(v[0], v[1], v[2]);
    }
  }
  cv::GaussianBlur(image, image, cv::Size(), kBlurPx);
  cv::Mat noise(size, CV_32FC3);
  rng.fill(noise, cv::RNG::NORMAL, 0.0, 2.0);
  cv::Mat out;
  cv::Mat(image + noise).convertTo(out, CV_8UC3);
  return out;
}

// The skin sample: everything farther than 13 mm from the eye's axis.
cv::Mat SkinMask(cv::Size size) {
  cv::Mat mask(size, CV_8UC1, cv::Scalar(255));
  cv::circle(mask, cv::Point(static_cast<int>(kAhead.x()), static_cast<int>(kAhead.y())),
             static_cast<int>(13 * kPxPerMm), cv::Scalar(0), -1);
  return mask;
}

Result<EyeColours> Learn(const Look& look, cv::RNG& rng) {
  const cv::Mat reference = Draw(look, kAhead, rng);
  return LearnEyeColours(reference, SkinMask(reference.size()), {kAhead, kAhead}, kIrisRadiusPx,
                         kPxPerMm);
}

TEST(ClippedIris, FindsTheIrisTheSkinHalfHides) {
  cv::RNG rng(7);
  const auto colours = Learn(Look{}, rng);
  ASSERT_TRUE(colours.ok()) << colours.status().message();
  double worst_fit_px = 0, blob_lag_at_4mm_px = 0;
  // The iris turned towards the nose by up to 4 mm (the opening's edge at 3.7 mm: half of it
  // hidden), away from it, up and down.
  for (const Eigen::Vector2d& turn_mm :
       {Eigen::Vector2d(0, 0), Eigen::Vector2d(-1, 0), Eigen::Vector2d(-2, 0),
        Eigen::Vector2d(-3, 0), Eigen::Vector2d(-4, 0), Eigen::Vector2d(3, 0),
        Eigen::Vector2d(-2, -1.5), Eigen::Vector2d(-3, 1)}) {
    const Eigen::Vector2d truth = kAhead + kPxPerMm * turn_mm;
    const cv::Mat image = Draw(Look{}, truth, rng);
    cv::Mat grey;
    cv::cvtColor(image, grey, cv::COLOR_RGB2GRAY);
    const auto blob = FindDarkBlob(grey, kAhead, 6 * kPxPerMm, kIrisRadiusPx);
    ASSERT_TRUE(blob.has_value());
    const auto fitted =
        FitClippedIris(image, *colours, blob->centre_px, 3 * kPxPerMm, kIrisRadiusPx);
    ASSERT_TRUE(fitted.has_value()) << "turn " << turn_mm.transpose() << " mm";
    worst_fit_px = std::max(worst_fit_px, (*fitted - truth).norm());
    if (turn_mm.x() == -4 && turn_mm.y() == 0) blob_lag_at_4mm_px = blob->centre_px.x() - truth.x();
  }
  // The blob's centre is the visible part's, about 1.8 mm short (3.5–3.7 px over seeds 1–10);
  // the disc's is the iris's (worst 0.29–0.85 px over those seeds).
  EXPECT_GT(blob_lag_at_4mm_px, 2.0);
  EXPECT_LT(worst_fit_px, 1.0);
}

TEST(ClippedIris, RefusesALimbusTheColourOfSkin) {
  cv::RNG rng(8);
  Look brown;
  // Its blend with the sclera is the skin's colour; its pupil, as on the simulator's blurred
  // frontal images, is not resolved.
  brown.iris = brown.pupil = {115, 48, 5};
  const auto colours = Learn(brown, rng);
  ASSERT_FALSE(colours.ok());
  EXPECT_EQ(colours.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(colours.status().message(), HasSubstr("skin"));
}

TEST(ClippedIris, RefusesAClosedEye) {
  cv::RNG rng(9);
  Look closed;
  closed.open = false;
  const auto colours = Learn(closed, rng);
  ASSERT_FALSE(colours.ok());
  EXPECT_EQ(colours.status().code(), StatusCode::kFailedPrecondition);
}

TEST(ClippedIris, BadInput) {
  cv::RNG rng(10);
  const auto colours = Learn(Look{}, rng);
  ASSERT_TRUE(colours.ok()) << colours.status().message();
  const cv::Mat image = Draw(Look{}, kAhead, rng);
  cv::Mat grey;
  cv::cvtColor(image, grey, cv::COLOR_RGB2GRAY);
  EXPECT_EQ(LearnEyeColours(grey, SkinMask(grey.size()), {kAhead, kAhead}, kIrisRadiusPx, kPxPerMm)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
  // A window off the image, a grey image, a zero radius: no fit.
  EXPECT_FALSE(FitClippedIris(image, *colours, {2, 2}, 3 * kPxPerMm, kIrisRadiusPx).has_value());
  EXPECT_FALSE(FitClippedIris(grey, *colours, kAhead, 3 * kPxPerMm, kIrisRadiusPx).has_value());
  EXPECT_FALSE(FitClippedIris(image, *colours, kAhead, 3 * kPxPerMm, 0).has_value());
  // Skin only: the best disc holds no iris.
  const cv::Mat skin = Draw(
      [] {
        Look l;
        l.open = false;
        return l;
      }(),
      kAhead, rng);
  EXPECT_FALSE(FitClippedIris(skin, *colours, kAhead, 3 * kPxPerMm, kIrisRadiusPx).has_value());
}

}  // namespace
}  // namespace ensemble::gaze
