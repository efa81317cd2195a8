#include "edit/placement.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

namespace ensemble::edit {

Result<AlignedSegments> AlignSegments(int frames_a, int frames_b) {
  if (frames_a < 1 || frames_b < 1) {
    return InvalidArgument("segments to align need at least one frame each, got " +
                           std::to_string(frames_a) + " and " + std::to_string(frames_b));
  }
  const int shorter = std::min(frames_a, frames_b);
  AlignedSegments out;
  // Nearest of m (τ − 1) / (τ_short − 1), in integers: ⌊(2 m (τ − 1) + τ_short − 1) / (2 (τ_short −
  // 1))⌋.
  auto source = [shorter](int m, int length) {
    if (shorter == 1) return 0;
    const std::int64_t d = shorter - 1;
    return static_cast<int>((2 * std::int64_t{m} * (length - 1) + d) / (2 * d));
  };
  for (int m = 0; m < shorter; ++m) {
    out.frames_a.push_back(source(m, frames_a));
    out.frames_b.push_back(source(m, frames_b));
  }
  return out;
}

double WrapAngle(double rad) {
  double r = std::remainder(rad, 2 * std::numbers::pi);
  if (r <= -std::numbers::pi) r += 2 * std::numbers::pi;
  return r;
}

Result<double> MeanFacingRad(const std::vector<Eigen::Vector3d>& directions) {
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  for (const Eigen::Vector3d& d : directions) {
    const Eigen::Vector2d floor = d.head<2>();
    if (floor.norm() > 1e-9) sum += floor.normalized();
  }
  if (sum.norm() < 1e-6 * std::max<std::size_t>(1, directions.size())) {
    return InvalidArgument(
        "the directions have no mean facing on the floor (none given, all "
        "vertical, or they cancel out)");
  }
  return std::atan2(sum.y(), sum.x());
}

RelativePlacement PlacementOf(const FloorPose& a, const FloorPose& b) {
  const Eigen::Vector2d ab = b.root_m - a.root_m;
  const double towards_b = std::atan2(ab.y(), ab.x());
  RelativePlacement p;
  p.distance_m = ab.norm();
  p.theta_a_rad = WrapAngle(towards_b - a.facing_rad);
  p.theta_b_rad = WrapAngle(towards_b + std::numbers::pi - b.facing_rad);
  return p;
}

FloorTransform PlaceB(const FloorPose& a, const FloorPose& b, const RelativePlacement& p) {
  const double towards_b = a.facing_rad + p.theta_a_rad;
  const Eigen::Vector2d root_b =
      a.root_m + p.distance_m * Eigen::Vector2d(std::cos(towards_b), std::sin(towards_b));
  return TransformBetween(b, {root_b, towards_b + std::numbers::pi - p.theta_b_rad});
}

FloorTransform TransformBetween(const FloorPose& from, const FloorPose& to) {
  FloorTransform t;
  t.pivot_on_floor = from.root_m;
  t.yaw_rad = WrapAngle(to.facing_rad - from.facing_rad);
  t.translation_m = to.root_m - from.root_m;
  return t;
}

FloorPose Moved(const FloorTransform& transform, const FloorPose& pose) {
  const Eigen::Vector3d root = transform.Apply({pose.root_m.x(), pose.root_m.y(), 0});
  return {root.head<2>(), WrapAngle(pose.facing_rad + transform.yaw_rad)};
}

FloorTransform Compose(const FloorTransform& second, const FloorTransform& first) {
  // second(first(p)) = R2 R1 (p − p1) + R2 (p1 + t1 − p2) + p2 + t2.
  FloorTransform t;
  t.yaw_rad = WrapAngle(first.yaw_rad + second.yaw_rad);
  t.pivot_on_floor = first.pivot_on_floor;
  const Eigen::Vector3d p1_moved =
      second.Apply({first.pivot_on_floor.x() + first.translation_m.x(),
                    first.pivot_on_floor.y() + first.translation_m.y(), 0});
  t.translation_m = p1_moved.head<2>() - first.pivot_on_floor;
  return t;
}

}  // namespace ensemble::edit
