// An articulated actor: a pose (root, facing, hands, feet, head, gaze) becomes labelled analytic
// parts through forward placement and two-bone inverse kinematics for the limbs.
//
// Body frame: x forward, y to the actor's left, z up; `facing_rad` turns it about world Z.
#pragma once

#include <array>
#include <cstdint>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "simulators/primitives.h"

namespace ensemble::sim {

enum class BodyPart : std::uint8_t {
  kNone = 0,
  kPelvis,
  kTorso,
  kNeck,
  kHead,
  kLeftUpperArm,
  kLeftForearm,
  kLeftHand,
  kRightUpperArm,
  kRightForearm,
  kRightHand,
  kLeftThigh,
  kLeftShin,
  kLeftFoot,
  kRightThigh,
  kRightShin,
  kRightFoot,
  kLeftEye,
  kRightEye,
  kSword,
};
constexpr int kBodyPartCount = 20;             // including kNone
std::string_view BodyPartName(BodyPart part);  // "right_hand", ...
std::optional<BodyPart> BodyPartFromName(std::string_view name);

enum Side { kLeft = 0, kRight = 1 };

struct ActorAppearance {
  Eigen::Vector3f shirt = {0.15f, 0.25f, 0.65f};
  Eigen::Vector3f pants = {0.18f, 0.18f, 0.2f};
  Eigen::Vector3f skin = {0.78f, 0.57f, 0.45f};
  Eigen::Vector3f shoes = {0.08f, 0.06f, 0.05f};
  Eigen::Vector3f iris = {0.25f, 0.15f, 0.07f};
  std::uint32_t pattern_seed = 1;
};

// Where the actor is and what it does at one instant, in the world frame.
struct ActorPose {
  Eigen::Vector3d pelvis_in_world = Eigen::Vector3d(0, 0, 0.92);
  double facing_rad = 0;                         // body x axis = (cos, sin, 0)
  double torso_pitch_rad = 0;                    // forward lean about the body y axis
  std::array<Eigen::Vector3d, 2> hand_in_world;  // wrist targets (left, right); IK reaches them
  std::array<Eigen::Vector3d, 2> foot_in_world;  // ankle positions
  Eigen::Vector3d gaze_target_in_world = Eigen::Vector3d(5, 0, 1.6);
  bool sword = false;  // held in the right hand
  Eigen::Vector3d sword_direction_in_world = Eigen::Vector3d(1, 0, 0.3);
};

// A pose in a neutral stance: arms down, feet under the hips, looking ahead.
ActorPose NeutralPose(const Eigen::Vector2d& root_xy, double facing_rad);

// The actor's posed parts and the truth derived from them.
struct PosedActor {
  std::vector<Primitive> parts;
  Eigen::Vector3d root_in_world;  // pelvis centre
  double facing_rad = 0;
  Eigen::Vector3d head_centre_in_world;
  Eigen::Vector3d head_forward_in_world;  // the face's direction (symmetry-plane normal ⟂)
  Eigen::Vector3d head_left_in_world;     // normal of the face's symmetry plane
  std::array<Eigen::Vector3d, 2> eye_centre_in_world;  // eyeball centres (left, right)
  std::array<Eigen::Vector3d, 2> gaze_in_world;        // unit gaze per eye
};

// Places every part. `owner` tags the parts (0 = A, 1 = B).
PosedActor PoseActor(const ActorPose& pose, const ActorAppearance& appearance, std::uint8_t owner);

// Body dimensions (metres), shared by the choreographies that plan reachable contacts.
namespace body {
constexpr double kShoulderHeightAbovePelvis = 0.48;
constexpr double kShoulderHalfWidth = 0.20;
constexpr double kUpperArm = 0.29;
constexpr double kForearm = 0.26;
constexpr double kHipHalfWidth = 0.09;
constexpr double kHipBelowPelvis = 0.05;
constexpr double kThigh = 0.41;
constexpr double kShin = 0.39;
constexpr double kAnkleHeight = 0.07;
constexpr double kHeadAbovePelvis = 0.77;
constexpr double kEyeRadius = 0.012;
constexpr double kMaxEyeRotationRad = 0.7;  // about 40°: eyes beyond it are clamped
}  // namespace body

}  // namespace ensemble::sim
