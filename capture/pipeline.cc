#include "capture/pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>

#include "core/log.h"
#include "core/transport.h"
#include "core/wire.h"
#include "sync/trigger_index.h"

namespace ensemble::capture {

Status PipelineOptions::Validate() const {
  if (!(studio.fps > 0 && studio.fps <= 1000))
    return InvalidArgument("studio fps must be in (0, 1000]");
  if (frames_endpoint.rfind("inproc://", 0) != 0 && frames_endpoint.rfind("ipc://", 0) != 0 &&
      frames_endpoint.rfind("tcp://", 0) != 0) {
    return InvalidArgument("frames endpoint '" + frames_endpoint + "' is not a ZeroMQ endpoint");
  }
  return Status::Ok();
}

struct CapturePipeline::Impl {
  zmq::context_t context{1};
  zmq::socket_t pull{context, zmq::socket_type::pull};
  std::vector<zmq::socket_t> push;  // one per camera thread: sockets are not thread-safe
  std::vector<sync::TriggerIndexer> indexers;
  std::vector<CameraReport> reports;
  std::unique_ptr<sync::FrameSetAssembler> assembler;
  std::unique_ptr<TakeWriter> writer;
  std::atomic<bool> stop_trigger{false}, stop_assembler{false};
  // Stop() ends the take at a trigger every camera reaches: the last one sent + 1. Frames after it
  // are not sent, so the take ends on a complete frame set.
  std::atomic<std::int64_t> last_trigger_sent{-1};
  std::atomic<std::int64_t> cutoff{std::numeric_limits<std::int64_t>::max()};
  std::vector<std::thread> camera_threads;
  std::thread trigger_thread, assembler_thread;
  std::mutex report_mutex;
  PipelineReport report;
  Status record_status;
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
  impl.assembler = std::make_unique<sync::FrameSetAssembler>(assembly, [&impl](
                                                                           sync::FrameSet&& set) {
    // From the reception of the set's last frame (by its camera thread) to the set's emission.
    std::int64_t last_received = set.last_member_host_ns.ns();
    for (const Frame& f : set.frames) last_received = std::max(last_received, f.meta.host_ns.ns());
    impl.report.assembly_latency_ms.push_back((set.emitted_host_ns.ns() - last_received) * 1e-6);
    if (!impl.writer || !impl.record_status.ok()) return;
    if (!impl.first_trigger) impl.first_trigger = set.meta.trigger_index.value();
    const FrameIndex index(set.meta.trigger_index.value() - *impl.first_trigger);
    for (const Frame& frame : set.frames) {
      Status s = impl.writer->Append(index, frame);
      if (!s.ok()) impl.record_status = s;
    }
    ++impl.report.frame_sets_recorded;
  });
  try {
    impl.pull.set(zmq::sockopt::rcvhwm, 4000);
    impl.pull.bind(options.frames_endpoint);
  } catch (const zmq::error_t& e) {
    return Unavailable("cannot bind '" + options.frames_endpoint + "': " + e.what());
  }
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
  sync::TriggerIndexOptions indexing;
  indexing.period_ns = static_cast<std::int64_t>(std::llround(1e9 / options_.studio.fps));
  // Trigger 0 is one period from now, when the cameras (started just below) and the software
  // trigger expose first. Free-running cameras of other phases round to the nearest trigger.
  indexing.studio_epoch = HostNow() + indexing.period_ns;
  for (std::size_t i = 0; i < cameras_.size(); ++i) {
    impl.indexers.emplace_back(indexing);
    impl.push.emplace_back(impl.context, zmq::socket_type::push);
    impl.push.back().set(zmq::sockopt::sndhwm, 200);
    impl.push.back().connect(options_.frames_endpoint);
  }
  for (auto& camera : cameras_) ENSEMBLE_RETURN_IF_ERROR(camera->Start());
  impl.started = true;
  impl.assembler_thread = std::thread([this] { AssemblerLoop(); });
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
    for (auto& camera : cameras_) (void)camera->SoftwareTrigger();
  }
}

void CapturePipeline::CameraLoop(std::size_t i) {
  Impl& impl = *impl_;
  Camera& camera = *cameras_[i];
  CameraReport& report = impl.reports[i];
  auto idle_since = std::chrono::steady_clock::now();
  while (true) {
    auto next = camera.NextFrame(std::chrono::milliseconds(20));
    const bool stopping = impl.cutoff.load() != std::numeric_limits<std::int64_t>::max();
    if (!next.ok()) {
      log::Get("capture")->warn("{}: {}", ToString(camera.id()), next.status().message());
      if (stopping) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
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
    frame.meta.trigger_index = *trigger;
    std::int64_t seen = impl.last_trigger_sent.load();
    while (trigger->value() > seen &&
           !impl.last_trigger_sent.compare_exchange_weak(seen, trigger->value())) {
    }
    // The pixels move into the ZeroMQ message: no copy on the real-time path.
    const std::vector<std::uint8_t> metadata = wire::EncodeFrameMetadata(frame);
    const Status sent = SendMessage(impl.push[i], metadata, std::move(frame.image).ReleaseBytes(),
                                    /*dont_wait=*/true);
    ++(sent.ok() ? report.frames_sent : report.frames_shed);
  }
}

void CapturePipeline::AssemblerLoop() {
  Impl& impl = *impl_;
  while (true) {
    auto received = ReceiveMessage(impl.pull, std::chrono::milliseconds(10));
    const HostNs now = HostNow();
    if (received.ok() && received->has_value()) {
      auto frame = wire::DecodeFrame((*received)->metadata_bytes(), (*received)->payload_bytes());
      if (frame.ok()) {
        impl.assembler->Add(std::move(*frame), now);
      } else {
        log::Get("capture")->warn("rejected a frame message: {}", frame.status().message());
      }
      continue;
    }
    impl.assembler->Poll(now);
    if (impl.stop_assembler) break;  // the cameras are joined and the socket is drained
  }
  impl.assembler->Flush(HostNow());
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
  impl.started = false;
  for (std::size_t i = 0; i < cameras_.size(); ++i) impl.reports[i].health = cameras_[i]->health();
  impl.report.cameras = impl.reports;
  impl.report.assembly = impl.assembler->stats();
  if (impl.writer) {
    ENSEMBLE_RETURN_IF_ERROR(impl.record_status);
    ENSEMBLE_RETURN_IF_ERROR(impl.writer->Finalize());
  }
  return impl.report;
}

}  // namespace ensemble::capture
