// The editor end to end on the simulator's four scenarios, each actor rendered alone in a take
// of its own (random spatial and temporal offsets), with the edit spec the simulator writes.
#include "edit/editor.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/edit/sim_takes.h"

namespace ensemble::edit {
namespace {

namespace fs = std::filesystem;
using namespace ensemble::edit::testing;

// The rendered takes go when the program ends.
class RemoveTakes : public ::testing::Environment {
 public:
  void TearDown() override { RemoveRenderedTakes(); }
};
const auto* const kRemoveTakes = ::testing::AddGlobalTestEnvironment(new RemoveTakes);

class EditScenario : public ::testing::TestWithParam<std::string> {};

// Every scenario and seed: the truth satisfies every constraint; from baselines 0.3 m off in four
// directions and 20° off, every key segment's constraints hold in the output, the chosen
// placement comes within two finest steps of the truth on every axis and the dynamics are kept
// (within the paper's Table 4 figures); baselines 0.3 m or 20° off violate some constraint.
// bench/edit/edit_bench --baselines measures the choice from eight such baselines.
TEST_P(EditScenario, ConstraintsHoldAndDynamicsAreKept) {
  const std::string scenario = GetParam();
  for (std::uint32_t seed : {1u, 2u, 3u}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const Takes& takes = Rendered(scenario, seed);
    EditOptions baseline_only;
    baseline_only.baseline_only = true;
    const EditSpec at_truth = SpecAt(scenario, takes, takes.b_true);
    const auto truth = RunEdit(at_truth, baseline_only);
    ASSERT_TRUE(truth.ok()) << truth.status().ToString();
    for (const KeySegmentOutcome& k : truth->key_segments) {
      EXPECT_TRUE(k.baseline_satisfied)
          << k.name << " at the truth " << Text(k.baseline) << ": " << k.baseline_failed;
    }
    for (int b = 0; b < 4; ++b) {
      const double direction_rad = 0.7 + b * std::numbers::pi / 2, yaw_deg = b % 2 ? -20.0 : 20.0;
      SCOPED_TRACE("baseline 0.3 m towards " + std::to_string(direction_rad) + " rad, " +
                   std::to_string(yaw_deg) + "°");
      const auto edited =
          RunEdit(SpecAt(scenario, takes, Off(takes, at_truth, 0.3, yaw_deg, direction_rad)));
      ASSERT_TRUE(edited.ok()) << edited.status().ToString();
      for (const KeySegmentOutcome& e : edited->key_segments)
        EXPECT_TRUE(e.constraints_satisfied) << e.name << ": " << e.failed;
      for (const DynamicsMetrics* m : {&edited->metrics_a, &edited->metrics_b}) {
        EXPECT_LT(std::abs(m->avg_dotv), 2.0) << "mm/frame";
        EXPECT_LT(m->avg_dorv, 0.25) << "deg/frame";
      }
      for (std::size_t k = 0; k < edited->key_segments.size(); ++k) {
        // The misfits (gaze, contact moment, grip) decide, not the baseline.
        const RelativePlacement& got = edited->key_segments[k].chosen;
        const RelativePlacement& want = truth->key_segments[k].baseline;
        EXPECT_LE(StepsFrom(got, want, at_truth.key_segments[k].search), 2.0)
            << edited->key_segments[k].name << " chose " << Text(got) << ", truth " << Text(want);
      }
    }
    for (const auto& [shift_m, yaw_deg] : {std::pair{0.3, 0.0}, std::pair{0.0, 20.0}}) {
      const auto off =
          RunEdit(SpecAt(scenario, takes, Off(takes, at_truth, shift_m, yaw_deg)), baseline_only);
      ASSERT_TRUE(off.ok()) << off.status().ToString();
      bool violated = false;
      for (const KeySegmentOutcome& k : off->key_segments) violated |= !k.baseline_satisfied;
      EXPECT_TRUE(violated) << "a baseline " << shift_m << " m and " << yaw_deg
                            << "° off the truth satisfies every constraint";
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Scenarios, EditScenario,
                         ::testing::Values("handshake", "highfive", "chambara", "kungfu"));

TEST(Editor, WritesTransformsMetricsMeshesAndTheReport) {
  const Takes& takes = Rendered("handshake", 1);
  const EditSpec spec =
      SpecAt("handshake", takes, Off(takes, SpecAt("handshake", takes, takes.b_true), 0.2, 10));
  EditOptions options;
  options.exhaustive_too = true;
  const auto result = RunEdit(spec, options);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  const fs::path out = takes.dir / "edited";
  ASSERT_TRUE(WriteEditOutputs(spec, *result, out.string()).ok());
  std::ifstream metrics_file(out / "metrics.json");
  const nlohmann::json metrics = nlohmann::json::parse(metrics_file);
  ASSERT_EQ(metrics.at("key_segments").size(), spec.key_segments.size());
  for (const nlohmann::json& k : metrics.at("key_segments")) {
    EXPECT_TRUE(k.at("constraints_satisfied").get<bool>());
    EXPECT_GT(k.at("accepted_samples").get<int>(), 0);
    EXPECT_TRUE(k.at("exhaustive").at("same_accepted_samples").get<bool>());
    EXPECT_GT(k.at("exhaustive").at("tests_run").get<double>(), k.at("tests_run").get<double>());
  }
  for (const char* actor : {"A", "B"}) {
    for (const char* key :
         {"avg_dop_mm", "msd_dop", "avg_tv_baseline", "avg_tv_edited", "avg_dotv", "msd_dotv",
          "avg_rv_baseline", "avg_rv_edited", "avg_dorv", "msd_dorv"}) {
      EXPECT_TRUE(metrics.at("actors").at(actor).contains(key)) << actor << " " << key;
    }
  }
  const std::size_t frames = result->a.size();
  EXPECT_TRUE(fs::exists(out / "meshes" / "00000.ply"));
  char last[32];
  std::snprintf(last, sizeof last, "%05zu.ply", frames - 1);
  EXPECT_TRUE(fs::exists(out / "meshes" / last));
  EXPECT_TRUE(fs::exists(out / "frames" / "00050.png"));
  EXPECT_TRUE(fs::exists(out / "report.html"));
  std::ifstream transforms_file(out / "transforms.json");
  EXPECT_EQ(nlohmann::json::parse(transforms_file).at("frames").size(), frames);
}

// `ensemble gaze` output: frames with confidence 0 (their gaze fields meaningless) take a cone
// between their confident neighbours'; a take with no confident frame is an error.
TEST(Editor, EstimatedGazeWithoutConfidenceTakesItsNeighboursGaze) {
  const Takes& takes = Rendered("handshake", 1);
  EditSpec spec = SpecAt("handshake", takes, takes.b_true);
  std::ifstream truth_file(spec.take_b.gaze_path);
  nlohmann::json gaze = nlohmann::json::parse(truth_file);
  int dropped = 0;
  for (std::size_t f = 0; f < gaze.at("frames").size(); ++f) {
    for (nlohmann::json& actor : gaze.at("frames")[f].at("actors")) {
      const bool keep = f % 3 != 0;
      actor["confidence"] = keep ? 0.8 : 0.0;
      if (!keep) actor["gaze"] = {{0, 0, -1}, {0, 0, -1}};  // looking at the floor: no cone fits
      dropped += !keep;
    }
  }
  const fs::path estimated = takes.dir / "estimated_gaze.json";
  std::ofstream(estimated) << gaze.dump();
  spec.take_b.gaze_path = estimated.string();
  EditOptions baseline_only;
  baseline_only.baseline_only = true;
  const auto result = RunEdit(spec, baseline_only);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_EQ(result->gaze_frames_held_b, dropped);
  EXPECT_EQ(result->gaze_frames_held_a, 0);
  for (const KeySegmentOutcome& k : result->key_segments)
    EXPECT_TRUE(k.baseline_satisfied) << k.name << ": " << k.baseline_failed;

  for (nlohmann::json& frame : gaze.at("frames")) {
    for (nlohmann::json& actor : frame.at("actors")) actor["confidence"] = 0.0;
  }
  std::ofstream(estimated) << gaze.dump();
  const auto none = RunEdit(spec, baseline_only);
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.status().message().find("no frame with a gaze"), std::string::npos)
      << none.status().message();
}

TEST(Editor, BadSpecsSayWhichSegmentAndWhy) {
  const Takes& takes = Rendered("handshake", 1);
  EditSpec spec = SpecAt("handshake", takes, takes.b_true);
  {
    EditSpec bad = spec;
    bad.key_segments[0].frames_b.last = 100000;
    const auto r = RunEdit(bad);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.status().message().find(bad.key_segments[0].name), std::string::npos);
    EXPECT_NE(r.status().message().find("take B"), std::string::npos) << r.status().message();
  }
  {
    // Too far apart for any contact: infeasible, reported with what fails at the baseline.
    EditSpec bad = spec;
    bad.key_segments[0].search.distance_m = {3.0, 3.4, 0.1};
    const auto r = RunEdit(bad);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.status().message().find("no placement"), std::string::npos) << r.status().message();
    EXPECT_NE(r.status().message().find(bad.key_segments[0].name), std::string::npos);
  }
  {
    EditSpec bad = spec;
    bad.key_segments[0].interest_a.parts = {"tail"};
    const auto r = RunEdit(bad);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.status().message().find("'tail'"), std::string::npos) << r.status().message();
  }
  {
    EditSpec bad = spec;
    bad.take_b.occupancy_dir = (takes.dir / "nowhere").string();
    const auto r = RunEdit(bad);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.status().message().find("nowhere"), std::string::npos) << r.status().message();
  }
}

}  // namespace
}  // namespace ensemble::edit
