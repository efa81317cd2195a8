// A simulated Ensemble trigger box (protocol: sync/trigger_box.h) behind a pseudo-terminal: the
// host driver opens device_path() as it opens /dev/ttyACM0. Its pulses keep the box's own
// clock (a microsecond counter with an offset and a drift against the host) and, through
// `on_pulse`, fire the simulated cameras' trigger lines.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "core/status.h"

namespace ensemble::sim {

struct TriggerBoxSimOptions {
  std::string serial = "SIM0001";
  std::int64_t clock_offset_us = 5'000'000;  // box time at host monotonic time 0
  double clock_drift_ppm = -20.0;
  std::function<void(std::int64_t pulse)> on_pulse;  // on the simulator's thread, at each pulse
};

class TriggerBoxSimulator {
 public:
  static Result<std::unique_ptr<TriggerBoxSimulator>> Start(TriggerBoxSimOptions options = {});
  ~TriggerBoxSimulator();

  const std::string& device_path() const { return slave_path_; }
  std::int64_t pulses() const { return pulses_.load(); }
  // Unplugs the box: the port hangs up (the host sees the device gone).
  void Unplug();

 private:
  TriggerBoxSimulator() = default;
  void Run();
  std::string Handle(const std::string& command);

  TriggerBoxSimOptions options_;
  int master_fd_ = -1;
  int slave_keepalive_fd_ = -1;  // keeps the pty open between host sessions
  std::string slave_path_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  std::atomic<std::int64_t> pulses_{0};
  // Box state, on its thread.
  bool running_ = false;
  std::int64_t rate_mhz_ = 25'000, width_us_ = 1000;
  std::int64_t next_pulse_ns_ = 0;  // host monotonic
};

}  // namespace ensemble::sim
