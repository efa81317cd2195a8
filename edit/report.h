// The editor's HTML report (DIR/report.html): trajectories on the floor plane as in the paper's
// Figs. 25–26, the key segments' outcomes, Table 4's metrics per actor and rendered frames.
//
// The page is self-contained (inline CSS and SVG; no scripts, fonts or network); images are
// referenced by paths relative to the page. All text is HTML-escaped.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "core/html.h"  // HtmlEscape, for the report and its tests
#include "core/status.h"
#include "edit/metrics.h"
#include "edit/placement.h"

namespace ensemble::edit {

// One actor's floor trajectory before editing (drawn dotted) and after (solid), per frame of the
// combined sequence. Either may be empty (not drawn).
struct ReportTrack {
  std::string actor;
  std::vector<FloorPose> baseline, edited;
};

struct ReportSegment {
  std::string name, type;               // type: the dictionary's name ("+&0", ...)
  int first_frame = 0, last_frame = 0;  // in the combined sequence, inclusive
  bool constraints_satisfied = false;
  std::int64_t accepted_samples = 0, tests_run = 0;
  std::string failed;  // what failed (empty when satisfied)
};

struct ReportInputs {
  std::string title;
  std::vector<ReportTrack> tracks;
  std::vector<ReportSegment> key_segments;
  std::vector<std::pair<std::string, DynamicsMetrics>> metrics;  // actor, metrics
  std::vector<std::pair<int, std::string>> frame_images;  // frame index, PNG path relative to page
};

// Frame marks on the trajectories: a filled square at every multiple of this many frames.
inline constexpr int kReportMarkEveryFrames = 50;

// Writes the page to `html_path` (through a temporary file beside it, renamed). Fails when a
// track holds a non-finite pose, when the directory does not exist, or when writing fails; the
// message names the path.
Status WriteReport(const ReportInputs& in, const std::string& html_path);

}  // namespace ensemble::edit
