// Generate-and-test over the placement space P = (L, θ_A, θ_B) (Section 4.1.3.2), exhaustive or
// coarse to fine.
//
// The finest lattice samples each parameter from its minimum in steps of its resolution up to its
// maximum: sample index (i, j, k). Level n (1 = finest, N = coarsest) keeps the indices that are
// multiples of 2^(n−1) on every axis. Coarse to fine tests every sample of level N; at each finer
// level it tests the level's lattice neighbours (26, one step of that level away) of every
// sample accepted at the coarser level, then of every sample it accepts, until no untested
// neighbour of an accepted sample is left. A sample is never tested twice. It finds what the
// exhaustive search finds within every region of accepted samples (connected through
// neighbours) that a coarser accepted sample lies in or next to: all of it, unless a region
// slips between the coarsest samples.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "core/status.h"
#include "edit/placement.h"

namespace ensemble::edit {

struct ParameterRange {
  double min = 0, max = 0, step = 1;  // in the parameter's unit (m, rad)
  int Count() const;                  // samples from min to max inclusive (max may fall short)
  double At(int index) const { return min + step * index; }
};

struct PlacementSpace {
  ParameterRange distance_m{0.6, 1.2, 0.05};
  ParameterRange theta_a_rad{-0.5, 0.5, 0.05};
  ParameterRange theta_b_rad{-0.5, 0.5, 0.05};
  int levels = 3;  // N

  Status Validate() const;
  RelativePlacement At(const std::array<int, 3>& index) const {
    return {distance_m.At(index[0]), theta_a_rad.At(index[1]), theta_b_rad.At(index[2])};
  }
  std::int64_t SampleCount() const;  // of the finest lattice
};

struct SearchResult {
  // Accepted samples of the finest lattice, sorted by index.
  std::vector<std::array<int, 3>> accepted;
  std::int64_t tests_run = 0;
  std::vector<std::int64_t> tests_per_level;  // [0]: finest
};

// Whether the constraints hold at a placement (one "constraint test").
using PlacementTest = std::function<bool(const RelativePlacement&)>;

SearchResult SearchExhaustive(const PlacementSpace& space, const PlacementTest& test);
SearchResult SearchCoarseToFine(const PlacementSpace& space, const PlacementTest& test);

}  // namespace ensemble::edit
