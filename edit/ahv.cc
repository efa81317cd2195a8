#include "edit/ahv.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

#include "edit/grid.h"

namespace ensemble::edit {

Status InterestVolume::Validate() const {
  if (box_in_world && (box_in_world->isEmpty() || !box_in_world->min().allFinite() ||
                       !box_in_world->max().allFinite())) {
    return InvalidArgument("the interest volume's box is empty or not finite");
  }
  return Status::Ok();
}

Status GazeCone::Validate() const {
  if (!apex_in_world.allFinite()) return InvalidArgument("the gazing cone's apex is not finite");
  if (!axis_in_world.allFinite() || axis_in_world.norm() < 1e-9) {
    return InvalidArgument("the gazing cone's axis is zero or not finite");
  }
  if (!(aperture_deg > 0 && aperture_deg < 180)) {
    return InvalidArgument("the gazing cone's aperture must be in (0, 180) degrees, got " +
                           std::to_string(aperture_deg));
  }
  if (!(height_m > 0)) return InvalidArgument("the gazing cone's height must be positive");
  return Status::Ok();
}

ConeTest::ConeTest(const GazeCone& cone)
    : apex_(cone.apex_in_world),
      axis_(cone.axis_in_world.normalized()),
      cos2_(std::pow(std::cos(0.5 * cone.aperture_deg * std::numbers::pi / 180.0), 2)),
      height_m_(cone.height_m),
      apex_f_(apex_.cast<float>()),
      axis_f_(axis_.cast<float>()),
      cos2_f_(static_cast<float>(cos2_)),
      height_f_(static_cast<float>(height_m_)) {}

bool GazeCone::Contains(const Eigen::Vector3d& p) const {
  return ConeTest(*this).Contains(p);
}

Result<int> FillGazeGaps(const std::vector<char>& has_gaze, std::vector<GazeCone>* cones) {
  const int n = static_cast<int>(cones->size());
  if (static_cast<int>(has_gaze.size()) != n) {
    return InvalidArgument("FillGazeGaps: " + std::to_string(has_gaze.size()) + " flags for " +
                           std::to_string(n) + " cones");
  }
  int filled = 0, before = -1;
  for (int f = 0; f < n; ++f) {
    if (has_gaze[f]) {
      before = f;
      continue;
    }
    int after = f + 1;
    while (after < n && !has_gaze[after]) ++after;
    if (before < 0 && after >= n) return FailedPrecondition("no frame has a gaze");
    for (int g = f; g < after; ++g, ++filled) {
      GazeCone& cone = (*cones)[g];
      if (before < 0 || after >= n) {
        cone = (*cones)[before < 0 ? after : before];
        continue;
      }
      const GazeCone& a = (*cones)[before];
      const GazeCone& b = (*cones)[after];
      const double w = static_cast<double>(g - before) / (after - before);
      cone = a;
      cone.apex_in_world = (1 - w) * a.apex_in_world + w * b.apex_in_world;
      const Eigen::Vector3d axis =
          (1 - w) * a.axis_in_world.normalized() + w * b.axis_in_world.normalized();
      // Opposite axes have no direction between them: the nearer (on a tie the earlier) stands.
      cone.axis_in_world = axis.norm() > 1e-6 ? axis : (w <= 0.5 ? a : b).axis_in_world;
    }
    f = after - 1;
  }
  return filled;
}

Result<OccupancyGrid> GazeConeOccupancy(const VoxelGridSpec& grid, const GazeCone& cone) {
  ENSEMBLE_RETURN_IF_ERROR(grid.Validate());
  ENSEMBLE_RETURN_IF_ERROR(cone.Validate());
  const Eigen::Vector3d axis = cone.axis_in_world.normalized();
  const double tan_half = std::tan(0.5 * cone.aperture_deg * std::numbers::pi / 180.0);
  // The cone's bounding box: the apex and the disc at its base.
  const Eigen::Vector3d base = cone.apex_in_world + cone.height_m * axis;
  const double base_radius = cone.height_m * tan_half;
  Eigen::AlignedBox3d box(cone.apex_in_world);
  for (int d = 0; d < 3; ++d) {
    const double reach = base_radius * std::sqrt(std::max(0.0, 1.0 - axis[d] * axis[d]));
    Eigen::Vector3d lo = base, hi = base;
    lo[d] -= reach;
    hi[d] += reach;
    box.extend(lo);
    box.extend(hi);
  }
  const VoxelRange range = VoxelRangeOf(grid, box);
  const ConeTest test(cone);
  OccupancyGrid out;
  out.grid = grid;
  for (int k = range.lo[2]; k <= range.hi[2]; ++k) {
    for (int j = range.lo[1]; j <= range.hi[1]; ++j) {
      for (int i = range.lo[0]; i <= range.hi[0]; ++i) {
        if (test.Contains(grid.Centre(i, j, k))) out.occupied.push_back(grid.Linear(i, j, k));
      }
    }
  }
  return out;  // built in linear order: sorted
}

Eigen::Vector3d FloorTransform::Apply(const Eigen::Vector3d& p) const {
  const double c = std::cos(yaw_rad), s = std::sin(yaw_rad);
  const Eigen::Vector2d d = p.head<2>() - pivot_on_floor;
  return {pivot_on_floor.x() + c * d.x() - s * d.y() + translation_m.x(),
          pivot_on_floor.y() + s * d.x() + c * d.y() + translation_m.y(), p.z()};
}

FloorTransform FloorTransform::Inverse() const {
  FloorTransform inverse;
  inverse.yaw_rad = -yaw_rad;
  inverse.pivot_on_floor = pivot_on_floor + translation_m;
  inverse.translation_m = -translation_m;
  return inverse;
}

Result<ActionHistoryVolume> ActionHistoryVolume::Build(std::span<const OccupancyGrid> frames,
                                                       const InterestVolume& interest) {
  if (frames.empty()) return InvalidArgument("an action history volume needs at least one frame");
  ENSEMBLE_RETURN_IF_ERROR(interest.Validate());
  const VoxelGridSpec& grid = frames.front().grid;
  ENSEMBLE_RETURN_IF_ERROR(grid.Validate());
  // (voxel, frame) of every kept voxel of every frame; sorted, they give each voxel's frames in
  // order.
  std::vector<std::pair<std::int64_t, int>> samples;
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const OccupancyGrid& occ = frames[f];
    if (!SameGrid(occ.grid, grid)) {
      return InvalidArgument("frame " + std::to_string(f) +
                             " of the segment is on another voxel grid than its first frame");
    }
    if (!interest.part_labels.empty() && occ.labels.size() != occ.occupied.size()) {
      return InvalidArgument("frame " + std::to_string(f) +
                             " has no part labels, so a part's interest volume cannot be cut");
    }
    for (std::size_t n = 0; n < occ.occupied.size(); ++n) {
      if (!interest.part_labels.empty() && !interest.part_labels.contains(occ.labels[n])) continue;
      if (interest.box_in_world) {
        const auto [i, j, k] = grid.Unlinear(occ.occupied[n]);
        if (!interest.box_in_world->contains(grid.Centre(i, j, k))) continue;
      }
      samples.emplace_back(occ.occupied[n], static_cast<int>(f));
    }
  }
  std::sort(samples.begin(), samples.end());
  samples.erase(std::unique(samples.begin(), samples.end()), samples.end());

  ActionHistoryVolume ahv;
  ahv.grid_ = grid;
  ahv.duration_frames_ = static_cast<int>(frames.size());
  for (std::size_t n = 0; n < samples.size(); ++n) {
    const auto [voxel, frame] = samples[n];
    const bool new_voxel = ahv.voxels_.empty() || ahv.voxels_.back() != voxel;
    if (new_voxel) {
      if (!ahv.voxels_.empty())
        ahv.offsets_.push_back(static_cast<std::uint32_t>(ahv.intervals_.size()));
      ahv.voxels_.push_back(voxel);
    }
    if (!new_voxel && ahv.intervals_.back().end == frame) {
      ahv.intervals_.back().end = frame + 1;
    } else {
      ahv.intervals_.push_back({frame, frame + 1});
    }
  }
  if (!ahv.voxels_.empty())
    ahv.offsets_.push_back(static_cast<std::uint32_t>(ahv.intervals_.size()));
  ahv.ComputeRootAndBounds();
  return ahv;
}

std::int64_t ActionHistoryVolume::Find(std::int64_t linear) const {
  const auto it = std::lower_bound(voxels_.begin(), voxels_.end(), linear);
  return it != voxels_.end() && *it == linear ? it - voxels_.begin() : -1;
}

OccupancyGrid ActionHistoryVolume::Aev() const {
  OccupancyGrid out;
  out.grid = grid_;
  out.occupied = voxels_;
  return out;
}

OccupancyGrid ActionHistoryVolume::OccupiedAt(int frame) const {
  OccupancyGrid out;
  out.grid = grid_;
  for (std::size_t v = 0; v < voxels_.size(); ++v) {
    for (const FrameInterval& in : Intervals(v)) {
      if (in.start <= frame && frame < in.end) {
        out.occupied.push_back(voxels_[v]);
        break;
      }
    }
  }
  return out;
}

void ActionHistoryVolume::ComputeRootAndBounds() {
  root_in_world_.setZero();
  dense_.clear();
  index_min_ = grid_.dims;
  index_max_ = {-1, -1, -1};
  if (voxels_.empty()) return;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (std::int64_t v : voxels_) {
    const std::array<int, 3> ijk = grid_.Unlinear(v);
    for (int d = 0; d < 3; ++d) {
      index_min_[d] = std::min(index_min_[d], ijk[d]);
      index_max_[d] = std::max(index_max_[d], ijk[d]);
    }
    sum += grid_.Centre(ijk[0], ijk[1], ijk[2]);
  }
  root_in_world_ = sum / static_cast<double>(voxels_.size());
  // The dense index, unless the box is huge (beyond 64 M voxels, 256 MB: Find searches instead).
  const std::int64_t nx = index_max_[0] - index_min_[0] + 1;
  const std::int64_t ny = index_max_[1] - index_min_[1] + 1;
  const std::int64_t nz = index_max_[2] - index_min_[2] + 1;
  if (nx * ny * nz > (std::int64_t{64} << 20)) return;
  dense_.assign(static_cast<std::size_t>(nx * ny * nz), -1);
  for (std::size_t v = 0; v < voxels_.size(); ++v) {
    const std::array<int, 3> ijk = grid_.Unlinear(voxels_[v]);
    dense_[((ijk[2] - index_min_[2]) * ny + (ijk[1] - index_min_[1])) * nx +
           (ijk[0] - index_min_[0])] = static_cast<std::int32_t>(v);
  }
}

ActionHistoryVolume ActionHistoryVolume::Transformed(const FloorTransform& transform,
                                                     std::int64_t* dropped_voxels) const {
  std::vector<std::pair<std::int64_t, FrameInterval>> moved;
  moved.reserve(intervals_.size());
  std::int64_t dropped = 0;
  for (std::size_t v = 0; v < voxels_.size(); ++v) {
    const auto [i, j, k] = grid_.Unlinear(voxels_[v]);
    const std::optional<std::int64_t> to = VoxelOf(grid_, transform.Apply(grid_.Centre(i, j, k)));
    if (!to) {
      ++dropped;
      continue;
    }
    for (const FrameInterval& in : Intervals(v)) moved.emplace_back(*to, in);
  }
  std::sort(moved.begin(), moved.end(), [](const auto& a, const auto& b) {
    return a.first != b.first ? a.first < b.first : a.second.start < b.second.start;
  });
  ActionHistoryVolume out;
  out.grid_ = grid_;
  out.duration_frames_ = duration_frames_;
  for (const auto& [voxel, in] : moved) {
    const bool new_voxel = out.voxels_.empty() || out.voxels_.back() != voxel;
    if (new_voxel) {
      if (!out.voxels_.empty())
        out.offsets_.push_back(static_cast<std::uint32_t>(out.intervals_.size()));
      out.voxels_.push_back(voxel);
      out.intervals_.push_back(in);
    } else if (in.start <= out.intervals_.back().end) {  // overlapping or touching: merged
      out.intervals_.back().end = std::max(out.intervals_.back().end, in.end);
    } else {
      out.intervals_.push_back(in);
    }
  }
  if (!out.voxels_.empty())
    out.offsets_.push_back(static_cast<std::uint32_t>(out.intervals_.size()));
  out.ComputeRootAndBounds();
  if (dropped_voxels) *dropped_voxels = dropped;
  return out;
}

}  // namespace ensemble::edit
