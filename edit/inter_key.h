// Inter-key optimization (Section 4.1.4.1, Eq. 26–28): one accepted placement per key segment,
// and where the pair stands, chosen together by dynamic programming.
//
// The baseline gives each key segment i the poses of A and B (root C on the floor, facing F).
// The edited poses keep the segment's chosen relative placement (Eq. 27–28): with the pair's
// heading h (the direction from A's root to B's) and A's root t_i,
//   C̄_A = t_i,  C̄_B = t_i + L u(h),  F̄_A = h − θ_A,  F̄_B = h + π − θ_B.
// Eq. 26 asks the moves of each root between consecutive key segments to stay what they were,
// and the facings to stay. Its translation terms, minimized over the free move d = t_{i+1} − t_i,
// leave ½ |(r_{i+1} − r_i) − (r̄_{i+1} − r̄_i)|², r = C_B − C_A the relative position: a cost of
// neighbouring states only. A state is then (distance L, heading h on a discrete set), with the
// best (θ_A, θ_B) accepted at that L for its facing terms, and a chain DP over the key segments
// is exact on that heading set. The translations follow in closed form, their common offset
// chosen to stay nearest the baseline.
//
// Eq. 26 has no term that chooses among a lone key segment's accepted samples (none without a
// neighbour, and the facing terms only fix θ_A − θ_B). Terms of ours do: each sample's misfit
// (actors who look at each other were captured looking where the other stood; the parts should
// first meet when the editor saw them meet), and a `prior` that pulls r̄ towards the baseline's
// r (the editor's initial placement is their guess of where the actors stood), which decides
// what the misfit leaves open.
#pragma once

#include <vector>

#include "core/status.h"
#include "edit/placement.h"

namespace ensemble::edit {

struct InterKeyOptions {
  double lambda = 1.0;            // facing terms against translation terms (Eq. 26)
  double heading_step_deg = 1.0;  // the pair headings tried
  double prior = 0.1;  // weight of |r̄ − r|² (m⁻², like Eq. 26's translation terms)

  Status Validate() const;
};

// One key segment's input: its poses in the baseline and its accepted placements.
struct KeySegmentChoices {
  FloorPose baseline_a, baseline_b;
  std::vector<RelativePlacement> accepted;
  // Per accepted sample, how badly it fits what the takes show beyond the constraints (the
  // editor's weighted gaze and contact-moment misfits, edit/key_segment.h); empty: 0.
  std::vector<double> misfit;
};

struct KeySegmentSolution {
  std::size_t sample = 0;  // index into `accepted`
  FloorPose edited_a, edited_b;
  // The floor transforms that move each actor's baseline pose to its edited one.
  FloorTransform a_from_baseline, b_from_baseline;
};

struct InterKeySolution {
  std::vector<KeySegmentSolution> segments;
  double cost = 0;  // Eq. 26 with the prior term
};

// Fails when there are no key segments, a segment has no accepted placement (naming it by
// index), or the options are invalid.
Result<InterKeySolution> SolveInterKey(const std::vector<KeySegmentChoices>& segments,
                                       const InterKeyOptions& options = {});

// Eq. 26 (with the prior) of given edited poses, for checks: the translation terms use the
// edited roots as they are.
double InterKeyCost(const std::vector<KeySegmentChoices>& segments,
                    const std::vector<KeySegmentSolution>& solution,
                    const InterKeyOptions& options);

}  // namespace ensemble::edit
