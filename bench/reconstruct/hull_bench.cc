// The visual hull on the simulated studio: 16 × 1600×1200 true silhouettes (the renderer's label
// images, cached as PNG) → hull at several voxel sizes, camera counts and thread counts, against
// the dense carving of the same silhouettes measured in the same run.
//
//   hull_bench [--cache DIR] [--frames N] [--repeats N] [--no-dense] [--only VOXEL_M CAMS THREADS]
//              [--verify] [--fresh-pages]
//
// Prints medians over frames × repeats (milliseconds per frame set) and the speed-up over dense.
// The mesh of each hull runs on as many threads as the hull; its columns: quads, the surface
// sweep and the smoothing.
// --verify also carves every frame set of every configuration densely (not timed) and fails
// unless both grids are identical. --fresh-pages leaves glibc's default of returning large freed
// blocks to the kernel (the ensemble binary keeps them: core/memory.h), to measure what that costs.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "bench/bench_stats.h"
#include "core/memory.h"
#include "reconstruct/mesh.h"
#include "reconstruct/visual_hull.h"
#include "simulators/renderer.h"
#include "simulators/studio_rig.h"
#include "simulators/studio_sim.h"

namespace fs = std::filesystem;
using namespace ensemble;
using namespace ensemble::reconstruct;

namespace {

using ensemble::bench::Median;
using ensemble::bench::ProcessCpuMs;

// Silhouettes of the handshake at `frames`, rendered once and cached.
std::vector<std::vector<SilhouetteMask>> LoadOrRender(const StudioCalibration& rig,
                                                      const std::vector<int>& frames,
                                                      const fs::path& cache) {
  std::vector<std::vector<SilhouetteMask>> sets;
  std::unique_ptr<sim::Renderer> renderer;
  const sim::Scenario& scenario = *sim::FindScenario("handshake");
  sim::TakePlan plan;
  plan.actors = {0, 1};
  plan.frame_count = scenario.frame_count;
  for (int frame : frames) {
    std::vector<SilhouetteMask> masks(rig.cameras.size());
    std::vector<fs::path> paths;
    bool cached = true;
    for (std::size_t c = 0; c < rig.cameras.size(); ++c) {
      paths.push_back(cache / ("f" + std::to_string(frame) + "_cam" + std::to_string(c) + ".png"));
      cached = cached && fs::exists(paths.back());
    }
    if (!cached) {
      if (!renderer) {
        renderer = std::make_unique<sim::Renderer>(
            rig, sim::DrawColorResponses(static_cast<int>(rig.cameras.size()), 1, false),
            sim::LookOptions(), sim::LoadTextures().value());
      }
      std::fprintf(stderr, "rendering frame %d ...\n", frame);
      const sim::SceneFrame scene = sim::SampleScene(scenario, plan, frame);
      fs::create_directories(cache);
      sim::ParallelFor(static_cast<int>(rig.cameras.size()), 0, [&](int c) {
        Image image;
        std::vector<std::uint8_t> labels;
        renderer->Render(c, scene.primitives, frame, PixelFormat::kMono8, &image, &labels);
        const cv::Mat mat(image.height_px(), image.width_px(), CV_8UC1, labels.data());
        cv::imwrite(paths[c].string(), mat != 0);
      });
    }
    for (std::size_t c = 0; c < rig.cameras.size(); ++c) {
      masks[c] = SilhouetteMask::FromMat(cv::imread(paths[c].string(), cv::IMREAD_GRAYSCALE));
    }
    sets.push_back(std::move(masks));
  }
  return sets;
}

struct Timing {
  double ms = 0;
  double cpu_ms = 0;  // CPU time of all threads: less disturbed by other load than wall time
  double tables_ms = 0;
  double carve_ms = 0;    // the octree descent and the finest-level tests (HullStats::carve_s)
  double extract_ms = 0;  // the sorted indices read out (HullStats::extract_s)
  double voxel_tests = 0;
  double occupied = 0;
  double cells = 0;
  double footprints = 0;
  double mesh_ms = 0;           // MeshFromOccupancy of the hull (hierarchical runs only)
  double hull_and_mesh_ms = 0;  // both, one after the other, per frame set
  double mesh_extract_ms = 0, mesh_smooth_ms = 0, mesh_quads = 0;
};

bool verify = false;
int mismatches = 0;

Timing Run(const StudioCalibration& rig, const std::vector<std::vector<SilhouetteMask>>& sets,
           int camera_count, double voxel_m, int threads, int repeats, bool dense) {
  std::vector<Camera> cameras;
  std::vector<int> indices;
  const int step = static_cast<int>(rig.cameras.size()) / camera_count;
  for (int c = 0; c < camera_count; ++c) {
    cameras.push_back(rig.cameras[c * step]);
    indices.push_back(c * step);
  }
  HullOptions options;
  options.grid = HullOptions::DefaultGrid(voxel_m);
  options.threads = threads;
  const VisualHull hull = VisualHull::Create(cameras, options).value();
  std::vector<double> ms, cpu_ms, tables_ms, carve_ms, extract_ms, tests, occupied, cells,
      footprints, mesh_ms, hull_and_mesh_ms, mesh_extract_ms, mesh_smooth_ms, mesh_quads;
  for (int r = 0; r < repeats; ++r) {
    for (const auto& set : sets) {
      std::vector<const SilhouetteMask*> masks;
      for (int i : indices) masks.push_back(&set[i]);
      HullStats stats;
      const auto start = std::chrono::steady_clock::now();
      const double cpu_start = ProcessCpuMs();
      const OccupancyGrid grid =
          (dense ? hull.CarveDense(masks, &stats) : hull.Carve(masks, &stats)).value();
      ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
              .count());
      cpu_ms.push_back(ProcessCpuMs() - cpu_start);
      tables_ms.push_back(1e3 * stats.tables_s);
      carve_ms.push_back(1e3 * stats.carve_s);
      extract_ms.push_back(1e3 * stats.extract_s);
      tests.push_back(static_cast<double>(stats.voxel_tests));
      occupied.push_back(static_cast<double>(grid.occupied.size()));
      if (!dense) {
        const auto mesh_start = std::chrono::steady_clock::now();
        MeshOptions mesh_options;
        mesh_options.threads = threads;  // as many as the hull
        MeshStats mesh_stats;
        const TriangleMesh mesh = MeshFromOccupancy(grid, mesh_options, &mesh_stats).value();
        mesh_ms.push_back(
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - mesh_start)
                .count());
        hull_and_mesh_ms.push_back(ms.back() + mesh_ms.back());
        mesh_extract_ms.push_back(1e3 * mesh_stats.extract_s);
        mesh_smooth_ms.push_back(1e3 * mesh_stats.smooth_s);
        mesh_quads.push_back(static_cast<double>(mesh_stats.boundary_quads));
      }
      if (verify && !dense && r == 0 && hull.CarveDense(masks).value().occupied != grid.occupied) {
        std::fprintf(stderr, "MISMATCH: %.1f mm, %d cameras: the hull differs from the dense one\n",
                     voxel_m * 1e3, camera_count);
        ++mismatches;
      }
      cells.push_back(static_cast<double>(stats.cells_visited));
      footprints.push_back(static_cast<double>(stats.footprint_tests));
    }
  }
  Timing t;
  t.ms = Median(ms);
  t.cpu_ms = Median(cpu_ms);
  t.tables_ms = Median(tables_ms);
  t.carve_ms = Median(carve_ms);
  t.extract_ms = Median(extract_ms);
  t.voxel_tests = Median(tests);
  t.occupied = Median(occupied);
  t.cells = Median(cells);
  t.footprints = Median(footprints);
  t.mesh_ms = Median(mesh_ms);
  t.hull_and_mesh_ms = Median(hull_and_mesh_ms);
  if (!dense) {
    t.mesh_extract_ms = Median(mesh_extract_ms);
    t.mesh_smooth_ms = Median(mesh_smooth_ms);
    t.mesh_quads = Median(mesh_quads);
  }
  return t;
}

}  // namespace

int main(int argc, char** argv) {
  fs::path cache = "/tmp/ensemble-hull-bench";
  int frame_count = 3, repeats = 3;
  bool dense = true;
  double only_voxel_m = 0;
  int only_cams = 0, only_threads = 0;
  bool fresh_pages = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--cache" && i + 1 < argc) {
      cache = argv[++i];
    } else if (arg == "--frames" && i + 1 < argc) {
      frame_count = std::stoi(argv[++i]);
    } else if (arg == "--repeats" && i + 1 < argc) {
      repeats = std::stoi(argv[++i]);
    } else if (arg == "--only" && i + 3 < argc) {
      only_voxel_m = std::stod(argv[++i]);
      only_cams = std::stoi(argv[++i]);
      only_threads = std::stoi(argv[++i]);
      dense = false;
    } else if (arg == "--no-dense") {
      dense = false;
    } else if (arg == "--verify") {
      verify = true;
    } else if (arg == "--fresh-pages") {
      fresh_pages = true;
    } else {
      std::fprintf(stderr,
                   "usage: hull_bench [--cache DIR] [--frames N] [--repeats N] [--no-dense] "
                   "[--only VOXEL_M CAMS THREADS] [--verify] [--fresh-pages]\n");
      return 2;
    }
  }
  if (!fresh_pages) RetainFreedMemory();
  const StudioCalibration rig = sim::MakeRingRig(sim::RingRigOptions()).value();
  std::vector<int> frames;
  for (int f = 0; f < frame_count; ++f) frames.push_back(100 + 50 * f);
  const auto sets = LoadOrRender(rig, frames, cache);

  std::printf("visual hull, handshake frames from 100 every 50 (%d), 2 × 2 × 2 m, medians\n",
              frame_count);
  // The comparison first, in a fresh process: after the 2.5 mm rows (hundreds of MB allocated
  // and freed) the 5 mm figures came out about a quarter slower.
  if (dense) {
    const Timing fast = Run(rig, sets, 16, 0.005, 2, repeats, false);
    const Timing slow = Run(rig, sets, 16, 0.005, 2, 1, true);
    std::printf(
        "5 mm, 16 cameras, 2 threads: hierarchical %.2f ms (+ mesh %.2f ms: hull + mesh "
        "%.2f ms), dense %.1f ms: %.1fx\n",
        fast.ms, fast.mesh_ms, fast.hull_and_mesh_ms, slow.ms, slow.ms / fast.ms);
    std::printf("  voxel tests: hierarchical %.0f, dense %.0f; occupied %.0f vs %.0f\n",
                fast.voxel_tests, slow.voxel_tests, fast.occupied, slow.occupied);
    std::printf("\n");
  }
  std::printf("%8s %5s %7s %10s %10s %10s %12s %10s %10s %11s %12s %10s %10s %10s %10s %10s %10s\n",
              "voxel", "cams", "threads", "hull ms", "cpu ms", "mesh ms", "hull+mesh ms",
              "tables ms", "cells", "footprints", "voxel tests", "occupied", "carve ms",
              "extract ms", "mesh quads", "surface ms", "smooth ms");
  for (double voxel_m : {0.02, 0.01, 0.005, 0.0025}) {
    for (int cams : {4, 8, 16}) {
      for (int threads : {1, 2}) {
        if (only_cams &&
            (voxel_m != only_voxel_m || cams != only_cams || threads != only_threads)) {
          continue;
        }
        const Timing t = Run(rig, sets, cams, voxel_m, threads, repeats, false);
        std::printf(
            "%6.1fmm %5d %7d %10.2f %10.2f %10.2f %12.2f %10.2f %10.0f %11.0f %12.0f %10.0f "
            "%10.2f %10.2f %10.0f %10.2f %10.2f\n",
            voxel_m * 1e3, cams, threads, t.ms, t.cpu_ms, t.mesh_ms, t.hull_and_mesh_ms,
            t.tables_ms, t.cells, t.footprints, t.voxel_tests, t.occupied, t.carve_ms, t.extract_ms,
            t.mesh_quads, t.mesh_extract_ms, t.mesh_smooth_ms);
      }
    }
  }
  if (verify) {
    std::printf("verify: %s\n", mismatches == 0 ? "every hull equals the dense one" : "MISMATCHES");
  }
  return mismatches == 0 ? 0 : 1;
}
