#include "simulators/actor.h"

#include <algorithm>
#include <cmath>

namespace ensemble::sim {

namespace {

constexpr std::string_view kPartNames[kBodyPartCount] = {
    "none",         "pelvis",    "torso",           "neck",          "head",       "left_upper_arm",
    "left_forearm", "left_hand", "right_upper_arm", "right_forearm", "right_hand", "left_thigh",
    "left_shin",    "left_foot", "right_thigh",     "right_shin",    "right_foot", "left_eye",
    "right_eye",    "sword"};

Eigen::Quaterniond Yaw(double rad) {
  return Eigen::Quaterniond(Eigen::AngleAxisd(rad, Eigen::Vector3d::UnitZ()));
}

// Elbow (or knee) position of a two-bone limb from `root` reaching for `target`; the joint bends
// towards `pole`. The end is placed at the reachable point nearest the target.
void TwoBoneIk(const Eigen::Vector3d& root, const Eigen::Vector3d& target, double l1, double l2,
               const Eigen::Vector3d& pole, Eigen::Vector3d* joint, Eigen::Vector3d* end) {
  Eigen::Vector3d to_target = target - root;
  double d = to_target.norm();
  const Eigen::Vector3d dir = d > 1e-9 ? Eigen::Vector3d(to_target / d) : Eigen::Vector3d(0, 0, -1);
  d = std::clamp(d, std::abs(l1 - l2) + 1e-4, l1 + l2 - 1e-6);
  const double a = (l1 * l1 - l2 * l2 + d * d) / (2 * d);
  const double h = std::sqrt(std::max(0.0, l1 * l1 - a * a));
  Eigen::Vector3d perp = pole - pole.dot(dir) * dir;
  if (perp.norm() < 1e-9) perp = dir.unitOrthogonal();
  perp.normalize();
  *joint = root + a * dir + h * perp;
  *end = root + d * dir;
}

Primitive Capsule(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double radius, BodyPart part,
                  const Material& m, std::uint8_t owner) {
  Primitive p;
  p.shape = Shape::kCapsule;
  const Eigen::Vector3d axis = b - a;
  p.world_from_local =
      Rigid3d(RotationWithZAxis(axis.norm() > 1e-9 ? axis : Eigen::Vector3d::UnitZ()), a);
  p.size = Eigen::Vector3d(radius, radius, axis.norm());
  p.part = static_cast<std::uint8_t>(part);
  p.owner = owner;
  p.material = m;
  return p;
}

Primitive Ellipsoid(const Rigid3d& pose, const Eigen::Vector3d& radii, BodyPart part,
                    const Material& m, std::uint8_t owner) {
  Primitive p;
  p.shape = Shape::kEllipsoid;
  p.world_from_local = pose;
  p.size = radii;
  p.part = static_cast<std::uint8_t>(part);
  p.owner = owner;
  p.material = m;
  return p;
}

Primitive Box(const Rigid3d& pose, const Eigen::Vector3d& half, BodyPart part, const Material& m,
              std::uint8_t owner) {
  Primitive p = Ellipsoid(pose, half, part, m, owner);
  p.shape = Shape::kBox;
  return p;
}

Material Mat(MaterialKind kind, const Eigen::Vector3f& albedo, std::uint32_t seed) {
  Material m;
  m.kind = kind;
  m.albedo = albedo;
  m.pattern_seed = seed;
  return m;
}

// Rotation whose z axis follows `z` and whose x axis is as close to `x_hint` as possible.
Eigen::Quaterniond FrameZX(const Eigen::Vector3d& z, const Eigen::Vector3d& x_hint) {
  const Eigen::Vector3d zn = z.normalized();
  Eigen::Vector3d x = x_hint - x_hint.dot(zn) * zn;
  if (x.norm() < 1e-9) x = zn.unitOrthogonal();
  x.normalize();
  Eigen::Matrix3d r;
  r << x, zn.cross(x), zn;
  return Eigen::Quaterniond(r);
}

}  // namespace

std::string_view BodyPartName(BodyPart part) {
  const int i = static_cast<int>(part);
  return i >= 0 && i < kBodyPartCount ? kPartNames[i] : "unknown";
}

std::optional<BodyPart> BodyPartFromName(std::string_view name) {
  for (int i = 1; i < kBodyPartCount; ++i) {
    if (kPartNames[i] == name) return static_cast<BodyPart>(i);
  }
  return std::nullopt;
}

ActorPose NeutralPose(const Eigen::Vector2d& root_xy, double facing_rad) {
  ActorPose pose;
  pose.pelvis_in_world = Eigen::Vector3d(root_xy.x(), root_xy.y(), 0.92);
  pose.facing_rad = facing_rad;
  const Eigen::Quaterniond yaw = Yaw(facing_rad);
  for (int s = 0; s < 2; ++s) {
    const double side = s == kLeft ? 1.0 : -1.0;
    pose.hand_in_world[s] = pose.pelvis_in_world + yaw * Eigen::Vector3d(0.02, side * 0.24, -0.06);
    pose.foot_in_world[s] = Eigen::Vector3d(root_xy.x(), root_xy.y(), body::kAnkleHeight) +
                            yaw * Eigen::Vector3d(0, side * body::kHipHalfWidth, 0);
  }
  pose.gaze_target_in_world = pose.pelvis_in_world + yaw * Eigen::Vector3d(5, 0, 0.7);
  return pose;
}

PosedActor PoseActor(const ActorPose& pose, const ActorAppearance& look, std::uint8_t owner) {
  using namespace body;
  PosedActor out;
  out.root_in_world = pose.pelvis_in_world;
  out.facing_rad = pose.facing_rad;
  const std::uint32_t seed = look.pattern_seed * 97 + owner;
  const Material shirt = Mat(MaterialKind::kCloth, look.shirt, seed);
  const Material pants = Mat(MaterialKind::kCloth, look.pants, seed + 1);
  const Material skin = Mat(MaterialKind::kSkin, look.skin, seed + 2);
  const Material shoes = Mat(MaterialKind::kCloth, look.shoes, seed + 3);

  const Eigen::Quaterniond yaw = Yaw(pose.facing_rad);
  const Eigen::Quaterniond torso_rot =
      yaw * Eigen::Quaterniond(Eigen::AngleAxisd(pose.torso_pitch_rad, Eigen::Vector3d::UnitY()));
  const Eigen::Vector3d pelvis = pose.pelvis_in_world;
  auto& parts = out.parts;
  parts.push_back(
      Ellipsoid(Rigid3d(yaw, pelvis), {0.11, 0.17, 0.11}, BodyPart::kPelvis, pants, owner));
  parts.push_back(Ellipsoid(Rigid3d(torso_rot, pelvis + torso_rot * Eigen::Vector3d(0, 0, 0.28)),
                            {0.12, 0.19, 0.26}, BodyPart::kTorso, shirt, owner));
  const Eigen::Vector3d neck_base = pelvis + torso_rot * Eigen::Vector3d(0, 0, 0.52);
  const Eigen::Vector3d neck_top = pelvis + torso_rot * Eigen::Vector3d(0, 0, 0.64);
  parts.push_back(Capsule(neck_base, neck_top, 0.05, BodyPart::kNeck, skin, owner));

  // The head turns towards the gaze target (at most 60° yaw, 35° pitch); the eyes do the rest.
  const Eigen::Vector3d head_centre = neck_top + torso_rot * Eigen::Vector3d(0.01, 0, 0.12);
  const Eigen::Vector3d to_target = pose.gaze_target_in_world - head_centre;
  const Eigen::Vector3d to_target_body = yaw.conjugate() * to_target;
  const double target_yaw = std::atan2(to_target_body.y(), to_target_body.x());
  const double target_pitch = std::atan2(to_target_body.z(), to_target_body.head<2>().norm());
  const double head_yaw = std::clamp(0.85 * target_yaw, -1.05, 1.05);
  const double head_pitch = std::clamp(0.7 * target_pitch, -0.6, 0.6);
  const Eigen::Quaterniond head_rot =
      yaw * Eigen::Quaterniond(Eigen::AngleAxisd(head_yaw, Eigen::Vector3d::UnitZ())) *
      Eigen::Quaterniond(Eigen::AngleAxisd(-head_pitch, Eigen::Vector3d::UnitY()));
  Material face = Mat(MaterialKind::kFace, look.skin, seed + 4);
  parts.push_back(
      Ellipsoid(Rigid3d(head_rot, head_centre), {0.10, 0.08, 0.115}, BodyPart::kHead, face, owner));
  out.head_centre_in_world = head_centre;
  out.head_forward_in_world = head_rot * Eigen::Vector3d::UnitX();
  out.head_left_in_world = head_rot * Eigen::Vector3d::UnitY();

  for (int s = 0; s < 2; ++s) {
    const double side = s == kLeft ? 1.0 : -1.0;
    // The eyeball protrudes 2.5 mm through the head's surface: a 7 mm opening, mostly iris.
    const Eigen::Vector3d eye_local(0.0789, side * 0.031, 0.03);
    const Eigen::Vector3d eye_centre = head_centre + head_rot * eye_local;
    Eigen::Vector3d gaze = (pose.gaze_target_in_world - eye_centre).normalized();
    const Eigen::Vector3d forward = out.head_forward_in_world;
    const double angle = std::acos(std::clamp(gaze.dot(forward), -1.0, 1.0));
    if (angle > kMaxEyeRotationRad) {
      const Eigen::Vector3d axis = forward.cross(gaze).normalized();
      gaze = Eigen::AngleAxisd(kMaxEyeRotationRad, axis) * forward;
    }
    Material eye = Mat(MaterialKind::kEye, look.iris, seed + 5);
    Primitive ball = Ellipsoid(Rigid3d(head_rot, eye_centre), Eigen::Vector3d::Constant(kEyeRadius),
                               s == kLeft ? BodyPart::kLeftEye : BodyPart::kRightEye, eye, owner);
    ball.eye_gaze_in_local = head_rot.conjugate() * gaze;
    parts.push_back(ball);
    out.eye_centre_in_world[s] = eye_centre;
    out.gaze_in_world[s] = gaze;
  }

  for (int s = 0; s < 2; ++s) {
    const double side = s == kLeft ? 1.0 : -1.0;
    const Eigen::Vector3d shoulder =
        pelvis +
        torso_rot * Eigen::Vector3d(0, side * kShoulderHalfWidth, kShoulderHeightAbovePelvis);
    Eigen::Vector3d elbow, wrist;
    // Elbows bend down, out and back.
    TwoBoneIk(shoulder, pose.hand_in_world[s], kUpperArm, kForearm,
              yaw * Eigen::Vector3d(-0.6, side * 0.5, -1.0), &elbow, &wrist);
    parts.push_back(Capsule(shoulder, elbow, 0.05,
                            s == kLeft ? BodyPart::kLeftUpperArm : BodyPart::kRightUpperArm, shirt,
                            owner));
    parts.push_back(Capsule(elbow, wrist, 0.04,
                            s == kLeft ? BodyPart::kLeftForearm : BodyPart::kRightForearm, skin,
                            owner));
    const Eigen::Vector3d forearm_dir = (wrist - elbow).normalized();
    const Eigen::Quaterniond hand_rot = FrameZX(forearm_dir, yaw * Eigen::Vector3d(0, side, 0));
    const Eigen::Vector3d hand_centre = wrist + 0.075 * forearm_dir;
    parts.push_back(Ellipsoid(Rigid3d(hand_rot, hand_centre), {0.025, 0.045, 0.08},
                              s == kLeft ? BodyPart::kLeftHand : BodyPart::kRightHand, skin,
                              owner));
    if (s == kRight && pose.sword) {
      const Eigen::Vector3d blade_dir = pose.sword_direction_in_world.normalized();
      const Eigen::Quaterniond blade_rot = FrameZX(blade_dir, yaw * Eigen::Vector3d(0, 0, 1));
      Material metal = Mat(MaterialKind::kMetal, {0.75f, 0.75f, 0.78f}, seed + 6);
      parts.push_back(Box(Rigid3d(blade_rot, hand_centre + blade_dir * 0.50), {0.006, 0.02, 0.45},
                          BodyPart::kSword, metal, owner));
    }

    const Eigen::Vector3d hip =
        pelvis + yaw * Eigen::Vector3d(0, side * kHipHalfWidth, -kHipBelowPelvis);
    Eigen::Vector3d knee, ankle;
    TwoBoneIk(hip, pose.foot_in_world[s], kThigh, kShin, yaw * Eigen::Vector3d(1, 0, 0), &knee,
              &ankle);
    parts.push_back(Capsule(
        hip, knee, 0.07, s == kLeft ? BodyPart::kLeftThigh : BodyPart::kRightThigh, pants, owner));
    parts.push_back(Capsule(knee, ankle, 0.05,
                            s == kLeft ? BodyPart::kLeftShin : BodyPart::kRightShin, pants, owner));
    parts.push_back(Box(Rigid3d(yaw, ankle + yaw * Eigen::Vector3d(0.06, 0, -0.035)),
                        {0.125, 0.05, 0.035},
                        s == kLeft ? BodyPart::kLeftFoot : BodyPart::kRightFoot, shoes, owner));
  }
  return out;
}

}  // namespace ensemble::sim
