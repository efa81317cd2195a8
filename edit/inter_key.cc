#include "edit/inter_key.h"

#include <cmath>
#include <limits>
#include <map>
#include <numbers>
#include <string>

namespace ensemble::edit {
namespace {

Eigen::Vector2d Unit(double rad) {
  return {std::cos(rad), std::sin(rad)};
}

// |u(a) − u(b)|²: Eq. 26's facing term for unit facing vectors.
double FacingTerm(double a_rad, double b_rad) {
  return 2.0 - 2.0 * std::cos(a_rad - b_rad);
}

Eigen::Vector2d Relative(const KeySegmentChoices& s) {
  return s.baseline_b.root_m - s.baseline_a.root_m;
}

double Misfit(const KeySegmentChoices& s, std::size_t sample) {
  return s.misfit.empty() ? 0.0 : s.misfit[sample];
}

// A DP state of one key segment: a distance and a heading, with the best sample for them.
struct State {
  Eigen::Vector2d relative_m;  // r̄ = L u(h)
  double heading_rad = 0;
  std::size_t sample = 0;
  double unary = 0;
};

std::vector<State> StatesOf(const KeySegmentChoices& s, const std::vector<double>& headings,
                            const InterKeyOptions& o) {
  std::map<double, std::vector<std::size_t>> by_distance;
  for (std::size_t i = 0; i < s.accepted.size(); ++i)
    by_distance[s.accepted[i].distance_m].push_back(i);
  const Eigen::Vector2d r = Relative(s);
  std::vector<State> states;
  states.reserve(by_distance.size() * headings.size());
  for (const auto& [distance_m, samples] : by_distance) {
    for (double h : headings) {
      State best;
      best.unary = std::numeric_limits<double>::infinity();
      for (std::size_t i : samples) {
        const RelativePlacement& p = s.accepted[i];
        const double facing =
            FacingTerm(h - p.theta_a_rad, s.baseline_a.facing_rad) +
            FacingTerm(h + std::numbers::pi - p.theta_b_rad, s.baseline_b.facing_rad);
        const double cost = o.lambda * facing + Misfit(s, i);
        if (cost < best.unary) {
          best.unary = cost;
          best.sample = i;
        }
      }
      best.heading_rad = h;
      best.relative_m = distance_m * Unit(h);
      best.unary += o.prior * (best.relative_m - r).squaredNorm();
      states.push_back(best);
    }
  }
  return states;
}

}  // namespace

Status InterKeyOptions::Validate() const {
  if (!(std::isfinite(lambda) && lambda >= 0))
    return InvalidArgument("inter-key lambda must be a finite number >= 0, not " +
                           std::to_string(lambda));
  if (!(heading_step_deg > 0 && heading_step_deg <= 90))
    return InvalidArgument("heading_step_deg must lie in (0, 90], not " +
                           std::to_string(heading_step_deg));
  if (!(std::isfinite(prior) && prior >= 0))
    return InvalidArgument("the prior weight must be a finite number >= 0, not " +
                           std::to_string(prior));
  return Status::Ok();
}

Result<InterKeySolution> SolveInterKey(const std::vector<KeySegmentChoices>& segments,
                                       const InterKeyOptions& options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  if (segments.empty()) return InvalidArgument("there are no key segments to place");
  for (std::size_t i = 0; i < segments.size(); ++i) {
    if (segments[i].accepted.empty()) {
      return InvalidArgument("key segment " + std::to_string(i) +
                             " has no accepted placement to choose from");
    }
    if (!segments[i].misfit.empty() && segments[i].misfit.size() != segments[i].accepted.size()) {
      return InvalidArgument("key segment " + std::to_string(i) + " has " +
                             std::to_string(segments[i].misfit.size()) + " misfits for " +
                             std::to_string(segments[i].accepted.size()) + " accepted placements");
    }
  }
  const int heading_count = static_cast<int>(std::lround(360.0 / options.heading_step_deg));
  std::vector<double> headings;
  for (int k = 0; k < heading_count; ++k)
    headings.push_back(WrapAngle(2 * std::numbers::pi * k / heading_count));

  // Forward pass: best[i][j] = the least cost of segments 0..i ending in state j.
  std::vector<std::vector<State>> states;
  std::vector<std::vector<double>> best;
  std::vector<std::vector<std::size_t>> from;
  for (std::size_t i = 0; i < segments.size(); ++i) {
    states.push_back(StatesOf(segments[i], headings, options));
    const std::vector<State>& now = states.back();
    best.emplace_back(now.size());
    from.emplace_back(now.size(), 0);
    if (i == 0) {
      for (std::size_t j = 0; j < now.size(); ++j) best[0][j] = now[j].unary;
      continue;
    }
    const std::vector<State>& before = states[i - 1];
    const Eigen::Vector2d moved = Relative(segments[i]) - Relative(segments[i - 1]);
    for (std::size_t j = 0; j < now.size(); ++j) {
      // ½ |moved − (r̄_j − r̄_k)|² = ½ |r̄_k − target|².
      const Eigen::Vector2d target = now[j].relative_m - moved;
      double least = std::numeric_limits<double>::infinity();
      std::size_t arg = 0;
      for (std::size_t k = 0; k < before.size(); ++k) {
        const double c = best[i - 1][k] + 0.5 * (before[k].relative_m - target).squaredNorm();
        if (c < least) {
          least = c;
          arg = k;
        }
      }
      best[i][j] = least + now[j].unary;
      from[i][j] = arg;
    }
  }
  // Backtrack.
  std::vector<std::size_t> chosen(segments.size());
  std::size_t j = 0;
  for (std::size_t k = 1; k < best.back().size(); ++k) {
    if (best.back()[k] < best.back()[j]) j = k;
  }
  InterKeySolution solution;
  solution.cost = best.back()[j];
  for (std::size_t i = segments.size(); i-- > 0;) {
    chosen[i] = j;
    if (i > 0) j = from[i][j];
  }
  // Translations: d_i = (a + b − w) / 2, the common offset least squares to the baseline roots.
  std::vector<Eigen::Vector2d> a_root(segments.size(), Eigen::Vector2d::Zero());
  for (std::size_t i = 1; i < segments.size(); ++i) {
    const Eigen::Vector2d a = segments[i].baseline_a.root_m - segments[i - 1].baseline_a.root_m;
    const Eigen::Vector2d b = segments[i].baseline_b.root_m - segments[i - 1].baseline_b.root_m;
    const Eigen::Vector2d w =
        states[i][chosen[i]].relative_m - states[i - 1][chosen[i - 1]].relative_m;
    a_root[i] = a_root[i - 1] + 0.5 * (a + b - w);
  }
  Eigen::Vector2d offset = Eigen::Vector2d::Zero();
  for (std::size_t i = 0; i < segments.size(); ++i) {
    const KeySegmentChoices& s = segments[i];
    offset += 0.5 * (s.baseline_a.root_m + s.baseline_b.root_m - states[i][chosen[i]].relative_m) -
              a_root[i];
  }
  offset /= static_cast<double>(segments.size());
  for (std::size_t i = 0; i < segments.size(); ++i) {
    const State& state = states[i][chosen[i]];
    const RelativePlacement& p = segments[i].accepted[state.sample];
    KeySegmentSolution s;
    s.sample = state.sample;
    s.edited_a = {a_root[i] + offset, WrapAngle(state.heading_rad - p.theta_a_rad)};
    s.edited_b = {s.edited_a.root_m + state.relative_m,
                  WrapAngle(state.heading_rad + std::numbers::pi - p.theta_b_rad)};
    s.a_from_baseline = TransformBetween(segments[i].baseline_a, s.edited_a);
    s.b_from_baseline = TransformBetween(segments[i].baseline_b, s.edited_b);
    solution.segments.push_back(s);
  }
  return solution;
}

double InterKeyCost(const std::vector<KeySegmentChoices>& segments,
                    const std::vector<KeySegmentSolution>& solution,
                    const InterKeyOptions& options) {
  double cost = 0;
  for (std::size_t i = 0; i < segments.size(); ++i) {
    const KeySegmentChoices& s = segments[i];
    const KeySegmentSolution& e = solution[i];
    cost += options.lambda * (FacingTerm(e.edited_a.facing_rad, s.baseline_a.facing_rad) +
                              FacingTerm(e.edited_b.facing_rad, s.baseline_b.facing_rad));
    cost += options.prior * ((e.edited_b.root_m - e.edited_a.root_m) - Relative(s)).squaredNorm();
    cost += Misfit(s, e.sample);
    if (i == 0) continue;
    const KeySegmentChoices& s0 = segments[i - 1];
    const KeySegmentSolution& e0 = solution[i - 1];
    cost +=
        ((s.baseline_a.root_m - s0.baseline_a.root_m) - (e.edited_a.root_m - e0.edited_a.root_m))
            .squaredNorm() +
        ((s.baseline_b.root_m - s0.baseline_b.root_m) - (e.edited_b.root_m - e0.edited_b.root_m))
            .squaredNorm();
  }
  return cost;
}

}  // namespace ensemble::edit
