#include "reconstruct/gaze/dark_blob.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

namespace ensemble::gaze {

std::optional<DarkBlob> FindDarkBlob(const cv::Mat& grey, const Eigen::Vector2d& around_px,
                                     double search_px, double radius_px) {
  if (grey.empty() || grey.type() != CV_8UC1 || !(search_px > 0) || !(radius_px > 0)) {
    return std::nullopt;
  }
  const double sigma = radius_px / std::sqrt(2.0);
  const int margin = static_cast<int>(std::ceil(search_px + 3 * sigma)) + 2;
  const int cx = static_cast<int>(std::lround(around_px.x()));
  const int cy = static_cast<int>(std::lround(around_px.y()));
  const cv::Rect rect = cv::Rect(cx - margin, cy - margin, 2 * margin + 1, 2 * margin + 1) &
                        cv::Rect(0, 0, grey.cols, grey.rows);
  if (rect.width < margin || rect.height < margin) return std::nullopt;
  cv::Mat window, blurred, log;
  grey(rect).convertTo(window, CV_32F);
  cv::GaussianBlur(window, blurred, cv::Size(), sigma, sigma, cv::BORDER_REPLICATE);
  cv::Laplacian(blurred, log, CV_32F, 1, sigma * sigma);

  const Eigen::Vector2d local = around_px - Eigen::Vector2d(rect.x, rect.y);
  int best_x = -1, best_y = -1;
  float best = 0;
  for (int y = 1; y + 1 < log.rows; ++y) {
    for (int x = 1; x + 1 < log.cols; ++x) {
      if ((Eigen::Vector2d(x, y) - local).norm() > search_px) continue;
      const float v = log.at<float>(y, x);
      if (v > best) best = v, best_x = x, best_y = y;
    }
  }
  if (best_x < 0) return std::nullopt;
  const auto at = [&](int x, int y) { return static_cast<double>(log.at<float>(y, x)); };
  const auto offset = [](double minus, double centre, double plus) {
    const double curvature = minus - 2 * centre + plus;
    return curvature < 0 ? std::clamp(0.5 * (minus - plus) / curvature, -0.5, 0.5) : 0.0;
  };
  DarkBlob blob;
  blob.centre_px = Eigen::Vector2d(
      rect.x + best_x + offset(at(best_x - 1, best_y), best, at(best_x + 1, best_y)),
      rect.y + best_y + offset(at(best_x, best_y - 1), best, at(best_x, best_y + 1)));
  blob.response = best;
  // Contrast from the unblurred window: the disc's core against the ring just outside it.
  double core = 0, ring = 0;
  int core_n = 0, ring_n = 0;
  const Eigen::Vector2d c = blob.centre_px - Eigen::Vector2d(rect.x, rect.y);
  for (int y = 0; y < window.rows; ++y) {
    for (int x = 0; x < window.cols; ++x) {
      const double r = (Eigen::Vector2d(x, y) - c).norm() / radius_px;
      if (r < 0.7) core += window.at<float>(y, x), ++core_n;
      if (r > 1.3 && r < 1.8) ring += window.at<float>(y, x), ++ring_n;
    }
  }
  if (core_n == 0 || ring_n == 0) return std::nullopt;
  blob.contrast = ring / ring_n - core / core_n;
  return blob;
}

}  // namespace ensemble::gaze
