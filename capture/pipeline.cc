#include "capture/pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <limits>
#include <mutex>

#include "core/log.h"
#include "core/transport.h"
#include "core/wire.h"
#include "sync/trigger_index.h"

namespace ensemble::capture {

namespace {
constexpr auto kStartWait = std::chrono::seconds(2);
std::size_t SetBytes(const sync::FrameSet& set) {
  std::size_t bytes = 0;
  for (const Frame& f : set.frames) bytes += f.image.size_bytes();
  return bytes;
}
}  // namespace

Status PipelineOptions::Validate() const {
  if (!(studio.fps > 0 && studio.fps <= 1000))
    return InvalidArgument("studio fps must be in (0, 1000]");
  auto is_endpoint = [](const std::string& e) {
    return e.rfind("inproc://", 0) == 0 || e.rfind("ipc://", 0) == 0 || e.rfind("tcp://", 0) == 0;
  };
  if (!is_endpoint(frames_endpoint))
    return InvalidArgument("frames endpoint '" + frames_endpoint + "' is not a ZeroMQ endpoint");
  if (!health_endpoint.empty() && !is_endpoint(health_endpoint))
    return InvalidArgument("health endpoint '" + health_endpoint + "' is not a ZeroMQ endpoint");
  if (health_interval.count() < 10 || reopen_interval.count() < 10)
    return InvalidArgument("health and re-open intervals must be ≥ 10 ms");
  if (record_buffer_mib < 16 || record_buffer_mib > (1 << 20))
    return InvalidArgument("the record buffer must be 16 MiB to 1 TiB (it is " +
                           std::to_string(record_buffer_mib) + " MiB)");
  return Status::Ok();
}

// What a camera thread counts, read by the assembler thread for the health.
struct CameraCounters {
  std::atomic<std::int64_t> sent{0}, shed{0};
  std::atomic<bool> connected{true};
};

struct CapturePipeline::Impl {
  zmq::context_t context{1};
  zmq::socket_t pull{context, zmq::socket_type::pull};
  std::string frames_endpoint;  // as bound
  zmq::socket_t health_pub{context, zmq::socket_type::pub};
  bool publishing = false;
  std::vector<zmq::socket_t> push;  // one per camera thread: sockets are not thread-safe
  sync::TriggerIndexOptions indexing;
  std::vector<sync::TriggerIndexer> indexers;
  std::vector<CameraReport> reports;
  std::unique_ptr<CameraCounters[]> counters;
  // Health, kept by the assembler thread.
  std::atomic<bool> health_dirty{false};
  std::chrono::steady_clock::time_point started_at, last_health;
  std::vector<std::int64_t> sent_at_last_health;
  std::deque<double> recent_latency_ms;
  mutable std::mutex health_mutex;
  StudioHealth health;
  std::unique_ptr<sync::FrameSetAssembler> assembler;
  std::unique_ptr<TakeWriter> writer;
  std::atomic<bool> stop_trigger{false}, stop_assembler{false};
  // Stop() ends the take at a trigger every camera reaches: the last one sent + 1. Frames after it
  // are not sent, so the take ends on a complete frame set.
  std::atomic<std::int64_t> last_trigger_sent{-1};
  std::atomic<std::int64_t> cutoff{std::numeric_limits<std::int64_t>::max()};
  // The take starts at a trigger every camera reaches (cameras end their clock-model warm-up
  // at different times): once all of them number frames, or kStartWait after Start(), at the
  // trigger after the latest numbered so far.
  std::atomic<std::int64_t> start_trigger{-1};
  std::mutex start_mutex;
  std::vector<std::int64_t> latest_trigger_seen;  // per camera, until the start is fixed
  std::size_t cameras_numbering = 0;
  std::vector<std::thread> camera_threads;
  std::thread trigger_thread, assembler_thread;
  std::mutex report_mutex;
  PipelineReport report;
  // The recorder thread appends the sets the assembler queues: disk writes never hold up
  // assembly. A queue over the record buffer (the disk cannot keep up) drops sets, counted.
  std::thread recorder_thread;
  std::mutex record_mutex;
  std::condition_variable record_ready;
  std::deque<sync::FrameSet> record_queue;
  std::size_t record_queue_bytes = 0, record_queue_peak_bytes = 0;  // pixels queued
  bool stop_recorder = false;
  std::atomic<std::int64_t> sets_recorded{0}, sets_not_recorded{0};
  Status record_status;  // the recorder thread's
  std::optional<std::int64_t> first_trigger;
  bool started = false;
};

Result<std::unique_ptr<CapturePipeline>> CapturePipeline::Create(
    std::vector<std::unique_ptr<Camera>> cameras, std::vector<CameraSettings> settings,
    PipelineOptions options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  if (cameras.empty()) return InvalidArgument("a capture needs at least one camera");
  if (settings.size() != cameras.size()) return InvalidArgument("one settings entry per camera");
  std::unique_ptr<CapturePipeline> p(new CapturePipeline());
  p->impl_ = std::make_unique<Impl>();
  Impl& impl = *p->impl_;
  sync::AssemblerOptions assembly;
  assembly.period_ns = static_cast<std::int64_t>(std::llround(1e9 / options.studio.fps));
  assembly.deadline_ns = std::int64_t{options.studio.assembly_deadline_ms} * kNsPerMs;
  TakeManifest manifest;
  manifest.studio_name = options.studio.name;
  manifest.fps = options.studio.fps;
  manifest.source = "capture";
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    ENSEMBLE_RETURN_IF_ERROR(cameras[i]->Configure(settings[i]));
    assembly.cameras.push_back(cameras[i]->id());
    manifest.cameras.push_back({cameras[i]->id(),
                                settings[i].width_px,
                                settings[i].height_px,
                                settings[i].pixel_format,
                                0,
                                {}});
    impl.reports.push_back({cameras[i]->id(), cameras[i]->description(), {}, 0, 0});
  }
  ENSEMBLE_RETURN_IF_ERROR(assembly.Validate());
  if (!options.record_dir.empty()) {
    ENSEMBLE_ASSIGN_OR_RETURN(
        impl.writer,
        TakeWriter::Create(options.record_dir, manifest,
                           options.calibration.cameras.empty() ? nullptr : &options.calibration));
    impl.report.take_dir = options.record_dir;
  }
  impl.assembler = std::make_unique<sync::FrameSetAssembler>(
      assembly, [&impl, record_buffer_bytes = std::size_t(options.record_buffer_mib)
                                              << 20](sync::FrameSet&& set) {
        // From the reception of the set's last frame (by its camera thread) to the set's emission.
        // (The assembler's own arrival time, last_member_host_ns, would leave ZeroMQ out.)
        std::int64_t last_received = set.frames.empty() ? set.last_member_host_ns.ns()
                                                        : std::numeric_limits<std::int64_t>::min();
        for (const Frame& f : set.frames)
          last_received = std::max(last_received, f.meta.host_ns.ns());
        const double latency_ms = (set.emitted_host_ns.ns() - last_received) * 1e-6;
        impl.report.assembly_latency_ms.push_back(latency_ms);
        impl.recent_latency_ms.push_back(latency_ms);
        if (impl.recent_latency_ms.size() > 500) impl.recent_latency_ms.pop_front();
        if (!impl.writer) return;
        {
          std::lock_guard lock(impl.record_mutex);
          const std::size_t bytes = SetBytes(set);
          if (impl.record_queue_bytes + bytes > record_buffer_bytes) {
            if (impl.sets_not_recorded++ == 0) {
              log::Get("capture")->error(
                  "the recorder does not keep up ({} MiB of frame sets not yet written); frame "
                  "sets are dropped: record to a faster disk, or raise the record buffer",
                  impl.record_queue_bytes >> 20);
            }
            return;
          }
          impl.record_queue_bytes += bytes;
          impl.record_queue_peak_bytes =
              std::max(impl.record_queue_peak_bytes, impl.record_queue_bytes);
          impl.record_queue.push_back(std::move(set));
        }
        impl.record_ready.notify_one();
      });
  try {
    impl.pull.set(zmq::sockopt::rcvhwm, 4000);
    impl.pull.bind(options.frames_endpoint);
    // What a wildcard ("tcp://127.0.0.1:*") was bound to, for the senders to connect to.
    impl.frames_endpoint = impl.pull.get(zmq::sockopt::last_endpoint);
  } catch (const zmq::error_t& e) {
    return Unavailable("cannot bind '" + options.frames_endpoint + "': " + e.what());
  }
  if (!options.health_endpoint.empty()) {
    try {
      impl.health_pub.set(zmq::sockopt::linger, 0);
      impl.health_pub.bind(options.health_endpoint);
      impl.publishing = true;
    } catch (const zmq::error_t& e) {
      return Unavailable("cannot bind the health endpoint '" + options.health_endpoint +
                         "': " + e.what() + " (is another capture running?)");
    }
  }
  impl.counters = std::make_unique<CameraCounters[]>(cameras.size());
  impl.sent_at_last_health.assign(cameras.size(), 0);
  impl.latest_trigger_seen.assign(cameras.size(), -1);
  p->cameras_ = std::move(cameras);
  p->settings_ = std::move(settings);
  p->options_ = std::move(options);
  return p;
}

CapturePipeline::~CapturePipeline() {
  if (impl_ && impl_->started) (void)Stop();
}

Status CapturePipeline::Start() {
  Impl& impl = *impl_;
  if (impl.started) return FailedPrecondition("the capture is already running");
  sync::TriggerIndexOptions& indexing = impl.indexing;
  indexing.period_ns = static_cast<std::int64_t>(std::llround(1e9 / options_.studio.fps));
  // Trigger 0 is about one period from now, when the cameras (started just below) and the
  // software trigger expose first; the first exposure numbered moves it onto the cameras' phase.
  indexing.studio_epoch = HostNow() + indexing.period_ns;
  indexing.shared_epoch =
      std::make_shared<sync::SharedEpoch>(indexing.studio_epoch, indexing.period_ns);
  for (std::size_t i = 0; i < cameras_.size(); ++i) {
    impl.indexers.emplace_back(indexing);
    impl.push.emplace_back(impl.context, zmq::socket_type::push);
    impl.push.back().set(zmq::sockopt::sndhwm, 200);
    impl.push.back().connect(impl.frames_endpoint);
  }
  for (auto& camera : cameras_) ENSEMBLE_RETURN_IF_ERROR(camera->Start());
  impl.started = true;
  impl.started_at = impl.last_health = std::chrono::steady_clock::now();
  UpdateHealth();
  impl.assembler_thread = std::thread([this] { AssemblerLoop(); });
  if (impl.writer) impl.recorder_thread = std::thread([this] { RecorderLoop(); });
  for (std::size_t i = 0; i < cameras_.size(); ++i)
    impl.camera_threads.emplace_back([this, i] { CameraLoop(i); });
  if (options_.studio.trigger == TriggerMode::kSoftware)
    impl.trigger_thread = std::thread([this] { TriggerLoop(); });
  return Status::Ok();
}

void CapturePipeline::TriggerLoop() {
  const auto period =
      std::chrono::nanoseconds(static_cast<std::int64_t>(std::llround(1e9 / options_.studio.fps)));
  auto next = std::chrono::steady_clock::now();
  while (!impl_->stop_trigger) {
    next += period;
    std::this_thread::sleep_until(next);
    for (std::size_t i = 0; i < cameras_.size(); ++i) {
      if (impl_->counters[i].connected) (void)cameras_[i]->SoftwareTrigger();
    }
  }
}

void CapturePipeline::CameraLoop(std::size_t i) {
  Impl& impl = *impl_;
  Camera& camera = *cameras_[i];
  CameraCounters& counters = impl.counters[i];
  auto idle_since = std::chrono::steady_clock::now();
  auto next_reopen = idle_since;
  while (true) {
    auto next = camera.NextFrame(std::chrono::milliseconds(20));
    const bool stopping = impl.cutoff.load() != std::numeric_limits<std::int64_t>::max();
    if (!next.ok()) {
      if (stopping) break;
      const auto now = std::chrono::steady_clock::now();
      if (counters.connected.exchange(false)) {
        log::Get("capture")->error("{}; re-opening it every {} ms, the other cameras go on",
                                   next.status().message(), options_.reopen_interval.count());
        impl.health_dirty = true;
        next_reopen = now;
      }
      if (now < next_reopen) {
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
        continue;
      }
      if (const Status s = ReopenCamera(i); s.ok()) {
        // Its counter and clock restarted: number its frames afresh, from the clock.
        impl.indexers[i] = sync::TriggerIndexer(impl.indexing);
        counters.connected = true;
        impl.health_dirty = true;
        log::Get("capture")->info("{}: re-opened ({})", ToString(camera.id()),
                                  camera.description());
      } else {
        next_reopen = std::chrono::steady_clock::now() + options_.reopen_interval;
      }
      continue;
    }
    if (!next->has_value()) {
      // A camera that sends nothing for a second after the stop is not waited for.
      if (stopping && std::chrono::steady_clock::now() - idle_since > std::chrono::seconds(1))
        break;
      continue;
    }
    idle_since = std::chrono::steady_clock::now();
    Frame& frame = **next;
    const auto trigger = impl.indexers[i].Assign(frame.meta);
    if (!trigger) continue;                            // a duplicate
    if (trigger->value() > impl.cutoff.load()) break;  // the take ended before this frame
    if (!PassesStart(i, trigger->value())) continue;
    frame.meta.trigger_index = *trigger;
    frame.meta.exposure_host_ns = impl.indexers[i].clock().HostFromDevice(frame.meta.device_ns);
    std::int64_t seen = impl.last_trigger_sent.load();
    while (trigger->value() > seen &&
           !impl.last_trigger_sent.compare_exchange_weak(seen, trigger->value())) {
    }
    // The pixels move into the ZeroMQ message: no copy on the real-time path.
    const std::vector<std::uint8_t> metadata = wire::EncodeFrameMetadata(frame);
    const Status sent = SendMessage(impl.push[i], metadata, std::move(frame.image).ReleaseBytes(),
                                    /*dont_wait=*/true);
    ++(sent.ok() ? counters.sent : counters.shed);
  }
}

bool CapturePipeline::PassesStart(std::size_t i, std::int64_t trigger) {
  Impl& impl = *impl_;
  if (impl.start_trigger.load() >= 0) return trigger >= impl.start_trigger.load();
  std::lock_guard lock(impl.start_mutex);  // only until the start is fixed
  if (impl.start_trigger.load() < 0) {
    if (impl.latest_trigger_seen[i] < 0) ++impl.cameras_numbering;
    impl.latest_trigger_seen[i] = trigger;
    const bool waited = std::chrono::steady_clock::now() - impl.started_at > kStartWait;
    if (impl.cameras_numbering < cameras_.size() && !waited) return false;
    // After every frame any camera has numbered so far: each one has the start still ahead.
    impl.start_trigger =
        *std::max_element(impl.latest_trigger_seen.begin(), impl.latest_trigger_seen.end()) + 1;
    if (impl.cameras_numbering < cameras_.size()) {
      log::Get("capture")->warn(
          "the take starts at trigger {} without {} of the {} cameras: they numbered no frame "
          "within {} s of the start",
          impl.start_trigger.load(), cameras_.size() - impl.cameras_numbering, cameras_.size(),
          std::chrono::duration<double>(kStartWait).count());
    } else {
      log::Get("capture")->debug("the take starts at trigger {}", impl.start_trigger.load());
    }
  }
  return trigger >= impl.start_trigger.load();
}

Status CapturePipeline::ReopenCamera(std::size_t i) {
  Camera& camera = *cameras_[i];
  ENSEMBLE_RETURN_IF_ERROR(camera.Reopen());
  ENSEMBLE_RETURN_IF_ERROR(camera.Configure(settings_[i]));
  return camera.Start();
}

void CapturePipeline::UpdateHealth() {
  Impl& impl = *impl_;
  const auto now = std::chrono::steady_clock::now();
  const double interval_s = std::chrono::duration<double>(now - impl.last_health).count();
  StudioHealth h;
  h.host_ns = HostNow().ns();
  h.uptime_s = std::chrono::duration<double>(now - impl.started_at).count();
  const sync::AssemblerStats& stats = impl.assembler->stats();
  for (std::size_t i = 0; i < cameras_.size(); ++i) {
    const CameraCounters& counters = impl.counters[i];
    const CameraHealth camera = cameras_[i]->health();
    CameraStatus c;
    c.id = cameras_[i]->id();
    c.description = impl.reports[i].description;
    c.connected = counters.connected;
    c.frames_sent = counters.sent;
    c.frames_shed = counters.shed;
    c.fps = interval_s > 0 ? (c.frames_sent - impl.sent_at_last_health[i]) / interval_s : 0;
    impl.sent_at_last_health[i] = c.frames_sent;
    c.frames_damaged = camera.frames_damaged;
    c.frames_underrun = camera.frames_underrun;
    c.disconnects = camera.disconnects;
    const auto missing = stats.missing_per_camera.find(c.id);
    c.frames_missing = missing == stats.missing_per_camera.end() ? 0 : missing->second;
    h.cameras.push_back(std::move(c));
  }
  h.complete_sets = stats.complete_sets;
  h.incomplete_sets = stats.incomplete_sets;
  std::vector<double> latency(impl.recent_latency_ms.begin(), impl.recent_latency_ms.end());
  std::sort(latency.begin(), latency.end());
  if (!latency.empty()) {
    h.latency_p50_ms = latency[latency.size() / 2];
    h.latency_p99_ms = latency[static_cast<std::size_t>(0.99 * (latency.size() - 1))];
  }
  h.frame_sets_recorded = impl.sets_recorded;
  h.frame_sets_not_recorded = impl.sets_not_recorded;
  {
    std::lock_guard lock(impl.record_mutex);
    h.record_backlog_mib = impl.record_queue_bytes / double(1 << 20);
  }
  h.take_dir = impl.report.take_dir;
  impl.last_health = now;
  if (impl.publishing)
    (void)SendMessage(impl.health_pub, wire::EncodeJson("health", ToJson(h)), /*dont_wait=*/true);
  std::lock_guard lock(impl.health_mutex);
  impl.health = std::move(h);
}

StudioHealth CapturePipeline::Health() const {
  std::lock_guard lock(impl_->health_mutex);
  return impl_->health;
}

void CapturePipeline::RecorderLoop() {
  Impl& impl = *impl_;
  while (true) {
    sync::FrameSet set;
    {
      std::unique_lock lock(impl.record_mutex);
      impl.record_ready.wait(lock,
                             [&] { return impl.stop_recorder || !impl.record_queue.empty(); });
      if (impl.record_queue.empty()) return;  // stopping, and all written
      set = std::move(impl.record_queue.front());
      impl.record_queue.pop_front();
    }
    // The set's pixels stay in the backlog until written.
    const auto written = [&impl, bytes = SetBytes(set)] {
      std::lock_guard lock(impl.record_mutex);
      impl.record_queue_bytes -= bytes;
    };
    if (!impl.record_status.ok()) {
      written();
      continue;
    }
    if (!impl.first_trigger) impl.first_trigger = set.meta.trigger_index.value();
    const FrameIndex index(set.meta.trigger_index.value() - *impl.first_trigger);
    for (const Frame& frame : set.frames) {
      if (Status s = impl.writer->Append(index, frame); !s.ok()) {
        log::Get("capture")->error("recording stopped: {}", s.message());
        impl.record_status = s;
        break;
      }
    }
    written();
    ++impl.sets_recorded;
  }
}

void CapturePipeline::AssemblerLoop() {
  Impl& impl = *impl_;
  while (true) {
    auto received = ReceiveMessage(impl.pull, std::chrono::milliseconds(10));
    const HostNs now = HostNow();
    if (received.ok() && received->has_value()) {
      // The image adopts the message's payload: on inproc, the camera thread's own buffer.
      auto message = std::make_shared<ReceivedMessage>(std::move(**received));
      auto frame = wire::DecodeFrame(message->metadata_bytes(), message->payload_bytes(), message);
      if (frame.ok()) {
        impl.assembler->Add(std::move(*frame), now);
      } else {
        log::Get("capture")->warn("rejected a frame message: {}", frame.status().message());
      }
      continue;
    }
    impl.assembler->Poll(now);
    if (impl.health_dirty.exchange(false) ||
        std::chrono::steady_clock::now() - impl.last_health >= options_.health_interval) {
      UpdateHealth();
    }
    if (impl.stop_assembler) break;  // the cameras are joined and the socket is drained
  }
  impl.assembler->Flush(HostNow());
  UpdateHealth();
}

Result<PipelineReport> CapturePipeline::Stop() {
  Impl& impl = *impl_;
  if (!impl.started) return FailedPrecondition("the capture was not started");
  impl.cutoff = impl.last_trigger_sent.load() + 1;
  for (auto& t : impl.camera_threads) t.join();  // each has passed the cutoff (or gone quiet)
  impl.stop_trigger = true;
  if (impl.trigger_thread.joinable()) impl.trigger_thread.join();
  for (auto& camera : cameras_) (void)camera->Stop();
  impl.stop_assembler = true;
  impl.assembler_thread.join();
  if (impl.recorder_thread.joinable()) {
    {
      std::lock_guard lock(impl.record_mutex);
      impl.stop_recorder = true;
    }
    impl.record_ready.notify_one();
    impl.recorder_thread.join();  // after the queue is written out
  }
  impl.report.frame_sets_recorded = impl.sets_recorded;
  impl.report.frame_sets_not_recorded = impl.sets_not_recorded;
  impl.report.record_backlog_peak_mib = impl.record_queue_peak_bytes / double(1 << 20);
  impl.started = false;
  for (std::size_t i = 0; i < cameras_.size(); ++i) {
    impl.reports[i].health = cameras_[i]->health();
    impl.reports[i].frames_sent = impl.counters[i].sent;
    impl.reports[i].frames_shed = impl.counters[i].shed;
    impl.reports[i].connected = impl.counters[i].connected;
  }
  impl.report.cameras = impl.reports;
  impl.report.assembly = impl.assembler->stats();
  if (impl.writer) {
    ENSEMBLE_RETURN_IF_ERROR(impl.record_status);
    ENSEMBLE_RETURN_IF_ERROR(impl.writer->Finalize());
  }
  return impl.report;
}

}  // namespace ensemble::capture
