// The studio's hardware trigger: a small box on USB (a CDC-ACM serial port, /dev/ttyACM*) that
// drives every camera's trigger line with one pulse per frame, and reports each pulse so that
// the host knows when every trigger fired on the box's clock.
//
// Protocol, version 1: ASCII lines ending in "\n", 115200 8N1; every command gets one reply.
//   HELLO          → OK ENSEMBLE-TRIGGER <protocol> <serial>
//   RATE <mHz>     → OK RATE <mHz>        pulse rate, 1000..200000 (1–200 Hz); only while stopped
//   WIDTH <us>     → OK WIDTH <us>        pulse width, 10..10000 µs and under half a period
//   START          → OK START             pulses from one period on; the counter restarts at 0
//   STOP           → OK STOP <pulses>     pulses fired since START
//   COUNT          → OK COUNT <pulses> <box_us>
//   anything else  → ERR <CODE> <text>    codes: UNKNOWN (command), RANGE (value), BUSY (running)
// While running, the box also sends, unasked, one line per pulse: P <n> <box_us> (pulse n,
// counted from 0, at the box's free-running microsecond clock).
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "core/status.h"
#include "core/time.h"
#include "sync/clock_model.h"

namespace ensemble::sync {

constexpr int kTriggerBoxProtocol = 1;

class TriggerBox {
 public:
  // Opens the box's serial port (raw, 115200 8N1) and checks that a version-1 box answers.
  static Result<std::unique_ptr<TriggerBox>> Open(const std::string& device_path);
  ~TriggerBox();

  const std::string& serial() const { return serial_; }
  Status SetRate(double fps);
  Status SetPulseWidth(int width_us);
  Status Start();
  Result<std::int64_t> Stop();  // pulses fired
  Result<std::int64_t> Count();

  // Pulses the box has reported since START.
  std::int64_t pulses_reported() const;
  // When pulse `n` fired on the host clock, through the box clock model (from its reports);
  // nullopt until enough pulses were reported.
  std::optional<HostNs> HostTimeOfPulse(std::int64_t n) const;

 private:
  TriggerBox() = default;
  Result<std::string> Command(const std::string& line);
  void ReadLoop();

  std::string path_, serial_;
  int fd_ = -1;
  int wake_fd_[2] = {-1, -1};  // closes the reader
  std::thread reader_;
  mutable std::mutex mutex_;
  std::condition_variable reply_ready_;
  std::deque<std::string> replies_;
  bool reader_failed_ = false;
  std::int64_t pulses_ = 0;
  std::optional<std::int64_t> last_pulse_, last_pulse_box_us_;
  double period_us_ = 40'000;
  ClockModel box_clock_;  // box µs (as ns) → host
};

}  // namespace ensemble::sync
