// USB (UVC) and other V4L2 cameras: mmap streaming through the V4l2Io seam. The camera runs
// free at the configured rate (V4L2 has no trigger): format, size and frame interval are
// negotiated with the driver and refused with what it offers when it cannot honour them.
// Frames carry the driver's timestamp (CLOCK_MONOTONIC on UVC, as the device clock) and
// its sequence number; a gap in the sequence is frames the driver dropped for want of a
// buffer, counted as underruns. ENODEV (unplugged) is reported by NextFrame; Reopen() opens the
// same device path again.
#pragma once

#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "capture/camera.h"
#include "capture/v4l2_io.h"

namespace ensemble::capture {

class V4l2Camera final : public Camera {
 public:
  static Result<std::unique_ptr<V4l2Camera>> Open(CameraId id, const std::string& device_path,
                                                  std::shared_ptr<V4l2Io> io = SystemV4l2Io());
  ~V4l2Camera() override;

  CameraId id() const override { return id_; }
  std::string description() const override;
  Status Configure(const CameraSettings& settings) override;
  Status Start() override;
  Status Stop() override;
  bool running() const override { return running_; }
  Result<std::optional<Frame>> NextFrame(std::chrono::milliseconds timeout) override;
  Status SoftwareTrigger() override;
  CameraHealth health() const override;
  Status Reopen() override;

 private:
  V4l2Camera() = default;
  Status OpenDevice();
  void CloseDevice();
  Status ApplySettings();
  Status Errno(const std::string& what) const;
  Status Gone(const std::string& what);  // Errno, counted as a disconnect

  CameraId id_;
  std::string path_;
  std::shared_ptr<V4l2Io> io_;
  int fd_ = -1;
  std::string card_, driver_, bus_;
  CameraSettings settings_;
  bool configured_ = false;
  bool running_ = false;
  struct Mapping {
    void* address = nullptr;
    std::size_t length = 0;
  };
  std::vector<Mapping> buffers_;
  std::optional<std::uint32_t> last_sequence_;
  mutable std::mutex mutex_;
  CameraHealth health_;
};

}  // namespace ensemble::capture
