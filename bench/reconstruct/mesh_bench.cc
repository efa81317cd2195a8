// Meshing and colouring on the simulated studio: the truth occupancy of the handshake's actors
// (one actor, then both) → MeshFromOccupancy at 1 cm and 5 mm, and (with --color) per-vertex
// colour from 16 rendered 1600×1200 views.
//
//   mesh_bench [--repeats N] [--frame F] [--color]
//
// Prints the median and the fastest wall time (ms) over the repeats on 1 and on 2 threads (their
// repeats interleaved, so both see the same machine), the stages' medians, and the median of the
// repeats' 1-thread / 2-thread ratios.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <string>
#include <vector>

#include "bench/bench_stats.h"
#include "core/image.h"
#include "core/memory.h"
#include "reconstruct/mesh.h"
#include "reconstruct/texture.h"
#include "simulators/renderer.h"
#include "simulators/studio_rig.h"
#include "simulators/studio_sim.h"

using namespace ensemble;
using namespace ensemble::reconstruct;

namespace {

using ensemble::bench::Median;

double Min(const std::vector<double>& v) {
  return v.empty() ? 0 : *std::min_element(v.begin(), v.end());
}

}  // namespace

int main(int argc, char** argv) {
  ensemble::RetainFreedMemory();  // as the ensemble binary does: see core/memory.h
  int repeats = 21, frame = 150;
  bool color = false;
  double only_voxel = 0;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--repeats") && i + 1 < argc) {
      repeats = std::max(1, std::atoi(argv[++i]));
    } else if (!std::strcmp(argv[i], "--frame") && i + 1 < argc) {
      frame = std::atoi(argv[++i]);
    } else if (!std::strcmp(argv[i], "--voxel") && i + 1 < argc) {
      only_voxel = std::atof(argv[++i]);
    } else if (!std::strcmp(argv[i], "--color")) {
      color = true;
    } else {
      std::fprintf(stderr,
                   "usage: mesh_bench [--repeats N] [--frame F] [--voxel METRES] [--color]\n");
      return 2;
    }
  }
  const sim::Scenario& scenario = *sim::FindScenario("handshake");
  sim::TakePlan plan;
  plan.actors = {0, 1};
  plan.frame_count = scenario.frame_count;
  const sim::SceneFrame scene = sim::SampleScene(scenario, plan, frame);

  std::printf("%-22s %9s %8s %8s | %7s %8s %8s %8s %8s %8s\n", "occupancy", "voxels", "quads",
              "verts", "threads", "med ms", "min ms", "extract", "smooth", "speed-up");
  TriangleMesh mesh_for_color;
  for (const double voxel : {0.01, 0.005}) {
    if (only_voxel > 0 && std::abs(voxel - only_voxel) > 1e-9) continue;
    for (const bool both : {false, true}) {
      OccupancyGrid occupancy = sim::ComputeOccupancy(scene.primitives, 0, sim::StudioGrid(voxel));
      if (both) {
        const OccupancyGrid b = sim::ComputeOccupancy(scene.primitives, 1, occupancy.grid);
        occupancy.occupied.insert(occupancy.occupied.end(), b.occupied.begin(), b.occupied.end());
      }
      occupancy.labels.clear();  // as the visual hull gives it
      occupancy.Normalize();
      std::array<std::vector<double>, 2> wall, extract, smooth;
      std::vector<double> ratio;
      MeshStats stats;
      TriangleMesh mesh;
      for (int r = 0; r < repeats; ++r) {
        for (const int threads : {1, 2}) {
          MeshOptions options;
          options.threads = threads;
          const auto t0 = std::chrono::steady_clock::now();
          mesh = MeshFromOccupancy(occupancy, options, &stats).value();
          wall[threads - 1].push_back(
              std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                  .count());
          extract[threads - 1].push_back(1e3 * stats.extract_s);
          smooth[threads - 1].push_back(1e3 * stats.smooth_s);
        }
        ratio.push_back(wall[0].back() / wall[1].back());
      }
      char name[64];
      std::snprintf(name, sizeof name, "%s at %.0f mm", both ? "both actors" : "actor A",
                    1e3 * voxel);
      for (const int threads : {1, 2}) {
        const int t = threads - 1;
        std::printf("%-22s %9zu %8lld %8lld | %7d %8.2f %8.2f %8.2f %8.2f", name,
                    occupancy.occupied.size(), static_cast<long long>(stats.boundary_quads),
                    static_cast<long long>(stats.vertices), threads, Median(wall[t]), Min(wall[t]),
                    Median(extract[t]), Median(smooth[t]));
        if (threads == 2) std::printf(" %7.2fx", Median(ratio));
        std::printf("\n");
      }
      if (voxel == 0.005 && both) mesh_for_color = mesh;
    }
  }

  if (color) {
    const StudioCalibration rig = sim::MakeRingRig(sim::RingRigOptions()).value();
    const sim::Renderer renderer(rig, sim::DrawColorResponses(16, 1, false), sim::LookOptions(),
                                 sim::LoadTextures().value());
    std::vector<Image> images(rig.cameras.size());
    sim::ParallelFor(static_cast<int>(rig.cameras.size()), 0, [&](int c) {
      Image bayer;
      renderer.Render(c, scene.primitives, frame, PixelFormat::kBayerGR8, &bayer, nullptr);
      images[c] = ToRgb8(bayer).value();
    });
    std::vector<const Camera*> cameras;
    std::vector<const Image*> rgb;
    for (std::size_t c = 0; c < rig.cameras.size(); ++c) {
      cameras.push_back(&rig.cameras[c]);
      rgb.push_back(&images[c]);
    }
    for (const int threads : {1, 2}) {
      for (const int downsample : {1, 2, 4}) {
        VertexColorOptions options;
        options.threads = threads;
        options.depth_downsample = downsample;
        std::vector<double> wall, depth, sample;
        VertexColorStats stats;
        for (int r = 0; r < std::max(1, repeats / 4); ++r) {
          TriangleMesh mesh = mesh_for_color;
          stats = ColorVertices(cameras, rgb, nullptr, options, &mesh).value();
          wall.push_back(1e3 * stats.total_s);
          depth.push_back(1e3 * stats.depth_s);
          sample.push_back(1e3 * stats.sample_s);
        }
        std::printf(
            "colour %zu vertices, 16 cameras, %d thread(s), depth 1/%d: median %.1f ms "
            "(depth %.1f, samples %.1f, summed over cameras); %lld unseen, %.1f cameras "
            "per vertex\n",
            mesh_for_color.vertices_in_world.size(), threads, downsample, Median(wall),
            Median(depth), Median(sample), static_cast<long long>(stats.unseen_vertices),
            stats.mean_cameras_per_seen_vertex);
      }
    }
  }
  return 0;
}
