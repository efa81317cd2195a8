// A take on disk: what the recorder and the simulator write and every offline stage reads.
//
//   DIR/take.json                manifest (studio, fps, frame count, cameras, health, source)
//   DIR/calibration.yaml         the studio calibration (core/calibration_io.h), when known
//   DIR/cameras/camN.frames      per camera: append-only records, one per frame
//   DIR/results/                 what later stages write (silhouettes, meshes, gaze)
//
// A record is a fixed 84-byte little-endian header followed by the pixels:
//   magic "ENSF" | version u16 | header_bytes u16 | camera_id u16 | pixel_format u8 | status u8 |
//   width_px u32 | height_px u32 | frame_index i64 | trigger_index i64 | camera_frame_id u64 |
//   device_ns i64 | host_ns i64 | exposure_us u32 | gain_db f32 | payload_bytes u64 |
//   payload_crc32c u32 | header_crc32c u32 (of the 80 bytes before it)
// Records are self-delimiting and checksummed, so the index is rebuilt by scanning headers, and a
// file cut off mid-record (the recorder killed) is recovered up to its last complete frame.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/calibration_io.h"
#include "core/frame.h"
#include "core/status.h"

namespace ensemble {

constexpr int kTakeFormatVersion = 1;
constexpr std::size_t kFrameRecordHeaderBytes = 84;

struct TakeCamera {
  CameraId id;
  int width_px = 0;
  int height_px = 0;
  PixelFormat pixel_format = PixelFormat::kMono8;
  std::int64_t frames = 0;            // records with status ok
  std::vector<std::int64_t> missing;  // frame indices in [0, frame_count) without one
};

struct TakeManifest {
  std::string studio_name;
  double fps = 25.0;
  std::int64_t frame_count = 0;  // frame slots in the take (frame indices 0..frame_count-1)
  std::vector<TakeCamera> cameras;
  std::string source;      // "capture", "sim", ...
  bool finalized = false;  // false while recording, or after a crash until recovered
  bool recovered = false;
  nlohmann::json extra = nlohmann::json::object();  // stage-specific facts (the sim's scenario)

  const TakeCamera* Find(CameraId id) const;
};

std::string TakeCameraFileName(CameraId id);  // "cameras/cam3.frames"
Status WriteTakeManifest(const std::string& dir, const TakeManifest& manifest);
Result<TakeManifest> ReadTakeManifest(const std::string& dir);

// Writes a take. Frames of each camera are appended in any order of frame index.
class TakeWriter {
 public:
  // Creates DIR (which must not hold a take yet), the camera files, take.json (not finalized)
  // and calibration.yaml when `calibration` is given. `manifest.frame_count` may grow as frames
  // are appended; its cameras' counts are filled in by Finalize().
  static Result<std::unique_ptr<TakeWriter>> Create(const std::string& dir, TakeManifest manifest,
                                                    const StudioCalibration* calibration);
  ~TakeWriter();
  TakeWriter(const TakeWriter&) = delete;
  TakeWriter& operator=(const TakeWriter&) = delete;

  // Appends one frame record; the image must match the camera's size and format.
  Status Append(FrameIndex frame_index, const Frame& frame);
  // Counts frames and missing ones, writes take.json finalized, closes the files.
  Status Finalize();

  const std::string& dir() const { return dir_; }

 private:
  TakeWriter() = default;
  struct CameraFile;
  std::string dir_;
  TakeManifest manifest_;
  std::map<CameraId, std::unique_ptr<CameraFile>> files_;
  bool finalized_ = false;
};

// Reads a take: the manifest, and any frame by camera and frame index.
class TakeReader {
 public:
  static Result<std::unique_ptr<TakeReader>> Open(const std::string& dir);
  ~TakeReader();

  const TakeManifest& manifest() const { return manifest_; }
  const std::string& dir() const { return dir_; }
  bool Has(CameraId camera, FrameIndex frame_index) const;
  // The frame, with its payload checksum verified.
  Result<Frame> Read(CameraId camera, FrameIndex frame_index) const;
  // The calibration stored with the take.
  Result<StudioCalibration> ReadCalibration() const;

 private:
  TakeReader() = default;
  std::string dir_;
  TakeManifest manifest_;
  std::map<CameraId, std::map<std::int64_t, std::uint64_t>> offsets_;  // frame index -> offset
};

struct TakeScanReport {
  std::int64_t records = 0;
  std::int64_t bad_records = 0;       // header or payload checksum mismatch
  std::int64_t torn_bytes = 0;        // an incomplete record at a file's end
  std::vector<std::string> problems;  // one line per problem, with camera and frame
};

// Checks every record's checksums (`ensemble take verify`).
Result<TakeScanReport> VerifyTake(const std::string& dir);
// Cuts incomplete records off the camera files and rewrites take.json from what is on disk
// (`ensemble take recover`): every frame fully written before a crash is kept.
Result<TakeScanReport> RecoverTake(const std::string& dir);

}  // namespace ensemble
