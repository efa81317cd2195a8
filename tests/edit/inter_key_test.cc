#include "edit/inter_key.h"

#include <cmath>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

namespace ensemble::edit {
namespace {

constexpr double kDeg = std::numbers::pi / 180;

// Three key segments of a pair walking about: A turns and steps, B follows.
std::vector<KeySegmentChoices> Walk() {
  std::vector<KeySegmentChoices> s(3);
  const double headings_deg[] = {10, 40, 70};  // on the 1° heading set
  const double distances_m[] = {1.0, 0.9, 1.2};
  for (int i = 0; i < 3; ++i) {
    s[i].baseline_a = {Eigen::Vector2d(0.3 * i, 0.1 * i * i), (5.0 + 20 * i) * kDeg};
    const double h = headings_deg[i] * kDeg;
    s[i].baseline_b = {
        s[i].baseline_a.root_m + distances_m[i] * Eigen::Vector2d(std::cos(h), std::sin(h)),
        h + std::numbers::pi + (4.0 - 3 * i) * kDeg};
  }
  return s;
}

// A lattice of placements around `p`, `p` itself among them.
std::vector<RelativePlacement> LatticeAround(const RelativePlacement& p, int half, double step_m,
                                             double step_rad) {
  std::vector<RelativePlacement> out;
  for (int i = -half; i <= half; ++i)
    for (int j = -half; j <= half; ++j)
      for (int k = -half; k <= half; ++k)
        out.push_back({p.distance_m + i * step_m, p.theta_a_rad + j * step_rad,
                       p.theta_b_rad + k * step_rad});
  return out;
}

void ExpectSamePose(const FloorPose& a, const FloorPose& b, double tol) {
  EXPECT_NEAR(a.root_m.x(), b.root_m.x(), tol);
  EXPECT_NEAR(a.root_m.y(), b.root_m.y(), tol);
  EXPECT_NEAR(WrapAngle(a.facing_rad - b.facing_rad), 0, tol);
}

TEST(InterKey, WhenTheBaselineIsAcceptedEverywhereItIsKeptUnmoved) {
  std::vector<KeySegmentChoices> segments = Walk();
  for (KeySegmentChoices& s : segments)
    s.accepted = LatticeAround(PlacementOf(s.baseline_a, s.baseline_b), 2, 0.05, 0.05);
  const InterKeySolution solution = SolveInterKey(segments).value();
  ASSERT_EQ(solution.segments.size(), 3u);
  EXPECT_NEAR(solution.cost, 0, 1e-9);
  for (std::size_t i = 0; i < 3; ++i) {
    const KeySegmentSolution& e = solution.segments[i];
    EXPECT_EQ(e.sample, segments[i].accepted.size() / 2) << "segment " << i;
    ExpectSamePose(e.edited_a, segments[i].baseline_a, 1e-9);
    ExpectSamePose(e.edited_b, segments[i].baseline_b, 1e-9);
    EXPECT_NEAR(e.a_from_baseline.translation_m.norm(), 0, 1e-9);
    EXPECT_NEAR(e.b_from_baseline.yaw_rad, 0, 1e-9);
  }
}

// The DP against every combination of samples and headings, the translations of each
// combination solved by least squares here (a 2n x 2n normal system), not in closed form.
TEST(InterKey, FindsTheLeastCostOfAllCombinationsWithTheTranslationsSolvedApart) {
  std::vector<KeySegmentChoices> segments = Walk();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> distance(0.6, 1.4), angle(-0.6, 0.6);
  for (KeySegmentChoices& s : segments) {
    for (int n = 0; n < 4; ++n) s.accepted.push_back({distance(rng), angle(rng), angle(rng)});
  }
  InterKeyOptions options;
  options.heading_step_deg = 30;
  options.lambda = 0.7;
  options.prior = 0.2;
  const InterKeySolution solution = SolveInterKey(segments, options).value();
  EXPECT_NEAR(InterKeyCost(segments, solution.segments, options), solution.cost, 1e-9);

  double least = std::numeric_limits<double>::infinity();
  const int headings = 12;
  for (int combo = 0; combo < std::pow(4 * headings, 3); ++combo) {
    std::vector<KeySegmentSolution> e(3);
    int code = combo;
    for (int i = 0; i < 3; ++i) {
      const int sample = code % 4, heading = (code / 4) % headings;
      code /= 4 * headings;
      const RelativePlacement& p = segments[i].accepted[sample];
      const double h = 2 * std::numbers::pi * heading / headings;
      e[i].edited_a.facing_rad = h - p.theta_a_rad;
      e[i].edited_b.facing_rad = h + std::numbers::pi - p.theta_b_rad;
      // B's root relative to A's, for now.
      e[i].edited_b.root_m = p.distance_m * Eigen::Vector2d(std::cos(h), std::sin(h));
    }
    // Minimize over A's roots t_1..t_3 (t_1 = 0: the cost does not depend on a common offset):
    // Σ |a_i − (t_{i+1} − t_i)|² + |b_i − (t_{i+1} + r̄_{i+1} − t_i − r̄_i)|², with d_i free.
    double cost = 0;
    Eigen::Vector2d t = Eigen::Vector2d::Zero();
    e[0].edited_a.root_m = t;
    for (int i = 1; i < 3; ++i) {
      const Eigen::Vector2d a = segments[i].baseline_a.root_m - segments[i - 1].baseline_a.root_m;
      const Eigen::Vector2d b = segments[i].baseline_b.root_m - segments[i - 1].baseline_b.root_m;
      const Eigen::Vector2d w = e[i].edited_b.root_m - e[i - 1].edited_b.root_m;
      // d minimizes |a − d|² + |b − w − d|²: the mean of a and b − w.
      t += 0.5 * (a + b - w);
      e[i].edited_a.root_m = t;
    }
    for (int i = 0; i < 3; ++i) e[i].edited_b.root_m += e[i].edited_a.root_m;
    cost = InterKeyCost(segments, e, options);
    least = std::min(least, cost);
  }
  EXPECT_NEAR(solution.cost, least, 1e-9);

  // The translations it returns are a least-squares optimum: no nudge lowers the cost.
  for (std::size_t i = 0; i < 3; ++i) {
    for (const Eigen::Vector2d& nudge : {Eigen::Vector2d(1e-3, 0), Eigen::Vector2d(0, -1e-3)}) {
      std::vector<KeySegmentSolution> moved = solution.segments;
      moved[i].edited_a.root_m += nudge;
      moved[i].edited_b.root_m += nudge;
      EXPECT_GT(InterKeyCost(segments, moved, options), solution.cost);
    }
  }
}

TEST(InterKey, ALoneKeySegmentTakesTheAcceptedSampleNearestTheBaseline) {
  std::vector<KeySegmentChoices> segments = {Walk()[0]};
  const RelativePlacement base = PlacementOf(segments[0].baseline_a, segments[0].baseline_b);
  // Accepted: only placements 0.2 m to 0.4 m farther than the baseline.
  for (const RelativePlacement& p : LatticeAround(base, 4, 0.05, 0.05)) {
    if (p.distance_m >= base.distance_m + 0.2 - 1e-9) segments[0].accepted.push_back(p);
  }
  const InterKeySolution solution = SolveInterKey(segments).value();
  const RelativePlacement chosen = segments[0].accepted[solution.segments[0].sample];
  EXPECT_NEAR(chosen.distance_m, base.distance_m + 0.2, 1e-9);
  EXPECT_NEAR(chosen.theta_a_rad, base.theta_a_rad, 1e-9);
  EXPECT_NEAR(chosen.theta_b_rad, base.theta_b_rad, 1e-9);
  // The pair stays centred on where it stood: each root moves by half the extra distance.
  const KeySegmentSolution& e = solution.segments[0];
  EXPECT_NEAR((e.edited_a.root_m - segments[0].baseline_a.root_m).norm(), 0.1, 1e-6);
  EXPECT_NEAR((e.edited_b.root_m - segments[0].baseline_b.root_m).norm(), 0.1, 1e-6);
  EXPECT_NEAR(PlacementOf(e.edited_a, e.edited_b).distance_m, chosen.distance_m, 1e-9);
}

// The misfit (the takes' gaze and contact moment) outweighs the pull to the baseline: among a
// ridge of accepted samples, the one that fits is chosen, and the cost counts its misfit.
TEST(InterKey, TheMisfitChoosesAmongAcceptedSamplesAndCountsInTheCost) {
  std::vector<KeySegmentChoices> segments = {Walk()[0]};
  const RelativePlacement base = PlacementOf(segments[0].baseline_a, segments[0].baseline_b);
  for (int i = -4; i <= 4; ++i) {
    segments[0].accepted.push_back(
        {base.distance_m + 0.05 * i, base.theta_a_rad, base.theta_b_rad});
    segments[0].misfit.push_back(0.01 * (i - 3) * (i - 3));  // fits best 0.15 m farther
  }
  const InterKeySolution solution = SolveInterKey(segments).value();
  EXPECT_EQ(solution.segments[0].sample, 7u);
  EXPECT_NEAR(InterKeyCost(segments, solution.segments, {}), solution.cost, 1e-9);
  segments[0].misfit.pop_back();
  EXPECT_FALSE(SolveInterKey(segments).ok());  // one misfit per accepted sample
}

TEST(InterKey, TheTransformsMoveTheBaselinePosesToTheEditedOnes) {
  std::vector<KeySegmentChoices> segments = Walk();
  for (KeySegmentChoices& s : segments) {
    RelativePlacement p = PlacementOf(s.baseline_a, s.baseline_b);
    p.distance_m += 0.15;
    p.theta_a_rad -= 0.2;
    s.accepted = {p};
  }
  const InterKeySolution solution = SolveInterKey(segments).value();
  for (std::size_t i = 0; i < 3; ++i) {
    const KeySegmentSolution& e = solution.segments[i];
    ExpectSamePose(Moved(e.a_from_baseline, segments[i].baseline_a), e.edited_a, 1e-9);
    ExpectSamePose(Moved(e.b_from_baseline, segments[i].baseline_b), e.edited_b, 1e-9);
    const RelativePlacement got = PlacementOf(e.edited_a, e.edited_b);
    EXPECT_NEAR(got.distance_m, segments[i].accepted[0].distance_m, 1e-9);
    EXPECT_NEAR(got.theta_a_rad, segments[i].accepted[0].theta_a_rad, 1e-9);
    EXPECT_NEAR(got.theta_b_rad, segments[i].accepted[0].theta_b_rad, 1e-9);
  }
}

TEST(InterKey, RefusesNothingToChooseAndBadOptions) {
  EXPECT_FALSE(SolveInterKey({}).ok());
  std::vector<KeySegmentChoices> segments = Walk();
  segments[0].accepted = {PlacementOf(segments[0].baseline_a, segments[0].baseline_b)};
  segments[2].accepted = segments[0].accepted;
  const auto none = SolveInterKey(segments);
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.status().message().find("key segment 1"), std::string::npos)
      << none.status().message();
  segments[1].accepted = segments[0].accepted;
  InterKeyOptions bad;
  bad.heading_step_deg = 0;
  EXPECT_FALSE(SolveInterKey(segments, bad).ok());
  bad = {};
  bad.lambda = -1;
  EXPECT_FALSE(SolveInterKey(segments, bad).ok());
}

}  // namespace
}  // namespace ensemble::edit
