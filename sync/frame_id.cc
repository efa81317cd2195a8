#include "sync/frame_id.h"

#include <algorithm>
#include <cmath>

#include "core/status.h"

namespace ensemble::sync {

FrameIdUnwrapper::FrameIdUnwrapper(int bits, bool zero_is_invalid)
    : zero_is_invalid_(zero_is_invalid) {
  ENSEMBLE_CHECK(bits >= 8 && bits <= 64, "frame id width ", bits);
  const std::uint64_t range = bits == 64 ? 0 : (std::uint64_t{1} << bits);  // 0 means 2^64
  modulus_ = zero_is_invalid ? range - 1 : range;
}

std::optional<UnwrappedFrameId> FrameIdUnwrapper::Push(
    std::uint64_t raw_id, std::optional<std::int64_t> expected_advance) {
  // Position in the cycle of valid ids: 0 .. modulus-1 (modulus 0 stands for 2^64).
  if (zero_is_invalid_ && raw_id == 0) return std::nullopt;  // not a valid id
  const std::uint64_t position = zero_is_invalid_ ? raw_id - 1 : raw_id;
  if (modulus_ != 0 && position >= modulus_) return std::nullopt;  // wider than the counter
  UnwrappedFrameId out;
  if (!started_) {
    started_ = true;
    last_raw_ = position;
    return out;
  }
  const std::uint64_t forward =
      modulus_ == 0 ? position - last_raw_ : (position + modulus_ - last_raw_) % modulus_;
  if (forward == 0) return std::nullopt;  // the same frame again
  const std::uint64_t backward = modulus_ == 0 ? last_raw_ - position : modulus_ - forward;
  if (backward < static_cast<std::uint64_t>(kReorderWindow)) return std::nullopt;
  bool gap = true;
  if (expected_advance) {
    const auto expected = static_cast<double>(std::max<std::int64_t>(1, *expected_advance));
    gap = std::abs(static_cast<double>(forward) - expected) <= std::max(2.0, 0.5 * expected);
  } else {
    gap = forward <= backward;
  }
  std::uint64_t advance = forward;
  if (!gap) {
    out.restarted = true;
    advance = expected_advance
                  ? static_cast<std::uint64_t>(std::max<std::int64_t>(1, *expected_advance))
                  : 1;
  }
  out.skipped = gap ? static_cast<std::int64_t>(forward) - 1 : 0;
  count_ += static_cast<std::int64_t>(advance);
  last_raw_ = position;
  out.count = count_;
  return out;
}

}  // namespace ensemble::sync
