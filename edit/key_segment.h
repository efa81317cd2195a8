// The editor's constraints on one key segment pair (Section 4.1.3.1), tested at a relative
// placement of B against A: the body-action type from the interaction dictionary on the touching
// parts, mutual visibility (Eq. 24) and fidelity (Eq. 25).
//
// A stays where it was captured; a placement P moves B by PlaceB (edit/placement.h) from B's
// captured pose. Each actor's pose is its body AHV's root on the floor and its mean gaze facing.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/occupancy.h"
#include "core/status.h"
#include "edit/ahv.h"
#include "edit/interaction.h"
#include "edit/placement.h"

namespace ensemble::edit {

// One actor's key segment, already aligned (AlignSegments): per frame its labelled occupancy
// and, for mutual visibility, its gazing cone.
struct ActorSegment {
  std::vector<OccupancyGrid> occupancy;
  std::vector<GazeCone> gaze;  // one per frame, or empty (then no visibility constraint)
};

struct KeySegmentSpec {
  InteractionType type = InteractionType::kContactAtSomeMoment;
  bool b_first = false;  // the type's first region is B's (ParseInteraction's "0&+")
  InterestVolume interest_a, interest_b;  // the parts whose actions make the interaction
  // Pairs of A's and B's interest volumes that must never touch (fidelity).
  std::vector<std::pair<InterestVolume, InterestVolume>> never_touch;
  // Frames of the segment (0..τ−1) at which the interest volumes should first meet (share a
  // voxel): the moment an editor saw the contact in a take. Not a constraint:
  // ContactMomentMisfit ranks by it.
  std::vector<int> contact_frames;
  // Mutual visibility (Eq. 24): at every frame each actor's gazing cone holds part of the
  // other's `visible_*` (what of A B must see, what of B A must see; the body when empty), the
  // cones built with this aperture and height (Section 2.1.3).
  bool mutual_visibility = true;
  InterestVolume visible_a, visible_b;
  double cone_aperture_deg = 60.0, cone_height_m = 5.0;
  InteractionTolerances tolerances;
};

struct PlacementVerdict {
  bool satisfied = false;
  std::string failed;  // the constraint that failed and why; empty when satisfied
};

class KeySegmentConstraints {
 public:
  // Fails when the segments differ in length or grid, an interest volume is empty, or mutual
  // visibility is asked without gaze for every frame.
  static Result<KeySegmentConstraints> Create(const ActorSegment& a, const ActorSegment& b,
                                              const KeySegmentSpec& spec);

  const FloorPose& pose_a() const { return pose_a_; }
  const FloorPose& pose_b() const { return pose_b_; }
  int duration_frames() const { return body_a_.duration_frames(); }

  // The constraints at `placement`, cheapest first: the type on the touching parts, then
  // visibility, then fidelity.
  PlacementVerdict Test(const RelativePlacement& placement) const;

  // How far each actor's gaze turns from the other at `placement`: the mean over frames of the
  // squared floor-plane angles (rad²) between A's gaze and the line from A's eyes to B's, plus
  // the same for B. 0 without gaze. Not a constraint: it ranks accepted placements, since actors
  // who look at each other were captured looking where the other stood.
  double GazeMisfit(const RelativePlacement& placement) const;

  // How far from `contact_frames` the interest volumes first share a voxel at `placement` (not
  // merely within `contact_voxels`: strikes easing to a stop come that close frames early): the
  // mean squared difference (frames²); 0 without contact frames, τ² when they never meet.
  double ContactMomentMisfit(const RelativePlacement& placement) const;

  // For parts in contact throughout (0&0a, a handshake): the mean over frames of the squared
  // distance (m²) between the interest volumes' centroids at `placement`. 0 for other types. Not
  // a constraint: the parts touch over a range of placements (hands slide along each other), and
  // a grip holds where the parts meet, not at the range's end.
  double GripMisfit(const RelativePlacement& placement) const;

 private:
  KeySegmentConstraints() = default;
  InteractionCheck TypeCheck(const FloorTransform& b_moved) const;

  KeySegmentSpec spec_;
  ActionHistoryVolume body_a_, body_b_, part_a_, part_b_;
  std::vector<std::pair<ActionHistoryVolume, ActionHistoryVolume>> never_touch_;
  std::vector<GazeCone> gaze_a_, gaze_b_;
  // Per frame, the interest volumes' centroids (0&0a only), each in its own take.
  std::vector<std::optional<Eigen::Vector3d>> part_centroids_a_, part_centroids_b_;
  // Per frame, the visible volume's voxel centres (for the visibility test).
  std::vector<std::vector<Eigen::Vector3f>> body_centres_a_, body_centres_b_;
  FloorPose pose_a_, pose_b_;
};

}  // namespace ensemble::edit
