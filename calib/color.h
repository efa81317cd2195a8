// Colour calibration: every camera corrected to look like one reference camera, from views of a
// 24-patch colour chart (the Macbeth ColorChecker layout).
//
// Cameras of one studio see the same shirt in different colours: each has its own channel gains,
// response curve and channel crosstalk. From a take in which the chart is moved in front of the
// cameras (the simulator's `colorchart` scene, or the same done in the real studio):
//   1. the chart is found in each camera's frames (OpenCV mcc, CCheckerDetector with MCC24), its
//      patch grid re-registered on the patches themselves (mcc's grid is often a fraction of a
//      patch off on rolled or oblique views) and each patch's mean colour measured; frames
//      where the chart is small, oblique or not sampled cleanly are skipped, and a camera's
//      patch colour is the median over its frames;
//   2. each camera gets a correction to the reference camera: both response curves are
//      linearized with a gamma fitted to the chart's six neutral patches, and a colour
//      correction matrix fitted by OpenCV's cv::ccm::ColorCorrectionModel (CIEDE2000 loss)
//      maps the camera's linear colours to the reference camera's;
//   3. the CIEDE2000 difference between each camera's patches and the reference camera's is
//      reported before and after the correction.
//
// Colours are RGB (not OpenCV's BGR), 0..255 on the 8-bit scale, as doubles. Patches are in
// the chart's published order, row by row from the top left: 0 dark skin ... 18 white ... 23
// black (ChartPatchName).
//
// The corrections file is OpenCV FileStorage YAML:
//   %YAML:1.0
//   reference_camera: 0
//   cameras:
//     - id: 3
//       source_gamma: 2.16       # linear = (dn / 255)^source_gamma, per channel
//       reference_gamma: 2.35    # dn' = 255 * clamp(linear', 0, 1)^(1 / reference_gamma)
//       ccm: !!opencv-matrix {rows: 3, cols: 3, dt: d, data: [...]}
//                                # linear' = [r g b] * ccm (3x3), or [r g b 1] * ccm (4x3)
// The reference camera's entry is the identity: both gammas its own fitted one, ccm = I.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "core/ids.h"
#include "core/image.h"
#include "core/status.h"

namespace ensemble::calib {

constexpr int kChartPatchCount = 24;
// The chart's neutral patches, white to black: what the response curves are fitted to.
constexpr int kFirstNeutralPatch = 18;

// One RGB colour per chart patch, 0..255.
using PatchColors = std::array<cv::Vec3d, kChartPatchCount>;

// The published sRGB values of the chart's patches (the values the simulator prints).
const PatchColors& ColorCheckerSrgb();
// "dark skin", ..., "black"; "?" outside 0..23.
std::string_view ChartPatchName(int patch);

// ---- Colour differences -------------------------------------------------------------------

struct Lab {
  double l = 0;
  double a = 0;
  double b = 0;
};

// CIELAB of an 8-bit sRGB colour (IEC 61966-2-1 transfer curve, D65 white, 2° observer):
// camera colours are compared as if they were sRGB, the usual convention for camera output.
Lab SrgbToLab(const cv::Vec3d& rgb_0_255);

// CIEDE2000 colour difference (kL = kC = kH = 1), as in Sharma, Wu and Dalal, "The CIEDE2000
// colour-difference formula: implementation notes, supplementary test data, and mathematical
// observations", Color Research and Application 30(1), 2005.
double Ciede2000(const Lab& x, const Lab& y);

// CIEDE2000 between two charts' patches, all 24 of them.
struct ChartDifference {
  double mean_de00 = 0;
  double max_de00 = 0;
  int worst_patch = -1;  // where the maximum is
};
ChartDifference CompareCharts(const PatchColors& measured, const PatchColors& target);

// ---- The chart in one image ---------------------------------------------------------------

struct ChartDetectionOptions {
  // Pixels mcc averages per patch (the central half of each patch): below this the chart is
  // too small (too far, or seen edge on) for a trustworthy mean.
  double min_patch_px = 16.0;
  // Angle between the chart's normal and the line of sight, estimated from the shape of the
  // detected box: steeper views are skipped (sampling regions creep towards patch borders).
  double max_obliquity_deg = 60.0;
  // A patch whose pixels spread more than this (standard deviation, 8-bit DN, any channel)
  // was sampled across a border: the detection is misregistered and the frame is skipped.
  double max_patch_stddev_dn = 12.0;

  Status Validate() const;
};

struct ChartView {
  // The outline of mcc's chart model in the image (corners: top left, top right, bottom right,
  // bottom left of the patch area), after re-registration.
  std::array<cv::Point2f, 4> box_px;
  PatchColors rgb;          // mean colour of each patch
  PatchColors stddev_dn;    // spread of each patch's pixels
  double min_patch_px = 0;  // the fewest pixels averaged in one patch
  double obliquity_deg = 0;
  double mcc_cost = 0;  // mcc's detection cost (lower is better)
};

struct ChartDetection {
  bool found = false;    // mcc found a chart
  std::string rejected;  // why a found chart is not used; empty when it is usable
  ChartView view;

  bool usable() const { return found && rejected.empty(); }
};

// Finds the chart in an RGB8 image and checks it against `options`. An image without a chart
// gives found = false, not an error; an image that is not RGB8 is an error.
Result<ChartDetection> DetectChart(const Image& rgb8, const ChartDetectionOptions& options);

// ---- Corrections --------------------------------------------------------------------------

// The shape of the colour correction matrix (cv::ccm::CCM_TYPE).
enum class CcmShape {
  k3x3,  // linear: gains and crosstalk, what a sensor with its black level removed differs by
  k4x3,  // affine: also an offset per channel, for cameras with a residual black level or flare
};
std::string_view CcmShapeName(CcmShape shape);  // "3x3", "4x3"
std::optional<CcmShape> CcmShapeFromName(std::string_view name);

struct CameraColorCorrection {
  CameraId camera;
  double source_gamma = 1.0;     // this camera's response: linear = (dn / 255)^source_gamma
  double reference_gamma = 1.0;  // the reference camera's: dn' = 255 * linear'^(1 / gamma)
  cv::Mat ccm = cv::Mat::eye(3, 3, CV_64F);  // CV_64F, 3x3 or 4x3; row vectors times ccm

  static CameraColorCorrection Identity(CameraId camera);
  bool IsIdentity() const;
  // One colour through the correction, RGB 0..255 in and out (clamped, not rounded).
  cv::Vec3d Apply(const cv::Vec3d& rgb_0_255) const;
};

// The correction applied to every pixel of an RGB8 image (rounded to the nearest DN).
Result<Image> ApplyColorCorrection(const Image& rgb8, const CameraColorCorrection& correction);

struct StudioColorCorrection {
  CameraId reference;
  std::vector<CameraColorCorrection> cameras;  // the reference's is the identity

  const CameraColorCorrection* Find(CameraId id) const;
};

Status WriteColorCorrection(const StudioColorCorrection& corrections, const std::string& path);
// Errors name the file, the entry and the field.
Result<StudioColorCorrection> ReadColorCorrection(const std::string& path);

// The gamma of a camera's response curve from its neutral patches against the chart's published
// values: log(dn / 255) = (log(linear) + log(gain per channel)) / gamma, by least squares over
// the neutral patches that are neither clipped (≥ saturated_dn) nor black.
Result<double> FitResponseGamma(const PatchColors& rgb, double saturated_dn = 250.0);

struct ColorFitOptions {
  CcmShape shape = CcmShape::k3x3;
  // Patches with a channel at or above this in the camera or the reference are clipped: they
  // say nothing about the response and are left out of the fit.
  double saturated_dn = 250.0;

  Status Validate() const;
};

// The correction that maps `camera_rgb` (the camera's chart) onto `reference_rgb` (the
// reference camera's chart). Fails when too few unclipped patches remain or the fit diverges.
Result<CameraColorCorrection> FitColorCorrection(CameraId camera, const PatchColors& camera_rgb,
                                                 const PatchColors& reference_rgb,
                                                 const ColorFitOptions& options);

// ---- A whole take -------------------------------------------------------------------------

struct ColorCalibOptions {
  std::optional<CameraId> reference;  // unset: the take's first camera
  int frame_step = 1;                 // read every n-th frame
  // Frames read per camera, spread evenly over the take (after frame_step); 0: all of them.
  int max_frames = 0;
  // When set, a camera that never saw the chart fails the whole run; otherwise it is reported
  // (with an error naming it) and left without a correction.
  bool require_every_camera = false;
  int threads = 0;  // cameras measured in parallel; 0: one per core
  ChartDetectionOptions detection;
  ColorFitOptions fit;

  Status Validate() const;
};

// What one camera saw of the chart.
struct CameraChartMeasurement {
  CameraId camera;
  int frames_read = 0;
  int frames_found = 0;                 // frames where mcc found a chart
  std::vector<FrameIndex> frames_used;  // ... and it passed the checks
  std::string first_rejection;          // the first reason a found chart was skipped, if any
  PatchColors rgb{};                    // per patch and channel: median over frames_used

  bool saw_chart() const { return !frames_used.empty(); }
};

struct CameraColorReport {
  CameraId camera;
  Status status;  // OK, or why this camera has no correction (the message names the camera)
  CameraChartMeasurement measurement;
  int patches_measured = 0;  // patches with a colour (all 24 when the chart was seen)
  int patches_fitted = 0;    // unclipped patches the correction was fitted to
  ChartDifference before;    // camera vs reference, as recorded
  ChartDifference after;     // corrected camera vs reference
};

struct ColorCalibResult {
  std::string take_dir;
  StudioColorCorrection corrections;       // cameras that saw the chart, reference included
  std::vector<CameraColorReport> cameras;  // every camera of the take, in the take's order
  double seconds = 0;

  const CameraColorReport* Find(CameraId id) const;
  // Mean of `before`/`after` mean ΔE00 over the corrected cameras other than the reference.
  double MeanBefore() const;
  double MeanAfter() const;
  // The summary `ensemble calib color --json` prints: per camera status, frames, patches and
  // ΔE00 before and after.
  nlohmann::json ToJson() const;
};

using ColorProgressFn = std::function<void(const std::string& message)>;

// Measures the chart in every camera of the take at `take_dir` (core/take.h; Bayer, Mono8 or
// RGB8 frames) and fits each camera's correction to the reference camera. Fails when the take
// holds no chart at all, when the reference camera never saw it, or (require_every_camera) when
// any camera never saw it. `progress` gets a line now and then (from worker threads, one at a
// time).
Result<ColorCalibResult> CalibrateColorFromTake(const std::string& take_dir,
                                                const ColorCalibOptions& options,
                                                const ColorProgressFn& progress = {});

}  // namespace ensemble::calib
