#include "core/transport.h"

#include <vector>

namespace ensemble {

Status SendMessage(zmq::socket_t& socket, std::span<const std::uint8_t> metadata,
                   std::span<const std::uint8_t> payload, bool dont_wait) {
  const zmq::send_flags wait = dont_wait ? zmq::send_flags::dontwait : zmq::send_flags::none;
  try {
    if (!socket.send(zmq::const_buffer(metadata.data(), metadata.size()),
                     wait | zmq::send_flags::sndmore)) {
      return Unavailable("send queue is full (the receiver is not keeping up)");
    }
    // Once the first part is queued, the second is sent blocking so no half message is left.
    if (!socket.send(zmq::const_buffer(payload.data(), payload.size()), zmq::send_flags::none)) {
      return Internal("ZeroMQ refused the payload part after accepting the metadata part");
    }
  } catch (const zmq::error_t& e) {
    return Unavailable(std::string("ZeroMQ send failed: ") + e.what());
  }
  return Status::Ok();
}

Status SendMessage(zmq::socket_t& socket, std::span<const std::uint8_t> metadata,
                   std::vector<std::uint8_t>&& payload, bool dont_wait) {
  const zmq::send_flags wait = dont_wait ? zmq::send_flags::dontwait : zmq::send_flags::none;
  auto* owned = new std::vector<std::uint8_t>(std::move(payload));
  zmq::message_t payload_part(
      owned->data(), owned->size(),
      [](void*, void* hint) { delete static_cast<std::vector<std::uint8_t>*>(hint); }, owned);
  try {
    if (!socket.send(zmq::const_buffer(metadata.data(), metadata.size()),
                     wait | zmq::send_flags::sndmore)) {
      return Unavailable("send queue is full (the receiver is not keeping up)");
    }
    if (!socket.send(payload_part, zmq::send_flags::none)) {
      return Internal("ZeroMQ refused the payload part after accepting the metadata part");
    }
  } catch (const zmq::error_t& e) {
    return Unavailable(std::string("ZeroMQ send failed: ") + e.what());
  }
  return Status::Ok();
}

Result<std::optional<ReceivedMessage>> ReceiveMessage(zmq::socket_t& socket,
                                                      std::chrono::milliseconds timeout) {
  try {
    zmq::pollitem_t item{socket.handle(), 0, ZMQ_POLLIN, 0};
    if (zmq::poll(&item, 1, timeout) == 0) return std::optional<ReceivedMessage>();
    std::vector<zmq::message_t> parts;
    while (true) {
      zmq::message_t part;
      if (!socket.recv(part, zmq::recv_flags::dontwait)) break;
      const bool more = part.more();
      parts.push_back(std::move(part));
      if (!more) break;
    }
    if (parts.size() != 2) {
      return InvalidArgument("received a " + std::to_string(parts.size()) +
                             "-part message; Ensemble messages have exactly 2 parts");
    }
    return std::optional<ReceivedMessage>(
        ReceivedMessage{std::move(parts[0]), std::move(parts[1])});
  } catch (const zmq::error_t& e) {
    return Unavailable(std::string("ZeroMQ receive failed: ") + e.what());
  }
}

}  // namespace ensemble
