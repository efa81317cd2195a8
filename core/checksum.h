// CRC-32C (Castagnoli), the checksum of every recorded frame: hardware-accelerated (SSE4.2)
// where the CPU has it, a table otherwise; both give the same values.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

namespace ensemble {

// CRC-32C of `bytes`, continuing from `crc` (0 to start). Crc32c("123456789") == 0xE3069283.
std::uint32_t Crc32c(std::span<const std::uint8_t> bytes, std::uint32_t crc = 0);

}  // namespace ensemble
