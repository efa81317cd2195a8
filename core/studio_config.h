// The studio config (YAML): the cameras, their backends and settings, the trigger, the ZeroMQ
// endpoints and where takes are recorded. Every option has a default that works on the
// simulated studio.
//
//   studio:    {name, fps, trigger: software|free-run|hardware, trigger_box,
//               assembly_deadline_ms}
//   cameras:   [{id, backend: aravis|v4l2|sim, address, width, height, pixel_format,
//                exposure_us, gain_db, packet_size, packet_delay_ns}]
//   transport: {frames, health}          ZeroMQ endpoints (inproc://, ipc://, tcp://)
//   recording: {dir}
//
// Loading refuses unknown keys, wrong types, missing required fields and values out of range,
// each with the file, line and key, and what is expected.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "core/ids.h"
#include "core/image.h"
#include "core/status.h"

namespace ensemble {

enum class TriggerMode { kSoftware, kFreeRun, kHardware };
enum class CameraBackend { kAravis, kV4l2, kSim };

std::string_view TriggerModeName(TriggerMode mode);
std::string_view CameraBackendName(CameraBackend backend);

struct CameraConfig {
  CameraId id;
  CameraBackend backend = CameraBackend::kSim;
  // aravis: device id or IP address; v4l2: device path (/dev/video0); sim: any label.
  std::string address;
  int width_px = 1600;
  int height_px = 1200;
  PixelFormat pixel_format = PixelFormat::kBayerGR8;
  int exposure_us = 1000;
  double gain_db = 0.0;
  // aravis, GigE Vision: packet size (0: the largest the link carries) and the delay between
  // packets that spreads simultaneously triggered cameras' bursts over the frame period.
  int packet_size_bytes = 0;
  int packet_delay_ns = 0;
};

struct StudioOptions {
  std::string name = "sim-studio";
  double fps = 25.0;
  TriggerMode trigger = TriggerMode::kSoftware;
  // With trigger: hardware, the trigger box's serial port (sync/trigger_box.h), or "sim" for a
  // simulated box that fires the sim cameras.
  std::string trigger_box = "sim";
  // How long after a trigger the assembler waits for the last camera before emitting the frame
  // set as incomplete.
  int assembly_deadline_ms = 40;
};

struct TransportOptions {
  std::string frames_endpoint = "inproc://ensemble-frames";
  // ipc: `ensemble status` in another process reads it.
  std::string health_endpoint = "ipc:///tmp/ensemble-health.ipc";
};

struct RecordingOptions {
  std::string dir = "takes";
};

// One thing wrong with a config: the key path ("cameras[2].width") and what is wrong.
struct ConfigProblem {
  std::string key_path;
  std::string message;
};

struct StudioConfig {
  StudioOptions studio;
  std::vector<CameraConfig> cameras;
  TransportOptions transport;
  RecordingOptions recording;

  // Everything wrong with the values (ranges, duplicates, exposure longer than the frame period).
  std::vector<ConfigProblem> Problems() const;
  // OK, or InvalidArgument listing Problems().
  Status Validate() const;

  const CameraConfig* FindCamera(CameraId id) const;
};

// Parses YAML text; `source_name` (usually the file path) prefixes every error location.
Result<StudioConfig> ParseStudioConfig(std::string_view yaml_text, std::string_view source_name);
// Reads and parses a file.
Result<StudioConfig> LoadStudioConfig(const std::string& path);
// YAML that ParseStudioConfig reads back to an equal config.
std::string StudioConfigToYaml(const StudioConfig& config);

// The simulated studio: `camera_count` sim cameras, 1600×1200 BayerGR8, 25 Hz, 1 ms shutter.
StudioConfig DefaultSimStudioConfig(int camera_count = 16);

}  // namespace ensemble
