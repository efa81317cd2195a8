#include "calib/report.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <sstream>
#include <string_view>
#include <utility>

#include <Eigen/Eigenvalues>
#include <nlohmann/json.hpp>

#include "core/html.h"

namespace ensemble::calib {

namespace fs = std::filesystem;
using Json = nlohmann::json;

CentreUncertaintyMm CentreUncertainty3Sigma(const Eigen::Matrix3d& centre_covariance_m2) {
  constexpr double kMmPerM = 1000.0;
  const auto sigma3_mm = [](double variance_m2) {
    return 3.0 * std::sqrt(std::max(variance_m2, 0.0)) * kMmPerM;
  };
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(centre_covariance_m2,
                                                             Eigen::EigenvaluesOnly);
  CentreUncertaintyMm u;
  u.largest_axis = sigma3_mm(eigen.eigenvalues().maxCoeff());
  for (int axis = 0; axis < 3; ++axis)
    u.per_axis[axis] = sigma3_mm(centre_covariance_m2(axis, axis));
  return u;
}

int CoverageGrid::MaxCount() const {
  return counts.empty() ? 0 : *std::max_element(counts.begin(), counts.end());
}

double CoverageGrid::CoveredFraction() const {
  if (counts.empty()) return 0.0;
  const auto covered = std::count_if(counts.begin(), counts.end(), [](int n) { return n > 0; });
  return static_cast<double>(covered) / static_cast<double>(counts.size());
}

CoverageGrid ComputeCoverage(const CameraReport& camera, int columns, int rows) {
  ENSEMBLE_CHECK(columns > 0 && rows > 0, "coverage grid of ", columns, "x", rows);
  CoverageGrid grid;
  if (camera.width_px <= 0 || camera.height_px <= 0) return grid;
  grid.columns = columns;
  grid.rows = rows;
  grid.counts.assign(static_cast<std::size_t>(columns * rows), 0);
  // Pixel centres are at integers, so the image spans [-0.5, size - 0.5].
  const auto cell = [](double pixel, int size_px, int cells) {
    const double at = std::floor((pixel + 0.5) / size_px * cells);
    return std::clamp(static_cast<int>(std::isfinite(at) ? at : 0.0), 0, cells - 1);
  };
  for (const Eigen::Vector2d& corner : camera.corners_px) {
    ++grid.counts[cell(corner.y(), camera.height_px, rows) * columns +
                  cell(corner.x(), camera.width_px, columns)];
  }
  return grid;
}

namespace {

double Median(std::vector<double> values) {
  if (values.empty()) return std::nan("");
  const auto mid = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
  std::nth_element(values.begin(), mid, values.end());
  if (values.size() % 2 == 1) return *mid;
  return 0.5 * (*mid + *std::max_element(values.begin(), mid));
}

// The q-quantile (0..1) with linear interpolation between order statistics; NaN when empty.
double Quantile(std::vector<double> values, double q) {
  if (values.empty()) return std::nan("");
  std::sort(values.begin(), values.end());
  const double at = q * static_cast<double>(values.size() - 1);
  const auto below = static_cast<std::size_t>(std::floor(at));
  const std::size_t above = std::min(below + 1, values.size() - 1);
  return values[below] + (at - static_cast<double>(below)) * (values[above] - values[below]);
}

// The smallest of 1, 2, 2.5, 5 × 10^k that is >= value (value > 0): round axis limits.
double NiceCeil(double value) {
  const double decade = std::pow(10.0, std::floor(std::log10(value)));
  for (const double step : {1.0, 2.0, 2.5, 5.0, 10.0}) {
    if (step * decade >= value * (1 - 1e-12)) return step * decade;
  }
  return 10.0 * decade;
}

// The median RMS of every camera but `index`; NaN when no other camera has corners.
double OthersMedianRms(const std::vector<CameraReport>& cameras, std::size_t index) {
  std::vector<double> others;
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    // A camera without corners has no RMS to compare against.
    if (i != index && cameras[i].corners > 0) others.push_back(cameras[i].rms_px);
  }
  return Median(others);
}

}  // namespace

bool RmsFarAboveOthers(const std::vector<CameraReport>& cameras, std::size_t index) {
  ENSEMBLE_CHECK(index < cameras.size(), "camera ", index, " of ", cameras.size());
  const double median = OthersMedianRms(cameras, index);
  const double rms = cameras[index].rms_px;
  // False for a NaN median: nothing to compare against.
  return rms > kRmsFlagRatio * median && rms - median >= kRmsFlagMinExcessPx;
}

namespace {

// ---------------------------------------------------------------------------------------------
// Text.

// `value` with `decimals` digits after the point; "—" for a value that is not a number.
std::string Fixed(double value, int decimals) {
  if (!std::isfinite(value)) return "—";
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", decimals, value);
  return buffer;
}

// The shortest text for a round number (0.25, 2, 1e+03).
std::string Short(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%g", value);
  return buffer;
}

std::string Percent(double fraction) {
  return Fixed(100.0 * fraction, 0) + " %";
}

// Decimals that show two significant digits of `spread` (a 3σ): any more would print noise.
int DecimalsFor(double spread, int fallback) {
  if (!std::isfinite(spread) || spread <= 0) return fallback;
  return std::clamp(1 - static_cast<int>(std::floor(std::log10(spread))), 0, 9);
}

// "1203.4 ± 1.3", or "0.1 (fixed)" for a term the bundle adjustment held fixed.
std::string WithThreeSigma(const Uncertain& u, int fallback_decimals) {
  if (u.sigma == 0) return Fixed(u.value, fallback_decimals) + " (fixed)";
  const int decimals = DecimalsFor(3 * u.sigma, fallback_decimals);
  return Fixed(u.value, decimals) + " ± " + Fixed(3 * u.sigma, decimals);
}

std::string Join(const std::vector<std::string>& parts, std::string_view separator) {
  std::string out;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    if (i > 0) out += separator;
    out += parts[i];
  }
  return out;
}

std::string Plural(std::size_t n, std::string_view one, std::string_view many) {
  return std::to_string(n) + " " + std::string(n == 1 ? one : many);
}

// ---------------------------------------------------------------------------------------------
// Markup.

// An SVG drawing built element by element, in SVG user units (CSS px).
class Svg {
 public:
  Svg(std::string_view css_class, double width, double height, std::string_view label) {
    out_ << "<svg class=\"" << css_class << "\" xmlns=\"http://www.w3.org/2000/svg\" width=\""
         << Num(width) << "\" height=\"" << Num(height) << "\" viewBox=\"0 0 " << Num(width) << ' '
         << Num(height) << "\" role=\"img\" aria-label=\"" << HtmlEscape(label) << "\">\n";
  }

  // `tooltip` becomes the element's <title>, which browsers show on hover without any script.
  void Rect(double x, double y, double w, double h, std::string_view css_class,
            std::string_view tooltip = {}, std::optional<double> fill_opacity = std::nullopt) {
    std::string attributes = "x=\"" + Num(x) + "\" y=\"" + Num(y) + "\" width=\"" + Num(w) +
                             "\" height=\"" + Num(h) + "\"";
    if (fill_opacity) attributes += " fill-opacity=\"" + Fixed(*fill_opacity, 2) + "\"";
    Element("rect", attributes, css_class, tooltip);
  }
  void Line(const Eigen::Vector2d& from, const Eigen::Vector2d& to, std::string_view css_class,
            std::string_view tooltip = {}, std::optional<double> stroke_width = std::nullopt) {
    std::string attributes = "x1=\"" + Num(from.x()) + "\" y1=\"" + Num(from.y()) + "\" x2=\"" +
                             Num(to.x()) + "\" y2=\"" + Num(to.y()) + "\"";
    if (stroke_width) attributes += " stroke-width=\"" + Fixed(*stroke_width, 1) + "\"";
    Element("line", attributes, css_class, tooltip);
  }
  void Circle(const Eigen::Vector2d& centre, double radius, std::string_view css_class,
              std::string_view tooltip = {}) {
    Element(
        "circle",
        "cx=\"" + Num(centre.x()) + "\" cy=\"" + Num(centre.y()) + "\" r=\"" + Num(radius) + "\"",
        css_class, tooltip);
  }
  // Zero-length round-capped segments: one dot per point at a fraction of a <circle>'s bytes.
  void Dots(const std::vector<Eigen::Vector2d>& points, std::string_view css_class) {
    if (points.empty()) return;
    std::string path;
    for (const Eigen::Vector2d& p : points) path += "M" + Num(p.x()) + " " + Num(p.y()) + "h0";
    Element("path", "d=\"" + path + "\"", css_class, {});
  }
  // `anchor`: start, middle or end.
  void Text(double x, double y, std::string_view text, std::string_view css_class = {},
            std::string_view anchor = "start") {
    out_ << "<text x=\"" << Num(x) << "\" y=\"" << Num(y) << "\" text-anchor=\"" << anchor << '"'
         << ClassAttribute(css_class) << '>' << HtmlEscape(text) << "</text>\n";
  }

  std::string Finish() {
    out_ << "</svg>\n";
    return out_.str();
  }

 private:
  static std::string Num(double v) { return Fixed(v, 1); }
  static std::string ClassAttribute(std::string_view css_class) {
    return css_class.empty() ? "" : " class=\"" + std::string(css_class) + "\"";
  }
  void Element(std::string_view tag, const std::string& attributes, std::string_view css_class,
               std::string_view tooltip) {
    out_ << '<' << tag << ' ' << attributes << ClassAttribute(css_class);
    if (tooltip.empty()) {
      out_ << "/>\n";
    } else {
      out_ << "><title>" << HtmlEscape(tooltip) << "</title></" << tag << ">\n";
    }
  }

  std::ostringstream out_;
};

// An HTML table; cells are HTML (escape text with HtmlEscape()), headers are text.
class HtmlTable {
 public:
  explicit HtmlTable(const std::vector<std::string>& headers) {
    out_ << "<table>\n<thead><tr>";
    for (const std::string& h : headers) out_ << "<th>" << HtmlEscape(h) << "</th>";
    out_ << "</tr></thead>\n<tbody>\n";
  }
  // A cell is {html, css class}; the class may be empty.
  void Row(const std::vector<std::pair<std::string, std::string>>& cells) {
    out_ << "<tr>";
    for (const auto& [html, css_class] : cells) {
      out_ << (css_class.empty() ? "<td>" : "<td class=\"" + css_class + "\">") << html << "</td>";
    }
    out_ << "</tr>\n";
  }
  std::string Finish() {
    out_ << "</tbody>\n</table>\n";
    return out_.str();
  }

 private:
  std::ostringstream out_;
};

using Cells = std::vector<std::pair<std::string, std::string>>;

// ---------------------------------------------------------------------------------------------
// The figures, computed once: the page and report.json both print these.

constexpr std::array<const char*, 9> kIntrinsicNames = {"fx", "fy", "cx", "cy", "k1",
                                                        "k2", "p1", "p2", "k3"};
// Decimals for an intrinsic without a σ: pixels for fx..cy, distortion terms finer.
int FallbackDecimals(std::size_t intrinsic) {
  return intrinsic < 4 ? 2 : 5;
}

struct HistogramAxis {
  double max_px = 1.0;
  int bins = 25;  // round bin widths (0.04, 0.08, 0.1, 0.2 px) on NiceCeil's axis ends
  double bin_width_px() const { return max_px / bins; }
};

struct Histogram {
  std::vector<int> counts;
  int overflow = 0;  // residuals past the axis
};

struct CameraFigures {
  const CameraReport* camera = nullptr;
  const Camera* calibrated = nullptr;  // null: not in the calibration
  bool reference = false;
  bool unconnected = false;
  double median_px = 0;
  double p95_px = 0;
  double max_px = 0;
  double outlier_fraction = 0;  // of the corners found, the share removed
  CentreUncertaintyMm centre;
  CoverageGrid coverage;
  Histogram histogram;
  double others_median_rms_px = 0;
  bool rms_far_above_others = false;
  bool low_coverage = false;
  bool many_outliers = false;
};

struct Figures {
  const CalibrationReport* report = nullptr;
  std::map<CameraId, std::string> names;
  HistogramAxis axis;
  std::vector<CameraFigures> cameras;
  std::vector<Outlier> outliers_worst_first;
  // Named in the report as unconnected, or reported on but missing from the calibration.
  std::vector<std::string> unconnected_names;

  std::string Name(CameraId id) const {
    const auto it = names.find(id);
    return it != names.end() ? it->second : ToString(id);
  }
};

Histogram Bin(const std::vector<double>& residuals_px, const HistogramAxis& axis) {
  Histogram h;
  h.counts.assign(static_cast<std::size_t>(axis.bins), 0);
  for (const double r : residuals_px) {
    if (!(r <= axis.max_px)) {  // also counts a NaN residual instead of losing it
      ++h.overflow;
      continue;
    }
    const int bin = std::min(static_cast<int>(r / axis.bin_width_px()), axis.bins - 1);
    ++h.counts[static_cast<std::size_t>(std::max(bin, 0))];
  }
  return h;
}

// The common axis ends at a round number past the 99.5th percentile of every residual, so that a
// few wild residuals do not squeeze every histogram into its first bar; those land in overflow.
HistogramAxis CommonAxis(const std::vector<CameraReport>& cameras) {
  std::vector<double> all;
  for (const CameraReport& c : cameras) {
    for (const double r : c.residuals_px) {
      if (std::isfinite(r)) all.push_back(r);
    }
  }
  HistogramAxis axis;
  const double top = Quantile(all, 0.995);
  if (std::isfinite(top) && top > 0) axis.max_px = NiceCeil(top);
  return axis;
}

Figures ComputeFigures(const CalibrationReport& report) {
  Figures f;
  f.report = &report;
  for (const CameraReport& c : report.cameras) f.names[c.id] = c.name;
  f.axis = CommonAxis(report.cameras);
  for (std::size_t i = 0; i < report.cameras.size(); ++i) {
    const CameraReport& c = report.cameras[i];
    CameraFigures cf;
    cf.camera = &c;
    cf.calibrated = report.calibration.Find(c.id);
    cf.reference = c.id == report.reference_camera;
    cf.unconnected = cf.calibrated == nullptr ||
                     std::find(report.unconnected_cameras.begin(), report.unconnected_cameras.end(),
                               c.name) != report.unconnected_cameras.end();
    cf.median_px = Median(c.residuals_px);
    cf.p95_px = Quantile(c.residuals_px, 0.95);
    cf.max_px = Quantile(c.residuals_px, 1.0);
    const int found = c.corners + c.outliers;
    cf.outlier_fraction = found > 0 ? static_cast<double>(c.outliers) / found : 0.0;
    cf.centre = CentreUncertainty3Sigma(c.centre_covariance_m2);
    cf.coverage = ComputeCoverage(c);
    cf.histogram = Bin(c.residuals_px, f.axis);
    cf.others_median_rms_px = OthersMedianRms(report.cameras, i);
    cf.rms_far_above_others = RmsFarAboveOthers(report.cameras, i);
    cf.low_coverage = cf.coverage.CoveredFraction() < kLowCoverageFraction;
    cf.many_outliers = cf.outlier_fraction > kHighOutlierFraction;
    f.cameras.push_back(std::move(cf));
  }
  f.unconnected_names = report.unconnected_cameras;
  for (const CameraFigures& c : f.cameras) {
    const auto& names = f.unconnected_names;
    if (c.unconnected && std::find(names.begin(), names.end(), c.camera->name) == names.end()) {
      f.unconnected_names.push_back(c.camera->name);
    }
  }
  f.outliers_worst_first = report.outliers;
  std::stable_sort(
      f.outliers_worst_first.begin(), f.outliers_worst_first.end(),
      [](const Outlier& a, const Outlier& b) { return a.residual_px > b.residual_px; });
  return f;
}

// ---------------------------------------------------------------------------------------------
// The page, section by section.

constexpr std::string_view kCss = R"css(
body { font: 14px/1.45 system-ui, sans-serif; margin: 1.5em auto; max-width: 1400px; padding: 0 1em;
       color: #1d232a; }
h1 { font-size: 1.6em; } h2 { margin-top: 2em; border-bottom: 1px solid #ccd; }
table { border-collapse: collapse; margin: 0.5em 0; }
th, td { padding: 0.2em 0.6em; border-bottom: 1px solid #e3e6ea; text-align: right;
         white-space: nowrap; }
th:first-child, td:first-child { text-align: left; }
thead th { background: #f2f4f7; position: sticky; top: 0; }
.scroll { overflow-x: auto; }
.bad { background: #fde2e0; color: #8c1c13; font-weight: 600; }
.ok { color: #1e6b34; }
.problems li { color: #8c1c13; }
.note { color: #59636e; max-width: 60em; }
pre { background: #f6f8fa; padding: 0.6em; white-space: pre-wrap; }
dl.summary { display: grid; grid-template-columns: max-content auto; gap: 0.15em 1.2em; }
dl.summary dt { color: #59636e; } dl.summary dd { margin: 0; }
.figures { display: flex; flex-wrap: wrap; gap: 1em; }
figure { margin: 0; } figcaption { font-size: 0.9em; color: #3a434d; max-width: 340px; }
svg text { font: 10px system-ui, sans-serif; fill: #3a434d; }
svg .axis { stroke: #59636e; stroke-width: 1; }
svg .bar { fill: #4a78b5; } svg .overflow { fill: #c0392b; }
svg .rms { stroke: #c0392b; stroke-width: 1.5; stroke-dasharray: 4 2; }
svg text.rms-label { fill: #c0392b; }
svg .image { fill: #fff; stroke: #59636e; stroke-width: 1; }
svg .cell { fill: #2e7d32; stroke: #c8d0d8; stroke-width: 0.5; }
svg .empty { fill: #fde2e0; fill-opacity: 0.6; stroke: #c0392b; stroke-width: 0.5;
             stroke-dasharray: 3 2; }
svg .dots { stroke: #0d2f5c; stroke-width: 2; stroke-linecap: round; fill: none; }
svg .edge { stroke: #aab4bf; stroke-opacity: 0.7; }
svg .tree { stroke: #1f6feb; stroke-opacity: 0.9; }
svg .node { fill: #fff; stroke: #1d232a; stroke-width: 1.5; }
svg .node.reference { stroke-width: 4; }
svg .node.unconnected { fill: #fde2e0; stroke: #c0392b; }
svg .view-axis { stroke: #1d232a; stroke-width: 1.5; }
svg .scale { stroke: #1d232a; stroke-width: 2; }
svg .aside { fill: #f6f8fa; stroke: #c8d0d8; }
)css";

std::string FindingsSection(const Figures& f) {
  const CalibrationReport& r = *f.report;
  std::vector<std::string> problems;
  if (r.calibration.cameras.empty()) problems.push_back("No camera was calibrated.");
  if (!f.unconnected_names.empty()) {
    std::vector<std::string> names;
    for (const std::string& n : f.unconnected_names)
      names.push_back("<b>" + HtmlEscape(n) + "</b>");
    problems.push_back(Plural(names.size(), "camera shares", "cameras share") +
                       " no board view with the calibrated cameras and " +
                       (names.size() == 1 ? "was" : "were") +
                       " not calibrated: " + Join(names, ", ") +
                       ". Show the board where each of them sees it together with a calibrated "
                       "camera, and calibrate again.");
  }
  for (const CameraFigures& c : f.cameras) {
    const std::string name = "<b>" + HtmlEscape(c.camera->name) + "</b>";
    if (c.rms_far_above_others) {
      problems.push_back(name + ": RMS " + Fixed(c.camera->rms_px, 3) +
                         " px is far above the other cameras' median (" +
                         Fixed(c.others_median_rms_px, 3) +
                         " px). Check its focus, its lens model "
                         "(distortion terms) and whether it was knocked during the take.");
    }
    if (c.many_outliers) {
      problems.push_back(name + ": " + Percent(c.outlier_fraction) +
                         " of its corners were removed as outliers (motion blur, a bent board, "
                         "or a wrong detection?).");
    }
    if (c.low_coverage) {
      problems.push_back(name + ": corners cover only " + Percent(c.coverage.CoveredFraction()) +
                         " of the image grid; its lens distortion is extrapolated, not measured, "
                         "in the empty cells. Show the board near that image's edges and corners.");
    }
  }
  std::string html = "<h2 id=\"findings\">Findings</h2>\n";
  if (problems.empty()) return html + "<p class=\"ok\">No problems found by these checks.</p>\n";
  html += "<ul class=\"problems\">\n";
  for (const std::string& p : problems) html += "<li>" + p + "</li>\n";
  return html + "</ul>\n";
}

std::string SummarySection(const Figures& f) {
  const CalibrationReport& r = *f.report;
  std::vector<std::pair<std::string, std::string>> items;  // {term, html}
  items.emplace_back("Cameras calibrated", std::to_string(r.calibration.cameras.size()));
  if (f.unconnected_names.empty()) {
    items.emplace_back("Cameras unconnected", "none");
  } else {
    std::vector<std::string> names;
    for (const std::string& n : f.unconnected_names) names.push_back(HtmlEscape(n));
    items.emplace_back("Cameras unconnected", "<span class=\"bad\">" +
                                                  std::to_string(names.size()) + ": " +
                                                  Join(names, ", ") + "</span>");
  }
  items.emplace_back("Board poses", std::to_string(r.board_poses));
  items.emplace_back("Reprojection RMS", Fixed(r.rms_px, 3) + " px (after removing outliers)");
  items.emplace_back("Residual σ",
                     Fixed(r.residual_sigma_px, 3) + " px (scales every uncertainty)");
  items.emplace_back("Outliers removed", std::to_string(r.outliers.size()));
  items.emplace_back("Reference camera", HtmlEscape(f.Name(r.reference_camera)));
  items.emplace_back("World frame", r.world_frame.empty() ? "—" : HtmlEscape(r.world_frame));
  items.emplace_back("Floor fit RMS",
                     r.floor_rms_m > 0 ? Fixed(r.floor_rms_m * 1000.0, 2) + " mm" : "— (no floor)");
  items.emplace_back("Stage timings", "initialization " + Fixed(r.init_seconds, 2) +
                                          " s, bundle adjustment " +
                                          Fixed(r.bundle_adjustment_seconds, 2) +
                                          " s, covariance " + Fixed(r.covariance_seconds, 2) +
                                          " s (Ceres: " + Fixed(r.ceres_total_seconds, 2) + " s)");
  std::string html = "<h2 id=\"summary\">Summary</h2>\n<dl class=\"summary\">\n";
  for (const auto& [term, value] : items) html += "<dt>" + term + "</dt><dd>" + value + "</dd>\n";
  html += "</dl>\n<p>Ceres:</p>\n<pre>" +
          HtmlEscape(r.ceres_summary.empty() ? "(no summary)" : r.ceres_summary) + "</pre>\n";
  return html;
}

std::string CameraTableSection(const Figures& f) {
  std::vector<std::string> headers = {
      "Camera", "Image", "Views", "Corners", "Outliers", "RMS px", "Median / p95 / max px"};
  for (const char* name : kIntrinsicNames) headers.push_back(std::string(name) + " ± 3σ");
  headers.insert(headers.end(), {"Centre 3σ mm (largest axis)", "x / y / z mm", "Coverage"});
  HtmlTable table(headers);
  for (const CameraFigures& c : f.cameras) {
    const CameraReport& cam = *c.camera;
    std::string name = HtmlEscape(cam.name);
    if (c.reference) name += " (reference)";
    if (c.unconnected) name += " (unconnected)";
    Cells cells = {
        {name, c.unconnected ? "bad" : ""},
        {std::to_string(cam.width_px) + "×" + std::to_string(cam.height_px), ""},
        {std::to_string(cam.views), ""},
        {std::to_string(cam.corners), ""},
        {std::to_string(cam.outliers) + " (" + Fixed(100.0 * c.outlier_fraction, 1) + " %)",
         c.many_outliers ? "bad" : ""},
        {Fixed(cam.rms_px, 3), c.rms_far_above_others ? "bad" : ""},
        {Fixed(c.median_px, 2) + " / " + Fixed(c.p95_px, 2) + " / " + Fixed(c.max_px, 2), ""},
    };
    for (std::size_t i = 0; i < cam.intrinsics.size(); ++i) {
      cells.emplace_back(WithThreeSigma(cam.intrinsics[i], FallbackDecimals(i)), "");
    }
    if (c.calibrated == nullptr) {
      cells.insert(cells.end(), {{"— (not calibrated)", "bad"}, {"—", ""}});
    } else if (c.reference && c.centre.largest_axis == 0) {
      cells.insert(cells.end(), {{"0 (fixes the gauge)", ""}, {"—", ""}});
    } else {
      const Eigen::Vector3d& a = c.centre.per_axis;
      cells.insert(cells.end(),
                   {{Fixed(c.centre.largest_axis, 1), ""},
                    {Fixed(a.x(), 1) + " / " + Fixed(a.y(), 1) + " / " + Fixed(a.z(), 1), ""}});
    }
    cells.emplace_back(Percent(c.coverage.CoveredFraction()), c.low_coverage ? "bad" : "");
    table.Row(cells);
  }
  return "<h2 id=\"cameras\">Cameras</h2>\n<div class=\"scroll\">\n" + table.Finish() +
         "</div>\n<p class=\"note\">Residuals are those of the corners kept in the final solve. "
         "Uncertainties are the bundle adjustment's formal 3σ (linearised, scaled by the residual "
         "σ): they say how well the views pin a parameter down under the lens model, not how "
         "wrong that model is. Camera centres are uncertain relative to the reference camera, "
         "which fixes the gauge; the floor fit's error is not included. Red: RMS above " +
         Fixed(kRmsFlagRatio, 1) + "× the other cameras' median, more than " +
         Percent(kHighOutlierFraction) + " outliers, or corners in fewer than " +
         Percent(kLowCoverageFraction) + " of the " + std::to_string(kCoverageColumns) + "×" +
         std::to_string(kCoverageRows) + " image cells.</p>\n";
}

std::string HistogramSvg(const CameraFigures& c, const HistogramAxis& axis) {
  constexpr double kWidth = 340, kHeight = 150;
  constexpr double kLeft = 34, kRight = 36, kTop = 16, kBottom = 28;  // the overflow bar sits right
  const double plot_w = kWidth - kLeft - kRight, plot_h = kHeight - kTop - kBottom;
  const double base_y = kTop + plot_h;
  const auto x_of = [&](double px) { return kLeft + px / axis.max_px * plot_w; };
  Svg svg("histogram", kWidth, kHeight, "residual histogram of " + c.camera->name);

  const int max_count = std::max(c.histogram.overflow, *std::max_element(c.histogram.counts.begin(),
                                                                         c.histogram.counts.end()));
  const auto bar_h = [&](int n) { return max_count > 0 ? plot_h * n / max_count : 0.0; };
  const double bin_w = axis.bin_width_px();
  for (int b = 0; b < axis.bins; ++b) {
    const int n = c.histogram.counts[static_cast<std::size_t>(b)];
    if (n == 0) continue;
    svg.Rect(x_of(b * bin_w), base_y - bar_h(n), plot_w / axis.bins, bar_h(n), "bar",
             Fixed(b * bin_w, 2) + "–" + Fixed((b + 1) * bin_w, 2) + " px: " + std::to_string(n));
  }
  if (c.histogram.overflow > 0) {
    const double x = kLeft + plot_w + 14, h = bar_h(c.histogram.overflow);
    svg.Rect(x, base_y - h, 14, h, "overflow",
             "> " + Fixed(axis.max_px, 2) + " px: " + std::to_string(c.histogram.overflow));
    svg.Text(x + 7, base_y - h - 3, std::to_string(c.histogram.overflow), "", "middle");
  }

  svg.Line({kLeft, base_y}, {kLeft + plot_w, base_y}, "axis");
  svg.Line({kLeft, kTop}, {kLeft, base_y}, "axis");
  // Ticks at a round step, at most five intervals.
  const double tick_px = NiceCeil(axis.max_px / 5);
  for (int t = 0; t * tick_px <= axis.max_px * (1 + 1e-9); ++t) {
    svg.Line({x_of(t * tick_px), base_y}, {x_of(t * tick_px), base_y + 3}, "axis");
    svg.Text(x_of(t * tick_px), base_y + 13, Short(t * tick_px), "", "middle");
  }
  svg.Text(kLeft + plot_w / 2, kHeight - 3, "residual px", "", "middle");
  svg.Text(kLeft - 4, kTop + 4, std::to_string(max_count), "", "end");
  svg.Text(kLeft - 4, base_y, "0", "", "end");

  if (c.camera->residuals_px.empty()) {
    svg.Text(kLeft + plot_w / 2, kTop + plot_h / 2, "no residuals", "", "middle");
  } else {
    // An RMS past the axis is marked at its end, with its value, rather than left out.
    const double rms_x = x_of(std::min(c.camera->rms_px, axis.max_px));
    svg.Line({rms_x, kTop - 2}, {rms_x, base_y}, "rms");
    svg.Text(rms_x + 3, kTop - 5, "RMS " + Fixed(c.camera->rms_px, 3) + " px", "rms-label");
  }
  return svg.Finish();
}

std::string Figure(const std::string& svg, const std::string& caption_html) {
  return "<figure>\n" + svg + "<figcaption>" + caption_html + "</figcaption>\n</figure>\n";
}

std::string HistogramSection(const Figures& f) {
  std::string html = "<h2 id=\"residuals\">Residual histograms</h2>\n<p class=\"note\">" +
                     std::to_string(f.axis.bins) + " bins of " + Fixed(f.axis.bin_width_px(), 3) +
                     " px on a common axis to " + Fixed(f.axis.max_px, 2) +
                     " px; residuals past it are counted in the red bar on the right. Bar "
                     "heights are per camera (the count at the top of each axis).</p>\n"
                     "<div class=\"figures\">\n";
  for (const CameraFigures& c : f.cameras) {
    html += Figure(HistogramSvg(c, f.axis),
                   "<b>" + HtmlEscape(c.camera->name) +
                       "</b>: " + Plural(c.camera->residuals_px.size(), "residual", "residuals") +
                       ", RMS " + Fixed(c.camera->rms_px, 3) + " px, median " +
                       Fixed(c.median_px, 3) + ", 95th percentile " + Fixed(c.p95_px, 3) +
                       ", max " + Fixed(c.max_px, 3) + " px" +
                       (c.histogram.overflow > 0
                            ? ", " + std::to_string(c.histogram.overflow) + " past the axis"
                            : ""));
  }
  return html + "</div>\n";
}

std::string CoverageSvg(const CameraFigures& c) {
  const CameraReport& cam = *c.camera;
  constexpr double kLongSide = 320, kMargin = 4;
  if (c.coverage.counts.empty()) {
    Svg svg("coverage", kLongSide + 2 * kMargin, 40, "board coverage of " + cam.name);
    svg.Text(kMargin, 24, "image size unknown: no coverage map");
    return svg.Finish();
  }
  // The long side of the image is drawn kLongSide px long.
  const double scale = kLongSide / std::max(cam.width_px, cam.height_px);
  Svg svg("coverage", cam.width_px * scale + 2 * kMargin, cam.height_px * scale + 2 * kMargin,
          "board coverage of " + cam.name);
  const double cell_w = cam.width_px * scale / c.coverage.columns;
  const double cell_h = cam.height_px * scale / c.coverage.rows;
  svg.Rect(kMargin, kMargin, cam.width_px * scale, cam.height_px * scale, "image");
  const int max_count = c.coverage.MaxCount();
  for (int row = 0; row < c.coverage.rows; ++row) {
    for (int col = 0; col < c.coverage.columns; ++col) {
      const int n = c.coverage.Count(col, row);
      const std::string tooltip = "cell (" + std::to_string(col) + ", " + std::to_string(row) +
                                  "): " + Plural(static_cast<std::size_t>(n), "corner", "corners");
      const double x = kMargin + col * cell_w, y = kMargin + row * cell_h;
      if (n == 0) {
        svg.Rect(x, y, cell_w, cell_h, "empty", tooltip);
      } else {
        svg.Rect(x, y, cell_w, cell_h, "cell", tooltip, 0.08 + 0.5 * n / max_count);
      }
    }
  }
  std::vector<Eigen::Vector2d> dots;
  dots.reserve(cam.corners_px.size());
  for (const Eigen::Vector2d& p : cam.corners_px) {
    dots.push_back(Eigen::Vector2d::Constant(kMargin) + (p + Eigen::Vector2d(0.5, 0.5)) * scale);
  }
  svg.Dots(dots, "dots");
  return svg.Finish();
}

std::string CoverageSection(const Figures& f) {
  std::string html =
      "<h2 id=\"coverage\">Board coverage</h2>\n<p class=\"note\">Every corner used in the final "
      "solve, on the image; the " +
      std::to_string(kCoverageColumns) + "×" + std::to_string(kCoverageRows) +
      " cells are shaded by corner count, and cells without a corner are red: there the lens "
      "model is extrapolated.</p>\n<div class=\"figures\">\n";
  for (const CameraFigures& c : f.cameras) {
    const int cells = c.coverage.columns * c.coverage.rows;
    const auto covered = static_cast<int>(std::lround(c.coverage.CoveredFraction() * cells));
    html += Figure(CoverageSvg(c),
                   "<b>" + HtmlEscape(c.camera->name) +
                       "</b>: " + Plural(c.camera->corners_px.size(), "corner", "corners") + "; " +
                       std::to_string(covered) + " of " + std::to_string(cells) +
                       " cells covered (" + Percent(c.coverage.CoveredFraction()) + ")");
  }
  return html + "</div>\n";
}

// A camera in the co-visibility graph: placed from above by its centre, or in the row aside.
struct GraphNode {
  std::optional<CameraId> id;
  std::string name;
  std::optional<Eigen::Vector2d> xy_m;                // world x, y of the centre; none: aside
  Eigen::Vector2d view_xy = Eigen::Vector2d::Zero();  // the optical axis seen from above
  bool reference = false;
  bool unconnected = false;
  Eigen::Vector2d svg = Eigen::Vector2d::Zero();
};

std::vector<GraphNode> GraphNodes(const Figures& f) {
  const CalibrationReport& r = *f.report;
  std::vector<GraphNode> nodes;
  const auto has_node = [&](const std::string& name) {
    return std::any_of(nodes.begin(), nodes.end(),
                       [&](const GraphNode& n) { return n.name == name; });
  };
  for (const Camera& cam : r.calibration.cameras) {
    GraphNode n;
    n.id = cam.id;
    n.name = f.Name(cam.id);
    n.xy_m = cam.CentreInWorld().head<2>();
    n.view_xy = cam.OpticalAxisInWorld().head<2>();
    n.reference = cam.id == r.reference_camera;
    nodes.push_back(n);
  }
  for (const CameraFigures& c : f.cameras) {
    if (c.calibrated != nullptr) continue;
    GraphNode n;
    n.id = c.camera->id;
    n.name = c.camera->name;
    n.unconnected = true;
    nodes.push_back(n);
  }
  for (const std::string& name : r.unconnected_cameras) {
    if (has_node(name)) {
      for (GraphNode& n : nodes) n.unconnected = n.unconnected || n.name == name;
    } else {
      GraphNode n;
      n.name = name;
      n.unconnected = true;
      nodes.push_back(n);
    }
  }
  return nodes;
}

std::string CovisibilitySvg(const Figures& f, std::vector<GraphNode>& nodes) {
  constexpr double kWidth = 720, kPlacedHeight = 480, kAsideHeight = 80, kMargin = 50;
  constexpr double kNodeRadius = 9;
  const bool any_aside =
      std::any_of(nodes.begin(), nodes.end(), [](const GraphNode& n) { return !n.xy_m; });
  Svg svg("covisibility", kWidth, kPlacedHeight + (any_aside ? kAsideHeight : 0),
          "camera co-visibility graph");

  // Seen from above: world x to the right, world y up the page, one scale for both axes.
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (const GraphNode& n : nodes) {
    if (!n.xy_m) continue;
    lo = lo.cwiseMin(*n.xy_m);
    hi = hi.cwiseMax(*n.xy_m);
  }
  const bool any_placed = lo.x() <= hi.x();
  const Eigen::Vector2d extent_m = any_placed ? Eigen::Vector2d(hi - lo) : Eigen::Vector2d::Zero();
  const double usable_w = kWidth - 2 * kMargin, usable_h = kPlacedHeight - 2 * kMargin;
  const double px_per_m =
      std::min(usable_w / std::max(extent_m.x(), 1e-9), usable_h / std::max(extent_m.y(), 1e-9));
  const double scale = std::isfinite(px_per_m) && extent_m.maxCoeff() > 1e-9 ? px_per_m : 0.0;
  const Eigen::Vector2d mid_m =
      any_placed ? Eigen::Vector2d((lo + hi) / 2) : Eigen::Vector2d::Zero();
  int aside_count = 0;
  for (const GraphNode& n : nodes) aside_count += n.xy_m ? 0 : 1;
  int aside_index = 0;
  for (GraphNode& n : nodes) {
    if (n.xy_m) {
      const Eigen::Vector2d d = (*n.xy_m - mid_m) * scale;
      n.svg = {kWidth / 2 + d.x(), kPlacedHeight / 2 - d.y()};
    } else {
      n.svg = {kWidth * (aside_index + 1) / (aside_count + 1), kPlacedHeight + kAsideHeight / 2};
      ++aside_index;
    }
  }
  if (any_aside) {
    svg.Rect(4, kPlacedHeight + 4, kWidth - 8, kAsideHeight - 8, "aside");
    svg.Text(10, kPlacedHeight + 18, "not calibrated (no shared board view)");
  }

  std::map<CameraId, Eigen::Vector2d> at;
  for (const GraphNode& n : nodes) {
    if (n.id) at[*n.id] = n.svg;
  }
  int max_shared = 1;
  for (const CovisibilityEdge& e : f.report->covisibility)
    max_shared = std::max(max_shared, e.shared_views);
  // Other edges first, so that the spanning tree is drawn over them.
  for (const bool tree : {false, true}) {
    for (const CovisibilityEdge& e : f.report->covisibility) {
      if (e.in_spanning_tree != tree || !at.count(e.a) || !at.count(e.b)) continue;
      svg.Line(at[e.a], at[e.b], tree ? "edge tree" : "edge",
               f.Name(e.a) + " – " + f.Name(e.b) + ": " + std::to_string(e.shared_views) +
                   " shared views" + (tree ? " (spanning tree)" : ""),
               1.0 + 7.0 * e.shared_views / max_shared);
    }
  }
  for (const GraphNode& n : nodes) {
    // The label goes behind the camera, away from where it looks (and its edges run); below it
    // when it looks straight down or is not placed.
    Eigen::Vector2d label_dir(0, 1);
    if (n.view_xy.norm() > 1e-6) {
      // Seen from above the page's y runs against world y.
      const Eigen::Vector2d dir = Eigen::Vector2d(n.view_xy.x(), -n.view_xy.y()).normalized();
      svg.Line(n.svg + dir * kNodeRadius, n.svg + dir * (kNodeRadius + 14), "view-axis");
      label_dir = -dir;
    }
    std::string css = "node";
    if (n.reference) css += " reference";
    if (n.unconnected) css += " unconnected";
    svg.Circle(
        n.svg, kNodeRadius, css,
        n.name + (n.reference ? " (reference)" : "") + (n.unconnected ? " (unconnected)" : ""));
    const Eigen::Vector2d label_at = n.svg + label_dir * (kNodeRadius + 4);
    const std::string_view anchor =
        label_dir.x() > 0.4 ? "start" : (label_dir.x() < -0.4 ? "end" : "middle");
    // Text hangs from its baseline: shift by its height when below, by half when beside.
    const double baseline_shift = label_dir.y() > 0.4 ? 9 : (label_dir.y() < -0.4 ? 0 : 3.5);
    svg.Text(label_at.x(), label_at.y() + baseline_shift, n.name, "", anchor);
  }
  if (scale > 0) {
    // A scale bar of a round length near a sixth of the studio's width.
    const double bar_m = NiceCeil(std::max(extent_m.x(), extent_m.y()) / 6);
    const Eigen::Vector2d start(kMargin / 2, kPlacedHeight - kMargin / 2);
    svg.Line(start, start + Eigen::Vector2d(bar_m * scale, 0), "scale");
    svg.Text(start.x(), start.y() - 5, Short(bar_m) + " m");
  }
  svg.Text(kWidth - 8, 14, "seen from above: world x →, world y ↑", "", "end");
  return svg.Finish();
}

std::string CovisibilitySection(const Figures& f) {
  std::vector<GraphNode> nodes = GraphNodes(f);
  std::string html =
      "<h2 id=\"covisibility\">Co-visibility graph</h2>\n<p class=\"note\">Cameras at their "
      "calibrated centres, seen from above, with a tick along each optical axis; the thick "
      "outline is the reference camera. An edge joins two cameras that saw the board in the same "
      "view, as wide as the views they share; blue edges form the spanning tree along which the "
      "extrinsics were initialized.</p>\n" +
      CovisibilitySvg(f, nodes);
  HtmlTable table({"Camera A", "Camera B", "Shared views", "Spanning tree"});
  std::vector<CovisibilityEdge> edges = f.report->covisibility;
  std::stable_sort(edges.begin(), edges.end(),
                   [](const auto& a, const auto& b) { return a.shared_views > b.shared_views; });
  for (const CovisibilityEdge& e : edges) {
    table.Row({{HtmlEscape(f.Name(e.a)), ""},
               {HtmlEscape(f.Name(e.b)), ""},
               {std::to_string(e.shared_views), ""},
               {e.in_spanning_tree ? "yes" : "", ""}});
  }
  return html + table.Finish();
}

std::string OutlierSection(const Figures& f) {
  const std::size_t total = f.outliers_worst_first.size();
  const std::size_t shown = std::min<std::size_t>(total, kMaxOutliersListed);
  std::string html = "<h2 id=\"outliers\">Outliers removed</h2>\n<p>";
  if (total == 0) return html + "None.</p>\n";
  html += shown == total ? "All " + Plural(total, "outlier", "outliers")
                         : "The worst " + std::to_string(shown) + " of " + std::to_string(total) +
                               " outliers (report.json lists them all)";
  html += ", worst first.</p>\n";
  HtmlTable table({"Camera", "View", "Corner id", "Residual px"});
  for (std::size_t i = 0; i < shown; ++i) {
    const Outlier& o = f.outliers_worst_first[i];
    table.Row({{HtmlEscape(f.Name(o.camera)), ""},
               {HtmlEscape(o.view), ""},
               {std::to_string(o.corner_id), ""},
               {Fixed(o.residual_px, 2), ""}});
  }
  return html + table.Finish();
}

std::string Html(const Figures& f) {
  std::string html =
      "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
      "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
      "<title>Ensemble calibration report</title>\n<style>" +
      std::string(kCss) +
      "</style>\n</head>\n<body>\n<h1>Ensemble calibration report</h1>\n"
      "<p><a href=\"#findings\">Findings</a> · <a href=\"#summary\">Summary</a> · "
      "<a href=\"#cameras\">Cameras</a> · <a href=\"#residuals\">Residuals</a> · "
      "<a href=\"#coverage\">Coverage</a> · <a href=\"#covisibility\">Co-visibility</a> · "
      "<a href=\"#outliers\">Outliers</a> · <a href=\"report.json\">report.json</a></p>\n";
  html += FindingsSection(f);
  html += SummarySection(f);
  html += CameraTableSection(f);
  html += HistogramSection(f);
  html += CoverageSection(f);
  html += CovisibilitySection(f);
  html += OutlierSection(f);
  return html + "</body>\n</html>\n";
}

// ---------------------------------------------------------------------------------------------
// report.json.

Json OutlierJson(const Figures& f, const Outlier& o) {
  return {{"camera_id", o.camera.value()},
          {"camera", f.Name(o.camera)},
          {"view", o.view},
          {"corner_id", o.corner_id},
          {"residual_px", o.residual_px}};
}

Json CameraJson(const Figures& f, const CameraFigures& c) {
  const CameraReport& cam = *c.camera;
  Json intrinsics = Json::object();
  for (std::size_t i = 0; i < cam.intrinsics.size(); ++i) {
    intrinsics[kIntrinsicNames[i]] = {{"value", cam.intrinsics[i].value},
                                      {"sigma", cam.intrinsics[i].sigma},
                                      {"three_sigma", 3 * cam.intrinsics[i].sigma}};
  }
  Json flags = Json::array();
  if (c.unconnected) flags.push_back("unconnected");
  if (c.rms_far_above_others) flags.push_back("rms_far_above_others");
  if (c.many_outliers) flags.push_back("many_outliers");
  if (c.low_coverage) flags.push_back("low_coverage");
  Json j = {
      {"id", cam.id.value()},
      {"name", cam.name},
      {"width_px", cam.width_px},
      {"height_px", cam.height_px},
      {"views", cam.views},
      {"corners", cam.corners},
      {"outliers", cam.outliers},
      {"outlier_fraction", c.outlier_fraction},
      {"rms_px", cam.rms_px},
      {"reference", c.reference},
      {"calibrated", c.calibrated != nullptr},
      {"residuals",
       {{"count", cam.residuals_px.size()},
        {"median_px", c.median_px},
        {"p95_px", c.p95_px},
        {"max_px", c.max_px},
        {"histogram",
         {{"bin_width_px", f.axis.bin_width_px()},
          {"counts", c.histogram.counts},
          {"overflow", c.histogram.overflow}}}}},
      {"intrinsics", intrinsics},
      {"centre_3sigma_mm",
       {{"largest_axis", c.centre.largest_axis},
        {"x", c.centre.per_axis.x()},
        {"y", c.centre.per_axis.y()},
        {"z", c.centre.per_axis.z()}}},
      {"coverage",
       {{"columns", c.coverage.columns},
        {"rows", c.coverage.rows},
        {"counts", c.coverage.counts},
        {"covered_fraction", c.coverage.CoveredFraction()}}},
      {"flags", flags},
  };
  if (c.calibrated != nullptr) {
    const Eigen::Vector3d centre = c.calibrated->CentreInWorld();
    j["centre_in_world_m"] = {centre.x(), centre.y(), centre.z()};
  } else {
    j["centre_in_world_m"] = nullptr;
  }
  return j;
}

Json ReportJson(const Figures& f) {
  const CalibrationReport& r = *f.report;
  Json cameras = Json::array();
  for (const CameraFigures& c : f.cameras) cameras.push_back(CameraJson(f, c));
  Json edges = Json::array();
  for (const CovisibilityEdge& e : r.covisibility) {
    edges.push_back({{"a_id", e.a.value()},
                     {"b_id", e.b.value()},
                     {"a", f.Name(e.a)},
                     {"b", f.Name(e.b)},
                     {"shared_views", e.shared_views},
                     {"in_spanning_tree", e.in_spanning_tree}});
  }
  Json outliers = Json::array();
  for (const Outlier& o : f.outliers_worst_first) outliers.push_back(OutlierJson(f, o));
  return {
      {"format", "ensemble-calibration-report"},
      {"version", 1},
      {"summary",
       {{"cameras_calibrated", r.calibration.cameras.size()},
        {"unconnected_cameras", f.unconnected_names},
        {"board_poses", r.board_poses},
        {"rms_px", r.rms_px},
        {"residual_sigma_px", r.residual_sigma_px},
        {"reference_camera",
         {{"id", r.reference_camera.value()}, {"name", f.Name(r.reference_camera)}}},
        {"world_frame", r.world_frame},
        {"floor_rms_m", r.floor_rms_m},
        {"outliers_removed", r.outliers.size()},
        {"timings_s",
         {{"init", r.init_seconds},
          {"bundle_adjustment", r.bundle_adjustment_seconds},
          {"covariance", r.covariance_seconds},
          {"ceres_total", r.ceres_total_seconds}}},
        {"ceres_summary", r.ceres_summary}}},
      {"cameras", cameras},
      {"covisibility", edges},
      {"outliers", outliers},
  };
}

// Writes a temporary file and renames it over `path`: a reader sees the old file or the new one.
Status WriteFileAtomically(const fs::path& path, const std::string& contents) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return IoError("cannot write '" + tmp.string() + "' (is the directory writable?)");
    out << contents;
    if (!out.flush()) return IoError("cannot write '" + tmp.string() + "' (disk full?)");
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) return IoError("cannot replace '" + path.string() + "': " + ec.message());
  return Status::Ok();
}

}  // namespace

Status WriteCalibrationReport(const CalibrationReport& report, const std::string& dir) {
  if (dir.empty()) return InvalidArgument("calibration report: no output directory given");
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir)) {
    return IoError("cannot create the calibration report directory '" + dir +
                   "': " + (ec ? ec.message() : "a file of that name is in the way"));
  }
  const Figures figures = ComputeFigures(report);
  ENSEMBLE_RETURN_IF_ERROR(
      WriteFileAtomically(fs::path(dir) / "report.json", ReportJson(figures).dump(2) + "\n"));
  return WriteFileAtomically(fs::path(dir) / "index.html", Html(figures));
}

}  // namespace ensemble::calib
