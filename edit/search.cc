#include "edit/search.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <unordered_map>

namespace ensemble::edit {

namespace {

constexpr std::int64_t kMaxSamples = 50'000'000;

std::int64_t Key(const std::array<int, 3>& i, const std::array<int, 3>& n) {
  return (std::int64_t{i[2]} * n[1] + i[1]) * n[0] + i[0];
}

}  // namespace

int ParameterRange::Count() const {
  return static_cast<int>(std::floor((max - min) / step + 1e-9)) + 1;
}

Status PlacementSpace::Validate() const {
  const std::pair<const ParameterRange*, const char*> ranges[] = {
      {&distance_m, "distance"}, {&theta_a_rad, "theta_a"}, {&theta_b_rad, "theta_b"}};
  for (const auto& [r, name] : ranges) {
    if (!(std::isfinite(r->min) && std::isfinite(r->max) && r->max >= r->min)) {
      return InvalidArgument(std::string("the placement space's ") + name +
                             " range must have finite min <= max");
    }
    if (!(r->step > 0)) {
      return InvalidArgument(std::string("the placement space's ") + name +
                             " resolution must be positive");
    }
  }
  if (distance_m.min < 0) return InvalidArgument("the placement distance cannot be negative");
  if (levels < 1 || levels > 10) return InvalidArgument("levels must be in 1..10");
  if (SampleCount() > kMaxSamples) {
    return InvalidArgument("the placement space has " + std::to_string(SampleCount()) +
                           " samples (at most " + std::to_string(kMaxSamples) +
                           "): use coarser resolutions or narrower ranges");
  }
  return Status::Ok();
}

std::int64_t PlacementSpace::SampleCount() const {
  return std::int64_t{distance_m.Count()} * theta_a_rad.Count() * theta_b_rad.Count();
}

SearchResult SearchExhaustive(const PlacementSpace& space, const PlacementTest& test) {
  SearchResult r;
  const std::array<int, 3> n{space.distance_m.Count(), space.theta_a_rad.Count(),
                             space.theta_b_rad.Count()};
  for (int i = 0; i < n[0]; ++i) {
    for (int j = 0; j < n[1]; ++j) {
      for (int k = 0; k < n[2]; ++k) {
        ++r.tests_run;
        if (test(space.At({i, j, k}))) r.accepted.push_back({i, j, k});
      }
    }
  }
  r.tests_per_level = {r.tests_run};
  return r;
}

SearchResult SearchCoarseToFine(const PlacementSpace& space, const PlacementTest& test) {
  SearchResult r;
  const std::array<int, 3> n{space.distance_m.Count(), space.theta_a_rad.Count(),
                             space.theta_b_rad.Count()};
  std::unordered_map<std::int64_t, bool> verdicts;  // every sample tested so far
  r.tests_per_level.assign(static_cast<std::size_t>(space.levels), 0);
  auto verdict = [&](const std::array<int, 3>& i, int level) {
    const auto [it, inserted] = verdicts.try_emplace(Key(i, n), false);
    if (inserted) {
      ++r.tests_run;
      ++r.tests_per_level[static_cast<std::size_t>(level - 1)];
      it->second = test(space.At(i));
    }
    return it->second;
  };
  std::vector<std::array<int, 3>> accepted;
  const int top_step = 1 << (space.levels - 1);
  for (int i = 0; i < n[0]; i += top_step) {
    for (int j = 0; j < n[1]; j += top_step) {
      for (int k = 0; k < n[2]; k += top_step) {
        if (verdict({i, j, k}, space.levels)) accepted.push_back({i, j, k});
      }
    }
  }
  for (int level = space.levels - 1; level >= 1; --level) {
    const int step = 1 << (level - 1), reach = 2 * step;  // the coarser level's step
    std::vector<char> candidate(static_cast<std::size_t>(n[0]) * n[1] * n[2], 0);
    std::vector<std::array<int, 3>> next;
    for (const auto& a : accepted) {
      std::array<int, 3> lo, hi;
      for (int d = 0; d < 3; ++d) {
        // The level's lattice points within `reach` of the accepted sample.
        lo[d] = a[d] - reach <= 0 ? 0 : (a[d] - reach + step - 1) / step * step;
        hi[d] = std::min(n[d] - 1, a[d] + reach);
      }
      for (int i = lo[0]; i <= hi[0]; i += step) {
        for (int j = lo[1]; j <= hi[1]; j += step) {
          for (int k = lo[2]; k <= hi[2]; k += step) {
            char& c = candidate[static_cast<std::size_t>(Key({i, j, k}, n))];
            if (c) continue;
            c = 1;
            if (verdict({i, j, k}, level)) next.push_back({i, j, k});
          }
        }
      }
    }
    accepted = std::move(next);
  }
  std::sort(accepted.begin(), accepted.end());
  r.accepted = std::move(accepted);
  return r;
}

}  // namespace ensemble::edit
