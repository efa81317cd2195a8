// The iris locator against truth: eye regions drawn the way the simulated studio shades an eye
// (simulators/renderer.cc, kEye: a black pupil, a streaked iris with a darker limbal ring and a
// bright sclera, seen through the opening where the eyeball protrudes from the head, on a face
// textured with a photograph), with blur, noise and 8-bit quantization; and regions with no iris.
#include "reconstruct/gaze/eye_centre.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

namespace ensemble::gaze {
namespace {

using ::testing::HasSubstr;

struct SyntheticEye {
  cv::Mat image;  // CV_8UC1 or CV_8UC3
  Eigen::Vector2d iris_centre_px;
  double iris_radius_px = 0;
};

// Smooth random texture in [-1, 1]: uniform noise on a coarse grid, bicubically enlarged.
cv::Mat ValueNoise(cv::Size size, double cell_px, std::mt19937& rng) {
  const int w = std::max(2, static_cast<int>(size.width / cell_px) + 2);
  const int h = std::max(2, static_cast<int>(size.height / cell_px) + 2);
  cv::Mat coarse(h, w, CV_32F);
  cv::randu(coarse, -1.0, 1.0);
  (void)rng;
  cv::Mat out;
  cv::resize(coarse, out, size, 0, 0, cv::INTER_CUBIC);
  return out;
}

struct EyeLook {
  double iris_radius_px = 8;
  Eigen::Vector2d iris_centre_px;
  // The eyeball opening: an ellipse.
  Eigen::Vector2d opening_centre_px;
  double opening_a_px = 10, opening_b_px = 8;
  double pupil_ratio = 0.42;  // the simulator's: sin 0.2 / sin 0.5
  double skin = 170, sclera = 215, iris = 85, pupil = 12;
  bool highlight = true;
  bool open = true;
  bool lashes = true;
  double blur_sigma_px = 0.8;
  double noise_sigma = 3;
  bool colour = false;
};

// Renders with 4×4 supersampling per pixel (pixel centres at integers).
SyntheticEye Draw(cv::Size size, const EyeLook& look, std::mt19937& rng) {
  std::uniform_real_distribution<double> u01(0, 1);
  const cv::Mat skin_texture = ValueNoise(size, 6, rng);
  const cv::Mat skin_fine = ValueNoise(size, 2, rng);
  cv::Mat iris_texture(size, CV_32F);
  cv::randu(iris_texture, 0.0, 1.0);
  const double streak_phase = 2 * std::numbers::pi * u01(rng);
  const int streaks = 9 + static_cast<int>(u01(rng) * 10);
  const double r = look.iris_radius_px;
  const Eigen::Vector2d highlight_at =
      look.iris_centre_px +
      0.35 * r * Eigen::Vector2d(std::cos(u01(rng) * 6.28), std::sin(u01(rng) * 6.28));
  const double highlight_r = 0.15 * r;
  cv::Mat linear(size, CV_32F);
  constexpr int kSub = 4;
  for (int y = 0; y < size.height; ++y) {
    for (int x = 0; x < size.width; ++x) {
      double sum = 0;
      const double skin =
          look.skin * (1 + 0.08 * skin_texture.at<float>(y, x) + 0.04 * skin_fine.at<float>(y, x));
      for (int sy = 0; sy < kSub; ++sy) {
        for (int sx = 0; sx < kSub; ++sx) {
          const Eigen::Vector2d p(x + (sx + 0.5) / kSub - 0.5, y + (sy + 0.5) / kSub - 0.5);
          const Eigen::Vector2d o = p - look.opening_centre_px;
          const double e =
              std::pow(o.x() / look.opening_a_px, 2) + std::pow(o.y() / look.opening_b_px, 2);
          double v = skin;
          if (!look.open) {
            // A closed lid: the lash line along the opening's middle, a crease above it.
            const double lash = std::abs(o.y() - 0.15 * o.x() * o.x() / look.opening_a_px);
            if (std::abs(o.x()) < look.opening_a_px * 1.2 && lash < 1.2) v = 0.35 * skin;
            const double crease =
                std::abs(o.y() + 0.6 * look.opening_b_px - 0.2 * o.x() * o.x() / look.opening_a_px);
            if (std::abs(o.x()) < look.opening_a_px && crease < 1.0) v = 0.8 * skin;
          } else if (e < 1) {
            const Eigen::Vector2d d = p - look.iris_centre_px;
            const double rho = d.norm();
            if (rho < look.pupil_ratio * r) {
              v = look.pupil;
            } else if (rho < 0.9 * r) {
              // The renderer's iris: albedo × (0.6 + 0.8 · noise), the noise finer than a
              // pixel at these scales; here radial streaks modulated by per-pixel noise.
              const double angle = std::atan2(d.y(), d.x());
              const double streak = 0.5 + 0.5 * std::sin(streaks * angle + streak_phase);
              v = look.iris * (0.6 + 0.8 * (0.5 * streak + 0.5 * iris_texture.at<float>(y, x)));
            } else if (rho < r) {
              v = look.iris * 0.55;  // the limbal ring
            } else {
              v = look.sclera;
            }
            if (look.highlight && (p - highlight_at).norm() < highlight_r) v = 245;
          } else if (look.lashes && o.y() < 0 && e < 1.25) {
            v = 0.45 * skin;  // lashes along the upper lid margin
          }
          sum += v;
        }
      }
      linear.at<float>(y, x) = static_cast<float>(sum / (kSub * kSub));
    }
  }
  cv::Mat blurred;
  if (look.blur_sigma_px > 0) {
    cv::GaussianBlur(linear, blurred, cv::Size(), look.blur_sigma_px);
  } else {
    blurred = linear;
  }
  cv::Mat noise(size, CV_32F);
  cv::randn(noise, 0, look.noise_sigma);
  blurred += noise;
  SyntheticEye out;
  blurred.convertTo(out.image, CV_8U);  // rounds and saturates
  if (look.colour) {
    // A brownish tint whose grey is about the same.
    cv::Mat channels[3] = {out.image * 0.8, out.image * 1.0, out.image * 1.15};
    cv::merge(channels, 3, out.image);
  }
  out.iris_centre_px = look.iris_centre_px;
  out.iris_radius_px = r;
  return out;
}

// A random open eye as the simulator shows one: the opening about 1.27 iris radii (a 7.3 mm
// opening around a 5.75 mm iris), here also narrower vertically as lids make it, the iris
// anywhere in it with at least 60 % of its outline visible.
EyeLook RandomOpenEye(std::mt19937& rng, cv::Size* size) {
  std::uniform_real_distribution<double> u01(0, 1);
  EyeLook look;
  const double r = 4 + 8 * u01(rng);
  look.iris_radius_px = r;
  look.opening_a_px = r * (1.25 + 0.5 * u01(rng));
  look.opening_b_px = r * (1.0 + 0.3 * u01(rng));
  *size = cv::Size(static_cast<int>(std::ceil(3.2 * look.opening_a_px)) + 6,
                   static_cast<int>(std::ceil(3.0 * look.opening_b_px)) + 6);
  look.opening_centre_px = Eigen::Vector2d(size->width / 2.0 + (u01(rng) - 0.5) * 4,
                                           size->height / 2.0 + (u01(rng) - 0.5) * 4);
  // The iris centre inside the opening, its outline visible for the most part.
  const double angle = 2 * std::numbers::pi * u01(rng);
  const double reach = std::sqrt(u01(rng)) * 0.45;
  look.iris_centre_px =
      look.opening_centre_px + Eigen::Vector2d(reach * look.opening_a_px * std::cos(angle),
                                               reach * look.opening_b_px * std::sin(angle) * 0.5);
  look.pupil_ratio = 0.35 + 0.15 * u01(rng);
  look.skin = 140 + 60 * u01(rng);
  look.sclera = std::min(240.0, look.skin + 20 + 40 * u01(rng));
  look.iris = 50 + 50 * u01(rng);
  look.pupil = 5 + 15 * u01(rng);
  look.highlight = u01(rng) < 0.7;
  look.lashes = u01(rng) < 0.6;
  look.blur_sigma_px = 0.5 + 0.6 * u01(rng);
  look.noise_sigma = 1 + 4 * u01(rng);
  look.colour = u01(rng) < 0.5;
  return look;
}

double Quantile(std::vector<double> values, double q) {
  std::sort(values.begin(), values.end());
  const std::size_t i = std::min(values.size() - 1, static_cast<std::size_t>(q * values.size()));
  return values[i];
}

TEST(EyeCentre, FindsTheIrisCentreToAFractionOfAPixel) {
  std::mt19937 rng(2024);
  cv::setRNGSeed(7);
  constexpr int kTrials = 400;
  std::vector<double> errors, radius_errors, confidences;
  int found = 0;
  for (int trial = 0; trial < kTrials; ++trial) {
    cv::Size size;
    const EyeLook look = RandomOpenEye(rng, &size);
    const SyntheticEye eye = Draw(size, look, rng);
    const auto estimate = LocateIrisCentre(eye.image);
    ASSERT_TRUE(estimate.ok()) << estimate.status().ToString();
    confidences.push_back(estimate->confidence);
    if (!estimate->found()) {
      errors.push_back(std::numeric_limits<double>::infinity());  // a miss counts as a failure
      continue;
    }
    ++found;
    errors.push_back((estimate->centre_px - eye.iris_centre_px).norm());
    radius_errors.push_back(std::abs(estimate->radius_px - eye.iris_radius_px));
  }
  const double median = Quantile(errors, 0.5), p95 = Quantile(errors, 0.95);
  std::printf(
      "found %d/%d, centre error median %.3f px, p95 %.3f px, max %.3f px; radius error "
      "median %.3f px; confidence p5 %.2f\n",
      found, kTrials, median, p95, Quantile(errors, 0.999), Quantile(radius_errors, 0.5),
      Quantile(confidences, 0.05));
  EXPECT_GE(found, kTrials * 98 / 100);
  // Measured: median 0.17 px, p95 0.70 px, radius median 0.16 px, confidence p5 0.91. The
  // means-of-gradients seeds alone (the best seed's grid point) give median 0.74, p95 2.9 px.
  EXPECT_LE(median, 0.3);
  EXPECT_LE(p95, 1.0);
  EXPECT_LE(Quantile(radius_errors, 0.5), 0.5);
  EXPECT_GE(Quantile(confidences, 0.05), 0.7);
}

// Skin with the simulator's kind of texture and no eye: nothing to find.
TEST(EyeCentre, FindsNothingOnSkin) {
  std::mt19937 rng(5);
  cv::setRNGSeed(5);
  for (int trial = 0; trial < 20; ++trial) {
    EyeLook look;
    look.open = false;
    look.lashes = false;
    look.opening_centre_px = Eigen::Vector2d(-1000, -1000);  // the lid features off the region
    look.skin = 120 + 5 * trial;
    look.noise_sigma = 1 + 0.2 * trial;
    const auto estimate = LocateIrisCentre(Draw(cv::Size(48, 36), look, rng).image);
    ASSERT_TRUE(estimate.ok());
    EXPECT_FALSE(estimate->found())
        << "trial " << trial << ": centre " << estimate->centre_px.transpose() << " radius "
        << estimate->radius_px;
    EXPECT_EQ(estimate->confidence, 0);
    EXPECT_TRUE(estimate->centre_px.hasNaN());
  }
  // Perfectly uniform, 8-bit and float.
  for (const cv::Mat& flat :
       {cv::Mat(40, 60, CV_8UC1, cv::Scalar(150)), cv::Mat(40, 60, CV_32FC1, cv::Scalar(0)),
        cv::Mat(40, 60, CV_8UC3, cv::Scalar(90, 120, 160))}) {
    const auto estimate = LocateIrisCentre(flat);
    ASSERT_TRUE(estimate.ok());
    EXPECT_FALSE(estimate->found());
  }
}

TEST(EyeCentre, FindsNothingInNoise) {
  cv::setRNGSeed(11);
  for (int trial = 0; trial < 20; ++trial) {
    cv::Mat noise(36 + trial, 48 + 2 * trial, CV_8UC1);
    if (trial % 2 == 0) {
      cv::randu(noise, 0, 256);
    } else {
      cv::randn(noise, 128, 40);
    }
    const auto estimate = LocateIrisCentre(noise);
    ASSERT_TRUE(estimate.ok());
    EXPECT_FALSE(estimate->found())
        << "trial " << trial << ": centre " << estimate->centre_px.transpose() << " radius "
        << estimate->radius_px << " support " << estimate->edge_support << " contrast "
        << estimate->contrast << " separability " << estimate->separability;
  }
}

// A closed eye: the lash line and the lid crease, dark curves but no disc.
TEST(EyeCentre, FindsNothingOnAClosedEye) {
  std::mt19937 rng(8);
  cv::setRNGSeed(8);
  std::uniform_real_distribution<double> u01(0, 1);
  for (int trial = 0; trial < 20; ++trial) {
    EyeLook look;
    look.open = false;
    const double r = 4 + 8 * u01(rng);
    look.opening_a_px = 1.5 * r;
    look.opening_b_px = 1.1 * r;
    const cv::Size size(static_cast<int>(3.2 * look.opening_a_px) + 6,
                        static_cast<int>(3.0 * look.opening_b_px) + 6);
    look.opening_centre_px = Eigen::Vector2d(size.width / 2.0, size.height / 2.0);
    look.skin = 130 + 60 * u01(rng);
    look.noise_sigma = 1 + 4 * u01(rng);
    const cv::Mat closed = Draw(size, look, rng).image;
    const auto estimate = LocateIrisCentre(closed);
    ASSERT_TRUE(estimate.ok());
    EXPECT_FALSE(estimate->found())
        << "trial " << trial << ": centre " << estimate->centre_px.transpose() << " radius "
        << estimate->radius_px << " support " << estimate->edge_support << " contrast "
        << estimate->contrast << " separability " << estimate->separability;
  }
}

TEST(EyeCentre, ARegionTooSmallForTheSmallestIrisHasNone) {
  cv::Mat tiny(8, 8, CV_8UC1, cv::Scalar(200));
  cv::circle(tiny, cv::Point(4, 4), 3, cv::Scalar(40), cv::FILLED);
  const auto estimate = LocateIrisCentre(tiny);
  ASSERT_TRUE(estimate.ok());
  EXPECT_FALSE(estimate->found());
}

TEST(EyeCentre, RejectsBadInputAndOptions) {
  const auto empty = LocateIrisCentre(cv::Mat());
  ASSERT_FALSE(empty.ok());
  EXPECT_THAT(empty.status().message(), HasSubstr("empty"));
  const auto wrong_type = LocateIrisCentre(cv::Mat(40, 40, CV_16UC1, cv::Scalar(0)));
  ASSERT_FALSE(wrong_type.ok());
  EXPECT_THAT(wrong_type.status().message(), HasSubstr("CV_8UC1"));

  EXPECT_TRUE(IrisLocatorOptions().Validate().ok());
  IrisLocatorOptions options;
  options.min_radius_px = 1;
  EXPECT_THAT(options.Validate().message(), HasSubstr("min_radius_px"));
  options = {};
  options.max_radius_px = 2.5;
  EXPECT_THAT(options.Validate().message(), HasSubstr("max_radius_px"));
  options = {};
  options.min_edge_support = 1.0;
  EXPECT_THAT(options.Validate().message(), HasSubstr("min_edge_support"));
  options = {};
  options.min_contrast = 0;
  EXPECT_THAT(options.Validate().message(), HasSubstr("min_contrast"));
  options = {};
  options.ray_count = 8;
  EXPECT_THAT(options.Validate().message(), HasSubstr("ray_count"));
  const auto invalid = LocateIrisCentre(cv::Mat(40, 40, CV_8UC1, cv::Scalar(0)), options);
  EXPECT_FALSE(invalid.ok());

  const IrisLocatorOptions at_10 = IrisLocatorOptions::ForScale(10);
  EXPECT_TRUE(at_10.Validate().ok());
  EXPECT_NEAR(at_10.min_radius_px, 34.5, 1e-9);
  EXPECT_NEAR(at_10.max_radius_px, 80.5, 1e-9);
}

// A large iris at ForScale(10) (the seeds run on a reduced copy; the fit at full resolution).
TEST(EyeCentre, WorksAtTenPixelsPerMillimetre) {
  std::mt19937 rng(31);
  cv::setRNGSeed(31);
  EyeLook look;
  look.iris_radius_px = 57.5;
  look.opening_a_px = 1.5 * 57.5;
  look.opening_b_px = 1.15 * 57.5;
  const cv::Size size(300, 220);
  look.opening_centre_px = Eigen::Vector2d(150.3, 110.6);
  look.iris_centre_px = Eigen::Vector2d(163.37, 104.81);
  look.blur_sigma_px = 2.0;
  const SyntheticEye eye = Draw(size, look, rng);
  const auto estimate = LocateIrisCentre(eye.image, IrisLocatorOptions::ForScale(10));
  ASSERT_TRUE(estimate.ok());
  ASSERT_TRUE(estimate->found());
  EXPECT_LE((estimate->centre_px - eye.iris_centre_px).norm(), 0.5);
  EXPECT_NEAR(estimate->radius_px, 57.5, 1.5);
  EXPECT_GT(estimate->pupil_radius_px, 0);
}

}  // namespace
}  // namespace ensemble::gaze
