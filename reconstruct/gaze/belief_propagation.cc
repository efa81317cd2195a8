#include "reconstruct/gaze/belief_propagation.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

namespace ensemble::gaze {
namespace {

std::string KindName(PairwiseKind kind) {
  switch (kind) {
    case PairwiseKind::kPotts: return "Potts";
    case PairwiseKind::kTruncatedLinear: return "truncated linear";
    case PairwiseKind::kTruncatedQuadratic: return "truncated quadratic";
  }
  return "unknown";
}

bool IsKnownKind(PairwiseKind kind) {
  return kind == PairwiseKind::kPotts || kind == PairwiseKind::kTruncatedLinear ||
         kind == PairwiseKind::kTruncatedQuadratic;
}

float MinOf(std::span<const float> values) {
  return *std::min_element(values.begin(), values.end());
}

// f(d) before weight and truncation.
float LabelDistanceCost(PairwiseKind kind, int distance) {
  switch (kind) {
    case PairwiseKind::kPotts: return distance == 0 ? 0.0F : 1.0F;
    case PairwiseKind::kTruncatedLinear: return static_cast<float>(distance);
    case PairwiseKind::kTruncatedQuadratic: return static_cast<float>(distance) * distance;
  }
  return 0;
}

// out[q] = min_p h[p] + weight (q − p)², by the lower envelope of parabolas (Felzenszwalb and
// Huttenlocher 2012). Double inside: the intersections subtract large nearly equal values.
void QuadraticDistanceTransform(double weight, std::span<const float> h, std::span<float> out,
                                std::vector<int>& apex, std::vector<double>& boundary) {
  const int k = static_cast<int>(h.size());
  apex.assign(k, 0);
  boundary.assign(k + 1, 0);
  auto lifted = [&](int p) { return static_cast<double>(h[p]) + weight * p * p; };
  int hull = 0;  // index of the last parabola in the envelope
  apex[0] = 0;
  boundary[0] = -std::numeric_limits<double>::infinity();
  boundary[1] = std::numeric_limits<double>::infinity();
  for (int q = 1; q < k; ++q) {
    // Parabolas that q's hides are dropped; the first one never is (its boundary is −∞).
    double s = 0;
    while (true) {
      const int p = apex[hull];
      s = (lifted(q) - lifted(p)) / (2 * weight * (q - p));
      if (s > boundary[hull]) break;
      --hull;
    }
    ++hull;
    apex[hull] = q;
    boundary[hull] = s;
    boundary[hull + 1] = std::numeric_limits<double>::infinity();
  }
  int segment = 0;
  for (int q = 0; q < k; ++q) {
    while (boundary[segment + 1] < q) ++segment;
    const int p = apex[segment];
    out[q] = static_cast<float>(weight * (q - p) * (q - p) + h[p]);
  }
}

void ComputeMessageWithScratch(PairwiseKind kind, float weight, float truncation,
                               std::span<const float> h, std::span<float> out,
                               std::vector<int>& apex, std::vector<double>& boundary) {
  const int k = static_cast<int>(h.size());
  const float floor = MinOf(h);
  if (weight == 0) {  // also keeps 0 · ∞ (no truncation) out of the arithmetic
    std::fill(out.begin(), out.end(), floor);
    return;
  }
  switch (kind) {
    case PairwiseKind::kPotts: {
      const float ceiling = floor + weight * std::min(1.0F, truncation);
      for (int y = 0; y < k; ++y) out[y] = std::min(h[y], ceiling);
      return;
    }
    case PairwiseKind::kTruncatedLinear: {
      std::copy(h.begin(), h.end(), out.begin());
      for (int y = 1; y < k; ++y) out[y] = std::min(out[y], out[y - 1] + weight);
      for (int y = k - 2; y >= 0; --y) out[y] = std::min(out[y], out[y + 1] + weight);
      break;
    }
    case PairwiseKind::kTruncatedQuadratic: {
      QuadraticDistanceTransform(weight, h, out, apex, boundary);
      break;
    }
  }
  const float ceiling = floor + weight * truncation;  // ∞ when there is no truncation
  for (int y = 0; y < k; ++y) out[y] = std::min(out[y], ceiling);
}

// costs[y] += EdgeCost(edge, y, other_label) for every label y.
void AddEdgeCosts(const PairwiseMrf::Edge& edge, int other_label, std::span<float> costs) {
  const int k = static_cast<int>(costs.size());
  if (edge.weight == 0) return;
  if (edge.kind == PairwiseKind::kPotts) {
    const float cost = edge.weight * std::min(1.0F, edge.truncation);
    for (int y = 0; y < k; ++y) costs[y] += y == other_label ? 0.0F : cost;
    return;
  }
  for (int y = 0; y < k; ++y) {
    const int distance = y > other_label ? y - other_label : other_label - y;
    costs[y] += edge.weight * std::min(LabelDistanceCost(edge.kind, distance), edge.truncation);
  }
}

// The labels of least cost per node (ties: the lower label).
void ArgminPerNode(std::span<const float> costs, int label_count, std::vector<int>& labels) {
  for (std::size_t v = 0; v < labels.size(); ++v) {
    const float* row = costs.data() + v * label_count;
    labels[v] = static_cast<int>(std::min_element(row, row + label_count) - row);
  }
}

}  // namespace

Status PairwiseMrf::Validate() const {
  if (label_count < 1) {
    return InvalidArgument("MRF label_count is " + std::to_string(label_count) +
                           "; it must be at least 1 (the number of depth steps)");
  }
  if (node_count < 0) {
    return InvalidArgument("MRF node_count is " + std::to_string(node_count) +
                           "; it must be 0 or more");
  }
  const std::int64_t expected = static_cast<std::int64_t>(node_count) * label_count;
  if (static_cast<std::int64_t>(unary.size()) != expected) {
    return InvalidArgument("MRF unary costs hold " + std::to_string(unary.size()) +
                           " values, but node_count × label_count = " + std::to_string(node_count) +
                           " × " + std::to_string(label_count) + " = " + std::to_string(expected) +
                           "; give one cost per node and label, node-major");
  }
  for (std::size_t i = 0; i < unary.size(); ++i) {
    if (!std::isfinite(unary[i])) {
      return InvalidArgument("MRF unary cost of node " + std::to_string(i / label_count) +
                             ", label " + std::to_string(i % label_count) +
                             " is not finite; use a large finite cost to forbid a label");
    }
  }
  for (std::size_t i = 0; i < edges.size(); ++i) {
    const Edge& edge = edges[i];
    const std::string where = "MRF edge " + std::to_string(i) + " (" + std::to_string(edge.a) +
                              ", " + std::to_string(edge.b) + ")";
    if (edge.a < 0 || edge.a >= node_count || edge.b < 0 || edge.b >= node_count) {
      return InvalidArgument(where + " names a node outside 0.." + std::to_string(node_count - 1) +
                             "; fix the edge list or node_count");
    }
    if (edge.a == edge.b) {
      return InvalidArgument(where + " joins a node to itself; fold such a cost into its unary");
    }
    if (!IsKnownKind(edge.kind)) {
      return InvalidArgument(where + " has an unknown pairwise kind " +
                             std::to_string(static_cast<int>(edge.kind)));
    }
    if (!std::isfinite(edge.weight) || edge.weight < 0) {
      return InvalidArgument(where + " has weight " + std::to_string(edge.weight) +
                             "; weights must be finite and >= 0 (BP minimizes, a negative "
                             "smoothness weight would reward differences without bound)");
    }
    if (std::isnan(edge.truncation) || edge.truncation < 0) {
      return InvalidArgument(where + " (" + KindName(edge.kind) + ") has truncation " +
                             std::to_string(edge.truncation) +
                             "; it must be >= 0, or infinity for none");
    }
  }
  return Status::Ok();
}

Status BeliefPropagationOptions::Validate() const {
  if (max_iterations < 0) {
    return InvalidArgument("belief propagation max_iterations is " +
                           std::to_string(max_iterations) + "; it must be 0 or more");
  }
  if (!(damping >= 0 && damping < 1)) {
    return InvalidArgument("belief propagation damping is " + std::to_string(damping) +
                           "; it must be in [0, 1) (0: none; 1 would freeze the messages)");
  }
  if (!(convergence_tolerance >= 0)) {
    return InvalidArgument("belief propagation convergence_tolerance is " +
                           std::to_string(convergence_tolerance) + "; it must be >= 0");
  }
  return Status::Ok();
}

std::string BeliefPropagationResult::Summary() const {
  char text[200];
  std::snprintf(text, sizeof(text),
                "energy %.6g (from %.6g by unaries) after %d sweeps, %s; best at sweep %d", energy,
                initial_energy, iterations, converged ? "converged" : "not converged",
                best_iteration);
  return text;
}

float EdgeCost(const PairwiseMrf::Edge& edge, int label_a, int label_b) {
  if (edge.weight == 0) return 0;
  const int distance = label_a > label_b ? label_a - label_b : label_b - label_a;
  return edge.weight * std::min(LabelDistanceCost(edge.kind, distance), edge.truncation);
}

double MrfEnergy(const PairwiseMrf& field, const std::vector<int>& labels) {
  ENSEMBLE_CHECK(static_cast<int>(labels.size()) == field.node_count, "a labelling of ",
                 labels.size(), " nodes for a field of ", field.node_count);
  const int k = field.label_count;
  double energy = 0;
  for (int v = 0; v < field.node_count; ++v) {
    ENSEMBLE_CHECK(labels[v] >= 0 && labels[v] < k, "node ", v, " has label ", labels[v],
                   " outside 0..", k - 1);
    energy += field.unary[static_cast<std::size_t>(v) * k + labels[v]];
  }
  for (const PairwiseMrf::Edge& edge : field.edges) {
    energy += EdgeCost(edge, labels[edge.a], labels[edge.b]);
  }
  return energy;
}

Result<BeliefPropagationResult> MinimizeByBeliefPropagation(
    const PairwiseMrf& field, const BeliefPropagationOptions& options) {
  ENSEMBLE_RETURN_IF_ERROR(field.Validate().WithContext("belief propagation"));
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());

  const int n = field.node_count;
  const std::size_t k = field.label_count;
  BeliefPropagationResult result;
  result.labels.resize(n);
  ArgminPerNode(field.unary, field.label_count, result.labels);
  result.energy = result.initial_energy = MrfEnergy(field, result.labels);
  if (n == 0 || options.max_iterations == 0) return result;

  // Directed edge 2e sends edge e's message from a to b, 2e + 1 from b to a; d ^ 1 is the reverse.
  // Per node, the directed edges leaving it (compressed rows).
  std::vector<int> first_out(n + 1, 0);
  for (const PairwiseMrf::Edge& edge : field.edges) {
    ++first_out[edge.a + 1];
    ++first_out[edge.b + 1];
  }
  for (int v = 0; v < n; ++v) first_out[v + 1] += first_out[v];
  std::vector<int> outgoing(first_out[n]);
  {
    std::vector<int> fill(first_out.begin(), first_out.end() - 1);
    for (std::size_t e = 0; e < field.edges.size(); ++e) {
      outgoing[fill[field.edges[e].a]++] = static_cast<int>(2 * e);
      outgoing[fill[field.edges[e].b]++] = static_cast<int>(2 * e + 1);
    }
  }

  std::vector<float> messages(2 * field.edges.size() * k, 0.0F);
  auto message = [&](int directed) { return messages.data() + directed * k; };
  std::vector<float> belief(k), h(k), fresh(k);
  std::vector<int> apex;
  std::vector<double> boundary;
  auto compute_belief = [&](int v, float* out) {
    const float* row = field.unary.data() + static_cast<std::size_t>(v) * k;
    std::copy(row, row + k, out);
    for (int i = first_out[v]; i < first_out[v + 1]; ++i) {
      const float* incoming = message(outgoing[i] ^ 1);
      for (std::size_t y = 0; y < k; ++y) out[y] += incoming[y];
    }
  };

  std::vector<int> labels(n);
  std::vector<char> labelled(n);
  const float keep = options.damping;
  for (int sweep = 1; sweep <= options.max_iterations; ++sweep) {
    float largest_change = 0;
    const bool forwards = sweep % 2 == 1;
    for (int step = 0; step < n; ++step) {
      const int v = forwards ? step : n - 1 - step;
      compute_belief(v, belief.data());
      for (int i = first_out[v]; i < first_out[v + 1]; ++i) {
        const int directed = outgoing[i];
        const PairwiseMrf::Edge& edge = field.edges[directed / 2];
        const float* reverse = message(directed ^ 1);
        for (std::size_t y = 0; y < k; ++y) h[y] = belief[y] - reverse[y];
        ComputeMessageWithScratch(edge.kind, edge.weight, edge.truncation, h, fresh, apex,
                                  boundary);
        // Normalize, damp, normalize again (the mix of two vectors of minimum 0 need not reach 0).
        const float fresh_floor = MinOf(fresh);
        float* mixed = fresh.data();
        float* stored = message(directed);
        float floor = std::numeric_limits<float>::infinity();
        for (std::size_t y = 0; y < k; ++y) {
          mixed[y] = (1 - keep) * (mixed[y] - fresh_floor) + keep * stored[y];
          floor = std::min(floor, mixed[y]);
        }
        float change = 0;
        for (std::size_t y = 0; y < k; ++y) {
          const float updated = mixed[y] - floor;
          change = std::max(change, std::abs(updated - stored[y]));
          stored[y] = updated;
        }
        largest_change = std::max(largest_change, change);
      }
    }
    result.iterations = sweep;

    // Decoding, in sweep order: a node's already labelled neighbours count by their edge cost at
    // the label they took, the others by their message. Plain argmin of beliefs would break the
    // ties that truncated linear costs make common (flat min-marginals) independently per node.
    std::fill(labelled.begin(), labelled.end(), 0);
    for (int step = 0; step < n; ++step) {
      const int v = forwards ? step : n - 1 - step;
      const float* row = field.unary.data() + static_cast<std::size_t>(v) * k;
      std::copy(row, row + k, belief.begin());
      for (int i = first_out[v]; i < first_out[v + 1]; ++i) {
        const int directed = outgoing[i];
        const PairwiseMrf::Edge& edge = field.edges[directed / 2];
        const int neighbour = directed % 2 == 0 ? edge.b : edge.a;
        if (labelled[neighbour]) {
          AddEdgeCosts(edge, labels[neighbour], belief);
        } else {
          const float* incoming = message(directed ^ 1);
          for (std::size_t y = 0; y < k; ++y) belief[y] += incoming[y];
        }
      }
      labels[v] = static_cast<int>(std::min_element(belief.begin(), belief.end()) - belief.begin());
      labelled[v] = 1;
    }
    const double energy = MrfEnergy(field, labels);
    if (energy < result.energy) {
      result.energy = energy;
      result.labels = labels;
      result.best_iteration = sweep;
    }
    if (largest_change <= options.convergence_tolerance) {
      result.converged = true;
      break;
    }
  }
  return result;
}

namespace detail {

void ComputeMessage(PairwiseKind kind, float weight, float truncation, std::span<const float> h,
                    std::span<float> out) {
  ENSEMBLE_CHECK(!h.empty() && h.size() == out.size(), "message of ", h.size(), " labels into ",
                 out.size());
  std::vector<int> apex;
  std::vector<double> boundary;
  ComputeMessageWithScratch(kind, weight, truncation, h, out, apex, boundary);
}

void ComputeMessageBruteForce(PairwiseKind kind, float weight, float truncation,
                              std::span<const float> h, std::span<float> out) {
  ENSEMBLE_CHECK(!h.empty() && h.size() == out.size(), "message of ", h.size(), " labels into ",
                 out.size());
  const PairwiseMrf::Edge edge{
      .a = 0, .b = 1, .weight = weight, .kind = kind, .truncation = truncation};
  const int k = static_cast<int>(h.size());
  for (int yb = 0; yb < k; ++yb) {
    float best = std::numeric_limits<float>::infinity();
    for (int ya = 0; ya < k; ++ya) best = std::min(best, h[ya] + EdgeCost(edge, ya, yb));
    out[yb] = best;
  }
}

}  // namespace detail
}  // namespace ensemble::gaze
