#include "core/wire.h"

#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/transport.h"

namespace ensemble {
namespace {

using ::testing::HasSubstr;

Frame MakeFrame(int w, int h, PixelFormat format, std::uint32_t seed) {
  Frame frame;
  frame.meta.camera_id = CameraId(7);
  frame.meta.trigger_index = TriggerIndex(123456789);
  frame.meta.camera_frame_id = 65535;
  frame.meta.device_ns = DeviceNs(-42);  // device clocks may start anywhere
  frame.meta.host_ns = HostNs(1'700'000'000'123'456'789);
  frame.meta.status = FrameStatus::kMissingPackets;
  frame.meta.exposure_us = 1000;
  frame.meta.gain_db = 3.5f;
  frame.image = Image(w, h, format);
  std::mt19937 rng(seed);
  for (std::size_t i = 0; i < frame.image.size_bytes(); ++i) frame.image.data()[i] = rng() & 0xff;
  return frame;
}

TEST(Wire, FrameRoundTripsBitExactly) {
  for (PixelFormat format : {PixelFormat::kMono8, PixelFormat::kBayerGR8, PixelFormat::kRGB8}) {
    const Frame frame = MakeFrame(64, 48, format, 1);
    const wire::EncodedMessage msg = wire::EncodeFrame(frame);
    EXPECT_EQ(msg.metadata.size(), wire::kHeaderBytes + wire::kFrameBodyBytes);
    EXPECT_EQ(wire::PeekType(msg.metadata).value(), wire::MessageType::kFrame);
    const auto decoded = wire::DecodeFrame(msg.metadata, msg.payload);
    ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
    EXPECT_EQ(decoded->meta, frame.meta);
    EXPECT_EQ(decoded->image.format(), format);
    EXPECT_EQ(decoded->image.width_px(), 64);
    EXPECT_TRUE(SamePixels(decoded->image, frame.image));
  }
}

TEST(Wire, JsonRoundTrips) {
  const nlohmann::json health = {{"camera", 3}, {"fps", 24.98}, {"lost", 0}};
  const auto msg = wire::EncodeJson("health", health);
  const auto decoded = wire::DecodeJson(msg.metadata, msg.payload);
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  EXPECT_EQ(decoded->subject, "health");
  EXPECT_EQ(decoded->object, health);
  EXPECT_FALSE(wire::DecodeFrame(msg.metadata, msg.payload).ok());
}

TEST(Wire, RejectsMalformedHeaders) {
  const Frame frame = MakeFrame(8, 8, PixelFormat::kMono8, 2);
  const auto good = wire::EncodeFrame(frame);
  auto with = [&](std::size_t offset, std::uint8_t value) {
    auto meta = good.metadata;
    meta[offset] = value;
    return wire::DecodeFrame(meta, good.payload).status().message();
  };
  EXPECT_THAT(with(0, 'X'), HasSubstr("not an Ensemble message"));
  EXPECT_THAT(with(4, 3), HasSubstr("wire version 3"));
  EXPECT_THAT(with(6, 9), HasSubstr("unknown message type 9"));
  EXPECT_THAT(with(8, 1), HasSubstr("-byte body but"));
  EXPECT_THAT(with(14, 99), HasSubstr("unknown pixel format code 99"));
  EXPECT_THAT(with(15, 17), HasSubstr("unknown frame status"));
  EXPECT_THAT(with(16, 0), HasSubstr("image size 0x8"));
  EXPECT_THAT(with(20, 9), HasSubstr("payload bytes but a 8x9 Mono8 image has 72"));
  // Trigger index (offset 24, int64): the sign byte.
  EXPECT_THAT(with(31, 0x80), HasSubstr("negative trigger index"));
  std::vector<std::uint8_t> short_payload(good.payload.begin(), good.payload.end() - 1);
  EXPECT_THAT(wire::DecodeFrame(good.metadata, short_payload).status().message(),
              HasSubstr("payload part is 63 bytes, expected 64"));
}

TEST(Wire, RejectsEveryTruncation) {
  const auto good = wire::EncodeFrame(MakeFrame(8, 8, PixelFormat::kMono8, 3));
  for (std::size_t n = 0; n < good.metadata.size(); ++n) {
    std::vector<std::uint8_t> cut(good.metadata.begin(), good.metadata.begin() + n);
    EXPECT_FALSE(wire::DecodeFrame(cut, good.payload).ok()) << n;
    EXPECT_FALSE(wire::PeekType(cut).ok()) << n;
  }
  const auto json = wire::EncodeJson("status", {{"a", 1}});
  for (std::size_t n = 0; n < json.metadata.size(); ++n) {
    std::vector<std::uint8_t> cut(json.metadata.begin(), json.metadata.begin() + n);
    EXPECT_FALSE(wire::DecodeJson(cut, json.payload).ok()) << n;
  }
  for (std::size_t n = 0; n < json.payload.size(); ++n) {
    std::vector<std::uint8_t> cut(json.payload.begin(), json.payload.begin() + n);
    EXPECT_FALSE(wire::DecodeJson(json.metadata, cut).ok()) << n;
  }
}

TEST(Wire, JsonMessagesMustBeObjectsUnderAValidSubject) {
  auto msg = wire::EncodeJson("health", {{"a", 1}});
  const std::string array = "[1,2]";
  EXPECT_THAT(wire::DecodeJson(msg.metadata, std::vector<std::uint8_t>(array.begin(), array.end()))
                  .status()
                  .message(),
              HasSubstr("must be a JSON object"));
  msg.metadata[wire::kHeaderBytes + 2] = 'H';
  EXPECT_THAT(wire::DecodeJson(msg.metadata, msg.payload).status().message(),
              HasSubstr("outside [a-z0-9._-]"));
}

// Random corruption of valid messages: every outcome is a value (and ASan sees no bad read).
TEST(Wire, RandomCorruptionNeverCrashes) {
  std::mt19937 rng(7);
  const auto frame_msg = wire::EncodeFrame(MakeFrame(16, 4, PixelFormat::kBayerRG8, 4));
  const auto json_msg = wire::EncodeJson("health", {{"fps", 25}, {"cams", {1, 2, 3}}});
  int accepted = 0;
  for (int i = 0; i < 20000; ++i) {
    const auto& base = (i % 2 == 0) ? frame_msg : json_msg;
    auto meta = base.metadata;
    auto payload = base.payload;
    const int flips = 1 + static_cast<int>(rng() % 4);
    for (int f = 0; f < flips; ++f) {
      if (rng() % 2 == 0 && !meta.empty())
        meta[rng() % meta.size()] = rng() & 0xff;
      else if (!payload.empty())
        payload[rng() % payload.size()] = rng() & 0xff;
    }
    if (rng() % 8 == 0) meta.resize(rng() % (meta.size() + 8));
    const auto f = wire::DecodeFrame(meta, payload);
    const auto j = wire::DecodeJson(meta, payload);
    accepted += f.ok() + j.ok();
  }
  // Corrupting pixels keeps a frame valid, so some corrupted messages decode; most headers do not.
  EXPECT_GT(accepted, 0);
  EXPECT_LT(accepted, 20000);
}

TEST(Transport, FrameTravelsOverZeroMqInproc) {
  zmq::context_t context(1);
  zmq::socket_t push(context, zmq::socket_type::push);
  zmq::socket_t pull(context, zmq::socket_type::pull);
  pull.bind("inproc://wire-test");
  push.connect("inproc://wire-test");
  const Frame frame = MakeFrame(320, 240, PixelFormat::kBayerGR8, 5);
  ASSERT_TRUE(SendMessage(push, wire::EncodeFrame(frame)).ok());
  const auto received = ReceiveMessage(pull, std::chrono::milliseconds(2000));
  ASSERT_TRUE(received.ok()) << received.status().ToString();
  ASSERT_TRUE(received->has_value());
  const auto decoded =
      wire::DecodeFrame((*received)->metadata_bytes(), (*received)->payload_bytes());
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  EXPECT_EQ(decoded->meta, frame.meta);
  EXPECT_TRUE(SamePixels(decoded->image, frame.image));

  // Nothing more: a timeout is an empty optional, not an error.
  const auto nothing = ReceiveMessage(pull, std::chrono::milliseconds(10));
  ASSERT_TRUE(nothing.ok());
  EXPECT_FALSE(nothing->has_value());

  // A three-part message is consumed and rejected.
  push.send(zmq::str_buffer("a"), zmq::send_flags::sndmore);
  push.send(zmq::str_buffer("b"), zmq::send_flags::sndmore);
  push.send(zmq::str_buffer("c"), zmq::send_flags::none);
  const auto three = ReceiveMessage(pull, std::chrono::milliseconds(2000));
  ASSERT_FALSE(three.ok());
  EXPECT_THAT(three.status().message(), HasSubstr("3-part message"));
}

}  // namespace
}  // namespace ensemble

namespace ensemble {
namespace {

TEST(Transport, TakingThePayloadOverSendsTheSameBytes) {
  zmq::context_t context(1);
  zmq::socket_t push(context, zmq::socket_type::push);
  zmq::socket_t pull(context, zmq::socket_type::pull);
  pull.bind("inproc://wire-test-owned");
  push.connect("inproc://wire-test-owned");
  Frame frame = MakeFrame(64, 32, PixelFormat::kMono8, 9);
  const Image expected = frame.image;
  const std::vector<std::uint8_t> metadata = wire::EncodeFrameMetadata(frame);
  ASSERT_TRUE(SendMessage(push, metadata, std::move(frame.image).ReleaseBytes()).ok());
  EXPECT_TRUE(frame.image.empty());
  const auto received = ReceiveMessage(pull, std::chrono::milliseconds(2000));
  ASSERT_TRUE(received.ok() && received->has_value());
  const auto decoded =
      wire::DecodeFrame((*received)->metadata_bytes(), (*received)->payload_bytes());
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  EXPECT_TRUE(SamePixels(decoded->image, expected));
}

}  // namespace
}  // namespace ensemble
