#include "reconstruct/gaze/eye_features.h"

#include "reconstruct/gaze/dark_blob.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>
#include <vector>

#include <opencv2/imgproc.hpp>

namespace ensemble::gaze {
namespace {

struct Candidate {
  EyeOpening opening;
  IrisEstimate iris;  // in full-image pixels
  double score = 0;
};

// The white of the eye: bright and unsaturated.
cv::Mat ScleraMask(const cv::Mat& rgb, const EyeFeatureOptions& options) {
  cv::Mat mask(rgb.size(), CV_8UC1, cv::Scalar(0));
  const int min_value = static_cast<int>(std::lround(255 * options.sclera_min_value));
  for (int y = 0; y < rgb.rows; ++y) {
    const cv::Vec3b* row = rgb.ptr<cv::Vec3b>(y);
    std::uint8_t* out = mask.ptr<std::uint8_t>(y);
    for (int x = 0; x < rgb.cols; ++x) {
      const int hi = std::max({row[x][0], row[x][1], row[x][2]});
      const int lo = std::min({row[x][0], row[x][1], row[x][2]});
      out[x] = hi >= min_value && hi - lo <= options.sclera_max_saturation * hi ? 255 : 0;
    }
  }
  return mask;
}

// A circle through three points; nullopt when they are (nearly) collinear.
std::optional<std::pair<Eigen::Vector2d, double>> CircleThrough(const Eigen::Vector2d& a,
                                                                const Eigen::Vector2d& b,
                                                                const Eigen::Vector2d& c) {
  const double d =
      2 * (a.x() * (b.y() - c.y()) + b.x() * (c.y() - a.y()) + c.x() * (a.y() - b.y()));
  if (std::abs(d) < 1e-9) return std::nullopt;
  const double a2 = a.squaredNorm(), b2 = b.squaredNorm(), c2 = c.squaredNorm();
  const Eigen::Vector2d centre(
      (a2 * (b.y() - c.y()) + b2 * (c.y() - a.y()) + c2 * (a.y() - b.y())) / d,
      (a2 * (c.x() - b.x()) + b2 * (a.x() - c.x()) + c2 * (b.x() - a.x())) / d);
  return std::make_pair(centre, (a - centre).norm());
}

// Least-squares circle (Kåsa's algebraic fit) through points.
std::optional<std::pair<Eigen::Vector2d, double>> FitCircle(
    const std::vector<Eigen::Vector2d>& points) {
  if (points.size() < 3) return std::nullopt;
  Eigen::MatrixXd a(points.size(), 3);
  Eigen::VectorXd b(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    a.row(i) << points[i].x(), points[i].y(), 1;
    b(i) = -points[i].squaredNorm();
  }
  const Eigen::Vector3d x = a.colPivHouseholderQr().solve(b);
  const Eigen::Vector2d centre(-x(0) / 2, -x(1) / 2);
  const double r2 = centre.squaredNorm() - x(2);
  if (!(r2 > 0)) return std::nullopt;
  return std::make_pair(centre, std::sqrt(r2));
}

// The eye opening around an iris: along rays from the iris centre, how far the white of the eye
// reaches beyond the iris; a circle through those ends (rays where the iris meets the skin
// directly say nothing), fitted robustly so that rays leaking into a highlight do not count.
std::optional<EyeOpening> OpeningAround(const cv::Mat& sclera, const Eigen::Vector2d& iris_centre,
                                        double iris_radius, double max_radius, double px_per_mm) {
  constexpr int kRays = 72;
  const double gap = 1.0;  // the white ends at the first pixel of skin
  std::vector<Eigen::Vector2d> ends;
  for (int k = 0; k < kRays; ++k) {
    const double angle = 2 * std::numbers::pi * k / kRays;
    const Eigen::Vector2d direction(std::cos(angle), std::sin(angle));
    double last_white = -1;
    for (double r = iris_radius; r <= 2 * max_radius; r += 0.5) {
      const Eigen::Vector2d p = iris_centre + r * direction;
      const int x = static_cast<int>(std::lround(p.x())), y = static_cast<int>(std::lround(p.y()));
      if (x < 0 || y < 0 || x >= sclera.cols || y >= sclera.rows) break;
      if (sclera.at<std::uint8_t>(y, x) != 0) {
        last_white = r;
      } else if (r - std::max(last_white, iris_radius) > gap) {
        break;
      }
    }
    if (last_white > iris_radius + 1) ends.push_back(iris_centre + last_white * direction);
  }
  const int n = static_cast<int>(ends.size());
  if (n < kRays / 4) return std::nullopt;
  // RANSAC over triples of ends spread around the arc (deterministic).
  const double tolerance = std::max(1.5, 0.5 * px_per_mm);
  std::vector<Eigen::Vector2d> best_inliers;
  for (int i = 0; i < n; i += 2) {
    for (int step = n / 6; step <= n / 3; step += std::max(1, n / 12)) {
      const auto circle = CircleThrough(ends[i], ends[(i + step) % n], ends[(i + 2 * step) % n]);
      if (!circle || circle->second > max_radius || circle->second < iris_radius) continue;
      std::vector<Eigen::Vector2d> inliers;
      for (const Eigen::Vector2d& e : ends) {
        if (std::abs((e - circle->first).norm() - circle->second) < tolerance) inliers.push_back(e);
      }
      if (inliers.size() > best_inliers.size()) best_inliers = std::move(inliers);
    }
  }
  if (best_inliers.size() < 0.5 * n) return std::nullopt;
  const auto circle = FitCircle(best_inliers);
  if (!circle || circle->second > max_radius) return std::nullopt;
  return EyeOpening{circle->first, circle->second, static_cast<double>(best_inliers.size()) / n};
}

}  // namespace

Status EyeFeatureOptions::Validate() const {
  if (!(px_per_mm > 0)) return InvalidArgument("eye features: px_per_mm must be positive");
  if (!(sclera_max_saturation > 0 && sclera_max_saturation < 1) ||
      !(sclera_min_value > 0 && sclera_min_value < 1)) {
    return InvalidArgument(
        "eye features: sclera_max_saturation and sclera_min_value are in (0, 1)");
  }
  if (!(min_opening_radius_mm > 0 && max_opening_radius_mm > min_opening_radius_mm) ||
      !(min_eye_offset_mm >= 0 && max_eye_offset_mm > min_eye_offset_mm) ||
      !(max_height_difference_mm > 0)) {
    return InvalidArgument(
        "eye features: need 0 < min_opening_radius_mm < max_opening_radius_mm, 0 <= "
        "min_eye_offset_mm < max_eye_offset_mm and max_height_difference_mm > 0");
  }
  if (iris) ENSEMBLE_RETURN_IF_ERROR(iris->Validate());
  if (!(iris_radius_mm > 0) || !(blob_search_radius_mm > 0) || !(min_blob_contrast >= 0)) {
    return InvalidArgument(
        "eye features: need iris_radius_mm > 0, blob_search_radius_mm > 0 and "
        "min_blob_contrast >= 0");
  }
  return Status::Ok();
}

Result<FrontalEyes> FindFrontalEyes(const cv::Mat& frontal_rgb, double symmetry_column_px,
                                    const EyeFeatureOptions& options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  if (frontal_rgb.empty() || frontal_rgb.type() != CV_8UC3) {
    return InvalidArgument("eye features: the frontal image must be 8-bit RGB (CV_8UC3)");
  }
  const double mm = options.px_per_mm;
  const IrisLocatorOptions iris_options =
      options.iris ? *options.iris : IrisLocatorOptions::ForScale(mm);
  cv::Mat grey;
  cv::cvtColor(frontal_rgb, grey, cv::COLOR_RGB2GRAY);
  cv::Mat sclera = ScleraMask(frontal_rgb, options);
  // Highlights on skin are speckles; the white of an eye is a smooth blob millimetres across.
  const int speckle_px = std::max(3, 2 * static_cast<int>(std::lround(0.75 * mm)) + 1);
  cv::morphologyEx(sclera, sclera, cv::MORPH_OPEN,
                   cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(speckle_px, speckle_px)));
  cv::Mat labels, stats, centroids;
  const int count = cv::connectedComponentsWithStats(sclera, labels, stats, centroids, 8);

  // Candidates: sclera blobs no larger than an opening, with the iris beside them.
  const double min_area = 0.1 * std::numbers::pi * std::pow(options.min_opening_radius_mm * mm, 2);
  const double max_area = std::numbers::pi * std::pow(options.max_opening_radius_mm * mm, 2);
  const cv::Rect image_rect(0, 0, frontal_rgb.cols, frontal_rgb.rows);
  std::vector<Candidate> candidates[2];
  for (int c = 1; c < count; ++c) {
    const double area = stats.at<int>(c, cv::CC_STAT_AREA);
    if (area < min_area || area > max_area) continue;
    const Eigen::Vector2d centroid(centroids.at<double>(c, 0), centroids.at<double>(c, 1));
    const double offset_mm = std::abs(centroid.x() - symmetry_column_px) / mm;
    if (offset_mm < options.min_eye_offset_mm - options.max_opening_radius_mm ||
        offset_mm > options.max_eye_offset_mm + options.max_opening_radius_mm) {
      continue;
    }
    // The iris lies within an opening's diameter of the white.
    const int reach = static_cast<int>(std::ceil(2 * options.max_opening_radius_mm * mm));
    const cv::Rect blob(stats.at<int>(c, cv::CC_STAT_LEFT), stats.at<int>(c, cv::CC_STAT_TOP),
                        stats.at<int>(c, cv::CC_STAT_WIDTH), stats.at<int>(c, cv::CC_STAT_HEIGHT));
    const cv::Rect around =
        cv::Rect(blob.x - reach / 2, blob.y - reach / 2, blob.width + reach, blob.height + reach) &
        image_rect;
    std::optional<IrisEstimate> iris;
    std::optional<EyeOpening> opening;
    if (options.locator == EyeLocator::kDarkBlob) {
      // The blurred iris: no edges to follow, and the opening is left to EyeTracker's anchors.
      const auto dark = FindDarkBlob(grey, centroid, options.blob_search_radius_mm * mm,
                                     options.iris_radius_mm * mm);
      if (!dark || dark->contrast < options.min_blob_contrast) continue;
      iris = IrisEstimate{};
      iris->centre_px = dark->centre_px;
      iris->radius_px = options.iris_radius_mm * mm;
      iris->contrast = dark->contrast;
      iris->confidence = std::min(1.0, dark->contrast / (2 * options.min_blob_contrast));
      opening = EyeOpening{dark->centre_px, options.iris_radius_mm * mm, 0};
    } else {
      auto located = LocateIrisCentre(grey(around), iris_options);
      if (!located.ok()) return located.status();
      if (!located->found()) continue;
      iris = *located;
      iris->centre_px += Eigen::Vector2d(around.x, around.y);
      opening = OpeningAround(sclera, iris->centre_px, iris->radius_px,
                              options.max_opening_radius_mm * mm, mm);
    }
    if (!opening) continue;
    const cv::Point2f circle_centre(static_cast<float>(opening->centre_px.x()),
                                    static_cast<float>(opening->centre_px.y()));
    const float circle_radius = static_cast<float>(opening->radius_px);
    Candidate candidate;
    candidate.opening = *opening;
    candidate.iris = *iris;
    const double radius_mm = circle_radius / mm;
    if (radius_mm < options.min_opening_radius_mm || radius_mm > options.max_opening_radius_mm) {
      continue;
    }
    // The iris must be inside the opening it is part of, and the two must fill most of it.
    if ((iris->centre_px - candidate.opening.centre_px).norm() > circle_radius) continue;

    candidate.score = iris->confidence * area;
    candidates[circle_centre.x > symmetry_column_px].push_back(candidate);
  }

  // The pair at about the same height whose scores are highest.
  FrontalEyes eyes;
  double best = 0;
  for (const Candidate& a : candidates[0]) {
    for (const Candidate& b : candidates[1]) {
      if (std::abs(a.opening.centre_px.y() - b.opening.centre_px.y()) / mm >
          options.max_height_difference_mm) {
        continue;
      }
      const double offset_a = (symmetry_column_px - a.opening.centre_px.x()) / mm;
      const double offset_b = (b.opening.centre_px.x() - symmetry_column_px) / mm;
      if (offset_a < options.min_eye_offset_mm || offset_a > options.max_eye_offset_mm ||
          offset_b < options.min_eye_offset_mm || offset_b > options.max_eye_offset_mm) {
        continue;
      }
      if (a.score + b.score <= best) continue;
      best = a.score + b.score;
      int side = 0;
      for (const Candidate* eye : {&a, &b}) {
        EyeFeatures2d& f = eyes.features[side];
        const EyeOpening& o = eye->opening;
        f.corner_a_px = o.centre_px - Eigen::Vector2d(o.radius_px, 0);
        f.corner_e_px = o.centre_px + Eigen::Vector2d(o.radius_px, 0);
        f.iris_centre_px = eye->iris.centre_px;
        f.iris_radius_px = eye->iris.radius_px;
        f.confidence = eye->iris.confidence;
        eyes.openings[side] = o;
        eyes.irises[side] = eye->iris;
        ++side;
      }
      eyes.found = true;
    }
  }
  return eyes;
}

}  // namespace ensemble::gaze
