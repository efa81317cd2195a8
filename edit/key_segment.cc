#include "edit/key_segment.h"

#include <cmath>
#include <numbers>
#include <optional>
#include <string>
#include <tuple>

#include "edit/grid.h"

namespace ensemble::edit {

namespace {

// Calls `visit(centre)` for each voxel of `occ` in the interest volume, from the top down (linear
// order runs up z). The labels must be there when the volume names parts.
template <typename Visit>
void ForEachCentreIn(const OccupancyGrid& occ, const InterestVolume& interest, Visit visit) {
  const VoxelGridSpec& g = occ.grid;
  for (std::size_t n = occ.occupied.size(); n-- > 0;) {
    if (!interest.part_labels.empty() && !interest.part_labels.contains(occ.labels[n])) continue;
    const auto [i, j, k] = g.Unlinear(occ.occupied[n]);
    const Eigen::Vector3d centre = g.Centre(i, j, k);
    if (interest.box_in_world && !interest.box_in_world->contains(centre)) continue;
    visit(centre);
  }
}

bool LacksLabels(const OccupancyGrid& occ, const InterestVolume& interest) {
  return !interest.part_labels.empty() && occ.labels.size() != occ.occupied.size();
}

Result<std::vector<std::vector<Eigen::Vector3f>>> CentresPerFrame(
    const std::vector<OccupancyGrid>& frames, const InterestVolume& interest,
    const std::string& what) {
  ENSEMBLE_RETURN_IF_ERROR(interest.Validate());
  std::vector<std::vector<Eigen::Vector3f>> out(frames.size());
  for (std::size_t f = 0; f < frames.size(); ++f) {
    if (LacksLabels(frames[f], interest)) {
      return InvalidArgument(what + " names parts, but frame " + std::to_string(f) +
                             " has no part labels");
    }
    out[f].reserve(frames[f].occupied.size());
    // From the top down: a gazing cone from eye height finds the other's body within a few
    // thousand centres instead of after the legs (tens of thousands at 1 cm).
    ForEachCentreIn(frames[f], interest,
                    [&](const Eigen::Vector3d& centre) { out[f].push_back(centre.cast<float>()); });
    if (out[f].empty()) {
      return InvalidArgument(what + " is empty at frame " + std::to_string(f) +
                             ": no voxel lies in it, so it cannot be seen");
    }
  }
  return out;
}

// Per frame, the centroid of the interest volume's voxels (nothing on a frame it keeps none of).
std::vector<std::optional<Eigen::Vector3d>> CentroidPerFrame(
    const std::vector<OccupancyGrid>& frames, const InterestVolume& interest) {
  std::vector<std::optional<Eigen::Vector3d>> out(frames.size());
  for (std::size_t f = 0; f < frames.size(); ++f) {
    if (LacksLabels(frames[f], interest)) continue;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    int count = 0;
    ForEachCentreIn(frames[f], interest, [&](const Eigen::Vector3d& centre) {
      sum += centre;
      ++count;
    });
    if (count > 0) out[f] = sum / count;
  }
  return out;
}

// The floor-plane angle from `from` to `to` against the direction `axis` (rad, wrapped), or
// nothing when either is vertical.
std::optional<double> BearingError(const Eigen::Vector3d& axis, const Eigen::Vector3d& from,
                                   const Eigen::Vector3d& to) {
  const Eigen::Vector2d d = (to - from).head<2>(), a = axis.head<2>();
  if (d.squaredNorm() < 1e-12 || a.squaredNorm() < 1e-12) return std::nullopt;
  return WrapAngle(std::atan2(d.y(), d.x()) - std::atan2(a.y(), a.x()));
}

Result<ActionHistoryVolume> NonEmptyAhv(const std::vector<OccupancyGrid>& frames,
                                        const InterestVolume& interest, const std::string& what) {
  ENSEMBLE_ASSIGN_OR_RETURN(ActionHistoryVolume ahv, ActionHistoryVolume::Build(frames, interest));
  if (ahv.empty()) {
    return InvalidArgument(what + " is empty: no voxel of the segment lies in it");
  }
  return ahv;
}

GazeCone Moved(const GazeCone& cone, const FloorTransform& t) {
  GazeCone out = cone;
  out.apex_in_world = t.Apply(cone.apex_in_world);
  const double c = std::cos(t.yaw_rad), s = std::sin(t.yaw_rad);
  const Eigen::Vector3d& a = cone.axis_in_world;
  out.axis_in_world = Eigen::Vector3d(c * a.x() - s * a.y(), s * a.x() + c * a.y(), a.z());
  return out;
}

// Whether some centre lies in the cone (the visibility test runs over every voxel of a body at
// every frame).
bool SeesAny(const GazeCone& cone, const std::vector<Eigen::Vector3f>& centres) {
  const ConeTest test(cone);
  for (const Eigen::Vector3f& p : centres) {
    if (test.Contains(p)) return true;
  }
  return false;
}

}  // namespace

Result<KeySegmentConstraints> KeySegmentConstraints::Create(const ActorSegment& a,
                                                            const ActorSegment& b,
                                                            const KeySegmentSpec& spec) {
  ENSEMBLE_RETURN_IF_ERROR(spec.tolerances.Validate());
  if (a.occupancy.empty() || a.occupancy.size() != b.occupancy.size()) {
    return InvalidArgument("the key segment pair has " + std::to_string(a.occupancy.size()) +
                           " and " + std::to_string(b.occupancy.size()) +
                           " frames: align them to one length first");
  }
  if (!SameGrid(a.occupancy.front().grid, b.occupancy.front().grid)) {
    return InvalidArgument("the two actors' occupancy is on different voxel grids");
  }
  if (spec.mutual_visibility &&
      (a.gaze.size() != a.occupancy.size() || b.gaze.size() != b.occupancy.size())) {
    return InvalidArgument("mutual visibility needs a gazing cone for every frame of both actors");
  }
  for (int frame : spec.contact_frames) {
    if (frame < 0 || frame >= static_cast<int>(a.occupancy.size())) {
      return InvalidArgument("the contact moment, frame " + std::to_string(frame) +
                             " of the segment, lies outside its " +
                             std::to_string(a.occupancy.size()) + " frames");
    }
  }
  KeySegmentConstraints k;
  k.spec_ = spec;
  ENSEMBLE_ASSIGN_OR_RETURN(k.body_a_, NonEmptyAhv(a.occupancy, {}, "A's body"));
  ENSEMBLE_ASSIGN_OR_RETURN(k.body_b_, NonEmptyAhv(b.occupancy, {}, "B's body"));
  ENSEMBLE_ASSIGN_OR_RETURN(k.part_a_,
                            NonEmptyAhv(a.occupancy, spec.interest_a, "A's interest volume"));
  ENSEMBLE_ASSIGN_OR_RETURN(k.part_b_,
                            NonEmptyAhv(b.occupancy, spec.interest_b, "B's interest volume"));
  for (std::size_t n = 0; n < spec.never_touch.size(); ++n) {
    const std::string which = "never-touch pair " + std::to_string(n + 1);
    ENSEMBLE_ASSIGN_OR_RETURN(ActionHistoryVolume first,
                              NonEmptyAhv(a.occupancy, spec.never_touch[n].first, which + " (A)"));
    ENSEMBLE_ASSIGN_OR_RETURN(ActionHistoryVolume second,
                              NonEmptyAhv(b.occupancy, spec.never_touch[n].second, which + " (B)"));
    k.never_touch_.emplace_back(std::move(first), std::move(second));
  }
  if (spec.type == InteractionType::kContactThroughout) {
    k.part_centroids_a_ = CentroidPerFrame(a.occupancy, spec.interest_a);
    k.part_centroids_b_ = CentroidPerFrame(b.occupancy, spec.interest_b);
  }
  k.gaze_a_ = a.gaze;
  k.gaze_b_ = b.gaze;
  for (std::vector<GazeCone>* cones : {&k.gaze_a_, &k.gaze_b_}) {
    for (GazeCone& cone : *cones) {
      cone.aperture_deg = spec.cone_aperture_deg;
      cone.height_m = spec.cone_height_m;
      ENSEMBLE_RETURN_IF_ERROR(cone.Validate());
    }
  }
  if (spec.mutual_visibility) {
    ENSEMBLE_ASSIGN_OR_RETURN(k.body_centres_a_,
                              CentresPerFrame(a.occupancy, spec.visible_a, "what B must see of A"));
    ENSEMBLE_ASSIGN_OR_RETURN(k.body_centres_b_,
                              CentresPerFrame(b.occupancy, spec.visible_b, "what A must see of B"));
  }
  // Facing: the mean gaze when there is one, else the body's principal direction is unknown and
  // facing is taken as +x (placements then measure angles from it).
  for (auto [cones, pose, body] :
       {std::tuple{&a.gaze, &k.pose_a_, &k.body_a_}, std::tuple{&b.gaze, &k.pose_b_, &k.body_b_}}) {
    pose->root_m = body->RootOnFloor();
    if (cones->empty()) continue;
    std::vector<Eigen::Vector3d> axes;
    for (const GazeCone& cone : *cones) axes.push_back(cone.axis_in_world);
    ENSEMBLE_ASSIGN_OR_RETURN(pose->facing_rad, MeanFacingRad(axes));
  }
  return k;
}

InteractionCheck KeySegmentConstraints::TypeCheck(const FloorTransform& t) const {
  // With B's region first, B stays and A moves by the inverse: the same relative placement.
  return spec_.b_first
             ? CheckInteraction(spec_.type, part_b_, part_a_, spec_.tolerances, t.Inverse()).value()
             : CheckInteraction(spec_.type, part_a_, part_b_, spec_.tolerances, t).value();
}

PlacementVerdict KeySegmentConstraints::Test(const RelativePlacement& placement) const {
  const FloorTransform t = PlaceB(pose_a_, pose_b_, placement);
  PlacementVerdict v;
  const InteractionCheck type = TypeCheck(t);
  if (!type.satisfied) {
    v.failed = "body-action type: " + type.violation;
    return v;
  }
  if (spec_.mutual_visibility) {
    const FloorTransform to_b = t.Inverse();
    for (int f = 0; f < duration_frames(); ++f) {
      const auto frame = static_cast<std::size_t>(f);
      // A's cone taken into B's take, where B's body is.
      if (!SeesAny(Moved(gaze_a_[frame], to_b), body_centres_b_[frame])) {
        v.failed = "mutual visibility (Eq. 24): A does not see B at frame " + std::to_string(f);
        return v;
      }
      if (!SeesAny(Moved(gaze_b_[frame], t), body_centres_a_[frame])) {
        v.failed = "mutual visibility (Eq. 24): B does not see A at frame " + std::to_string(f);
        return v;
      }
    }
  }
  for (std::size_t n = 0; n < never_touch_.size(); ++n) {
    const InteractionCheck c =
        CheckNeverTouch(never_touch_[n].first, never_touch_[n].second, spec_.tolerances, t).value();
    if (!c.satisfied) {
      v.failed = "fidelity, never-touch pair " + std::to_string(n + 1) + ": " + c.violation;
      return v;
    }
  }
  v.satisfied = true;
  return v;
}

double KeySegmentConstraints::GazeMisfit(const RelativePlacement& placement) const {
  if (gaze_a_.empty() || gaze_b_.empty()) return 0;
  const FloorTransform t = PlaceB(pose_a_, pose_b_, placement);
  double sum = 0;
  int count = 0;
  for (std::size_t f = 0; f < gaze_a_.size() && f < gaze_b_.size(); ++f) {
    // B's eyes taken into A's take for A's gaze, A's into B's take for B's gaze.
    const Eigen::Vector3d b_eyes = t.Apply(gaze_b_[f].apex_in_world);
    const Eigen::Vector3d a_eyes_in_b = t.Inverse().Apply(gaze_a_[f].apex_in_world);
    for (const auto& e :
         {BearingError(gaze_a_[f].axis_in_world, gaze_a_[f].apex_in_world, b_eyes),
          BearingError(gaze_b_[f].axis_in_world, gaze_b_[f].apex_in_world, a_eyes_in_b)}) {
      if (!e) continue;
      sum += *e * *e;
      ++count;
    }
  }
  return count == 0 ? 0 : 2 * sum / count;
}

double KeySegmentConstraints::ContactMomentMisfit(const RelativePlacement& placement) const {
  if (spec_.contact_frames.empty()) return 0;
  // The first frame the parts share a voxel: within `contact_voxels`, strikes that ease in to a
  // stop touch several frames before they arrive.
  InteractionTolerances meet = spec_.tolerances;
  meet.contact_voxels = 0;
  meet.pairs = ContactPairs::kSpatial;
  const InteractionCheck check =
      CheckInteraction(InteractionType::kContactAtSomeMoment, part_a_, part_b_, meet,
                       PlaceB(pose_a_, pose_b_, placement))
          .value();
  const int first = check.first_contact_frame;
  const double tau = duration_frames();
  double sum = 0;
  for (int frame : spec_.contact_frames) {
    const double d = first < 0 ? tau : first - frame;
    sum += d * d;
  }
  return sum / static_cast<double>(spec_.contact_frames.size());
}

double KeySegmentConstraints::GripMisfit(const RelativePlacement& placement) const {
  const FloorTransform t = PlaceB(pose_a_, pose_b_, placement);
  double sum = 0;
  int count = 0;
  for (std::size_t f = 0; f < part_centroids_a_.size() && f < part_centroids_b_.size(); ++f) {
    if (!part_centroids_a_[f] || !part_centroids_b_[f]) continue;
    sum += (*part_centroids_a_[f] - t.Apply(*part_centroids_b_[f])).squaredNorm();
    ++count;
  }
  return count == 0 ? 0 : sum / count;
}

}  // namespace ensemble::edit
