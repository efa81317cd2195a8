#include "sync/clock_model.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace ensemble::sync {

Status ClockModelOptions::Validate() const {
  if (window < 2 || min_samples < 2 || min_samples > window) {
    return InvalidArgument("clock model: need 2 <= min_samples <= window");
  }
  if (!(envelope_quantile > 0 && envelope_quantile <= 1)) {
    return InvalidArgument("clock model: envelope_quantile must be in (0, 1]");
  }
  if (!(max_drift_ppm > 0 && max_drift_ppm < 1e5)) {
    return InvalidArgument("clock model: max_drift_ppm must be in (0, 100000)");
  }
  return Status::Ok();
}

ClockModel::ClockModel(ClockModelOptions options) : options_(options) {
  ENSEMBLE_CHECK(options_.Validate().ok(), options_.Validate().message());
}

void ClockModel::Add(DeviceNs device, HostNs host) {
  samples_.push_back({device.ns(), host.ns()});
  if (static_cast<int>(samples_.size()) > options_.window) samples_.pop_front();
  if (ready()) Refit();
}

void ClockModel::Refit() {
  // Relative times keep the doubles exact (absolute nanoseconds exceed a double's 53 bits).
  device_ref_ = samples_.back().device_ns;
  host_ref_ = samples_.back().host_ns;
  const std::size_t n = samples_.size();
  std::vector<double> x(n), y(n);
  for (std::size_t i = 0; i < n; ++i) {
    x[i] = static_cast<double>(samples_[i].device_ns - device_ref_);
    y[i] = static_cast<double>(samples_[i].host_ns - host_ref_);
  }
  std::vector<char> use(n, 1);
  std::vector<double> residual(n);
  for (int pass = 0; pass < 3; ++pass) {
    double sw = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (!use[i]) continue;
      sw += 1;
      sx += x[i];
      sy += y[i];
      sxx += x[i] * x[i];
      sxy += x[i] * y[i];
    }
    const double denom = sw * sxx - sx * sx;
    rate_ = std::abs(denom) > 1e-9 * sw * sxx ? (sw * sxy - sx * sy) / denom : 1.0;
    const double max_drift = options_.max_drift_ppm * 1e-6;
    rate_ = std::clamp(rate_, 1.0 - max_drift, 1.0 + max_drift);
    intercept_ns_ = (sy - rate_ * sx) / sw;
    for (std::size_t i = 0; i < n; ++i) residual[i] = y[i] - (intercept_ns_ + rate_ * x[i]);
    // Keep the lowest-latency quantile for the next pass.
    std::vector<double> sorted = residual;
    const std::size_t k =
        std::max<std::size_t>(2, static_cast<std::size_t>(options_.envelope_quantile * n));
    std::nth_element(sorted.begin(), sorted.begin() + (k - 1), sorted.end());
    const double threshold = sorted[k - 1];
    for (std::size_t i = 0; i < n; ++i) use[i] = residual[i] <= threshold;
  }
  double sum2 = 0;
  int count = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (!use[i]) continue;
    sum2 += residual[i] * residual[i];
    ++count;
  }
  envelope_rms_ns_ = count > 0 ? std::sqrt(sum2 / count) : 0;
}

HostNs ClockModel::HostFromDevice(DeviceNs device) const {
  ENSEMBLE_CHECK(ready(), "clock model used before it has samples");
  const double dx = static_cast<double>(device.ns() - device_ref_);
  return HostNs(host_ref_ + static_cast<std::int64_t>(std::llround(intercept_ns_ + rate_ * dx)));
}

}  // namespace ensemble::sync
