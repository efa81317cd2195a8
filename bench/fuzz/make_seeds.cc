// Writes valid messages as seed inputs for the fuzzer (same layout: u16 split | metadata |
// payload).
#include <fstream>
#include <iostream>
#include <string>

#include "core/wire.h"

namespace {
void WriteSeed(const std::string& path, const ensemble::wire::EncodedMessage& msg) {
  std::ofstream out(path, std::ios::binary);
  const auto split = static_cast<std::uint16_t>(msg.metadata.size());
  out.put(static_cast<char>(split & 0xff)).put(static_cast<char>(split >> 8));
  out.write(reinterpret_cast<const char*>(msg.metadata.data()),
            static_cast<std::streamsize>(msg.metadata.size()));
  out.write(reinterpret_cast<const char*>(msg.payload.data()),
            static_cast<std::streamsize>(msg.payload.size()));
}
}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: make_seeds DIR\n";
    return 2;
  }
  const std::string dir = argv[1];
  using namespace ensemble;
  for (PixelFormat format : {PixelFormat::kMono8, PixelFormat::kBayerGR8, PixelFormat::kRGB8}) {
    Frame frame;
    frame.meta.camera_id = CameraId(3);
    frame.meta.trigger_index = TriggerIndex(42);
    frame.image = Image(4, 2, format);
    WriteSeed(dir + "/frame_" + std::string(PixelFormatName(format)), wire::EncodeFrame(frame));
  }
  WriteSeed(dir + "/json_health", wire::EncodeJson("health", {{"fps", 25.0}, {"lost", {1, 2}}}));
  return 0;
}
