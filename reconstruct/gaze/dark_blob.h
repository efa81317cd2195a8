// The darkest blob of a given size near a point: the iris of a blurred frontal image.
//
// The studio's views see the face at about 0.35 px/mm, so the iris (5.75 mm radius) spans about
// 2 pixels of radius in each view, and the frontal image, however finely rendered, carries that
// blur: the limbus has no edge left to follow. What survives is a dark disc, and the
// scale-normalized Laplacian of Gaussian at σ = r/√2 peaks at the centre of a dark disc of
// radius r whatever the blur (Lindeberg's blob detector). The peak is taken to sub-pixel
// precision by a quadratic through its 3 × 3 neighbourhood. Where the skin hides part of the
// iris, the blob is the centre of what shows; clipped_iris.h refines it.
#pragma once

#include <optional>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

namespace ensemble::gaze {

struct DarkBlob {
  Eigen::Vector2d centre_px = Eigen::Vector2d::Zero();  // pixel centres at integers
  double response = 0;  // σ²·∇²G at the peak (grey levels): larger for a darker, crisper disc
  double contrast = 0;  // the ring around the disc (1.3–1.8 r) less the disc's core (< 0.7 r)
};

// The blob of radius `radius_px` in `grey` (CV_8UC1) whose centre lies within `search_px` of
// `around_px`; nullopt when the search window leaves the image or nothing is darker than its
// surround there.
std::optional<DarkBlob> FindDarkBlob(const cv::Mat& grey, const Eigen::Vector2d& around_px,
                                     double search_px, double radius_px);

}  // namespace ensemble::gaze
