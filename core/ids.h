// Strong id and index types. A CameraId cannot be passed where a TakeId or a frame index is
// expected; none of them converts silently from or to a bare integer.
#pragma once

#include <compare>
#include <cstdint>
#include <functional>
#include <ostream>
#include <string>

namespace ensemble {

// A value of type Rep tagged with Tag, so that ids of different kinds do not mix.
template <typename Tag, typename Rep>
class StrongId {
 public:
  using rep_type = Rep;

  constexpr StrongId() = default;
  constexpr explicit StrongId(Rep value) : value_(value) {}

  constexpr Rep value() const { return value_; }

  friend constexpr auto operator<=>(const StrongId&, const StrongId&) = default;
  friend std::ostream& operator<<(std::ostream& out, const StrongId& id) {
    return out << Tag::kPrefix << +id.value_;
  }

 private:
  Rep value_{};
};

struct CameraIdTag {
  static constexpr const char* kPrefix = "cam";
};
struct TakeIdTag {
  static constexpr const char* kPrefix = "take";
};
struct TriggerIndexTag {
  static constexpr const char* kPrefix = "trigger#";
};
struct FrameIndexTag {
  static constexpr const char* kPrefix = "frame#";
};

// A camera of the studio, as numbered in the studio config (0..65535).
using CameraId = StrongId<CameraIdTag, std::uint16_t>;
// A recorded take.
using TakeId = StrongId<TakeIdTag, std::uint64_t>;
// The studio-wide frame number: the n-th trigger since the studio started (all cameras agree).
using TriggerIndex = StrongId<TriggerIndexTag, std::int64_t>;
// A frame's position within one take, from 0.
using FrameIndex = StrongId<FrameIndexTag, std::int64_t>;

// "cam3", "trigger#120": for messages and logs.
template <typename Tag, typename Rep>
std::string ToString(const StrongId<Tag, Rep>& id) {
  return std::string(Tag::kPrefix) + std::to_string(+id.value());
}

}  // namespace ensemble

template <typename Tag, typename Rep>
struct std::hash<ensemble::StrongId<Tag, Rep>> {
  std::size_t operator()(const ensemble::StrongId<Tag, Rep>& id) const noexcept {
    return std::hash<Rep>()(id.value());
  }
};
