// A userspace stand-in for a V4L2 capture device behind the V4l2Io seam, behaving as the kernel
// API does for a UVC camera: format negotiation that adjusts what it cannot do, frame intervals,
// exposure controls, REQBUFS / QUERYBUF / mmap / QBUF / DQBUF / STREAMON / STREAMOFF, EAGAIN on
// a non-blocking DQBUF with nothing done, frames dropped (sequence skips) when no buffer is
// queued, and ENODEV on every call once unplugged.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "capture/v4l2_io.h"

namespace ensemble::testing {

class FakeV4l2Device final : public capture::V4l2Io {
 public:
  struct Mode {
    std::uint32_t width, height;
  };
  explicit FakeV4l2Device(std::string path = "/dev/video-fake",
                          std::vector<Mode> modes = {{640, 480}, {320, 240}},
                          double max_fps = 30.0);
  ~FakeV4l2Device() override;

  void Unplug();  // every call fails with ENODEV; open fails with ENOENT
  void Replug();
  std::int64_t frames_produced() const;

  int Open(const char* path, int flags) override;
  int Close(int fd) override;
  int Ioctl(int fd, unsigned long request, void* arg) override;
  void* Mmap(std::size_t length, int fd, off_t offset) override;
  int Munmap(void* address, std::size_t length) override;
  int Poll(pollfd* fds, nfds_t count, int timeout_ms) override;

 private:
  void Produce();
  int Fail(int error) {
    errno = error;
    return -1;
  }

  const std::string path_;
  const std::vector<Mode> modes_;
  const double max_fps_;
  mutable std::mutex mutex_;
  std::condition_variable done_ready_;
  bool plugged_ = true, stop_ = false, streaming_ = false;
  int open_fd_ = -1;
  std::uint32_t width_ = 640, height_ = 480, fourcc_ = 0;
  double fps_ = 30.0;
  int exposure_100us_ = 100;
  struct Buffer {
    std::vector<std::uint8_t> memory;
    bool queued = false, done = false;
    std::uint32_t sequence = 0, bytesused = 0;
    std::int64_t timestamp_ns = 0;
  };
  std::vector<Buffer> buffers_;
  std::deque<std::uint32_t> queued_, done_;
  std::uint32_t sequence_ = 0;
  std::int64_t frames_produced_ = 0;
  std::thread producer_;
};

}  // namespace ensemble::testing
