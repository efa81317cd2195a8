// The thin seam between the V4L2 backend and the kernel: the handful of calls a V4L2 mmap
// streaming client makes. The real one goes through libv4l2 (which also converts formats for
// cameras that need it); tests substitute a userspace fake that behaves like the kernel API
// (tests/capture/fake_v4l2.h). Each call returns what the system call does: -1 and errno set
// on failure.
#pragma once

#include <poll.h>
#include <sys/types.h>

#include <memory>

namespace ensemble::capture {

class V4l2Io {
 public:
  virtual ~V4l2Io() = default;
  virtual int Open(const char* path, int flags) = 0;
  virtual int Close(int fd) = 0;
  virtual int Ioctl(int fd, unsigned long request, void* arg) = 0;
  virtual void* Mmap(std::size_t length, int fd, off_t offset) = 0;  // MAP_FAILED on failure
  virtual int Munmap(void* address, std::size_t length) = 0;
  virtual int Poll(pollfd* fds, nfds_t count, int timeout_ms) = 0;
};

// The kernel, through libv4l2.
std::shared_ptr<V4l2Io> SystemV4l2Io();

}  // namespace ensemble::capture
