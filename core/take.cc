#include "core/take.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>

#include "core/checksum.h"

namespace ensemble {

namespace fs = std::filesystem;

namespace {

constexpr std::uint8_t kRecordMagic[4] = {'E', 'N', 'S', 'F'};
constexpr std::uint16_t kRecordVersion = 1;

struct RecordHeader {
  CameraId camera_id;
  PixelFormat pixel_format = PixelFormat::kMono8;
  FrameStatus status = FrameStatus::kOk;
  std::uint32_t width_px = 0;
  std::uint32_t height_px = 0;
  std::int64_t frame_index = 0;
  FrameMeta meta;
  std::uint64_t payload_bytes = 0;
  std::uint32_t payload_crc = 0;
};

template <typename T>
void Put(std::uint8_t*& p, T v) {
  std::memcpy(p, &v, sizeof(T));
  p += sizeof(T);
}
template <typename T>
T Get(const std::uint8_t*& p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  p += sizeof(T);
  return v;
}

void EncodeHeader(const RecordHeader& h, std::uint8_t* out) {
  std::uint8_t* p = out;
  std::memcpy(p, kRecordMagic, 4);
  p += 4;
  Put<std::uint16_t>(p, kRecordVersion);
  Put<std::uint16_t>(p, static_cast<std::uint16_t>(kFrameRecordHeaderBytes));
  Put<std::uint16_t>(p, h.camera_id.value());
  Put<std::uint8_t>(p, static_cast<std::uint8_t>(h.pixel_format));
  Put<std::uint8_t>(p, static_cast<std::uint8_t>(h.meta.status));
  Put<std::uint32_t>(p, h.width_px);
  Put<std::uint32_t>(p, h.height_px);
  Put<std::int64_t>(p, h.frame_index);
  Put<std::int64_t>(p, h.meta.trigger_index.value());
  Put<std::uint64_t>(p, h.meta.camera_frame_id);
  Put<std::int64_t>(p, h.meta.device_ns.ns());
  Put<std::int64_t>(p, h.meta.host_ns.ns());
  Put<std::uint32_t>(p, h.meta.exposure_us);
  Put<float>(p, h.meta.gain_db);
  Put<std::uint64_t>(p, h.payload_bytes);
  Put<std::uint32_t>(p, h.payload_crc);
  const std::uint32_t header_crc = Crc32c({out, static_cast<std::size_t>(p - out)});
  Put<std::uint32_t>(p, header_crc);
  ENSEMBLE_CHECK(static_cast<std::size_t>(p - out) == kFrameRecordHeaderBytes, "record layout");
}

// Parses a header; an error means the bytes are not a valid record header.
Result<RecordHeader> DecodeHeader(const std::uint8_t* in) {
  if (std::memcmp(in, kRecordMagic, 4) != 0) return DataLoss("no record magic");
  const std::uint32_t expected_crc = Crc32c({in, kFrameRecordHeaderBytes - 4});
  std::uint32_t stored_crc;
  std::memcpy(&stored_crc, in + kFrameRecordHeaderBytes - 4, 4);
  if (stored_crc != expected_crc) return DataLoss("record header checksum mismatch");
  const std::uint8_t* p = in + 4;
  RecordHeader h;
  if (Get<std::uint16_t>(p) != kRecordVersion) return DataLoss("unsupported record version");
  if (Get<std::uint16_t>(p) != kFrameRecordHeaderBytes) return DataLoss("unexpected header size");
  h.camera_id = CameraId(Get<std::uint16_t>(p));
  const auto format = Get<std::uint8_t>(p);
  const auto status = Get<std::uint8_t>(p);
  if (!IsValidPixelFormat(format) || status > kMaxFrameStatus)
    return DataLoss("bad enum in header");
  h.pixel_format = static_cast<PixelFormat>(format);
  h.meta.status = static_cast<FrameStatus>(status);
  h.width_px = Get<std::uint32_t>(p);
  h.height_px = Get<std::uint32_t>(p);
  h.frame_index = Get<std::int64_t>(p);
  h.meta.camera_id = h.camera_id;
  h.meta.trigger_index = TriggerIndex(Get<std::int64_t>(p));
  h.meta.camera_frame_id = Get<std::uint64_t>(p);
  h.meta.device_ns = DeviceNs(Get<std::int64_t>(p));
  h.meta.host_ns = HostNs(Get<std::int64_t>(p));
  h.meta.exposure_us = Get<std::uint32_t>(p);
  h.meta.gain_db = Get<float>(p);
  h.payload_bytes = Get<std::uint64_t>(p);
  h.payload_crc = Get<std::uint32_t>(p);
  if (h.width_px == 0 || h.height_px == 0 || h.width_px > 16384 || h.height_px > 16384 ||
      h.payload_bytes != std::uint64_t{h.width_px} * h.height_px * BytesPerPixel(h.pixel_format) ||
      h.frame_index < 0) {
    return DataLoss("inconsistent record header");
  }
  return h;
}

std::string ErrnoText() {
  return std::strerror(errno);
}

// Reads exactly n bytes at offset; false at end of file.
bool ReadAt(int fd, std::uint64_t offset, void* out, std::size_t n) {
  auto* p = static_cast<std::uint8_t*>(out);
  while (n > 0) {
    const ssize_t got = ::pread(fd, p, n, static_cast<off_t>(offset));
    if (got <= 0) {
      if (got < 0 && errno == EINTR) continue;
      return false;
    }
    p += got;
    n -= static_cast<std::size_t>(got);
    offset += static_cast<std::uint64_t>(got);
  }
  return true;
}

struct ScannedRecord {
  RecordHeader header;
  std::uint64_t offset = 0;
  bool payload_ok = true;
};

struct ScanResult {
  std::vector<ScannedRecord> records;
  std::uint64_t valid_bytes = 0;  // the end of the last complete record
  std::uint64_t file_bytes = 0;
};

// Walks a camera file header to header; stops at the first incomplete or invalid record.
Result<ScanResult> ScanCameraFile(const std::string& path, bool verify_payloads) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return IoError("cannot open '" + path + "': " + ErrnoText());
  struct stat st {};
  ::fstat(fd, &st);
  ScanResult result;
  result.file_bytes = static_cast<std::uint64_t>(st.st_size);
  std::uint64_t offset = 0;
  std::vector<std::uint8_t> payload;
  std::uint8_t header_bytes[kFrameRecordHeaderBytes];
  while (offset + kFrameRecordHeaderBytes <= result.file_bytes) {
    if (!ReadAt(fd, offset, header_bytes, kFrameRecordHeaderBytes)) break;
    auto header = DecodeHeader(header_bytes);
    if (!header.ok()) break;
    const std::uint64_t end = offset + kFrameRecordHeaderBytes + header->payload_bytes;
    if (end > result.file_bytes) break;
    ScannedRecord record{*header, offset, true};
    if (verify_payloads) {
      payload.resize(header->payload_bytes);
      if (!ReadAt(fd, offset + kFrameRecordHeaderBytes, payload.data(), payload.size())) break;
      record.payload_ok = Crc32c(payload) == header->payload_crc;
    }
    result.records.push_back(record);
    offset = end;
  }
  result.valid_bytes = offset;
  ::close(fd);
  return result;
}

void CountFrames(TakeManifest& manifest,
                 const std::map<CameraId, std::set<std::int64_t>>& ok_frames) {
  std::int64_t max_index = -1;
  for (const auto& [id, frames] : ok_frames) {
    if (!frames.empty()) max_index = std::max(max_index, *frames.rbegin());
  }
  manifest.frame_count = std::max(manifest.frame_count, max_index + 1);
  for (TakeCamera& camera : manifest.cameras) {
    const auto it = ok_frames.find(camera.id);
    camera.frames = it == ok_frames.end() ? 0 : static_cast<std::int64_t>(it->second.size());
    camera.missing.clear();
    for (std::int64_t i = 0; i < manifest.frame_count; ++i) {
      if (it == ok_frames.end() || !it->second.count(i)) camera.missing.push_back(i);
    }
  }
}

nlohmann::json ToJson(const TakeManifest& m) {
  nlohmann::json cameras = nlohmann::json::array();
  for (const auto& c : m.cameras) {
    cameras.push_back({{"id", c.id.value()},
                       {"width", c.width_px},
                       {"height", c.height_px},
                       {"pixel_format", std::string(PixelFormatName(c.pixel_format))},
                       {"file", TakeCameraFileName(c.id)},
                       {"frames", c.frames},
                       {"missing", c.missing}});
  }
  return {{"format", "ensemble-take"},    {"version", kTakeFormatVersion},
          {"studio", m.studio_name},      {"fps", m.fps},
          {"frame_count", m.frame_count}, {"cameras", cameras},
          {"source", m.source},           {"finalized", m.finalized},
          {"recovered", m.recovered},     {"extra", m.extra}};
}

}  // namespace

struct TakeWriter::CameraFile {
  TakeCamera info;
  int fd = -1;
  std::set<std::int64_t> ok_frames;
  std::set<std::int64_t> written;
};

const TakeCamera* TakeManifest::Find(CameraId id) const {
  for (const auto& c : cameras) {
    if (c.id == id) return &c;
  }
  return nullptr;
}

std::string TakeCameraFileName(CameraId id) {
  return "cameras/" + ToString(id) + ".frames";
}

Status WriteTakeManifest(const std::string& dir, const TakeManifest& manifest) {
  const fs::path final_path = fs::path(dir) / "take.json";
  const fs::path tmp_path = fs::path(dir) / "take.json.tmp";
  {
    std::ofstream out(tmp_path);
    if (!out) return IoError("cannot write '" + tmp_path.string() + "'");
    out << ToJson(manifest).dump(2) << "\n";
    if (!out.flush()) return IoError("cannot write '" + tmp_path.string() + "' (disk full?)");
  }
  std::error_code ec;
  fs::rename(tmp_path, final_path, ec);  // atomic: a reader sees the old or the new manifest
  if (ec) return IoError("cannot replace '" + final_path.string() + "': " + ec.message());
  return Status::Ok();
}

Result<TakeManifest> ReadTakeManifest(const std::string& dir) {
  const fs::path path = fs::path(dir) / "take.json";
  std::ifstream in(path);
  if (!in) {
    return NotFound("'" + dir + "' is not a take: it has no take.json (is the path right?)");
  }
  const nlohmann::json j = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
  const std::string where = path.string() + ": ";
  if (j.is_discarded() || !j.is_object()) {
    return DataLoss(where + "not valid JSON; `ensemble take recover` rebuilds it from the frames");
  }
  if (j.value("format", "") != "ensemble-take")
    return InvalidArgument(where + "not an Ensemble take manifest");
  if (j.value("version", 0) != kTakeFormatVersion) {
    return InvalidArgument(where + "take format version " + std::to_string(j.value("version", 0)) +
                           " is not supported by this build (" +
                           std::to_string(kTakeFormatVersion) + ")");
  }
  try {
    TakeManifest m;
    m.studio_name = j.at("studio").get<std::string>();
    m.fps = j.at("fps").get<double>();
    m.frame_count = j.at("frame_count").get<std::int64_t>();
    m.source = j.value("source", "");
    m.finalized = j.value("finalized", false);
    m.recovered = j.value("recovered", false);
    m.extra = j.value("extra", nlohmann::json::object());
    for (const auto& c : j.at("cameras")) {
      TakeCamera camera;
      const int id = c.at("id").get<int>();
      if (id < 0 || id > 65535) return InvalidArgument(where + "camera id out of range");
      camera.id = CameraId(static_cast<std::uint16_t>(id));
      camera.width_px = c.at("width").get<int>();
      camera.height_px = c.at("height").get<int>();
      const auto format = PixelFormatFromName(c.at("pixel_format").get<std::string>());
      if (!format) return InvalidArgument(where + "unknown pixel format of " + ToString(camera.id));
      camera.pixel_format = *format;
      camera.frames = c.value("frames", std::int64_t{0});
      camera.missing = c.value("missing", std::vector<std::int64_t>{});
      m.cameras.push_back(camera);
    }
    return m;
  } catch (const nlohmann::json::exception& e) {
    return DataLoss(where + "malformed manifest: " + e.what());
  }
}

Result<std::unique_ptr<TakeWriter>> TakeWriter::Create(const std::string& dir,
                                                       TakeManifest manifest,
                                                       const StudioCalibration* calibration) {
  if (fs::exists(fs::path(dir) / "take.json")) {
    return Status(StatusCode::kAlreadyExists,
                  "'" + dir + "' already holds a take; choose another directory or remove it");
  }
  if (manifest.cameras.empty()) return InvalidArgument("a take needs at least one camera");
  std::error_code ec;
  fs::create_directories(fs::path(dir) / "cameras", ec);
  if (ec) return IoError("cannot create take directory '" + dir + "': " + ec.message());
  std::unique_ptr<TakeWriter> writer(new TakeWriter());
  writer->dir_ = dir;
  manifest.finalized = false;
  for (const TakeCamera& camera : manifest.cameras) {
    auto file = std::make_unique<CameraFile>();
    file->info = camera;
    const std::string path = (fs::path(dir) / TakeCameraFileName(camera.id)).string();
    file->fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_APPEND | O_CLOEXEC, 0644);
    if (file->fd < 0) return IoError("cannot create '" + path + "': " + ErrnoText());
    if (!writer->files_.emplace(camera.id, std::move(file)).second) {
      return InvalidArgument("camera " + ToString(camera.id) + " is listed twice in the take");
    }
  }
  writer->manifest_ = std::move(manifest);
  if (calibration != nullptr) {
    ENSEMBLE_RETURN_IF_ERROR(
        WriteCalibration(*calibration, (fs::path(dir) / "calibration.yaml").string()));
  }
  ENSEMBLE_RETURN_IF_ERROR(WriteTakeManifest(dir, writer->manifest_));
  return writer;
}

TakeWriter::~TakeWriter() {
  for (auto& [id, file] : files_) {
    if (file->fd >= 0) ::close(file->fd);
  }
}

Status TakeWriter::Append(FrameIndex frame_index, const Frame& frame) {
  if (finalized_) return FailedPrecondition("the take is finalized; no more frames can be added");
  const auto it = files_.find(frame.meta.camera_id);
  if (it == files_.end()) {
    return InvalidArgument(ToString(frame.meta.camera_id) + " is not a camera of this take");
  }
  CameraFile& file = *it->second;
  if (frame.image.width_px() != file.info.width_px ||
      frame.image.height_px() != file.info.height_px ||
      frame.image.format() != file.info.pixel_format) {
    return InvalidArgument(
        ToString(frame.meta.camera_id) + ": frame is " + std::to_string(frame.image.width_px()) +
        "x" + std::to_string(frame.image.height_px()) + " " +
        std::string(PixelFormatName(frame.image.format())) + ", the take records this camera at " +
        std::to_string(file.info.width_px) + "x" + std::to_string(file.info.height_px) + " " +
        std::string(PixelFormatName(file.info.pixel_format)));
  }
  if (frame_index.value() < 0) return InvalidArgument("negative frame index");
  if (!file.written.insert(frame_index.value()).second) {
    return InvalidArgument(ToString(frame.meta.camera_id) + " already has " +
                           ToString(frame_index));
  }
  RecordHeader h;
  h.camera_id = frame.meta.camera_id;
  h.pixel_format = frame.image.format();
  h.width_px = static_cast<std::uint32_t>(frame.image.width_px());
  h.height_px = static_cast<std::uint32_t>(frame.image.height_px());
  h.frame_index = frame_index.value();
  h.meta = frame.meta;
  h.payload_bytes = frame.image.size_bytes();
  h.payload_crc = Crc32c(frame.image.bytes());
  std::uint8_t header[kFrameRecordHeaderBytes];
  EncodeHeader(h, header);
  // One writev-like sequence on an O_APPEND fd: a crash leaves at most a torn last record.
  for (auto [ptr, n] : {std::pair<const std::uint8_t*, std::size_t>{header, sizeof(header)},
                        {frame.image.data(), frame.image.size_bytes()}}) {
    while (n > 0) {
      const ssize_t wrote = ::write(file.fd, ptr, n);
      if (wrote < 0) {
        if (errno == EINTR) continue;
        return IoError("cannot write " + TakeCameraFileName(h.camera_id) + ": " + ErrnoText());
      }
      ptr += wrote;
      n -= static_cast<std::size_t>(wrote);
    }
  }
  if (frame.meta.status == FrameStatus::kOk) file.ok_frames.insert(frame_index.value());
  return Status::Ok();
}

Status TakeWriter::Finalize() {
  if (finalized_) return Status::Ok();
  std::map<CameraId, std::set<std::int64_t>> ok;
  for (auto& [id, file] : files_) {
    ok[id] = file->ok_frames;
    if (::fsync(file->fd) != 0)
      return IoError("cannot flush " + TakeCameraFileName(id) + ": " + ErrnoText());
    ::close(file->fd);
    file->fd = -1;
  }
  CountFrames(manifest_, ok);
  manifest_.finalized = true;
  finalized_ = true;
  return WriteTakeManifest(dir_, manifest_);
}

Result<std::unique_ptr<TakeReader>> TakeReader::Open(const std::string& dir) {
  ENSEMBLE_ASSIGN_OR_RETURN(TakeManifest manifest, ReadTakeManifest(dir));
  std::unique_ptr<TakeReader> reader(new TakeReader());
  reader->dir_ = dir;
  for (const TakeCamera& camera : manifest.cameras) {
    const std::string path = (fs::path(dir) / TakeCameraFileName(camera.id)).string();
    ENSEMBLE_ASSIGN_OR_RETURN(const ScanResult scan,
                              ScanCameraFile(path, /*verify_payloads=*/false));
    auto& offsets = reader->offsets_[camera.id];
    for (const auto& record : scan.records) {
      if (record.header.meta.status == FrameStatus::kOk)
        offsets[record.header.frame_index] = record.offset;
    }
  }
  reader->manifest_ = std::move(manifest);
  return reader;
}

TakeReader::~TakeReader() = default;

bool TakeReader::Has(CameraId camera, FrameIndex frame_index) const {
  const auto it = offsets_.find(camera);
  return it != offsets_.end() && it->second.count(frame_index.value()) > 0;
}

Result<Frame> TakeReader::Read(CameraId camera, FrameIndex frame_index) const {
  const auto it = offsets_.find(camera);
  if (it == offsets_.end())
    return NotFound(ToString(camera) + " is not a camera of take '" + dir_ + "'");
  const auto at = it->second.find(frame_index.value());
  if (at == it->second.end()) {
    return NotFound(ToString(camera) + " has no frame " + std::to_string(frame_index.value()) +
                    " in take '" + dir_ + "' (the take has " +
                    std::to_string(manifest_.frame_count) + " frames)");
  }
  const std::string path = (fs::path(dir_) / TakeCameraFileName(camera)).string();
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return IoError("cannot open '" + path + "': " + ErrnoText());
  std::uint8_t header_bytes[kFrameRecordHeaderBytes];
  Result<RecordHeader> header = DataLoss("short read");
  std::vector<std::uint8_t> payload;
  if (ReadAt(fd, at->second, header_bytes, sizeof(header_bytes))) {
    header = DecodeHeader(header_bytes);
    if (header.ok()) {
      payload.resize(header->payload_bytes);
      if (!ReadAt(fd, at->second + kFrameRecordHeaderBytes, payload.data(), payload.size())) {
        header = DataLoss("short read");
      }
    }
  }
  ::close(fd);
  const std::string where = path + " frame " + std::to_string(frame_index.value()) + ": ";
  if (!header.ok()) return header.status().WithContext(where);
  if (Crc32c(payload) != header->payload_crc) {
    return DataLoss(where + "payload checksum mismatch (the file is damaged)");
  }
  Frame frame;
  frame.meta = header->meta;
  ENSEMBLE_ASSIGN_OR_RETURN(
      frame.image,
      Image::FromBytes(static_cast<int>(header->width_px), static_cast<int>(header->height_px),
                       header->pixel_format, std::move(payload)));
  return frame;
}

Result<StudioCalibration> TakeReader::ReadCalibration() const {
  return ensemble::ReadCalibration((fs::path(dir_) / "calibration.yaml").string());
}

namespace {
Result<TakeScanReport> ScanTake(const std::string& dir, bool repair) {
  ENSEMBLE_ASSIGN_OR_RETURN(TakeManifest manifest, ReadTakeManifest(dir));
  TakeScanReport report;
  std::map<CameraId, std::set<std::int64_t>> ok;
  for (const TakeCamera& camera : manifest.cameras) {
    const std::string path = (fs::path(dir) / TakeCameraFileName(camera.id)).string();
    ENSEMBLE_ASSIGN_OR_RETURN(const ScanResult scan,
                              ScanCameraFile(path, /*verify_payloads=*/true));
    auto& frames = ok[camera.id];
    for (const auto& record : scan.records) {
      ++report.records;
      if (!record.payload_ok) {
        ++report.bad_records;
        report.problems.push_back(ToString(camera.id) + " frame " +
                                  std::to_string(record.header.frame_index) +
                                  ": payload checksum mismatch");
      } else if (record.header.meta.status == FrameStatus::kOk) {
        frames.insert(record.header.frame_index);
      }
    }
    if (scan.valid_bytes < scan.file_bytes) {
      report.torn_bytes += static_cast<std::int64_t>(scan.file_bytes - scan.valid_bytes);
      report.problems.push_back(ToString(camera.id) + ": " +
                                std::to_string(scan.file_bytes - scan.valid_bytes) +
                                " bytes after the last complete record" +
                                (repair ? " (cut off)" : " (run `ensemble take recover`)"));
      if (repair && ::truncate(path.c_str(), static_cast<off_t>(scan.valid_bytes)) != 0) {
        return IoError("cannot truncate '" + path + "': " + ErrnoText());
      }
    }
  }
  if (repair) {
    CountFrames(manifest, ok);
    manifest.finalized = true;
    manifest.recovered = true;
    ENSEMBLE_RETURN_IF_ERROR(WriteTakeManifest(dir, manifest));
  }
  return report;
}
}  // namespace

Result<TakeScanReport> VerifyTake(const std::string& dir) {
  return ScanTake(dir, /*repair=*/false);
}
Result<TakeScanReport> RecoverTake(const std::string& dir) {
  return ScanTake(dir, /*repair=*/true);
}

}  // namespace ensemble
