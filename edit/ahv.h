// Action History Volumes (the paper's Eq. 1): for one actor over one segment of τ frames, every
// voxel its interest volume occupied at some moment, with the intervals during which it did.
//
// Times are segment frames: frame s of the segment (0 ≤ s < τ) is the interval [s, s + 1), so a
// voxel's occupancy intervals are half-open [start, end) with 0 ≤ start < end ≤ τ; the paper's
// T_start is 0 and T_end is τ, and NormalizedTime() gives the fraction of the segment. Two AHVs
// are compared (edit/interaction.h) only on the same grid and with the same τ: segments are first
// stretched to a common length (temporal alignment).
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <set>
#include <span>
#include <vector>

#include <Eigen/Geometry>

#include "core/occupancy.h"
#include "core/status.h"

namespace ensemble::edit {

// Half-open, in segment frames.
struct FrameInterval {
  int start = 0;
  int end = 0;
  bool operator==(const FrameInterval&) const = default;
};

// Which voxels of an actor's occupancy an AHV records.
struct InterestVolume {
  // Part labels of the occupancy (core/occupancy.h; the simulator's sim::BodyPart values) to
  // keep; empty: every voxel (the whole body). Occupancy without labels only allows empty.
  std::set<std::uint8_t> part_labels;
  // An axis-aligned box in the world (metres) the voxel centres must lie in; unset: anywhere.
  std::optional<Eigen::AlignedBox3d> box_in_world;

  Status Validate() const;
};

// A gazing cone (Section 2.1.3): apex between the eyes, the mean gaze as axis, a full aperture
// and a height along the axis. Its voxels per frame make the gaze's AHV.
struct GazeCone {
  Eigen::Vector3d apex_in_world = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis_in_world = Eigen::Vector3d::UnitX();  // need not be unit length
  double aperture_deg = 60.0;
  double height_m = 5.0;

  Status Validate() const;
  bool Contains(const Eigen::Vector3d& p_in_world) const;
};

// Fills the cones of frames without a gaze (`has_gaze[f]` false, e.g. `ensemble gaze` output
// with confidence 0 or a frame it did not process): between two frames with a gaze, the apex
// and the axis's direction interpolated linearly; before the first or after the last, that
// frame's cone. Returns how many cones were filled; fails when no frame has a gaze.
Result<int> FillGazeGaps(const std::vector<char>& has_gaze, std::vector<GazeCone>* cones);

// A cone's containment test with its constants computed once, for loops over many points.
class ConeTest {
 public:
  explicit ConeTest(const GazeCone& cone);
  bool Contains(const Eigen::Vector3d& p_in_world) const {
    const Eigen::Vector3d d = p_in_world - apex_;
    const double along = d.dot(axis_);
    return along >= 0 && along <= height_m_ && along * along >= cos2_ * d.squaredNorm();
  }
  // The same in single precision, for the placement search's inner loop.
  bool Contains(const Eigen::Vector3f& p_in_world) const {
    const Eigen::Vector3f d = p_in_world - apex_f_;
    const float along = d.dot(axis_f_);
    return along >= 0 && along <= height_f_ && along * along >= cos2_f_ * d.squaredNorm();
  }

 private:
  Eigen::Vector3d apex_, axis_;
  double cos2_, height_m_;
  Eigen::Vector3f apex_f_, axis_f_;
  float cos2_f_, height_f_;
};

// The voxels of `grid` whose centres lie inside the cone.
Result<OccupancyGrid> GazeConeOccupancy(const VoxelGridSpec& grid, const GazeCone& cone);

// A rigid motion on the floor: a rotation by `yaw_rad` (counter-clockwise seen from above, about
// the vertical through `pivot_on_floor`), then a translation along the floor. How the editor
// places an actor.
struct FloorTransform {
  double yaw_rad = 0;
  Eigen::Vector2d pivot_on_floor = Eigen::Vector2d::Zero();
  Eigen::Vector2d translation_m = Eigen::Vector2d::Zero();

  Eigen::Vector3d Apply(const Eigen::Vector3d& p_in_world) const;
  FloorTransform Inverse() const;
  bool IsIdentity() const { return yaw_rad == 0 && translation_m.isZero(); }
};

class ActionHistoryVolume {
 public:
  ActionHistoryVolume() = default;  // empty, of no frames

  // The AHV of `frames` (one occupancy per frame of the segment, all on one grid), restricted to
  // `interest`. Fails on no frames, differing grids, or labels asked of unlabelled occupancy.
  // An interest volume that keeps no voxel gives an empty AHV (empty() says so).
  static Result<ActionHistoryVolume> Build(std::span<const OccupancyGrid> frames,
                                           const InterestVolume& interest = {});

  const VoxelGridSpec& grid() const { return grid_; }
  int duration_frames() const { return duration_frames_; }  // τ
  bool empty() const { return voxels_.empty(); }
  std::size_t voxel_count() const { return voxels_.size(); }

  // The AEV's voxels (sorted linear indices), and voxel v's intervals (sorted, disjoint, not
  // touching).
  const std::vector<std::int64_t>& voxels() const { return voxels_; }
  std::span<const FrameInterval> Intervals(std::size_t v) const {
    return {intervals_.data() + offsets_[v], intervals_.data() + offsets_[v + 1]};
  }
  // The position of `linear` in voxels(), or -1.
  std::int64_t Find(std::int64_t linear) const;
  // The same for voxel (i, j, k), by a dense index over the AEV's box (no search): the
  // constraint tests' inner loop.
  std::int64_t FindAt(int i, int j, int k) const {
    if (i < index_min_[0] || i > index_max_[0] || j < index_min_[1] || j > index_max_[1] ||
        k < index_min_[2] || k > index_max_[2]) {
      return -1;
    }
    if (dense_.empty()) return Find(grid_.Linear(i, j, k));
    const std::int64_t nx = index_max_[0] - index_min_[0] + 1;
    const std::int64_t ny = index_max_[1] - index_min_[1] + 1;
    return dense_[((k - index_min_[2]) * ny + (j - index_min_[1])) * nx + (i - index_min_[0])];
  }

  // The Action Energy Volume: every voxel occupied at some moment.
  OccupancyGrid Aev() const;
  // The voxels occupied during segment frame `frame`.
  OccupancyGrid OccupiedAt(int frame) const;
  // The root node C: the centroid of the AEV's voxel centres (the origin when empty), and its
  // projection on the floor (z = 0).
  const Eigen::Vector3d& root_in_world() const { return root_in_world_; }
  // The voxel index bounds of the AEV (inclusive; lo > hi when empty).
  const std::array<int, 3>& index_min() const { return index_min_; }
  const std::array<int, 3>& index_max() const { return index_max_; }
  Eigen::Vector2d RootOnFloor() const { return root_in_world_.head<2>(); }

  double NormalizedTime(int frame) const { return double(frame) / duration_frames_; }

  // This AHV moved by `transform`, on the same grid: each voxel's centre is moved and lands in
  // the voxel containing it (the intervals of voxels landing together are merged). Voxels moved
  // off the grid are dropped and counted in `dropped_voxels` when given.
  ActionHistoryVolume Transformed(const FloorTransform& transform,
                                  std::int64_t* dropped_voxels = nullptr) const;

 private:
  void ComputeRootAndBounds();  // and the dense index

  VoxelGridSpec grid_;
  int duration_frames_ = 0;
  std::vector<std::int64_t> voxels_;
  std::vector<std::uint32_t> offsets_{0};  // voxels_.size() + 1 entries into intervals_
  std::vector<FrameInterval> intervals_;
  Eigen::Vector3d root_in_world_ = Eigen::Vector3d::Zero();
  std::array<int, 3> index_min_{0, 0, 0}, index_max_{-1, -1, -1};
  std::vector<std::int32_t> dense_;  // over the box: position in voxels_, or -1; empty if huge
};

}  // namespace ensemble::edit
