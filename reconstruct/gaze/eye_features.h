// The eye features of the virtual frontal face image (the paper's Section 3.3, step 6): per eye
// the two ends of the eye opening (q_a, q_e) and the iris centre (q_c).
//
// The paper locates eye corners with an AAM, which needs trained data. Here the eye opening is
// found as what it looks like: the white of the eye, bright and unsaturated blobs, seed the
// search; the iris locator (eye_centre.h) finds the dark disc beside or inside them; along 72
// rays from the iris centre the white reaches out to the opening's edge (or the iris meets it
// directly). A circle fitted robustly (RANSAC, then least squares) to those ends is the opening,
// fixed to the head whichever way the eye turns; its ends along the image's rows are q_a
// (smaller u) and q_e (larger u).
//
// The two eyes are the two best openings of plausible size on either side of the symmetry
// plane's column, at about the same height.
#pragma once

#include <array>
#include <optional>

#include <opencv2/core/mat.hpp>

#include "core/status.h"
#include "reconstruct/gaze/eye_centre.h"
#include "reconstruct/gaze/eyeball.h"

namespace ensemble::gaze {

// How the iris and the opening are located once the white of the eye is found.
enum class EyeLocator {
  kEdges,     // the iris locator (eye_centre.h), then rays through the white: sharp images
  kDarkBlob,  // the darkest iris-sized blob (FindDarkBlob) and no opening: frontal images
              // rendered from the studio's views, whose blur hides the edges; EyeTracker
              // supplies head-fixed anchors in place of the corners
};

struct EyeFeatureOptions {
  double px_per_mm = 4;  // of the frontal image
  EyeLocator locator = EyeLocator::kEdges;
  // kDarkBlob: the iris radius the blob filter is tuned to, how far from the white of the eye
  // the iris may lie, and how much darker (grey levels) than its surround it must be.
  double iris_radius_mm = 5.75;
  double blob_search_radius_mm = 10;
  double min_blob_contrast = 20;
  // The white of the eye: saturation at most this, value (0–1) at least this.
  double sclera_max_saturation = 0.2;
  double sclera_min_value = 0.5;
  // The opening's radius (mm) and how far from the symmetry plane an eye's centre lies.
  double min_opening_radius_mm = 3, max_opening_radius_mm = 12;
  double min_eye_offset_mm = 18, max_eye_offset_mm = 45;
  double max_height_difference_mm = 8;  // between the two eyes' openings
  // The iris locator's options; unset: IrisLocatorOptions::ForScale(px_per_mm).
  std::optional<IrisLocatorOptions> iris;

  Status Validate() const;
};

struct EyeOpening {
  Eigen::Vector2d centre_px = Eigen::Vector2d::Zero();
  double radius_px = 0;
  double ray_support = 0;  // the share of rays ending in the white that end on the circle
};

struct FrontalEyes {
  // Per eye, in the order of the image's columns: [0] at the smaller u, [1] at the larger.
  std::array<EyeFeatures2d, 2> features;
  std::array<EyeOpening, 2> openings;
  std::array<IrisEstimate, 2> irises;
  bool found = false;  // both openings; a missing iris leaves that eye's confidence 0
};

// Finds both eyes in a frontal image (CV_8UC3 RGB) whose symmetry plane is the column
// `symmetry_column_px`. No eyes (closed, turned away, not in the image) is `found == false`,
// not an error; a wrong image type or bad options is.
Result<FrontalEyes> FindFrontalEyes(const cv::Mat& frontal_rgb, double symmetry_column_px,
                                    const EyeFeatureOptions& options = {});

}  // namespace ensemble::gaze
