#include "simulators/trigger_box_sim.h"

#include <fcntl.h>
#include <poll.h>
#include <stdlib.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <sstream>

#include "core/time.h"
#include "sync/trigger_box.h"

namespace ensemble::sim {

Result<std::unique_ptr<TriggerBoxSimulator>> TriggerBoxSimulator::Start(
    TriggerBoxSimOptions options) {
  const int master = ::posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC);
  if (master < 0 || ::grantpt(master) != 0 || ::unlockpt(master) != 0) {
    if (master >= 0) ::close(master);
    return Unavailable(std::string("cannot open a pseudo-terminal: ") + std::strerror(errno));
  }
  std::unique_ptr<TriggerBoxSimulator> sim(new TriggerBoxSimulator());
  sim->options_ = std::move(options);
  sim->master_fd_ = master;
  sim->slave_path_ = ::ptsname(master);
  // Raw on both sides: no echo, no line editing, "\n" stays "\n".
  sim->slave_keepalive_fd_ = ::open(sim->slave_path_.c_str(), O_RDWR | O_NOCTTY | O_CLOEXEC);
  termios tty{};
  if (sim->slave_keepalive_fd_ >= 0 && ::tcgetattr(sim->slave_keepalive_fd_, &tty) == 0) {
    ::cfmakeraw(&tty);
    ::tcsetattr(sim->slave_keepalive_fd_, TCSANOW, &tty);
  }
  sim->thread_ = std::thread([s = sim.get()] { s->Run(); });
  return sim;
}

TriggerBoxSimulator::~TriggerBoxSimulator() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  Unplug();
}

void TriggerBoxSimulator::Unplug() {
  if (slave_keepalive_fd_ >= 0) ::close(slave_keepalive_fd_);
  slave_keepalive_fd_ = -1;
  if (master_fd_ >= 0) ::close(master_fd_);
  master_fd_ = -1;
}

std::string TriggerBoxSimulator::Handle(const std::string& line) {
  std::istringstream in(line);
  std::string command;
  in >> command;
  std::int64_t value = 0;
  if (command == "HELLO")
    return "OK ENSEMBLE-TRIGGER " + std::to_string(sync::kTriggerBoxProtocol) + " " +
           options_.serial;
  if (command == "RATE") {
    if (running_) return "ERR BUSY stop the pulses first";
    if (!(in >> value) || value < 1000 || value > 200'000) return "ERR RANGE rate 1000..200000 mHz";
    if (width_us_ * 2 * value > 1'000'000'000LL) return "ERR RANGE pulse width over half a period";
    rate_mhz_ = value;
    return "OK RATE " + std::to_string(rate_mhz_);
  }
  if (command == "WIDTH") {
    if (!(in >> value) || value < 10 || value > 10'000 || value * 2 * rate_mhz_ > 1'000'000'000LL)
      return "ERR RANGE width 10..10000 us and under half a period";
    width_us_ = value;
    return "OK WIDTH " + std::to_string(width_us_);
  }
  if (command == "START") {
    if (running_) return "ERR BUSY already running";
    running_ = true;
    pulses_ = 0;
    next_pulse_ns_ = MonotonicNowNs() + 1'000'000'000'000LL / rate_mhz_;
    return "OK START";
  }
  if (command == "STOP") {
    running_ = false;
    return "OK STOP " + std::to_string(pulses_.load());
  }
  if (command == "COUNT") {
    const std::int64_t box_us =
        options_.clock_offset_us +
        std::llround(MonotonicNowNs() / 1e3 * (1 + options_.clock_drift_ppm * 1e-6));
    return "OK COUNT " + std::to_string(pulses_.load()) + " " + std::to_string(box_us);
  }
  return "ERR UNKNOWN '" + command + "'";
}

void TriggerBoxSimulator::Run() {
  std::string pending;
  char buffer[256];
  auto write_line = [&](const std::string& line) {
    const std::string out = line + "\n";
    if (master_fd_ >= 0) (void)!::write(master_fd_, out.data(), out.size());
  };
  while (!stop_) {
    int timeout_ms = 20;
    if (running_) {
      timeout_ms = static_cast<int>(
          std::clamp<std::int64_t>((next_pulse_ns_ - MonotonicNowNs()) / 1'000'000, 0, 20));
    }
    pollfd fds{master_fd_, POLLIN, 0};
    const int ready = ::poll(&fds, 1, timeout_ms);
    if (ready > 0 && (fds.revents & POLLIN)) {
      const ssize_t n = ::read(master_fd_, buffer, sizeof buffer);
      if (n > 0) pending.append(buffer, static_cast<std::size_t>(n));
      for (std::size_t end; (end = pending.find('\n')) != std::string::npos;) {
        std::string line = pending.substr(0, end);
        pending.erase(0, end + 1);
        if (!line.empty() && line.back() == '\r') line.pop_back();
        if (!line.empty()) write_line(Handle(line));
      }
    }
    if (running_ && MonotonicNowNs() >= next_pulse_ns_) {
      const std::int64_t pulse = pulses_.load();
      if (options_.on_pulse) options_.on_pulse(pulse);
      const std::int64_t box_us =
          options_.clock_offset_us +
          std::llround(next_pulse_ns_ / 1e3 * (1 + options_.clock_drift_ppm * 1e-6));
      write_line("P " + std::to_string(pulse) + " " + std::to_string(box_us));
      pulses_ = pulse + 1;
      next_pulse_ns_ += 1'000'000'000'000LL / rate_mhz_;
    }
  }
}

}  // namespace ensemble::sim
