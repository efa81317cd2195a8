// The editor end to end on the simulator's scenarios (separate takes rendered small; the editor
// reads their truth occupancy, gaze and meshes), per scenario and seed:
//   - time: load, search, optimize, total (the target: 250 frames at 1 cm in <= 30 s),
//     constraint tests per second, and with --exhaustive the exhaustive search's tests and time
//     against coarse to fine, and whether both accept the same samples;
//   - from a baseline 0.2 m and 10° off the truth: how many finest sampling steps each key
//     segment's chosen placement lies from the truth's;
//   - whether baselines 0.3 m or 20° off the truth violate a constraint;
//   - with --baselines, the same from eight more baselines at the edge of the 0.3 m /
//     20°: shifted 0.3 m towards each of four directions, turned ±20°.
//
//   edit_bench [--voxel 0.01] [--scenario NAME] [--seeds 3] [--exhaustive] [--baselines]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <string>
#include <vector>

#include "bench/bench_stats.h"
#include "core/memory.h"
#include "edit/editor.h"
#include "tests/edit/sim_takes.h"

namespace ensemble::edit {
namespace {

using namespace ensemble::edit::testing;

int Main(int argc, char** argv) {
  double voxel_m = 0.01;
  int seeds = 3;
  bool exhaustive = false, baselines = false;
  std::vector<std::string> scenarios = {"handshake", "highfive", "chambara", "kungfu"};
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--voxel" && i + 1 < argc) {
      voxel_m = std::atof(argv[++i]);
    } else if (a == "--scenario" && i + 1 < argc) {
      scenarios = {argv[++i]};
    } else if (a == "--seeds" && i + 1 < argc) {
      seeds = std::atoi(argv[++i]);
    } else if (a == "--exhaustive") {
      exhaustive = true;
    } else if (a == "--baselines") {
      baselines = true;
    } else {
      std::fprintf(stderr,
                   "usage: edit_bench [--voxel M] [--scenario NAME] [--seeds N] [--exhaustive] "
                   "[--baselines]\n");
      return 2;
    }
  }
  std::printf("voxel %.3f m, baseline 0.2 m and 10° off the truth unless said\n", voxel_m);
  std::vector<double> total_s, steps, edge_steps;
  std::int64_t violated_03 = 0, violated_20 = 0, runs = 0;
  for (const std::string& scenario : scenarios) {
    for (int seed = 1; seed <= seeds; ++seed) {
      const Takes& takes = Rendered(scenario, static_cast<std::uint32_t>(seed), voxel_m);
      EditOptions baseline_only;
      baseline_only.baseline_only = true;
      const EditSpec at_truth = SpecAt(scenario, takes, takes.b_true);
      const auto truth = RunEdit(at_truth, baseline_only);
      if (!truth.ok()) {
        std::printf("%s seed %d at the truth: %s\n", scenario.c_str(), seed,
                    truth.status().ToString().c_str());
        continue;
      }
      EditOptions options;
      options.exhaustive_too = exhaustive;
      const auto start = std::chrono::steady_clock::now();
      const auto edited = RunEdit(SpecAt(scenario, takes, Off(takes, at_truth, 0.2, 10)), options);
      const double seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (!edited.ok()) {
        std::printf("%s seed %d: %s\n", scenario.c_str(), seed, edited.status().ToString().c_str());
        continue;
      }
      total_s.push_back(seconds);
      std::printf(
          "%-9s seed %d: %zu frames, %.1f s (load %.1f, search %.1f, optimize %.1f), %.0f tests/s"
          "; |DOTV| A %.2f B %.2f mm/frame, DORV A %.3f B %.3f deg/frame\n",
          scenario.c_str(), seed, edited->a.size(), seconds, edited->seconds_load,
          edited->seconds_search, edited->seconds_optimize,
          edited->tests_run / std::max(edited->seconds_search, 1e-9),
          std::abs(edited->metrics_a.avg_dotv), std::abs(edited->metrics_b.avg_dotv),
          edited->metrics_a.avg_dorv, edited->metrics_b.avg_dorv);
      for (std::size_t k = 0; k < edited->key_segments.size(); ++k) {
        const KeySegmentOutcome& e = edited->key_segments[k];
        const double s =
            StepsFrom(e.chosen, truth->key_segments[k].baseline, at_truth.key_segments[k].search);
        steps.push_back(s);
        std::printf("    %-11s %-4s truth %s chosen %s: %.1f steps; %lld accepted, %lld tests",
                    e.name.c_str(), e.type.c_str(), Text(truth->key_segments[k].baseline).c_str(),
                    Text(e.chosen).c_str(), s, static_cast<long long>(e.accepted_samples),
                    static_cast<long long>(e.tests_run));
        if (exhaustive) {
          std::printf(
              ", exhaustive %lld tests (%.1fx)%s", static_cast<long long>(e.exhaustive_tests),
              static_cast<double>(e.exhaustive_tests) / std::max<std::int64_t>(1, e.tests_run),
              e.exhaustive_same ? "" : " DIFFERENT accepted set");
        }
        std::printf("\n");
      }
      for (int b = 0; baselines && b < 8; ++b) {
        const double direction = 0.7 + b * std::numbers::pi / 2, yaw = b < 4 ? 20.0 : -20.0;
        const auto from_edge =
            RunEdit(SpecAt(scenario, takes, Off(takes, at_truth, 0.3, yaw, direction)), options);
        std::printf("    from 0.3 m towards %+4.0f° and %+3.0f°:", WrapAngle(direction) / kDeg,
                    yaw);
        if (!from_edge.ok()) {
          std::printf(" %s\n", from_edge.status().ToString().c_str());
          continue;
        }
        for (std::size_t k = 0; k < from_edge->key_segments.size(); ++k) {
          const double s =
              StepsFrom(from_edge->key_segments[k].chosen, truth->key_segments[k].baseline,
                        at_truth.key_segments[k].search);
          edge_steps.push_back(s);
          std::printf(" %.1f", s);
        }
        std::printf(" steps\n");
      }
      for (const auto& [shift_m, yaw_deg] : {std::pair{0.3, 0.0}, std::pair{0.0, 20.0}}) {
        const auto off =
            RunEdit(SpecAt(scenario, takes, Off(takes, at_truth, shift_m, yaw_deg)), baseline_only);
        bool violated = false;
        if (off.ok()) {
          for (const KeySegmentOutcome& k : off->key_segments) violated |= !k.baseline_satisfied;
        }
        if (violated) ++(yaw_deg == 0 ? violated_03 : violated_20);
        std::printf("    baseline %.1f m, %2.0f° off the truth: %s\n", shift_m, yaw_deg,
                    !off.ok()  ? off.status().ToString().c_str()
                    : violated ? "violates a constraint"
                               : "satisfies every constraint");
      }
      ++runs;
    }
  }
  std::printf(
      "\nmedian edit %.1f s; chosen placement from the truth: median %.1f, worst %.1f finest "
      "steps; baselines violating a constraint: 0.3 m off %lld/%lld, 20° off %lld/%lld\n",
      bench::Median(total_s), bench::Median(steps),
      steps.empty() ? 0.0 : *std::max_element(steps.begin(), steps.end()),
      static_cast<long long>(violated_03), static_cast<long long>(runs),
      static_cast<long long>(violated_20), static_cast<long long>(runs));
  if (!edge_steps.empty()) {
    const auto within =
        std::count_if(edge_steps.begin(), edge_steps.end(), [](double s) { return s <= 2.0; });
    std::printf(
        "from baselines 0.3 m and 20° off: median %.1f, worst %.1f finest steps; %lld of "
        "%zu key segments within 2\n",
        bench::Median(edge_steps), *std::max_element(edge_steps.begin(), edge_steps.end()),
        static_cast<long long>(within), edge_steps.size());
  }
  RemoveRenderedTakes();
  return 0;
}

}  // namespace
}  // namespace ensemble::edit

int main(int argc, char** argv) {
  ensemble::RetainFreedMemory();  // as the ensemble binary does: see core/memory.h
  return ensemble::edit::Main(argc, argv);
}
