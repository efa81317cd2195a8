// The edit spec: a full spec parses into the expected values (degrees to radians, per-segment
// search overrides, defaults, paths against the spec's directory); every mistake is reported
// with its line and the segment it is in; the simulator's spec of separately planned takes reads
// back at the truth's frames and parts.
#include "edit/spec.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <set>
#include <sstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "simulators/edit_spec_writer.h"
#include "simulators/studio_sim.h"
#include "tests/edit/sim_segments.h"

namespace ensemble::edit {
namespace {

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

constexpr double kRad = std::numbers::pi / 180.0;

// The 1-based line of the first occurrence of `needle` in `text`.
int LineOf(const std::string& text, const std::string& needle) {
  const std::size_t at = text.find(needle);
  EXPECT_NE(at, std::string::npos) << needle;
  if (at == std::string::npos) return -1;
  return 1 + static_cast<int>(std::count(text.begin(), text.begin() + at, '\n'));
}
// Whether one of `errors` (one a line, "spec.yaml:LINE:COLUMN: message") is on the line of
// `needle` in `text` and contains `message`.
::testing::AssertionResult HasError(const std::string& errors, const std::string& text,
                                    const std::string& needle, const std::string& message) {
  const std::string at = "spec.yaml:" + std::to_string(LineOf(text, needle)) + ":";
  std::istringstream lines(errors);
  for (std::string line; std::getline(lines, line);) {
    if (line.rfind(at, 0) == 0 && line.find(message) != std::string::npos) {
      return ::testing::AssertionSuccess();
    }
  }
  return ::testing::AssertionFailure()
         << "no error at " << at << " with \"" << message << "\" in:\n"
         << errors;
}
int ErrorCount(const std::string& errors) {
  return errors.empty() ? 0 : static_cast<int>(std::count(errors.begin(), errors.end(), '\n')) + 1;
}

Result<EditSpec> Parse(const std::string& text) {
  return ParseEditSpec(text, "spec.yaml", "/data/run");
}
std::string Errors(const std::string& text) {
  const Result<EditSpec> spec = Parse(text);
  EXPECT_FALSE(spec.ok()) << text;
  return spec.ok() ? std::string() : spec.status().message();
}

const std::string kTakes = R"(takes:
  A: {occupancy: A/truth/occupancy/A, gaze: A/truth/truth.json, meshes: A/truth/meshes/A}
  B: {occupancy: B/truth/occupancy/B, gaze: B/truth/truth.json}
)";

// A valid spec of one key segment with `segment` as its body (indented by four).
std::string OneSegment(const std::string& segment) {
  return kTakes + "key_segments:\n  - name: only\n" + segment;
}

TEST(EditSpec, AFullSpecParsesIntoTheExpectedValues) {
  const std::string text = R"(takes:
  A: {occupancy: A/truth/occupancy/A, gaze: A/truth/truth.json, meshes: A/truth/meshes/A}
  B: {occupancy: /abs/occ/B, gaze: ../B/truth.json, actor: Bob}
baseline: {yaw_deg: 90, translation_m: [0.5, -0.25], pivot_m: [1, 2]}
search:
  distance_m: [0.4, 1.6, 0.04]
  theta_a_deg: [-30, 30, 2]
  theta_b_deg: [-20, 20, 4]
  levels: 4
weights: {lambda: 2, delta: 0.25, alpha: 50, v_k_m_per_frame: 0.03, r_k_rad_per_frame: 0.01,
          heading_step_deg: 2, prior: 0, gaze: 3, contact_moment: 0.5, grip: 20}
key_segments:
  - name: handshake
    type: "0&0b"
    frames_A: [40, 62]
    frames_B: [35, 60]
    interest_A: {parts: [right_hand]}
    interest_B: {parts: [right_hand, right_forearm]}
    never_touch:
      - A: {parts_except: [right_hand, right_forearm, right_upper_arm]}
        B: {}
    contact_frame_A: 50
    contact_frame_B: 60
    mutual_visibility: false
    visible_A: {parts: [head]}
    visible_B: {parts_except: [left_hand]}
    gaze_cone: {aperture_deg: 25, height_m: 3}
    tolerances: {same_time_frames: 3, contact_voxels: 2, pairs: simultaneous,
                 augmented_no_contact: true}
    search: {theta_a_deg: [-10, 10, 1], levels: 2}
  - type: "0&+"
    frames_A: [62, 80]
    frames_B: [60, 75]
  - name: punch
    type: punch
    frames_A: [90, 100]
    frames_B: [80, 95]
)";
  const Result<EditSpec> parsed = Parse(text);
  ASSERT_TRUE(parsed.ok()) << parsed.status().message();
  const EditSpec& spec = *parsed;
  EXPECT_EQ(spec.source, "spec.yaml");
  EXPECT_EQ(spec.take_a.occupancy_dir, "/data/run/A/truth/occupancy/A");
  EXPECT_EQ(spec.take_a.gaze_path, "/data/run/A/truth/truth.json");
  EXPECT_EQ(spec.take_a.meshes_dir, "/data/run/A/truth/meshes/A");
  EXPECT_EQ(spec.take_a.actor, "A");
  EXPECT_EQ(spec.take_b.occupancy_dir, "/abs/occ/B");
  EXPECT_EQ(spec.take_b.gaze_path, "/data/B/truth.json");
  EXPECT_EQ(spec.take_b.meshes_dir, "");
  EXPECT_EQ(spec.take_b.actor, "Bob");

  EXPECT_NEAR(spec.baseline_b.yaw_rad, std::numbers::pi / 2, 1e-12);
  EXPECT_EQ(spec.baseline_b.translation_m, Eigen::Vector2d(0.5, -0.25));
  EXPECT_EQ(spec.baseline_b.pivot_on_floor, Eigen::Vector2d(1, 2));

  EXPECT_EQ(spec.weights.lambda, 2);
  EXPECT_EQ(spec.weights.gaze, 3);
  EXPECT_EQ(spec.weights.delta, 0.25);
  EXPECT_EQ(spec.weights.alpha, 50);
  EXPECT_EQ(spec.weights.v_k_m_per_frame, 0.03);
  EXPECT_EQ(spec.weights.r_k_rad_per_frame, 0.01);
  EXPECT_EQ(spec.weights.heading_step_deg, 2);
  EXPECT_EQ(spec.weights.prior, 0);
  EXPECT_EQ(spec.weights.contact_moment, 0.5);
  EXPECT_EQ(spec.weights.grip, 20);

  ASSERT_EQ(spec.key_segments.size(), 3u);
  const KeySegmentEdit& k0 = spec.key_segments[0];
  EXPECT_EQ(k0.name, "handshake");
  EXPECT_EQ(k0.constraints.type, InteractionType::kContactAtSomeMoment);
  EXPECT_FALSE(k0.constraints.b_first);
  EXPECT_EQ(k0.frames_a.first, 40);
  EXPECT_EQ(k0.frames_a.last, 62);
  EXPECT_EQ(k0.frames_a.Count(), 23);
  EXPECT_EQ(k0.frames_b.first, 35);
  EXPECT_EQ(k0.frames_b.last, 60);
  EXPECT_THAT(k0.interest_a.parts, ElementsAre("right_hand"));
  EXPECT_TRUE(k0.interest_a.parts_except.empty());
  EXPECT_THAT(k0.interest_b.parts, ElementsAre("right_hand", "right_forearm"));
  ASSERT_EQ(k0.never_touch.size(), 1u);
  EXPECT_THAT(k0.never_touch[0].first.parts_except,
              ElementsAre("right_hand", "right_forearm", "right_upper_arm"));
  EXPECT_TRUE(k0.never_touch[0].second.IsBody());
  EXPECT_FALSE(k0.constraints.mutual_visibility);
  EXPECT_EQ(k0.contact_frame_a, 50);
  EXPECT_EQ(k0.contact_frame_b, 60);
  EXPECT_THAT(k0.visible_a.parts, ElementsAre("head"));
  EXPECT_THAT(k0.visible_b.parts_except, ElementsAre("left_hand"));
  EXPECT_EQ(k0.constraints.cone_aperture_deg, 25);
  EXPECT_EQ(k0.constraints.cone_height_m, 3);
  EXPECT_EQ(k0.constraints.tolerances.same_time_frames, 3);
  EXPECT_EQ(k0.constraints.tolerances.contact_voxels, 2);
  EXPECT_EQ(k0.constraints.tolerances.pairs, ContactPairs::kSimultaneous);
  EXPECT_TRUE(k0.constraints.tolerances.augmented_no_contact);
  // The segment's search overrides theta_a and levels; the rest comes from the top level.
  EXPECT_EQ(k0.search.distance_m.min, 0.4);
  EXPECT_EQ(k0.search.distance_m.max, 1.6);
  EXPECT_EQ(k0.search.distance_m.step, 0.04);
  EXPECT_NEAR(k0.search.theta_a_rad.min, -10 * kRad, 1e-12);
  EXPECT_NEAR(k0.search.theta_a_rad.max, 10 * kRad, 1e-12);
  EXPECT_NEAR(k0.search.theta_a_rad.step, 1 * kRad, 1e-12);
  EXPECT_NEAR(k0.search.theta_b_rad.min, -20 * kRad, 1e-12);
  EXPECT_NEAR(k0.search.theta_b_rad.step, 4 * kRad, 1e-12);
  EXPECT_EQ(k0.search.levels, 2);

  const KeySegmentEdit& k1 = spec.key_segments[1];
  EXPECT_EQ(k1.name, "key_segments[1]");  // unnamed
  EXPECT_EQ(k1.constraints.type, InteractionType::kPunch);
  EXPECT_TRUE(k1.constraints.b_first);
  EXPECT_TRUE(k1.interest_a.IsBody());
  EXPECT_TRUE(k1.interest_b.IsBody());
  EXPECT_TRUE(k1.never_touch.empty());
  EXPECT_TRUE(k1.constraints.mutual_visibility);
  EXPECT_EQ(k1.contact_frame_a, -1);
  EXPECT_TRUE(k1.visible_a.IsBody());
  EXPECT_TRUE(k1.visible_b.IsBody());
  EXPECT_EQ(k1.constraints.cone_aperture_deg, 60);
  EXPECT_EQ(k1.constraints.cone_height_m, 5);
  EXPECT_EQ(k1.constraints.tolerances.same_time_frames, 1);
  EXPECT_EQ(k1.constraints.tolerances.contact_voxels, 1);
  EXPECT_EQ(k1.constraints.tolerances.pairs, ContactPairs::kSpatial);
  EXPECT_FALSE(k1.constraints.tolerances.augmented_no_contact);
  // The top-level search, all of it.
  EXPECT_NEAR(k1.search.theta_a_rad.min, -30 * kRad, 1e-12);
  EXPECT_NEAR(k1.search.theta_a_rad.step, 2 * kRad, 1e-12);
  EXPECT_EQ(k1.search.theta_a_rad.Count(), 31);
  EXPECT_EQ(k1.search.levels, 4);

  const KeySegmentEdit& k2 = spec.key_segments[2];
  EXPECT_EQ(k2.constraints.type, InteractionType::kPunch);  // by its alias
  EXPECT_FALSE(k2.constraints.b_first);
}

TEST(EditSpec, AMinimalSpecTakesTheDefaults) {
  const Result<EditSpec> parsed = Parse(OneSegment(R"(    type: contact
    frames_A: [0, 9]
    frames_B: [5, 14]
)"));
  ASSERT_TRUE(parsed.ok()) << parsed.status().message();
  const EditSpec& spec = *parsed;
  EXPECT_TRUE(spec.baseline_b.IsIdentity());
  EXPECT_TRUE(spec.baseline_b.pivot_on_floor.isZero());
  EXPECT_EQ(spec.take_b.actor, "B");
  const EditWeights defaults;
  EXPECT_EQ(spec.weights.lambda, defaults.lambda);
  EXPECT_EQ(spec.weights.prior, defaults.prior);
  ASSERT_EQ(spec.key_segments.size(), 1u);
  const PlacementSpace space;
  const KeySegmentEdit& k = spec.key_segments[0];
  EXPECT_EQ(k.constraints.type, InteractionType::kContactThroughout);  // "contact" is 0&0a
  EXPECT_EQ(k.search.distance_m.min, space.distance_m.min);
  EXPECT_EQ(k.search.theta_a_rad.max, space.theta_a_rad.max);
  EXPECT_EQ(k.search.theta_b_rad.step, space.theta_b_rad.step);
  EXPECT_EQ(k.search.levels, space.levels);
}

TEST(EditSpec, ConsecutiveSegmentsMayShareTheirBoundaryFrame) {
  const Result<EditSpec> parsed = Parse(kTakes + R"(key_segments:
  - {name: attack, type: "+&+", frames_A: [85, 100], frames_B: [90, 104]}
  - {name: after, type: "-&-", frames_A: [100, 115], frames_B: [104, 118]}
)");
  EXPECT_TRUE(parsed.ok()) << parsed.status().message();
}

TEST(EditSpec, FramesFirstAfterLastOrNegativeAreErrorsOfTheSegment) {
  const std::string text = OneSegment(R"(    type: "0&0b"
    frames_A: [62, 40]
    frames_B: [-3, 10]
)");
  const std::string errors = Errors(text);
  EXPECT_TRUE(HasError(errors, text, "frames_A: [62, 40]",
                       "key segment 'only' (key_segments[0]): 'key_segments[0].frames_A' is "
                       "[62, 40]: the first frame is after the last; give [first, last]"));
  EXPECT_TRUE(HasError(errors, text, "frames_B: [-3, 10]",
                       "key segment 'only' (key_segments[0]): 'key_segments[0].frames_B' is "
                       "[-3, 10]; frame indices start at 0"));
  EXPECT_EQ(ErrorCount(errors), 2) << errors;
}

TEST(EditSpec, FramesOfTheWrongShapeOrMissingAreErrors) {
  const std::string text = OneSegment(R"(    type: "0&0b"
    frames_A: [1, 2, 3]
)");
  const std::string errors = Errors(text);
  EXPECT_TRUE(HasError(errors, text, "[1, 2, 3]",
                       "'key_segments[0].frames_A' must be a list [first, last]"));
  EXPECT_TRUE(HasError(errors, text, "- name: only",
                       "key segment 'only' (key_segments[0]): missing required key "
                       "'key_segments[0].frames_B'"));
  const std::string floats = OneSegment(R"(    type: "0&0b"
    frames_A: [1.5, 2]
    frames_B: [1, 2]
)");
  EXPECT_TRUE(HasError(Errors(floats), floats, "[1.5, 2]", "of the take's frame indices"));
}

TEST(EditSpec, OverlappingOrUnorderedSegmentsAreReportedInEitherTake) {
  const std::string text = kTakes + R"(key_segments:
  - name: first
    type: contact
    frames_A: [40, 62]
    frames_B: [35, 60]
  - name: second
    type: contact
    frames_A: [60, 80]
    frames_B: [70, 80]
  - name: third
    type: contact
    frames_A: [90, 95]
    frames_B: [10, 20]
)";
  const std::string errors = Errors(text);
  EXPECT_TRUE(HasError(errors, text, "frames_A: [60, 80]",
                       "key segment 'second' (key_segments[1]): frames_A [60, 80] overlaps key "
                       "segment 'first' (key_segments[0]) (frames_A [40, 62]): key segments may "
                       "share only their boundary frame; start at 62 or later"));
  EXPECT_TRUE(HasError(errors, text, "frames_B: [10, 20]",
                       "key segment 'third' (key_segments[2]): frames_B [10, 20] starts before "
                       "key segment 'second' (key_segments[1]) (frames_B [70, 80]): list the key "
                       "segments in the order of their frames"));
  EXPECT_EQ(ErrorCount(errors), 2) << errors;  // the rest is in order
}

TEST(EditSpec, AnUnknownTypeListsTheValidNames) {
  const std::string text = OneSegment(R"(    type: hug
    frames_A: [0, 9]
    frames_B: [0, 9]
)");
  const std::string errors = Errors(text);
  EXPECT_TRUE(HasError(errors, text, "hug",
                       "key segment 'only' (key_segments[0]): unknown interaction type 'hug'"));
  for (const char* name :
       {"+&-", "0&0a", "0&0b", "0&0c", "+&+", "-&-", "+&0", "-&0", "punch", "contact", "0&+"}) {
    EXPECT_THAT(errors, HasSubstr(name));
  }
}

TEST(EditSpec, EmptyPartsAndBothPartsAndPartsExceptAreErrors) {
  const std::string text = OneSegment(R"(    type: contact
    frames_A: [0, 9]
    frames_B: [0, 9]
    interest_A: {parts: []}
    interest_B: {parts: [right_hand], parts_except: [head]}
    never_touch:
      - A: {parts_except: [head, head]}
        B: {}
      - A: {}
)");
  const std::string errors = Errors(text);
  EXPECT_TRUE(HasError(errors, text, "{parts: []}",
                       "key segment 'only' (key_segments[0]): 'key_segments[0].interest_A.parts' "
                       "is empty: it selects no voxel"));
  EXPECT_TRUE(HasError(errors, text, "{parts: [right_hand], parts_except",
                       "key segment 'only' (key_segments[0]): 'key_segments[0].interest_B' gives "
                       "both parts and parts_except; give one"));
  EXPECT_TRUE(HasError(errors, text, "[head, head]",
                       "'key_segments[0].never_touch[0].A.parts_except' lists 'head' twice"));
  EXPECT_TRUE(HasError(errors, text, "- A: {}\n",
                       "key segment 'only' (key_segments[0]): missing key "
                       "'key_segments[0].never_touch[1].B'"));
  EXPECT_EQ(ErrorCount(errors), 4) << errors;
  const std::string except = OneSegment(R"(    type: contact
    frames_A: [0, 9]
    frames_B: [0, 9]
    interest_B: {parts_except: []}
)");
  EXPECT_TRUE(HasError(Errors(except), except, "{parts_except: []}",
                       "'key_segments[0].interest_B.parts_except' is empty: it excludes nothing"));
}

TEST(EditSpec, MissingTakesAreErrors) {
  EXPECT_THAT(Errors("key_segments:\n  - {type: contact, frames_A: [0, 1], frames_B: [0, 1]}\n"),
              HasSubstr("missing required key 'takes'"));
  const std::string text = R"(takes:
  B: {occupancy: B/occ}
key_segments:
  - {type: contact, frames_A: [0, 1], frames_B: [0, 1]}
)";
  const std::string errors = Errors(text);
  EXPECT_TRUE(HasError(errors, text, "B: {occupancy", "missing required key 'takes.A'"));
  EXPECT_TRUE(HasError(errors, text, "{occupancy: B/occ}",
                       "missing required key 'takes.B.gaze' (the take's truth.json with "
                       "per-frame eyes and gaze (e.g. B/truth/truth.json))"));
  EXPECT_EQ(ErrorCount(errors), 2) << errors;
  EXPECT_THAT(Errors(kTakes), HasSubstr("missing required key 'key_segments'"));
  EXPECT_THAT(Errors(kTakes + "key_segments: []\n"),
              HasSubstr("'key_segments' must be a non-empty list"));
  EXPECT_THAT(Errors(""), HasSubstr("the edit spec is empty"));
}

TEST(EditSpec, AGazeConeOfNoApertureOrAContactFrameOutsideTheSegmentIsAnError) {
  const std::string text = kTakes + R"(key_segments:
  - {type: contact, frames_A: [0, 1], frames_B: [0, 1], gaze_cone: {aperture_deg: 180}}
  - {type: touch, frames_A: [5, 9], frames_B: [5, 9], contact_frame_B: 12}
)";
  const std::string errors = Errors(text);
  EXPECT_TRUE(HasError(errors, text, "gaze_cone",
                       "gaze_cone needs 0 < aperture_deg < 180 and height_m > 0"));
  EXPECT_TRUE(HasError(errors, text, "contact_frame_B",
                       "contact_frame_B 12 lies outside the segment's frames"));
}

TEST(EditSpec, InvalidWeightsAreErrors) {
  const std::string text = kTakes + R"(weights:
  lambda: -1
key_segments:
  - {type: contact, frames_A: [0, 1], frames_B: [0, 1]}
)";
  EXPECT_TRUE(HasError(Errors(text), text, "lambda",
                       "weights: lambda must be a finite number >= 0, got -1"));
  EditWeights w;
  EXPECT_TRUE(w.Validate().ok());
  w.heading_step_deg = 0;
  EXPECT_THAT(w.Validate().message(), HasSubstr("heading_step_deg"));
  w = EditWeights();
  w.grip = -1;
  EXPECT_THAT(w.Validate().message(), HasSubstr("grip must be a finite number >= 0"));
  w = {};
  w.v_k_m_per_frame = 0;
  EXPECT_THAT(w.Validate().message(), HasSubstr("v_k_m_per_frame must be a finite number > 0"));
  w = {};
  w.r_k_rad_per_frame = std::nan("");
  EXPECT_FALSE(w.Validate().ok());
}

TEST(EditSpec, AnInvalidSearchGivesPlacementSpaceValidatesMessage) {
  const std::string top = kTakes + R"(search:
  distance_m: [1.6, 0.4, 0.04]
key_segments:
  - {type: contact, frames_A: [0, 1], frames_B: [0, 1]}
)";
  EXPECT_TRUE(HasError(Errors(top), top, "distance_m",
                       "search: the placement space's distance range must have finite min <= "
                       "max"));
  const std::string segment = OneSegment(R"(    type: contact
    frames_A: [0, 9]
    frames_B: [0, 9]
    search: {theta_b_deg: [-10, 10, 0], levels: 2}
)");
  EXPECT_TRUE(HasError(Errors(segment), segment, "{theta_b_deg",
                       "key segment 'only' (key_segments[0]): search (over the top-level "
                       "defaults): the placement space's theta_b resolution must be positive"));
  const std::string levels = OneSegment(R"(    type: contact
    frames_A: [0, 9]
    frames_B: [0, 9]
    search: {levels: 0}
)");
  EXPECT_TRUE(HasError(Errors(levels), levels, "{levels: 0}", "levels must be in 1..10"));
  const std::string shape = OneSegment(R"(    type: contact
    frames_A: [0, 9]
    frames_B: [0, 9]
    search: {distance_m: [0.4, 1.6]}
)");
  EXPECT_TRUE(HasError(Errors(shape), shape, "[0.4, 1.6]",
                       "'key_segments[0].search.distance_m' must be a list [min, max, step] of "
                       "metres"));
}

TEST(EditSpec, InvalidTolerancesAreErrors) {
  const std::string text = OneSegment(R"(    type: contact
    frames_A: [0, 9]
    frames_B: [0, 9]
    tolerances: {contact_voxels: 9, pairs: sometimes}
)");
  const std::string errors = Errors(text);
  EXPECT_TRUE(HasError(errors, text, "sometimes",
                       "key segment 'only' (key_segments[0]): 'key_segments[0].tolerances.pairs' "
                       "is 'sometimes'; expected spatial or simultaneous"));
  EXPECT_TRUE(HasError(errors, text, "tolerances",
                       "key segment 'only' (key_segments[0]): key_segments[0].tolerances: "
                       "contact_voxels must be in 0..8, got 9"));
}

TEST(EditSpec, DuplicateSegmentNamesAreErrors) {
  const std::string text = kTakes + R"(key_segments:
  - {name: shake, type: contact, frames_A: [0, 9], frames_B: [0, 9]}
  - {name: shake, type: contact, frames_A: [20, 29], frames_B: [20, 29]}
)";
  EXPECT_TRUE(HasError(Errors(text), text, "{name: shake, type: contact, frames_A: [20",
                       "key_segments[1]: the name 'shake' is already used by key_segments[0]; "
                       "give each key segment its own name"));
}

TEST(EditSpec, AnUnknownKeyIsReportedWithASuggestion) {
  const std::string text = OneSegment(R"(    type: contact
    frames_A: [0, 9]
    frames_B: [0, 9]
    mutual_visiblity: false
)");
  EXPECT_TRUE(HasError(Errors(text), text, "mutual_visiblity",
                       "unknown key 'key_segments[0].mutual_visiblity' (did you mean "
                       "'mutual_visibility'?)"));
  const std::string top = kTakes +
                          "wieghts: {lambda: 1}\n"
                          "key_segments: [{type: contact, frames_A: [0, 1], frames_B: [0, 1]}]\n";
  EXPECT_TRUE(
      HasError(Errors(top), top, "wieghts", "unknown key 'wieghts' (did you mean 'weights'?)"));
}

TEST(EditSpec, EveryMistakeIsReportedAtOnce) {
  const std::string text = R"(takes:
  A: {occupancy: A/occ, gaze: A/truth.json}
baseline: {yaw_deg: north}
key_segments:
  - name: one
    type: hug
    frames_A: [9, 0]
    frames_B: [0, 9]
  - name: one
    type: contact
    frames_A: [20, 29]
    frames_B: [20, 29]
    interest_A: {parts: []}
)";
  const std::string errors = Errors(text);
  EXPECT_EQ(ErrorCount(errors), 6) << errors;
  EXPECT_THAT(errors, HasSubstr("'takes.B'"));
  EXPECT_THAT(errors, HasSubstr("'baseline.yaw_deg' must be a number"));
  EXPECT_THAT(errors, HasSubstr("unknown interaction type 'hug'"));
  EXPECT_THAT(errors, HasSubstr("[9, 0]: the first frame is after the last"));
  EXPECT_THAT(errors, HasSubstr("the name 'one' is already used"));
  EXPECT_THAT(errors, HasSubstr("interest_A.parts' is empty"));
}

TEST(EditSpec, ASyntaxErrorHasItsLine) {
  EXPECT_THAT(Errors("takes: {A: [\n"), HasSubstr("spec.yaml:"));
}

TEST(EditSpec, ReadEditSpecResolvesPathsAgainstTheSpecsDirectory) {
  const fs::path dir = fs::temp_directory_path() / ("spec-test-read-" + std::to_string(getpid()));
  fs::create_directories(dir / "sub");
  const fs::path path = dir / "sub" / "edit.yaml";
  std::ofstream(path) << OneSegment(
      "    type: contact\n    frames_A: [0, 9]\n    frames_B: "
      "[0, 9]\n");
  const Result<EditSpec> spec = ReadEditSpec(path.string());
  ASSERT_TRUE(spec.ok()) << spec.status().message();
  EXPECT_EQ(spec->source, path.string());
  EXPECT_EQ(spec->take_a.occupancy_dir, (dir / "sub" / "A/truth/occupancy/A").string());
  EXPECT_THAT(ReadEditSpec((dir / "missing.yaml").string()).status().message(),
              HasSubstr("cannot open edit spec"));
  fs::remove_all(dir);
}

// truth.json's "part_labels": every part but kNone, by sim::BodyPartName.
std::map<std::string, std::uint8_t> SimPartLabels() {
  std::map<std::string, std::uint8_t> labels;
  for (int p = 1; p < sim::kBodyPartCount; ++p) {
    labels[std::string(sim::BodyPartName(static_cast<sim::BodyPart>(p)))] =
        static_cast<std::uint8_t>(p);
  }
  return labels;
}

TEST(EditSpec, InterestNamesResolveAgainstThePartLabels) {
  const auto labels = SimPartLabels();
  InterestByName names;
  EXPECT_TRUE(ResolveInterestByName(names, labels)->part_labels.empty());  // the body
  names.parts = {"right_hand", "sword"};
  EXPECT_EQ(ResolveInterestByName(names, labels)->part_labels,
            (std::set<std::uint8_t>{static_cast<std::uint8_t>(sim::BodyPart::kRightHand),
                                    static_cast<std::uint8_t>(sim::BodyPart::kSword)}));
  names.parts = {"right_paw"};
  EXPECT_THAT(ResolveInterestByName(names, labels).status().message(),
              AllOf(HasSubstr("unknown part 'right_paw'"), HasSubstr("right_hand")));
  names.parts.clear();
  names.parts_except = {"head"};
  const auto rest = ResolveInterestByName(names, labels);
  EXPECT_EQ(rest->part_labels.size(), labels.size() - 1);
  EXPECT_FALSE(rest->part_labels.contains(static_cast<std::uint8_t>(sim::BodyPart::kHead)));
}

// The simulator's spec of every scenario's separately planned takes (seed 1) reads back with
// the truth's key segments, at the take frames truth.json gives, with the arm rule of the
// editor's tests (tests/edit/sim_segments.h).
TEST(SimEditSpec, EveryScenariosSpecReadsBackAtTheTruthsFramesAndParts) {
  const fs::path root = fs::temp_directory_path() / ("spec-test-sim-" + std::to_string(getpid()));
  const auto labels = SimPartLabels();
  int scenarios = 0;
  for (const sim::Scenario& scenario : sim::AllScenarios()) {
    if (scenario.kind != sim::SceneKind::kInteraction) continue;
    ++scenarios;
    SCOPED_TRACE(scenario.name);
    sim::SimOptions options;
    options.scenario = scenario.name;
    options.actors = sim::ActorsMode::kSeparate;
    options.seed = 1;
    const std::vector<sim::TakePlan> plans = sim::PlanTakes(scenario, options);
    const fs::path dir = root / scenario.name;
    fs::create_directories(dir);
    const Result<std::string> written = sim::WriteEditSpec(scenario, plans, dir.string());
    ASSERT_TRUE(written.ok()) << written.status().message();
    EXPECT_EQ(*written, (dir / "edit.yaml").string());
    const Result<EditSpec> spec = ReadEditSpec(*written);
    ASSERT_TRUE(spec.ok()) << spec.status().message();

    EXPECT_EQ(spec->take_a.occupancy_dir, (dir / "A/truth/occupancy/A").string());
    EXPECT_EQ(spec->take_a.gaze_path, (dir / "A/truth/truth.json").string());
    EXPECT_EQ(spec->take_a.meshes_dir, (dir / "A/truth/meshes/A").string());
    EXPECT_EQ(spec->take_a.actor, "A");
    EXPECT_EQ(spec->take_b.occupancy_dir, (dir / "B/truth/occupancy/B").string());
    EXPECT_EQ(spec->take_b.gaze_path, (dir / "B/truth/truth.json").string());
    EXPECT_EQ(spec->take_b.meshes_dir, (dir / "B/truth/meshes/B").string());
    EXPECT_EQ(spec->take_b.actor, "B");
    EXPECT_TRUE(spec->baseline_b.IsIdentity());

    ASSERT_EQ(spec->key_segments.size(), scenario.key_segments.size());
    for (std::size_t i = 0; i < scenario.key_segments.size(); ++i) {
      const sim::KeySegment& truth = scenario.key_segments[i];
      const KeySegmentEdit& k = spec->key_segments[i];
      SCOPED_TRACE(k.name);
      const InteractionRoles roles = ParseInteraction(truth.type).value();
      EXPECT_EQ(k.constraints.type, roles.type);
      EXPECT_EQ(k.constraints.b_first, roles.b_first);
      for (int actor = 0; actor < 2; ++actor) {
        const sim::CaptureOffset& o = plans[actor].offsets[actor];
        auto take_frame = [&](int f) {
          return static_cast<int>(std::lround(o.TakeTime(f / scenario.fps) * scenario.fps));
        };
        const TakeFrames& frames = actor == 0 ? k.frames_a : k.frames_b;
        EXPECT_EQ(frames.first, take_frame(truth.start_frame));
        EXPECT_EQ(frames.last, take_frame(truth.end_frame));
        EXPECT_LT(frames.last, plans[actor].frame_count);
        const int contact = actor == 0 ? k.contact_frame_a : k.contact_frame_b;
        EXPECT_EQ(contact, truth.contact_frame < 0 ? -1 : take_frame(truth.contact_frame));
      }
      const auto head = ResolveInterestByName(k.visible_a, labels);
      ASSERT_TRUE(head.ok()) << head.status().message();
      EXPECT_EQ(head->part_labels,
                (std::set<std::uint8_t>{static_cast<std::uint8_t>(sim::BodyPart::kHead)}));
      EXPECT_EQ(k.constraints.cone_aperture_deg, 20);
      const auto part_a = ResolveInterestByName(k.interest_a, labels);
      const auto part_b = ResolveInterestByName(k.interest_b, labels);
      ASSERT_TRUE(part_a.ok()) << part_a.status().message();
      ASSERT_TRUE(part_b.ok()) << part_b.status().message();
      EXPECT_EQ(part_a->part_labels,
                (std::set<std::uint8_t>{static_cast<std::uint8_t>(truth.part_a)}));
      EXPECT_EQ(part_b->part_labels,
                (std::set<std::uint8_t>{static_cast<std::uint8_t>(truth.part_b)}));
      ASSERT_EQ(k.never_touch.size(), 1u);
      const auto rest_a = ResolveInterestByName(k.never_touch[0].first, labels);
      const auto rest_b = ResolveInterestByName(k.never_touch[0].second, labels);
      ASSERT_TRUE(rest_a.ok() && rest_b.ok());
      EXPECT_EQ(rest_a->part_labels, testing::AllBut(testing::ArmOf(truth.part_a)));
      EXPECT_EQ(rest_b->part_labels, testing::AllBut(testing::ArmOf(truth.part_b)));
      EXPECT_TRUE(k.constraints.mutual_visibility);
      const bool contact = truth.type == "0&0a" || truth.type == "0&0b";
      EXPECT_EQ(k.constraints.tolerances.pairs,
                contact ? ContactPairs::kSpatial : ContactPairs::kSimultaneous);
      EXPECT_EQ(k.constraints.tolerances.same_time_frames, contact ? 1 : 5);
      EXPECT_EQ(k.constraints.tolerances.contact_voxels, 1);
      // ±0.6 rad in 0.04 rad, 0.4..1.6 m in 4 cm: 31 samples on each axis.
      EXPECT_NEAR(k.search.theta_a_rad.min, -0.6, 1e-12);
      EXPECT_NEAR(k.search.theta_a_rad.max, 0.6, 1e-12);
      EXPECT_NEAR(k.search.theta_b_rad.step, 0.04, 1e-12);
      EXPECT_EQ(k.search.distance_m.Count(), 31);
      EXPECT_EQ(k.search.theta_a_rad.Count(), 31);
      EXPECT_EQ(k.search.theta_b_rad.Count(), 31);
      EXPECT_EQ(k.search.levels, 3);
    }
  }
  EXPECT_EQ(scenarios, 4);
  fs::remove_all(root);
}

TEST(SimEditSpec, AnInitialPlacementBecomesTheBaseline) {
  const sim::Scenario& scenario = *sim::FindScenario("handshake");
  sim::SimOptions options;
  options.actors = sim::ActorsMode::kSeparate;
  const std::vector<sim::TakePlan> plans = sim::PlanTakes(scenario, options);
  sim::EditSpecBaseline baseline;
  baseline.yaw_deg = 37.5;
  baseline.translation_m = Eigen::Vector2d(0.1, -1.0 / 3);
  const Result<std::string> text = sim::EditSpecYaml(scenario, plans, baseline);
  ASSERT_TRUE(text.ok()) << text.status().message();
  const Result<EditSpec> spec = ParseEditSpec(*text, "edit.yaml", "");
  ASSERT_TRUE(spec.ok()) << spec.status().message();
  EXPECT_NEAR(spec->baseline_b.yaw_rad, 37.5 * kRad, 1e-15);
  EXPECT_EQ(spec->baseline_b.translation_m, baseline.translation_m);  // every digit
  EXPECT_TRUE(spec->baseline_b.pivot_on_floor.isZero());
  EXPECT_EQ(spec->take_a.occupancy_dir, "A/truth/occupancy/A");  // no base directory
}

TEST(SimEditSpec, ATakeCutBeforeAKeySegmentGetsNoSpec) {
  const sim::Scenario& scenario = *sim::FindScenario("handshake");
  sim::SimOptions options;
  options.actors = sim::ActorsMode::kSeparate;
  options.frames = 50;
  EXPECT_THAT(sim::EditSpecYaml(scenario, sim::PlanTakes(scenario, options)).status().message(),
              AllOf(HasSubstr("key segment 1 of 'handshake' lies at frames ["),
                    HasSubstr("which has 50 frames: render the whole scenario")));
}

TEST(SimEditSpec, OnlySeparateTakesOfAnInteractionGetASpec) {
  const sim::Scenario& scenario = *sim::FindScenario("handshake");
  sim::SimOptions options;  // both actors in one take
  EXPECT_THAT(sim::EditSpecYaml(scenario, sim::PlanTakes(scenario, options)).status().message(),
              HasSubstr("--actors separate"));
}

}  // namespace
}  // namespace ensemble::edit
