// Sending and receiving wire messages over ZeroMQ sockets (any transport: inproc, ipc, tcp).
#pragma once

#include <chrono>
#include <optional>

#include <zmq.hpp>

#include "core/status.h"
#include "core/wire.h"

namespace ensemble {

// The two parts of a received message, as ZeroMQ buffers (no copy).
struct ReceivedMessage {
  zmq::message_t metadata;
  zmq::message_t payload;

  std::span<const std::uint8_t> metadata_bytes() const {
    return {static_cast<const std::uint8_t*>(metadata.data()), metadata.size()};
  }
  std::span<const std::uint8_t> payload_bytes() const {
    return {static_cast<const std::uint8_t*>(payload.data()), payload.size()};
  }
};

// Sends metadata and payload as one two-part message. With `dont_wait`, a full queue returns
// kUnavailable instead of blocking (real-time senders shed and count instead of waiting).
Status SendMessage(zmq::socket_t& socket, std::span<const std::uint8_t> metadata,
                   std::span<const std::uint8_t> payload, bool dont_wait = false);
inline Status SendMessage(zmq::socket_t& socket, const wire::EncodedMessage& message,
                          bool dont_wait = false) {
  return SendMessage(socket, message.metadata, message.payload, dont_wait);
}

// The same, taking the payload over instead of copying it: ZeroMQ frees it once sent (or when
// the send fails).
Status SendMessage(zmq::socket_t& socket, std::span<const std::uint8_t> metadata,
                   std::vector<std::uint8_t>&& payload, bool dont_wait = false);

// Waits up to `timeout` for one message; nullopt on timeout. A message that is not exactly two
// parts is consumed whole and returned as an error.
Result<std::optional<ReceivedMessage>> ReceiveMessage(zmq::socket_t& socket,
                                                      std::chrono::milliseconds timeout);

}  // namespace ensemble
