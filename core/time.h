// Time values: int64 nanoseconds, each tagged with the clock it was read from, so a device
// timestamp can never be subtracted from a host timestamp without an explicit clock model.
#pragma once

#include <chrono>
#include <compare>
#include <cstdint>

namespace ensemble {

// A point in time in nanoseconds on the clock named by Clock.
template <typename Clock>
class Timestamp {
 public:
  constexpr Timestamp() = default;
  constexpr explicit Timestamp(std::int64_t ns) : ns_(ns) {}

  constexpr std::int64_t ns() const { return ns_; }
  constexpr double seconds() const { return static_cast<double>(ns_) * 1e-9; }

  // Durations are plain nanosecond counts: both operands are on the same clock.
  friend constexpr std::int64_t operator-(Timestamp a, Timestamp b) { return a.ns_ - b.ns_; }
  friend constexpr Timestamp operator+(Timestamp t, std::int64_t delta_ns) {
    return Timestamp(t.ns_ + delta_ns);
  }
  friend constexpr auto operator<=>(const Timestamp&, const Timestamp&) = default;

 private:
  std::int64_t ns_ = 0;
};

struct DeviceClock {};  // a camera's own clock (PTP time on PTP cameras)
struct HostClock {};    // this host's CLOCK_REALTIME (what the network and logs use)

using DeviceNs = Timestamp<DeviceClock>;
using HostNs = Timestamp<HostClock>;

// The host clock now.
inline HostNs HostNow() {
  return HostNs(std::chrono::duration_cast<std::chrono::nanoseconds>(
                    std::chrono::system_clock::now().time_since_epoch())
                    .count());
}

// The monotonic clock now, in nanoseconds: for measuring durations, never stored in a take.
inline std::int64_t MonotonicNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

constexpr std::int64_t kNsPerUs = 1'000;
constexpr std::int64_t kNsPerMs = 1'000'000;
constexpr std::int64_t kNsPerSecond = 1'000'000'000;

}  // namespace ensemble
