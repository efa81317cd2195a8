#include "edit/interaction.h"

#include <algorithm>
#include <array>
#include <functional>
#include <string>

#include "edit/grid.h"

namespace ensemble::edit {

namespace {

struct TypeName {
  InteractionType type;
  std::string_view name;
  std::string_view alias;
};
constexpr TypeName kNames[] = {
    {InteractionType::kPushPull, "+&-", "push"},
    {InteractionType::kContactThroughout, "0&0a", "contact"},
    {InteractionType::kContactAtSomeMoment, "0&0b", "touch"},
    {InteractionType::kNoContactAfter, "0&0c", "dodge"},
    {InteractionType::kAttackGuard, "+&+", "attack_guard"},
    {InteractionType::kAfterAttackGuard, "-&-", "after_attack_guard"},
    {InteractionType::kPunch, "+&0", "punch"},
    {InteractionType::kAfterPunch, "-&0", "after_punch"},
};

std::string VoxelText(const VoxelGridSpec& grid, std::int64_t linear) {
  const auto [i, j, k] = grid.Unlinear(linear);
  return "(" + std::to_string(i) + ", " + std::to_string(j) + ", " + std::to_string(k) + ")";
}

// Whether two sorted, disjoint interval lists overlap anywhere; marks the frames where they do.
bool Overlap(std::span<const FrameInterval> a, std::span<const FrameInterval> b,
             std::vector<char>* frames) {
  bool any = false;
  std::size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    const int lo = std::max(a[i].start, b[j].start), hi = std::min(a[i].end, b[j].end);
    if (lo < hi) {
      any = true;
      std::fill(frames->begin() + lo, frames->begin() + hi, 1);
    }
    (a[i].end < b[j].end ? i : j)++;
  }
  return any;
}

// Calls visit(index in a, index in b) for every pair of voxels within `reach` voxels, B moved
// by `b_moved`: A's voxel centres are taken back into B's frame (no voxelization of B per
// placement), and B's voxel containing each is the one A's voxel is compared with.
void ForEachContactPair(const ActionHistoryVolume& a, const ActionHistoryVolume& b, int reach,
                        const FloorTransform& b_moved,
                        const std::function<void(std::size_t, std::size_t)>& visit) {
  if (a.empty() || b.empty()) return;
  const VoxelGridSpec& g = a.grid();
  const bool moved = !b_moved.IsIdentity();
  const FloorTransform to_b = b_moved.Inverse();
  std::array<int, 3> lo = b.index_min(), hi = b.index_max();
  for (int d = 0; d < 3; ++d) {
    lo[d] -= reach;
    hi[d] += reach;
  }
  // to_b.Apply with its cosine and sine computed once (the same arithmetic, the same result).
  const double c = std::cos(to_b.yaw_rad), s = std::sin(to_b.yaw_rad);
  auto in_b = [&](const Eigen::Vector3d& p) {
    const Eigen::Vector2d d = p.head<2>() - to_b.pivot_on_floor;
    const Eigen::Vector3d moved_p(
        to_b.pivot_on_floor.x() + c * d.x() - s * d.y() + to_b.translation_m.x(),
        to_b.pivot_on_floor.y() + s * d.x() + c * d.y() + to_b.translation_m.y(), p.z());
    return Eigen::Vector3d((moved_p - g.origin_in_world) / g.voxel_m);
  };
  if (moved) {
    // No voxel of A can land in B's reach when A's whole box does not: the voxel centres' images
    // lie in the box of the images of the box's corner centres (a turn about z and a shift),
    // widened by a voxel against rounding.
    const std::array<int, 3> amin = a.index_min(), amax = a.index_max();
    Eigen::Vector3d qmin = Eigen::Vector3d::Constant(1e300), qmax = -qmin;
    for (int corner = 0; corner < 8; ++corner) {
      const Eigen::Vector3d q =
          in_b(g.Centre(corner & 1 ? amax[0] : amin[0], corner & 2 ? amax[1] : amin[1],
                        corner & 4 ? amax[2] : amin[2]));
      qmin = qmin.cwiseMin(q);
      qmax = qmax.cwiseMax(q);
    }
    for (int d = 0; d < 3; ++d) {
      if (std::floor(qmax[d]) + 1 < lo[d] || std::floor(qmin[d]) - 1 > hi[d]) return;
    }
  }
  for (std::size_t ia = 0; ia < a.voxels().size(); ++ia) {
    std::array<int, 3> at = g.Unlinear(a.voxels()[ia]);
    if (moved) {
      const Eigen::Vector3d q = in_b(g.Centre(at[0], at[1], at[2]));
      for (int d = 0; d < 3; ++d) at[d] = static_cast<int>(std::floor(q[d]));
    }
    const auto [i, j, k] = at;
    if (i < lo[0] || i > hi[0] || j < lo[1] || j > hi[1] || k < lo[2] || k > hi[2]) continue;
    for (int dk = -reach; dk <= reach; ++dk) {
      const int kk = k + dk;
      if (kk < 0 || kk >= g.dims[2]) continue;
      for (int dj = -reach; dj <= reach; ++dj) {
        const int jj = j + dj;
        if (jj < 0 || jj >= g.dims[1]) continue;
        for (int di = -reach; di <= reach; ++di) {
          const int ii = i + di;
          if (ii < 0 || ii >= g.dims[0]) continue;
          const std::int64_t ib = b.FindAt(ii, jj, kk);
          if (ib >= 0) visit(ia, static_cast<std::size_t>(ib));
        }
      }
    }
  }
}

Status CheckComparable(const ActionHistoryVolume& a, const ActionHistoryVolume& b,
                       const InteractionTolerances& tolerances) {
  ENSEMBLE_RETURN_IF_ERROR(tolerances.Validate());
  if (!SameGrid(a.grid(), b.grid())) {
    return InvalidArgument("the two action history volumes are on different voxel grids");
  }
  if (a.duration_frames() != b.duration_frames()) {
    return InvalidArgument(
        "the two action history volumes last " + std::to_string(a.duration_frames()) + " and " +
        std::to_string(b.duration_frames()) + " frames: align the segments to one length first");
  }
  return Status::Ok();
}

}  // namespace

std::string_view InteractionTypeName(InteractionType type) {
  for (const TypeName& n : kNames) {
    if (n.type == type) return n.name;
  }
  return "?";
}

Result<InteractionType> InteractionTypeFromName(std::string_view name) {
  std::string known;
  for (const TypeName& n : kNames) {
    if (name == n.name || name == n.alias) return n.type;
    known += (known.empty() ? "" : ", ") + std::string(n.name) + " (" + std::string(n.alias) + ")";
  }
  return InvalidArgument("unknown interaction type '" + std::string(name) + "'; the types are " +
                         known);
}

Result<InteractionRoles> ParseInteraction(std::string_view name) {
  constexpr std::pair<std::string_view, InteractionType> kSwapped[] = {
      {"0&+", InteractionType::kPunch},
      {"0&-", InteractionType::kAfterPunch},
      {"-&+", InteractionType::kPushPull}};
  for (const auto& [swapped, type] : kSwapped) {
    if (name == swapped) return InteractionRoles{type, true};
  }
  const Result<InteractionType> type = InteractionTypeFromName(name);
  if (!type.ok()) {
    return InvalidArgument(type.status().message() + "; with B's region first: 0&+, 0&-, -&+");
  }
  return InteractionRoles{*type, false};
}

Status InteractionTolerances::Validate() const {
  if (same_time_frames < 0) return InvalidArgument("same_time_frames must be ≥ 0");
  if (contact_voxels < 0 || contact_voxels > 8) {
    return InvalidArgument("contact_voxels must be in 0..8, got " + std::to_string(contact_voxels));
  }
  return Status::Ok();
}

Result<InteractionCheck> CheckInteraction(InteractionType type, const ActionHistoryVolume& a,
                                          const ActionHistoryVolume& b,
                                          const InteractionTolerances& tolerances,
                                          const FloorTransform& b_moved) {
  ENSEMBLE_RETURN_IF_ERROR(CheckComparable(a, b, tolerances));
  const int tau = a.duration_frames();
  const int tol = tolerances.same_time_frames;
  const std::string tag = std::string(InteractionTypeName(type));
  const std::string of_tau = " of " + std::to_string(tau);
  InteractionCheck check;
  std::vector<char> contact_frames(static_cast<std::size_t>(tau), 0);
  auto fail = [&](const std::string& text) {
    if (check.violation.empty()) check.violation = text;
  };
  const bool meeting_type = type == InteractionType::kAttackGuard ||
                            type == InteractionType::kAfterAttackGuard ||
                            type == InteractionType::kPunch || type == InteractionType::kAfterPunch;
  const bool simultaneous = meeting_type && tolerances.pairs == ContactPairs::kSimultaneous;
  ForEachContactPair(a, b, tolerances.contact_voxels, b_moved, [&](std::size_t ia, std::size_t ib) {
    ++check.contact_pairs;
    const auto in_a = a.Intervals(ia), in_b = b.Intervals(ib);
    const bool held_together = Overlap(in_a, in_b, &contact_frames);
    if (!check.violation.empty() || (simultaneous && !held_together)) return;
    const int a_start = in_a.front().start, a_end = in_a.back().end;
    const int b_start = in_b.front().start, b_end = in_b.back().end;
    const std::string at_a = " voxel " + VoxelText(a.grid(), a.voxels()[ia]);
    const std::string at_b = " voxel " + VoxelText(b.grid(), b.voxels()[ib]);
    auto ends = [&](int end) { return end >= tau - tol; };
    auto starts = [&](int start) { return start <= tol; };
    auto not_to_end = [&](const char* who, const std::string& at, int end) {
      return std::string(who) + " leaves" + at + " at frame " + std::to_string(end) + of_tau +
             ", before the end";
    };
    auto not_from_start = [&](const char* who, const std::string& at, int start) {
      return std::string(who) + " reaches" + at + " at frame " + std::to_string(start) + of_tau +
             ", after the start";
    };
    switch (type) {
      case InteractionType::kPushPull:
        if (!ends(a_end)) fail("Eq. 3 (" + tag + "): " + not_to_end("A", at_a, a_end));
        if (!starts(b_start)) fail("Eq. 3 (" + tag + "): " + not_from_start("B", at_b, b_start));
        break;
      case InteractionType::kAttackGuard:
        if (!ends(a_end)) fail("Eq. 7 (" + tag + "): " + not_to_end("A", at_a, a_end));
        if (!ends(b_end)) fail("Eq. 7 (" + tag + "): " + not_to_end("B", at_b, b_end));
        break;
      case InteractionType::kAfterAttackGuard:
        if (!starts(a_start)) fail("Eq. 8 (" + tag + "): " + not_from_start("A", at_a, a_start));
        if (!starts(b_start)) fail("Eq. 8 (" + tag + "): " + not_from_start("B", at_b, b_start));
        break;
      case InteractionType::kPunch:
        if (!ends(a_end)) fail("Eq. 9 (" + tag + "): " + not_to_end("A", at_a, a_end));
        break;
      case InteractionType::kAfterPunch:
        if (!starts(a_start)) fail("Eq. 10 (" + tag + "): " + not_from_start("A", at_a, a_start));
        break;
      case InteractionType::kNoContactAfter:
        if (!tolerances.augmented_no_contact && a_start < b_end) {
          fail("Eq. 6 (" + tag + "): A reaches" + at_a + " at frame " + std::to_string(a_start) +
               ", before B leaves" + at_b + " at frame " + std::to_string(b_end));
        }
        if (tolerances.augmented_no_contact && held_together) {
          fail("Eq. 11 (" + tag + "): A and B hold" + at_a + " and" + at_b + " at the same frame");
        }
        break;
      case InteractionType::kContactThroughout:
      case InteractionType::kContactAtSomeMoment: break;  // on the frames, below
    }
  });
  check.frames_in_contact = std::count(contact_frames.begin(), contact_frames.end(), 1);
  if (const auto first = std::find(contact_frames.begin(), contact_frames.end(), 1);
      first != contact_frames.end()) {
    check.first_contact_frame = static_cast<int>(first - contact_frames.begin());
  }
  if (check.contact_pairs == 0) {
    check.violation = "Eq. 2 (" + tag + "): the two action history volumes do not touch (within " +
                      std::to_string(tolerances.contact_voxels) + " voxels)";
  } else if (simultaneous && check.frames_in_contact == 0) {
    check.violation = "Eq. 2 (" + tag + "): the interest volumes never meet at the same frame";
  } else if (type == InteractionType::kContactThroughout && check.frames_in_contact < tau) {
    const auto gap = std::find(contact_frames.begin(), contact_frames.end(), 0);
    check.violation = "Eq. 4 (" + tag + "): the interest volumes do not touch at frame " +
                      std::to_string(gap - contact_frames.begin()) + of_tau + " (they touch at " +
                      std::to_string(check.frames_in_contact) + " frames)";
  } else if (type == InteractionType::kContactAtSomeMoment && check.frames_in_contact == 0) {
    check.violation =
        "Eq. 5 (" + tag + "): the interest volumes share space but never touch at the same frame";
  }
  check.satisfied = check.violation.empty();
  return check;
}

Result<InteractionCheck> CheckNeverTouch(const ActionHistoryVolume& a, const ActionHistoryVolume& b,
                                         const InteractionTolerances& tolerances,
                                         const FloorTransform& b_moved) {
  ENSEMBLE_RETURN_IF_ERROR(CheckComparable(a, b, tolerances));
  InteractionCheck check;
  std::vector<char> contact_frames(static_cast<std::size_t>(a.duration_frames()), 0);
  ForEachContactPair(a, b, tolerances.contact_voxels, b_moved, [&](std::size_t ia, std::size_t ib) {
    ++check.contact_pairs;
    if (Overlap(a.Intervals(ia), b.Intervals(ib), &contact_frames) && check.violation.empty()) {
      check.violation = "Eq. 25 (fidelity): A holds voxel " + VoxelText(a.grid(), a.voxels()[ia]) +
                        " while B holds " + VoxelText(b.grid(), b.voxels()[ib]);
    }
  });
  check.frames_in_contact = std::count(contact_frames.begin(), contact_frames.end(), 1);
  if (check.frames_in_contact > 0) {
    check.violation += " (they touch at " + std::to_string(check.frames_in_contact) + " frames)";
  }
  check.satisfied = check.violation.empty();
  return check;
}

}  // namespace ensemble::edit
