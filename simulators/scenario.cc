#include "simulators/scenario.h"

#include "simulators/textures.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace ensemble::sim {

namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;
constexpr double kPi = std::numbers::pi;

double Smooth(double t, double t0, double t1) {
  if (t <= t0) return 0;
  if (t >= t1) return 1;
  const double s = (t - t0) / (t1 - t0);
  return s * s * (3 - 2 * s);
}
Vector3d Lerp(const Vector3d& a, const Vector3d& b, double s) {
  return a + (b - a) * s;
}
Eigen::Quaterniond Yaw(double rad) {
  return Eigen::Quaterniond(Eigen::AngleAxisd(rad, Vector3d::UnitZ()));
}

// A point in the actor's body frame (x forward, y left, z up from the pelvis) in the world.
Vector3d BodyPoint(const ActorPose& pose, const Vector3d& p_in_body) {
  return pose.pelvis_in_world + Yaw(pose.facing_rad) * p_in_body;
}

// Moves the wrist target until the posed hand's centre sits at `centre_in_world`.
void ReachHandCentre(ActorPose& pose, Side side, const Vector3d& centre_in_world) {
  pose.hand_in_world[side] = centre_in_world;
  const BodyPart hand = side == kLeft ? BodyPart::kLeftHand : BodyPart::kRightHand;
  for (int iteration = 0; iteration < 4; ++iteration) {
    const PosedActor posed = PoseActor(pose, ActorAppearance(), 0);
    for (const Primitive& p : posed.parts) {
      if (p.part == static_cast<std::uint8_t>(hand)) {
        pose.hand_in_world[side] += centre_in_world - p.world_from_local.translation;
      }
    }
  }
}

Vector3d HandCentre(const ActorPose& pose, Side side) {
  const BodyPart hand = side == kLeft ? BodyPart::kLeftHand : BodyPart::kRightHand;
  for (const Primitive& p : PoseActor(pose, ActorAppearance(), 0).parts) {
    if (p.part == static_cast<std::uint8_t>(hand)) return p.world_from_local.translation;
  }
  return pose.hand_in_world[side];
}

// A stance at `root_x` on the x axis facing the other actor, with a walking gait while the root
// moves (`velocity` in m/s along the facing direction, `travelled_m` for the gait phase).
ActorPose Stance(int actor, double root_x, double travelled_m, double speed_mps) {
  const double facing = actor == 0 ? 0.0 : kPi;
  ActorPose pose = NeutralPose(Vector2d(root_x, 0.0), facing);
  const double amplitude = std::clamp(speed_mps / 0.8, 0.0, 1.0);
  const double phase = kPi * travelled_m / 0.55;
  const Eigen::Quaterniond yaw = Yaw(facing);
  for (int s = 0; s < 2; ++s) {
    const double sign = s == kLeft ? 1.0 : -1.0;
    const double swing = sign * std::sin(phase);
    const double lift = std::max(0.0, sign * std::cos(phase));
    pose.foot_in_world[s] += yaw * Vector3d(0.22 * amplitude * swing, 0, 0.07 * amplitude * lift);
    pose.hand_in_world[s] +=
        yaw * Vector3d(-0.15 * amplitude * swing, 0, 0.03 * amplitude * std::abs(swing));
  }
  pose.pelvis_in_world.z() -= 0.015 * amplitude * std::abs(std::cos(phase));
  return pose;
}

// The root x of an actor that walks from `from` to `to` over [t0, t1], and its gait inputs.
struct Track {
  double x, travelled, speed;
};
Track Walk(double t, double from, double to, double t0, double t1) {
  const double s = Smooth(t, t0, t1);
  const double dt = 1e-3;
  const double speed =
      std::abs(to - from) * (Smooth(t + dt, t0, t1) - Smooth(t - dt, t0, t1)) / (2 * dt);
  return {from + (to - from) * s, std::abs(to - from) * s, speed};
}

// Looks straight ahead for the first second (for eyeball calibration), then at the other's face.
void LookAtPartner(ActorPose& pose, double t, double partner_x) {
  const Vector3d partner_face(partner_x, 0,
                              pose.pelvis_in_world.z() + body::kHeadAbovePelvis + 0.03);
  const Vector3d ahead = BodyPoint(pose, Vector3d(6, 0, body::kHeadAbovePelvis + 0.03));
  pose.gaze_target_in_world = Lerp(ahead, partner_face, Smooth(t, 0.9, 1.4));
}

// Ends of the scripted interactions; every pose function is defined for all t.
double Clamp(double t, double duration) {
  return std::clamp(t, 0.0, duration);
}

ActorPose Handshake(int actor, double t) {
  const double side = actor == 0 ? -1.0 : 1.0;
  const Track in = Walk(t, 1.4 * side, 0.38 * side, 0.8, 3.2);
  const Track out = Walk(t, 0.38 * side, 1.2 * side, 7.6, 9.6);
  const Track& track = t < 7.5 ? in : out;
  ActorPose pose = Stance(actor, track.x, track.travelled, track.speed);
  pose.torso_pitch_rad = 0.12 * Smooth(t, 2.8, 3.6) * (1 - Smooth(t, 6.6, 7.4));
  // Right hands meet beside each other at the midpoint, palms touching, and pump at 2 Hz.
  const double pump =
      0.03 * std::sin(2 * kPi * 2.0 * (t - 4.0)) * Smooth(t, 4.0, 4.2) * (1 - Smooth(t, 6.3, 6.5));
  const Vector3d grip(0.0, 0.0245 * side, 1.02 + pump);  // palms 25 mm thick: 1 mm overlap
  const double reach = Smooth(t, 3.0, 4.0) * (1 - Smooth(t, 6.5, 7.4));
  if (reach > 0) {
    const Vector3d rest = HandCentre(pose, kRight);
    ReachHandCentre(pose, kRight, Lerp(rest, grip, reach));
  }
  LookAtPartner(pose, t, -track.x);
  if (t > 8.0) pose.gaze_target_in_world = Vector3d(0, 4.0, 1.5);  // both look at the same target
  return pose;
}

ActorPose HighFive(int actor, double t) {
  const double side = actor == 0 ? -1.0 : 1.0;
  const Track track = Walk(t, 1.4 * side, 0.42 * side, 0.5, 3.0);
  ActorPose pose = Stance(actor, track.x, track.travelled, track.speed);
  const Vector3d contact(0.042 * side, 0.0, 1.78);
  const double raise = Smooth(t, 3.8, 4.8) * (1 - Smooth(t, 4.8, 5.8));
  if (raise > 0) {
    const Vector3d rest = HandCentre(pose, kRight);
    // Up first, then across: the hand arrives at the contact from below and behind.
    const Vector3d above = BodyPoint(pose, Vector3d(0.2, -0.2, 0.85));
    const Vector3d path =
        raise < 0.5 ? Lerp(rest, above, raise * 2) : Lerp(above, contact, (raise - 0.5) * 2);
    ReachHandCentre(pose, kRight, path);
  }
  LookAtPartner(pose, t, -track.x);
  if (t > 4.6 && t < 5.2) pose.gaze_target_in_world = contact;  // both watch the hands meet
  return pose;
}

// Sword scenes: a rest guard, raised attacks and a horizontal parry.
struct SwordPose {
  Vector3d hand_in_body;
  Vector3d direction_in_body;
};
const SwordPose kSwordRest{{0.30, -0.15, 0.25}, {1.0, 0.0, 0.8}};
const SwordPose kSwordRaised{{0.15, -0.15, 0.75}, {-0.3, 0.0, 1.0}};
const SwordPose kSwordParry{{0.25, -0.25, 0.85}, {0.0, 1.0, 0.15}};
const SwordPose kSwordStrike{{0.35, -0.10, 0.50}, {1.0, 0.0, 0.2}};

ActorPose ApplySword(ActorPose pose, const SwordPose& sword) {
  pose.sword = true;
  const Eigen::Quaterniond yaw = Yaw(pose.facing_rad);
  ReachHandCentre(pose, kRight, BodyPoint(pose, sword.hand_in_body));
  pose.sword_direction_in_world = (yaw * sword.direction_in_body).normalized();
  return pose;
}

SwordPose Blend(const SwordPose& a, const SwordPose& b, double s) {
  return {Lerp(a.hand_in_body, b.hand_in_body, s),
          Lerp(a.direction_in_body.normalized(), b.direction_in_body.normalized(), s)};
}

ActorPose Chambara(int actor, double t) {
  const double side = actor == 0 ? -1.0 : 1.0;
  const Track track = Walk(t, 1.3 * side, 0.6 * side, 0.5, 2.4);
  ActorPose base = Stance(actor, track.x, track.travelled, track.speed);
  LookAtPartner(base, t, -track.x);
  // Exchange 1 (A attacks, B parries) at 3.4–4.0 s, exchange 2 (B attacks) at 6.4–7.0 s.
  auto exchange = [&](bool attacker, double t_contact) -> std::optional<SwordPose> {
    const double up = Smooth(t, t_contact - 1.4, t_contact - 0.6);
    const double down = Smooth(t, t_contact - 0.6, t_contact);
    const double back = Smooth(t, t_contact, t_contact + 0.6);
    if (up <= 0 || back >= 1) return std::nullopt;
    if (!attacker) {
      const SwordPose guard =
          Blend(kSwordRest, kSwordParry, Smooth(t, t_contact - 1.2, t_contact - 0.4));
      return Blend(guard, kSwordRest, back);
    }
    const SwordPose raised = Blend(kSwordRest, kSwordRaised, up);
    const SwordPose strike = Blend(raised, kSwordStrike, down);
    return Blend(strike, kSwordRest, back);
  };
  const bool first = t < 5.2;
  const auto sword = exchange(first ? actor == 0 : actor == 1, first ? 4.0 : 7.0);
  ActorPose pose = ApplySword(base, sword.value_or(kSwordRest));
  // The attack ends on the parrying blade: aim the attacker's blade at a point on it.
  const double t_contact = first ? 4.0 : 7.0;
  const bool attacking = first ? actor == 0 : actor == 1;
  if (attacking && sword) {
    const int defender = 1 - actor;
    const double defender_x = -track.x;
    ActorPose guard = NeutralPose(Vector2d(defender_x, 0), defender == 0 ? 0.0 : kPi);
    guard = ApplySword(guard, kSwordParry);
    const Vector3d parry_hand = HandCentre(guard, kRight);
    const Vector3d contact = parry_hand + guard.sword_direction_in_world * 0.45;
    const Vector3d hand = HandCentre(pose, kRight);
    const Vector3d aim = (contact - hand).normalized();
    const double s =
        Smooth(t, t_contact - 0.6, t_contact) * (1 - Smooth(t, t_contact, t_contact + 0.6));
    pose.sword_direction_in_world = Lerp(pose.sword_direction_in_world, aim, s).normalized();
  }
  return pose;
}

ActorPose KungFu(int actor, double t) {
  const double side = actor == 0 ? -1.0 : 1.0;
  const Track track = Walk(t, 1.2 * side, 0.35 * side, 0.5, 2.5);
  ActorPose pose = Stance(actor, track.x, track.travelled, track.speed);
  // Guard: fists in front of the chest.
  const double guard = Smooth(t, 2.2, 2.9);
  for (int s = 0; s < 2; ++s) {
    const Vector3d fist = BodyPoint(pose, Vector3d(0.25, s == kLeft ? 0.15 : -0.15, 0.45));
    ReachHandCentre(pose, static_cast<Side>(s),
                    Lerp(HandCentre(pose, static_cast<Side>(s)), fist, guard));
  }
  // A punches B at 3.5–4.0 s, B punches A at 6.0–6.5 s; the fist ends 1 cm into the torso's front.
  const bool a_punches = t < 5.0;
  const double t_contact = a_punches ? 4.0 : 6.5;
  const bool attacker = a_punches ? actor == 0 : actor == 1;
  const double extend =
      Smooth(t, t_contact - 0.5, t_contact) * (1 - Smooth(t, t_contact, t_contact + 0.5));
  if (attacker && extend > 0) {
    const double partner_x = -track.x;
    const double toward_me = side;  // from the partner towards this actor, along x
    const double front_x = partner_x + toward_me * 0.12 * std::sqrt(1 - std::pow(0.05 / 0.26, 2));
    const Vector3d target(front_x + toward_me * 0.07, side * 0.05, 1.25);
    const Vector3d fist = BodyPoint(pose, Vector3d(0.25, -0.15, 0.45));
    ReachHandCentre(pose, kRight, Lerp(fist, target, extend));
  }
  // The one hit recoils: a lean back after the contact.
  const bool hit = a_punches ? actor == 1 : actor == 0;
  if (hit)
    pose.torso_pitch_rad = -0.12 * Smooth(t, t_contact, t_contact + 0.2) *
                           (1 - Smooth(t, t_contact + 0.3, t_contact + 0.9));
  LookAtPartner(pose, t, -track.x);
  return pose;
}

// The board lying on the floor (printed side up), slid about so that it comes near each camera.
BoardPose FloorBoard(double t_on_floor) {
  const CharucoSpec spec;
  const double angle = 2 * kPi * t_on_floor / 0.6;  // once round the studio in 15 frames
  const Vector3d centre(0.9 * std::cos(angle), 0.9 * std::sin(angle), 0.0);
  // Board x along the direction of travel's normal, y down the sheet, z into the floor.
  const Vector3d right(-std::sin(angle), std::cos(angle), 0);
  const Vector3d z_into_board(0, 0, -1);
  const Vector3d down = z_into_board.cross(right);
  Eigen::Matrix3d r;
  r << right, down, z_into_board;
  // The printed face lies on top of the board's thickness (the box behind it).
  const Vector3d origin = centre - right * (spec.width_m() / 2) - down * (spec.height_m() / 2) +
                          Vector3d(0, 0, kBoardThicknessM);
  return {Rigid3d(Eigen::Quaterniond(r), origin)};
}

// `wide`: the calibration board's path. The sheet's centre wanders over ±1.5 m of floor and
// ±0.55 m of height (a Lissajous figure), so that it shows up near and far and in every part of
// each camera's image, and its normal sweeps round once every 2.4 s. Otherwise (the
// colour chart) it stays within 0.6 m of the middle and turns round once in `turn_s`, so that
// every camera of the ring sees it.
BoardPose MovingBoard(double t, double height_m, bool wide, const Vector2d& sheet_m,
                      double turn_s) {
  Vector3d centre(0.6 * std::sin(2 * kPi * t / 6.0), 0.6 * std::cos(2 * kPi * t / 8.0),
                  height_m + 0.35 * std::sin(2 * kPi * t / 5.0));
  double yaw = 2 * kPi * t / turn_s;
  double tilt = 0.45 * std::sin(2 * kPi * t / 4.0);
  double roll = 0.3 * std::sin(2 * kPi * t / 7.0);
  if (wide) {
    centre = Vector3d(1.5 * std::sin(2 * kPi * t / 6.0), 1.5 * std::sin(2 * kPi * t / 4.3 + 0.5),
                      height_m + 0.55 * std::sin(2 * kPi * t / 3.7));
    yaw = 2 * kPi * t / 2.4;
    tilt = 0.45 * std::sin(2 * kPi * t / 1.9);
    roll = 0.3 * std::sin(2 * kPi * t / 2.9);
  }
  // The normal turns with the yaw, tilting up and down; the board rolls a little about it.
  const Vector3d normal(std::cos(yaw) * std::cos(tilt), std::sin(yaw) * std::cos(tilt),
                        std::sin(tilt));
  // Board frame (OpenCV's object frame): x to the viewer's right, y down the sheet, z into the
  // board, so the printed side faces along -z.
  Vector3d down = Vector3d(0, 0, -1) - Vector3d(0, 0, -1).dot(normal) * normal;
  down.normalize();
  down = Eigen::AngleAxisd(roll, normal) * down;
  const Vector3d right = normal.cross(down);
  Eigen::Matrix3d r;
  r << right, down, -normal;
  // `centre` is the sheet's centre; the frame's origin is its top-left corner.
  centre -= right * (sheet_m.x() / 2) + down * (sheet_m.y() / 2);
  return {Rigid3d(Eigen::Quaterniond(r), centre)};
}

std::vector<Scenario> MakeScenarios() {
  std::vector<Scenario> all;
  ActorAppearance a, b;
  b.shirt = {0.65f, 0.18f, 0.12f};
  b.pants = {0.28f, 0.24f, 0.18f};
  b.skin = {0.62f, 0.44f, 0.33f};
  b.iris = {0.12f, 0.25f, 0.4f};
  b.pattern_seed = 2;
  auto add = [&](std::string name, std::string description, std::vector<KeySegment> segments,
                 std::function<ActorPose(int, double)> pose) {
    Scenario s;
    s.name = std::move(name);
    s.description = std::move(description);
    s.appearance = {a, b};
    s.key_segments = std::move(segments);
    const double duration = s.duration_s();
    s.pose = [pose, duration](int actor, double t) { return pose(actor, Clamp(t, duration)); };
    all.push_back(std::move(s));
  };
  add("handshake", "walk up, shake right hands for 2.5 s, step back",
      {{100, 162, "0&0a", BodyPart::kRightHand, BodyPart::kRightHand, -1}}, Handshake);
  add("highfive", "walk up, right hands meet above the heads at 4.8 s",
      {{108, 132, "0&0b", BodyPart::kRightHand, BodyPart::kRightHand, 120}}, HighFive);
  add("chambara", "sword fight: A attacks and B parries, then B attacks and A parries",
      {{85, 100, "+&+", BodyPart::kSword, BodyPart::kSword, 100},
       {100, 115, "-&-", BodyPart::kSword, BodyPart::kSword, 100},
       {160, 175, "+&+", BodyPart::kSword, BodyPart::kSword, 175},
       {175, 190, "-&-", BodyPart::kSword, BodyPart::kSword, 175}},
      Chambara);
  add("kungfu", "A punches B's chest, B recoils; then B punches A",
      {{88, 100, "+&0", BodyPart::kRightHand, BodyPart::kTorso, 100},
       {100, 112, "-&0", BodyPart::kRightHand, BodyPart::kTorso, 100},
       {150, 162, "0&+", BodyPart::kTorso, BodyPart::kRightHand, 162},
       {162, 174, "0&-", BodyPart::kTorso, BodyPart::kRightHand, 162}},
      KungFu);

  auto board_scene = [&](std::string name, std::string description, SceneKind kind, int frames,
                         int floor_frames, double height) {
    Scenario s;
    s.name = std::move(name);
    s.description = std::move(description);
    s.kind = kind;
    s.frame_count = frames + floor_frames;
    s.floor_first_frame = floor_frames > 0 ? frames : -1;
    const double floor_from_s = frames / s.fps;  // the moving part's duration
    const bool wide = kind == SceneKind::kCharuco;
    const Vector2d sheet_m =
        wide ? Vector2d(CharucoSpec().width_m(), CharucoSpec().height_m())
             : Vector2d(ColorChartSpec().width_m(), ColorChartSpec().height_m());
    s.board = [height, floor_from_s, floor_frames, wide, sheet_m](double t) {
      return floor_frames > 0 && t >= floor_from_s - 1e-9
                 ? FloorBoard(t - floor_from_s)
                 : MovingBoard(t, height, wide, sheet_m, /*turn_s=*/floor_from_s);
    };
    all.push_back(std::move(s));
  };
  board_scene("charuco",
              "a 9x11 ChArUco board (10 cm squares) moved and turned through the volume, then laid "
              "on the floor (last 15 frames)",
              SceneKind::kCharuco, 250, 15, 1.1);
  board_scene("colorchart", "a 24-patch colour chart moved and turned through the volume",
              SceneKind::kColorChart, 100, 0, 1.2);
  Scenario empty;
  empty.name = "empty";
  empty.description = "the empty studio, for background models";
  empty.kind = SceneKind::kEmpty;
  empty.frame_count = 25;
  all.push_back(empty);
  return all;
}

}  // namespace

const std::vector<Scenario>& AllScenarios() {
  static const std::vector<Scenario> all = MakeScenarios();
  return all;
}

const Scenario* FindScenario(const std::string& name) {
  for (const auto& s : AllScenarios()) {
    if (s.name == name) return &s;
  }
  return nullptr;
}

std::string ScenarioNames() {
  std::string out;
  for (const auto& s : AllScenarios()) out += (out.empty() ? "" : ", ") + s.name;
  return out;
}

}  // namespace ensemble::sim
