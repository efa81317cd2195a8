// Rendering speed of the simulated studio: one frame set of N UXGA BayerGR8 views (with the
// label image that is the silhouette truth), both actors of `handshake` mid-interaction, on all
// cores. Target (issue 3): 16 views in ≤ 2 s median on the 2-core machine.
#include <benchmark/benchmark.h>

#include <map>
#include <memory>

#include "simulators/studio_sim.h"

namespace ensemble::sim {
namespace {

struct Setup {
  StudioCalibration calibration;
  std::unique_ptr<Renderer> renderer;
  SceneFrame scene;
};

Setup& SetupFor(int cameras) {
  static std::map<int, std::unique_ptr<Setup>> cache;
  auto& slot = cache[cameras];
  if (!slot) {
    slot = std::make_unique<Setup>();
    RingRigOptions rig;
    rig.camera_count = cameras;
    slot->calibration = MakeRingRig(rig).value();
    slot->renderer = std::make_unique<Renderer>(slot->calibration, std::vector<ColorResponse>(),
                                                LookOptions(), LoadTextures().value());
    TakePlan plan;
    plan.actors = {0, 1};
    slot->scene = SampleScene(*FindScenario("handshake"), plan, 120);
  }
  return *slot;
}

void BM_RenderFrameSet(benchmark::State& state) {
  const int cameras = static_cast<int>(state.range(0));
  Setup& s = SetupFor(cameras);
  std::vector<Image> images(cameras);
  std::vector<std::vector<std::uint8_t>> labels(cameras);
  std::int64_t frame = 0;
  for (auto _ : state) {
    ParallelFor(cameras, 0, [&](int c) {
      s.renderer->Render(c, s.scene.primitives, frame, PixelFormat::kBayerGR8, &images[c],
                         &labels[c]);
    });
    ++frame;
  }
  state.counters["views"] = cameras;
  state.counters["Mpx/s"] =
      benchmark::Counter(1.92 * cameras, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_RenderFrameSet)
    ->Arg(4)
    ->Arg(8)
    ->Arg(16)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(3)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true);

// The one-off cost per render session: every pixel's exact ray through the lens model.
void BM_RendererSetup(benchmark::State& state) {
  RingRigOptions rig;
  rig.camera_count = static_cast<int>(state.range(0));
  const StudioCalibration calibration = MakeRingRig(rig).value();
  const auto textures = LoadTextures().value();
  for (auto _ : state) {
    Renderer renderer(calibration, {}, LookOptions(), textures);
    benchmark::DoNotOptimize(renderer.camera_count());
  }
}
BENCHMARK(BM_RendererSetup)
    ->Arg(16)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(1)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true);

}  // namespace
}  // namespace ensemble::sim

BENCHMARK_MAIN();
