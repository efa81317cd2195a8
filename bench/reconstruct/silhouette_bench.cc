// Silhouette extraction throughput per method, in megapixels per second per core, on the
// simulated studio's frames (1600×1200 BayerGR8, handshake with both actors in view), with one
// and with two extraction threads; medians over repetitions, because this machine is shared.
//
//   silhouette_bench [REPEATS]   (default 7)
//
// OpenCV's own threading is switched off (cv::setNumThreads(0)): each extraction runs on the
// thread that calls it, as in the reconstruction workers, so the figures are per core. Thread
// CPU time is reported beside wall time: this machine is shared, and CPU time suffers less.
// The live target, 16 cameras × 1600×1200 at 25 Hz, is 768 Mpx/s; the last column says how many
// cores that takes at the measured rate.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <thread>
#include <vector>

#include <opencv2/core/utility.hpp>

#include "bench/bench_stats.h"
#include "core/memory.h"
#include "reconstruct/silhouette.h"
#include "simulators/studio_sim.h"

namespace {

using ensemble::bench::Median;

using namespace ensemble;
using reconstruct::BackgroundModel;
using reconstruct::SilhouetteMethod;
using reconstruct::SilhouetteOptions;

constexpr int kCameras = 4;  // of the 16-camera ring: 0, 4, 8, 12 (high and low cameras)
constexpr int kEmptyFrames = 8;
constexpr int kActionFrames[] = {60, 120, 180};

struct Frames {
  std::vector<std::vector<Image>> empty;  // per camera
  std::vector<Image> action;              // every camera's action frames
  std::vector<int> camera_of;             // per action frame
};

Frames Render(sim::Backdrop backdrop) {
  StudioCalibration rig = sim::MakeRingRig(sim::RingRigOptions()).value();
  std::vector<Camera> chosen;
  for (int c = 0; c < kCameras; ++c) chosen.push_back(rig.cameras[c * 4]);
  rig.cameras = chosen;
  sim::LookOptions look;
  look.backdrop = backdrop;
  const sim::Renderer renderer(rig, sim::DrawColorResponses(kCameras, 1, false), look,
                               sim::LoadTextures().value());
  const sim::Scenario& handshake = *sim::FindScenario("handshake");
  sim::TakePlan plan;
  plan.actors = {0, 1};
  plan.frame_count = handshake.frame_count;
  Frames out;
  out.empty.resize(kCameras);
  for (int c = 0; c < kCameras; ++c) {
    for (int f = 0; f < kEmptyFrames; ++f) {
      Image image;
      renderer.Render(c, {}, 1000 + f, PixelFormat::kBayerGR8, &image, nullptr);
      out.empty[c].push_back(std::move(image));
    }
  }
  for (int f : kActionFrames) {
    const sim::SceneFrame scene = sim::SampleScene(handshake, plan, f);
    for (int c = 0; c < kCameras; ++c) {
      Image image;
      renderer.Render(c, scene.primitives, f, PixelFormat::kBayerGR8, &image, nullptr);
      out.action.push_back(std::move(image));
      out.camera_of.push_back(c);
    }
  }
  return out;
}

double ThreadCpuSeconds() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

struct Timing {
  double wall_s = 0;
  double cpu_s = 0;  // summed over the threads
};

// Extracts every action frame `rounds` times on `threads` threads.
Timing TimeExtraction(const std::vector<BackgroundModel>& models, const Frames& frames, int threads,
                      int rounds) {
  const int n = static_cast<int>(frames.action.size()) * rounds;
  std::atomic<int> next{0};
  std::atomic<long long> foreground{0};
  std::vector<double> cpu(threads, 0);
  auto work = [&](int t) {
    const double c0 = ThreadCpuSeconds();
    for (int i = next++; i < n; i = next++) {
      const int k = i % static_cast<int>(frames.action.size());
      foreground += models[frames.camera_of[k]].Extract(frames.action[k]).value().CountForeground();
    }
    cpu[t] = ThreadCpuSeconds() - c0;
  };
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(work, t);
  for (auto& th : pool) th.join();
  Timing timing;
  timing.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  for (double c : cpu) timing.cpu_s += c;
  if (foreground.load() == 0) std::fprintf(stderr, "warning: no foreground extracted\n");
  return timing;
}

}  // namespace

int main(int argc, char** argv) {
  ensemble::RetainFreedMemory();  // as the ensemble binary does: see core/memory.h
  const int repeats = argc > 1 ? std::max(1, std::atoi(argv[1])) : 7;
  cv::setNumThreads(0);
  std::fprintf(stderr, "rendering %d cameras × (%d empty + 3 action frames), two backdrops\n",
               kCameras, kEmptyFrames);
  const Frames grey = Render(sim::Backdrop::kUniform);
  const Frames green = Render(sim::Backdrop::kChromaGreen);
  const double megapixels = grey.action.front().width_px() * grey.action.front().height_px() / 1e6;

  struct Row {
    const char* name;
    SilhouetteOptions options;
    const Frames* frames;
  };
  std::vector<Row> rows;
  SilhouetteOptions o;
  rows.push_back({"statistical", o, &grey});
  SilhouetteOptions raw = o;
  raw.open_radius_px = raw.close_radius_px = raw.min_component_px = raw.max_hole_px = 0;
  rows.push_back({"statistical, no clean-up", raw, &grey});
  o.method = SilhouetteMethod::kChromaKey;
  rows.push_back({"chroma_key (green)", o, &green});
  o.method = SilhouetteMethod::kMog2;
  rows.push_back({"mog2", o, &grey});

  std::printf(
      "silhouette extraction, 1600x1200 BayerGR8 (%d cameras x 3 frames, twice per "
      "repetition), median of %d repetitions\n",
      kCameras, repeats);
  std::printf(
      "  Mpx/s/core (wall) = pixels / (wall time x threads); (cpu) = pixels / thread CPU "
      "time, which other load on the machine affects less\n");
  std::printf(
      "  cores = cores that 16 cameras x 1600x1200 x 25 Hz (768 Mpx/s) take at the cpu "
      "rate\n");
  double load[1] = {0};
  if (getloadavg(load, 1) == 1) {
    std::printf(
        "  load average at the start: %.1f on %u cores (wall figures suffer above 1 per "
        "core)\n",
        load[0], std::thread::hardware_concurrency());
  }
  std::printf("%-26s %7s %10s %14s %13s %7s\n", "method", "threads", "ms/frame", "Mpx/s/core",
              "Mpx/s/core", "cores");
  std::printf("%-26s %7s %10s %14s %13s %7s\n", "", "", "(per thr)", "(wall)", "(cpu)", "");
  for (const Row& row : rows) {
    std::vector<BackgroundModel> models;
    for (int c = 0; c < kCameras; ++c) {
      models.push_back(BackgroundModel::Learn(row.frames->empty[c], row.options).value());
    }
    TimeExtraction(models, *row.frames, 2, 1);  // warm-up (page faults, MOG2 instances)
    for (int threads : {1, 2}) {
      const int rounds = 2;
      const int count = static_cast<int>(row.frames->action.size()) * rounds;
      std::vector<double> wall, cpu;
      for (int r = 0; r < repeats; ++r) {
        const Timing t = TimeExtraction(models, *row.frames, threads, rounds);
        wall.push_back(t.wall_s);
        cpu.push_back(t.cpu_s);
      }
      const double per_core_wall = count * megapixels / (Median(wall) * threads);
      const double per_core_cpu = count * megapixels / Median(cpu);
      std::printf("%-26s %7d %10.2f %14.1f %13.1f %7.1f\n", row.name, threads,
                  1e3 * Median(wall) * threads / count, per_core_wall, per_core_cpu,
                  768.0 / per_core_cpu);
    }
  }
  return 0;
}
