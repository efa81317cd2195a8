// The wire format of ZeroMQ messages between Ensemble processes.
//
// Every message is two ZeroMQ parts: a small binary metadata part and a raw payload part.
//
//   metadata = header | body
//   header   = magic "ENSM" (4 bytes) | version u16 | type u16 | body_bytes u32   (little-endian)
//   body     = type-specific fields, little-endian, fixed layout per (version, type)
//
//   type 1, frame: camera_id u16 | pixel_format u8 | status u8 | width_px u32 | height_px u32 |
//                  trigger_index i64 | camera_frame_id u64 | device_ns i64 | host_ns i64 |
//                  exposure_host_ns i64 |
//                  exposure_us u32 | gain_db f32 | payload_bytes u64
//                  payload = the tightly packed pixels (width × height × bytes per pixel)
//   type 2, json:  subject_bytes u16 | subject (UTF-8, 1..64 bytes, [a-z0-9._-])
//                  payload = one JSON object, UTF-8, at most kMaxJsonPayloadBytes
//
// Decoding trusts nothing: every length, enum and size relation is checked before any byte is
// read, and a malformed message is an error value, never a crash (tests/core/wire_test.cc and the
// fuzz target bench/fuzz/wire_decode_fuzz.cc).
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/frame.h"
#include "core/status.h"

namespace ensemble::wire {

constexpr std::uint16_t kVersion = 2;  // 2: frames carry exposure_host_ns
constexpr std::size_t kHeaderBytes = 12;
constexpr std::size_t kFrameBodyBytes = 2 + 1 + 1 + 4 + 4 + 8 + 8 + 8 + 8 + 8 + 4 + 4 + 8;
constexpr std::uint32_t kMaxImageSidePx = 16384;
constexpr std::size_t kMaxJsonPayloadBytes = 1 << 20;
constexpr std::size_t kMaxSubjectBytes = 64;

enum class MessageType : std::uint16_t {
  kFrame = 1,
  kJson = 2,
};

// The two parts of a message, ready to send.
struct EncodedMessage {
  std::vector<std::uint8_t> metadata;
  std::vector<std::uint8_t> payload;
};

// The metadata part of a frame message whose payload is `frame.image.bytes()`.
std::vector<std::uint8_t> EncodeFrameMetadata(const Frame& frame);
// Metadata and a copy of the pixels.
EncodedMessage EncodeFrame(const Frame& frame);

// A JSON object under a subject ("health", "status", ...).
EncodedMessage EncodeJson(std::string_view subject, const nlohmann::json& object);

// The type named by a metadata part whose header is valid (magic, version, body length).
Result<MessageType> PeekType(std::span<const std::uint8_t> metadata);

// A frame, with its pixels copied out of `payload`.
Result<Frame> DecodeFrame(std::span<const std::uint8_t> metadata,
                          std::span<const std::uint8_t> payload);
// A frame whose image adopts `payload` without a copy; `payload_keeper` keeps it alive (the
// received message).
Result<Frame> DecodeFrame(std::span<const std::uint8_t> metadata,
                          std::span<const std::uint8_t> payload,
                          std::shared_ptr<const void> payload_keeper);

struct JsonMessage {
  std::string subject;
  nlohmann::json object;
};
Result<JsonMessage> DecodeJson(std::span<const std::uint8_t> metadata,
                               std::span<const std::uint8_t> payload);

}  // namespace ensemble::wire
