#include "simulators/sim_camera.h"

#include <cmath>

namespace ensemble::sim {

Result<std::unique_ptr<SimCamera>> SimCamera::Open(std::shared_ptr<const TakeReader> take,
                                                   CameraId source, CameraId id,
                                                   SimCameraClock clock) {
  const TakeCamera* info = take->manifest().Find(source);
  if (info == nullptr) {
    return NotFound("take '" + take->dir() + "' has no " + ToString(source) + " to play");
  }
  if (info->frames == 0)
    return FailedPrecondition("take '" + take->dir() + "' has no frames of " + ToString(source));
  std::unique_ptr<SimCamera> camera(new SimCamera());
  camera->take_ = std::move(take);
  camera->source_ = source;
  camera->id_ = id;
  camera->clock_ = clock;
  camera->settings_.width_px = info->width_px;
  camera->settings_.height_px = info->height_px;
  camera->settings_.pixel_format = info->pixel_format;
  camera->settings_.fps = camera->take_->manifest().fps;
  return camera;
}

SimCamera::~SimCamera() {
  (void)Stop();
}

std::string SimCamera::description() const {
  return "sim " + ToString(id_) + " playing " + ToString(source_) + " of " + take_->dir();
}

Status SimCamera::Configure(const capture::CameraSettings& settings) {
  std::lock_guard lock(mutex_);
  if (running_)
    return FailedPrecondition(ToString(id_) + ": stop the camera before configuring it");
  ENSEMBLE_RETURN_IF_ERROR(settings.Validate().WithContext(ToString(id_)));
  const TakeCamera& info = *take_->manifest().Find(source_);
  if (settings.width_px != info.width_px || settings.height_px != info.height_px ||
      settings.pixel_format != info.pixel_format) {
    return InvalidArgument(ToString(id_) + ": the simulated camera plays " +
                           std::to_string(info.width_px) + "x" + std::to_string(info.height_px) +
                           " " + std::string(PixelFormatName(info.pixel_format)) + " from '" +
                           take_->dir() + "'; render a take with the size and format you want");
  }
  settings_ = settings;
  return Status::Ok();
}

Status SimCamera::Start() {
  std::lock_guard lock(mutex_);
  if (running_) return Status::Ok();
  const TakeCamera& info = *take_->manifest().Find(source_);
  const std::size_t frame_bytes =
      Image(info.width_px, info.height_px, info.pixel_format).size_bytes();
  const std::int64_t frame_count = take_->manifest().frame_count;
  cache_.clear();
  if (static_cast<std::size_t>(frame_count) * frame_bytes <= kCacheBytes) {
    for (std::int64_t i = 0; i < frame_count; ++i) {
      auto frame = take_->Read(source_, FrameIndex(i));
      if (!frame.ok()) {  // played as an aborted frame, as when read live
        cache_.clear();
        break;
      }
      cache_.push_back(std::move(*frame));
    }
  }
  running_ = true;
  stop_ = false;
  pending_triggers_.clear();
  last_trigger_.reset();
  thread_ = std::thread([this] { Run(); });
  return Status::Ok();
}

Status SimCamera::Stop() {
  {
    std::lock_guard lock(mutex_);
    if (!running_) return Status::Ok();
    stop_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
  std::lock_guard lock(mutex_);
  running_ = false;
  pool_.clear();
  return Status::Ok();
}

bool SimCamera::running() const {
  std::lock_guard lock(mutex_);
  return running_;
}

Status SimCamera::SoftwareTrigger() {
  return Trigger(TriggerMode::kSoftware);
}

void SimCamera::TriggerLine() {
  (void)Trigger(TriggerMode::kHardware);
}

Status SimCamera::Trigger(TriggerMode source) {
  {
    std::lock_guard lock(mutex_);
    if (!running_)
      return FailedPrecondition(ToString(id_) + ": start the camera before triggering it");
    if (settings_.trigger != source) {
      return FailedPrecondition(ToString(id_) + " is not configured for " +
                                std::string(TriggerModeName(source)) + " triggers");
    }
    const auto now = std::chrono::steady_clock::now();
    // The sensor takes a trigger unless it is still exposing the previous one (it reads out
    // while exposing the next); how soon this thread gets to the frame is the host's latency.
    const auto busy = std::chrono::microseconds(settings_.exposure_us);
    if ((last_trigger_ && now - *last_trigger_ < busy) ||
        pending_triggers_.size() >= kMaxPendingTriggers) {
      ++health_.triggers_missed;
      return Status::Ok();
    }
    last_trigger_ = now;
    pending_triggers_.push_back(now);
  }
  wake_.notify_all();
  return Status::Ok();
}

void SimCamera::Run() {
  const auto period =
      std::chrono::nanoseconds(static_cast<std::int64_t>(std::llround(1e9 / settings_.fps)));
  auto next = std::chrono::steady_clock::now();
  std::unique_lock lock(mutex_);
  while (!stop_) {
    if (settings_.trigger != TriggerMode::kFreeRun) {
      wake_.wait(lock, [&] { return stop_ || !pending_triggers_.empty(); });
      if (stop_) break;
    } else {
      next += period;
      if (wake_.wait_until(lock, next, [&] { return stop_; })) break;
    }
    auto exposure_start = next;
    if (settings_.trigger != TriggerMode::kFreeRun) {
      exposure_start = pending_triggers_.front();
      pending_triggers_.pop_front();
    }
    // No frame before its exposure has ended.
    const auto exposed = exposure_start + std::chrono::microseconds(settings_.exposure_us);
    if (wake_.wait_until(lock, exposed, [&] { return stop_; })) break;
    lock.unlock();
    Expose(exposure_start);
    lock.lock();
  }
}

void SimCamera::Expose(std::chrono::steady_clock::time_point exposure_start) {
  const std::int64_t steady_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(exposure_start.time_since_epoch())
          .count();
  const std::int64_t frame_count = take_->manifest().frame_count;
  const std::int64_t index = frames_exposed_ % std::max<std::int64_t>(1, frame_count);
  ++frames_exposed_;
  Result<Frame> frame = cache_.empty()
                            ? take_->Read(source_, FrameIndex(index))
                            : Result<Frame>(cache_[index]);  // a copy: the pixels move on
  Frame out;
  if (frame.ok()) {
    out = std::move(*frame);
  } else {
    out.image = Image(settings_.width_px, settings_.height_px, settings_.pixel_format);
    out.meta.status = FrameStatus::kAborted;
  }
  out.meta.camera_id = id_;
  out.meta.trigger_index = TriggerIndex(0);  // assigned by sync, not by the camera
  out.meta.camera_frame_id = next_block_id_;
  next_block_id_ = next_block_id_ == 65535 ? 1 : static_cast<std::uint16_t>(next_block_id_ + 1);
  out.meta.device_ns =
      DeviceNs(clock_.offset_ns + static_cast<std::int64_t>(
                                      std::llround(steady_ns * (1.0 + clock_.drift_ppm * 1e-6))));
  out.meta.exposure_us = static_cast<std::uint32_t>(settings_.exposure_us);
  out.meta.gain_db = static_cast<float>(settings_.gain_db);
  out.meta.host_ns = HostNow();
  {
    std::lock_guard lock(mutex_);
    if (static_cast<int>(pool_.size()) >= settings_.buffer_count) {
      ++health_.frames_underrun;
      return;
    }
    pool_.push_back(std::move(out));
  }
  frame_ready_.notify_one();
}

Result<std::optional<Frame>> SimCamera::NextFrame(std::chrono::milliseconds timeout) {
  std::unique_lock lock(mutex_);
  if (!frame_ready_.wait_for(lock, timeout, [&] { return !pool_.empty(); }))
    return std::optional<Frame>();
  Frame frame = std::move(pool_.front());
  pool_.pop_front();
  ++health_.frames_delivered;
  if (frame.meta.status != FrameStatus::kOk) ++health_.frames_damaged;
  return std::optional<Frame>(std::move(frame));
}

capture::CameraHealth SimCamera::health() const {
  std::lock_guard lock(mutex_);
  return health_;
}

}  // namespace ensemble::sim
