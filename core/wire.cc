#include "core/wire.h"

#include <bit>
#include <cmath>
#include <cstring>

#include <nlohmann/json.hpp>

namespace ensemble::wire {

namespace {

constexpr std::uint8_t kMagic[4] = {'E', 'N', 'S', 'M'};

static_assert(std::endian::native == std::endian::little,
              "the wire format is little-endian; add byte swapping for this host");

class ByteWriter {
 public:
  explicit ByteWriter(std::vector<std::uint8_t>* out) : out_(out) {}
  template <typename T>
  void Put(T value) {
    std::uint8_t bytes[sizeof(T)];
    std::memcpy(bytes, &value, sizeof(T));
    out_->insert(out_->end(), bytes, bytes + sizeof(T));
  }
  void PutBytes(const void* data, std::size_t n) {
    const auto* p = static_cast<const std::uint8_t*>(data);
    out_->insert(out_->end(), p, p + n);
  }

 private:
  std::vector<std::uint8_t>* out_;
};

// Reads fixed-size fields; every read is bounds-checked by the caller's length check first.
class ByteReader {
 public:
  explicit ByteReader(std::span<const std::uint8_t> bytes) : bytes_(bytes) {}
  template <typename T>
  T Get() {
    ENSEMBLE_CHECK(offset_ + sizeof(T) <= bytes_.size(), "ByteReader read past the end");
    T value;
    std::memcpy(&value, bytes_.data() + offset_, sizeof(T));
    offset_ += sizeof(T);
    return value;
  }
  std::span<const std::uint8_t> GetBytes(std::size_t n) {
    ENSEMBLE_CHECK(offset_ + n <= bytes_.size(), "ByteReader read past the end");
    auto out = bytes_.subspan(offset_, n);
    offset_ += n;
    return out;
  }

 private:
  std::span<const std::uint8_t> bytes_;
  std::size_t offset_ = 0;
};

void PutHeader(ByteWriter& w, MessageType type, std::uint32_t body_bytes) {
  w.PutBytes(kMagic, sizeof(kMagic));
  w.Put<std::uint16_t>(kVersion);
  w.Put<std::uint16_t>(static_cast<std::uint16_t>(type));
  w.Put<std::uint32_t>(body_bytes);
}

struct Header {
  MessageType type;
  std::uint32_t body_bytes;
};

Result<Header> ParseHeader(std::span<const std::uint8_t> metadata) {
  if (metadata.size() < kHeaderBytes) {
    return InvalidArgument("message metadata is " + std::to_string(metadata.size()) +
                           " bytes, shorter than the " + std::to_string(kHeaderBytes) +
                           "-byte header: not an Ensemble message");
  }
  if (std::memcmp(metadata.data(), kMagic, sizeof(kMagic)) != 0) {
    return InvalidArgument(
        "message metadata does not start with \"ENSM\": not an Ensemble message");
  }
  ByteReader r(metadata.subspan(sizeof(kMagic)));
  const auto version = r.Get<std::uint16_t>();
  const auto type = r.Get<std::uint16_t>();
  const auto body_bytes = r.Get<std::uint32_t>();
  if (version != kVersion) {
    return InvalidArgument("message has wire version " + std::to_string(version) +
                           "; this build speaks version " + std::to_string(kVersion) +
                           ": run the same Ensemble version on every host");
  }
  if (type != static_cast<std::uint16_t>(MessageType::kFrame) &&
      type != static_cast<std::uint16_t>(MessageType::kJson)) {
    return InvalidArgument("unknown message type " + std::to_string(type));
  }
  if (body_bytes != metadata.size() - kHeaderBytes) {
    return InvalidArgument("message header announces a " + std::to_string(body_bytes) +
                           "-byte body but " + std::to_string(metadata.size() - kHeaderBytes) +
                           " bytes follow");
  }
  return Header{static_cast<MessageType>(type), body_bytes};
}

bool IsSubjectChar(char c) {
  return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '.' || c == '_' || c == '-';
}

}  // namespace

std::vector<std::uint8_t> EncodeFrameMetadata(const Frame& frame) {
  std::vector<std::uint8_t> out;
  out.reserve(kHeaderBytes + kFrameBodyBytes);
  ByteWriter w(&out);
  PutHeader(w, MessageType::kFrame, kFrameBodyBytes);
  const FrameMeta& m = frame.meta;
  w.Put<std::uint16_t>(m.camera_id.value());
  w.Put<std::uint8_t>(static_cast<std::uint8_t>(frame.image.format()));
  w.Put<std::uint8_t>(static_cast<std::uint8_t>(m.status));
  w.Put<std::uint32_t>(static_cast<std::uint32_t>(frame.image.width_px()));
  w.Put<std::uint32_t>(static_cast<std::uint32_t>(frame.image.height_px()));
  w.Put<std::int64_t>(m.trigger_index.value());
  w.Put<std::uint64_t>(m.camera_frame_id);
  w.Put<std::int64_t>(m.device_ns.ns());
  w.Put<std::int64_t>(m.host_ns.ns());
  w.Put<std::int64_t>(m.exposure_host_ns.ns());
  w.Put<std::uint32_t>(m.exposure_us);
  w.Put<float>(m.gain_db);
  w.Put<std::uint64_t>(frame.image.size_bytes());
  ENSEMBLE_CHECK(out.size() == kHeaderBytes + kFrameBodyBytes, "frame metadata layout");
  return out;
}

EncodedMessage EncodeFrame(const Frame& frame) {
  const auto pixels = frame.image.bytes();
  return {EncodeFrameMetadata(frame), std::vector<std::uint8_t>(pixels.begin(), pixels.end())};
}

EncodedMessage EncodeJson(std::string_view subject, const nlohmann::json& object) {
  ENSEMBLE_CHECK(!subject.empty() && subject.size() <= kMaxSubjectBytes, "subject size");
  EncodedMessage msg;
  ByteWriter w(&msg.metadata);
  PutHeader(w, MessageType::kJson, static_cast<std::uint32_t>(2 + subject.size()));
  w.Put<std::uint16_t>(static_cast<std::uint16_t>(subject.size()));
  w.PutBytes(subject.data(), subject.size());
  const std::string text = object.dump();
  msg.payload.assign(text.begin(), text.end());
  return msg;
}

Result<MessageType> PeekType(std::span<const std::uint8_t> metadata) {
  ENSEMBLE_ASSIGN_OR_RETURN(const Header header, ParseHeader(metadata));
  return header.type;
}

Result<Frame> DecodeFrame(std::span<const std::uint8_t> metadata,
                          std::span<const std::uint8_t> payload) {
  return DecodeFrame(metadata, payload, nullptr);
}

Result<Frame> DecodeFrame(std::span<const std::uint8_t> metadata,
                          std::span<const std::uint8_t> payload,
                          std::shared_ptr<const void> payload_keeper) {
  ENSEMBLE_ASSIGN_OR_RETURN(const Header header, ParseHeader(metadata));
  if (header.type != MessageType::kFrame) {
    return InvalidArgument("expected a frame message, got message type " +
                           std::to_string(static_cast<int>(header.type)));
  }
  if (header.body_bytes != kFrameBodyBytes) {
    return InvalidArgument("frame metadata body is " + std::to_string(header.body_bytes) +
                           " bytes; version " + std::to_string(kVersion) + " frames have " +
                           std::to_string(kFrameBodyBytes));
  }
  ByteReader r(metadata.subspan(kHeaderBytes));
  Frame frame;
  FrameMeta& m = frame.meta;
  m.camera_id = CameraId(r.Get<std::uint16_t>());
  const auto format = r.Get<std::uint8_t>();
  const auto status = r.Get<std::uint8_t>();
  const auto width = r.Get<std::uint32_t>();
  const auto height = r.Get<std::uint32_t>();
  m.trigger_index = TriggerIndex(r.Get<std::int64_t>());
  m.camera_frame_id = r.Get<std::uint64_t>();
  m.device_ns = DeviceNs(r.Get<std::int64_t>());
  m.host_ns = HostNs(r.Get<std::int64_t>());
  m.exposure_host_ns = HostNs(r.Get<std::int64_t>());
  m.exposure_us = r.Get<std::uint32_t>();
  m.gain_db = r.Get<float>();
  const auto payload_bytes = r.Get<std::uint64_t>();

  const std::string where = "frame message from " + ToString(m.camera_id) + ": ";
  if (!IsValidPixelFormat(format)) {
    return InvalidArgument(where + "unknown pixel format code " + std::to_string(format));
  }
  if (status > kMaxFrameStatus) {
    return InvalidArgument(where + "unknown frame status code " + std::to_string(status));
  }
  if (width == 0 || height == 0 || width > kMaxImageSidePx || height > kMaxImageSidePx) {
    return InvalidArgument(where + "image size " + std::to_string(width) + "x" +
                           std::to_string(height) + " outside 1.." +
                           std::to_string(kMaxImageSidePx) + " per side");
  }
  if (m.trigger_index.value() < 0) {
    return InvalidArgument(where + "negative trigger index " +
                           std::to_string(m.trigger_index.value()));
  }
  if (!std::isfinite(m.gain_db)) return InvalidArgument(where + "gain is not finite");
  const auto pixel_format = static_cast<PixelFormat>(format);
  const std::uint64_t expected =
      std::uint64_t{width} * height * static_cast<std::uint64_t>(BytesPerPixel(pixel_format));
  if (payload_bytes != expected) {
    return InvalidArgument(
        where + "metadata announces " + std::to_string(payload_bytes) + " payload bytes but a " +
        std::to_string(width) + "x" + std::to_string(height) + " " +
        std::string(PixelFormatName(pixel_format)) + " image has " + std::to_string(expected));
  }
  if (payload.size() != expected) {
    return InvalidArgument(where + "payload part is " + std::to_string(payload.size()) +
                           " bytes, expected " + std::to_string(expected));
  }
  m.status = static_cast<FrameStatus>(status);
  if (payload_keeper) {
    ENSEMBLE_ASSIGN_OR_RETURN(
        frame.image, Image::Adopt(static_cast<int>(width), static_cast<int>(height), pixel_format,
                                  payload, std::move(payload_keeper)));
  } else {
    ENSEMBLE_ASSIGN_OR_RETURN(
        frame.image,
        Image::FromBytes(static_cast<int>(width), static_cast<int>(height), pixel_format,
                         std::vector<std::uint8_t>(payload.begin(), payload.end())));
  }
  return frame;
}

Result<JsonMessage> DecodeJson(std::span<const std::uint8_t> metadata,
                               std::span<const std::uint8_t> payload) {
  ENSEMBLE_ASSIGN_OR_RETURN(const Header header, ParseHeader(metadata));
  if (header.type != MessageType::kJson) {
    return InvalidArgument("expected a JSON message, got message type " +
                           std::to_string(static_cast<int>(header.type)));
  }
  if (header.body_bytes < 2) return InvalidArgument("JSON message metadata has no subject length");
  ByteReader r(metadata.subspan(kHeaderBytes));
  const auto subject_bytes = r.Get<std::uint16_t>();
  if (subject_bytes == 0 || subject_bytes > kMaxSubjectBytes ||
      header.body_bytes != 2u + subject_bytes) {
    return InvalidArgument("JSON message subject length " + std::to_string(subject_bytes) +
                           " does not fit its metadata (1.." + std::to_string(kMaxSubjectBytes) +
                           " bytes)");
  }
  const auto subject_span = r.GetBytes(subject_bytes);
  JsonMessage msg;
  msg.subject.assign(subject_span.begin(), subject_span.end());
  for (char c : msg.subject) {
    if (!IsSubjectChar(c))
      return InvalidArgument("JSON message subject has a character outside [a-z0-9._-]");
  }
  if (payload.size() > kMaxJsonPayloadBytes) {
    return InvalidArgument("JSON payload of " + std::to_string(payload.size()) +
                           " bytes exceeds the " + std::to_string(kMaxJsonPayloadBytes) +
                           "-byte limit");
  }
  msg.object = nlohmann::json::parse(payload.begin(), payload.end(), /*cb=*/nullptr,
                                     /*allow_exceptions=*/false);
  if (msg.object.is_discarded()) {
    return InvalidArgument("JSON message '" + msg.subject +
                           "' has a payload that is not valid JSON");
  }
  if (!msg.object.is_object()) {
    return InvalidArgument("JSON message '" + msg.subject + "' payload must be a JSON object");
  }
  return msg;
}

}  // namespace ensemble::wire
