// Scripted two-actor choreographies and calibration scenes: what the simulated studio performs,
// with the truth of every key segment (frame range, interaction type, the parts that touch).
#pragma once

#include <array>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "simulators/actor.h"

namespace ensemble::sim {

// A key segment of the interaction (the paper's Section 4.1.2), as the truth knows it.
struct KeySegment {
  int start_frame = 0;  // inclusive
  int end_frame = 0;    // inclusive
  // Interaction type (DESIGN.md §5): "+&-", "0&0a", "0&0b", "0&0c", "+&+", "-&-", "+&0", "-&0",
  // A's region first; "0&+", "0&-" and "-&+" when B's part acts (B punches A).
  std::string type;
  BodyPart part_a = BodyPart::kNone;  // the touching parts, A's and B's
  BodyPart part_b = BodyPart::kNone;
  int contact_frame = -1;  // where the parts first meet, when the script sets it
};

// Boards are printed on 6 mm card; the printed face is the board frame's z = 0 plane.
inline constexpr double kBoardThicknessM = 0.006;

// A board that moves through the volume (calibration scenes).
struct BoardPose {
  // Board frame (OpenCV's object frame): origin at the printed sheet's top-left corner, x to the
  // right, y down the sheet, z into the board (the printed side faces -z).
  Rigid3d world_from_board;
};

enum class SceneKind { kInteraction, kCharuco, kColorChart, kEmpty };

struct Scenario {
  std::string name;
  std::string description;
  SceneKind kind = SceneKind::kInteraction;
  int frame_count = 250;
  double fps = 25.0;
  std::array<ActorAppearance, 2> appearance;
  std::vector<KeySegment> key_segments;
  // Actor `actor` (0 = A, 1 = B) at scenario time t (seconds, clamped to the scenario).
  std::function<ActorPose(int actor, double t_s)> pose;
  // The board at time t (board scenes only).
  std::function<BoardPose(double t_s)> board;

  // Board scenes: from this frame on the board lies flat on the floor, printed side up (it sets
  // the world frame); -1 when it never does.
  int floor_first_frame = -1;

  double duration_s() const { return frame_count / fps; }
};

// Every scenario `ensemble sim list` shows, in order.
const std::vector<Scenario>& AllScenarios();
const Scenario* FindScenario(const std::string& name);
std::string ScenarioNames();  // "handshake, highfive, ..."

}  // namespace ensemble::sim
