#include "capture/camera.h"

#include <cmath>

namespace ensemble::capture {

CameraSettings CameraSettings::FromConfig(const CameraConfig& camera, const StudioOptions& studio) {
  CameraSettings s;
  s.width_px = camera.width_px;
  s.height_px = camera.height_px;
  s.pixel_format = camera.pixel_format;
  s.exposure_us = camera.exposure_us;
  s.gain_db = camera.gain_db;
  s.trigger = studio.trigger;
  s.fps = studio.fps;
  return s;
}

Status CameraSettings::Validate() const {
  if (width_px < 1 || height_px < 1 || width_px > 16384 || height_px > 16384) {
    return InvalidArgument("image size " + std::to_string(width_px) + "x" +
                           std::to_string(height_px) + " outside 1..16384 per side");
  }
  if (!(std::isfinite(fps) && fps > 0 && fps <= 1000))
    return InvalidArgument("fps must be in (0, 1000]");
  if (exposure_us < 1 || exposure_us > 1e6 / fps) {
    return InvalidArgument("exposure " + std::to_string(exposure_us) +
                           " us does not fit in a frame period at " + std::to_string(fps) + " Hz");
  }
  if (buffer_count < 2 || buffer_count > 1024)
    return InvalidArgument("buffer_count must be in 2..1024");
  return Status::Ok();
}

}  // namespace ensemble::capture
