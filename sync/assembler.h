// Frame-set assembly: frames of every camera, grouped by trigger index, emitted in trigger order
// either complete or explicitly incomplete with the missing cameras named — never with a frame
// of another trigger.
//
// A set is emitted as soon as every camera's frame is in (and all older sets are out), or when
// its deadline passes: `deadline_ns` after its trigger's expected arrival, which is learnt from
// the arrivals (the median of arrival − trigger × period over recent frames, so a frame with a
// wrong trigger index cannot move any set's deadline). Damaged frames (status not
// ok) count as missing. Frames that arrive for a set already emitted are late: counted, dropped.
// Members are cross-checked by time: a frame whose timestamp lies more than half a period from
// its trigger's expected time (learnt like the deadline, from the timestamps) is foreign (a
// mislabelled trigger) and is dropped, and a set counts as complete only with a consistent frame
// from every camera.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <vector>

#include "core/frame.h"
#include "core/status.h"

namespace ensemble::sync {

struct AssemblerOptions {
  std::vector<CameraId> cameras;          // every camera a complete set must have
  std::int64_t period_ns = 40'000'000;    // 25 Hz
  std::int64_t deadline_ns = 40'000'000;  // after the trigger's expected arrival
  std::size_t max_pending_sets = 64;      // older sets are forced out beyond this

  Status Validate() const;
};

struct FrameSet {
  FrameSetMeta meta;
  std::vector<Frame> frames;  // in the order of AssemblerOptions::cameras, present ones only
  HostNs emitted_host_ns;
  HostNs last_member_host_ns;  // arrival of its last frame (for assembly latency)
};

struct AssemblerStats {
  std::int64_t complete_sets = 0;
  std::int64_t incomplete_sets = 0;
  std::int64_t damaged_frames = 0;    // arrived with a status other than ok
  std::int64_t late_frames = 0;       // for a set already emitted
  std::int64_t foreign_frames = 0;    // timestamp inconsistent with the set's trigger
  std::int64_t duplicate_frames = 0;  // a second frame of one camera for one trigger
  std::int64_t unknown_camera_frames = 0;
  std::map<CameraId, std::int64_t> missing_per_camera;
};

class FrameSetAssembler {
 public:
  // `time_of(frame)`: the frame's time on one common clock (host ns), for the cross-check; by
  // default its exposure_host_ns (the camera's clock model), else its host arrival time.
  using TimeFn = std::function<std::int64_t(const Frame&)>;
  using EmitFn = std::function<void(FrameSet&&)>;

  FrameSetAssembler(AssemblerOptions options, EmitFn emit, TimeFn time_of = nullptr);

  // A frame whose meta.trigger_index is assigned. `now` is the host time of arrival.
  void Add(Frame frame, HostNs now);
  // Emits every set whose deadline has passed by `now`.
  void Poll(HostNs now);
  // Emits everything still pending (end of a take).
  void Flush(HostNs now);

  const AssemblerStats& stats() const { return stats_; }
  std::size_t pending_sets() const { return pending_.size(); }

 private:
  struct Pending {
    // Every ok frame that claims this trigger, per camera: a mislabelled frame and the right one
    // may both arrive; the cross-check picks.
    std::map<CameraId, std::vector<Frame>> candidates;
    HostNs last_arrival;
  };
  // Per camera, the candidate nearest its trigger's expected time, if within half a period (-1:
  // none). Returns how many cameras have one.
  std::size_t Resolve(std::int64_t trigger, const Pending& pending,
                      std::map<CameraId, int>* chosen) const;
  std::int64_t DeadlineOf(std::int64_t trigger) const;
  void EmitUpTo(std::int64_t trigger, HostNs now);  // emits every pending set <= trigger
  void EmitOne(std::int64_t trigger, Pending&& pending, HostNs now);
  bool IsComplete(std::int64_t trigger, const Pending& pending) const;

  AssemblerOptions options_;
  EmitFn emit_;
  TimeFn time_of_;
  std::map<std::int64_t, Pending> pending_;
  std::int64_t last_emitted_ = -1;
  // Medians over recent frames of arrival − trigger × period and of time_of − trigger × period:
  // when trigger 0 was (or would have been) expected to arrive, and to be timestamped.
  std::deque<std::int64_t> recent_arrival_phase_ns_, recent_time_phase_ns_;
  std::int64_t arrival_phase_ns_ = 0, time_phase_ns_ = 0;
  AssemblerStats stats_;
};

}  // namespace ensemble::sync
