#include "simulators/edit_spec_writer.h"

#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>

namespace ensemble::sim {

namespace {

// The shortest text that reads back as the same double.
std::string Number(double value) {
  char buffer[64];
  const auto [end, ec] = std::to_chars(buffer, buffer + sizeof(buffer), value);
  return ec == std::errc() ? std::string(buffer, end) : std::to_string(value);
}

std::string Names(const std::vector<BodyPart>& parts) {
  std::string out = "[";
  for (std::size_t i = 0; i < parts.size(); ++i) {
    if (i > 0) out += ", ";
    out += BodyPartName(parts[i]);
  }
  return out + "]";
}

// The search defaults: 0.4..1.6 m in 4 cm, facings within ±0.6 rad in 0.04 rad, 3 levels.
constexpr double kDegPerRad = 180.0 / std::numbers::pi;
constexpr double kThetaMaxRad = 0.6, kThetaStepRad = 0.04;

}  // namespace

std::vector<BodyPart> InteractingArm(BodyPart part) {
  switch (part) {
    case BodyPart::kRightHand:
      return {BodyPart::kRightHand, BodyPart::kRightForearm, BodyPart::kRightUpperArm};
    case BodyPart::kLeftHand:
      return {BodyPart::kLeftHand, BodyPart::kLeftForearm, BodyPart::kLeftUpperArm};
    case BodyPart::kSword:  // held in the right hand
      return {BodyPart::kSword, BodyPart::kRightHand, BodyPart::kRightForearm,
              BodyPart::kRightUpperArm};
    default: return {part};
  }
}

Result<std::string> EditSpecYaml(const Scenario& scenario, const std::vector<TakePlan>& plans,
                                 const EditSpecBaseline& baseline) {
  if (scenario.kind != SceneKind::kInteraction) {
    return InvalidArgument("scenario '" + scenario.name +
                           "' has no actors: an edit spec is for interactions");
  }
  if (plans.size() != 2 || plans[0].name != "A" || plans[1].name != "B" ||
      plans[0].actors != std::vector<int>{0} || plans[1].actors != std::vector<int>{1}) {
    return InvalidArgument(
        "an edit spec is written for two separately captured takes A and B (--actors separate)");
  }
  if (scenario.key_segments.empty()) {
    return InvalidArgument("scenario '" + scenario.name + "' has no key segments to edit");
  }
  if (!std::isfinite(baseline.yaw_deg) || !baseline.translation_m.allFinite()) {
    return InvalidArgument("the edit spec's baseline must be finite");
  }
  std::ostringstream out;
  out << "# The edit spec of takes A and B of scenario '" << scenario.name
      << "' (ensemble sim render --actors\n"
         "# separate --write-edit-spec): the truth's key segments at each take's frames, as in "
         "its\n"
         "# truth.json. Paths are relative to this file's directory; the format is in "
         "edit/spec.h.\n";
  out << "takes:\n";
  for (const char* take : {"A", "B"}) {
    const std::string t = take;
    out << "  " << t << ": {occupancy: " << t << "/truth/occupancy/" << t << ", gaze: " << t
        << "/truth/truth.json, meshes: " << t << "/truth/meshes/" << t << ", actor: " << t << "}\n";
  }
  out << "baseline: {yaw_deg: " << Number(baseline.yaw_deg) << ", translation_m: ["
      << Number(baseline.translation_m.x()) << ", " << Number(baseline.translation_m.y()) << "]}\n";
  const std::string theta = "[" + Number(-kThetaMaxRad * kDegPerRad) + ", " +
                            Number(kThetaMaxRad * kDegPerRad) + ", " +
                            Number(kThetaStepRad * kDegPerRad) + "]";
  out << "search:  # facings: ±0.6 rad in steps of 0.04 rad\n"
         "  distance_m: [0.4, 1.6, 0.04]\n"
      << "  theta_a_deg: " << theta << "\n"
      << "  theta_b_deg: " << theta << "\n"
      << "  levels: 3\n";
  out << "key_segments:\n";
  for (std::size_t i = 0; i < scenario.key_segments.size(); ++i) {
    const KeySegment& k = scenario.key_segments[i];
    auto take_frame = [&](int actor, int scenario_frame) {
      const CaptureOffset& o = plans[actor].offsets[actor];
      return static_cast<int>(
          std::lround(o.TakeTime(scenario_frame / scenario.fps) * scenario.fps));
    };
    int frames[2][2];
    for (int actor = 0; actor < 2; ++actor) {
      frames[actor][0] = take_frame(actor, k.start_frame);
      frames[actor][1] = take_frame(actor, k.end_frame);
      if (frames[actor][1] >= plans[actor].frame_count) {
        return InvalidArgument("key segment " + std::to_string(i + 1) + " of '" + scenario.name +
                               "' lies at frames [" + std::to_string(frames[actor][0]) + ", " +
                               std::to_string(frames[actor][1]) + "] of take " + plans[actor].name +
                               ", which has " + std::to_string(plans[actor].frame_count) +
                               " frames: render the whole scenario (drop --frames)");
      }
    }
    out << "  - name: " << scenario.name << "_" << (i + 1) << "  # scenario frames "
        << k.start_frame << "-" << k.end_frame << "\n";
    out << "    type: \"" << k.type << "\"\n";
    out << "    frames_A: [" << frames[0][0] << ", " << frames[0][1] << "]\n";
    out << "    frames_B: [" << frames[1][0] << ", " << frames[1][1] << "]\n";
    if (k.contact_frame >= 0) {
      // When the parts first share a voxel: it ranks the distances the constraints leave open.
      out << "    contact_frame_A: " << take_frame(0, k.contact_frame) << "\n";
      out << "    contact_frame_B: " << take_frame(1, k.contact_frame) << "\n";
    }
    out << "    interest_A: {parts: [" << BodyPartName(k.part_a) << "]}\n";
    out << "    interest_B: {parts: [" << BodyPartName(k.part_b) << "]}\n";
    out << "    never_touch:  # every part but the interacting arm\n";
    out << "      - A: {parts_except: " << Names(InteractingArm(k.part_a)) << "}\n";
    out << "        B: {parts_except: " << Names(InteractingArm(k.part_b)) << "}\n";
    // The actors look each other in the face (scenario.cc): the gaze must hold the other's head,
    // in a cone of 20° (the truth's gaze is exact; a 60° cone on the body leaves ±35° open).
    out << "    mutual_visibility: true\n"
           "    visible_A: {parts: [head]}\n"
           "    visible_B: {parts: [head]}\n"
           "    gaze_cone: {aperture_deg: 20}\n";
    if (k.type != "0&0a" && k.type != "0&0b") {
      // Only pairs that meet at one frame; strikes ease to a stop within a voxel for the last
      // 4-5 frames (edit/README.md).
      out << "    tolerances: {pairs: simultaneous, same_time_frames: 5}\n";
    }
  }
  return out.str();
}

EditSpecBaseline TrueEditSpecBaseline(const std::vector<TakePlan>& plans, double off_yaw_deg,
                                      const Eigen::Vector2d& off_m) {
  ENSEMBLE_CHECK(plans.size() == 2, "separate takes have two plans");
  const CaptureOffset& a = plans[0].offsets[0];
  const CaptureOffset& b = plans[1].offsets[1];
  // p_A = R_off R_A R_B⁻¹ (p_B − t_B) + t_A + off = R p_B + (t_A − R t_B) + off.
  const double yaw_rad = a.rotation_rad - b.rotation_rad + off_yaw_deg * std::numbers::pi / 180;
  EditSpecBaseline baseline;
  baseline.yaw_deg = yaw_rad * 180 / std::numbers::pi;
  baseline.translation_m = a.translation_m - Eigen::Rotation2Dd(yaw_rad) * b.translation_m + off_m;
  return baseline;
}

Result<std::string> WriteEditSpec(const Scenario& scenario, const std::vector<TakePlan>& plans,
                                  const std::string& dir, const EditSpecBaseline& baseline) {
  ENSEMBLE_ASSIGN_OR_RETURN(const std::string text, EditSpecYaml(scenario, plans, baseline));
  const std::string path = (std::filesystem::path(dir) / "edit.yaml").string();
  std::ofstream file(path);
  file << text;
  file.close();
  if (!file) return IoError("cannot write the edit spec '" + path + "'");
  return path;
}

}  // namespace ensemble::sim
