#include "core/frame.h"

namespace ensemble {

std::string_view FrameStatusName(FrameStatus status) {
  switch (status) {
    case FrameStatus::kOk: return "ok";
    case FrameStatus::kMissingPackets: return "missing-packets";
    case FrameStatus::kTimeout: return "timeout";
    case FrameStatus::kSizeMismatch: return "size-mismatch";
    case FrameStatus::kAborted: return "aborted";
  }
  return "unknown";
}

}  // namespace ensemble
