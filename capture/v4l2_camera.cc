#include "capture/v4l2_camera.h"

#include <fcntl.h>
#include <libv4l2.h>
#include <linux/videodev2.h>
#include <sys/mman.h>

#include <cerrno>
#include <cmath>
#include <cstring>

#include "core/log.h"

namespace ensemble::capture {

namespace {

class SystemIo final : public V4l2Io {
 public:
  int Open(const char* path, int flags) override { return v4l2_open(path, flags); }
  int Close(int fd) override { return v4l2_close(fd); }
  int Ioctl(int fd, unsigned long request, void* arg) override {
    int result;
    do {
      result = v4l2_ioctl(fd, request, arg);
    } while (result < 0 && errno == EINTR);
    return result;
  }
  void* Mmap(std::size_t length, int fd, off_t offset) override {
    return v4l2_mmap(nullptr, length, PROT_READ | PROT_WRITE, MAP_SHARED, fd, offset);
  }
  int Munmap(void* address, std::size_t length) override { return v4l2_munmap(address, length); }
  int Poll(pollfd* fds, nfds_t count, int timeout_ms) override {
    return ::poll(fds, count, timeout_ms);
  }
};

std::optional<std::uint32_t> FourccOf(PixelFormat format) {
  switch (format) {
    case PixelFormat::kMono8: return V4L2_PIX_FMT_GREY;
    case PixelFormat::kBayerRG8: return V4L2_PIX_FMT_SRGGB8;
    case PixelFormat::kBayerGR8: return V4L2_PIX_FMT_SGRBG8;
    case PixelFormat::kBayerGB8: return V4L2_PIX_FMT_SGBRG8;
    case PixelFormat::kBayerBG8: return V4L2_PIX_FMT_SBGGR8;
    case PixelFormat::kRGB8: return V4L2_PIX_FMT_RGB24;
  }
  return std::nullopt;
}

std::string FourccName(std::uint32_t fourcc) {
  std::string name(4, ' ');
  for (int i = 0; i < 4; ++i) name[i] = static_cast<char>((fourcc >> (8 * i)) & 0xff);
  return name;
}

std::int64_t NsOf(const timeval& t) {
  return std::int64_t{t.tv_sec} * kNsPerSecond + std::int64_t{t.tv_usec} * kNsPerUs;
}

}  // namespace

std::shared_ptr<V4l2Io> SystemV4l2Io() {
  static const auto io = std::make_shared<SystemIo>();
  return io;
}

Result<std::unique_ptr<V4l2Camera>> V4l2Camera::Open(CameraId id, const std::string& device_path,
                                                     std::shared_ptr<V4l2Io> io) {
  if (device_path.empty())
    return InvalidArgument(ToString(id) + ": a v4l2 camera needs its device path (/dev/video0)");
  std::unique_ptr<V4l2Camera> camera(new V4l2Camera());
  camera->id_ = id;
  camera->path_ = device_path;
  camera->io_ = std::move(io);
  ENSEMBLE_RETURN_IF_ERROR(camera->OpenDevice());
  return camera;
}

V4l2Camera::~V4l2Camera() {
  CloseDevice();
}

std::string V4l2Camera::description() const {
  return card_ + " (" + driver_ + ", " + bus_ + ") at " + path_;
}

Status V4l2Camera::Errno(const std::string& what) const {
  const int error = errno;
  const std::string message =
      ToString(id_) + " (" + path_ + "): " + what + ": " + std::strerror(error);
  if (error == ENODEV || error == ENOENT || error == ENXIO)
    return Unavailable(message + "; the camera is unplugged");
  return Unavailable(message);
}

Status V4l2Camera::Gone(const std::string& what) {
  const Status s = Errno(what);
  std::lock_guard lock(mutex_);
  ++health_.disconnects;
  return s;
}

Status V4l2Camera::OpenDevice() {
  fd_ = io_->Open(path_.c_str(), O_RDWR | O_NONBLOCK);
  if (fd_ < 0) return Errno("cannot open the device");
  v4l2_capability cap{};
  if (io_->Ioctl(fd_, VIDIOC_QUERYCAP, &cap) < 0) {
    const Status s = Errno("VIDIOC_QUERYCAP");
    CloseDevice();
    return s;
  }
  const std::uint32_t caps =
      (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
  card_ = reinterpret_cast<const char*>(cap.card);
  driver_ = reinterpret_cast<const char*>(cap.driver);
  bus_ = reinterpret_cast<const char*>(cap.bus_info);
  if (!(caps & V4L2_CAP_VIDEO_CAPTURE) || !(caps & V4L2_CAP_STREAMING)) {
    CloseDevice();
    return FailedPrecondition(ToString(id_) + ": " + path_ + " (" + card_ +
                              ") is not a video capture device with streaming I/O");
  }
  return Status::Ok();
}

void V4l2Camera::CloseDevice() {
  (void)Stop();
  if (fd_ >= 0) io_->Close(fd_);
  fd_ = -1;
}

Status V4l2Camera::Reopen() {
  CloseDevice();
  ENSEMBLE_RETURN_IF_ERROR(OpenDevice());
  if (configured_) {
    if (Status s = ApplySettings(); !s.ok()) {
      CloseDevice();
      return s;
    }
  }
  return Status::Ok();
}

Status V4l2Camera::Configure(const CameraSettings& settings) {
  if (running_)
    return FailedPrecondition(ToString(id_) + ": stop the camera before configuring it");
  ENSEMBLE_RETURN_IF_ERROR(settings.Validate());
  if (settings.trigger != TriggerMode::kFreeRun) {
    return InvalidArgument(ToString(id_) +
                           ": V4L2 cameras run free (no trigger input); set "
                           "studio.trigger: free-run");
  }
  if (settings.gain_db != 0) {
    return InvalidArgument(ToString(id_) +
                           ": V4L2 gain is in device units, not dB; set gain_db to 0");
  }
  if (fd_ < 0) return Unavailable(ToString(id_) + ": the camera is not open");
  const CameraSettings previous = settings_;
  settings_ = settings;
  if (Status s = ApplySettings(); !s.ok()) {
    settings_ = previous;
    return s;
  }
  configured_ = true;
  return Status::Ok();
}

Status V4l2Camera::ApplySettings() {
  const CameraSettings& s = settings_;
  const std::uint32_t fourcc = *FourccOf(s.pixel_format);
  v4l2_format format{};
  format.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  format.fmt.pix.width = static_cast<std::uint32_t>(s.width_px);
  format.fmt.pix.height = static_cast<std::uint32_t>(s.height_px);
  format.fmt.pix.pixelformat = fourcc;
  format.fmt.pix.field = V4L2_FIELD_NONE;
  if (io_->Ioctl(fd_, VIDIOC_S_FMT, &format) < 0) return Errno("VIDIOC_S_FMT");
  // Drivers adjust what they cannot do: what they chose is the answer.
  const auto& got = format.fmt.pix;
  const std::string wanted = std::to_string(s.width_px) + "x" + std::to_string(s.height_px) + " " +
                             std::string(PixelFormatName(s.pixel_format));
  if (static_cast<int>(got.width) != s.width_px || static_cast<int>(got.height) != s.height_px ||
      got.pixelformat != fourcc) {
    return InvalidArgument(ToString(id_) + " (" + card_ + "): " + wanted +
                           " is impossible: the driver offers " + std::to_string(got.width) + "x" +
                           std::to_string(got.height) + " " + FourccName(got.pixelformat) +
                           " (`v4l2-ctl -d " + path_ + " --list-formats-ext` lists its modes)");
  }
  if (got.bytesperline != 0 &&
      got.bytesperline != static_cast<std::uint32_t>(s.width_px * BytesPerPixel(s.pixel_format))) {
    return InvalidArgument(ToString(id_) + ": the driver pads rows to " +
                           std::to_string(got.bytesperline) +
                           " bytes; choose a width it does not pad");
  }

  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  parm.parm.capture.timeperframe.numerator = 1000;
  parm.parm.capture.timeperframe.denominator =
      static_cast<std::uint32_t>(std::lround(s.fps * 1000));
  if (io_->Ioctl(fd_, VIDIOC_S_PARM, &parm) == 0) {
    const auto& tpf = parm.parm.capture.timeperframe;
    const double fps = tpf.numerator ? static_cast<double>(tpf.denominator) / tpf.numerator : 0;
    if (std::abs(fps - s.fps) > 0.01 * s.fps) {
      return InvalidArgument(ToString(id_) + " (" + card_ + "): " + std::to_string(s.fps) +
                             " Hz is impossible at " + wanted + ": the driver offers " +
                             std::to_string(fps) + " Hz");
    }
  } else if (errno != ENOTTY && errno != EINVAL) {
    return Errno("VIDIOC_S_PARM");
  }

  // Manual exposure, in the control's units of 100 µs; cameras without the control keep theirs.
  v4l2_control control{V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_MANUAL};
  if (io_->Ioctl(fd_, VIDIOC_S_CTRL, &control) == 0) {
    control = {V4L2_CID_EXPOSURE_ABSOLUTE,
               std::max(1, static_cast<int>(std::lround(s.exposure_us / 100.0)))};
    if (io_->Ioctl(fd_, VIDIOC_S_CTRL, &control) < 0) return Errno("setting the exposure");
  } else if (errno == ENODEV) {
    return Errno("VIDIOC_S_CTRL");
  } else {
    log::Get("capture")->warn("{}: {} has no manual exposure control; it keeps its own",
                              ToString(id_), card_);
  }
  return Status::Ok();
}

Status V4l2Camera::Start() {
  if (running_) return FailedPrecondition(ToString(id_) + ": already running");
  if (!configured_) return FailedPrecondition(ToString(id_) + ": configure the camera first");
  if (fd_ < 0) return Unavailable(ToString(id_) + ": the camera is not open");
  v4l2_requestbuffers request{};
  request.count = static_cast<std::uint32_t>(settings_.buffer_count);
  request.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  request.memory = V4L2_MEMORY_MMAP;
  if (io_->Ioctl(fd_, VIDIOC_REQBUFS, &request) < 0) return Errno("VIDIOC_REQBUFS");
  if (request.count < 2)
    return Unavailable(ToString(id_) + ": the driver gave " + std::to_string(request.count) +
                       " buffers");
  auto fail = [&](const std::string& what) {
    const Status s = Errno(what);
    for (const Mapping& m : buffers_) io_->Munmap(m.address, m.length);
    buffers_.clear();
    return s;
  };
  for (std::uint32_t i = 0; i < request.count; ++i) {
    v4l2_buffer buffer{};
    buffer.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buffer.memory = V4L2_MEMORY_MMAP;
    buffer.index = i;
    if (io_->Ioctl(fd_, VIDIOC_QUERYBUF, &buffer) < 0) return fail("VIDIOC_QUERYBUF");
    void* address = io_->Mmap(buffer.length, fd_, buffer.m.offset);
    if (address == MAP_FAILED) return fail("mmap");
    buffers_.push_back({address, buffer.length});
    if (io_->Ioctl(fd_, VIDIOC_QBUF, &buffer) < 0) return fail("VIDIOC_QBUF");
  }
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (io_->Ioctl(fd_, VIDIOC_STREAMON, &type) < 0) return fail("VIDIOC_STREAMON");
  last_sequence_.reset();
  running_ = true;
  return Status::Ok();
}

Status V4l2Camera::Stop() {
  if (!running_) return Status::Ok();
  running_ = false;
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  (void)io_->Ioctl(fd_, VIDIOC_STREAMOFF, &type);  // fails once unplugged: nothing to stop
  for (const Mapping& m : buffers_) io_->Munmap(m.address, m.length);
  buffers_.clear();
  v4l2_requestbuffers release{};
  release.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  release.memory = V4L2_MEMORY_MMAP;
  (void)io_->Ioctl(fd_, VIDIOC_REQBUFS, &release);
  return Status::Ok();
}

Result<std::optional<Frame>> V4l2Camera::NextFrame(std::chrono::milliseconds timeout) {
  if (!running_) return FailedPrecondition(ToString(id_) + ": not running");
  pollfd fds{fd_, POLLIN, 0};
  const int ready = io_->Poll(&fds, 1, static_cast<int>(timeout.count()));
  if (ready < 0 && errno != EINTR) return Gone("poll");
  if (ready <= 0) return std::optional<Frame>();
  if (fds.revents & (POLLERR | POLLHUP)) {
    errno = ENODEV;
    return Gone("the device hung up");
  }
  v4l2_buffer buffer{};
  buffer.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  buffer.memory = V4L2_MEMORY_MMAP;
  if (io_->Ioctl(fd_, VIDIOC_DQBUF, &buffer) < 0) {
    if (errno == EAGAIN) return std::optional<Frame>();
    return Gone("VIDIOC_DQBUF");
  }
  Frame frame;
  frame.meta.camera_id = id_;
  frame.meta.host_ns = HostNow();
  // The 32-bit sequence in the GigE Vision block-id convention (1..65535) sync unwraps.
  frame.meta.camera_frame_id = buffer.sequence % 65535 + 1;
  const std::int64_t stamp_ns = NsOf(buffer.timestamp);
  frame.meta.device_ns = DeviceNs(stamp_ns);
  frame.meta.exposure_us = static_cast<std::uint32_t>(settings_.exposure_us);
  const std::size_t expected = static_cast<std::size_t>(settings_.width_px) * settings_.height_px *
                               BytesPerPixel(settings_.pixel_format);
  frame.meta.status = (buffer.flags & V4L2_BUF_FLAG_ERROR) ? FrameStatus::kMissingPackets
                      : buffer.bytesused < expected        ? FrameStatus::kSizeMismatch
                                                           : FrameStatus::kOk;
  std::vector<std::uint8_t> pixels(expected, 0);
  if (buffer.index < buffers_.size()) {
    std::memcpy(pixels.data(), buffers_[buffer.index].address,
                std::min<std::size_t>({expected, buffer.bytesused, buffers_[buffer.index].length}));
  }
  frame.image = std::move(Image::FromBytes(settings_.width_px, settings_.height_px,
                                           settings_.pixel_format, std::move(pixels))
                              .value());
  (void)io_->Ioctl(fd_, VIDIOC_QBUF, &buffer);  // an unplug shows at the next poll
  {
    std::lock_guard lock(mutex_);
    if (last_sequence_ && buffer.sequence > *last_sequence_ + 1)
      health_.frames_underrun += buffer.sequence - *last_sequence_ - 1;  // no buffer was queued
    last_sequence_ = buffer.sequence;
    ++health_.frames_delivered;
    if (frame.meta.status != FrameStatus::kOk) ++health_.frames_damaged;
  }
  return std::optional<Frame>(std::move(frame));
}

Status V4l2Camera::SoftwareTrigger() {
  return FailedPrecondition(ToString(id_) + ": V4L2 cameras have no trigger; they run free");
}

CameraHealth V4l2Camera::health() const {
  std::lock_guard lock(mutex_);
  return health_;
}

}  // namespace ensemble::capture
