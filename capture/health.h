// What the capture daemon says about itself while it runs: per camera whether it is connected,
// its frame rate and what it lost; per studio the frame sets and the assembly latency. Published
// as JSON (subject "health") on the config's `transport.health` endpoint, shown by
// `ensemble status`.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/ids.h"
#include "core/status.h"

namespace ensemble::capture {

struct CameraStatus {
  CameraId id;
  std::string description;
  bool connected = true;
  double fps = 0;                    // frames sent per second over the last publishing interval
  std::int64_t frames_sent = 0;      // to the assembler
  std::int64_t frames_shed = 0;      // the socket was full
  std::int64_t frames_damaged = 0;   // arrived with missing packets or the wrong size
  std::int64_t frames_underrun = 0;  // the camera's pool was full
  std::int64_t frames_missing = 0;   // frame sets this camera was missing from
  std::int64_t disconnects = 0;
};

struct StudioHealth {
  std::int64_t host_ns = 0;  // when the snapshot was taken
  double uptime_s = 0;
  std::vector<CameraStatus> cameras;
  std::int64_t complete_sets = 0;
  std::int64_t incomplete_sets = 0;
  double latency_p50_ms = 0;  // assembly latency over the last sets
  double latency_p99_ms = 0;
  std::int64_t frame_sets_recorded = 0;
  std::int64_t frame_sets_not_recorded = 0;  // dropped: the disk did not keep up
  double record_backlog_mib = 0;             // frame sets queued for the disk
  std::string take_dir;                      // empty when not recording
};

nlohmann::json ToJson(const StudioHealth& health);
Result<StudioHealth> StudioHealthFromJson(const nlohmann::json& json);

// One line per camera and a summary, for a terminal.
std::string FormatStudioHealth(const StudioHealth& health);

}  // namespace ensemble::capture
