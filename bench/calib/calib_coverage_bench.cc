// Whether the calibration's reported uncertainty is honest on rendered detections, over many
// studios: for each seed, a ring rig drawn with that seed and the charuco scene rendered with that
// noise seed (board views only, in memory) are detected and calibrated, and the result is
// compared with the truth. Reported per seed and in total: the parameters whose true error lies
// within the reported 3σ (about 99.7 % when σ is honest; the issue asks ≥ 95 % over 20 seeds),
// the RMS of error / σ per kind of parameter (about 1 when honest), and the accuracy figures.
//
//   calib_coverage_bench [--seeds N] [--first-seed S] [--frame-step K]
//
// Defaults: 20 seeds from 1, every 3rd frame of the board's path (89 poses, as `ensemble demo`
// and calib_bench render it). --frame-step 1 is the full path (265 poses, about 3 min a seed).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "calib/calibrate.h"
#include "calib/truth_comparison.h"
#include "core/memory.h"
#include "simulators/realism_checks.h"
#include "simulators/studio_sim.h"

namespace {

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

double Rms(const std::vector<double>& v) {
  double sq = 0;
  for (double x : v) sq += x * x;
  return v.empty() ? 0 : std::sqrt(sq / static_cast<double>(v.size()));
}

}  // namespace

int main(int argc, char** argv) {
  ensemble::RetainFreedMemory();  // as the ensemble binary does: see core/memory.h
  using namespace ensemble;
  int seeds = 20, first_seed = 1, frame_step = 3;
  CLI::App app(
      "calib_coverage_bench: see the comment at the top of bench/calib/calib_coverage_bench.cc");
  app.add_option("--seeds", seeds, "studios (seeds) to calibrate")->check(CLI::Range(1, 100000));
  app.add_option("--first-seed", first_seed, "the first seed")->check(CLI::Range(0, 100000));
  app.add_option("--frame-step", frame_step,
                 "every K-th frame of the board's path (3: 89 poses, 1: 265)")
      ->check(CLI::Range(1, 100000));
  CLI11_PARSE(app, argc, argv);

  std::printf(
      "seed  poses  render+detect s  calibrate s  RMS px  outliers  focal %%  pp px  rot deg  "
      "centre mm  within 3σ   worst kind (RMS error/σ)\n");
  int covered = 0, parameters = 0;
  std::map<std::string, std::vector<double>> all_errors;
  for (int seed = first_seed; seed < first_seed + seeds; ++seed) {
    sim::RingRigOptions rig_options;
    rig_options.seed = static_cast<std::uint32_t>(seed);
    const auto rig = sim::MakeRingRig(rig_options);
    if (!rig.ok()) return std::fprintf(stderr, "%s\n", rig.status().ToString().c_str()), 1;
    auto t0 = std::chrono::steady_clock::now();
    const auto views =
        sim::ObserveRenderedCharuco(*rig, static_cast<std::uint32_t>(seed), frame_step);
    if (!views.ok()) return std::fprintf(stderr, "%s\n", views.status().ToString().c_str()), 1;
    const double detect_s = SecondsSince(t0);
    calib::CalibrateOptions options;
    options.board = sim::SimCharucoBoard();
    options.floor_views = views->floor_views;
    t0 = std::chrono::steady_clock::now();
    const auto report = calib::Calibrate(views->observations, options);
    if (!report.ok()) return std::fprintf(stderr, "%s\n", report.status().ToString().c_str()), 1;
    const double calibrate_s = SecondsSince(t0);
    const auto truth = calib::CompareWithTruth(*report, *rig);
    if (!truth.ok()) return std::fprintf(stderr, "%s\n", truth.status().ToString().c_str()), 1;
    std::string worst;
    double worst_rms = 0;
    for (const auto& [kind, errors] : truth->normalized_errors) {
      auto& all = all_errors[kind];
      all.insert(all.end(), errors.begin(), errors.end());
      if (Rms(errors) > worst_rms) worst_rms = Rms(errors), worst = kind;
    }
    covered += truth->covered_3sigma;
    parameters += truth->parameters;
    std::printf(
        "%4d  %5d  %15.1f  %11.1f  %6.3f  %8zu  %7.4f  %5.3f  %7.4f  %9.2f  %4d/%-4d   %s %.2f\n",
        seed, report->board_poses, detect_s, calibrate_s, report->rms_px, report->outliers.size(),
        100 * truth->worst_focal_relative, truth->worst_principal_point_px,
        truth->worst_rotation_deg, 1e3 * truth->worst_centre_m, truth->covered_3sigma,
        truth->parameters, worst.c_str(), worst_rms);
    std::fflush(stdout);
  }
  std::printf("\n%d seeds: the true error lies within 3σ for %d of %d parameters (%.1f %%)\n",
              seeds, covered, parameters, 100.0 * covered / parameters);
  std::printf("RMS of error / σ by kind:");
  for (const auto& [kind, errors] : all_errors) std::printf("  %s %.2f", kind.c_str(), Rms(errors));
  std::printf("\n");
  return 0;
}
