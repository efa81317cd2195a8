// The placement search on every key segment of the four simulated scenarios (separate takes,
// seed 1, truth occupancy and gaze): exhaustive against coarse to fine in one run.
//
//   search_bench [--voxel 0.02] [--levels 3] [--no-exhaustive] [--scenario NAME]
//
// Space per segment: L 0.4–1.6 m in 4 cm steps, θ_A and θ_B ±0.6 rad in 0.04 rad steps (31³
// samples). Reports per segment: samples accepted, tests and seconds of each search, whether
// both accept the same samples, whether the sample nearest the true placement is accepted, and
// constraint tests per second.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "core/memory.h"
#include "edit/search.h"
#include "tests/edit/sim_segments.h"

namespace ensemble::edit {
namespace {

double Seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

int Main(int argc, char** argv) {
  double voxel_m = 0.02;
  int levels = 3;
  bool exhaustive = true;
  std::string only;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--voxel" && i + 1 < argc) {
      voxel_m = std::atof(argv[++i]);
    } else if (a == "--levels" && i + 1 < argc) {
      levels = std::atoi(argv[++i]);
    } else if (a == "--no-exhaustive") {
      exhaustive = false;
    } else if (a == "--scenario" && i + 1 < argc) {
      only = argv[++i];
    } else {
      std::fprintf(stderr,
                   "usage: search_bench [--voxel M] [--levels N] [--no-exhaustive] "
                   "[--scenario NAME]\n");
      return 2;
    }
  }
  std::printf("%-10s %3s %-5s %6s %9s %8s %9s %8s %7s %5s %6s %9s\n", "scenario", "seg", "type",
              "frames", "accepted", "c2f", "c2f s", "exh", "exh s", "ratio", "truth", "tests/s");
  for (const char* name : {"handshake", "highfive", "chambara", "kungfu"}) {
    if (!only.empty() && only != name) continue;
    const sim::Scenario& scenario = *sim::FindScenario(name);
    for (std::size_t s = 0; s < scenario.key_segments.size(); ++s) {
      const testing::SeparateSegment seg = testing::Capture(name, s, voxel_m);
      const KeySegmentConstraints k = KeySegmentConstraints::Create(seg.a, seg.b, seg.spec).value();
      const RelativePlacement truth = testing::TruePlacement(k, seg.b_true);
      PlacementSpace space;
      space.distance_m = {0.4, 1.6, 0.04};
      space.theta_a_rad = {-0.6, 0.6, 0.04};
      space.theta_b_rad = {-0.6, 0.6, 0.04};
      space.levels = levels;
      auto test = [&](const RelativePlacement& p) { return k.Test(p).satisfied; };
      auto start = std::chrono::steady_clock::now();
      const SearchResult fast = SearchCoarseToFine(space, test);
      const double fast_s = Seconds(start);
      SearchResult all;
      double all_s = 0;
      if (exhaustive) {
        start = std::chrono::steady_clock::now();
        all = SearchExhaustive(space, test);
        all_s = Seconds(start);
      }
      const std::array<int, 3> nearest{
          static_cast<int>(std::lround((truth.distance_m - 0.4) / 0.04)),
          static_cast<int>(std::lround((truth.theta_a_rad + 0.6) / 0.04)),
          static_cast<int>(std::lround((truth.theta_b_rad + 0.6) / 0.04))};
      const bool truth_in = std::binary_search(fast.accepted.begin(), fast.accepted.end(), nearest);
      std::printf("%-10s %3zu %-5s %6d %9zu %8lld %9.2f", name, s,
                  std::string(InteractionTypeName(seg.spec.type)).c_str(), k.duration_frames(),
                  fast.accepted.size(), static_cast<long long>(fast.tests_run), fast_s);
      if (exhaustive) {
        std::printf(" %8lld %7.1f %5.1f%s", static_cast<long long>(all.tests_run), all_s,
                    double(all.tests_run) / fast.tests_run,
                    all.accepted == fast.accepted ? " " : "!");
      } else {
        std::printf(" %8s %7s %5s ", "-", "-", "-");
      }
      std::printf(" %6s %9.0f", truth_in ? "yes" : "NO", fast.tests_run / fast_s);
      // Where the truth lies in the accepted region: its centroid's offset and the region's
      // extent per axis (cm, °), which bound how well any choice among the accepted can do.
      Eigen::Vector3d sum = Eigen::Vector3d::Zero(), lo = Eigen::Vector3d::Constant(1e9),
                      hi = Eigen::Vector3d::Constant(-1e9);
      for (const auto& index : fast.accepted) {
        const RelativePlacement p = space.At(index);
        const Eigen::Vector3d v(100 * (p.distance_m - truth.distance_m),
                                (p.theta_a_rad - truth.theta_a_rad) * 180 / M_PI,
                                (p.theta_b_rad - truth.theta_b_rad) * 180 / M_PI);
        sum += v;
        lo = lo.cwiseMin(v);
        hi = hi.cwiseMax(v);
      }
      const Eigen::Vector3d c = sum / std::max<std::size_t>(1, fast.accepted.size());
      std::printf(
          "  centroid-truth %+5.1f cm %+5.1f° %+5.1f°  extent L %+.0f..%+.0f cm, θA "
          "%+.0f..%+.0f°, θB %+.0f..%+.0f°\n",
          c.x(), c.y(), c.z(), lo.x(), hi.x(), lo.y(), hi.y(), lo.z(), hi.z());
    }
  }
  std::printf("(! after the ratio: the two searches accepted different samples)\n");
  return 0;
}

}  // namespace
}  // namespace ensemble::edit

int main(int argc, char** argv) {
  ensemble::RetainFreedMemory();  // as the ensemble binary does: see core/memory.h
  return ensemble::edit::Main(argc, argv);
}
