// The trigger box driver against the simulated box on a pseudo-terminal: the protocol, its
// errors, the box clock, an unplug, and a studio captured on its pulses.
#include "sync/trigger_box.h"

#include <fcntl.h>
#include <stdlib.h>
#include <unistd.h>

#include <filesystem>
#include <mutex>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "capture/pipeline.h"
#include "simulators/sim_camera.h"
#include "simulators/studio_sim.h"
#include "simulators/trigger_box_sim.h"
#include "tests/capture/playable_take.h"

namespace ensemble::sync {
namespace {

using ::testing::HasSubstr;

TEST(TriggerBox, SpeaksTheProtocolAndItsErrors) {
  std::mutex mutex;
  std::vector<std::int64_t> fired_host_ns;  // when each pulse fired
  sim::TriggerBoxSimOptions options;
  options.on_pulse = [&](std::int64_t) {
    std::lock_guard lock(mutex);
    fired_host_ns.push_back(HostNow().ns());
  };
  auto sim = sim::TriggerBoxSimulator::Start(options);
  ASSERT_TRUE(sim.ok()) << sim.status().ToString();
  auto box = TriggerBox::Open((*sim)->device_path());
  ASSERT_TRUE(box.ok()) << box.status().ToString();
  EXPECT_EQ((*box)->serial(), "SIM0001");

  EXPECT_EQ((*box)->SetRate(500).code(), StatusCode::kInvalidArgument);
  const Status too_wide = (*box)->SetPulseWidth(30'000);
  EXPECT_EQ(too_wide.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(too_wide.message(), HasSubstr("RANGE"));
  ASSERT_TRUE((*box)->SetRate(25).ok());
  ASSERT_TRUE((*box)->SetPulseWidth(1000).ok());
  ASSERT_TRUE((*box)->Start().ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  EXPECT_EQ((*box)->SetRate(30).code(), StatusCode::kFailedPrecondition);  // BUSY
  const auto count = (*box)->Count();
  ASSERT_TRUE(count.ok());
  EXPECT_NEAR(static_cast<double>(*count), 37, 3);
  const auto stopped = (*box)->Stop();
  ASSERT_TRUE(stopped.ok());
  EXPECT_GE(*stopped, *count);
  EXPECT_EQ((*box)->pulses_reported(), *stopped);

  // The box clock (it drifts 20 ppm and started 5 s apart) maps its pulses onto the host clock.
  std::lock_guard lock(mutex);
  ASSERT_EQ(static_cast<std::int64_t>(fired_host_ns.size()), *stopped);
  for (std::int64_t n : {std::int64_t{10}, *stopped - 1}) {
    const auto host = (*box)->HostTimeOfPulse(n);
    ASSERT_TRUE(host.has_value());
    EXPECT_NEAR((host->ns() - fired_host_ns[n]) * 1e-6, 0.0, 3.0) << "pulse " << n;
  }
}

TEST(TriggerBox, WhatIsNotABoxOrIsGoneIsReported) {
  EXPECT_THAT(TriggerBox::Open("/dev/ttyNOPE").status().message(), HasSubstr("cannot open"));
  // A port nobody answers on.
  const int master = ::posix_openpt(O_RDWR | O_NOCTTY);
  ASSERT_GE(master, 0);
  ASSERT_EQ(::grantpt(master), 0);
  ASSERT_EQ(::unlockpt(master), 0);
  EXPECT_THAT(TriggerBox::Open(::ptsname(master)).status().message(),
              HasSubstr("did not answer 'HELLO'"));
  ::close(master);

  auto sim = sim::TriggerBoxSimulator::Start();
  ASSERT_TRUE(sim.ok());
  auto box = TriggerBox::Open((*sim)->device_path());
  ASSERT_TRUE(box.ok()) << box.status().ToString();
  (*sim)->Unplug();
  EXPECT_EQ((*box)->Start().code(), StatusCode::kUnavailable);
}

TEST(TriggerBox, AStudioCapturedOnItsPulsesHasOneCompleteSetPerPulse) {
  namespace fs = std::filesystem;
  const fs::path dir =
      fs::temp_directory_path() / ("ensemble-trigger-box-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  ASSERT_TRUE(sim::RenderTakes(ensemble::testing::PlayableTake("kungfu", 3, 4, 160, 120),
                               (dir / "src").string(), nullptr)
                  .ok());
  std::shared_ptr<const TakeReader> source = TakeReader::Open((dir / "src").string()).value();

  std::vector<std::unique_ptr<capture::Camera>> cameras;
  std::vector<sim::SimCamera*> lines;
  std::vector<capture::CameraSettings> settings;
  for (int c = 0; c < 4; ++c) {
    const CameraId id(static_cast<std::uint16_t>(c));
    auto camera = sim::SimCamera::Open(source, id, id).value();
    lines.push_back(camera.get());
    cameras.push_back(std::move(camera));
    capture::CameraSettings s;
    s.width_px = 160;
    s.height_px = 120;
    s.trigger = TriggerMode::kHardware;
    settings.push_back(s);
  }
  sim::TriggerBoxSimOptions box_options;
  box_options.on_pulse = [&](std::int64_t) {
    for (sim::SimCamera* camera : lines) camera->TriggerLine();
  };
  auto sim = sim::TriggerBoxSimulator::Start(box_options);
  ASSERT_TRUE(sim.ok());
  auto box = TriggerBox::Open((*sim)->device_path());
  ASSERT_TRUE(box.ok()) << box.status().ToString();

  capture::PipelineOptions options;
  options.studio.trigger = TriggerMode::kHardware;
  options.studio.assembly_deadline_ms = 250;  // parallel CI; latency is bench/'s
  options.record_dir = (dir / "take").string();
  auto pipeline = capture::CapturePipeline::Create(std::move(cameras), settings, options);
  ASSERT_TRUE(pipeline.ok()) << pipeline.status().ToString();
  ASSERT_TRUE((*pipeline)->Start().ok());
  ASSERT_TRUE((*box)->SetRate(25).ok());
  ASSERT_TRUE((*box)->Start().ok());
  std::this_thread::sleep_for(std::chrono::seconds(3));
  const auto pulses = (*box)->Stop();
  ASSERT_TRUE(pulses.ok());
  auto report = (*pipeline)->Stop();
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  EXPECT_EQ(report->assembly.incomplete_sets, 0);
  // All but the clock models' warm-up (8 pulses) and the start are sets.
  EXPECT_GE(report->assembly.complete_sets, *pulses - 12);
  EXPECT_LE(report->assembly.complete_sets, *pulses);
  for (const auto& c : report->cameras) EXPECT_EQ(c.health.triggers_missed, 0);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace ensemble::sync
