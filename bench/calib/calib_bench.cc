// The 16-camera studio calibration end to end on the simulated ChArUco take (every 3rd frame of
// the board's path: 89 board poses, as `ensemble demo` renders it): board detection,
// initialization, bundle adjustment and covariance, with the bundle adjustment's wall time
// against Ceres' own report of its solves, and the result against the truth.
//
//   calib_bench [TAKE_DIR] [REPEATS]   TAKE_DIR: a charuco take (rendered there if absent)
//
// The calibration is repeated REPEATS times (default 5) on the same detections; medians are
// reported, because this machine is shared.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <vector>

#include "bench/bench_stats.h"
#include "calib/calibrate.h"
#include "calib/observations.h"
#include "calib/truth_comparison.h"
#include "core/calibration_io.h"
#include "core/memory.h"
#include "simulators/studio_sim.h"

namespace {

using ensemble::bench::Median;

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int main(int argc, char** argv) {
  ensemble::RetainFreedMemory();  // as the ensemble binary does: see core/memory.h
  using namespace ensemble;
  const std::string take = argc > 1 ? argv[1] : "/tmp/ensemble-calib-bench-take";
  const int repeats = argc > 2 ? std::max(1, std::atoi(argv[2])) : 5;
  if (!std::filesystem::exists(take + "/take.json")) {
    sim::SimOptions options;
    options.scenario = "charuco";
    options.frame_step = 3;
    options.write_silhouettes = options.write_occupancy = options.write_meshes = false;
    std::fprintf(stderr, "rendering the charuco take into %s\n", take.c_str());
    const auto t0 = std::chrono::steady_clock::now();
    if (auto r = sim::RenderTakes(options, take, nullptr); !r.ok()) {
      std::fprintf(stderr, "%s\n", r.status().ToString().c_str());
      return 1;
    }
    std::printf("render: %.1f s\n", SecondsSince(t0));
  }
  calib::BoardSpec board;  // the defaults are the sim's board: 9 × 11 squares of 10 cm, DICT_4X4_50
  board.thickness_m = sim::kBoardThicknessM;
  calib::ObservationOptions observe;
  observe.board = board;  // no cache: detection is measured
  const auto floor = calib::TakeFloorViews(take).value();
  auto t0 = std::chrono::steady_clock::now();
  const auto observations = calib::ObserveTake(take, observe, floor);
  if (!observations.ok()) {
    std::fprintf(stderr, "%s\n", observations.status().ToString().c_str());
    return 1;
  }
  const double detect_s = SecondsSince(t0);
  std::size_t images = 0;
  for (const auto& o : *observations) images += o.views.size();
  calib::CalibrateOptions options;
  options.board = board;
  options.floor_views = floor;
  std::vector<double> total, init, ba, ceres, covariance;
  calib::CalibrationReport last;
  for (int r = 0; r < repeats; ++r) {
    t0 = std::chrono::steady_clock::now();
    auto report = calib::Calibrate(*observations, options);
    if (!report.ok()) {
      std::fprintf(stderr, "%s\n", report.status().ToString().c_str());
      return 1;
    }
    total.push_back(SecondsSince(t0));
    init.push_back(report->init_seconds);
    ba.push_back(report->bundle_adjustment_seconds);
    ceres.push_back(report->ceres_total_seconds);
    covariance.push_back(report->covariance_seconds);
    last = std::move(*report);
  }
  std::size_t corners = 0;
  for (const auto& c : last.cameras) corners += c.corners;
  std::printf(
      "detection: %zu images in %.1f s (%.1f ms per image)\n"
      "calibration (median of %d): %.2f s = init %.2f + bundle adjustment %.2f + covariance %.2f\n"
      "  %zu cameras, %d board poses, %zu corners, RMS %.3f px\n"
      "  bundle adjustment %.2f s wall vs Ceres' own total %.2f s (ratio %.2f); %s\n"
      "end to end (detection + calibration): %.1f s\n",
      images, detect_s, 1e3 * detect_s / images, repeats, Median(total), Median(init), Median(ba),
      Median(covariance), last.cameras.size(), last.board_poses, corners, last.rms_px, Median(ba),
      Median(ceres), Median(ba) / Median(ceres), last.ceres_summary.c_str(),
      detect_s + Median(total));
  if (const auto truth = ReadCalibration(take + "/truth/calibration.yaml"); truth.ok()) {
    const auto c = calib::CompareWithTruth(last, *truth).value();
    std::printf(
        "against the truth: focal %.4f %%, principal point %.3f px, rotation %.4f deg, centre "
        "%.2f mm, floor tilt %.4f deg and height %.3f mm; 3σ covers %d of %d parameters (%.1f "
        "%%)\n",
        100 * c.worst_focal_relative, c.worst_principal_point_px, c.worst_rotation_deg,
        1e3 * c.worst_centre_m, c.floor_tilt_deg, 1e3 * c.floor_height_m, c.covered_3sigma,
        c.parameters, 100.0 * c.covered_3sigma / c.parameters);
  }
  return 0;
}
