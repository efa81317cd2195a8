#include "reconstruct/gaze/clipped_iris.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include <Eigen/LU>
#include <opencv2/imgproc.hpp>

namespace ensemble::gaze {
namespace {

cv::Mat LabOf(const cv::Mat& rgb) {
  cv::Mat unit, lab;
  rgb.convertTo(unit, CV_32FC3, 1.0 / 255);
  cv::cvtColor(unit, lab, cv::COLOR_RGB2Lab);
  return lab;
}

Eigen::Vector3d At(const cv::Mat& lab, int x, int y) {
  const cv::Vec3f& p = lab.at<cv::Vec3f>(y, x);
  return {p[0], p[1], p[2]};
}

// The Gaussian of the samples; its covariance gets a floor of 1 (L*a*b* units) per axis, the
// noise of an 8-bit image, so that a flat class is not infinitely sure of itself.
ColourClass FitClass(const std::vector<Eigen::Vector3d>& samples) {
  ColourClass c;
  c.samples = static_cast<int>(samples.size());
  if (samples.empty()) return c;
  for (const Eigen::Vector3d& s : samples) c.mean += s;
  c.mean /= samples.size();
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();
  for (const Eigen::Vector3d& s : samples) {
    covariance += (s - c.mean) * (s - c.mean).transpose() / samples.size();
  }
  c.information = covariance.inverse();
  c.log_det_covariance = std::log(covariance.determinant());
  return c;
}

}  // namespace

double ColourClass::MahalanobisSq(const Eigen::Vector3d& lab) const {
  const Eigen::Vector3d d = lab - mean;
  return d.dot(information * d);
}

double ColourClass::Cost(const Eigen::Vector3d& lab) const {
  return 0.5 * std::min(MahalanobisSq(lab), kMaxMahalanobisSq) + 0.5 * log_det_covariance;
}

Result<EyeColours> LearnEyeColours(const cv::Mat& frontal_rgb, const cv::Mat& skin_mask,
                                   const std::array<Eigen::Vector2d, 2>& iris_centres_px,
                                   double iris_radius_px, double px_per_mm,
                                   const EyeColourOptions& options) {
  if (frontal_rgb.type() != CV_8UC3 || skin_mask.type() != CV_8UC1 ||
      skin_mask.size() != frontal_rgb.size() || !(iris_radius_px > 0) || !(px_per_mm > 0)) {
    return InvalidArgument(
        "eye colours: need an RGB image, a skin mask of its size and positive radius and scale");
  }
  // Only the part of the image that holds samples is converted: the skin's and the eyes' boxes.
  const double eye_radius_px = options.eye_radius_mm * px_per_mm;
  cv::Rect roi = cv::boundingRect(skin_mask);
  for (const Eigen::Vector2d& c : iris_centres_px) {
    const int half = static_cast<int>(std::ceil(eye_radius_px));
    const cv::Rect eye(static_cast<int>(c.x()) - half, static_cast<int>(c.y()) - half, 2 * half + 1,
                       2 * half + 1);
    roi = roi.empty() ? eye : roi | eye;
  }
  roi &= cv::Rect(0, 0, frontal_rgb.cols, frontal_rgb.rows);
  const cv::Mat lab = LabOf(frontal_rgb(roi));
  const Eigen::Vector2d origin(roi.x, roi.y);
  std::vector<Eigen::Vector3d> skin, iris;
  for (int y = 0; y < lab.rows; ++y) {
    for (int x = 0; x < lab.cols; ++x) {
      if (skin_mask.at<std::uint8_t>(roi.y + y, roi.x + x) != 0) skin.push_back(At(lab, x, y));
      for (const Eigen::Vector2d& c : iris_centres_px) {
        if ((origin + Eigen::Vector2d(x, y) - c).norm() <
            options.iris_core_fraction * iris_radius_px) {
          iris.push_back(At(lab, x, y));
        }
      }
    }
  }
  EyeColours colours;
  colours.skin = FitClass(skin);
  colours.iris = FitClass(iris);
  std::vector<Eigen::Vector3d> sclera;
  for (int y = 0; y < lab.rows; ++y) {
    for (int x = 0; x < lab.cols; ++x) {
      for (const Eigen::Vector2d& c : iris_centres_px) {
        const double r = (origin + Eigen::Vector2d(x, y) - c).norm();
        if (r < options.sclera_inner_fraction * iris_radius_px || r > eye_radius_px) continue;
        const Eigen::Vector3d p = At(lab, x, y);
        if (colours.skin.MahalanobisSq(p) > options.min_other_mahalanobis_sq &&
            colours.iris.MahalanobisSq(p) > options.min_other_mahalanobis_sq &&
            p.x() > colours.iris.mean.x()) {
          sclera.push_back(p);
        }
      }
    }
  }
  colours.sclera = FitClass(sclera);
  for (const auto& [name, c] : {std::pair{"skin", &colours.skin}, std::pair{"iris", &colours.iris},
                                std::pair{"sclera", &colours.sclera}}) {
    if (c->samples < options.min_samples) {
      return FailedPrecondition(std::string("eye colours: only ") + std::to_string(c->samples) +
                                " " + name + " pixels (" + std::to_string(options.min_samples) +
                                " needed); the reference's eyes must be open and lit");
    }
  }
  const double blend_sq =
      colours.skin.MahalanobisSq(0.5 * (colours.iris.mean + colours.sclera.mean));
  if (blend_sq < options.min_blend_mahalanobis_sq) {
    return FailedPrecondition("eye colours: the blurred limbus, half iris and half sclera, is " +
                              std::to_string(std::sqrt(blend_sq)).substr(0, 4) +
                              " σ from the skin's colour, too close to tell the two apart");
  }
  return colours;
}

std::optional<Eigen::Vector2d> FitClippedIris(const cv::Mat& frontal_rgb, const EyeColours& colours,
                                              const Eigen::Vector2d& around_px, double search_px,
                                              double radius_px) {
  if (frontal_rgb.type() != CV_8UC3 || !(search_px > 0) || !(radius_px > 0)) return std::nullopt;
  const int kernel_half = static_cast<int>(std::ceil(radius_px)) + 1;
  const int margin = static_cast<int>(std::ceil(search_px)) + kernel_half + 1;
  const int cx = static_cast<int>(std::lround(around_px.x()));
  const int cy = static_cast<int>(std::lround(around_px.y()));
  const cv::Rect rect(cx - margin, cy - margin, 2 * margin + 1, 2 * margin + 1);
  if ((rect & cv::Rect(0, 0, frontal_rgb.cols, frontal_rgb.rows)) != rect) return std::nullopt;
  const cv::Mat lab = LabOf(frontal_rgb(rect));
  // Per pixel: the cost of lying inside the disc less that of lying outside it, and its label.
  cv::Mat inside_less_outside(lab.size(), CV_32F);
  cv::Mat iris_vote(lab.size(), CV_32F);
  for (int y = 0; y < lab.rows; ++y) {
    for (int x = 0; x < lab.cols; ++x) {
      const Eigen::Vector3d p = At(lab, x, y);
      const double skin = colours.skin.Cost(p), iris = colours.iris.Cost(p),
                   sclera = colours.sclera.Cost(p);
      inside_less_outside.at<float>(y, x) =
          static_cast<float>(std::min(iris, skin) - std::min(sclera, skin));
      iris_vote.at<float>(y, x) = iris < std::min(skin, sclera)   ? 1.0f
                                  : sclera < std::min(skin, iris) ? -1.0f
                                                                  : 0.0f;
    }
  }
  // The disc with an anti-aliased rim, so that the cost varies smoothly with the centre.
  cv::Mat disc(2 * kernel_half + 1, 2 * kernel_half + 1, CV_32F);
  for (int y = 0; y < disc.rows; ++y) {
    for (int x = 0; x < disc.cols; ++x) {
      const double r = std::hypot(x - kernel_half, y - kernel_half);
      disc.at<float>(y, x) = static_cast<float>(std::clamp(radius_px + 0.5 - r, 0.0, 1.0));
    }
  }
  cv::Mat cost, votes;
  cv::filter2D(inside_less_outside, cost, CV_32F, disc, cv::Point(-1, -1), 0, cv::BORDER_REPLICATE);
  cv::filter2D(iris_vote, votes, CV_32F, disc, cv::Point(-1, -1), 0, cv::BORDER_REPLICATE);
  const Eigen::Vector2d local = around_px - Eigen::Vector2d(rect.x, rect.y);
  int best_x = -1, best_y = -1;
  float best = 0;
  for (int y = 1; y + 1 < cost.rows; ++y) {
    for (int x = 1; x + 1 < cost.cols; ++x) {
      if ((Eigen::Vector2d(x, y) - local).norm() > search_px) continue;
      const float v = cost.at<float>(y, x);
      if (best_x < 0 || v < best) best = v, best_x = x, best_y = y;
    }
  }
  // Iris pixels less sclera pixels in the disc: at least a tenth of its area (the skin hides
  // at most about half of an iris in an open eye).
  const double min_votes = 0.1 * std::numbers::pi * radius_px * radius_px;
  if (best_x < 0 || !(votes.at<float>(best_y, best_x) > min_votes)) return std::nullopt;
  // Where the skin lets the disc slide (the cost flat along a direction), the middle of the
  // equally good centres: their mean, weighted by exp(−(cost − best) / kTieNats).
  constexpr double kTieNats = 2;
  Eigen::Vector2d tied_sum = Eigen::Vector2d::Zero();
  double weight_sum = 0, weight_sq_sum = 0;
  for (int y = 1; y + 1 < cost.rows; ++y) {
    for (int x = 1; x + 1 < cost.cols; ++x) {
      if ((Eigen::Vector2d(x, y) - local).norm() > search_px) continue;
      const double w = std::exp(-(cost.at<float>(y, x) - best) / kTieNats);
      tied_sum += w * Eigen::Vector2d(x, y);
      weight_sum += w;
      weight_sq_sum += w * w;
    }
  }
  const Eigen::Vector2d origin(rect.x, rect.y);
  if (weight_sum * weight_sum > 1.5 * weight_sq_sum) return origin + tied_sum / weight_sum;
  // A sharp minimum: to sub-pixel precision by a parabola through its neighbours.
  const auto at = [&](int x, int y) { return static_cast<double>(cost.at<float>(y, x)); };
  const auto offset = [](double minus, double centre, double plus) {
    const double curvature = minus - 2 * centre + plus;
    return curvature > 0 ? std::clamp(0.5 * (minus - plus) / curvature, -0.5, 0.5) : 0.0;
  };
  return origin +
         Eigen::Vector2d(best_x + offset(at(best_x - 1, best_y), best, at(best_x + 1, best_y)),
                         best_y + offset(at(best_x, best_y - 1), best, at(best_x, best_y + 1)));
}

}  // namespace ensemble::gaze
