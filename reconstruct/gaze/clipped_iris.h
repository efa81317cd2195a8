// The iris centre of an eye whose iris the skin partly hides: a disc of known radius fitted to
// the pixels that show iris or sclera, the skin counting for neither.
//
// A dark blob's centre (dark_blob.h) is the centre of the part of the iris that shows. Where the
// eye turns towards the nose, the eye opening (the simulator's: where the eyeball stands out of
// the head, 3.7 mm from the eye's axis on the nasal side against the iris's 5.75 mm) hides up
// to half of the iris, and that centre lags the iris's by 1–2 mm: 5–10° of gaze. What the skin
// hides says nothing about where the iris is; what the sclera shows does. So each pixel of the
// frontal image is given a cost for lying inside the iris disc and one for lying outside it:
//   inside:  min(c_iris, c_skin)    outside: min(c_sclera, c_skin)
// with c_k the negative log-likelihood of its colour under class k, a Gaussian in CIE L*a*b*
// learned per actor on a straight-ahead frame (EyeColours). A skin pixel costs the same either
// way, an iris pixel pulls the disc over itself and a sclera pixel pushes it away. The disc's cost
// at every centre is one convolution of the difference with the disc, and the centre is its
// minimum, to sub-pixel precision by a quadratic through its 3 × 3 neighbourhood; where the
// skin lets the disc slide (a flat minimum), the mean of the equally good centres, which on
// the tests' eyes cut the worst error to a third (1.6 → 0.5 px at 2 px/mm).
//
// It needs the limbus to stand out from the skin. Blurred (the studio's views see 0.35 px/mm),
// the limbus is a blend of iris and sclera, and a brown iris's blend is the colour of skin: the
// simulator's actor A (iris albedo 0.25/0.15/0.07) has it 2.8 σ from the skin class, so the
// disc slides by the blur's width under the skin. LearnEyeColours refuses such an actor and
// the dark blob stands (RegisterEyeAnchors). Actor B's blue iris has it 6 σ away.
//
// Not yet the default (EyeAnchorOptions::clipped_iris): over the handshake it brings B's left
// eye's p90 from 12.2° to 6.7°, but on B's separately captured demo take the sclera class
// learned on the reference is four times as broad, bright skin passes for sclera, and the right
// eye's disc goes 1.5 mm astray (docs/decisions.md).
#pragma once

#include <array>
#include <optional>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "core/status.h"

namespace ensemble::gaze {

// One colour class: a Gaussian in L*a*b* (L in [0, 100]).
struct ColourClass {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d information = Eigen::Matrix3d::Identity();  // the covariance's inverse
  double log_det_covariance = 0;
  int samples = 0;

  double MahalanobisSq(const Eigen::Vector3d& lab) const;
  // −log of the density (less a constant), with the squared Mahalanobis distance capped at
  // kMaxMahalanobisSq so that a highlight or the pupil does not outweigh a region.
  double Cost(const Eigen::Vector3d& lab) const;
  static constexpr double kMaxMahalanobisSq = 16;
};

struct EyeColours {
  ColourClass skin, iris, sclera;
};

struct EyeColourOptions {
  double iris_core_fraction = 0.5;     // iris samples: within this fraction of its radius
  double sclera_inner_fraction = 1.3;  // sclera candidates: beyond this many iris radii …
  double eye_radius_mm = 10;           // … and within this of the iris centre
  // A sclera candidate is neither skin nor iris: its squared Mahalanobis distance to both
  // classes is above this.
  double min_other_mahalanobis_sq = 9;
  int min_samples = 20;  // per class
  // The limbus, blurred, is a blend of iris and sclera; where that blend looks like skin (a brown
  // iris: its squared Mahalanobis distance to the skin class is below this), the fit cannot see
  // the limbus and LearnEyeColours fails.
  double min_blend_mahalanobis_sq = 16;
};

// The three classes from one frontal image (CV_8UC3, RGB) of an actor looking straight ahead:
// skin where `skin_mask` (CV_8UC1, same size) is non-zero, iris within a core of the two iris
// discs (centres and radius in pixels), sclera around them where the colour is neither.
// FailedPrecondition when a class has too few samples (no sclera shows, e.g. a closed eye) or
// the limbus's blend is too near the skin's colour (see above).
Result<EyeColours> LearnEyeColours(const cv::Mat& frontal_rgb, const cv::Mat& skin_mask,
                                   const std::array<Eigen::Vector2d, 2>& iris_centres_px,
                                   double iris_radius_px, double px_per_mm,
                                   const EyeColourOptions& options = {});

// The centre of the disc of `radius_px` within `search_px` of `around_px` that best explains the
// colours of `frontal_rgb` (CV_8UC3, RGB) as iris inside, sclera outside, skin anywhere; nullopt
// when the window leaves the image or the best disc's iris pixels outnumber its sclera pixels by
// less than a tenth of its area.
std::optional<Eigen::Vector2d> FitClippedIris(const cv::Mat& frontal_rgb, const EyeColours& colours,
                                              const Eigen::Vector2d& around_px, double search_px,
                                              double radius_px);

}  // namespace ensemble::gaze
