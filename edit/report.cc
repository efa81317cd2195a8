#include "edit/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace ensemble::edit {
namespace {

namespace fs = std::filesystem;

constexpr double kGridM = 0.5;
constexpr double kMaxPlotW = 720, kMaxPlotH = 540;
constexpr double kLeft = 60, kTop = 16, kBottom = 46, kRight = 16, kLegendW = 200;
constexpr const char* kPalette[] = {"#1f77b4", "#d62728", "#2ca02c",
                                    "#ff7f0e", "#9467bd", "#8c564b"};

std::string Fixed(double v, int digits) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", digits, v);
  return buffer;
}

// The floor plot's mapping from metres to SVG pixels (y up on the page).
struct PlotFrame {
  double x_min, x_max, y_min, y_max, scale;
  double X(double x) const { return kLeft + (x - x_min) * scale; }
  double Y(double y) const { return kTop + (y_max - y) * scale; }
  double width() const { return (x_max - x_min) * scale; }
  double height() const { return (y_max - y_min) * scale; }
};

PlotFrame FrameOf(const std::vector<ReportTrack>& tracks) {
  Eigen::Vector2d lo(1e300, 1e300), hi(-1e300, -1e300);
  for (const ReportTrack& t : tracks) {
    for (const auto* curve : {&t.baseline, &t.edited}) {
      for (const FloorPose& p : *curve) lo = lo.cwiseMin(p.root_m), hi = hi.cwiseMax(p.root_m);
    }
  }
  if (lo.x() > hi.x()) lo.setConstant(-1), hi.setConstant(1);
  PlotFrame f;
  f.x_min = std::floor((lo.x() - 0.25) / kGridM) * kGridM;
  f.x_max = std::max(std::ceil((hi.x() + 0.25) / kGridM) * kGridM, f.x_min + 1);
  f.y_min = std::floor((lo.y() - 0.25) / kGridM) * kGridM;
  f.y_max = std::max(std::ceil((hi.y() + 0.25) / kGridM) * kGridM, f.y_min + 1);
  f.scale = std::min(kMaxPlotW / (f.x_max - f.x_min), kMaxPlotH / (f.y_max - f.y_min));
  return f;
}

void Curve(std::ostream& svg, const PlotFrame& f, const std::vector<FloorPose>& poses,
           const std::string& colour, bool dotted, const std::string& label) {
  if (poses.empty()) return;
  svg << "<polyline class=\"track\" fill=\"none\" stroke=\"" << colour << "\" stroke-width=\""
      << (dotted ? "1.6\" stroke-dasharray=\"1.5 3.5\" stroke-linecap=\"round" : "2")
      << "\" points=\"";
  for (const FloorPose& p : poses)
    svg << Fixed(f.X(p.root_m.x()), 1) << ',' << Fixed(f.Y(p.root_m.y()), 1) << ' ';
  svg << "\"><title>" << HtmlEscape(label) << "</title></polyline>\n";
  for (std::size_t t = 0; t < poses.size(); t += kReportMarkEveryFrames) {
    svg << "<rect class=\"mark\" x=\"" << Fixed(f.X(poses[t].root_m.x()) - 3, 1) << "\" y=\""
        << Fixed(f.Y(poses[t].root_m.y()) - 3, 1) << "\" width=\"6\" height=\"6\" fill=\"" << colour
        << "\"><title>" << HtmlEscape(label) << ": frame " << t << "</title></rect>\n";
  }
}

void FloorPlot(std::ostream& svg, const std::vector<ReportTrack>& tracks) {
  const PlotFrame f = FrameOf(tracks);
  const double w = kLeft + f.width() + kRight + kLegendW, h = kTop + f.height() + kBottom;
  svg << "<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"floor\" width=\"" << Fixed(w, 0)
      << "\" height=\"" << Fixed(h, 0) << "\" viewBox=\"0 0 " << Fixed(w, 0) << ' ' << Fixed(h, 0)
      << "\" font-size=\"11\">\n<rect x=\"" << kLeft << "\" y=\"" << kTop << "\" width=\""
      << Fixed(f.width(), 1) << "\" height=\"" << Fixed(f.height(), 1)
      << "\" fill=\"#fafafa\" stroke=\"#888\"/>\n";
  const int nx = int(std::lround((f.x_max - f.x_min) / kGridM));
  const int ny = int(std::lround((f.y_max - f.y_min) / kGridM));
  const int label_every = std::max(1, std::max(nx, ny) / 14);
  auto line = [&](double x1, double y1, double x2, double y2, const char* stroke) {
    svg << "<line x1=\"" << Fixed(x1, 1) << "\" y1=\"" << Fixed(y1, 1) << "\" x2=\"" << Fixed(x2, 1)
        << "\" y2=\"" << Fixed(y2, 1) << "\" stroke=\"" << stroke << "\"/>\n";
  };
  for (int i = 0; i <= nx; ++i) {
    const double x = f.x_min + i * kGridM;
    line(f.X(x), f.Y(f.y_min), f.X(x), f.Y(f.y_max), std::abs(x) < 1e-9 ? "#666" : "#ddd");
    if (i % label_every == 0) {
      svg << "<text x=\"" << Fixed(f.X(x), 1) << "\" y=\"" << Fixed(f.Y(f.y_min) + 14, 1)
          << "\" text-anchor=\"middle\">" << Fixed(x, 1) << "</text>\n";
    }
  }
  for (int i = 0; i <= ny; ++i) {
    const double y = f.y_min + i * kGridM;
    line(f.X(f.x_min), f.Y(y), f.X(f.x_max), f.Y(y), std::abs(y) < 1e-9 ? "#666" : "#ddd");
    if (i % label_every == 0) {
      svg << "<text x=\"" << Fixed(kLeft - 6, 1) << "\" y=\"" << Fixed(f.Y(y) + 4, 1)
          << "\" text-anchor=\"end\">" << Fixed(y, 1) << "</text>\n";
    }
  }
  svg << "<text x=\"" << Fixed(kLeft + f.width() / 2, 1) << "\" y=\"" << Fixed(h - 8, 1)
      << "\" text-anchor=\"middle\">x (m)</text>\n<text transform=\"translate(14 "
      << Fixed(kTop + f.height() / 2, 1) << ") rotate(-90)\" text-anchor=\"middle\">y (m)</text>\n";

  const double legend_x = kLeft + f.width() + kRight + 8;
  int row = 0;
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    const std::string colour = kPalette[i % std::size(kPalette)];
    const std::string& actor = tracks[i].actor;
    Curve(svg, f, tracks[i].baseline, colour, true, actor + " before editing");
    Curve(svg, f, tracks[i].edited, colour, false, actor + " after editing");
    for (int dotted = 1; dotted >= 0; --dotted, ++row) {
      const double y = kTop + 10 + 18 * row;
      svg << "<line x1=\"" << Fixed(legend_x, 1) << "\" y1=\"" << Fixed(y, 1) << "\" x2=\""
          << Fixed(legend_x + 30, 1) << "\" y2=\"" << Fixed(y, 1) << "\" stroke=\"" << colour
          << (dotted ? "\" stroke-width=\"1.6\" stroke-dasharray=\"1.5 3.5\"/>\n"
                     : "\" stroke-width=\"2\"/>\n")
          << "<text x=\"" << Fixed(legend_x + 36, 1) << "\" y=\"" << Fixed(y + 4, 1) << "\">"
          << HtmlEscape(actor) << (dotted ? " before editing" : " after editing") << "</text>\n";
    }
  }
  const double y = kTop + 10 + 18 * row;
  svg << "<rect x=\"" << Fixed(legend_x + 12, 1) << "\" y=\"" << Fixed(y - 3, 1)
      << "\" width=\"6\" height=\"6\" fill=\"#444\"/><text x=\"" << Fixed(legend_x + 36, 1)
      << "\" y=\"" << Fixed(y + 4, 1) << "\">every " << kReportMarkEveryFrames
      << " frames</text>\n</svg>\n";
}

void SegmentTable(std::ostream& html, const std::vector<ReportSegment>& segments) {
  html << "<h2>Key segments</h2>\n";
  if (segments.empty()) {
    html << "<p>No key segments.</p>\n";
    return;
  }
  html << "<table class=\"segments\">\n<tr><th>Name</th><th>Type</th><th>Frames</th>"
          "<th>Constraints satisfied</th><th>Accepted samples</th><th>Tests run</th>"
          "<th>What failed</th></tr>\n";
  for (const ReportSegment& s : segments) {
    html << "<tr class=\"segment\"><td>" << HtmlEscape(s.name) << "</td><td>" << HtmlEscape(s.type)
         << "</td><td>" << s.first_frame << "–" << s.last_frame << "</td><td class=\""
         << (s.constraints_satisfied ? "ok\">yes" : "fail\">no") << "</td><td>"
         << s.accepted_samples << "</td><td>" << s.tests_run << "</td><td>" << HtmlEscape(s.failed)
         << "</td></tr>\n";
  }
  html << "</table>\n";
}

void MetricsTable(std::ostream& html,
                  const std::vector<std::pair<std::string, DynamicsMetrics>>& metrics) {
  html << "<h2>Baseline against edited (Table 4)</h2>\n";
  if (metrics.empty()) {
    html << "<p>No metrics.</p>\n";
    return;
  }
  html << "<table class=\"metrics\">\n<tr><th>Actor</th><th>Avg. DOP<br>(mm)</th>"
          "<th>MSD(DOP)<br>(mm²)</th><th>Avg. TV<br>baseline / edited<br>(mm/frame)</th>"
          "<th>Avg. DOTV<br>(mm/frame)</th><th>MSD(DOTV)<br>(mm²/frame²)</th>"
          "<th>Avg. RV<br>baseline / edited<br>(deg/frame)</th><th>Avg. DORV<br>(deg/frame)</th>"
          "<th>MSD(DORV)<br>(deg²/frame²)</th></tr>\n";
  for (const auto& [actor, m] : metrics) {
    html << "<tr class=\"metric\"><td>" << HtmlEscape(actor) << "</td><td>"
         << Fixed(m.avg_dop_mm, 2) << "</td><td>" << Fixed(m.msd_dop, 2) << "</td><td>"
         << Fixed(m.avg_tv_baseline, 2) << " / " << Fixed(m.avg_tv_edited, 2) << "</td><td>"
         << Fixed(m.avg_dotv, 2) << "</td><td>" << Fixed(m.msd_dotv, 2) << "</td><td>"
         << Fixed(m.avg_rv_baseline, 2) << " / " << Fixed(m.avg_rv_edited, 2) << "</td><td>"
         << Fixed(m.avg_dorv, 2) << "</td><td>" << Fixed(m.msd_dorv, 2) << "</td></tr>\n";
  }
  html << "</table>\n<p class=\"note\">DOP: distance between the edited and the baseline root on "
          "the floor per frame. TV: translation velocity |C<sub>t+1</sub> − C<sub>t</sub>|; RV: "
          "rotation speed of the facing. DOTV, DORV: edited minus baseline per frame, averaged "
          "with sign. MSD: Eq. 38, the mean of the squared per-frame differences.</p>\n";
}

}  // namespace

Status WriteReport(const ReportInputs& in, const std::string& html_path) {
  for (const ReportTrack& t : in.tracks) {
    for (const auto* curve : {&t.baseline, &t.edited}) {
      for (std::size_t i = 0; i < curve->size(); ++i) {
        if (!(*curve)[i].root_m.allFinite()) {
          return InvalidArgument("cannot write the report " + html_path + ": actor '" + t.actor +
                                 "' has a non-finite position at frame " + std::to_string(i));
        }
      }
    }
  }
  const fs::path path(html_path);
  const fs::path dir = path.has_parent_path() ? path.parent_path() : fs::path(".");
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    return NotFound("cannot write the report " + html_path + ": the directory " + dir.string() +
                    " does not exist (create it first)");
  }

  const std::string title = in.title.empty() ? "Ensemble edit report" : in.title;
  std::ostringstream html;
  html << "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>"
       << HtmlEscape(title)
       << "</title>\n<style>\n"
          "body{font-family:sans-serif;margin:24px;color:#222}\n"
          "table{border-collapse:collapse;margin:8px 0}\n"
          "th,td{border:1px solid #bbb;padding:4px 8px;text-align:right}\n"
          "th{background:#eee;text-align:center}td:first-child{text-align:left}\n"
          "td.ok{color:#1a7f37}td.fail{color:#c62828;font-weight:bold}\n"
          ".note{color:#555;font-size:90%;max-width:60em}\n"
          "figure{display:inline-block;margin:6px}figure img{max-width:480px;display:block}\n"
          "figcaption{text-align:center;font-size:90%}\n"
          "</style>\n</head>\n<body>\n<h1>"
       << HtmlEscape(title) << "</h1>\n<h2>Trajectories on the floor</h2>\n";
  FloorPlot(html, in.tracks);
  html << "<p class=\"note\">Dotted: before editing (the baseline); solid: after. Squares mark "
          "every "
       << kReportMarkEveryFrames
       << " frames from frame 0 (hover for the frame number). x right, y up, metres.</p>\n";
  SegmentTable(html, in.key_segments);
  MetricsTable(html, in.metrics);
  if (!in.frame_images.empty()) {
    html << "<h2>Rendered frames</h2>\n<div class=\"frames\">\n";
    for (const auto& [frame, image] : in.frame_images) {
      html << "<figure><img src=\"" << HtmlEscape(image) << "\" alt=\"frame " << frame
           << "\"><figcaption>frame " << frame << "</figcaption></figure>\n";
    }
    html << "</div>\n";
  }
  html << "</body>\n</html>\n";

  const std::string temporary = html_path + ".tmp";
  {
    std::ofstream file(temporary, std::ios::binary | std::ios::trunc);
    if (!file)
      return IoError("cannot write the report " + html_path + ": cannot create " + temporary);
    file << html.str();
    file.close();
    if (!file) {
      fs::remove(temporary, ec);
      return IoError("cannot write the report " + html_path + ": writing " + temporary + " failed");
    }
  }
  fs::rename(temporary, path, ec);
  if (ec) {
    fs::remove(temporary, ec);
    return IoError("cannot write the report " + html_path + ": " + ec.message());
  }
  return Status::Ok();
}

}  // namespace ensemble::edit
