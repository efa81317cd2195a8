// Camera frame counters as cameras send them (16-bit block ids on GigE Vision 1.x, which wrap
// every ~43.7 min at 25 Hz and skip 0), unwrapped into a 64-bit count per camera.
#pragma once

#include <cstdint>
#include <optional>

namespace ensemble::sync {

struct UnwrappedFrameId {
  std::int64_t count = 0;    // increases by one per frame the camera produced
  std::int64_t skipped = 0;  // frames the camera produced that never arrived, before this one
  bool restarted = false;    // the id went backwards: the camera restarted its counter
};

class FrameIdUnwrapper {
 public:
  // `bits`: the width of the camera's counter (16 for GigE Vision 1.x block ids, 64 for U3V);
  // `zero_is_invalid`: the counter goes max → 1 (GigE Vision), not max → 0.
  explicit FrameIdUnwrapper(int bits = 16, bool zero_is_invalid = true);

  // The next frame's id (nullopt for an invalid id: 0 where zero is invalid, or one wider than
  // the counter). Ids that go backwards by less than `kReorderWindow` are duplicates or
  // reordered frames and return nullopt. A jump is read as a gap of lost frames when it agrees
  // with `expected_advance` (frames since the last id, from the timestamps), else as a restart of
  // the camera's counter; without the hint, jumps of more than half the cycle are restarts.
  std::optional<UnwrappedFrameId> Push(std::uint64_t raw_id,
                                       std::optional<std::int64_t> expected_advance = std::nullopt);

  static constexpr std::int64_t kReorderWindow = 64;

 private:
  std::uint64_t modulus_;  // distinct valid ids
  bool zero_is_invalid_;
  bool started_ = false;
  std::uint64_t last_raw_ = 0;
  std::int64_t count_ = 0;
};

}  // namespace ensemble::sync
