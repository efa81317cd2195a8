// Colour correction over many simulated studios: for each seed, the colorchart scene rendered
// with that seed's per-camera responses (gains, gamma, crosstalk, vignetting) on a ring of
// cameras, and every camera corrected to the first. Reported per seed: the cameras corrected, the
// mean CIEDE2000 difference from the reference before and after (the issue: ≤ 2 after, from a
// start of ≥ 8), the camera that started closest and the one that ended worst.
//
//   color_bench [--seeds N] [--first-seed S] [--cameras C] [--frame-step K]
//
// Defaults: 10 seeds from 1, 16 cameras, every 2nd frame of the chart's turn (50 frames), on the
// light chart take color_test renders (sim::ColorChartTakeOptions).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include <CLI/CLI.hpp>

#include "calib/color.h"
#include "core/memory.h"
#include "simulators/studio_sim.h"

int main(int argc, char** argv) {
  ensemble::RetainFreedMemory();  // as the ensemble binary does: see core/memory.h
  using namespace ensemble;
  int seeds = 10, first_seed = 1, cameras = 16, frame_step = 2;
  CLI::App app("color_bench: see the comment at the top of bench/calib/color_bench.cc");
  app.add_option("--seeds", seeds, "studios (seeds) to correct")->check(CLI::Range(1, 100000));
  app.add_option("--first-seed", first_seed, "the first seed")->check(CLI::Range(0, 100000));
  app.add_option("--cameras", cameras, "cameras on the ring")->check(CLI::Range(2, 100000));
  app.add_option("--frame-step", frame_step, "every K-th frame of the chart's turn")
      ->check(CLI::Range(1, 100000));
  CLI11_PARSE(app, argc, argv);

  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "ensemble-color-bench";
  std::printf(
      "seed  render s  calibrate s  corrected  ΔE00 before  closest camera  ΔE00 after  worst "
      "camera\n");
  int starts_at_8 = 0, ends_within_2 = 0, all_seen = 0;
  for (int seed = first_seed; seed < first_seed + seeds; ++seed) {
    std::filesystem::remove_all(dir);
    sim::SimOptions options = sim::ColorChartTakeOptions(cameras, static_cast<std::uint32_t>(seed));
    options.frame_step = frame_step;
    auto t0 = std::chrono::steady_clock::now();
    if (auto r = sim::RenderTakes(options, dir.string(), nullptr); !r.ok())
      return std::fprintf(stderr, "%s\n", r.status().ToString().c_str()), 1;
    const double render_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const auto result = calib::CalibrateColorFromTake(dir.string(), {});
    if (!result.ok()) return std::fprintf(stderr, "%s\n", result.status().ToString().c_str()), 1;
    int corrected = 0;
    const calib::CameraColorReport* closest = nullptr;
    const calib::CameraColorReport* worst = nullptr;
    for (const calib::CameraColorReport& c : result->cameras) {
      if (!c.status.ok() || c.camera == result->corrections.reference) continue;
      ++corrected;
      if (!closest || c.before.mean_de00 < closest->before.mean_de00) closest = &c;
      if (!worst || c.after.mean_de00 > worst->after.mean_de00) worst = &c;
    }
    if (closest == nullptr) return std::fprintf(stderr, "seed %d: no camera corrected\n", seed), 1;
    starts_at_8 += result->MeanBefore() >= 8;
    ends_within_2 += worst->after.mean_de00 <= 2;
    all_seen += corrected + 1 == cameras;
    std::printf("%4d  %8.1f  %11.1f  %5d/%-3d  %11.2f  %6s %6.2f  %10.2f  %5s %.2f\n", seed,
                render_s, result->seconds, corrected + 1, cameras, result->MeanBefore(),
                ToString(closest->camera).c_str(), closest->before.mean_de00, result->MeanAfter(),
                ToString(worst->camera).c_str(), worst->after.mean_de00);
    std::fflush(stdout);
  }
  std::filesystem::remove_all(dir);
  std::printf(
      "\n%d seeds: every camera corrected in %d; mean start ≥ 8 ΔE00 in %d; every camera within "
      "2 ΔE00 after in %d\n",
      seeds, all_seen, starts_at_8, ends_within_2);
  return 0;
}
