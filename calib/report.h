// The calibration report: what a studio calibration achieved and where it is weak, as one
// self-contained HTML page for the operator and the same figures as JSON for scripts and CI.
//
//   dir/index.html   inline CSS and inline SVG only: no script, no font, nothing fetched, so it
//                    opens offline on any machine and can be mailed as one file
//   dir/report.json  {"format": "ensemble-calibration-report", "version": 1, ...}
//
// The page shows, in this order:
//   - Findings: every problem the figures reveal, in words, first (cameras left unconnected,
//     cameras whose RMS is far above the others', cameras that lost many corners as outliers,
//     images whose corners cover little of the frame).
//   - Summary: cameras calibrated and unconnected, board poses, overall RMS and residual σ, the
//     reference camera, how the world frame was set and the floor fit's RMS, stage timings and
//     Ceres' own summary line.
//   - Per camera: views, corners, outliers, RMS and the residuals' median / 95th percentile / max,
//     fx fy cx cy k1 k2 p1 p2 k3 with ±3σ (printed to the digits the 3σ supports), and the 3σ of
//     the camera centre in mm (largest principal axis, and x / y / z).
//   - Residual histograms, one per camera, on a common px axis with the RMS marked; residuals past
//     the axis are counted in an overflow bar, never dropped.
//   - Board coverage, one map per camera image: every corner used as a dot on the image rectangle,
//     over a coarse grid shaded by corner count, with empty cells marked and the covered fraction.
//   - The co-visibility graph: cameras placed by their calibrated centres seen from above (world
//     x right, y up), unconnected cameras in a row aside, edges as wide as their shared views, the
//     spanning-tree edges highlighted; and the table of edges.
//   - The outliers removed, worst first, capped at kMaxOutliersListed (report.json lists them all).
//
// Every uncertainty is the formal, linearised one of the bundle adjustment, scaled by the residual
// σ: it says how well the data pin the parameters down under the model, not how wrong the model
// is; camera centres are uncertain relative to the reference camera, which fixes the gauge.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "calib/calibrate.h"
#include "core/status.h"

namespace ensemble::calib {

// Outliers listed on the page (the worst ones); report.json has every outlier.
inline constexpr int kMaxOutliersListed = 200;

// A camera is flagged when its RMS exceeds kRmsFlagRatio times the median RMS of the other
// cameras and that median by at least kRmsFlagMinExcessPx (so 0.05 px against 0.02 px is not a
// problem).
inline constexpr double kRmsFlagRatio = 2.0;
inline constexpr double kRmsFlagMinExcessPx = 0.1;

// The coverage grid over each image, and the covered fraction under which an image is flagged
// (lens distortion is extrapolated, not measured, where no corner was seen).
inline constexpr int kCoverageColumns = 8;
inline constexpr int kCoverageRows = 6;
inline constexpr double kLowCoverageFraction = 0.5;

// A camera is flagged when more than this fraction of its corners were removed as outliers.
inline constexpr double kHighOutlierFraction = 0.05;

// The 3σ extent of a camera centre's uncertainty, mm.
struct CentreUncertaintyMm {
  double largest_axis = 0;  // along the covariance's largest principal axis
  Eigen::Vector3d per_axis = Eigen::Vector3d::Zero();  // along world x, y, z
};

// 3σ in mm from a centre covariance in m² (negative eigenvalues from rounding count as zero).
CentreUncertaintyMm CentreUncertainty3Sigma(const Eigen::Matrix3d& centre_covariance_m2);

// Corner counts over a columns × rows grid laid on the image (row-major, row 0 at the top).
struct CoverageGrid {
  int columns = 0;
  int rows = 0;
  std::vector<int> counts;

  int Count(int column, int row) const { return counts[row * columns + column]; }
  int MaxCount() const;
  // The fraction of cells holding at least one corner, 0..1 (0 for an empty grid).
  double CoveredFraction() const;
};

// Counts the camera's corners per cell; corners off the image count in the nearest border cell.
// An image of unknown size (width_px or height_px <= 0) gives an empty grid.
CoverageGrid ComputeCoverage(const CameraReport& camera, int columns = kCoverageColumns,
                             int rows = kCoverageRows);

// Whether the camera at `index` has an RMS far above the others' (see kRmsFlagRatio).
bool RmsFarAboveOthers(const std::vector<CameraReport>& cameras, std::size_t index);

// Writes dir/index.html and dir/report.json (creating `dir` when needed; files already there are
// replaced whole, never left half-written). Fails with kIoError, naming the path, when the
// directory cannot be created or a file cannot be written.
Status WriteCalibrationReport(const CalibrationReport& report, const std::string& dir);

}  // namespace ensemble::calib
