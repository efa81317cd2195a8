// What a camera delivers with every image, and what the assembler knows about a frame set.
#pragma once

#include <cstdint>
#include <string_view>
#include <vector>

#include "core/ids.h"
#include "core/image.h"
#include "core/time.h"

namespace ensemble {

// How a frame arrived. Only kOk frames may enter a complete frame set.
enum class FrameStatus : std::uint8_t {
  kOk = 0,
  kMissingPackets = 1,  // some packets never arrived: pixels are partly missing
  kTimeout = 2,         // the frame did not finish within the stream's deadline
  kSizeMismatch = 3,    // the payload was not the size the format says
  kAborted = 4,         // acquisition stopped while the frame was in flight
};
constexpr std::uint8_t kMaxFrameStatus = 4;
std::string_view FrameStatusName(FrameStatus status);

// Per-frame metadata, independent of the pixel payload.
struct FrameMeta {
  CameraId camera_id;
  // The studio-wide frame number this frame belongs to (assigned by sync from the trigger).
  TriggerIndex trigger_index;
  // The camera's own frame counter (16-bit block id on GigE Vision 1.x: it wraps).
  std::uint64_t camera_frame_id = 0;
  DeviceNs device_ns;  // exposure start on the camera's clock
  HostNs host_ns;      // when the host finished receiving the frame
  // Exposure start on the host clock through the camera's clock model (sync); 0 until then.
  // Not jittered by the host's scheduling, unlike host_ns: what frame sets are checked by.
  HostNs exposure_host_ns;
  FrameStatus status = FrameStatus::kOk;
  std::uint32_t exposure_us = 0;
  float gain_db = 0.0f;

  friend bool operator==(const FrameMeta&, const FrameMeta&) = default;
};

struct Frame {
  FrameMeta meta;
  Image image;
};

// A frame set: all cameras' frames of one trigger. Complete when no camera is missing.
struct FrameSetMeta {
  TriggerIndex trigger_index;
  std::vector<CameraId> present;
  std::vector<CameraId> missing;

  bool complete() const { return missing.empty(); }
};

}  // namespace ensemble
