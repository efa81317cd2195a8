// Temporal alignment of segment pairs (the paper's Eq. 22–23) and the relative placement of two
// actors on the floor (Section 4.1.3.2): P = (L, θ_A, θ_B), the distance between the AHVs' root
// nodes on the floor and each actor's facing against the line between them.
//
// Angles are radians, counter-clockwise seen from above (about +z, the world's up). θ_A is the
// angle from A's facing to the direction from A's root to B's; θ_B from B's facing to the
// direction from B's root to A's. Face to face is θ_A = θ_B = 0.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "core/status.h"
#include "edit/ahv.h"

namespace ensemble::edit {

// Eq. 22–23: a pair of segments of τ_A and τ_B frames is brought to min(τ_A, τ_B) frames by
// linear stretching of the longer one. Its frame n for aligned frame m is the nearest to
// m (τ_long − 1) / (τ_short − 1), so that first and last frames map onto first and last frames:
// Eq. 22's ⌊m τ_long / τ_short⌋ would drop up to τ_long / τ_short − 1 frames at the end, where a
// key segment's moment of contact often is. Returns, per segment, the source frame (relative to
// its segment) of every aligned frame.
struct AlignedSegments {
  std::vector<int> frames_a, frames_b;
};
Result<AlignedSegments> AlignSegments(int frames_a, int frames_b);

// An actor's position and facing on the floor.
struct FloorPose {
  Eigen::Vector2d root_m = Eigen::Vector2d::Zero();
  double facing_rad = 0;  // the direction the actor faces, from +x
};

// The mean facing of gaze (or body) directions, projected on the floor; fails when they cancel
// out or are all vertical.
Result<double> MeanFacingRad(const std::vector<Eigen::Vector3d>& directions_in_world);

struct RelativePlacement {
  double distance_m = 0;  // L
  double theta_a_rad = 0;
  double theta_b_rad = 0;
};

// The placement of two poses (angles wrapped to (−π, π]).
RelativePlacement PlacementOf(const FloorPose& a, const FloorPose& b);

// The floor transform that turns `from` into `to` (about from's root, then the move).
FloorTransform TransformBetween(const FloorPose& from, const FloorPose& to);
// A pose moved by a floor transform.
FloorPose Moved(const FloorTransform& transform, const FloorPose& pose);
// `first`, then `second`, as one floor transform (about first's pivot).
FloorTransform Compose(const FloorTransform& second, const FloorTransform& first);

// Keeping A where it is, the floor transform that moves B (now at `b`) to `placement`.
FloorTransform PlaceB(const FloorPose& a, const FloorPose& b, const RelativePlacement& placement);

// Wraps an angle to (−π, π].
double WrapAngle(double rad);

}  // namespace ensemble::edit
