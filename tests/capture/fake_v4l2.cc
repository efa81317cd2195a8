#include "tests/capture/fake_v4l2.h"

#include <linux/videodev2.h>
#include <sys/mman.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>

namespace ensemble::testing {

namespace {
constexpr std::uint32_t kFormats[] = {V4L2_PIX_FMT_GREY, V4L2_PIX_FMT_SGRBG8};
constexpr std::uint32_t kBufferStride = 1u << 22;  // mmap offsets: index × 4 MB
}  // namespace

FakeV4l2Device::FakeV4l2Device(std::string path, std::vector<Mode> modes, double max_fps)
    : path_(std::move(path)), modes_(std::move(modes)), max_fps_(max_fps), fourcc_(kFormats[0]) {
  producer_ = std::thread([this] { Produce(); });
}

FakeV4l2Device::~FakeV4l2Device() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  done_ready_.notify_all();
  producer_.join();
}

void FakeV4l2Device::Unplug() {
  std::lock_guard lock(mutex_);
  plugged_ = false;
  streaming_ = false;
  done_ready_.notify_all();
}

void FakeV4l2Device::Replug() {
  std::lock_guard lock(mutex_);
  plugged_ = true;
  open_fd_ = -1;  // the old file handle is dead; the device comes back fresh
  buffers_.clear();
  queued_.clear();
  done_.clear();
}

std::int64_t FakeV4l2Device::frames_produced() const {
  std::lock_guard lock(mutex_);
  return frames_produced_;
}

int FakeV4l2Device::Open(const char* path, int) {
  std::lock_guard lock(mutex_);
  if (path_ != path || !plugged_) return Fail(ENOENT);
  if (open_fd_ >= 0) return Fail(EBUSY);
  open_fd_ = 1000;
  return open_fd_;
}

int FakeV4l2Device::Close(int fd) {
  std::lock_guard lock(mutex_);
  if (fd == open_fd_) {
    open_fd_ = -1;
    streaming_ = false;
    buffers_.clear();
    queued_.clear();
    done_.clear();
  }
  return 0;
}

int FakeV4l2Device::Ioctl(int fd, unsigned long request, void* arg) {
  std::lock_guard lock(mutex_);
  if (!plugged_) return Fail(ENODEV);
  if (fd != open_fd_) return Fail(EBADF);
  switch (request) {
    case VIDIOC_QUERYCAP: {
      auto* cap = static_cast<v4l2_capability*>(arg);
      *cap = {};
      std::strcpy(reinterpret_cast<char*>(cap->driver), "fakeuvc");
      std::strcpy(reinterpret_cast<char*>(cap->card), "Fake UVC Camera");
      std::strcpy(reinterpret_cast<char*>(cap->bus_info), "usb-0000:00:14.0-3");
      cap->device_caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
      cap->capabilities = cap->device_caps | V4L2_CAP_DEVICE_CAPS;
      return 0;
    }
    case VIDIOC_S_FMT:
    case VIDIOC_G_FMT: {
      auto* f = static_cast<v4l2_format*>(arg);
      if (f->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return Fail(EINVAL);
      if (request == VIDIOC_S_FMT) {
        if (streaming_ || !buffers_.empty()) return Fail(EBUSY);
        // As drivers do: the nearest mode, and the first format for an unknown one.
        const Mode* best = &modes_[0];
        for (const Mode& m : modes_) {
          const auto distance = [&](const Mode& x) {
            return std::abs(static_cast<double>(x.width) - f->fmt.pix.width) +
                   std::abs(static_cast<double>(x.height) - f->fmt.pix.height);
          };
          if (distance(m) < distance(*best)) best = &m;
        }
        width_ = best->width;
        height_ = best->height;
        fourcc_ = kFormats[0];
        for (std::uint32_t known : kFormats) {
          if (f->fmt.pix.pixelformat == known) fourcc_ = known;
        }
      }
      f->fmt.pix.width = width_;
      f->fmt.pix.height = height_;
      f->fmt.pix.pixelformat = fourcc_;
      f->fmt.pix.field = V4L2_FIELD_NONE;
      f->fmt.pix.bytesperline = width_;
      f->fmt.pix.sizeimage = width_ * height_;
      return 0;
    }
    case VIDIOC_S_PARM: {
      auto* p = static_cast<v4l2_streamparm*>(arg);
      auto& tpf = p->parm.capture.timeperframe;
      if (tpf.numerator == 0 || tpf.denominator == 0) return Fail(EINVAL);
      fps_ = std::min(max_fps_, static_cast<double>(tpf.denominator) / tpf.numerator);
      tpf.numerator = 1000;
      tpf.denominator = static_cast<std::uint32_t>(std::lround(fps_ * 1000));
      p->parm.capture.capability = V4L2_CAP_TIMEPERFRAME;
      return 0;
    }
    case VIDIOC_S_CTRL: {
      auto* c = static_cast<v4l2_control*>(arg);
      if (c->id == V4L2_CID_EXPOSURE_AUTO) return 0;
      if (c->id == V4L2_CID_EXPOSURE_ABSOLUTE) {
        if (c->value < 1 || c->value > 10000) return Fail(ERANGE);
        exposure_100us_ = c->value;
        return 0;
      }
      return Fail(EINVAL);
    }
    case VIDIOC_REQBUFS: {
      auto* r = static_cast<v4l2_requestbuffers*>(arg);
      if (r->memory != V4L2_MEMORY_MMAP) return Fail(EINVAL);
      if (streaming_) return Fail(EBUSY);
      buffers_.clear();
      queued_.clear();
      done_.clear();
      r->count = std::min<std::uint32_t>(r->count, 32);
      buffers_.resize(r->count);
      for (Buffer& b : buffers_) b.memory.assign(width_ * height_, 0);
      return 0;
    }
    case VIDIOC_QUERYBUF:
    case VIDIOC_QBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (b->index >= buffers_.size() || b->memory != V4L2_MEMORY_MMAP) return Fail(EINVAL);
      Buffer& buffer = buffers_[b->index];
      if (request == VIDIOC_QBUF) {
        if (buffer.queued || buffer.done) return Fail(EINVAL);
        buffer.queued = true;
        queued_.push_back(b->index);
      }
      b->length = static_cast<std::uint32_t>(buffer.memory.size());
      b->m.offset = b->index * kBufferStride;
      return 0;
    }
    case VIDIOC_DQBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (!streaming_) return Fail(EINVAL);
      if (done_.empty()) return Fail(EAGAIN);  // the fd is non-blocking
      const std::uint32_t index = done_.front();
      done_.pop_front();
      Buffer& buffer = buffers_[index];
      buffer.done = false;
      b->index = index;
      b->bytesused = buffer.bytesused;
      b->sequence = buffer.sequence;
      b->flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
      b->timestamp.tv_sec = buffer.timestamp_ns / 1'000'000'000;
      b->timestamp.tv_usec = (buffer.timestamp_ns % 1'000'000'000) / 1000;
      return 0;
    }
    case VIDIOC_STREAMON:
      if (buffers_.empty()) return Fail(EINVAL);
      streaming_ = true;
      sequence_ = 0;
      return 0;
    case VIDIOC_STREAMOFF:
      streaming_ = false;
      for (Buffer& b : buffers_) b.queued = b.done = false;
      queued_.clear();
      done_.clear();
      return 0;
    default: return Fail(ENOTTY);
  }
}

void* FakeV4l2Device::Mmap(std::size_t length, int fd, off_t offset) {
  std::lock_guard lock(mutex_);
  const std::size_t index = static_cast<std::size_t>(offset) / kBufferStride;
  if (!plugged_ || fd != open_fd_ || index >= buffers_.size() ||
      length > buffers_[index].memory.size()) {
    errno = plugged_ ? EINVAL : ENODEV;
    return MAP_FAILED;
  }
  return buffers_[index].memory.data();
}

int FakeV4l2Device::Munmap(void*, std::size_t) {
  return 0;
}

int FakeV4l2Device::Poll(pollfd* fds, nfds_t count, int timeout_ms) {
  std::unique_lock lock(mutex_);
  if (count != 1 || fds[0].fd != open_fd_) return Fail(EINVAL);
  done_ready_.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                       [&] { return !plugged_ || !done_.empty(); });
  fds[0].revents = !plugged_ ? (POLLERR | POLLHUP) : !done_.empty() ? POLLIN : 0;
  return fds[0].revents ? 1 : 0;
}

void FakeV4l2Device::Produce() {
  auto next = std::chrono::steady_clock::now();
  std::unique_lock lock(mutex_);
  while (!stop_) {
    next += std::chrono::nanoseconds(std::llround(1e9 / fps_));
    if (done_ready_.wait_until(lock, next, [&] { return stop_; })) return;
    if (!streaming_ || !plugged_) {
      next = std::chrono::steady_clock::now();
      continue;
    }
    const std::uint32_t sequence = sequence_++;
    ++frames_produced_;
    if (queued_.empty()) continue;  // dropped: no buffer; the sequence shows the gap
    const std::uint32_t index = queued_.front();
    queued_.pop_front();
    Buffer& b = buffers_[index];
    b.queued = false;
    b.done = true;
    b.sequence = sequence;
    b.bytesused = static_cast<std::uint32_t>(b.memory.size());
    b.timestamp_ns =
        std::chrono::duration_cast<std::chrono::nanoseconds>(next.time_since_epoch()).count();
    for (std::size_t i = 0; i < b.memory.size(); ++i)
      b.memory[i] = static_cast<std::uint8_t>(sequence * 31 + i);
    done_.push_back(index);
    done_ready_.notify_all();
  }
}

}  // namespace ensemble::testing
