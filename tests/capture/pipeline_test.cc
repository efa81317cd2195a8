// The live path end to end on simulated cameras: cameras → trigger index → ZeroMQ → assembly →
// recorder, checked against what the cameras sent.
#include "capture/pipeline.h"

#include <unistd.h>

#include <filesystem>

#include <gtest/gtest.h>

#include "simulators/sim_camera.h"
#include "simulators/studio_sim.h"
#include "tests/capture/playable_take.h"

namespace ensemble::capture {
namespace {

namespace fs = std::filesystem;

// A trigger mode and the ZeroMQ transport between the camera threads and the assembler.
using PipelineParam = std::pair<TriggerMode, std::string>;

class PipelineTest : public ::testing::TestWithParam<PipelineParam> {
 protected:
  void SetUp() override {
    base_ = fs::temp_directory_path() / ("ensemble-pipeline-" + std::to_string(::getpid()));
    fs::remove_all(base_);
    ASSERT_TRUE(
        sim::RenderTakes(ensemble::testing::PlayableTake("handshake", 5, kCameras, 320, 240),
                         (base_ / "source").string(), nullptr)
            .ok());
    source_ = TakeReader::Open((base_ / "source").string()).value();
  }
  void TearDown() override { fs::remove_all(base_); }

  static constexpr int kCameras = 4;
  fs::path base_;
  std::shared_ptr<const TakeReader> source_;
};

// The simulated sensor misses only a trigger within the previous one's exposure, and
// stamps each frame at its trigger (its thread queues the triggers it has not exposed yet, so a
// loaded host delays frames instead of losing them).
TEST(SimCamera, MissesOnlyATriggerWithinTheExposureAndStampsFramesAtTheirTriggers) {
  const fs::path dir =
      fs::temp_directory_path() / ("ensemble-simcamera-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  ASSERT_TRUE(sim::RenderTakes(ensemble::testing::PlayableTake("handshake", 2, 1, 64, 48),
                               dir.string(), nullptr)
                  .ok());
  std::shared_ptr<const TakeReader> take = TakeReader::Open(dir.string()).value();
  sim::SimCameraClock clock;
  clock.drift_ppm = 0;
  auto camera = sim::SimCamera::Open(take, CameraId(0), CameraId(0), clock).value();
  CameraSettings s;
  s.width_px = 64;
  s.height_px = 48;
  s.trigger = TriggerMode::kSoftware;
  ASSERT_TRUE(camera->Configure(s).ok());
  ASSERT_TRUE(camera->Start().ok());
  ASSERT_TRUE(camera->SoftwareTrigger().ok());
  ASSERT_TRUE(camera->SoftwareTrigger().ok());  // within the 1 ms exposure: missed
  EXPECT_EQ(camera->health().triggers_missed, 1);
  std::vector<std::int64_t> triggered_ns;
  for (int k = 0; k < 5; ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(3));
    triggered_ns.push_back(HostNow().ns());
    ASSERT_TRUE(camera->SoftwareTrigger().ok());
  }
  std::vector<std::int64_t> device_ns;
  for (int k = 0; k < 6; ++k) {
    auto frame = camera->NextFrame(std::chrono::milliseconds(2000));
    ASSERT_TRUE(frame.ok() && frame->has_value()) << "frame " << k;
    device_ns.push_back((*frame)->meta.device_ns.ns());
  }
  EXPECT_FALSE(camera->NextFrame(std::chrono::milliseconds(50)).value().has_value());
  EXPECT_EQ(camera->health().triggers_missed, 1);
  for (int k = 1; k < 5; ++k) {  // the device clock (no drift) advances as the triggers did
    const std::int64_t host_step = triggered_ns[k] - triggered_ns[k - 1];
    EXPECT_NEAR(device_ns[k + 1] - device_ns[k], host_step, 500'000) << "frame " << k + 1;
  }
  ASSERT_TRUE(camera->Stop().ok());
  fs::remove_all(dir);
}

TEST_P(PipelineTest, EveryFrameSetIsCompleteContiguousAndRecordedBitExactly) {
  std::vector<std::unique_ptr<Camera>> cameras;
  std::vector<CameraSettings> settings;
  for (int c = 0; c < kCameras; ++c) {
    sim::SimCameraClock clock;
    clock.offset_ns = 1'000'000'000LL * (c + 1);  // every camera's clock differs
    clock.drift_ppm = 10.0 * c - 15.0;
    const CameraId id(static_cast<std::uint16_t>(c));
    cameras.push_back(sim::SimCamera::Open(source_, id, id, clock).value());
    CameraSettings s;
    s.width_px = 320;
    s.height_px = 240;
    s.trigger = GetParam().first;
    settings.push_back(s);
  }
  PipelineOptions options;
  options.studio.trigger = GetParam().first;
  // What is tested is that nothing is lost or mixed; CI runs tests in parallel on two cores, so
  // a set may wait 250 ms for its last frame (latency is measured in bench/, not here).
  options.studio.assembly_deadline_ms = 250;
  options.record_dir = (base_ / "recorded").string();
  options.frames_endpoint = GetParam().second == "ipc" ? "ipc://" + (base_ / "frames.ipc").string()
                            : GetParam().second == "tcp" ? "tcp://127.0.0.1:*"
                                                         : "inproc://pipeline-test";
  auto pipeline = CapturePipeline::Create(std::move(cameras), settings, options).value();
  ASSERT_TRUE(pipeline->Start().ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(2000));
  const auto report = pipeline->Stop();
  ASSERT_TRUE(report.ok()) << report.status().ToString();

  EXPECT_GE(report->assembly.complete_sets, 40);
  EXPECT_EQ(report->assembly.incomplete_sets, 0);
  EXPECT_EQ(report->assembly.late_frames + report->assembly.foreign_frames +
                report->assembly.duplicate_frames,
            0);
  for (const CameraReport& c : report->cameras) {
    EXPECT_EQ(c.frames_shed, 0);
    EXPECT_EQ(c.health.frames_underrun, 0);
  }
  auto take = TakeReader::Open(options.record_dir).value();
  const TakeManifest& m = take->manifest();
  EXPECT_TRUE(m.finalized);
  EXPECT_EQ(m.frame_count, report->assembly.complete_sets);
  for (const TakeCamera& camera : m.cameras) {
    EXPECT_EQ(camera.frames, m.frame_count) << ToString(camera.id);
    EXPECT_TRUE(camera.missing.empty()) << ToString(camera.id);
    // Each camera played its source frames in a cycle: the recording holds them bit-exactly and
    // in order, without a gap.
    int source_index = -1;
    for (std::int64_t f = 0; f < m.frame_count; ++f) {
      const Frame recorded = take->Read(camera.id, FrameIndex(f)).value();
      if (source_index < 0) {
        for (int k = 0; k < 5 && source_index < 0; ++k) {
          if (SamePixels(source_->Read(camera.id, FrameIndex(k)).value().image, recorded.image))
            source_index = k;
        }
        ASSERT_GE(source_index, 0) << "recorded pixels are not what the camera sent";
      } else {
        source_index = (source_index + 1) % 5;
        ASSERT_TRUE(SamePixels(recorded.image,
                               source_->Read(camera.id, FrameIndex(source_index)).value().image))
            << ToString(camera.id) << " frame " << f;
      }
      EXPECT_EQ(recorded.meta.trigger_index.value() -
                    take->Read(camera.id, FrameIndex(0)).value().meta.trigger_index.value(),
                f);
    }
  }
  EXPECT_EQ(VerifyTake(options.record_dir).value().bad_records, 0);
}

INSTANTIATE_TEST_SUITE_P(Triggers, PipelineTest,
                         ::testing::Values(PipelineParam{TriggerMode::kFreeRun, "inproc"},
                                           PipelineParam{TriggerMode::kSoftware, "inproc"},
                                           PipelineParam{TriggerMode::kFreeRun, "ipc"},
                                           PipelineParam{TriggerMode::kSoftware, "tcp"}),
                         [](const auto& param_info) {
                           return std::string(param_info.param.first == TriggerMode::kFreeRun
                                                  ? "FreeRun"
                                                  : "Software") +
                                  "_" + param_info.param.second;
                         });

}  // namespace
}  // namespace ensemble::capture
