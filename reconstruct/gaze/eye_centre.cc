#include "reconstruct/gaze/eye_centre.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>
#include <random>
#include <sstream>
#include <vector>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

namespace ensemble::gaze {

namespace {

// The seeding step runs where the largest radius is at most this many pixels.
constexpr double kSeedMaxRadiusPx = 16.0;
constexpr int kMaxSeeds = 3;
// σ of the Gaussian the edges are measured on (full resolution), in pixels.
constexpr double kEdgeSigmaPx = 1.0;
constexpr double kRadialStepPx = 0.25;
// A dark disc is dark throughout: this fraction of its area at least is nearer the disc's mean
// than the ring's (a highlight or the iris texture leaves out less; a lash line under a circle
// of skin, more).
constexpr double kMinDarkFraction = 0.8;

// Bilinear samples of a CV_32FC1 image; points outside the pixel centres' hull are not sampled.
class Sampler {
 public:
  explicit Sampler(const cv::Mat& image) : image_(image) {}
  bool Inside(double x, double y) const {
    return x >= 0 && y >= 0 && x <= image_.cols - 1 && y <= image_.rows - 1;
  }
  // Requires Inside(x, y).
  double At(double x, double y) const {
    const int x0 = std::min(static_cast<int>(x), image_.cols - 2 < 0 ? 0 : image_.cols - 2);
    const int y0 = std::min(static_cast<int>(y), image_.rows - 2 < 0 ? 0 : image_.rows - 2);
    const int x1 = std::min(x0 + 1, image_.cols - 1), y1 = std::min(y0 + 1, image_.rows - 1);
    const double fx = x - x0, fy = y - y0;
    const float* r0 = image_.ptr<float>(y0);
    const float* r1 = image_.ptr<float>(y1);
    return (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x1]) + fy * ((1 - fx) * r1[x0] + fx * r1[x1]);
  }

 private:
  const cv::Mat& image_;
};

Result<cv::Mat> ToGreyFloat(const cv::Mat& in) {
  cv::Mat grey;
  switch (in.type()) {
    case CV_8UC1: in.convertTo(grey, CV_32F); break;
    case CV_8UC3: {
      cv::Mat g8;
      cv::cvtColor(in, g8, cv::COLOR_BGR2GRAY);
      g8.convertTo(grey, CV_32F);
      break;
    }
    case CV_32FC1: grey = in.clone(); break;
    default:
      return InvalidArgument("LocateIrisCentre: the eye region has OpenCV type " +
                             std::to_string(in.type()) +
                             "; pass CV_8UC1, CV_8UC3 (BGR) or CV_32FC1 (0..255)");
  }
  cv::patchNaNs(grey, 0);
  return grey;
}

// The σ of white noise in `grey`, robustly: the median absolute difference of horizontal
// neighbours (1.4826 · MAD / √2; edges are few, so they barely move the median).
double NoiseSigma(const cv::Mat& grey) {
  std::vector<float> differences;
  differences.reserve(static_cast<std::size_t>(grey.rows) * grey.cols);
  for (int y = 0; y < grey.rows; ++y) {
    const float* row = grey.ptr<float>(y);
    for (int x = 0; x + 1 < grey.cols; ++x) differences.push_back(std::abs(row[x + 1] - row[x]));
  }
  if (differences.empty()) return 0;
  std::nth_element(differences.begin(), differences.begin() + differences.size() / 2,
                   differences.end());
  return 1.4826 * differences[differences.size() / 2] / std::sqrt(2.0);
}

// Timm and Barth's objective on a copy scaled to at most kSeedMaxRadiusPx; its best separated
// local maxima, in full-resolution pixels.
std::vector<Eigen::Vector2d> MeansOfGradientsSeeds(const cv::Mat& grey,
                                                   const IrisLocatorOptions& options) {
  const double scale = std::max(1.0, options.max_radius_px / kSeedMaxRadiusPx);
  cv::Mat small = grey;
  if (scale > 1.0) {
    cv::resize(grey, small,
               cv::Size(std::max(1, static_cast<int>(std::lround(grey.cols / scale))),
                        std::max(1, static_cast<int>(std::lround(grey.rows / scale)))),
               0, 0, cv::INTER_AREA);
  }
  const double sx = static_cast<double>(grey.cols) / small.cols;
  const double sy = static_cast<double>(grey.rows) / small.rows;
  const double min_r = options.min_radius_px / std::max(sx, sy);
  const double max_r = options.max_radius_px / std::min(sx, sy);

  cv::Mat blurred, gx, gy;
  cv::GaussianBlur(small, blurred, cv::Size(), 1.0);
  cv::Sobel(blurred, gx, CV_32F, 1, 0, 3, 1.0 / 8);
  cv::Sobel(blurred, gy, CV_32F, 0, 1, 3, 1.0 / 8);
  cv::Mat magnitude;
  cv::magnitude(gx, gy, magnitude);
  cv::Scalar mean, stddev;
  cv::meanStdDev(magnitude, mean, stddev);
  // Timm and Barth's dynamic threshold, with a floor so that flat regions contribute nothing.
  const double threshold = std::max(mean[0] + 0.3 * stddev[0], 0.5);
  struct Edge {
    float x, y, nx, ny;
  };
  std::vector<Edge> edges;
  for (int y = 0; y < small.rows; ++y) {
    for (int x = 0; x < small.cols; ++x) {
      const float m = magnitude.at<float>(y, x);
      if (m < threshold) continue;
      edges.push_back({static_cast<float>(x), static_cast<float>(y), gx.at<float>(y, x) / m,
                       gy.at<float>(y, x) / m});
    }
  }
  if (edges.empty()) return {};

  // Darkness weight: the inverted image, smoothed at about the pupil's size.
  cv::Mat dark;
  cv::GaussianBlur(small, dark, cv::Size(), std::max(1.0, 0.5 * min_r));
  std::vector<float> values(dark.begin<float>(), dark.end<float>());
  std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
  const float median = values[values.size() / 2];

  const float lo2 = static_cast<float>(std::pow(0.5 * min_r, 2));
  const float hi2 = static_cast<float>(std::pow(1.5 * max_r, 2));
  cv::Mat objective(small.size(), CV_32F, cv::Scalar(0));
  for (int cy = 0; cy < small.rows; ++cy) {
    for (int cx = 0; cx < small.cols; ++cx) {
      const float value = dark.at<float>(cy, cx);
      if (value > median) continue;  // an iris centre is darker than most of its region
      float sum = 0;
      for (const Edge& e : edges) {
        const float dx = e.x - cx, dy = e.y - cy;
        const float d2 = dx * dx + dy * dy;
        if (d2 < lo2 || d2 > hi2) continue;
        const float dot = dx * e.nx + dy * e.ny;
        if (dot > 0) sum += dot * dot / d2;
      }
      objective.at<float>(cy, cx) = std::max(0.0f, 255.0f - value) * sum;
    }
  }

  std::vector<Eigen::Vector2d> seeds;
  const int suppress = std::max(1, static_cast<int>(std::ceil(min_r)));
  double best = 0;
  for (int k = 0; k < kMaxSeeds; ++k) {
    double value = 0;
    cv::Point at;
    cv::minMaxLoc(objective, nullptr, &value, nullptr, &at);
    if (value <= 0 || (k > 0 && value < 0.3 * best)) break;
    if (k == 0) best = value;
    seeds.emplace_back((at.x + 0.5) * sx - 0.5, (at.y + 0.5) * sy - 0.5);
    cv::circle(objective, at, suppress, cv::Scalar(0), cv::FILLED);
  }
  return seeds;
}

struct Circle {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  double radius = 0;
};

// Geometric least squares (Gauss–Newton on the distances to the circle) from `start`.
Circle FitCircleLeastSquares(const std::vector<Eigen::Vector2d>& points, Circle start) {
  Circle c = start;
  for (int iteration = 0; iteration < 10; ++iteration) {
    Eigen::Matrix3d jtj = Eigen::Matrix3d::Zero();
    Eigen::Vector3d jtr = Eigen::Vector3d::Zero();
    for (const Eigen::Vector2d& p : points) {
      const Eigen::Vector2d d = p - c.centre;
      const double n = d.norm();
      if (n < 1e-9) continue;
      const Eigen::Vector3d j(-d.x() / n, -d.y() / n, -1.0);
      const double r = n - c.radius;
      jtj += j * j.transpose();
      jtr += j * r;
    }
    if (std::abs(jtj.determinant()) < 1e-12) break;
    const Eigen::Vector3d step = -jtj.ldlt().solve(jtr);
    c.centre += step.head<2>();
    c.radius += step.z();
    if (step.norm() < 1e-6) break;
  }
  return c;
}

std::optional<Circle> CircleThrough(const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                                    const Eigen::Vector2d& c) {
  const double d =
      2 * (a.x() * (b.y() - c.y()) + b.x() * (c.y() - a.y()) + c.x() * (a.y() - b.y()));
  if (std::abs(d) < 1e-9) return std::nullopt;
  const double a2 = a.squaredNorm(), b2 = b.squaredNorm(), c2 = c.squaredNorm();
  Circle out;
  out.centre.x() = (a2 * (b.y() - c.y()) + b2 * (c.y() - a.y()) + c2 * (a.y() - b.y())) / d;
  out.centre.y() = (a2 * (c.x() - b.x()) + b2 * (a.x() - c.x()) + c2 * (b.x() - a.x())) / d;
  out.radius = (a - out.centre).norm();
  return out;
}

struct RayEdge {
  int ray = 0;
  Eigen::Vector2d point;
};

// Along each ray from `centre`, the strongest dark-to-bright edge at a radius in [lo, hi], to a
// fraction of a pixel.
std::vector<RayEdge> FindRayEdges(const Sampler& smooth, const Eigen::Vector2d& centre, double lo,
                                  double hi, int ray_count, double min_derivative) {
  std::vector<RayEdge> out;
  lo = std::max(lo, 1.0);
  if (hi <= lo) return out;
  const int steps = static_cast<int>(std::floor((hi - lo) / kRadialStepPx)) + 1;
  std::vector<double> derivative(steps);
  for (int j = 0; j < ray_count; ++j) {
    const double angle = 2 * std::numbers::pi * j / ray_count;
    const Eigen::Vector2d u(std::cos(angle), std::sin(angle));
    bool inside = true;
    for (int s = 0; s < steps && inside; ++s) {
      const double t = lo + s * kRadialStepPx;
      const Eigen::Vector2d a = centre + (t - 0.5) * u, b = centre + (t + 0.5) * u;
      inside = smooth.Inside(a.x(), a.y()) && smooth.Inside(b.x(), b.y());
      if (inside) derivative[s] = smooth.At(b.x(), b.y()) - smooth.At(a.x(), a.y());
    }
    if (!inside) continue;
    const int best = static_cast<int>(std::max_element(derivative.begin(), derivative.end()) -
                                      derivative.begin());
    if (derivative[best] < min_derivative) continue;
    double offset = 0;
    if (best > 0 && best + 1 < steps) {
      const double dm = derivative[best - 1], d0 = derivative[best], dp = derivative[best + 1];
      const double denominator = dm - 2 * d0 + dp;
      if (denominator < 0) offset = std::clamp(0.5 * (dm - dp) / denominator, -0.5, 0.5);
    } else {
      continue;  // the edge is at the end of the window: not this circle's
    }
    const double t = lo + (best + offset) * kRadialStepPx;
    out.push_back({j, centre + t * u});
  }
  return out;
}

struct CircleFit {
  Circle circle;
  std::vector<bool> on_circle;  // per ray
  int inliers = 0;
};

double InlierTolerance(double radius) {
  return std::max(0.6, 0.06 * radius);
}

// RANSAC over the edges, then least squares on the inliers.
std::optional<CircleFit> RobustCircle(const std::vector<RayEdge>& edges, int ray_count,
                                      double min_radius, double max_radius) {
  const int n = static_cast<int>(edges.size());
  if (n < 5) return std::nullopt;
  std::mt19937 rng(12345);
  std::uniform_int_distribution<int> pick(0, n - 1);
  auto count_inliers = [&](const Circle& c, std::vector<int>* which) {
    const double tolerance = InlierTolerance(c.radius);
    int count = 0;
    for (int i = 0; i < n; ++i) {
      if (std::abs((edges[i].point - c.centre).norm() - c.radius) <= tolerance) {
        ++count;
        if (which) which->push_back(i);
      }
    }
    return count;
  };
  Circle best;
  int best_count = 0;
  for (int iteration = 0; iteration < 300; ++iteration) {
    const int a = pick(rng), b = pick(rng), c = pick(rng);
    if (a == b || b == c || a == c) continue;
    const auto circle = CircleThrough(edges[a].point, edges[b].point, edges[c].point);
    if (!circle || circle->radius < min_radius || circle->radius > max_radius) continue;
    const int count = count_inliers(*circle, nullptr);
    if (count > best_count) {
      best_count = count;
      best = *circle;
    }
  }
  if (best_count < 5) return std::nullopt;
  for (int round = 0; round < 3; ++round) {
    std::vector<int> which;
    count_inliers(best, &which);
    if (which.size() < 5) return std::nullopt;
    std::vector<Eigen::Vector2d> points;
    for (int i : which) points.push_back(edges[i].point);
    best = FitCircleLeastSquares(points, best);
  }
  if (!(best.radius >= min_radius && best.radius <= max_radius) || !best.centre.allFinite()) {
    return std::nullopt;
  }
  CircleFit fit;
  fit.circle = best;
  fit.on_circle.assign(ray_count, false);
  std::vector<int> which;
  fit.inliers = count_inliers(best, &which);
  for (int i : which) fit.on_circle[edges[i].ray] = true;
  return fit;
}

// Casts rays around `start` in [lo, hi], fits, and casts again from the fit twice.
std::optional<CircleFit> FitBoundary(const Sampler& smooth, const Eigen::Vector2d& start, double lo,
                                     double hi, double min_radius, double max_radius,
                                     const IrisLocatorOptions& options) {
  const double min_derivative = 0.2 * options.min_contrast;
  std::optional<CircleFit> fit =
      RobustCircle(FindRayEdges(smooth, start, lo, hi, options.ray_count, min_derivative),
                   options.ray_count, min_radius, max_radius);
  for (int round = 0; round < 2 && fit; ++round) {
    const double r = fit->circle.radius;
    const double margin = std::max(1.5, 0.2 * r);
    auto next = RobustCircle(FindRayEdges(smooth, fit->circle.centre, r - margin, r + margin,
                                          options.ray_count, min_derivative),
                             options.ray_count, min_radius, max_radius);
    if (!next) break;
    fit = next;
  }
  return fit;
}

struct DiscStatistics {
  double contrast = 0;       // mean of the ring outside minus mean of the disc, grey levels
  double separability = 0;   // Fukui's: between-class variance over total variance, in [0, 1]
  double dark_fraction = 0;  // of the disc's samples, those darker than the two means' midpoint
};

// The disc (inside 0.8 r) against the ring just outside the edge on the rays on the circle.
DiscStatistics MeasureDisc(const Sampler& smooth, const CircleFit& fit, int ray_count) {
  const Circle& c = fit.circle;
  std::vector<double> samples[2];
  auto add = [&](int which, const Eigen::Vector2d& p) {
    if (smooth.Inside(p.x(), p.y())) samples[which].push_back(smooth.At(p.x(), p.y()));
  };
  const double ring_lo = c.radius + 2 * kEdgeSigmaPx + 0.5;
  const double ring_hi = ring_lo + std::max(2.0, 0.25 * c.radius);
  for (int j = 0; j < ray_count; ++j) {
    const double angle = 2 * std::numbers::pi * j / ray_count;
    const Eigen::Vector2d u(std::cos(angle), std::sin(angle));
    // Equal-area samples of the disc: radii sqrt((k + 1/2) / K) · 0.8 r.
    for (int k = 0; k < 6; ++k) add(0, c.centre + 0.8 * c.radius * std::sqrt((k + 0.5) / 6) * u);
    if (!fit.on_circle[j]) continue;
    for (double t = ring_lo; t <= ring_hi; t += 0.5) add(1, c.centre + t * u);
  }
  DiscStatistics out;
  if (samples[0].size() < 8 || samples[1].size() < 8) return out;
  double sum[2] = {0, 0}, sum2[2] = {0, 0};
  for (int w = 0; w < 2; ++w) {
    for (double v : samples[w]) {
      sum[w] += v;
      sum2[w] += v * v;
    }
  }
  const double n0 = static_cast<double>(samples[0].size());
  const double n1 = static_cast<double>(samples[1].size());
  const double m0 = sum[0] / n0, m1 = sum[1] / n1;
  const double v0 = std::max(0.0, sum2[0] / n0 - m0 * m0);
  const double v1 = std::max(0.0, sum2[1] / n1 - m1 * m1);
  out.contrast = m1 - m0;
  // The two regions weighted equally (Fukui's filter has regions of equal area), so that the
  // measure does not depend on how many samples each got.
  const double between = 0.25 * out.contrast * out.contrast;
  const double variance = between + 0.5 * (v0 + v1);
  out.separability = variance > 1e-9 ? std::clamp(between / variance, 0.0, 1.0) : 0.0;
  const double midpoint = 0.5 * (m0 + m1);
  out.dark_fraction = static_cast<double>(std::count_if(samples[0].begin(), samples[0].end(),
                                                        [&](double v) { return v < midpoint; })) /
                      n0;
  return out;
}

// The mean positive radial derivative around `centre` per radius: index i is radius lo + i·step.
std::vector<double> RadialEdgeProfile(const Sampler& smooth, const Eigen::Vector2d& centre,
                                      double lo, double hi, int ray_count) {
  std::vector<double> profile;
  for (double r = lo; r <= hi; r += kRadialStepPx) {
    double sum = 0;
    int n = 0;
    for (int j = 0; j < ray_count; ++j) {
      const double angle = 2 * std::numbers::pi * j / ray_count;
      const Eigen::Vector2d u(std::cos(angle), std::sin(angle));
      const Eigen::Vector2d a = centre + (r - 1) * u, b = centre + (r + 1) * u;
      if (!smooth.Inside(a.x(), a.y()) || !smooth.Inside(b.x(), b.y())) continue;
      sum += std::max(0.0, smooth.At(b.x(), b.y()) - smooth.At(a.x(), a.y()));
      ++n;
    }
    profile.push_back(n > 0 ? sum / (2 * ray_count) : 0);
  }
  return profile;
}

// Peaks of a radial profile (index i is radius lo + i·step), strongest first, down to `floor`
// of the strongest.
std::vector<double> ProfilePeakRadii(const std::vector<double>& profile, double lo, double floor,
                                     int max_count) {
  std::vector<std::pair<double, double>> peaks;  // (strength, radius)
  for (std::size_t i = 0; i < profile.size(); ++i) {
    const double left = i > 0 ? profile[i - 1] : -1;
    const double right = i + 1 < profile.size() ? profile[i + 1] : -1;
    if (profile[i] > 0 && profile[i] >= left && profile[i] > right) {
      peaks.emplace_back(profile[i], lo + static_cast<double>(i) * kRadialStepPx);
    }
  }
  std::sort(peaks.begin(), peaks.end(), std::greater<>());
  std::vector<double> radii;
  for (const auto& [strength, radius] : peaks) {
    if (strength < floor * peaks[0].first || static_cast<int>(radii.size()) == max_count) break;
    radii.push_back(radius);
  }
  return radii;
}

struct Boundary {
  CircleFit fit;
  double support = 0;
  double contrast = 0;
  double separability = 0;
};

// A dark disc's boundary near `radius` around `seed`, when it is credible.
std::optional<Boundary> CredibleBoundary(const Sampler& smooth, const Eigen::Vector2d& seed,
                                         double radius, double min_radius, double max_radius,
                                         const IrisLocatorOptions& options) {
  const double margin = std::max(1.5, 0.25 * radius);
  const auto fit =
      FitBoundary(smooth, seed, radius - margin, radius + margin, min_radius, max_radius, options);
  if (!fit) return std::nullopt;
  Boundary out;
  out.fit = *fit;
  out.support = static_cast<double>(fit->inliers) / options.ray_count;
  const DiscStatistics disc = MeasureDisc(smooth, *fit, options.ray_count);
  out.contrast = disc.contrast;
  out.separability = disc.separability;
  if (out.support < options.min_edge_support || out.contrast < options.min_contrast ||
      out.separability < options.min_separability || disc.dark_fraction < kMinDarkFraction) {
    return std::nullopt;
  }
  return out;
}

IrisEstimate LocateFromSeed(const cv::Mat& grey, const cv::Mat& smooth_image,
                            const Eigen::Vector2d& seed, const IrisLocatorOptions& options) {
  const Sampler smooth(smooth_image);
  const double lo = std::max(1.0, 0.8 * options.min_radius_px);
  const double hi = 1.15 * options.max_radius_px;
  // Every strong ring around the seed is a candidate limbus (the pupil's edge, a highlight's or
  // a lid's are candidates too); the iris is the largest credible dark disc among them.
  std::optional<Boundary> iris;
  for (double radius :
       ProfilePeakRadii(RadialEdgeProfile(smooth, seed, lo, hi, options.ray_count), lo, 0.25, 4)) {
    auto boundary = CredibleBoundary(smooth, seed, radius, options.min_radius_px,
                                     options.max_radius_px, options);
    if (!boundary) continue;
    if (!iris) {
      iris = boundary;
      continue;
    }
    const double offset = (boundary->fit.circle.centre - iris->fit.circle.centre).norm();
    const double inner = std::min(boundary->fit.circle.radius, iris->fit.circle.radius);
    const bool concentric = offset < 0.5 * inner;
    if (concentric ? boundary->fit.circle.radius > iris->fit.circle.radius
                   : boundary->support * boundary->contrast > iris->support * iris->contrast) {
      iris = boundary;
    }
  }
  if (!iris) return {};

  IrisEstimate out;
  out.centre_px = iris->fit.circle.centre;
  out.radius_px = iris->fit.circle.radius;
  out.edge_support = iris->support;
  out.contrast = iris->contrast;
  out.separability = iris->separability;
  // Each term is 0 at its floor and 1 at: three quarters of the outline, 90 grey levels (the
  // simulated iris against the sclera) and a separability of 0.7.
  const double support_term = std::clamp(
      (out.edge_support - options.min_edge_support) / (0.75 - options.min_edge_support), 0.0, 1.0);
  const double contrast_term =
      std::clamp((out.contrast - options.min_contrast) / (90 - options.min_contrast), 0.0, 1.0);
  const double separability_term = std::clamp(
      (out.separability - options.min_separability) / (0.7 - options.min_separability), 0.0, 1.0);
  out.confidence = std::cbrt(support_term * contrast_term * separability_term);
  if (!(out.confidence >= options.min_confidence) || !(out.confidence > 0)) return {};

  // The pupil: a concentric dark disc inside the iris, looked for after a grey opening that
  // removes bright spots smaller than a fifth of the iris radius (corneal highlights), which
  // would otherwise put edges inside the pupil.
  const double min_pupil = std::max(options.min_pupil_radius_px, 0.25 * out.radius_px);
  const double max_pupil = 0.7 * out.radius_px;
  if (options.use_pupil && max_pupil >= min_pupil) {
    const int se = static_cast<int>(std::lround(0.25 * out.radius_px)) + 1;
    cv::Mat opened;
    cv::morphologyEx(
        grey, opened, cv::MORPH_OPEN,
        cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * se + 1, 2 * se + 1)));
    cv::GaussianBlur(opened, opened, cv::Size(), kEdgeSigmaPx);
    const Sampler dark(opened);
    // Inside a credible iris a concentric dark disc needs less evidence: half the contrast (the
    // opening darkens the iris texture towards its minima, so the pupil stands out less).
    IrisLocatorOptions pupil_options = options;
    pupil_options.min_contrast = 0.5 * options.min_contrast;
    const double plo = std::max(1.0, min_pupil - 0.5);
    for (double radius :
         ProfilePeakRadii(RadialEdgeProfile(dark, out.centre_px, plo, max_pupil, options.ray_count),
                          plo, 1.0, 1)) {
      const auto pupil =
          CredibleBoundary(dark, out.centre_px, radius, min_pupil, max_pupil, pupil_options);
      if (!pupil || pupil->support < std::max(options.min_edge_support, 0.6)) continue;
      const double offset = (pupil->fit.circle.centre - out.centre_px).norm();
      if (offset > 0.5 * (out.radius_px - pupil->fit.circle.radius)) continue;
      out.centre_px = pupil->fit.circle.centre;
      out.pupil_radius_px = pupil->fit.circle.radius;
    }
  }
  return out;
}

}  // namespace

IrisLocatorOptions IrisLocatorOptions::ForScale(double px_per_mm, double iris_radius_mm) {
  IrisLocatorOptions options;
  options.min_radius_px = 0.6 * iris_radius_mm * px_per_mm;
  options.max_radius_px = 1.4 * iris_radius_mm * px_per_mm;
  options.min_pupil_radius_px = 2.0;
  return options;
}

Status IrisLocatorOptions::Validate() const {
  std::ostringstream problem;
  if (!(min_radius_px >= 2.0)) {
    problem << "min_radius_px is " << min_radius_px
            << "; it must be at least 2 px (a smaller disc is a blur, not an iris)";
  } else if (!(max_radius_px >= min_radius_px) || !std::isfinite(max_radius_px)) {
    problem << "max_radius_px is " << max_radius_px << "; it must be finite and at least "
            << "min_radius_px (" << min_radius_px << ")";
  } else if (!(min_pupil_radius_px > 0) || !std::isfinite(min_pupil_radius_px)) {
    problem << "min_pupil_radius_px is " << min_pupil_radius_px << "; it must be positive";
  } else if (!(min_contrast > 0) || !std::isfinite(min_contrast)) {
    problem << "min_contrast is " << min_contrast << "; it must be positive (grey levels)";
  } else if (!(min_contrast_noise_sigmas >= 0) || !std::isfinite(min_contrast_noise_sigmas)) {
    problem << "min_contrast_noise_sigmas is " << min_contrast_noise_sigmas
            << "; it must be finite and non-negative";
  } else if (!(min_separability >= 0 && min_separability < 1)) {
    problem << "min_separability is " << min_separability << "; it must lie in [0, 1)";
  } else if (!(min_edge_support > 0 && min_edge_support < 1)) {
    problem << "min_edge_support is " << min_edge_support << "; it must lie in (0, 1)";
  } else if (!(min_confidence >= 0 && min_confidence < 1)) {
    problem << "min_confidence is " << min_confidence << "; it must lie in [0, 1)";
  } else if (ray_count < 16 || ray_count > 4096) {
    problem << "ray_count is " << ray_count << "; it must lie in [16, 4096]";
  } else {
    return Status::Ok();
  }
  return InvalidArgument("IrisLocatorOptions: " + problem.str());
}

Result<IrisEstimate> LocateIrisCentre(const cv::Mat& eye_region,
                                      const IrisLocatorOptions& options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  if (eye_region.empty() || eye_region.dims != 2) {
    return InvalidArgument(
        "LocateIrisCentre: the eye region is empty; pass the pixels around one "
        "eye of the frontal face image");
  }
  ENSEMBLE_ASSIGN_OR_RETURN(const cv::Mat grey, ToGreyFloat(eye_region));
  // A disc of min_radius_px and the ring around it must fit.
  const double needed = 2 * (options.min_radius_px + 2);
  if (grey.cols < needed || grey.rows < needed) return IrisEstimate{};

  cv::Mat smooth;
  cv::GaussianBlur(grey, smooth, cv::Size(), kEdgeSigmaPx);
  // The contrast a disc needs: at least min_contrast, and min_contrast_noise_sigmas σ of the
  // noise left after the blur (white noise of σ is σ / (2 √π s) after a Gaussian of σ s).
  IrisLocatorOptions effective = options;
  effective.min_contrast =
      std::max(options.min_contrast, options.min_contrast_noise_sigmas * NoiseSigma(grey) /
                                         (2 * std::sqrt(std::numbers::pi) * kEdgeSigmaPx));
  IrisEstimate best;
  for (const Eigen::Vector2d& seed : MeansOfGradientsSeeds(grey, effective)) {
    IrisEstimate candidate = LocateFromSeed(grey, smooth, seed, effective);
    if (candidate.confidence > best.confidence) best = candidate;
  }
  return best;
}

}  // namespace ensemble::gaze
