// `ensemble calib`: studio calibration from board views (a take or folders of images), and its
// subcommands `export`, `import` and `color`.
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>

#include <Eigen/Eigenvalues>

#include "apps/commands.h"
#include "calib/calibrate.h"
#include "calib/observations.h"
#include "calib/report.h"
#include "core/calibration_io.h"

namespace ensemble::apps {

namespace {

struct CalibFlags {
  std::string board_path;
  std::string take_dir;
  std::vector<std::string> images;  // CAMID=DIR
  std::string out_path;
  std::string report_dir;
  std::string floor;  // FIRST:LAST frames, or image stems separated by commas
  bool no_floor = false;
  int frame_step = 1;
  int reference = -1;
  int distortion_terms = 4;
  int min_corners = 8;
  std::string cache_dir;
  bool no_cache = false;
  int threads = 0;
};

int Fail(const Status& status) {
  std::cerr << "ensemble calib: " << status.message() << "\n";
  return status.code() == StatusCode::kNotFound || status.code() == StatusCode::kInvalidArgument
             ? kExitUsage
             : kExitFailure;
}

void Progress(const std::string& line) {
  std::cerr << "calib: " << line << std::endl;
}

// "150:164" → {"150", ..., "164"}; "a,b,c" → {"a", "b", "c"}.
Result<std::vector<std::string>> ParseFloorViews(const std::string& text) {
  std::vector<std::string> views;
  if (const auto colon = text.find(':'); colon != std::string::npos) {
    try {
      const long first = std::stol(text.substr(0, colon));
      const long last = std::stol(text.substr(colon + 1));
      if (first < 0 || last < first) throw std::invalid_argument("range");
      for (long f = first; f <= last; ++f) views.push_back(std::to_string(f));
    } catch (const std::exception&) {
      return InvalidArgument("--floor '" + text + "': expected FIRST:LAST frame indices");
    }
    return views;
  }
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const std::size_t comma = std::min(text.find(',', pos), text.size());
    if (comma > pos) views.push_back(text.substr(pos, comma - pos));
    pos = comma + 1;
  }
  return views;
}

void PrintSummary(const calib::CalibrationReport& report) {
  std::printf("%-10s %6s %8s %8s %8s %11s %11s %10s %10s %12s\n", "camera", "views", "corners",
              "outliers", "rms_px", "fx_px", "fy_px", "cx_px", "cy_px", "centre_3σ_mm");
  for (const auto& c : report.cameras) {
    const double centre_3sigma_mm =
        3e3 * std::sqrt(std::max(0.0, c.centre_covariance_m2.eigenvalues().real().maxCoeff()));
    std::printf("%-10s %6d %8d %8d %8.3f %11.2f %11.2f %10.2f %10.2f %12.2f\n", c.name.c_str(),
                c.views, c.corners, c.outliers, c.rms_px, c.intrinsics[0].value,
                c.intrinsics[1].value, c.intrinsics[2].value, c.intrinsics[3].value,
                centre_3sigma_mm);
  }
  std::printf(
      "%zu cameras, %d board poses, reprojection RMS %.3f px (σ %.3f px per coordinate), %zu "
      "outliers removed\n"
      "world frame: %s\nbundle adjustment %.2f s (Ceres: %.2f s; %s), covariance %.2f s\n",
      report.cameras.size(), report.board_poses, report.rms_px, report.residual_sigma_px,
      report.outliers.size(), report.world_frame.c_str(), report.bundle_adjustment_seconds,
      report.ceres_total_seconds, report.ceres_summary.c_str(), report.covariance_seconds);
}

int RunCalib(const CalibFlags& flags) {
  if (flags.board_path.empty() || flags.out_path.empty() ||
      flags.take_dir.empty() == flags.images.empty()) {
    std::cerr << "ensemble calib: give --board, --out and either --take DIR or --images "
                 "CAMID=DIR (one per camera); see ensemble calib --help\n";
    return kExitUsage;
  }
  const auto board = calib::LoadBoardFile(flags.board_path);
  if (!board.ok()) return Fail(board.status());

  calib::ObservationOptions observe;
  observe.board = *board;
  observe.frame_step = flags.frame_step;
  observe.threads = flags.threads;
  observe.progress = Progress;
  calib::CalibrateOptions options;
  options.board = *board;
  options.distortion_terms = flags.distortion_terms;
  options.min_corners_per_view = flags.min_corners;
  options.threads = flags.threads;
  options.progress = Progress;
  if (flags.reference >= 0) options.reference_camera = CameraId(flags.reference);
  if (!flags.floor.empty()) {
    auto views = ParseFloorViews(flags.floor);
    if (!views.ok()) return Fail(views.status());
    options.floor_views = *views;
  }

  Result<std::vector<calib::CameraObservations>> observations =
      std::vector<calib::CameraObservations>();
  if (!flags.take_dir.empty()) {
    if (flags.floor.empty() && !flags.no_floor) {
      auto views = calib::TakeFloorViews(flags.take_dir);
      if (!views.ok()) return Fail(views.status());
      options.floor_views = *views;
      if (!views->empty())
        Progress("the take marks frames " + views->front() + ".." + views->back() +
                 " as the board on the floor; they set the world frame (--no-floor to skip)");
    }
    observe.cache_dir = flags.no_cache            ? ""
                        : flags.cache_dir.empty() ? flags.take_dir + "/results/calib-detections"
                                                  : flags.cache_dir;
    observations = calib::ObserveTake(flags.take_dir, observe, options.floor_views);
  } else {
    std::vector<std::pair<std::string, std::string>> folders;
    for (const std::string& item : flags.images) {
      const auto eq = item.find('=');
      if (eq == std::string::npos || eq == 0 || eq + 1 == item.size()) {
        std::cerr << "ensemble calib: --images '" << item << "': expected CAMID=DIR\n";
        return kExitUsage;
      }
      folders.emplace_back(item.substr(0, eq), item.substr(eq + 1));
    }
    observe.cache_dir = flags.no_cache            ? ""
                        : flags.cache_dir.empty() ? flags.out_path + ".detections"
                                                  : flags.cache_dir;
    observations = calib::ObserveImageFolders(folders, observe);
  }
  if (flags.no_floor) options.floor_views.clear();
  if (!observations.ok()) return Fail(observations.status());
  int boards_seen = 0;
  for (const auto& o : *observations) {
    int views = 0;
    for (const auto& [view, d] : o.views) views += !d.empty();
    if (views == 0) std::cerr << "calib: " << o.name << ": the board was not found in any image\n";
    boards_seen += views;
  }
  if (boards_seen == 0) {
    std::cerr << "ensemble calib: the board of '" << flags.board_path
              << "' was not found in any image: check the board file (type, rows, cols, "
                 "dictionary) against the printed board\n";
    return kExitFailure;
  }
  const auto report = calib::Calibrate(*observations, options);
  if (!report.ok()) return Fail(report.status());
  if (Status s = WriteCalibration(report->calibration, flags.out_path); !s.ok()) return Fail(s);
  PrintSummary(*report);
  std::cout << "wrote " << flags.out_path << "\n";
  if (!flags.report_dir.empty()) {
    if (Status s = calib::WriteCalibrationReport(*report, flags.report_dir); !s.ok())
      return Fail(s);
    std::cout << "report: " << flags.report_dir << "/index.html\n";
  }
  for (const std::string& w : report->warnings) std::cerr << "calib: warning: " << w << "\n";
  if (!report->unconnected_cameras.empty()) {
    std::string names;
    for (const auto& n : report->unconnected_cameras) names += (names.empty() ? "" : ", ") + n;
    std::cerr << "ensemble calib: not calibrated: " << names << " (the others are in "
              << flags.out_path << ")\n";
    return kExitFailure;
  }
  return kExitOk;
}

}  // namespace

void RegisterCalibCommand(CLI::App& app, RunFn* run) {
  auto flags = std::make_shared<CalibFlags>();
  CLI::App* calib = app.add_subcommand(
      "calib",
      "Calibrate the studio from board views: intrinsics, extrinsics (one bundle adjustment over "
      "every camera and board pose), the world frame from a board on the floor.\n"
      "  ensemble calib --board board.yaml --take DIR --out calib.yaml --report DIR\n"
      "  ensemble calib --board board.yaml --images cam0=DIR0 --images cam1=DIR1 --out calib.yaml\n"
      "Subcommands export, import and color work on calibration files.");
  calib->require_subcommand(0, 1);
  calib->add_option("--board", flags->board_path,
                    "Board file (YAML: type charuco|chessboard, rows, cols, square_m, marker_m, "
                    "dictionary, thickness_m)");
  auto* take =
      calib->add_option("--take", flags->take_dir, "A take of the board moved through the volume");
  calib
      ->add_option("--images", flags->images,
                   "CAMID=DIR: a folder of images of one camera; repeat per camera. Images of "
                   "one instant share a file name across folders")
      ->excludes(take);
  calib->add_option("--out", flags->out_path, "The calibration to write (OpenCV FileStorage YAML)");
  calib->add_option("--report", flags->report_dir,
                    "Write an HTML report (residuals, coverage, uncertainty, co-visibility) here");
  calib->add_option("--floor", flags->floor,
                    "Views with the board flat on the floor, setting z = 0: FIRST:LAST frames of a "
                    "take, or image names (stems) separated by commas. Default: the frames the "
                    "take marks as floor_frames");
  calib->add_flag("--no-floor", flags->no_floor,
                  "Ignore floor views: the result stays in the reference camera's frame");
  calib->add_option("--frame-step", flags->frame_step, "Use every N-th frame of a take")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  calib->add_option("--reference", flags->reference,
                    "Camera id (index of --images) whose frame holds the gauge; default: the "
                    "best-connected camera");
  calib->add_option("--distortion-terms", flags->distortion_terms, "4: k1 k2 p1 p2; 5: also k3")
      ->check(CLI::IsMember({4, 5}))
      ->capture_default_str();
  calib
      ->add_option("--min-corners", flags->min_corners,
                   "Views with fewer corners found are not used")
      ->check(CLI::Range(6, 10000))
      ->capture_default_str();
  calib->add_option("--cache", flags->cache_dir,
                    "Detection cache directory (default: TAKE/results/calib-detections, or "
                    "OUT.detections for --images)");
  calib->add_flag("--no-cache", flags->no_cache, "Detect the board again in every image");
  calib->add_option("--threads", flags->threads, "Threads (0: one per core)")
      ->check(CLI::Range(0, 256))
      ->capture_default_str();
  RegisterCalibExportImportCommands(*calib, run);
  RegisterCalibColorCommand(*calib, run);
  calib->callback([run, flags, calib] {
    // `ensemble calib export ...` runs the subcommand's own function.
    if (calib->get_subcommands().empty()) *run = [flags] { return RunCalib(*flags); };
  });
}

}  // namespace ensemble::apps
