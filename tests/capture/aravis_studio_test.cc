// The capture path on Aravis' fake GigE Vision cameras, one per loopback address: a full studio
// recorded bit-exactly, lossy links, and a camera killed and brought back mid-take.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <set>
#include <thread>

#include <gtest/gtest.h>

#include "capture/aravis_camera.h"
#include "capture/pipeline.h"
#include "core/take.h"
#include "tests/capture/fake_gige.h"

namespace ensemble::capture {
namespace {

namespace fs = std::filesystem;
using std::chrono::milliseconds;
using std::chrono::steady_clock;

std::string Address(int host) {
  return "127.0.0." + std::to_string(host);
}

double Seconds(const char* variable, double fallback) {
  const char* value = std::getenv(variable);
  return value != nullptr ? std::atof(value) : fallback;
}

// Takes are recorded to a RAM disk of the test's own: these tests check the capture path, not the
// disk, whose buffered writes ran at 120-210 MB/s on CI's machines, at or under the 123 MB/s of
// 16 VGA cameras at 25 Hz (bench/capture/throughput_bench measures the recorder against the
// disk). The largest take here is 3.7 GB (30 s). Where no tmpfs can be mounted (a container
// without CAP_SYS_ADMIN), /dev/shm when it has the room, else the temporary directory.
constexpr std::int64_t kRamDiskBytes = std::int64_t{5} << 30;

fs::path FallbackTakeRoot() {
  std::error_code error;
  const fs::space_info shm = fs::space("/dev/shm", error);
  if (!error && shm.available >= static_cast<std::uintmax_t>(kRamDiskBytes)) return "/dev/shm";
  return fs::temp_directory_path();
}

class AravisStudio : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!testing::IsRoot()) GTEST_SKIP() << "adding loopback addresses needs root";
    ram_disk_ =
        std::make_unique<testing::RamDisk>(fs::temp_directory_path().string(), kRamDiskBytes);
    const std::string name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
    if (ram_disk_->ok()) {
      dir_ = fs::path(ram_disk_->path()) / name;
    } else {
      dir_ = FallbackTakeRoot() / ("ensemble-aravis-" + std::to_string(::getpid()) + "-" + name);
      std::printf("no tmpfs could be mounted: recording to %s\n", dir_.c_str());
      fs::remove_all(dir_);
    }
  }
  void TearDown() override {
    // ENSEMBLE_KEEP_TAKES=DIR copies the recorded take there for a look.
    if (const char* keep = std::getenv("ENSEMBLE_KEEP_TAKES"); keep != nullptr && !dir_.empty()) {
      std::error_code error;
      fs::copy(dir_, fs::path(keep) / dir_.filename(), fs::copy_options::recursive, error);
    }
    if (ram_disk_ && !ram_disk_->ok() && !dir_.empty()) fs::remove_all(dir_);
  }

  // Loopback addresses 127.0.0.first.. for `count` cameras.
  void AddAddresses(int first, int count) {
    for (int c = 0; c < count; ++c) {
      addresses_.push_back(std::make_unique<testing::LoopbackAddress>(Address(first + c)));
      ASSERT_TRUE(addresses_.back()->ok()) << "cannot add " << Address(first + c) << " to lo";
    }
  }
  // Fakes whose pixels are known (camera c has seed c + 1), in a process of their own.
  void StartPatternFakes(int first, int count, double lost_ratio = 0.0) {
    AddAddresses(first, count);
    std::vector<std::string> addresses;
    for (int c = 0; c < count; ++c) addresses.push_back(Address(first + c));
    fakes_.push_back(std::make_unique<testing::FakeGigEProcess>(addresses, lost_ratio));
    ASSERT_TRUE(fakes_.back()->Start()) << "fake_gige_studio did not start";
  }
  void OpenCameras(int first, int count, const CameraSettings& settings) {
    AravisOptions options;
    options.disable_packet_socket = true;
    // Jumbo frames, as on a studio's camera network (the fake does not answer the test packets
    // of the negotiation, which then stays at 1400 bytes).
    options.packet_size_bytes = 8972;
    for (int c = 0; c < count; ++c) {
      auto camera =
          AravisCamera::Open(CameraId(static_cast<std::uint16_t>(c)), Address(first + c), options);
      ASSERT_TRUE(camera.ok()) << camera.status().ToString();
      cameras_.push_back(std::move(*camera));
      settings_.push_back(settings);
    }
  }
  std::unique_ptr<CapturePipeline> MakePipeline(TriggerMode trigger, double fps = 25) {
    PipelineOptions options;
    options.studio.trigger = trigger;
    options.studio.fps = fps;
    // Tests run in parallel on two cores: a set may wait 250 ms for its last frame (latency is
    // measured in bench/).
    options.studio.assembly_deadline_ms = 250;
    options.health_interval = milliseconds(100);
    options.record_dir = (dir_ / "take").string();
    auto pipeline = CapturePipeline::Create(std::move(cameras_), settings_, options);
    EXPECT_TRUE(pipeline.ok()) << pipeline.status().ToString();
    return pipeline.ok() ? std::move(*pipeline) : nullptr;
  }

  // `count` BayerGR8 pattern fakes at 127.0.0.first.., free-running at `fps` for `seconds`,
  // recorded and checked against what they sent.
  void RunPatternStudioAndCheckIt(int first, int count, int width_px, int height_px, double fps,
                                  double seconds);

  // What the take holds against what the fakes sent. Every recorded frame must be exactly what
  // its camera sent, recorded under the frame index of its own trigger (every frame's period-long
  // slot of the wall clock, filled in by the fake, minus its frame index is one constant), and
  // nothing a camera sent may be missing: between two recorded frames of a camera, its counter
  // advances by one. A gap in the frame indices is then a trigger the camera produced no frame
  // for (Aravis' fake now and then sends a frame 100 ms late: its poll timeout wraps when its
  // thread wakes after the frame's time). Returns the frame indices some camera has no frame
  // for; sets there must be incomplete, every other set complete.
  // `lossless`: false where packets are lost (frames then go missing between recorded ones).
  // `cameras`: those to check (default: all); `seed`: camera → its pattern seed.
  std::set<std::int64_t> ExpectTakeHoldsEverythingTheFakesSent(
      int count, bool lossless = true, std::vector<int> cameras = {},
      std::function<std::uint64_t(int)> seed = [](int c) { return c + 1; }) {
    if (cameras.empty()) {
      for (int c = 0; c < count; ++c) cameras.push_back(c);
    }
    std::set<std::int64_t> skipped;
    auto take = TakeReader::Open((dir_ / "take").string());
    EXPECT_TRUE(take.ok()) << take.status().ToString();
    if (!take.ok()) return skipped;
    const TakeManifest& m = (*take)->manifest();
    EXPECT_TRUE(m.finalized);
    EXPECT_EQ(m.cameras.size(), static_cast<std::size_t>(count));
    std::int64_t bad_pixels = 0, wrong_trigger = 0, lost = 0;
    late_frames_of_fakes_ = 0;
    frames_lost_ = 0;
    std::optional<std::int64_t> slot_minus_index;
    for (int c : cameras) {
      const CameraId id(static_cast<std::uint16_t>(c));
      std::optional<std::pair<std::int64_t, std::uint64_t>> previous;  // frame index, counter
      for (std::int64_t f = 0; f < m.frame_count; ++f) {
        if (!(*take)->Has(id, FrameIndex(f))) {
          skipped.insert(f);
          continue;
        }
        auto frame = (*take)->Read(id, FrameIndex(f));
        EXPECT_TRUE(frame.ok()) << frame.status().ToString();
        if (!frame.ok()) continue;
        const auto header =
            testing::CheckPattern(frame->image.bytes().data(), frame->image.size_bytes(), seed(c));
        if (!header) {
          ++bad_pixels;
          continue;
        }
        const auto offset = static_cast<std::int64_t>(header->slot) - f;
        if (!slot_minus_index) slot_minus_index = offset;
        if (offset != *slot_minus_index) ++wrong_trigger;
        if (lossless && previous && header->counter != previous->second + 1) {
          // A frame the fake sent 100 ms late lies halfway between two triggers and is dropped
          // as not of its set: the fake skipped slots around it, as no lost frame makes it do.
          const auto counter_gap = static_cast<std::int64_t>(header->counter - previous->second);
          const bool fake_was_late = f - previous->first > counter_gap;
          ++(fake_was_late && counter_gap == 2 ? late_frames_of_fakes_ : lost);
        }
        previous = std::make_pair(f, header->counter);
      }
      if (!lossless) continue;
      // Neither end of the take may lack a frame the camera sent.
      EXPECT_TRUE((*take)->Has(id, FrameIndex(0))) << ToString(id) << " lacks the first frame";
      EXPECT_TRUE((*take)->Has(id, FrameIndex(m.frame_count - 1)))
          << ToString(id) << " lacks the last frame";
    }
    EXPECT_EQ(bad_pixels, 0) << "frames whose pixels differ from what the camera sent";
    EXPECT_EQ(wrong_trigger, 0) << "frames recorded under another trigger's frame index";
    frames_lost_ = lost;
    return skipped;
  }

  // Set by ExpectTakeHoldsEverythingTheFakesSent: frames the fakes sent 100 ms late, and other
  // frames they sent that the take lacks.
  std::int64_t late_frames_of_fakes_ = 0;
  std::int64_t frames_lost_ = 0;
  std::unique_ptr<testing::RamDisk> ram_disk_;  // holds dir_, gone with the fixture
  fs::path dir_;
  testing::ReceiveBufferLimit receive_buffer_{16 << 20};
  std::vector<std::unique_ptr<testing::LoopbackAddress>> addresses_;
  std::vector<std::unique_ptr<testing::FakeGigEProcess>> fakes_;
  std::vector<std::unique_ptr<Camera>> cameras_;
  std::vector<CameraSettings> settings_;
};

// Every set complete but where a camera produced no frame (`skipped`), and nothing lost
// silently: a frame a camera sent that the take lacks (`lost`, late or not) was dropped by the
// assembler as not of its set, and counted. A fake's frame stamped over half a period late (its
// thread stalled: it keeps the host clock, not a sensor's) is dropped so: rare, or the test fails.
void ExpectEverySetCompleteAndNothingLost(const PipelineReport& report, double fps, double seconds,
                                          const std::set<std::int64_t>& skipped,
                                          std::int64_t late_frames_of_fakes, std::int64_t lost) {
  EXPECT_EQ(report.assembly.incomplete_sets, static_cast<std::int64_t>(skipped.size()));
  EXPECT_LE(skipped.size(), seconds / 10) << "the fakes missed their frame clock too often";
  EXPECT_EQ(report.assembly.damaged_frames, 0);
  const std::int64_t dropped = report.assembly.foreign_frames + report.assembly.duplicate_frames;
  EXPECT_EQ(dropped, late_frames_of_fakes + lost) << "frames lost without being counted";
  EXPECT_LE(dropped, seconds / 5) << "frames dropped as not of their set";
  EXPECT_EQ(report.assembly.late_frames, 0);
  // Start-up (warm-up of 8 frames, 16 streams opening) and the stop take under a second; the
  // rest of the time every trigger is a set.
  EXPECT_EQ(report.frame_sets_not_recorded, 0) << "the recorder did not keep up with the disk";
  EXPECT_EQ(report.frame_sets_recorded,
            report.assembly.complete_sets + report.assembly.incomplete_sets);
  EXPECT_GE(report.frame_sets_recorded, static_cast<std::int64_t>(fps * (seconds - 1)));
  std::printf(
      "%lld frame sets complete, %zu incomplete where a fake produced no frame; %lld frames "
      "dropped as not of their set (%lld sent 100 ms late); at most %.0f MiB waited for the "
      "recorder\n",
      static_cast<long long>(report.assembly.complete_sets), skipped.size(),
      static_cast<long long>(dropped), static_cast<long long>(late_frames_of_fakes),
      report.record_backlog_peak_mib);
  for (const CameraReport& c : report.cameras) {
    EXPECT_EQ(c.frames_shed, 0) << ToString(c.id);
    EXPECT_EQ(c.health.frames_damaged, 0) << ToString(c.id);
    EXPECT_EQ(c.health.frames_underrun, 0) << ToString(c.id);
    EXPECT_EQ(c.health.disconnects, 0) << ToString(c.id);
  }
}

void AravisStudio::RunPatternStudioAndCheckIt(int first, int count, int width_px, int height_px,
                                              double fps, double seconds) {
  ASSERT_NO_FATAL_FAILURE(StartPatternFakes(first, count));
  CameraSettings settings;
  settings.width_px = width_px;
  settings.height_px = height_px;
  settings.pixel_format = PixelFormat::kBayerGR8;
  settings.fps = fps;
  ASSERT_NO_FATAL_FAILURE(OpenCameras(first, count, settings));
  auto pipeline = MakePipeline(TriggerMode::kFreeRun, fps);
  ASSERT_TRUE(pipeline);
  ASSERT_TRUE(pipeline->Start().ok());
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  auto report = pipeline->Stop();
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  const auto skipped = ExpectTakeHoldsEverythingTheFakesSent(count);
  ExpectEverySetCompleteAndNothingLost(*report, fps, seconds, skipped, late_frames_of_fakes_,
                                       frames_lost_);
}

TEST_F(AravisStudio, SixteenCamerasVgaEverySetCompleteAndRecordedBitExactly) {
  RunPatternStudioAndCheckIt(2, 16, 640, 480, 25, Seconds("ENSEMBLE_ARAVIS_STUDIO_S", 30));
}

// At 10 Hz (77 MB/s), which also fits the disk where /dev/shm lacks room: 25 Hz (192 MB/s) is
// measured against the disk in bench/capture.
TEST_F(AravisStudio, FourCamerasUxgaBayerEverySetCompleteAndRecordedBitExactly) {
  RunPatternStudioAndCheckIt(20, 4, 1600, 1200, 10, Seconds("ENSEMBLE_ARAVIS_UXGA_S", 30));
}

TEST_F(AravisStudio, LostPacketsMakeIncompleteSetsAndNeverEnterACompleteOne) {
  // 3 packets in 1000 lost, and the fake resends none: about half its VGA frames are damaged.
  StartPatternFakes(30, 4, 0.003);  // 127.0.0.30..33
  CameraSettings vga;
  vga.width_px = 640;
  vga.height_px = 480;
  OpenCameras(30, 4, vga);
  auto pipeline = MakePipeline(TriggerMode::kFreeRun);
  ASSERT_TRUE(pipeline);
  ASSERT_TRUE(pipeline->Start().ok());
  std::this_thread::sleep_for(std::chrono::seconds(8));
  auto report = pipeline->Stop();
  ASSERT_TRUE(report.ok()) << report.status().ToString();

  const sync::AssemblerStats& a = report->assembly;
  std::int64_t damaged_by_cameras = 0, missing_from_sets = 0;
  for (const CameraReport& c : report->cameras) damaged_by_cameras += c.health.frames_damaged;
  for (const auto& [id, missing] : a.missing_per_camera) missing_from_sets += missing;
  EXPECT_GT(a.damaged_frames, 20);
  EXPECT_GT(a.incomplete_sets, 20);
  EXPECT_GT(a.complete_sets, 5);
  // Every damaged frame the cameras delivered is counted (those of the warm-up only train the
  // clock model), and leaves its camera missing from that set.
  EXPECT_LE(a.damaged_frames, damaged_by_cameras);
  EXPECT_GE(a.damaged_frames, damaged_by_cameras - 4 * 8);
  EXPECT_GE(missing_from_sets, a.damaged_frames);

  // The take holds only intact frames of their own trigger, and says which ones are missing.
  ExpectTakeHoldsEverythingTheFakesSent(4, /*lossless=*/false);
  auto take = TakeReader::Open((dir_ / "take").string());
  ASSERT_TRUE(take.ok());
  std::int64_t missing_in_take = 0;
  for (const TakeCamera& c : (*take)->manifest().cameras) missing_in_take += c.missing.size();
  EXPECT_EQ(missing_in_take, missing_from_sets);
}

TEST_F(AravisStudio, AKilledCameraIsReportedWithinASecondAndReopenedWhenItComesBack) {
  AddAddresses(50, 4);  // 127.0.0.50..53, a camera process each
  std::vector<std::unique_ptr<testing::FakeGigEProcess>> processes;
  for (int c = 0; c < 4; ++c) {
    processes.push_back(
        std::make_unique<testing::FakeGigEProcess>(std::vector<std::string>{Address(50 + c)}));
    ASSERT_TRUE(processes.back()->Start()) << "fake_gige_studio did not start";
  }
  CameraSettings vga;
  vga.width_px = 640;
  vga.height_px = 480;
  OpenCameras(50, 4, vga);
  auto pipeline = MakePipeline(TriggerMode::kFreeRun);
  ASSERT_TRUE(pipeline);
  ASSERT_TRUE(pipeline->Start().ok());
  std::this_thread::sleep_for(std::chrono::seconds(3));
  ASSERT_TRUE(pipeline->Health().cameras[2].connected);

  processes[2]->Kill();
  const auto killed_at = steady_clock::now();
  while (pipeline->Health().cameras[2].connected &&
         steady_clock::now() - killed_at < std::chrono::seconds(5))
    std::this_thread::sleep_for(milliseconds(10));
  const double reported_after_s =
      std::chrono::duration<double>(steady_clock::now() - killed_at).count();
  EXPECT_LE(reported_after_s, 1.0)
      << "the lost camera was reported after " << reported_after_s << " s";
  // The others' rate over the next 1.5 s, between two health snapshots: one 500 ms interval's
  // fps alone dips when this shared machine stalls for a few frames.
  const StudioHealth when_reported = pipeline->Health();
  std::this_thread::sleep_for(milliseconds(1500));
  const StudioHealth while_gone = pipeline->Health();
  const double snapshots_apart_s = while_gone.uptime_s - when_reported.uptime_s;
  ASSERT_GE(snapshots_apart_s, 0.9);
  EXPECT_FALSE(while_gone.cameras[2].connected);
  for (int c : {0, 1, 3}) {
    EXPECT_TRUE(while_gone.cameras[c].connected);
    const double fps = (while_gone.cameras[c].frames_sent - when_reported.cameras[c].frames_sent) /
                       snapshots_apart_s;
    EXPECT_NEAR(fps, 25, 6) << "camera " << c << " kept recording";
  }

  ASSERT_TRUE(processes[2]->Start());
  const auto restarted_at = steady_clock::now();
  while (!pipeline->Health().cameras[2].connected &&
         steady_clock::now() - restarted_at < std::chrono::seconds(10))
    std::this_thread::sleep_for(milliseconds(10));
  EXPECT_TRUE(pipeline->Health().cameras[2].connected) << "not re-opened 10 s after it came back";
  std::printf("killed camera reported after %.3f s, re-opened %.3f s after it came back\n",
              reported_after_s,
              std::chrono::duration<double>(steady_clock::now() - restarted_at).count());
  std::this_thread::sleep_for(std::chrono::seconds(2));
  auto report = pipeline->Stop();
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  EXPECT_EQ(report->cameras[2].health.disconnects, 1);
  EXPECT_TRUE(report->cameras[2].connected);

  auto take = TakeReader::Open((dir_ / "take").string());
  ASSERT_TRUE(take.ok());
  const TakeManifest& m = (*take)->manifest();
  // The others lost nothing meanwhile (one fake per process: each has seed 1).
  const auto skipped =
      ExpectTakeHoldsEverythingTheFakesSent(4, /*lossless=*/true, {0, 1, 3}, [](int) { return 1; });
  EXPECT_LE(skipped.size(), 4u) << "the other fakes missed their frame clock too often";
  EXPECT_LE(frames_lost_ + late_frames_of_fakes_,
            report->assembly.foreign_frames + report->assembly.duplicate_frames)
      << "frames of the other cameras lost without being counted";
  // The take names the frames camera 2 missed: a second or more while it was away, and it has
  // frames again at the end.
  const auto& missing = m.cameras[2].missing;
  EXPECT_GE(missing.size(), 25u);
  EXPECT_LT(missing.size(), static_cast<std::size_t>(m.frame_count - 25));
  EXPECT_TRUE((*take)->Has(CameraId(2), FrameIndex(m.frame_count - 1)));
}

TEST_F(AravisStudio, BadSettingsAndUnreachableCamerasAreRefusedWithTheReason) {
  auto absent = AravisCamera::Open(CameraId(0), Address(98));
  ASSERT_FALSE(absent.ok());
  EXPECT_EQ(absent.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(absent.status().message().find("no camera answers at '127.0.0.98'"), std::string::npos);
  EXPECT_FALSE(AravisCamera::Open(CameraId(0), "").ok());

  StartPatternFakes(40, 1);
  auto camera = AravisCamera::Open(CameraId(0), Address(40));
  ASSERT_TRUE(camera.ok()) << camera.status().ToString();
  CameraSettings s;
  s.width_px = 5000;
  s.height_px = 480;
  const Status too_wide = (*camera)->Configure(s);
  EXPECT_EQ(too_wide.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(too_wide.message().find("5000x480 is impossible: width 1..2048"), std::string::npos)
      << too_wide.message();
  s.width_px = 640;
  s.pixel_format = PixelFormat::kRGB8;
  s.gain_db = 1000;
  EXPECT_NE((*camera)->Configure(s).message().find("gain 1000"), std::string::npos);
  s.gain_db = 0;
  EXPECT_TRUE((*camera)->Configure(s).ok());
}

}  // namespace
}  // namespace ensemble::capture
