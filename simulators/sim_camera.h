// A simulated camera behind capture's Camera interface: it plays one camera of a rendered take
// (`ensemble sim render`) live, at the configured rate or on software triggers, with the
// behaviour of a real device: a bounded pool that counts underruns, 16-bit GigE Vision block ids
// that wrap (starting where Aravis' fake camera does), and its own clock with an offset and a
// drift against the host.
#pragma once

#include <chrono>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "capture/camera.h"
#include "core/take.h"

namespace ensemble::sim {

struct SimCameraClock {
  std::int64_t offset_ns = 12'345'678'901;  // device time at host monotonic time 0
  double drift_ppm = 30.0;                  // the device clock runs this much fast
};

class SimCamera final : public capture::Camera {
 public:
  // Plays camera `source` of `take`; presents itself as `id`.
  static Result<std::unique_ptr<SimCamera>> Open(std::shared_ptr<const TakeReader> take,
                                                 CameraId source, CameraId id,
                                                 SimCameraClock clock = {});
  ~SimCamera() override;

  CameraId id() const override { return id_; }
  std::string description() const override;
  Status Configure(const capture::CameraSettings& settings) override;
  Status Start() override;
  Status Stop() override;
  bool running() const override;
  Result<std::optional<Frame>> NextFrame(std::chrono::milliseconds timeout) override;
  Status SoftwareTrigger() override;
  // A pulse on the camera's trigger input (TriggerMode::kHardware): from a trigger box. A
  // pulse (or software trigger) within the previous one's exposure is missed and counted; a
  // busy host delays the frames, as it would a real camera's.
  void TriggerLine();
  capture::CameraHealth health() const override;

 private:
  SimCamera() = default;
  void Run();
  Status Trigger(TriggerMode source);
  // One frame into the pool (called by the thread, lock not held). The exposure's timestamp is
  // when the sensor started it: a triggered sensor at the trigger, a free-running one at its
  // scheduled time, never when this thread happens to wake (on a loaded host that can be more
  // than half a period later, and the frame would be numbered as the next trigger's).
  void Expose(std::chrono::steady_clock::time_point exposure_start);

  std::shared_ptr<const TakeReader> take_;
  CameraId source_, id_;
  SimCameraClock clock_;
  capture::CameraSettings settings_;

  mutable std::mutex mutex_;
  std::condition_variable frame_ready_, wake_;
  std::deque<Frame> pool_;
  bool running_ = false, stop_ = false;
  static constexpr std::size_t kMaxPendingTriggers = 64;  // triggers not yet turned into frames
  std::deque<std::chrono::steady_clock::time_point> pending_triggers_;
  std::optional<std::chrono::steady_clock::time_point> last_trigger_;
  capture::CameraHealth health_;
  std::thread thread_;
  // The take's frames of this camera, read once at Start() when they fit kCacheBytes: a sensor
  // exposes without reading a disk, and 16 cameras re-reading UXGA frames at 25 Hz kept a
  // 2-core host from serving its triggers.
  static constexpr std::size_t kCacheBytes = std::size_t{64} << 20;
  std::vector<Frame> cache_;
  std::int64_t frames_exposed_ = 0;
  std::uint16_t next_block_id_ = 65401;
};

}  // namespace ensemble::sim
