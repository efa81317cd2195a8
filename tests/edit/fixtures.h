// Hand-built voxel fixtures for the editor's tests: blocks of voxels moving along x.
#pragma once

#include <functional>
#include <optional>
#include <vector>

#include "core/occupancy.h"
#include "edit/ahv.h"

namespace ensemble::edit::testing {

// 1 cm voxels, 40 × 8 × 8, from the world origin.
inline VoxelGridSpec FixtureGrid() {
  VoxelGridSpec g;
  g.origin_in_world = Eigen::Vector3d::Zero();
  g.voxel_m = 0.01;
  g.dims = {40, 8, 8};
  return g;
}

// Per frame of `tau`, a block x ∈ [x0, x0 + width), y, z ∈ [2, 5) where `x0(frame)` has a value
// (none: the block is absent at that frame).
inline std::vector<OccupancyGrid> Block(int tau, const std::function<std::optional<int>(int)>& x0,
                                        int width = 4, std::uint8_t label = 0) {
  std::vector<OccupancyGrid> frames(static_cast<std::size_t>(tau));
  for (int f = 0; f < tau; ++f) {
    OccupancyGrid& occ = frames[static_cast<std::size_t>(f)];
    occ.grid = FixtureGrid();
    const std::optional<int> start = x0(f);
    if (!start) continue;
    for (int k = 2; k < 5; ++k) {
      for (int j = 2; j < 5; ++j) {
        for (int i = *start; i < *start + width; ++i) {
          if (i >= 0 && i < occ.grid.dims[0]) occ.occupied.push_back(occ.grid.Linear(i, j, k));
        }
      }
    }
    occ.Normalize();
    if (label != 0) occ.labels.assign(occ.occupied.size(), label);
  }
  return frames;
}

inline ActionHistoryVolume AhvOf(const std::vector<OccupancyGrid>& frames) {
  return ActionHistoryVolume::Build(frames).value();
}

}  // namespace ensemble::edit::testing
