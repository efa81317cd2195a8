// Small voxel-grid helpers the editor's modules share.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <optional>

#include <Eigen/Geometry>

#include "core/occupancy.h"

namespace ensemble::edit {

inline bool SameGrid(const VoxelGridSpec& a, const VoxelGridSpec& b) {
  return a.dims == b.dims && a.voxel_m == b.voxel_m && a.origin_in_world == b.origin_in_world;
}

// The voxel containing `p_in_world`, or nullopt off the grid.
inline std::optional<std::int64_t> VoxelOf(const VoxelGridSpec& grid,
                                           const Eigen::Vector3d& p_in_world) {
  const Eigen::Vector3d q = (p_in_world - grid.origin_in_world) / grid.voxel_m;
  std::array<int, 3> ijk;
  for (int d = 0; d < 3; ++d) {
    const double f = std::floor(q[d]);
    if (!(f >= 0 && f < grid.dims[d])) return std::nullopt;
    ijk[d] = static_cast<int>(f);
  }
  return grid.Linear(ijk[0], ijk[1], ijk[2]);
}

// Inclusive voxel index ranges whose centres may lie in `box` (clamped to the grid; empty when
// lo > hi on some axis).
struct VoxelRange {
  std::array<int, 3> lo{}, hi{};
};
inline VoxelRange VoxelRangeOf(const VoxelGridSpec& grid, const Eigen::AlignedBox3d& box) {
  VoxelRange r;
  for (int d = 0; d < 3; ++d) {
    const double lo = (box.min()[d] - grid.origin_in_world[d]) / grid.voxel_m - 0.5;
    const double hi = (box.max()[d] - grid.origin_in_world[d]) / grid.voxel_m - 0.5;
    r.lo[d] = static_cast<int>(std::clamp(std::ceil(lo), 0.0, double(grid.dims[d])));
    r.hi[d] = static_cast<int>(std::clamp(std::floor(hi), -1.0, double(grid.dims[d] - 1)));
  }
  return r;
}

}  // namespace ensemble::edit
