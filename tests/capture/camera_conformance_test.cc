// One conformance suite for every camera backend (libcamera's lc-compliance, in spirit). Each
// backend registers a factory; a backend whose device is absent is skipped, not failed.
#include <pthread.h>
#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <functional>

#include <gtest/gtest.h>

#include "capture/aravis_camera.h"
#include "capture/camera.h"
#include "capture/usb_devices.h"
#include "capture/v4l2_camera.h"
#include "simulators/sim_camera.h"
#include "simulators/studio_sim.h"
#include "sync/frame_id.h"
#include "tests/capture/fake_gige.h"
#include "tests/capture/fake_v4l2.h"
#include "tests/capture/playable_take.h"

namespace ensemble::capture {
namespace {

struct Backend {
  std::string name;
  // The spacing of free-running frames on the device clock and how exactly it holds.
  double device_period_ms = 40.0;
  double device_period_tolerance_ms = 0.01;
  // A fresh camera and the settings it supports, or a status to skip with.
  std::function<Result<std::pair<std::unique_ptr<Camera>, CameraSettings>>()> open;
  bool has_software_trigger = true;

  friend void PrintTo(const Backend& backend, std::ostream* os) { *os << backend.name; }
};

// The simulated backend plays a small rendered take (rendered once per test binary).
Result<std::pair<std::unique_ptr<Camera>, CameraSettings>> OpenSim() {
  // One per process (ctest runs the cases of this binary in parallel), removed at exit.
  struct TempDir {
    std::filesystem::path path = std::filesystem::temp_directory_path() /
                                 ("ensemble-conformance-take-" + std::to_string(::getpid()));
    ~TempDir() { std::filesystem::remove_all(path); }
  };
  static const TempDir temp;
  static const std::string dir = [] {
    const auto& path = temp.path;
    std::filesystem::remove_all(path);
    const auto summary = sim::RenderTakes(ensemble::testing::PlayableTake("kungfu", 4, 2, 320, 240),
                                          path.string(), nullptr);
    return summary.ok() ? path.string() : std::string();
  }();
  if (dir.empty()) return Internal("could not render the conformance take");
  ENSEMBLE_ASSIGN_OR_RETURN(auto reader, TakeReader::Open(dir));
  std::shared_ptr<const TakeReader> take(std::move(reader));
  ENSEMBLE_ASSIGN_OR_RETURN(auto camera, sim::SimCamera::Open(take, CameraId(1), CameraId(7)));
  CameraSettings settings;
  settings.width_px = 320;
  settings.height_px = 240;
  return std::make_pair(std::unique_ptr<Camera>(std::move(camera)), settings);
}

// Aravis' fake GigE Vision camera on a loopback address of this process's own (ctest runs the
// cases in parallel, each in its own process).
Result<std::pair<std::unique_ptr<Camera>, CameraSettings>> OpenAravisFake() {
  if (!testing::IsRoot()) return Unavailable("adding a loopback address needs root");
  const pid_t pid = ::getpid();
  static const std::string address = "127." + std::to_string(100 + pid / 62500 % 100) + "." +
                                     std::to_string(pid / 250 % 250) + "." +
                                     std::to_string(pid % 250 + 2);
  static testing::LoopbackAddress loopback(address);
  static testing::ReceiveBufferLimit receive_buffer(8 << 20);
  if (!loopback.ok()) return Unavailable("could not add " + address + " to lo");
  // In a process of its own at real-time priority: its frame clock keeps time under CI's load.
  static testing::FakeGigEProcess fake({address});
  static const bool started = fake.Start();
  if (!started) return Unavailable("the fake camera did not start on " + address);
  AravisOptions options;
  options.disable_packet_socket = true;  // loopback, as root
  ENSEMBLE_ASSIGN_OR_RETURN(auto camera, AravisCamera::Open(CameraId(7), address, options));
  CameraSettings settings;
  settings.width_px = 640;
  settings.height_px = 480;
  return std::make_pair(std::unique_ptr<Camera>(std::move(camera)), settings);
}

// A UVC camera as the kernel's V4L2 API presents it, through the userspace fake.
testing::FakeV4l2Device& FakeUvc() {
  static testing::FakeV4l2Device device;
  return device;
}

Result<std::pair<std::unique_ptr<Camera>, CameraSettings>> OpenV4l2Fake() {
  std::shared_ptr<V4l2Io> io(&FakeUvc(), [](V4l2Io*) {});
  ENSEMBLE_ASSIGN_OR_RETURN(auto camera, V4l2Camera::Open(CameraId(7), "/dev/video-fake", io));
  CameraSettings settings;
  settings.width_px = 640;
  settings.height_px = 480;
  settings.pixel_format = PixelFormat::kMono8;
  return std::make_pair(std::unique_ptr<Camera>(std::move(camera)), settings);
}

// Real hardware, where a studio machine has it: ENSEMBLE_TEST_ARAVIS="ADDRESS,WxH,FORMAT" or
// ENSEMBLE_TEST_V4L2="/dev/videoN,WxH,FORMAT" (e.g. "10.0.0.21,1600x1200,BayerGR8").
Result<std::pair<std::string, CameraSettings>> HardwareFromEnvironment(const char* variable) {
  const char* value = std::getenv(variable);
  if (value == nullptr)
    return Unavailable(std::string("no hardware: set ") + variable +
                       "=ADDRESS,WxH,FORMAT to test it");
  const std::string spec = value;
  const auto c1 = spec.find(','), x = spec.find('x', c1), c2 = spec.find(',', c1 + 1);
  if (c1 == std::string::npos || x == std::string::npos || c2 == std::string::npos)
    return InvalidArgument(std::string(variable) + " is not ADDRESS,WxH,FORMAT");
  CameraSettings settings;
  settings.width_px = std::atoi(spec.substr(c1 + 1, x - c1 - 1).c_str());
  settings.height_px = std::atoi(spec.substr(x + 1, c2 - x - 1).c_str());
  const auto format = PixelFormatFromName(spec.substr(c2 + 1));
  if (!format) return InvalidArgument(std::string(variable) + ": unknown pixel format");
  settings.pixel_format = *format;
  return std::make_pair(spec.substr(0, c1), settings);
}

Result<std::pair<std::unique_ptr<Camera>, CameraSettings>> OpenAravisDevice() {
  ENSEMBLE_ASSIGN_OR_RETURN(auto hardware, HardwareFromEnvironment("ENSEMBLE_TEST_ARAVIS"));
  ENSEMBLE_ASSIGN_OR_RETURN(auto camera, AravisCamera::Open(CameraId(7), hardware.first));
  return std::make_pair(std::unique_ptr<Camera>(std::move(camera)), hardware.second);
}

Result<std::pair<std::unique_ptr<Camera>, CameraSettings>> OpenV4l2Device() {
  ENSEMBLE_ASSIGN_OR_RETURN(auto hardware, HardwareFromEnvironment("ENSEMBLE_TEST_V4L2"));
  ENSEMBLE_ASSIGN_OR_RETURN(auto camera, V4l2Camera::Open(CameraId(7), hardware.first));
  return std::make_pair(std::unique_ptr<Camera>(std::move(camera)), hardware.second);
}

class Conformance : public ::testing::TestWithParam<Backend> {
 protected:
  void SetUp() override {
    auto opened = GetParam().open();
    if (!opened.ok()) GTEST_SKIP() << GetParam().name << ": " << opened.status().ToString();
    camera_ = std::move(opened->first);
    settings_ = opened->second;
  }
  std::vector<Frame> Collect(std::chrono::milliseconds for_how_long) {
    std::vector<Frame> frames;
    const auto end = std::chrono::steady_clock::now() + for_how_long;
    while (std::chrono::steady_clock::now() < end) {
      auto f = camera_->NextFrame(std::chrono::milliseconds(20));
      EXPECT_TRUE(f.ok()) << f.status().ToString();
      if (f.ok() && f->has_value()) frames.push_back(std::move(**f));
    }
    return frames;
  }
  std::unique_ptr<Camera> camera_;
  CameraSettings settings_;
};

TEST_P(Conformance, FreeRunDeliversEveryFrameAtTheRateWithContiguousIdsAndTimestamps) {
  settings_.trigger = TriggerMode::kFreeRun;
  settings_.fps = 25;
  ASSERT_TRUE(camera_->Configure(settings_).ok());
  ASSERT_TRUE(camera_->Start().ok());
  const std::vector<Frame> frames = Collect(std::chrono::milliseconds(1200));
  ASSERT_TRUE(camera_->Stop().ok());
  EXPECT_GE(frames.size(), 27u);
  EXPECT_LE(frames.size(), 31u);
  sync::FrameIdUnwrapper ids;
  std::vector<double> periods_ms;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const Frame& f = frames[i];
    EXPECT_EQ(f.meta.camera_id, camera_->id());
    EXPECT_EQ(f.meta.status, FrameStatus::kOk);
    EXPECT_EQ(f.image.width_px(), settings_.width_px);
    EXPECT_EQ(f.image.format(), settings_.pixel_format);
    const auto id = ids.Push(f.meta.camera_frame_id);
    ASSERT_TRUE(id.has_value());
    EXPECT_EQ(id->skipped, 0) << "frame " << i;
    // A sensor's first frame may come right at the start, off its frame clock (Aravis' fake).
    if (i > 1) {
      const double period_ms = (f.meta.device_ns - frames[i - 1].meta.device_ns) * 1e-6;
      periods_ms.push_back(period_ms);
      EXPECT_NEAR(period_ms, GetParam().device_period_ms, GetParam().device_period_tolerance_ms)
          << "frame " << i;
    }
    if (i > 0) {
      EXPECT_GT(f.meta.host_ns, frames[i - 1].meta.host_ns);
    }
  }
  // The rate itself, whatever the jitter of single frames.
  ASSERT_FALSE(periods_ms.empty());
  std::nth_element(periods_ms.begin(), periods_ms.begin() + periods_ms.size() / 2,
                   periods_ms.end());
  EXPECT_NEAR(periods_ms[periods_ms.size() / 2], GetParam().device_period_ms, 0.5);
  EXPECT_EQ(camera_->health().frames_underrun, 0);
}

TEST_P(Conformance, SoftwareTriggerGivesOneFramePerTriggerAndNoneWithout) {
  if (!GetParam().has_software_trigger) {
    settings_.trigger = TriggerMode::kSoftware;
    EXPECT_FALSE(camera_->Configure(settings_).ok());
    GTEST_SKIP() << GetParam().name << " cameras have no trigger";
  }
  settings_.trigger = TriggerMode::kSoftware;
  ASSERT_TRUE(camera_->Configure(settings_).ok());
  ASSERT_TRUE(camera_->Start().ok());
  auto none = camera_->NextFrame(std::chrono::milliseconds(150));
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->has_value());
  int received = 0;
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(camera_->SoftwareTrigger().ok());
    auto f = camera_->NextFrame(std::chrono::milliseconds(500));
    ASSERT_TRUE(f.ok() && f->has_value()) << "trigger " << i;
    ++received;
  }
  EXPECT_EQ(received, 5);
  auto extra = camera_->NextFrame(std::chrono::milliseconds(100));
  ASSERT_TRUE(extra.ok());
  EXPECT_FALSE(extra->has_value());
  ASSERT_TRUE(camera_->Stop().ok());
}

TEST_P(Conformance, AFullPoolCountsUnderrunsInsteadOfBlocking) {
  settings_.buffer_count = 2;
  ASSERT_TRUE(camera_->Configure(settings_).ok());
  ASSERT_TRUE(camera_->Start().ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // ~12 frames, nobody consuming
  // Long enough for a frame after the pooled ones: V4L2 shows its drops as a sequence gap.
  const std::vector<Frame> frames = Collect(std::chrono::milliseconds(100));
  ASSERT_TRUE(camera_->Stop().ok());
  const CameraHealth h = camera_->health();
  EXPECT_GE(frames.size(), 2u);
  EXPECT_GE(h.frames_underrun, 7);
  EXPECT_EQ(h.frames_delivered, static_cast<std::int64_t>(frames.size()));
}

TEST_P(Conformance, SettingsAreCheckedAndOnlyChangeWhileStopped) {
  CameraSettings bad = settings_;
  bad.exposure_us = 50'000;  // longer than a 25 Hz period
  EXPECT_FALSE(camera_->Configure(bad).ok());
  bad = settings_;
  bad.width_px = 0;
  EXPECT_FALSE(camera_->Configure(bad).ok());
  ASSERT_TRUE(camera_->Configure(settings_).ok());
  ASSERT_TRUE(camera_->Start().ok());
  EXPECT_TRUE(camera_->running());
  EXPECT_EQ(camera_->Configure(settings_).code(), StatusCode::kFailedPrecondition);
  ASSERT_TRUE(camera_->Stop().ok());
  EXPECT_FALSE(camera_->running());
  // And it starts again.
  ASSERT_TRUE(camera_->Start().ok());
  EXPECT_FALSE(Collect(std::chrono::milliseconds(200)).empty());
  ASSERT_TRUE(camera_->Stop().ok());
}

// The sim device clock is exact and runs 30 ppm fast. Aravis' fake stamps frames with the host
// clock when its (real-time) thread wakes up, which a loaded 2-core VM delays by up to ~12 ms:
// what must hold is that a stamp names its own trigger (within half a period).
INSTANTIATE_TEST_SUITE_P(Backends, Conformance,
                         ::testing::Values(Backend{"sim", 40.0 * (1 + 30e-6), 0.01, OpenSim},
                                           Backend{"aravis_fake", 40.0, 19.0, OpenAravisFake},
                                           Backend{"v4l2_fake", 40.0, 1.0, OpenV4l2Fake, false},
                                           Backend{"aravis_device", 40.0, 1.0, OpenAravisDevice},
                                           Backend{"v4l2_device", 40.0, 2.0, OpenV4l2Device,
                                                   false}),
                         [](const auto& param_info) { return param_info.param.name; });

TEST(SimCamera, RefusesWhatItCannotDo) {
  auto opened = OpenSim();
  ASSERT_TRUE(opened.ok()) << opened.status().ToString();
  CameraSettings other = opened->second;
  other.width_px = 640;
  EXPECT_NE(opened->first->Configure(other).message().find("render a take"), std::string::npos);
  EXPECT_FALSE(opened->first->SoftwareTrigger().ok());  // not started
}

// A triggered sensor exposes at the trigger, however late the thread that delivers its frame
// runs. That thread is held off here for 30 ms after the trigger (it shares the test's CPU, and
// the test spins at real-time priority): the frame must still be stamped at the trigger. Stamped
// when the thread woke, a loaded studio machine numbered its frames as the next trigger's.
TEST(SimCamera, ATriggeredExposureIsStampedAtTheTriggerHoweverLateItsThreadRuns) {
  if (!testing::IsRoot()) GTEST_SKIP() << "real-time priority needs root";
  cpu_set_t one_cpu, before;
  ASSERT_EQ(::pthread_getaffinity_np(::pthread_self(), sizeof(before), &before), 0);
  CPU_ZERO(&one_cpu);
  CPU_SET(::sched_getcpu(), &one_cpu);
  ASSERT_EQ(::pthread_setaffinity_np(::pthread_self(), sizeof(one_cpu), &one_cpu), 0);
  auto opened = OpenSim();
  ASSERT_TRUE(opened.ok()) << opened.status().ToString();
  Camera& camera = *opened->first;
  CameraSettings settings = opened->second;
  settings.trigger = TriggerMode::kSoftware;
  ASSERT_TRUE(camera.Configure(settings).ok());
  ASSERT_TRUE(camera.Start().ok());  // its thread inherits the one CPU
  const sim::SimCameraClock clock;   // the one OpenSim gives the camera
  auto steady_ns = [](std::chrono::steady_clock::time_point t) {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(t.time_since_epoch()).count();
  };
  for (int i = 0; i < 3; ++i) {
    sched_param realtime{}, normal{};
    realtime.sched_priority = 1;
    ASSERT_EQ(::pthread_setschedparam(::pthread_self(), SCHED_FIFO, &realtime), 0);
    const auto triggered = std::chrono::steady_clock::now();
    ASSERT_TRUE(camera.SoftwareTrigger().ok());
    while (std::chrono::steady_clock::now() - triggered < std::chrono::milliseconds(30)) {
    }
    ASSERT_EQ(::pthread_setschedparam(::pthread_self(), SCHED_OTHER, &normal), 0);
    auto frame = camera.NextFrame(std::chrono::milliseconds(500));
    ASSERT_TRUE(frame.ok() && frame->has_value()) << "trigger " << i;
    const double exposed_ns =
        ((*frame)->meta.device_ns.ns() - clock.offset_ns) / (1.0 + clock.drift_ppm * 1e-6);
    const double after_trigger_ms = (exposed_ns - steady_ns(triggered)) * 1e-6;
    EXPECT_GE(after_trigger_ms, 0.0) << "trigger " << i;
    EXPECT_LT(after_trigger_ms, 2.0) << "trigger " << i;  // the thread ran 30 ms later
  }
  ASSERT_TRUE(camera.Stop().ok());
  ASSERT_EQ(::pthread_setaffinity_np(::pthread_self(), sizeof(before), &before), 0);
}

TEST(V4l2Camera, RefusesWhatTheDriverAdjustsNamingWhatItOffers) {
  auto opened = OpenV4l2Fake();
  ASSERT_TRUE(opened.ok()) << opened.status().ToString();
  Camera& camera = *opened->first;
  EXPECT_NE(camera.description().find("Fake UVC Camera"), std::string::npos);
  CameraSettings s = opened->second;
  s.width_px = 5000;
  const Status too_wide = camera.Configure(s);
  EXPECT_EQ(too_wide.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(too_wide.message().find("5000x480 Mono8 is impossible: the driver offers 640x480"),
            std::string::npos)
      << too_wide.message();
  s = opened->second;
  s.pixel_format = PixelFormat::kRGB8;
  EXPECT_NE(camera.Configure(s).message().find("offers 640x480 GREY"), std::string::npos);
  s = opened->second;
  s.fps = 60;
  s.exposure_us = 1000;
  EXPECT_NE(camera.Configure(s).message().find("the driver offers 30"), std::string::npos);
  s = opened->second;
  s.width_px = 320;
  s.height_px = 240;
  s.pixel_format = PixelFormat::kBayerGR8;
  EXPECT_TRUE(camera.Configure(s).ok());
}

TEST(V4l2Camera, AnUnpluggedCameraIsReportedAndReopenedWhenItComesBack) {
  auto opened = OpenV4l2Fake();
  ASSERT_TRUE(opened.ok()) << opened.status().ToString();
  Camera& camera = *opened->first;
  ASSERT_TRUE(camera.Configure(opened->second).ok());
  ASSERT_TRUE(camera.Start().ok());
  auto none = camera.NextFrame(std::chrono::milliseconds(0));  // nothing done yet: EAGAIN
  ASSERT_TRUE(none.ok());
  auto first = camera.NextFrame(std::chrono::milliseconds(200));
  ASSERT_TRUE(first.ok() && first->has_value());
  EXPECT_EQ((*first)->image.width_px(), 640);

  FakeUvc().Unplug();
  auto gone = camera.NextFrame(std::chrono::milliseconds(200));
  ASSERT_FALSE(gone.ok());
  EXPECT_NE(gone.status().message().find("unplugged"), std::string::npos)
      << gone.status().message();
  EXPECT_EQ(camera.health().disconnects, 1);
  EXPECT_FALSE(camera.Reopen().ok());  // still away

  FakeUvc().Replug();
  ASSERT_TRUE(camera.Reopen().ok());
  ASSERT_TRUE(camera.Start().ok());
  auto again = camera.NextFrame(std::chrono::milliseconds(200));
  ASSERT_TRUE(again.ok() && again->has_value()) << again.status().ToString();
  ASSERT_TRUE(camera.Stop().ok());
}

TEST(UsbDevices, AreToldApartByTheirIdsAndInterfaceClasses) {
  const UsbInterfaceClass video{0x0e, 0x01, 0x00}, audio{0x01, 0x01, 0x00};
  const UsbInterfaceClass u3v_control{0xef, 0x05, 0x00}, mass_storage{0x08, 0x06, 0x50};
  EXPECT_EQ(ClassifyUsbDevice(0x046d, 0x0825, {video, audio}), UsbKind::kUvcCamera);
  EXPECT_EQ(ClassifyUsbDevice(0x1ab2, 0x0001, {u3v_control, video}), UsbKind::kUsb3VisionCamera);
  EXPECT_EQ(ClassifyUsbDevice(kTriggerBoxVendorId, kTriggerBoxProductId, {{0x02, 0x02, 0x01}}),
            UsbKind::kTriggerBox);
  EXPECT_EQ(ClassifyUsbDevice(0x0781, 0x5581, {mass_storage}), UsbKind::kOther);
  // On this host (CI has no USB bus at all): a list, or the reason there is none.
  const auto devices = ListUsbDevices();
  if (!devices.ok()) {
    EXPECT_NE(devices.status().message().find("libusb"), std::string::npos);
  } else {
    for (const UsbDeviceInfo& d : *devices) EXPECT_FALSE(d.port_path.empty());
  }
}

}  // namespace
}  // namespace ensemble::capture
