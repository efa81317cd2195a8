#include "calib/color.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <mutex>
#include <numbers>
#include <set>
#include <sstream>
#include <thread>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/mcc.hpp>
#include <opencv2/mcc/ccm.hpp>

#include "core/take.h"

namespace ensemble::calib {

namespace {

constexpr double kDegPerRad = 180.0 / std::numbers::pi;

std::string Num(double value, int decimals = 2) {
  std::ostringstream out;
  out.setf(std::ios::fixed);
  out.precision(decimals);
  out << value;
  return out.str();
}

double SrgbToLinear(double v01) {
  return v01 <= 0.04045 ? v01 / 12.92 : std::pow((v01 + 0.055) / 1.055, 2.4);
}

double Median(std::vector<double>& values) {
  const std::size_t n = values.size();
  ENSEMBLE_CHECK(n > 0, "median of nothing");
  std::nth_element(values.begin(), values.begin() + n / 2, values.end());
  const double upper = values[n / 2];
  if (n % 2 == 1) return upper;
  return 0.5 * (upper + *std::max_element(values.begin(), values.begin() + n / 2));
}

bool Clipped(const cv::Vec3d& rgb, double saturated_dn) {
  return rgb[0] >= saturated_dn || rgb[1] >= saturated_dn || rgb[2] >= saturated_dn;
}

// cv::mcc's MCC24 chart model, in its own units: a 16.75 × 11.25 box holding 6 × 4 patches of
// 2.5 units on a 2.75-unit square grid; patch k = row * 6 + column is centred at
// (1.5 + 2.75 column, 1.5 + 2.75 row). mcc's box corners are the model's, in this order.
constexpr double kModelWidth = 16.75, kModelHeight = 11.25;
constexpr double kModelPitch = 2.75, kModelFirstCentre = 1.5, kModelPatch = 2.5;
const std::array<cv::Point2f, 4> kModelBox = {cv::Point2f(0, 0), cv::Point2f(16.75f, 0),
                                              cv::Point2f(16.75f, 11.25f), cv::Point2f(0, 11.25f)};

cv::Point2d ModelCentre(int patch) {
  return {kModelFirstCentre + kModelPitch * (patch % 6),
          kModelFirstCentre + kModelPitch * (patch / 6)};
}

cv::Point2d Map(const cv::Matx33d& h, const cv::Point2d& p) {
  const cv::Vec3d q = h * cv::Vec3d(p.x, p.y, 1.0);
  return {q[0] / q[2], q[1] / q[2]};
}

// The angle between the chart's normal and the line of sight, from the chart's outline (model
// corners in order: top left, top right, bottom right, bottom left). Under a locally affine
// projection the chart's two axes, scaled to equal length, map to the columns of a 2×2 matrix
// whose singular values are in the ratio cos(angle).
double ObliquityDeg(const std::array<cv::Point2f, 4>& box) {
  const cv::Point2f across = 0.5f * ((box[1] - box[0]) + (box[2] - box[3]));
  const cv::Point2f down = 0.5f * ((box[3] - box[0]) + (box[2] - box[1]));
  constexpr double kAspect = kModelWidth / kModelHeight;
  const cv::Matx22d m(across.x, kAspect * down.x, across.y, kAspect * down.y);
  cv::Mat w;
  cv::SVD::compute(cv::Mat(m), w, cv::SVD::NO_UV);
  const double s_max = w.at<double>(0), s_min = w.at<double>(1);
  if (s_max <= 0) return 90.0;
  return std::acos(std::clamp(s_min / s_max, 0.0, 1.0)) * kDegPerRad;
}

// Re-registers the patch grid on the patches themselves. mcc finds the chart and its orientation
// reliably, but its grid is often a fraction of a patch off when the chart is rolled or seen at
// an angle (its samples then straddle patch borders). The patches are bright blobs on the dark
// card: their centroids, matched to the model's patch centres, give a least-squares homography.
// Returns image_from_model, or the reason it cannot be trusted.
Result<cv::Matx33d> RegisterPatches(const cv::Mat& rgb, const std::array<cv::Point2f, 4>& box) {
  cv::Matx33d image_from_model = cv::getPerspectiveTransform(kModelBox.data(), box.data());
  std::vector<cv::Point> outline(box.begin(), box.end());
  const double box_area =
      std::abs(cv::contourArea(std::vector<cv::Point2f>(box.begin(), box.end())));
  const double pitch_px = std::sqrt(box_area / (kModelWidth * kModelHeight)) * kModelPitch;
  if (!(pitch_px >= 4)) return FailedPrecondition("too small: patches under 4 px apart");
  const int margin = static_cast<int>(std::ceil(pitch_px));
  const cv::Rect roi =
      (cv::boundingRect(outline) + cv::Size(2 * margin, 2 * margin) - cv::Point(margin, margin)) &
      cv::Rect(0, 0, rgb.cols, rgb.rows);
  if (roi.width < 3 || roi.height < 3)
    return FailedPrecondition("the chart lies outside the image");
  cv::Mat gray;
  cv::cvtColor(rgb(roi), gray, cv::COLOR_RGB2GRAY);
  for (auto& p : outline) p -= roi.tl();

  // A patch pixel is clearly above the card's level (a low percentile inside the outline: the
  // gaps between the patches are card) and above the mean of its surroundings one patch wide,
  // which separates patches even where blur has lifted the thin gaps between them.
  cv::Mat inside = cv::Mat::zeros(gray.size(), CV_8U);
  cv::fillConvexPoly(inside, outline, cv::Scalar(255));
  int histogram[256] = {};
  int count = 0;
  for (int y = 0; y < gray.rows; ++y) {
    for (int x = 0; x < gray.cols; ++x) {
      if (inside.at<std::uint8_t>(y, x)) {
        ++histogram[gray.at<std::uint8_t>(y, x)];
        ++count;
      }
    }
  }
  int card = 0;
  for (int seen = 0; card < 255 && seen + histogram[card] < count / 20; ++card)
    seen += histogram[card];
  cv::Mat bright = gray > card + 12, above_surroundings;
  const int block = std::max(3, static_cast<int>(std::lround(pitch_px)) | 1);
  cv::adaptiveThreshold(gray, above_surroundings, 255, cv::ADAPTIVE_THRESH_MEAN_C,
                        cv::THRESH_BINARY, block, 0);
  bright &= above_surroundings;
  cv::erode(bright, bright, cv::Mat());  // cut the thin bridges demosaicing leaves across gaps
  cv::Mat labels, stats, centroids;
  const int blobs = cv::connectedComponentsWithStats(bright, labels, stats, centroids, 4);
  const double patch_area = box_area / kChartPatchCount;
  std::vector<cv::Point2d> candidates;
  for (int b = 1; b < blobs; ++b) {
    const double area = stats.at<int>(b, cv::CC_STAT_AREA);
    if (area < 0.1 * patch_area || area > patch_area) continue;  // a patch is smaller than its cell
    candidates.emplace_back(centroids.at<double>(b, 0) + roi.x, centroids.at<double>(b, 1) + roi.y);
  }

  // Match in model units, where every patch is one pitch from its neighbours however the chart
  // is turned; refit and rematch until the matches settle.
  std::vector<cv::Point2d> model_points, image_points;
  for (int round = 0; round < 4; ++round) {
    const cv::Matx33d model_from_image = image_from_model.inv();
    std::array<int, kChartPatchCount> best;
    std::array<double, kChartPatchCount> best_d;
    best.fill(-1);
    best_d.fill(0.4 * kModelPitch);
    for (std::size_t c = 0; c < candidates.size(); ++c) {
      const cv::Point2d m = Map(model_from_image, candidates[c]);
      const int column = static_cast<int>(std::lround((m.x - kModelFirstCentre) / kModelPitch));
      const int row = static_cast<int>(std::lround((m.y - kModelFirstCentre) / kModelPitch));
      if (column < 0 || column > 5 || row < 0 || row > 3) continue;
      const int patch = row * 6 + column;
      const double d = cv::norm(m - ModelCentre(patch));
      if (d < best_d[patch]) {
        best_d[patch] = d;
        best[patch] = static_cast<int>(c);
      }
    }
    model_points.clear();
    image_points.clear();
    for (int p = 0; p < kChartPatchCount; ++p) {
      if (best[p] < 0) continue;
      model_points.push_back(ModelCentre(p));
      image_points.push_back(candidates[best[p]]);
    }
    if (model_points.size() < 8) {
      return FailedPrecondition("only " + std::to_string(model_points.size()) +
                                " of 24 patches could be located on the card");
    }
    // Every row and column must hold a located patch: the grid is then interpolated, never
    // extrapolated, from the patches found.
    std::set<double> rows, columns;
    for (const auto& m : model_points) {
      rows.insert(m.y);
      columns.insert(m.x);
    }
    if (rows.size() < 4 || columns.size() < 6) {
      return FailedPrecondition("the located patches miss a whole row or column of the chart");
    }
    const cv::Mat h = cv::findHomography(model_points, image_points, 0);
    if (h.empty()) return FailedPrecondition("the located patches do not form a grid");
    image_from_model = cv::Matx33d(h);
  }
  double sum2 = 0;
  for (std::size_t i = 0; i < model_points.size(); ++i)
    sum2 += std::pow(cv::norm(Map(image_from_model, model_points[i]) - image_points[i]), 2);
  const double rms_px = std::sqrt(sum2 / model_points.size());
  if (rms_px > 0.15 * pitch_px) {
    return FailedPrecondition("the located patches are off the grid by " + Num(rms_px, 1) +
                              " px rms");
  }
  return image_from_model;
}

// Mean and spread of the central half of each patch (what mcc samples too).
void SamplePatches(const cv::Mat& rgb, const cv::Matx33d& image_from_model, ChartView* view) {
  view->min_patch_px = 1e30;
  for (int p = 0; p < kChartPatchCount; ++p) {
    const cv::Point2d c = ModelCentre(p);
    const double h = 0.25 * kModelPatch;
    std::vector<cv::Point2d> corners;
    for (const cv::Point2d& corner : {c + cv::Point2d(-h, -h), c + cv::Point2d(h, -h),
                                      c + cv::Point2d(h, h), c + cv::Point2d(-h, h)})
      corners.push_back(Map(image_from_model, corner));
    double x0 = 1e30, y0 = 1e30, x1 = -1e30, y1 = -1e30;
    for (const auto& q : corners) {
      x0 = std::min(x0, q.x), y0 = std::min(y0, q.y), x1 = std::max(x1, q.x),
      y1 = std::max(y1, q.y);
    }
    const cv::Rect roi =
        cv::Rect(
            cv::Point(static_cast<int>(std::floor(x0)), static_cast<int>(std::floor(y0))),
            cv::Point(static_cast<int>(std::ceil(x1)) + 1, static_cast<int>(std::ceil(y1)) + 1)) &
        cv::Rect(0, 0, rgb.cols, rgb.rows);
    int pixels = 0;
    cv::Scalar mean(0, 0, 0), stddev(0, 0, 0);
    if (!roi.empty()) {
      // Sub-pixel polygon (4 fractional bits), so that the sampled area follows the grid exactly.
      constexpr int kShift = 4;
      std::vector<cv::Point> polygon;
      for (const auto& q : corners) {
        polygon.emplace_back(static_cast<int>(std::lround((q.x - roi.x) * (1 << kShift))),
                             static_cast<int>(std::lround((q.y - roi.y) * (1 << kShift))));
      }
      cv::Mat mask = cv::Mat::zeros(roi.size(), CV_8U);
      cv::fillConvexPoly(mask, polygon, cv::Scalar(255), cv::LINE_8, kShift);
      pixels = cv::countNonZero(mask);
      if (pixels > 0) cv::meanStdDev(rgb(roi), mean, stddev, mask);
    }
    view->rgb[p] = cv::Vec3d(mean[0], mean[1], mean[2]);
    view->stddev_dn[p] = cv::Vec3d(stddev[0], stddev[1], stddev[2]);
    view->min_patch_px = std::min<double>(view->min_patch_px, pixels);
  }
}

}  // namespace

// ---- The chart ----------------------------------------------------------------------------

const PatchColors& ColorCheckerSrgb() {
  static const PatchColors colors = {
      cv::Vec3d(115, 82, 68),   cv::Vec3d(194, 150, 130), cv::Vec3d(98, 122, 157),
      cv::Vec3d(87, 108, 67),   cv::Vec3d(133, 128, 177), cv::Vec3d(103, 189, 170),
      cv::Vec3d(214, 126, 44),  cv::Vec3d(80, 91, 166),   cv::Vec3d(193, 90, 99),
      cv::Vec3d(94, 60, 108),   cv::Vec3d(157, 188, 64),  cv::Vec3d(224, 163, 46),
      cv::Vec3d(56, 61, 150),   cv::Vec3d(70, 148, 73),   cv::Vec3d(175, 54, 60),
      cv::Vec3d(231, 199, 31),  cv::Vec3d(187, 86, 149),  cv::Vec3d(8, 133, 161),
      cv::Vec3d(243, 243, 242), cv::Vec3d(200, 200, 200), cv::Vec3d(160, 160, 160),
      cv::Vec3d(122, 122, 121), cv::Vec3d(85, 85, 85),    cv::Vec3d(52, 52, 52)};
  return colors;
}

std::string_view ChartPatchName(int patch) {
  static constexpr std::array<std::string_view, kChartPatchCount> kNames = {
      "dark skin", "light skin",    "blue sky",     "foliage",   "blue flower",  "bluish green",
      "orange",    "purplish blue", "moderate red", "purple",    "yellow green", "orange yellow",
      "blue",      "green",         "red",          "yellow",    "magenta",      "cyan",
      "white",     "neutral 8",     "neutral 6.5",  "neutral 5", "neutral 3.5",  "black"};
  return patch >= 0 && patch < kChartPatchCount ? kNames[patch] : "?";
}

// ---- Colour differences -------------------------------------------------------------------

Lab SrgbToLab(const cv::Vec3d& rgb_0_255) {
  const double r = SrgbToLinear(rgb_0_255[0] / 255.0);
  const double g = SrgbToLinear(rgb_0_255[1] / 255.0);
  const double b = SrgbToLinear(rgb_0_255[2] / 255.0);
  // IEC 61966-2-1 primaries; the white point is the matrix's row sums, so that grey has a = b = 0.
  const double x = 0.4124564 * r + 0.3575761 * g + 0.1804375 * b;
  const double y = 0.2126729 * r + 0.7151522 * g + 0.0721750 * b;
  const double z = 0.0193339 * r + 0.1191920 * g + 0.9503041 * b;
  constexpr double kXn = 0.4124564 + 0.3575761 + 0.1804375;
  constexpr double kYn = 0.2126729 + 0.7151522 + 0.0721750;
  constexpr double kZn = 0.0193339 + 0.1191920 + 0.9503041;
  auto f = [](double t) {
    constexpr double kDelta = 6.0 / 29.0;
    return t > kDelta * kDelta * kDelta ? std::cbrt(t) : t / (3 * kDelta * kDelta) + 4.0 / 29.0;
  };
  const double fx = f(x / kXn), fy = f(y / kYn), fz = f(z / kZn);
  return {116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)};
}

double Ciede2000(const Lab& x, const Lab& y) {
  // Variable names follow Sharma et al. 2005, equations (2)-(22); angles in degrees.
  const double c1 = std::hypot(x.a, x.b), c2 = std::hypot(y.a, y.b);
  const double c_bar = 0.5 * (c1 + c2);
  const double c_bar7 = std::pow(c_bar, 7);
  const double pow25_7 = std::pow(25.0, 7);
  const double g = 0.5 * (1 - std::sqrt(c_bar7 / (c_bar7 + pow25_7)));
  const double a1p = (1 + g) * x.a, a2p = (1 + g) * y.a;
  const double c1p = std::hypot(a1p, x.b), c2p = std::hypot(a2p, y.b);
  auto hue = [](double b, double ap) {
    if (b == 0 && ap == 0) return 0.0;
    const double h = std::atan2(b, ap) * kDegPerRad;
    return h < 0 ? h + 360.0 : h;
  };
  const double h1p = hue(x.b, a1p), h2p = hue(y.b, a2p);

  const double dl = y.l - x.l;
  const double dc = c2p - c1p;
  double dh = 0;
  if (c1p * c2p != 0) {
    dh = h2p - h1p;
    if (dh > 180) dh -= 360;
    if (dh < -180) dh += 360;
  }
  const double dH = 2 * std::sqrt(c1p * c2p) * std::sin(dh / 2 / kDegPerRad);

  const double l_bar = 0.5 * (x.l + y.l);
  const double c_bar_p = 0.5 * (c1p + c2p);
  double h_bar = h1p + h2p;
  if (c1p * c2p != 0) {
    if (std::abs(h1p - h2p) <= 180) {
      h_bar = 0.5 * (h1p + h2p);
    } else if (h1p + h2p < 360) {
      h_bar = 0.5 * (h1p + h2p + 360);
    } else {
      h_bar = 0.5 * (h1p + h2p - 360);
    }
  }
  auto cosd = [](double deg) { return std::cos(deg / kDegPerRad); };
  const double t = 1 - 0.17 * cosd(h_bar - 30) + 0.24 * cosd(2 * h_bar) +
                   0.32 * cosd(3 * h_bar + 6) - 0.20 * cosd(4 * h_bar - 63);
  const double d_theta = 30 * std::exp(-std::pow((h_bar - 275) / 25, 2));
  const double c_bar_p7 = std::pow(c_bar_p, 7);
  const double rc = 2 * std::sqrt(c_bar_p7 / (c_bar_p7 + pow25_7));
  const double l50 = (l_bar - 50) * (l_bar - 50);
  const double sl = 1 + 0.015 * l50 / std::sqrt(20 + l50);
  const double sc = 1 + 0.045 * c_bar_p;
  const double sh = 1 + 0.015 * c_bar_p * t;
  const double rt = -std::sin(2 * d_theta / kDegPerRad) * rc;
  const double tl = dl / sl, tc = dc / sc, th = dH / sh;
  return std::sqrt(tl * tl + tc * tc + th * th + rt * tc * th);
}

ChartDifference CompareCharts(const PatchColors& measured, const PatchColors& target) {
  ChartDifference d;
  for (int i = 0; i < kChartPatchCount; ++i) {
    const double de = Ciede2000(SrgbToLab(measured[i]), SrgbToLab(target[i]));
    d.mean_de00 += de / kChartPatchCount;
    if (de > d.max_de00 || d.worst_patch < 0) {
      d.max_de00 = de;
      d.worst_patch = i;
    }
  }
  return d;
}

// ---- The chart in one image ---------------------------------------------------------------

Status ChartDetectionOptions::Validate() const {
  if (!(min_patch_px >= 1))
    return InvalidArgument("chart detection: min_patch_px must be at least 1 pixel, got " +
                           Num(min_patch_px));
  if (!(max_obliquity_deg > 0 && max_obliquity_deg <= 90))
    return InvalidArgument("chart detection: max_obliquity_deg must be in (0, 90], got " +
                           Num(max_obliquity_deg));
  if (!(max_patch_stddev_dn > 0))
    return InvalidArgument("chart detection: max_patch_stddev_dn must be positive, got " +
                           Num(max_patch_stddev_dn));
  return Status::Ok();
}

Result<ChartDetection> DetectChart(const Image& rgb8, const ChartDetectionOptions& options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  if (rgb8.format() != PixelFormat::kRGB8 || rgb8.empty()) {
    return InvalidArgument("chart detection needs an RGB8 image, got " +
                           std::string(PixelFormatName(rgb8.format())) +
                           " (convert Bayer frames with ToRgb8)");
  }
  ChartDetection detection;
  cv::Mat bgr;
  cv::cvtColor(rgb8.AsMat(), bgr, cv::COLOR_RGB2BGR);  // mcc reads BGR
  cv::Ptr<cv::mcc::CCheckerDetector> detector = cv::mcc::CCheckerDetector::create();
  try {
    if (!detector->process(bgr, cv::mcc::MCC24, /*nc=*/1)) return detection;
  } catch (const cv::Exception& e) {
    // One odd frame must not end a calibration: it is reported and skipped like a bad view.
    detection.found = true;
    detection.rejected = std::string("the mcc chart detector failed: ") + e.what();
    return detection;
  }
  const cv::Ptr<cv::mcc::CChecker> checker = detector->getBestColorChecker();
  if (!checker) return detection;
  detection.found = true;
  ChartView& view = detection.view;
  const std::vector<cv::Point2f> box = checker->getBox();
  if (box.size() != 4) {
    detection.rejected =
        "the detector returned an outline with " + std::to_string(box.size()) + " corners";
    return detection;
  }
  std::copy(box.begin(), box.end(), view.box_px.begin());
  view.mcc_cost = checker->getCost();
  const cv::Mat rgb = rgb8.AsMat();
  try {
    auto registered = RegisterPatches(rgb, view.box_px);
    if (!registered.ok()) {
      detection.rejected = registered.status().message();
      return detection;
    }
    for (int i = 0; i < 4; ++i) {
      const cv::Point2d corner = Map(*registered, cv::Point2d(kModelBox[i]));
      view.box_px[i] = cv::Point2f(static_cast<float>(corner.x), static_cast<float>(corner.y));
    }
    SamplePatches(rgb, *registered, &view);
  } catch (const cv::Exception& e) {
    // A degenerate outline can make OpenCV's geometry refuse: that view is unusable, no more.
    detection.rejected = std::string("the patches could not be registered: ") + e.what();
    return detection;
  }
  view.obliquity_deg = ObliquityDeg(view.box_px);
  double max_stddev = 0;
  int worst = 0;
  for (int p = 0; p < kChartPatchCount; ++p) {
    for (int c = 0; c < 3; ++c) {
      if (view.stddev_dn[p][c] > max_stddev) {
        max_stddev = view.stddev_dn[p][c];
        worst = p;
      }
    }
  }

  if (view.min_patch_px < options.min_patch_px) {
    detection.rejected = "too small: " + Num(view.min_patch_px, 0) + " px sampled per patch (< " +
                         Num(options.min_patch_px, 0) + ")";
  } else if (view.obliquity_deg > options.max_obliquity_deg) {
    detection.rejected = "too oblique: seen " + Num(view.obliquity_deg, 0) +
                         "° off its normal (> " + Num(options.max_obliquity_deg, 0) + "°)";
  } else if (max_stddev > options.max_patch_stddev_dn) {
    detection.rejected = "misregistered: patch '" + std::string(ChartPatchName(worst)) +
                         "' spreads " + Num(max_stddev, 1) + " DN (> " +
                         Num(options.max_patch_stddev_dn, 1) + ")";
  } else {
    // The neutral row must darken from white to black: anything else is a chart read in the
    // wrong orientation or a false detection.
    for (int p = kFirstNeutralPatch; p + 1 < kChartPatchCount; ++p) {
      const double here = cv::sum(view.rgb[p])[0], next = cv::sum(view.rgb[p + 1])[0];
      if (!(here > next)) {
        detection.rejected = "the neutral patches do not darken from white to black (patch '" +
                             std::string(ChartPatchName(p + 1)) + "' is not darker than '" +
                             std::string(ChartPatchName(p)) + "'): wrong orientation";
        break;
      }
    }
  }
  return detection;
}

// ---- Corrections --------------------------------------------------------------------------

std::string_view CcmShapeName(CcmShape shape) {
  return shape == CcmShape::k3x3 ? "3x3" : "4x3";
}

std::optional<CcmShape> CcmShapeFromName(std::string_view name) {
  if (name == "3x3") return CcmShape::k3x3;
  if (name == "4x3") return CcmShape::k4x3;
  return std::nullopt;
}

CameraColorCorrection CameraColorCorrection::Identity(CameraId camera) {
  CameraColorCorrection c;
  c.camera = camera;
  return c;
}

bool CameraColorCorrection::IsIdentity() const {
  if (source_gamma != reference_gamma || ccm.rows != 3 || ccm.cols != 3) return false;
  return cv::norm(ccm, cv::Mat::eye(3, 3, CV_64F), cv::NORM_INF) == 0;
}

cv::Vec3d CameraColorCorrection::Apply(const cv::Vec3d& rgb_0_255) const {
  ENSEMBLE_CHECK((ccm.rows == 3 || ccm.rows == 4) && ccm.cols == 3 && ccm.type() == CV_64F,
                 "colour correction matrix must be 3x3 or 4x3 CV_64F, is ", ccm.rows, "x",
                 ccm.cols);
  if (IsIdentity()) {  // exactly, not up to the rounding of a gamma and its inverse
    return {std::clamp(rgb_0_255[0], 0.0, 255.0), std::clamp(rgb_0_255[1], 0.0, 255.0),
            std::clamp(rgb_0_255[2], 0.0, 255.0)};
  }
  double in[4] = {0, 0, 0, 1};
  for (int c = 0; c < 3; ++c) in[c] = std::pow(std::max(rgb_0_255[c], 0.0) / 255.0, source_gamma);
  cv::Vec3d out;
  for (int c = 0; c < 3; ++c) {
    double v = 0;
    for (int k = 0; k < ccm.rows; ++k) v += in[k] * ccm.at<double>(k, c);
    out[c] = 255.0 * std::pow(std::clamp(v, 0.0, 1.0), 1.0 / reference_gamma);
  }
  return out;
}

Result<Image> ApplyColorCorrection(const Image& rgb8, const CameraColorCorrection& correction) {
  if (rgb8.format() != PixelFormat::kRGB8) {
    return InvalidArgument("colour correction needs an RGB8 image, got " +
                           std::string(PixelFormatName(rgb8.format())));
  }
  const cv::Mat& m = correction.ccm;
  if (!((m.rows == 3 || m.rows == 4) && m.cols == 3 && m.type() == CV_64F)) {
    return InvalidArgument("the colour correction of " + ToString(correction.camera) + " has a " +
                           std::to_string(m.rows) + "x" + std::to_string(m.cols) +
                           " matrix; it must be 3x3 or 4x3");
  }
  Image out(rgb8.width_px(), rgb8.height_px(), PixelFormat::kRGB8);
  if (correction.IsIdentity()) {
    std::copy(rgb8.bytes().begin(), rgb8.bytes().end(), out.data());
    return out;
  }
  // The input is 8-bit: linearize through a table; the output curve is evaluated exactly.
  std::array<float, 256> linear;
  for (int v = 0; v < 256; ++v)
    linear[v] = static_cast<float>(std::pow(v / 255.0, correction.source_gamma));
  float a[4][3];
  for (int k = 0; k < 4; ++k) {
    for (int c = 0; c < 3; ++c) a[k][c] = k < m.rows ? static_cast<float>(m.at<double>(k, c)) : 0;
  }
  const float offset = m.rows == 4 ? 1.0f : 0.0f;
  const float inv_gamma = static_cast<float>(1.0 / correction.reference_gamma);
  const int width = rgb8.width_px();
  cv::parallel_for_(cv::Range(0, rgb8.height_px()), [&](const cv::Range& rows) {
    for (int y = rows.start; y < rows.end; ++y) {
      const std::uint8_t* src = rgb8.row(y);
      std::uint8_t* dst = out.row(y);
      for (int x = 0; x < width; ++x) {
        const float r = linear[src[3 * x]], g = linear[src[3 * x + 1]], b = linear[src[3 * x + 2]];
        for (int c = 0; c < 3; ++c) {
          const float v = r * a[0][c] + g * a[1][c] + b * a[2][c] + offset * a[3][c];
          const float dn = 255.0f * std::pow(std::clamp(v, 0.0f, 1.0f), inv_gamma);
          dst[3 * x + c] = static_cast<std::uint8_t>(dn + 0.5f);
        }
      }
    }
  });
  return out;
}

const CameraColorCorrection* StudioColorCorrection::Find(CameraId id) const {
  for (const auto& c : cameras) {
    if (c.camera == id) return &c;
  }
  return nullptr;
}

Status WriteColorCorrection(const StudioColorCorrection& corrections, const std::string& path) {
  try {
    cv::FileStorage fs(path, cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
    if (!fs.isOpened())
      return IoError("cannot write colour corrections '" + path +
                     "' (does its directory exist and is it writable?)");
    fs << "reference_camera" << static_cast<int>(corrections.reference.value());
    fs << "cameras"
       << "[";
    for (const CameraColorCorrection& c : corrections.cameras) {
      fs << "{";
      fs << "id" << static_cast<int>(c.camera.value());
      fs << "source_gamma" << c.source_gamma;
      fs << "reference_gamma" << c.reference_gamma;
      fs << "ccm" << c.ccm;
      fs << "}";
    }
    fs << "]";
    fs.release();
  } catch (const cv::Exception& e) {
    return IoError("cannot write colour corrections '" + path + "': " + e.what());
  }
  return Status::Ok();
}

Result<StudioColorCorrection> ReadColorCorrection(const std::string& path) {
  if (!std::filesystem::exists(path))
    return NotFound("colour corrections file '" + path + "' does not exist");
  StudioColorCorrection corrections;
  try {
    cv::FileStorage fs(path, cv::FileStorage::READ);
    if (!fs.isOpened()) return InvalidArgument("'" + path + "' is not an OpenCV FileStorage file");
    auto read_id = [&](const cv::FileNode& node, const std::string& where) -> Result<CameraId> {
      if (node.empty() || !node.isInt())
        return InvalidArgument(where + " must be an integer camera id");
      const int id = static_cast<int>(node);
      if (id < 0 || id > 65535)
        return InvalidArgument(where + " is " + std::to_string(id) + ", outside 0..65535");
      return CameraId(static_cast<std::uint16_t>(id));
    };
    ENSEMBLE_ASSIGN_OR_RETURN(corrections.reference,
                              read_id(fs["reference_camera"], path + ": 'reference_camera'"));
    const cv::FileNode cameras = fs["cameras"];
    if (!cameras.isSeq()) return InvalidArgument(path + ": missing the 'cameras' list");
    std::set<CameraId> seen;
    int index = 0;
    for (const auto& node : cameras) {
      const std::string where = path + ": cameras[" + std::to_string(index++) + "]";
      CameraColorCorrection c;
      ENSEMBLE_ASSIGN_OR_RETURN(c.camera, read_id(node["id"], where + ": 'id'"));
      if (!seen.insert(c.camera).second)
        return InvalidArgument(where + ": duplicate camera id " + std::to_string(c.camera.value()));
      for (auto [name, value] : {std::pair{"source_gamma", &c.source_gamma},
                                 std::pair{"reference_gamma", &c.reference_gamma}}) {
        const cv::FileNode g = node[name];
        if (g.empty() || !(g.isReal() || g.isInt()))
          return InvalidArgument(where + ": missing number '" + name + "'");
        *value = static_cast<double>(g);
        if (!(std::isfinite(*value) && *value > 0))
          return InvalidArgument(where + ": '" + name + "' must be a positive number, is " +
                                 Num(*value, 4));
      }
      node["ccm"] >> c.ccm;
      if (c.ccm.empty()) return InvalidArgument(where + ": missing matrix 'ccm'");
      if (!((c.ccm.rows == 3 || c.ccm.rows == 4) && c.ccm.cols == 3 && c.ccm.channels() == 1))
        return InvalidArgument(where + ": 'ccm' is " + std::to_string(c.ccm.rows) + "x" +
                               std::to_string(c.ccm.cols) + ", expected 3x3 or 4x3");
      c.ccm.convertTo(c.ccm, CV_64F);
      if (!cv::checkRange(c.ccm)) return InvalidArgument(where + ": 'ccm' has a non-finite entry");
      corrections.cameras.push_back(std::move(c));
    }
    if (!corrections.Find(corrections.reference)) {
      return InvalidArgument(path + ": the reference camera " + ToString(corrections.reference) +
                             " has no entry in 'cameras'");
    }
  } catch (const cv::Exception& e) {
    return InvalidArgument("cannot read colour corrections '" + path + "': " + e.what());
  }
  return corrections;
}

Result<double> FitResponseGamma(const PatchColors& rgb, double saturated_dn) {
  // Unknowns: 1 / gamma (shared by the channels: one response curve per sensor) and the log
  // gain of each channel. One equation per unclipped, non-black neutral patch and channel.
  std::vector<std::array<double, 4>> rows;
  std::vector<double> rhs;
  std::array<int, 3> per_channel{};
  for (int p = kFirstNeutralPatch; p < kChartPatchCount; ++p) {
    for (int c = 0; c < 3; ++c) {
      const double dn = rgb[p][c];
      if (dn >= saturated_dn || dn < 2.0) continue;
      const double linear = SrgbToLinear(ColorCheckerSrgb()[p][c] / 255.0);
      std::array<double, 4> row{std::log(linear), 0, 0, 0};
      row[1 + c] = 1.0;
      rows.push_back(row);
      rhs.push_back(std::log(dn / 255.0));
      ++per_channel[c];
    }
  }
  // A channel seen in a single patch only fixes its own gain; the slope needs two in one channel.
  if (*std::max_element(per_channel.begin(), per_channel.end()) < 2 || rows.size() < 5) {
    return FailedPrecondition(
        "too few neutral patches are neither clipped nor black to fit the response curve (" +
        std::to_string(rows.size()) +
        " channel values); lower the exposure or light the chart "
        "more evenly");
  }
  cv::Mat a(static_cast<int>(rows.size()), 4, CV_64F), b(static_cast<int>(rows.size()), 1, CV_64F);
  for (int i = 0; i < a.rows; ++i) {
    for (int j = 0; j < 4; ++j) a.at<double>(i, j) = rows[i][j];
    b.at<double>(i) = rhs[i];
  }
  // Columns of channels that were never seen are zero: SVD gives them zero gain, harmlessly.
  cv::Mat x;
  cv::solve(a, b, x, cv::DECOMP_SVD);
  const double slope = x.at<double>(0);
  const double gamma = 1.0 / slope;
  if (!(slope > 0) || !(gamma >= 0.8 && gamma <= 4.0)) {
    return FailedPrecondition("the neutral patches give a response gamma of " + Num(gamma, 3) +
                              ", outside 0.8..4: the chart is probably not lit evenly, or the "
                              "camera applies a tone curve that is not a power law");
  }
  return gamma;
}

Status ColorFitOptions::Validate() const {
  if (!(saturated_dn > 128 && saturated_dn <= 256))
    return InvalidArgument("colour fit: saturated_dn must be in (128, 256], got " +
                           Num(saturated_dn));
  return Status::Ok();
}

Result<CameraColorCorrection> FitColorCorrection(CameraId camera, const PatchColors& camera_rgb,
                                                 const PatchColors& reference_rgb,
                                                 const ColorFitOptions& options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  const std::string who = ToString(camera) + ": ";
  auto source_gamma = FitResponseGamma(camera_rgb, options.saturated_dn);
  if (!source_gamma.ok()) return source_gamma.status().WithContext(who);
  auto reference_gamma = FitResponseGamma(reference_rgb, options.saturated_dn);
  if (!reference_gamma.ok()) return reference_gamma.status().WithContext("the reference camera");

  std::vector<int> used;
  for (int p = 0; p < kChartPatchCount; ++p) {
    if (Clipped(camera_rgb[p], options.saturated_dn) ||
        Clipped(reference_rgb[p], options.saturated_dn))
      continue;
    used.push_back(p);
  }
  const int needed = options.shape == CcmShape::k3x3 ? 9 : 12;
  if (static_cast<int>(used.size()) < needed + 3) {
    return FailedPrecondition(who + "only " + std::to_string(used.size()) +
                              " chart patches are unclipped in both this camera and the "
                              "reference; lower the exposure so that at least " +
                              std::to_string(needed + 3) + " are");
  }
  // Why this linearization and this CCM: the camera side is linearized by ccm with the camera's
  // own fitted gamma (LINEARIZATION_GAMMA), the reference side here with the reference's, and
  // handed to ccm as linear sRGB; ccm then fits linear camera light to linear reference light.
  // With sensors that differ by gains and crosstalk (a 3×3 in linear light) and power-law
  // response curves, that is the exact relation between two cameras, up to noise, vignetting
  // and clipping, so the 3×3 needs no offset (4×3 fits the sim no better). On the sim's
  // 16-camera colorchart take (seed 1) this leaves 0.18 ΔE00 mean, 0.31 for the worst camera;
  // ccm's default (a fixed gamma of 2.2, the reference read as sRGB) leaves 1.5 and 2.8,
  // because the cameras' gammas range over 1.85..2.55; its per-channel polynomial (0.85, 1.1)
  // is not exposed by OpenCV 4.6's API, so it could not be stored and applied.
  cv::Mat src(static_cast<int>(used.size()), 1, CV_64FC3), dst(src.size(), CV_64FC3);
  for (int i = 0; i < src.rows; ++i) {
    const int p = used[i];
    for (int c = 0; c < 3; ++c) {
      src.at<cv::Vec3d>(i)[c] = camera_rgb[p][c] / 255.0;
      dst.at<cv::Vec3d>(i)[c] = std::pow(reference_rgb[p][c] / 255.0, *reference_gamma);
    }
  }
  CameraColorCorrection correction;
  correction.camera = camera;
  correction.source_gamma = *source_gamma;
  correction.reference_gamma = *reference_gamma;
  try {
    cv::ccm::ColorCorrectionModel model(src, dst, cv::ccm::COLOR_SPACE_sRGBL);
    model.setCCM_TYPE(options.shape == CcmShape::k3x3 ? cv::ccm::CCM_3x3 : cv::ccm::CCM_4x3);
    model.setLinear(cv::ccm::LINEARIZATION_GAMMA);
    model.setLinearGamma(*source_gamma);
    model.setDistance(cv::ccm::DISTANCE_CIE2000);
    // Clipped patches were removed above; ccm's own threshold (0.98) would drop more.
    model.setSaturatedThreshold(0.0, 1.0);
    model.run();
    model.getCCM().convertTo(correction.ccm, CV_64F);
  } catch (const cv::Exception& e) {
    return Internal(who + "the colour correction fit failed: " + e.what());
  }
  if (correction.ccm.rows != (options.shape == CcmShape::k3x3 ? 3 : 4) ||
      correction.ccm.cols != 3 || !cv::checkRange(correction.ccm)) {
    return Internal(who + "the colour correction fit returned an unusable matrix");
  }
  return correction;
}

// ---- A whole take -------------------------------------------------------------------------

Status ColorCalibOptions::Validate() const {
  if (frame_step < 1)
    return InvalidArgument("frame_step must be at least 1, got " + std::to_string(frame_step));
  if (max_frames < 0)
    return InvalidArgument("max_frames must be 0 (all frames) or positive, got " +
                           std::to_string(max_frames));
  if (threads < 0)
    return InvalidArgument("threads must be 0 (one per core) or positive, got " +
                           std::to_string(threads));
  ENSEMBLE_RETURN_IF_ERROR(detection.Validate());
  return fit.Validate();
}

const CameraColorReport* ColorCalibResult::Find(CameraId id) const {
  for (const auto& c : cameras) {
    if (c.camera == id) return &c;
  }
  return nullptr;
}

double ColorCalibResult::MeanBefore() const {
  double sum = 0;
  int n = 0;
  for (const auto& c : cameras) {
    if (c.status.ok() && c.camera != corrections.reference) {
      sum += c.before.mean_de00;
      ++n;
    }
  }
  return n > 0 ? sum / n : 0;
}

double ColorCalibResult::MeanAfter() const {
  double sum = 0;
  int n = 0;
  for (const auto& c : cameras) {
    if (c.status.ok() && c.camera != corrections.reference) {
      sum += c.after.mean_de00;
      ++n;
    }
  }
  return n > 0 ? sum / n : 0;
}

nlohmann::json ColorCalibResult::ToJson() const {
  auto difference = [](const ChartDifference& d) {
    return nlohmann::json{{"mean", d.mean_de00},
                          {"max", d.max_de00},
                          {"worst_patch", std::string(ChartPatchName(d.worst_patch))}};
  };
  nlohmann::json list = nlohmann::json::array();
  for (const CameraColorReport& c : cameras) {
    nlohmann::json j = {{"id", c.camera.value()},
                        {"ok", c.status.ok()},
                        {"frames_read", c.measurement.frames_read},
                        {"frames_found", c.measurement.frames_found},
                        {"frames_used", c.measurement.frames_used.size()},
                        {"patches_measured", c.patches_measured},
                        {"patches_fitted", c.patches_fitted}};
    if (!c.status.ok()) j["error"] = c.status.message();
    if (!c.measurement.first_rejection.empty())
      j["first_rejection"] = c.measurement.first_rejection;
    if (c.status.ok()) {
      j["delta_e00"] = {{"before", difference(c.before)}, {"after", difference(c.after)}};
      if (const CameraColorCorrection* k = corrections.Find(c.camera)) {
        j["source_gamma"] = k->source_gamma;
        j["reference_gamma"] = k->reference_gamma;
      }
    }
    list.push_back(std::move(j));
  }
  return {{"take", take_dir},
          {"reference_camera", corrections.reference.value()},
          {"delta_e00_mean_before", MeanBefore()},
          {"delta_e00_mean_after", MeanAfter()},
          {"metric",
           "CIEDE2000 over the 24 chart patches, camera vs reference camera, both read "
           "as sRGB (D65)"},
          {"seconds", seconds},
          {"cameras", list}};
}

namespace {

// The frames each camera reads: every frame_step-th, thinned evenly to max_frames.
std::vector<std::int64_t> FramesToRead(std::int64_t frame_count, const ColorCalibOptions& o) {
  std::vector<std::int64_t> all;
  for (std::int64_t f = 0; f < frame_count; f += o.frame_step) all.push_back(f);
  if (o.max_frames == 0 || static_cast<std::int64_t>(all.size()) <= o.max_frames) return all;
  std::vector<std::int64_t> thinned;
  for (int i = 0; i < o.max_frames; ++i) {
    thinned.push_back(
        all[static_cast<std::size_t>(i * (all.size() - 1) / std::max(1, o.max_frames - 1))]);
  }
  thinned.erase(std::unique(thinned.begin(), thinned.end()), thinned.end());
  return thinned;
}

struct Measured {
  CameraChartMeasurement measurement;
  Status status;  // a failure to read the take (not the absence of the chart)
};

Measured MeasureCamera(const TakeReader& reader, CameraId camera,
                       const std::vector<std::int64_t>& frames, const ColorCalibOptions& options,
                       const std::function<void(const std::string&)>& say) {
  Measured out;
  CameraChartMeasurement& m = out.measurement;
  m.camera = camera;
  std::vector<PatchColors> views;
  auto last_report = std::chrono::steady_clock::now();
  int unreadable = 0;
  std::string first_unreadable;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const FrameIndex frame(frames[i]);
    if (!reader.Has(camera, frame)) continue;  // a missing frame: the take says so already
    auto read = reader.Read(camera, frame);
    if (!read.ok()) {
      // A damaged frame is skipped, not fatal: the chart is in many others.
      if (unreadable++ == 0) first_unreadable = read.status().message();
      continue;
    }
    ++m.frames_read;
    auto rgb = ToRgb8(read->image);
    if (!rgb.ok()) {
      out.status =
          rgb.status().WithContext(ToString(camera) + " frame " + std::to_string(frame.value()));
      return out;
    }
    auto detection = DetectChart(*rgb, options.detection);
    if (!detection.ok()) {
      out.status = detection.status().WithContext(ToString(camera) + " frame " +
                                                  std::to_string(frame.value()));
      return out;
    }
    if (detection->found) ++m.frames_found;
    if (detection->usable()) {
      m.frames_used.push_back(frame);
      views.push_back(detection->view.rgb);
    } else if (detection->found && m.first_rejection.empty()) {
      m.first_rejection = "frame " + std::to_string(frame.value()) + ": " + detection->rejected;
    }
    const auto now = std::chrono::steady_clock::now();
    if (now - last_report > std::chrono::seconds(5) && i + 1 < frames.size()) {
      last_report = now;
      say(ToString(camera) + ": frame " + std::to_string(i + 1) + "/" +
          std::to_string(frames.size()) + ", chart used in " +
          std::to_string(m.frames_used.size()));
    }
  }
  if (unreadable > 0) {
    say(ToString(camera) + ": skipped " + std::to_string(unreadable) +
        " unreadable frames (first: " + first_unreadable + ")");
  }
  if (!views.empty()) {
    std::vector<double> values(views.size());
    for (int p = 0; p < kChartPatchCount; ++p) {
      for (int c = 0; c < 3; ++c) {
        for (std::size_t v = 0; v < views.size(); ++v) values[v] = views[v][p][c];
        m.rgb[p][c] = Median(values);
      }
    }
  }
  say(ToString(camera) + ": " + std::to_string(m.frames_read) + " frames read, chart found in " +
      std::to_string(m.frames_found) + ", used " + std::to_string(m.frames_used.size()));
  return out;
}

std::string NeverSawChart(const CameraChartMeasurement& m, const std::string& take_dir,
                          const ColorCalibOptions& options) {
  std::string text = ToString(m.camera) + " never saw a usable chart in the " +
                     std::to_string(m.frames_read) + " frames read from '" + take_dir + "'";
  if (m.frames_found > 0) {
    text += " (found it in " + std::to_string(m.frames_found) +
            " but skipped every one; first: " + m.first_rejection + ")";
  }
  text += "; record the chart facing " + ToString(m.camera) + ", filling more of its view";
  if (options.frame_step > 1 || options.max_frames > 0) text += ", or read every frame";
  return text;
}

}  // namespace

Result<ColorCalibResult> CalibrateColorFromTake(const std::string& take_dir,
                                                const ColorCalibOptions& options,
                                                const ColorProgressFn& progress) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  const auto start = std::chrono::steady_clock::now();
  ENSEMBLE_ASSIGN_OR_RETURN(const std::unique_ptr<TakeReader> reader, TakeReader::Open(take_dir));
  const TakeManifest& manifest = reader->manifest();
  if (manifest.cameras.empty()) return InvalidArgument("take '" + take_dir + "' has no cameras");
  if (manifest.frame_count <= 0) return InvalidArgument("take '" + take_dir + "' has no frames");
  const CameraId reference = options.reference.value_or(manifest.cameras.front().id);
  if (!manifest.Find(reference)) {
    std::string known;
    for (const auto& c : manifest.cameras) known += (known.empty() ? "" : ", ") + ToString(c.id);
    return InvalidArgument("reference camera " + ToString(reference) + " is not in take '" +
                           take_dir + "' (its cameras: " + known + ")");
  }
  const std::vector<std::int64_t> frames = FramesToRead(manifest.frame_count, options);

  std::mutex say_mutex;
  auto say = [&](const std::string& line) {
    if (!progress) return;
    std::lock_guard<std::mutex> lock(say_mutex);
    progress(line);
  };
  say("reading " + std::to_string(frames.size()) + " frames from each of " +
      std::to_string(manifest.cameras.size()) + " cameras of '" + take_dir + "'");

  // Cameras are independent: measure them in parallel, each result in its own slot.
  const std::size_t n = manifest.cameras.size();
  std::vector<Measured> measured(n);
  const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
  const std::size_t workers = std::min<std::size_t>(
      n, options.threads > 0 ? static_cast<unsigned>(options.threads) : cores);
  std::atomic<std::size_t> next{0};
  auto work = [&] {
    for (std::size_t i = next++; i < n; i = next++)
      measured[i] = MeasureCamera(*reader, manifest.cameras[i].id, frames, options, say);
  };
  std::vector<std::thread> pool;
  for (std::size_t w = 1; w < workers; ++w) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  for (const Measured& m : measured) ENSEMBLE_RETURN_IF_ERROR(m.status);

  ColorCalibResult result;
  result.take_dir = take_dir;
  result.corrections.reference = reference;
  const CameraChartMeasurement* ref = nullptr;
  std::string saw;
  for (const Measured& m : measured) {
    if (m.measurement.camera == reference) ref = &m.measurement;
    if (m.measurement.saw_chart())
      saw += (saw.empty() ? "" : ", ") + ToString(m.measurement.camera);
  }
  if (saw.empty()) {
    int found = 0;
    for (const Measured& m : measured) found += m.measurement.frames_found;
    return NotFound("no usable 24-patch colour chart in take '" + take_dir + "' (" +
                    std::to_string(frames.size()) + " frames read from each of " +
                    std::to_string(n) + " cameras, chart found in " + std::to_string(found) +
                    " and rejected in all); record one with the chart moved in front of every "
                    "camera (ensemble sim render --scenario colorchart)");
  }
  if (!ref->saw_chart()) {
    return FailedPrecondition("the reference camera " + NeverSawChart(*ref, take_dir, options) +
                              "; or make one that saw it the reference: " + saw);
  }

  // The reference's own response curve: its correction is the identity, recorded with it.
  const auto reference_gamma = FitResponseGamma(ref->rgb, options.fit.saturated_dn);
  if (!reference_gamma.ok())
    return reference_gamma.status().WithContext("the reference camera " + ToString(reference));

  std::vector<std::string> missing;
  for (const Measured& m : measured) {
    CameraColorReport report;
    report.camera = m.measurement.camera;
    report.measurement = m.measurement;
    if (!m.measurement.saw_chart()) {
      report.status = NotFound(NeverSawChart(m.measurement, take_dir, options));
      missing.push_back(report.status.message());
      result.cameras.push_back(std::move(report));
      continue;
    }
    report.patches_measured = kChartPatchCount;
    report.before = CompareCharts(m.measurement.rgb, ref->rgb);
    CameraColorCorrection correction = CameraColorCorrection::Identity(report.camera);
    correction.source_gamma = correction.reference_gamma = *reference_gamma;
    if (report.camera != reference) {
      auto fit = FitColorCorrection(report.camera, m.measurement.rgb, ref->rgb, options.fit);
      if (!fit.ok()) {
        report.status = fit.status();
        missing.push_back(report.status.message());
        result.cameras.push_back(std::move(report));
        continue;
      }
      correction = *std::move(fit);
    }
    for (int p = 0; p < kChartPatchCount; ++p) {
      report.patches_fitted += !Clipped(m.measurement.rgb[p], options.fit.saturated_dn) &&
                               !Clipped(ref->rgb[p], options.fit.saturated_dn);
    }
    PatchColors corrected;
    for (int p = 0; p < kChartPatchCount; ++p)
      corrected[p] = correction.Apply(m.measurement.rgb[p]);
    report.after = CompareCharts(corrected, ref->rgb);
    result.corrections.cameras.push_back(std::move(correction));
    result.cameras.push_back(std::move(report));
  }
  if (options.require_every_camera && !missing.empty()) {
    std::string text = std::to_string(missing.size()) + " of " + std::to_string(n) +
                       " cameras have no colour correction: ";
    for (std::size_t i = 0; i < missing.size(); ++i) text += (i ? "; " : "") + missing[i];
    return FailedPrecondition(text);
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace ensemble::calib
