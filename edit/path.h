// Path optimization of transitional segments (Section 4.1.4.2, Eq. 29–37): once the key segments
// are placed, each actor's transitional segment between two of them is bent so that it starts and
// ends where the key segments now put it, while keeping the original motion's accelerations and
// speeds.
//
// Frames 0..m of a transitional segment: frame 0 is the last frame of the preceding key segment,
// frame m the first of the following one; both are fixed by the key segments. Per interior frame
// i = 1..m−1 the edited root C̄_i (x, y on the floor) and facing φ̄_i (a rotation about the
// vertical) are free; the facing enters as the unit vector F̄_i = (cos φ̄_i, sin φ̄_i). Eq. 29,
//   f = Σ_{i=1}^{m−1} δ f_a(C̄_i) + (1 − δ) ω^C_i f_v(C̄_i)
//                     + λ [δ f_a(F̄_i) + (1 − δ) ω^F_i f_v(F̄_i)],
// with f_a the squared change of the second difference (Eq. 30–31) and f_v that of the central
// difference over 2 (Eq. 32–33), both against the original at frames i−1, i, i+1. The weights
// ω^C_i, ω^F_i (Eq. 34–35) fall from 1 to 0 around the editor's knees v_k, r_k as the original
// speeds v_i, r_i (Eq. 36–37, r_i from unit facing vectors) rise: where the actor moved fast,
// its speed may change more.
//
// The translation terms are a linear least-squares problem; the facing terms are not (they see
// cos, sin). They share no term, so each is solved apart with Ceres, started from the original
// moved by the two end offsets blended linearly over i/m (for translations the blend has f_a = 0
// already); the facings with small first steps, which keep them on the start's branch.
//
// Facings are not wrapped: an interior facing stays on the branch of the original facing plus the
// blended end offset (the solver starts there and moves continuously), so a continuous original
// track gives a continuous edited one. The facing offsets of the two ends are taken the short
// way round (within π of each other).
#pragma once

#include <vector>

#include "core/status.h"
#include "edit/placement.h"

namespace ensemble::edit {

struct PathWeights {
  double lambda = 1.0;  // rotation (unit facing vectors) against translation (metres)
  double delta = 0.5;   // acceleration terms f_a against speed terms f_v
  // Steepness of Eq. 34–35, per m/frame for positions and per rad/frame for facings (both speeds
  // are per frame; a unit facing vector's chord is close to its angle).
  double alpha = 100;
  double v_k_m_per_frame = 0.02;    // Eq. 34's knee: ω^C = ½ at this original speed
  double r_k_rad_per_frame = 0.02;  // Eq. 35's knee: ω^F = ½ at this original rotation speed

  // All finite; lambda, alpha, v_k, r_k >= 0; 0 <= delta <= 1. With delta = 0 only the speed
  // terms are left, and they skip frame i itself: every other frame is then free (not unique).
  Status Validate() const;
};

// Eq. 34–35: 1 / (1 + exp(α (speed − knee))), computed without overflow for any α.
double SpeedWeight(double speed, double knee, double alpha);

// `original`: the segment's poses of frames 0..m in the baseline (m >= 2). `edited_first`,
// `edited_last`: where frames 0 and m are after editing. Returns the edited poses of frames 0..m,
// minimizing Eq. 29; frames 0 and m are the given ends, exactly. Fails on m < 2, a non-finite
// pose, invalid weights, or when the solver does (the message says which).
Result<std::vector<FloorPose>> OptimizePath(const std::vector<FloorPose>& original,
                                            const FloorPose& edited_first,
                                            const FloorPose& edited_last,
                                            const PathWeights& weights = {});

// Eq. 29 of `edited` against `original` (same length, m >= 2), for reports and checks.
Result<double> PathObjective(const std::vector<FloorPose>& original,
                             const std::vector<FloorPose>& edited, const PathWeights& weights = {});

}  // namespace ensemble::edit
