#include "edit/search.h"

#include <algorithm>
#include <cmath>
#include <string>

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
  enum Verdict : std::uint8_t { kUntested, kRejected, kAccepted };
  std::vector<std::uint8_t> verdicts(static_cast<std::size_t>(n[0]) * n[1] * n[2], kUntested);
  r.tests_per_level.assign(static_cast<std::size_t>(space.levels), 0);
  // Tests `i` unless it was, and says whether it is newly accepted.
  auto newly_accepted = [&](const std::array<int, 3>& i, int level) {
    std::uint8_t& v = verdicts[static_cast<std::size_t>(Key(i, n))];
    if (v != kUntested) return false;
    ++r.tests_run;
    ++r.tests_per_level[static_cast<std::size_t>(level - 1)];
    v = test(space.At(i)) ? kAccepted : kRejected;
    return v == kAccepted;
  };
  // The level's lattice neighbours of `a` (26, fewer at the edges).
  auto for_neighbours = [&](const std::array<int, 3>& a, int step, auto&& visit) {
    for (int di = -step; di <= step; di += step) {
      for (int dj = -step; dj <= step; dj += step) {
        for (int dk = -step; dk <= step; dk += step) {
          const std::array<int, 3> b{a[0] + di, a[1] + dj, a[2] + dk};
          if (b == a) continue;
          bool inside = true;
          for (int d = 0; d < 3; ++d) inside &= b[d] >= 0 && b[d] < n[d];
          if (inside) visit(b);
        }
      }
    }
  };
  std::vector<std::array<int, 3>> accepted;
  const int top_step = 1 << (space.levels - 1);
  for (int i = 0; i < n[0]; i += top_step) {
    for (int j = 0; j < n[1]; j += top_step) {
      for (int k = 0; k < n[2]; k += top_step) {
        if (newly_accepted({i, j, k}, space.levels)) accepted.push_back({i, j, k});
      }
    }
  }
  for (int level = space.levels - 1; level >= 1; --level) {
    const int step = 1 << (level - 1);
    // The coarser level's accepted samples lie on this lattice too: test their neighbours, then
    // grow from every sample accepted until no neighbour of one is.
    std::vector<std::array<int, 3>> frontier = accepted;
    for (std::size_t next = 0; next < frontier.size(); ++next) {
      const std::array<int, 3> a = frontier[next];
      for_neighbours(a, step, [&](const std::array<int, 3>& b) {
        if (newly_accepted(b, level)) frontier.push_back(b);
      });
    }
    accepted = std::move(frontier);
  }
  std::sort(accepted.begin(), accepted.end());
  r.accepted = std::move(accepted);
  return r;
}

}  // namespace ensemble::edit
