#include "sync/trigger_index.h"

#include <cmath>

namespace ensemble::sync {

TriggerIndexer::TriggerIndexer(TriggerIndexOptions options)
    : options_(options), ids_(options.frame_id_bits, options.frame_id_zero_is_invalid) {
  ENSEMBLE_CHECK(options_.period_ns > 0, "trigger period must be positive");
}

HostNs SharedEpoch::Fix(HostNs exposure) {
  std::lock_guard lock(mutex_);
  if (!fixed_) {
    const std::int64_t periods =
        std::llround(static_cast<double>(exposure - nominal_) / period_ns_);
    fixed_ = HostNs(exposure.ns() - periods * period_ns_);
  }
  return *fixed_;
}

std::int64_t TriggerIndexer::IndexFromTime(const FrameMeta& meta) const {
  // Exposure start on the host clock: from the clock model, else arrival minus the latency.
  const std::int64_t exposure_host_ns =
      clock_.HostFromDevice(meta.device_ns).ns() - options_.nominal_latency_ns;
  const HostNs epoch = options_.shared_epoch ? options_.shared_epoch->Fix(HostNs(exposure_host_ns))
                                             : options_.studio_epoch;
  const double periods =
      static_cast<double>(exposure_host_ns - epoch.ns()) / static_cast<double>(options_.period_ns);
  return static_cast<std::int64_t>(std::llround(periods));
}

std::optional<TriggerIndex> TriggerIndexer::Assign(const FrameMeta& meta) {
  std::optional<std::int64_t> expected_advance;
  if (last_device_ns_) {
    expected_advance = static_cast<std::int64_t>(std::llround(
        static_cast<double>(meta.device_ns.ns() - *last_device_ns_) / options_.period_ns));
  }
  const auto id = ids_.Push(meta.camera_frame_id, expected_advance);
  if (!id) return std::nullopt;
  last_device_ns_ = meta.device_ns.ns();
  if (!clock_.ready()) {
    // Warm-up: a camera's first frames only train its clock model; arrival times alone are too
    // jittery (a busy host) to place frames on the studio's time line.
    clock_.Add(meta.device_ns, meta.host_ns);
    return std::nullopt;
  }
  const std::int64_t from_time = IndexFromTime(meta);
  // A disagreement means frames were lost without a trace in the ids (or a restart).
  if (!base_ || id->restarted || *base_ + id->count != from_time) {
    if (base_) ++rebases_;
    base_ = from_time - id->count;
  }
  clock_.Add(meta.device_ns, meta.host_ns);
  return TriggerIndex(*base_ + id->count);
}

}  // namespace ensemble::sync
