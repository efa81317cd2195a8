// Maps one camera's device clock onto the host clock, estimated online from the frames it
// receives: host ≈ host_ref + (1 + drift) · (device − device_ref) + offset.
//
// Reception adds a latency that is never negative and sometimes large (a busy host, a resent
// packet), so the model follows the lower envelope of (device, host) pairs: a least-squares line,
// refitted through the samples whose latency is within the lowest quantile, its slope bounded by
// what clocks can drift. Its value is the host time at which the frame would arrive with the
// smallest latency seen.
#pragma once

#include <cstdint>
#include <deque>

#include "core/status.h"
#include "core/time.h"

namespace ensemble::sync {

struct ClockModelOptions {
  int window = 500;                 // samples kept (20 s at 25 Hz)
  double envelope_quantile = 0.25;  // the fraction of lowest-latency samples the line follows
  int min_samples = 8;
  // The most a device clock's rate can differ from the host's: crystals keep ±100 ppm, and NTP
  // slews the host clock by at most 500 ppm. A steeper line through a few samples is latency
  // jitter (fitted through 8 warm-up frames it once claimed -10 %, and put exposures 29 ms off).
  double max_drift_ppm = 1000;

  Status Validate() const;
};

class ClockModel {
 public:
  explicit ClockModel(ClockModelOptions options = {});

  void Add(DeviceNs device, HostNs host);
  bool ready() const { return static_cast<int>(samples_.size()) >= options_.min_samples; }
  int sample_count() const { return static_cast<int>(samples_.size()); }

  // The host time of a device time. Requires ready().
  HostNs HostFromDevice(DeviceNs device) const;
  // Device clock rate error against the host clock, parts per million.
  double drift_ppm() const { return (rate_ - 1.0) * 1e6; }
  // RMS distance of the envelope samples from the line: how well the model fits (ns).
  double envelope_rms_ns() const { return envelope_rms_ns_; }

 private:
  void Refit();

  struct Sample {
    std::int64_t device_ns;
    std::int64_t host_ns;
  };
  ClockModelOptions options_;
  std::deque<Sample> samples_;
  std::int64_t device_ref_ = 0, host_ref_ = 0;
  double intercept_ns_ = 0, rate_ = 1.0, envelope_rms_ns_ = 0;
};

}  // namespace ensemble::sync
