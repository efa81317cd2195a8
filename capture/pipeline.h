// The live path of a capture PC, in one process: every camera's frames get their trigger index
// and go over ZeroMQ to the frame-set assembler, whose sets the recorder appends to a take.
//
//   camera threads ──(wire format, ZeroMQ PUSH, never blocking)──► assembler thread ──► recorder
//                                                                          │        thread ──► take
//                                                                          └──► health (PUB)
//
// Real-time work never waits: a camera thread that finds the socket full sheds the frame and
// counts it. A camera that is gone (unplugged, its process killed) is reported at once in the
// health and re-opened every `reopen_interval` while the others go on; its frame sets are
// incomplete, naming it, meanwhile. Stop() (or the duration running out) stops the cameras,
// drains what is in flight, flushes the assembler and finalizes the take.
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "capture/camera.h"
#include "capture/health.h"
#include "core/studio_config.h"
#include "core/take.h"
#include "sync/assembler.h"

namespace ensemble::capture {

struct PipelineOptions {
  StudioOptions studio;
  std::string frames_endpoint = "inproc://ensemble-frames";
  std::string health_endpoint;  // empty: health is not published (Health() still answers)
  std::chrono::milliseconds health_interval{500};
  std::chrono::milliseconds reopen_interval{500};  // between attempts to re-open a gone camera
  std::string record_dir;                          // empty: assemble without recording
  // RAM for frame sets the recorder has yet to write: it rides out disk stalls (a writeback
  // burst, another process's I/O) of record_buffer_mib / data rate, 8 s for 16 VGA cameras at
  // 25 Hz. Sets past it are dropped and counted (frame_sets_not_recorded).
  int record_buffer_mib = 1024;
  StudioCalibration calibration;  // written with the take when it has cameras

  Status Validate() const;
};

struct CameraReport {
  CameraId id;
  std::string description;
  CameraHealth health;
  std::int64_t frames_sent = 0;
  std::int64_t frames_shed = 0;  // the socket was full
  bool connected = true;         // at the end
};

struct PipelineReport {
  std::vector<CameraReport> cameras;
  sync::AssemblerStats assembly;
  std::int64_t frame_sets_recorded = 0;
  std::int64_t frame_sets_not_recorded = 0;  // dropped: the disk did not keep up
  double record_backlog_peak_mib = 0;        // the most the recorder had yet to write
  std::vector<double> assembly_latency_ms;   // per set: emission − reception of its last frame
  std::string take_dir;
};

class CapturePipeline {
 public:
  // Configures every camera with its settings (one per camera, in order).
  static Result<std::unique_ptr<CapturePipeline>> Create(
      std::vector<std::unique_ptr<Camera>> cameras, std::vector<CameraSettings> settings,
      PipelineOptions options);
  ~CapturePipeline();

  Status Start();
  // Stops, drains, finalizes the take; returns what happened.
  Result<PipelineReport> Stop();

  // The latest health snapshot (what is published), refreshed every health interval and at
  // once when a camera is lost or comes back.
  StudioHealth Health() const;

 private:
  CapturePipeline() = default;
  void CameraLoop(std::size_t index);
  void TriggerLoop();
  void AssemblerLoop();
  void RecorderLoop();
  Status ReopenCamera(std::size_t index);
  // Whether camera `index`'s frame of `trigger` belongs to the take (not before its start).
  bool PassesStart(std::size_t index, std::int64_t trigger);
  void UpdateHealth();

  std::vector<std::unique_ptr<Camera>> cameras_;
  std::vector<CameraSettings> settings_;
  PipelineOptions options_;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ensemble::capture
