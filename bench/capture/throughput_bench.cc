// The studio's full data rate through the live path: 16 cameras × 1600×1200 Bayer8 × 25 Hz
// (768 MB/s) → trigger index → ZeroMQ → frame-set assembly [→ recorder], on this machine.
//
//   throughput_bench [--seconds 300] [--cameras 16] [--record DIR --record-seconds 20]
//
// The cameras are synthetic: each one's thread copies a frame out of a buffer at its rate, as
// the Aravis backend copies a frame out of Aravis' buffer, so what is measured is what Ensemble
// itself spends. Reports frames lost, CPU (cores, from getrusage), assembly latency p50/p99 after
// a set's last frame arrived, the data rate against memcpy bandwidth measured in the same run,
// and, with --record, the recorder's write rate against `dd` writing the same volume.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "capture/pipeline.h"
#include "core/memory.h"

namespace ensemble {
namespace {

using Clock = std::chrono::steady_clock;

// A free-running camera whose frames cost one copy each.
class SyntheticCamera final : public capture::Camera {
 public:
  explicit SyntheticCamera(CameraId id) : id_(id) {}
  ~SyntheticCamera() override { (void)Stop(); }
  CameraId id() const override { return id_; }
  std::string description() const override { return "synthetic " + ToString(id_); }
  Status Configure(const capture::CameraSettings& s) override {
    ENSEMBLE_RETURN_IF_ERROR(s.Validate());
    settings_ = s;
    source_.assign(
        static_cast<std::size_t>(s.width_px) * s.height_px * BytesPerPixel(s.pixel_format), 0);
    for (std::size_t i = 0; i < source_.size(); ++i)
      source_[i] = static_cast<std::uint8_t>(i * 7 + id_.value());
    return Status::Ok();
  }
  Status Start() override {
    stop_ = false;
    running_ = true;
    thread_ = std::thread([this] { Run(); });
    return Status::Ok();
  }
  Status Stop() override {
    {
      std::lock_guard lock(mutex_);
      stop_ = true;
    }
    cv_.notify_all();
    if (thread_.joinable()) thread_.join();
    running_ = false;
    return Status::Ok();
  }
  bool running() const override { return running_; }
  Result<std::optional<Frame>> NextFrame(std::chrono::milliseconds timeout) override {
    std::unique_lock lock(mutex_);
    if (!cv_.wait_for(lock, timeout, [&] { return !pool_.empty(); })) return std::optional<Frame>();
    Frame f = std::move(pool_.front());
    pool_.pop_front();
    ++health_.frames_delivered;
    return std::optional<Frame>(std::move(f));
  }
  Status SoftwareTrigger() override { return FailedPrecondition("free-run only"); }
  capture::CameraHealth health() const override {
    std::lock_guard lock(mutex_);
    return health_;
  }

 private:
  void Run() {
    const auto period = std::chrono::nanoseconds(std::llround(1e9 / settings_.fps));
    auto next = Clock::now();
    std::uint16_t block_id = 65401;
    while (true) {
      next += period;
      {
        std::unique_lock lock(mutex_);
        if (cv_.wait_until(lock, next, [&] { return stop_; })) return;
      }
      Frame f;
      f.meta.camera_id = id_;
      f.meta.camera_frame_id = block_id;
      block_id = block_id == 65535 ? 1 : static_cast<std::uint16_t>(block_id + 1);
      f.meta.device_ns = DeviceNs(
          std::chrono::duration_cast<std::chrono::nanoseconds>(next.time_since_epoch()).count());
      f.image =
          std::move(Image::FromBytes(settings_.width_px, settings_.height_px,
                                     settings_.pixel_format, std::vector<std::uint8_t>(source_))
                        .value());
      f.meta.host_ns = HostNow();
      std::lock_guard lock(mutex_);
      if (static_cast<int>(pool_.size()) >= settings_.buffer_count) {
        ++health_.frames_underrun;
        continue;
      }
      pool_.push_back(std::move(f));
      cv_.notify_one();
    }
  }

  CameraId id_;
  capture::CameraSettings settings_;
  std::vector<std::uint8_t> source_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<Frame> pool_;
  capture::CameraHealth health_;
  std::thread thread_;
  bool stop_ = false;
  std::atomic<bool> running_{false};
};

double CpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

// Median over 9 rounds of copying 512 MB in frame-sized blocks, into fresh memory each block
// (as each frame is): bytes per second.
double MemcpyBandwidth(std::size_t block_bytes) {
  std::vector<std::uint8_t> source(block_bytes, 1);
  std::vector<double> rates;
  for (int round = 0; round < 9; ++round) {
    const int blocks = static_cast<int>((512u << 20) / block_bytes);
    const auto t0 = Clock::now();
    for (int b = 0; b < blocks; ++b) {
      std::vector<std::uint8_t> copy(source);
      asm volatile("" : : "r"(copy.data()) : "memory");
    }
    rates.push_back(blocks * static_cast<double>(block_bytes) /
                    std::chrono::duration<double>(Clock::now() - t0).count());
  }
  std::sort(rates.begin(), rates.end());
  return rates[rates.size() / 2];
}

struct RunResult {
  capture::PipelineReport report;
  double wall_s = 0, cpu_s = 0;
};

Result<RunResult> RunStudio(int cameras, double seconds, const std::string& record_dir) {
  std::vector<std::unique_ptr<capture::Camera>> cams;
  std::vector<capture::CameraSettings> settings;
  for (int c = 0; c < cameras; ++c) {
    cams.push_back(std::make_unique<SyntheticCamera>(CameraId(static_cast<std::uint16_t>(c))));
    capture::CameraSettings s;  // 1600×1200 BayerGR8, 25 Hz, free-run
    s.buffer_count = 16;
    settings.push_back(s);
  }
  capture::PipelineOptions options;
  options.studio.assembly_deadline_ms = 40;
  options.record_dir = record_dir;
  ENSEMBLE_ASSIGN_OR_RETURN(auto pipeline,
                            capture::CapturePipeline::Create(std::move(cams), settings, options));
  const double cpu0 = CpuSeconds();
  const auto t0 = Clock::now();
  ENSEMBLE_RETURN_IF_ERROR(pipeline->Start());
  for (double left = seconds; left > 0; left -= 10) {
    std::this_thread::sleep_for(std::chrono::duration<double>(std::min(10.0, left)));
    const auto h = pipeline->Health();
    std::fprintf(stderr, "  %.0f s: %lld complete, %lld incomplete sets\n", h.uptime_s,
                 static_cast<long long>(h.complete_sets),
                 static_cast<long long>(h.incomplete_sets));
  }
  ENSEMBLE_ASSIGN_OR_RETURN(auto report, pipeline->Stop());
  RunResult r;
  r.wall_s = std::chrono::duration<double>(Clock::now() - t0).count();
  r.cpu_s = CpuSeconds() - cpu0;
  r.report = std::move(report);
  return r;
}

void PrintRun(const char* name, const RunResult& r, int cameras) {
  std::int64_t lost = 0, sent = 0;
  for (const auto& c : r.report.cameras) {
    lost += c.frames_shed + c.health.frames_underrun;
    sent += c.frames_sent;
  }
  for (const auto& [id, missing] : r.report.assembly.missing_per_camera) lost += missing;
  auto latency = r.report.assembly_latency_ms;
  std::sort(latency.begin(), latency.end());
  const auto at = [&](double q) {
    return latency.empty() ? 0.0 : latency[static_cast<std::size_t>(q * (latency.size() - 1))];
  };
  const double mb_per_s = sent * 1600.0 * 1200.0 / r.wall_s / 1e6;
  std::printf(
      "%s: %d cameras, %.0f s: %lld frames, %lld lost (shed, underrun or missing from a set); "
      "%lld complete and %lld incomplete sets; %.0f MB/s; CPU %.2f cores; assembly latency "
      "p50 %.3f ms, p99 %.3f ms, max %.3f ms\n",
      name, cameras, r.wall_s, static_cast<long long>(sent), static_cast<long long>(lost),
      static_cast<long long>(r.report.assembly.complete_sets),
      static_cast<long long>(r.report.assembly.incomplete_sets), mb_per_s, r.cpu_s / r.wall_s,
      at(0.5), at(0.99), latency.empty() ? 0.0 : latency.back());
}

int Main(int argc, char** argv) {
  double seconds = 300, record_seconds = 20;
  int cameras = 16;
  std::string record_dir;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--seconds")
      seconds = std::atof(argv[i + 1]);
    else if (flag == "--cameras")
      cameras = std::atoi(argv[i + 1]);
    else if (flag == "--record")
      record_dir = argv[i + 1];
    else if (flag == "--record-seconds")
      record_seconds = std::atof(argv[i + 1]);
    else {
      std::fprintf(stderr,
                   "usage: throughput_bench [--seconds S] [--cameras N] [--record DIR "
                   "--record-seconds S]\n");
      return 2;
    }
  }
  const std::size_t frame_bytes = 1600 * 1200;
  const double memcpy_before = MemcpyBandwidth(frame_bytes);
  std::fprintf(stderr, "capture → ZeroMQ → assembly for %.0f s\n", seconds);
  auto live = RunStudio(cameras, seconds, "");
  if (!live.ok()) {
    std::fprintf(stderr, "%s\n", live.status().ToString().c_str());
    return 1;
  }
  const double memcpy_after = MemcpyBandwidth(frame_bytes);
  const double memcpy_bw = std::min(memcpy_before, memcpy_after);
  PrintRun("live", *live, cameras);
  const double data_rate = cameras * 25.0 * frame_bytes;
  std::printf(
      "data rate %.0f MB/s = %.3f of memcpy bandwidth (%.0f MB/s, fresh 1.92 MB blocks, "
      "median of 9, lower of before/after)\n",
      data_rate / 1e6, data_rate / memcpy_bw, memcpy_bw / 1e6);
  if (record_dir.empty()) return 0;

  std::fprintf(stderr, "capture → ZeroMQ → assembly → recorder for %.0f s into %s\n",
               record_seconds, record_dir.c_str());
  auto recorded = RunStudio(cameras, record_seconds, record_dir + "/take");
  if (!recorded.ok()) {
    std::fprintf(stderr, "%s\n", recorded.status().ToString().c_str());
    return 1;
  }
  PrintRun("recorded", *recorded, cameras);
  std::uintmax_t bytes = 0;
  for (const auto& e : std::filesystem::recursive_directory_iterator(record_dir + "/take"))
    if (e.is_regular_file()) bytes += e.file_size();
  const double recorder_rate = bytes / recorded->wall_s;
  std::filesystem::remove_all(record_dir + "/take");
  // dd of the same volume, flushed to disk as the take is when it is finalized.
  const std::string dd = "dd if=/dev/zero of=" + record_dir +
                         "/dd.bin bs=4M count=" + std::to_string(bytes / (4 << 20)) +
                         " conv=fsync 2>&1 | tail -1";
  const auto t0 = Clock::now();
  if (std::system(dd.c_str()) != 0) std::fprintf(stderr, "dd failed\n");
  const double dd_rate = (bytes / (4 << 20)) * double(4 << 20) /
                         std::chrono::duration<double>(Clock::now() - t0).count();
  std::filesystem::remove(record_dir + "/dd.bin");
  std::printf(
      "recorder %.0f MB/s over %.1f GB (the take's rate, bounded by the cameras') vs dd "
      "%.0f MB/s for the same volume: dd could carry %.2f× the studio's rate\n",
      recorder_rate / 1e6, bytes / 1e9, dd_rate / 1e6, dd_rate / data_rate);
  return 0;
}

}  // namespace
}  // namespace ensemble

int main(int argc, char** argv) {
  ensemble::RetainFreedMemory();  // as the ensemble binary does: see core/memory.h
  return ensemble::Main(argc, argv);
}
