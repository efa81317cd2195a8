#include "sync/assembler.h"

#include <algorithm>
#include <set>

namespace ensemble::sync {

namespace {
// Appends `value` to a window of the last 64 values and returns the window's median.
std::int64_t UpdateMedian(std::deque<std::int64_t>& window, std::int64_t value) {
  window.push_back(value);
  if (window.size() > 64) window.pop_front();
  std::vector<std::int64_t> sorted(window.begin(), window.end());
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  return sorted[sorted.size() / 2];
}
}  // namespace

Status AssemblerOptions::Validate() const {
  if (cameras.empty()) return InvalidArgument("frame-set assembly needs at least one camera");
  if (std::set<CameraId>(cameras.begin(), cameras.end()).size() != cameras.size()) {
    return InvalidArgument("frame-set assembly: a camera is listed twice");
  }
  if (period_ns <= 0 || deadline_ns <= 0)
    return InvalidArgument("period and deadline must be positive");
  if (max_pending_sets < 1) return InvalidArgument("max_pending_sets must be at least 1");
  return Status::Ok();
}

FrameSetAssembler::FrameSetAssembler(AssemblerOptions options, EmitFn emit, TimeFn time_of)
    : options_(std::move(options)), emit_(std::move(emit)), time_of_(std::move(time_of)) {
  ENSEMBLE_CHECK(options_.Validate().ok(), options_.Validate().message());
  if (!time_of_) {
    time_of_ = [](const Frame& f) {
      return f.meta.exposure_host_ns.ns() != 0 ? f.meta.exposure_host_ns.ns() : f.meta.host_ns.ns();
    };
  }
  for (CameraId id : options_.cameras) stats_.missing_per_camera[id] = 0;
}

std::size_t FrameSetAssembler::Resolve(std::int64_t trigger, const Pending& p,
                                       std::map<CameraId, int>* chosen) const {
  const std::int64_t expected = time_phase_ns_ + trigger * options_.period_ns;
  std::size_t resolved = 0;
  for (const auto& [id, frames] : p.candidates) {
    int best = -1;
    std::int64_t best_distance = options_.period_ns / 2;
    for (std::size_t k = 0; k < frames.size(); ++k) {
      const std::int64_t distance = std::llabs(time_of_(frames[k]) - expected);
      if (distance <= best_distance) {
        best_distance = distance;
        best = static_cast<int>(k);
      }
    }
    if (chosen) (*chosen)[id] = best;
    resolved += best >= 0;
  }
  return resolved;
}

bool FrameSetAssembler::IsComplete(std::int64_t trigger, const Pending& p) const {
  return p.candidates.size() == options_.cameras.size() &&
         Resolve(trigger, p, nullptr) == options_.cameras.size();
}

void FrameSetAssembler::Add(Frame frame, HostNs now) {
  const CameraId camera = frame.meta.camera_id;
  if (!stats_.missing_per_camera.count(camera)) {
    ++stats_.unknown_camera_frames;
    return;
  }
  const std::int64_t trigger = frame.meta.trigger_index.value();
  if (trigger <= last_emitted_) {
    ++stats_.late_frames;
    return;
  }
  arrival_phase_ns_ =
      UpdateMedian(recent_arrival_phase_ns_, now.ns() - trigger * options_.period_ns);
  time_phase_ns_ =
      UpdateMedian(recent_time_phase_ns_, time_of_(frame) - trigger * options_.period_ns);
  Pending& p = pending_[trigger];
  p.last_arrival = now;
  if (frame.meta.status != FrameStatus::kOk) {
    ++stats_.damaged_frames;
  } else {
    p.candidates[camera].push_back(std::move(frame));
  }
  while (pending_.size() > options_.max_pending_sets) EmitUpTo(pending_.begin()->first, now);
  // A complete set goes out now unless an older set is still open; that one goes at its
  // deadline, and this one right after it.
  Poll(now);
}

void FrameSetAssembler::Poll(HostNs now) {
  // Emit in order: expired sets, and complete sets that no open older set holds back.
  while (!pending_.empty()) {
    auto it = pending_.begin();
    const bool expired = now.ns() >= DeadlineOf(it->first);
    if (!expired && !IsComplete(it->first, it->second)) break;
    EmitUpTo(it->first, now);
  }
}

std::int64_t FrameSetAssembler::DeadlineOf(std::int64_t trigger) const {
  return arrival_phase_ns_ + trigger * options_.period_ns + options_.deadline_ns;
}

void FrameSetAssembler::Flush(HostNs now) {
  if (!pending_.empty()) EmitUpTo(pending_.rbegin()->first, now);
}

void FrameSetAssembler::EmitUpTo(std::int64_t trigger, HostNs now) {
  while (!pending_.empty() && pending_.begin()->first <= trigger) {
    auto node = pending_.extract(pending_.begin());
    EmitOne(node.key(), std::move(node.mapped()), now);
  }
}

void FrameSetAssembler::EmitOne(std::int64_t trigger, Pending&& p, HostNs now) {
  std::map<CameraId, int> chosen;
  Resolve(trigger, p, &chosen);
  FrameSet set;
  set.meta.trigger_index = TriggerIndex(trigger);
  for (CameraId id : options_.cameras) {
    auto it = p.candidates.find(id);
    const int pick = it == p.candidates.end() ? -1 : chosen[id];
    if (it != p.candidates.end()) {
      // The others are foreign (far from the set's time) or duplicates (close to it).
      for (std::size_t k = 0; k < it->second.size(); ++k) {
        if (static_cast<int>(k) == pick) continue;
        const bool near =
            pick >= 0 && std::llabs(time_of_(it->second[k]) - time_of_(it->second[pick])) <=
                             options_.period_ns / 2;
        ++(near ? stats_.duplicate_frames : stats_.foreign_frames);
      }
    }
    if (pick < 0) {
      set.meta.missing.push_back(id);
      ++stats_.missing_per_camera[id];
    } else {
      set.meta.present.push_back(id);
      set.frames.push_back(std::move(it->second[pick]));
    }
  }
  set.emitted_host_ns = now;
  set.last_member_host_ns = p.last_arrival;
  if (set.meta.complete()) {
    ++stats_.complete_sets;
  } else {
    ++stats_.incomplete_sets;
  }
  last_emitted_ = std::max(last_emitted_, trigger);
  emit_(std::move(set));
}

}  // namespace ensemble::sync
