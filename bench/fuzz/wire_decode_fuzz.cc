// libFuzzer target for the wire decoder: the input is split into a metadata part and a payload
// part, and both decoders must return (a value or an error) without any invalid memory access.
#include <cstddef>
#include <cstdint>
#include <span>

#include "core/wire.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 2) return 0;
  // The first two bytes say where metadata ends and payload begins.
  const std::size_t split = std::min<std::size_t>(size - 2, data[0] | (data[1] << 8));
  const std::span<const std::uint8_t> all(data + 2, size - 2);
  const auto metadata = all.first(split);
  const auto payload = all.subspan(split);
  (void)ensemble::wire::PeekType(metadata);
  (void)ensemble::wire::DecodeFrame(metadata, payload);
  (void)ensemble::wire::DecodeJson(metadata, payload);
  return 0;
}
