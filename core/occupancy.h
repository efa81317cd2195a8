// Sparse voxel occupancy D(x, y, z, s) for one frame: what the visual hull produces, what the
// simulator knows exactly, and what the editor's Action History Volumes are built from.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/status.h"

namespace ensemble {

// A regular grid of cubic voxels. Voxel (i, j, k) has its centre at
// origin_in_world + voxel_m * (i + 0.5, j + 0.5, k + 0.5).
struct VoxelGridSpec {
  Eigen::Vector3d origin_in_world = Eigen::Vector3d(-2.0, -2.0, 0.0);  // the minimum corner
  double voxel_m = 0.01;
  std::array<int, 3> dims = {400, 400, 220};

  Status Validate() const;
  std::int64_t VoxelCount() const { return std::int64_t{dims[0]} * dims[1] * dims[2]; }
  std::int64_t Linear(int i, int j, int k) const {
    return (std::int64_t{k} * dims[1] + j) * dims[0] + i;
  }
  std::array<int, 3> Unlinear(std::int64_t index) const;
  Eigen::Vector3d Centre(int i, int j, int k) const {
    return origin_in_world + voxel_m * Eigen::Vector3d(i + 0.5, j + 0.5, k + 0.5);
  }
  // A grid of voxel size `voxel_m` covering the box [min, max].
  static VoxelGridSpec Covering(const Eigen::Vector3d& min_in_world,
                                const Eigen::Vector3d& max_in_world, double voxel_m);
};

struct OccupancyGrid {
  VoxelGridSpec grid;
  std::vector<std::int64_t> occupied;  // sorted, unique linear indices
  std::vector<std::uint8_t> labels;    // empty, or a part label per occupied voxel

  // Sorts `occupied` (and `labels` with it) and drops duplicates (keeping the first label).
  void Normalize();

  bool Contains(std::int64_t linear) const;
  // Voxels in both / either grid (the grids must be the same).
  std::int64_t IntersectionCount(const OccupancyGrid& other) const;
  double IoU(const OccupancyGrid& other) const;
};

// A small binary file: header (magic "ENSO", version, grid spec, count, has-labels) + sorted
// indices [+ labels].
Status WriteOccupancy(const OccupancyGrid& occupancy, const std::string& path);
Result<OccupancyGrid> ReadOccupancy(const std::string& path);

}  // namespace ensemble
