// The camera interface every backend implements (Aravis GigE Vision / USB3 Vision, V4L2, the
// simulated studio): configure, start, pop filled frames from a bounded pool, stop. Frames carry
// the device timestamp, the host arrival time, the camera's own frame id and a status.
//
// The pool is bounded: when the consumer does not keep up, the newest frame is dropped and
// counted as an underrun (never silently), as an Aravis stream counts n_underruns.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "core/frame.h"
#include "core/status.h"
#include "core/studio_config.h"

namespace ensemble::capture {

struct CameraSettings {
  int width_px = 1600;
  int height_px = 1200;
  PixelFormat pixel_format = PixelFormat::kBayerGR8;
  int exposure_us = 1000;
  double gain_db = 0.0;
  TriggerMode trigger = TriggerMode::kFreeRun;
  double fps = 25.0;     // free-run rate (triggered cameras follow their trigger)
  int buffer_count = 8;  // frames the pool holds before it drops

  static CameraSettings FromConfig(const CameraConfig& camera, const StudioOptions& studio);
  Status Validate() const;
};

struct CameraHealth {
  std::int64_t frames_delivered = 0;  // handed to the consumer
  std::int64_t frames_underrun = 0;   // dropped: the pool was full
  std::int64_t frames_damaged = 0;    // delivered with a status other than ok
  std::int64_t triggers_missed = 0;   // software triggers that found the camera busy
  std::int64_t disconnects = 0;       // times the device was reported gone
};

class Camera {
 public:
  virtual ~Camera() = default;

  virtual CameraId id() const = 0;
  // "sim cam3 playing takes/handshake/A", "Aravis-Fake-GV01 at 127.0.0.2", ...
  virtual std::string description() const = 0;

  // Only while stopped. Settings the device cannot honour are refused with the reason.
  virtual Status Configure(const CameraSettings& settings) = 0;
  virtual Status Start() = 0;
  virtual Status Stop() = 0;
  virtual bool running() const = 0;

  // The next filled frame, waiting up to `timeout`; nullopt when none came. An error means the
  // device is gone (unplugged, powered off): re-open it.
  virtual Result<std::optional<Frame>> NextFrame(std::chrono::milliseconds timeout) = 0;

  // Fires one exposure when configured for TriggerMode::kSoftware.
  virtual Status SoftwareTrigger() = 0;

  virtual CameraHealth health() const = 0;

  // After NextFrame reported the device gone: connects to the same device again, keeping the
  // settings; the camera is stopped afterwards. An error means it is still away.
  virtual Status Reopen() {
    return Status(StatusCode::kUnimplemented, description() + " cannot be re-opened");
  }
};

}  // namespace ensemble::capture
