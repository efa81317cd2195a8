// Assigns the studio-wide trigger index to each camera's frames: the unwrapped frame counter
// counts frames, and the clock model places the first one (and any after a restart or a lost
// stretch) on the studio's time line, so every camera numbers the same exposure alike.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>

#include "core/frame.h"
#include "sync/clock_model.h"
#include "sync/frame_id.h"

namespace ensemble::sync {

// Trigger 0 as the cameras' clock models see it: fixed on the phase of the first exposure
// numbered (by any camera), so that cameras of a common phase sit half a period from the rounding
// boundaries. A clock model puts an exposure at its reception with the smallest latency seen, up
// to half a period after a trigger of ours (a UXGA frame over GigE, or a busy host), and free-run
// or hardware-triggered cameras have a phase of their own. Shared by the cameras' indexers;
// thread-safe.
class SharedEpoch {
 public:
  SharedEpoch(HostNs nominal, std::int64_t period_ns) : nominal_(nominal), period_ns_(period_ns) {}
  // The epoch: the first call moves `nominal` by under half a period onto `exposure`'s phase.
  HostNs Fix(HostNs exposure);

 private:
  std::mutex mutex_;
  HostNs nominal_;
  std::int64_t period_ns_;
  std::optional<HostNs> fixed_;
};

struct TriggerIndexOptions {
  HostNs studio_epoch;  // trigger 0's exposure, on the host clock
  // Where set, the epoch comes from here instead (studio_epoch is ignored).
  std::shared_ptr<SharedEpoch> shared_epoch;
  std::int64_t period_ns = 40'000'000;  // 25 Hz
  int frame_id_bits = 16;               // GigE Vision 1.x block ids
  bool frame_id_zero_is_invalid = true;
  // Host-clock time from exposure start to the end of reception at the smallest latency.
  std::int64_t nominal_latency_ns = 0;
};

class TriggerIndexer {
 public:
  explicit TriggerIndexer(TriggerIndexOptions options);

  // The trigger index of `meta` (device_ns, host_ns, camera_frame_id read), or nullopt for a
  // duplicate or reordered frame, and for the camera's first frames (ClockModelOptions::
  // min_samples), which only train its clock model. Also feeds the clock model.
  std::optional<TriggerIndex> Assign(const FrameMeta& meta);

  const ClockModel& clock() const { return clock_; }
  std::int64_t rebases() const { return rebases_; }  // times the counter and the clock disagreed

 private:
  std::int64_t IndexFromTime(const FrameMeta& meta) const;

  TriggerIndexOptions options_;
  FrameIdUnwrapper ids_;
  ClockModel clock_;
  std::optional<std::int64_t> base_;  // trigger index = base + unwrapped count
  std::optional<std::int64_t> last_device_ns_;
  std::int64_t rebases_ = 0;
};

}  // namespace ensemble::sync
