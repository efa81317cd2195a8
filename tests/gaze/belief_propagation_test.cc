#include "reconstruct/gaze/belief_propagation.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace ensemble::gaze {
namespace {

using ::testing::HasSubstr;

constexpr float kNoTruncation = std::numeric_limits<float>::infinity();

// The minimum energy over all K^N labellings (small fields only).
double BruteForceMinimum(const PairwiseMrf& field) {
  std::vector<int> labels(field.node_count, 0);
  double best = std::numeric_limits<double>::infinity();
  while (true) {
    best = std::min(best, MrfEnergy(field, labels));
    int v = 0;
    while (v < field.node_count && ++labels[v] == field.label_count) labels[v++] = 0;
    if (v == field.node_count) return best;
  }
}

PairwiseMrf RandomUnaries(int node_count, int label_count, float max_cost, std::mt19937& rng) {
  PairwiseMrf field;
  field.node_count = node_count;
  field.label_count = label_count;
  std::uniform_real_distribution<float> cost(0, max_cost);
  field.unary.resize(static_cast<std::size_t>(node_count) * label_count);
  for (float& c : field.unary) c = cost(rng);
  return field;
}

PairwiseMrf::Edge RandomEdge(int a, int b, std::mt19937& rng) {
  std::uniform_int_distribution<int> kind(0, 2);
  std::uniform_real_distribution<float> weight(0.5F, 3.0F);
  const float truncations[] = {1.0F, 2.0F, 4.5F, kNoTruncation};
  std::uniform_int_distribution<int> truncation(0, 3);
  return {.a = a,
          .b = b,
          .weight = weight(rng),
          .kind = static_cast<PairwiseKind>(kind(rng)),
          .truncation = truncations[truncation(rng)]};
}

// A width × height grid, node = y * width + x, with 4-neighbour edges like `smooth` and, when
// `mirror` is given, an edge like it between (x, y) and (width − 1 − x, y) for x < width / 2.
struct GridEdges {
  PairwiseMrf::Edge smooth;
  std::optional<PairwiseMrf::Edge> mirror = std::nullopt;
};
void AddGridEdges(int width, int height, const GridEdges& spec, PairwiseMrf& field) {
  auto node = [width](int x, int y) { return y * width + x; };
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      PairwiseMrf::Edge edge = spec.smooth;
      edge.a = node(x, y);
      if (x + 1 < width) {
        edge.b = node(x + 1, y);
        field.edges.push_back(edge);
      }
      if (y + 1 < height) {
        edge.b = node(x, y + 1);
        field.edges.push_back(edge);
      }
      if (spec.mirror && x < width / 2) {
        PairwiseMrf::Edge mirror = *spec.mirror;
        mirror.a = node(x, y);
        mirror.b = node(width - 1 - x, y);
        field.edges.push_back(mirror);
      }
    }
  }
}

// ---- Exactness on trees ----

TEST(BeliefPropagationTest, IsExactOnChainsAndTrees) {
  for (unsigned seed = 1; seed <= 10; ++seed) {
    std::mt19937 rng(seed);
    // A chain of 6 nodes, 4 labels, every edge of a random kind.
    PairwiseMrf chain = RandomUnaries(/*node_count=*/6, /*label_count=*/4, /*max_cost=*/10, rng);
    for (int v = 0; v + 1 < chain.node_count; ++v) chain.edges.push_back(RandomEdge(v, v + 1, rng));
    // A tree of 7 nodes (a root with two branches, one of them forked), 3 labels; edges listed
    // out of order, ends swapped, to show neither matters.
    PairwiseMrf tree = RandomUnaries(/*node_count=*/7, /*label_count=*/3, /*max_cost=*/6, rng);
    for (auto [a, b] : {std::pair{3, 1}, {0, 1}, {1, 2}, {0, 4}, {5, 4}, {4, 6}}) {
      tree.edges.push_back(RandomEdge(a, b, rng));
    }
    for (const PairwiseMrf* field : {&chain, &tree}) {
      const double optimum = BruteForceMinimum(*field);
      const Result<BeliefPropagationResult> result = MinimizeByBeliefPropagation(*field);
      ASSERT_TRUE(result.ok()) << result.status().ToString();
      EXPECT_NEAR(result->energy, optimum, 1e-4) << "seed " << seed << ": " << result->Summary();
      EXPECT_TRUE(result->converged) << "seed " << seed << ": " << result->Summary();
      EXPECT_DOUBLE_EQ(result->energy, MrfEnergy(*field, result->labels));
    }
  }
}

TEST(BeliefPropagationTest, UndampedBpIsExactOnAChainAfterTwoSweeps) {
  // Forward then backward sweep: every message of a chain is final after two sweeps.
  std::mt19937 rng(42);
  PairwiseMrf chain = RandomUnaries(/*node_count=*/6, /*label_count=*/4, /*max_cost=*/10, rng);
  for (int v = 0; v + 1 < chain.node_count; ++v) chain.edges.push_back(RandomEdge(v, v + 1, rng));
  BeliefPropagationOptions options;
  options.damping = 0;
  options.max_iterations = 2;
  const Result<BeliefPropagationResult> result = MinimizeByBeliefPropagation(chain, options);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_NEAR(result->energy, BruteForceMinimum(chain), 1e-4);
}

// ---- Loopy graphs: a 3 × 3 grid with mirror edges between columns 0 and 2 ----

TEST(BeliefPropagationTest, IsCloseToTheOptimumOnASmallLoopyGridWithMirrorEdges) {
  constexpr int kSeeds = 20;
  int exact = 0;
  double worst_ratio = 1;
  for (unsigned seed = 1; seed <= kSeeds; ++seed) {
    std::mt19937 rng(seed);
    PairwiseMrf field = RandomUnaries(/*node_count=*/9, /*label_count=*/3, /*max_cost=*/4, rng);
    std::uniform_real_distribution<float> weight(0.5F, 2.0F);
    for (int y = 0; y < 3; ++y) {
      for (int x = 0; x < 3; ++x) {
        const int v = y * 3 + x;
        if (x < 2) {
          field.edges.push_back({.a = v,
                                 .b = v + 1,
                                 .weight = weight(rng),
                                 .kind = PairwiseKind::kTruncatedLinear,
                                 .truncation = 2});
        }
        if (y < 2) {
          field.edges.push_back({.a = v,
                                 .b = v + 3,
                                 .weight = weight(rng),
                                 .kind = PairwiseKind::kTruncatedLinear,
                                 .truncation = 2});
        }
      }
      field.edges.push_back(
          {.a = y * 3, .b = y * 3 + 2, .weight = weight(rng), .kind = PairwiseKind::kPotts});
    }
    const double optimum = BruteForceMinimum(field);
    const Result<BeliefPropagationResult> result = MinimizeByBeliefPropagation(field);
    ASSERT_TRUE(result.ok()) << result.status().ToString();
    EXPECT_GE(result->energy, optimum - 1e-4);
    EXPECT_LE(result->energy, result->initial_energy);
    const double ratio = result->energy / optimum;
    worst_ratio = std::max(worst_ratio, ratio);
    // Loopy BP guarantees neither. Measured on seeds 1..500 of this generator: the optimum on
    // 92 %, 95th percentile 1.020, worst 1.099; on these 20, 19 exact and the worst 1.049.
    EXPECT_LE(ratio, 1.10) << "seed " << seed << ": optimum " << optimum << ", "
                           << result->Summary();
    if (result->energy <= optimum + 1e-4) ++exact;
  }
  std::printf("3x3 grid + mirror edges, K=3: optimum reached on %d of %d seeds, worst ratio %.4f\n",
              exact, kSeeds, worst_ratio);
  EXPECT_GE(exact, kSeeds * 8 / 10);
}

// ---- The O(K) messages against the O(K²) definition ----

TEST(BeliefPropagationTest, DistanceTransformMessagesEqualTheBruteForceMessages) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> cost(0, 20);
  for (PairwiseKind kind :
       {PairwiseKind::kPotts, PairwiseKind::kTruncatedLinear, PairwiseKind::kTruncatedQuadratic}) {
    for (int k : {1, 2, 3, 5, 16, 64}) {
      for (float weight : {0.0F, 0.3F, 1.0F, 7.0F}) {
        for (float truncation : {0.0F, 0.5F, 3.0F, 40.0F, kNoTruncation}) {
          for (int trial = 0; trial < 5; ++trial) {
            std::vector<float> h(k);
            for (float& c : h) c = cost(rng);
            if (trial == 4) std::fill(h.begin(), h.end(), 2.5F);  // flat: every label ties
            std::vector<float> fast(k), reference(k);
            detail::ComputeMessage(kind, weight, truncation, h, fast);
            detail::ComputeMessageBruteForce(kind, weight, truncation, h, reference);
            for (int y = 0; y < k; ++y) {
              ASSERT_NEAR(fast[y], reference[y], 1e-4F * (1 + std::abs(reference[y])))
                  << "kind " << static_cast<int>(kind) << ", K " << k << ", weight " << weight
                  << ", truncation " << truncation << ", label " << y;
            }
          }
        }
      }
    }
  }
}

// ---- Denoising a depth step ----

TEST(BeliefPropagationTest, RecoversADepthStepFromNoisyUnaries) {
  constexpr int kSize = 40;
  constexpr int kLabels = 32;
  constexpr int kNear = 8, kFar = 22;  // depth labels either side of the step at x = 17
  for (unsigned seed : {1U, 2U, 3U}) {
    std::mt19937 rng(seed);
    std::normal_distribution<float> noise(0, 2);
    std::uniform_real_distribution<float> unit(0, 1);
    std::uniform_int_distribution<int> anywhere(0, kLabels - 1);
    PairwiseMrf field;
    field.node_count = kSize * kSize;
    field.label_count = kLabels;
    std::vector<int> truth(field.node_count);
    for (int y = 0; y < kSize; ++y) {
      for (int x = 0; x < kSize; ++x) {
        const int v = y * kSize + x;
        truth[v] = x < 17 ? kNear : kFar;
        // A robust data cost around a noisy observation; 20 % of observations are outliers.
        const float observed = unit(rng) < 0.2F ? anywhere(rng) : truth[v] + noise(rng);
        for (int label = 0; label < kLabels; ++label) {
          field.unary.push_back(std::min(std::abs(label - observed), 6.0F));
        }
      }
    }
    AddGridEdges(kSize, kSize,
                 {.smooth = {.weight = 3, .kind = PairwiseKind::kTruncatedLinear, .truncation = 4}},
                 field);
    const Result<BeliefPropagationResult> result = MinimizeByBeliefPropagation(field);
    ASSERT_TRUE(result.ok()) << result.status().ToString();
    auto correct_share = [&](const std::vector<int>& labels) {
      int correct = 0;
      for (int v = 0; v < field.node_count; ++v) correct += labels[v] == truth[v];
      return static_cast<double>(correct) / field.node_count;
    };
    std::vector<int> by_unaries(field.node_count);
    for (int v = 0; v < field.node_count; ++v) {
      const float* row = field.unary.data() + v * kLabels;
      by_unaries[v] = static_cast<int>(std::min_element(row, row + kLabels) - row);
    }
    std::printf(
        "40x40 step, seed %u: %.1f %% correct by BP, %.1f %% by unaries alone; energy of the "
        "truth %.6g, %s\n",
        seed, 100 * correct_share(result->labels), 100 * correct_share(by_unaries),
        MrfEnergy(field, truth), result->Summary().c_str());
    EXPECT_GE(correct_share(result->labels), 0.95) << "seed " << seed;
    EXPECT_LT(correct_share(by_unaries), 0.5) << "seed " << seed;  // far from it alone
    // Loopy BP may stop short of the truth's energy (off-by-one patches), but not by much.
    EXPECT_LE(result->energy, 1.01 * MrfEnergy(field, truth)) << "seed " << seed;
  }
}

// ---- The symmetry prior: mirror edges carry the informative half to the other ----

TEST(BeliefPropagationTest, MirrorEdgesRecoverTheHalfWithoutData) {
  constexpr int kWidth = 16, kHeight = 12, kLabels = 16;
  // A symmetric relief: patches of constant depth that change across rows and columns, so that
  // smoothness alone cannot continue the left half into the right one.
  auto depth = [](int x, int y) {
    const int mirrored_x = std::min(x, kWidth - 1 - x);
    return (5 * (mirrored_x / 2) + 7 * (y / 3)) % kLabels;
  };
  std::mt19937 rng(99);
  std::normal_distribution<float> noise(0, 0.3F);
  auto build = [&](bool with_mirror) {
    PairwiseMrf field;
    field.node_count = kWidth * kHeight;
    field.label_count = kLabels;
    for (int y = 0; y < kHeight; ++y) {
      for (int x = 0; x < kWidth; ++x) {
        for (int label = 0; label < kLabels; ++label) {
          // Left half: a data cost around the truth; right half: no information at all.
          const float cost = std::min(std::abs(static_cast<float>(label - depth(x, y))), 4.0F);
          field.unary.push_back(x < kWidth / 2 ? cost + noise(rng) : 0.0F);
        }
      }
    }
    GridEdges edges{
        .smooth = {.weight = 0.3F, .kind = PairwiseKind::kTruncatedLinear, .truncation = 2}};
    if (with_mirror) edges.mirror = PairwiseMrf::Edge{.weight = 3.0F, .kind = PairwiseKind::kPotts};
    AddGridEdges(kWidth, kHeight, edges, field);
    return field;
  };
  auto right_half_correct = [&](const std::vector<int>& labels) {
    int correct = 0, total = 0;
    for (int y = 0; y < kHeight; ++y) {
      for (int x = kWidth / 2; x < kWidth; ++x) {
        correct += labels[y * kWidth + x] == depth(x, y);
        ++total;
      }
    }
    return static_cast<double>(correct) / total;
  };
  const Result<BeliefPropagationResult> with_mirror = MinimizeByBeliefPropagation(build(true));
  const Result<BeliefPropagationResult> without = MinimizeByBeliefPropagation(build(false));
  ASSERT_TRUE(with_mirror.ok()) << with_mirror.status().ToString();
  ASSERT_TRUE(without.ok()) << without.status().ToString();
  std::printf("right half without data: %.1f %% correct with mirror edges, %.1f %% without\n",
              100 * right_half_correct(with_mirror->labels),
              100 * right_half_correct(without->labels));
  EXPECT_GE(right_half_correct(with_mirror->labels), 0.95);
  EXPECT_LT(right_half_correct(without->labels), 0.5);
}

// ---- Degenerate fields ----

TEST(BeliefPropagationTest, HandlesEmptyAndSingleLabelFields) {
  const Result<BeliefPropagationResult> empty = MinimizeByBeliefPropagation(
      PairwiseMrf{.node_count = 0, .label_count = 3, .unary = {}, .edges = {}});
  ASSERT_TRUE(empty.ok()) << empty.status().ToString();
  EXPECT_TRUE(empty->labels.empty());
  EXPECT_EQ(empty->energy, 0);

  PairwiseMrf single{.node_count = 2,
                     .label_count = 1,
                     .unary = {1.5F, 2.0F},
                     .edges = {{.a = 0, .b = 1, .weight = 4}}};
  const Result<BeliefPropagationResult> result = MinimizeByBeliefPropagation(single);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_EQ(result->labels, (std::vector<int>{0, 0}));
  EXPECT_NEAR(result->energy, 3.5, 1e-6);
}

TEST(BeliefPropagationTest, ZeroIterationsGiveTheLabelsOfLeastUnaryCost) {
  PairwiseMrf field{.node_count = 2,
                    .label_count = 3,
                    .unary = {3, 1, 2, 0, 5, 5},
                    .edges = {{.a = 0, .b = 1, .weight = 10, .kind = PairwiseKind::kPotts}}};
  const Result<BeliefPropagationResult> result =
      MinimizeByBeliefPropagation(field, {.max_iterations = 0});
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_EQ(result->labels, (std::vector<int>{1, 0}));
  EXPECT_NEAR(result->energy, 11, 1e-6);
  // With the sweeps, the Potts edge pulls both to one label: {0, 0} costs 3.
  const Result<BeliefPropagationResult> solved = MinimizeByBeliefPropagation(field);
  ASSERT_TRUE(solved.ok());
  EXPECT_EQ(solved->labels, (std::vector<int>{0, 0}));
  EXPECT_NEAR(solved->energy, 3, 1e-6);
}

// ---- Validation ----

PairwiseMrf SmallValidField() {
  return {.node_count = 3,
          .label_count = 2,
          .unary = {0, 1, 1, 0, 0.5F, 0.5F},
          .edges = {{.a = 0, .b = 1}, {.a = 1, .b = 2, .kind = PairwiseKind::kPotts}}};
}

TEST(BeliefPropagationTest, ValidateRejectsMalformedFields) {
  EXPECT_TRUE(SmallValidField().Validate().ok());

  auto expect_invalid = [](const PairwiseMrf& field, const std::string& fragment) {
    const Status status = field.Validate();
    EXPECT_EQ(status.code(), StatusCode::kInvalidArgument) << fragment;
    EXPECT_THAT(status.message(), HasSubstr(fragment));
    // The solver refuses it with the same explanation.
    const Result<BeliefPropagationResult> result = MinimizeByBeliefPropagation(field);
    EXPECT_FALSE(result.ok());
    EXPECT_THAT(result.status().message(), HasSubstr(fragment));
  };

  PairwiseMrf field = SmallValidField();
  field.edges.push_back({.a = 1, .b = 3});
  expect_invalid(field, "MRF edge 2 (1, 3) names a node outside 0..2");

  field = SmallValidField();
  field.edges.push_back({.a = -1, .b = 0});
  expect_invalid(field, "names a node outside");

  field = SmallValidField();
  field.edges[0].b = 0;
  expect_invalid(field, "joins a node to itself");

  field = SmallValidField();
  field.unary.pop_back();
  expect_invalid(field, "unary costs hold 5 values, but node_count × label_count = 3 × 2 = 6");

  field = SmallValidField();
  field.unary[3] = std::numeric_limits<float>::quiet_NaN();
  expect_invalid(field, "unary cost of node 1, label 1 is not finite");

  field = SmallValidField();
  field.edges[1].weight = -0.5F;
  expect_invalid(field, "MRF edge 1 (1, 2) has weight -0.5");

  field = SmallValidField();
  field.edges[0].truncation = -1;
  expect_invalid(field, "must be >= 0, or infinity for none");

  field = SmallValidField();
  field.label_count = 0;
  field.unary.clear();
  expect_invalid(field, "label_count is 0; it must be at least 1");

  field = SmallValidField();
  field.node_count = -2;
  expect_invalid(field, "node_count is -2");
}

TEST(BeliefPropagationTest, OptionsValidateTheirRanges) {
  EXPECT_TRUE(BeliefPropagationOptions{}.Validate().ok());
  EXPECT_THAT(BeliefPropagationOptions{.max_iterations = -1}.Validate().message(),
              HasSubstr("max_iterations is -1"));
  EXPECT_THAT(BeliefPropagationOptions{.damping = 1}.Validate().message(),
              HasSubstr("must be in [0, 1)"));
  EXPECT_THAT(BeliefPropagationOptions{.damping = -0.1F}.Validate().message(),
              HasSubstr("damping"));
  EXPECT_THAT(BeliefPropagationOptions{.convergence_tolerance = -1}.Validate().message(),
              HasSubstr("convergence_tolerance"));
  const Result<BeliefPropagationResult> result =
      MinimizeByBeliefPropagation(SmallValidField(), {.damping = 2});
  EXPECT_EQ(result.status().code(), StatusCode::kInvalidArgument);
}

// ---- Timing (printed, not asserted) ----

TEST(BeliefPropagationTest, TimesAFaceSizedGridWithMirrorEdges) {
  constexpr int kSize = 64, kLabels = 32;
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0, 2);
  PairwiseMrf field;
  field.node_count = kSize * kSize;
  field.label_count = kLabels;
  for (int y = 0; y < kSize; ++y) {
    for (int x = 0; x < kSize; ++x) {
      // A symmetric dome, observed with noise.
      const float dx = (std::min(x, kSize - 1 - x) - kSize / 2.0F) / kSize;
      const float dy = (y - kSize / 2.0F) / kSize;
      const float observed = 24 * (1 - 2 * (dx * dx + dy * dy)) + noise(rng);
      for (int label = 0; label < kLabels; ++label) {
        field.unary.push_back(std::min(std::abs(label - observed), 5.0F));
      }
    }
  }
  AddGridEdges(kSize, kSize,
               {.smooth = {.weight = 1, .kind = PairwiseKind::kTruncatedLinear, .truncation = 3},
                .mirror = PairwiseMrf::Edge{.weight = 2, .kind = PairwiseKind::kPotts}},
               field);
  const auto start = std::chrono::steady_clock::now();
  const Result<BeliefPropagationResult> result = MinimizeByBeliefPropagation(field);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  std::printf("64x64 grid, K=32, %zu edges (mirror included): %.1f ms, %.2f ms per sweep; %s\n",
              field.edges.size(), 1e3 * seconds, 1e3 * seconds / result->iterations,
              result->Summary().c_str());
  EXPECT_LT(result->energy, result->initial_energy);
}

}  // namespace
}  // namespace ensemble::gaze
