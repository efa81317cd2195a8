#include "sync/trigger_box.h"

#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <sstream>

namespace ensemble::sync {

namespace {
constexpr auto kReplyTimeout = std::chrono::milliseconds(1000);
}  // namespace

Result<std::unique_ptr<TriggerBox>> TriggerBox::Open(const std::string& device_path) {
  const int fd = ::open(device_path.c_str(), O_RDWR | O_NOCTTY | O_CLOEXEC);
  if (fd < 0) {
    return Unavailable("cannot open the trigger box at " + device_path + ": " +
                       std::strerror(errno) +
                       " (is it plugged in? `ensemble cameras list` shows USB devices)");
  }
  termios tty{};
  if (::tcgetattr(fd, &tty) == 0) {
    ::cfmakeraw(&tty);
    ::cfsetispeed(&tty, B115200);
    ::cfsetospeed(&tty, B115200);
    ::tcsetattr(fd, TCSANOW, &tty);
  }
  std::unique_ptr<TriggerBox> box(new TriggerBox());
  box->path_ = device_path;
  box->fd_ = fd;
  if (::pipe(box->wake_fd_) != 0) return Internal("pipe: " + std::string(std::strerror(errno)));
  box->reader_ = std::thread([b = box.get()] { b->ReadLoop(); });
  ENSEMBLE_ASSIGN_OR_RETURN(const std::string hello, box->Command("HELLO"));
  std::istringstream in(hello);
  std::string name;
  int protocol = 0;
  in >> name >> protocol >> box->serial_;
  if (name != "ENSEMBLE-TRIGGER" || protocol != kTriggerBoxProtocol) {
    return FailedPrecondition(device_path + " answered '" + hello +
                              "', not an Ensemble trigger box of protocol " +
                              std::to_string(kTriggerBoxProtocol));
  }
  return box;
}

TriggerBox::~TriggerBox() {
  if (wake_fd_[1] >= 0) ::close(wake_fd_[1]);
  if (reader_.joinable()) reader_.join();
  if (wake_fd_[0] >= 0) ::close(wake_fd_[0]);
  if (fd_ >= 0) ::close(fd_);
}

void TriggerBox::ReadLoop() {
  std::string pending;
  char buffer[512];
  while (true) {
    pollfd fds[2] = {{fd_, POLLIN, 0}, {wake_fd_[0], POLLIN, 0}};
    if (::poll(fds, 2, -1) < 0 && errno != EINTR) break;
    if (fds[1].revents != 0) return;  // closing
    if (fds[0].revents & (POLLERR | POLLHUP)) break;
    if (!(fds[0].revents & POLLIN)) continue;
    const ssize_t n = ::read(fd_, buffer, sizeof buffer);
    if (n <= 0) {
      if (n < 0 && (errno == EAGAIN || errno == EINTR)) continue;
      break;
    }
    const HostNs received = HostNow();
    pending.append(buffer, static_cast<std::size_t>(n));
    for (std::size_t end; (end = pending.find('\n')) != std::string::npos;) {
      std::string line = pending.substr(0, end);
      pending.erase(0, end + 1);
      if (!line.empty() && line.back() == '\r') line.pop_back();
      std::lock_guard lock(mutex_);
      if (line.rfind("P ", 0) == 0) {
        std::istringstream in(line.substr(2));
        std::int64_t pulse = -1, box_us = -1;
        if (in >> pulse >> box_us && pulse >= 0) {
          pulses_ = pulse + 1;
          last_pulse_ = pulse;
          last_pulse_box_us_ = box_us;
          box_clock_.Add(DeviceNs(box_us * kNsPerUs), received);
        }
      } else {
        replies_.push_back(std::move(line));
        reply_ready_.notify_all();
      }
    }
  }
  std::lock_guard lock(mutex_);
  reader_failed_ = true;  // unplugged
  reply_ready_.notify_all();
}

Result<std::string> TriggerBox::Command(const std::string& line) {
  std::unique_lock lock(mutex_);
  replies_.clear();
  const std::string out = line + "\n";
  if (::write(fd_, out.data(), out.size()) != static_cast<ssize_t>(out.size()))
    return Unavailable("trigger box at " + path_ + ": write failed: " + std::strerror(errno));
  if (!reply_ready_.wait_for(lock, kReplyTimeout,
                             [&] { return !replies_.empty() || reader_failed_; })) {
    return Unavailable("trigger box at " + path_ + " did not answer '" + line + "' within 1 s");
  }
  if (replies_.empty()) return Unavailable("trigger box at " + path_ + " is gone (unplugged?)");
  std::string reply = std::move(replies_.front());
  replies_.pop_front();
  if (reply.rfind("OK ", 0) == 0) return reply.substr(3);
  if (reply.rfind("ERR ", 0) == 0) {
    const std::string why = reply.substr(4);
    const StatusCode code =
        why.rfind("BUSY", 0) == 0 ? StatusCode::kFailedPrecondition : StatusCode::kInvalidArgument;
    return Status(code, "trigger box refused '" + line + "': " + why);
  }
  return Internal("trigger box at " + path_ + " answered '" + line + "' with '" + reply + "'");
}

Status TriggerBox::SetRate(double fps) {
  if (!(fps >= 1 && fps <= 200)) return InvalidArgument("trigger rate must be 1..200 Hz");
  ENSEMBLE_RETURN_IF_ERROR(Command("RATE " + std::to_string(std::llround(fps * 1000))).status());
  std::lock_guard lock(mutex_);
  period_us_ = 1e6 / fps;
  return Status::Ok();
}

Status TriggerBox::SetPulseWidth(int width_us) {
  return Command("WIDTH " + std::to_string(width_us)).status();
}

Status TriggerBox::Start() {
  {
    std::lock_guard lock(mutex_);
    pulses_ = 0;
    last_pulse_.reset();
    box_clock_ = ClockModel();
  }
  return Command("START").status();
}

Result<std::int64_t> TriggerBox::Stop() {
  ENSEMBLE_ASSIGN_OR_RETURN(const std::string reply, Command("STOP"));
  std::istringstream in(reply);
  std::string word;
  std::int64_t pulses = -1;
  if (!(in >> word >> pulses) || word != "STOP" || pulses < 0)
    return Internal("trigger box: unexpected reply 'OK " + reply + "' to STOP");
  return pulses;
}

Result<std::int64_t> TriggerBox::Count() {
  ENSEMBLE_ASSIGN_OR_RETURN(const std::string reply, Command("COUNT"));
  std::istringstream in(reply);
  std::string word;
  std::int64_t pulses = -1;
  if (!(in >> word >> pulses) || word != "COUNT" || pulses < 0)
    return Internal("trigger box: unexpected reply 'OK " + reply + "' to COUNT");
  return pulses;
}

std::int64_t TriggerBox::pulses_reported() const {
  std::lock_guard lock(mutex_);
  return pulses_;
}

std::optional<HostNs> TriggerBox::HostTimeOfPulse(std::int64_t n) const {
  std::lock_guard lock(mutex_);
  if (!box_clock_.ready() || !last_pulse_) return std::nullopt;
  const double box_us = *last_pulse_box_us_ + (n - *last_pulse_) * period_us_;
  return box_clock_.HostFromDevice(DeviceNs(std::llround(box_us * kNsPerUs)));
}

}  // namespace ensemble::sync
