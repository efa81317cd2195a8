// `ensemble gaze` as a user runs it: a tiny simulated take (3 frames of handshake, the 16-camera
// UXGA ring: the face detector needs faces of ~25 px and 3 cameras) in, gaze.json out; and the
// exit codes of bad input. The estimator takes seconds per frame: keep the takes tiny.
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/integration/run_cli.h"

namespace ensemble {
namespace {

namespace fs = std::filesystem;
using ::testing::AnyOf;
using ::testing::HasSubstr;
using ::testing::StartsWith;

using testing::CliRun;
using testing::Ensemble;

nlohmann::json ReadJson(const fs::path& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in) << path;
  return nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
}

double Distance(const nlohmann::json& a, const nlohmann::json& b) {
  double s = 0;
  for (int i = 0; i < 3; ++i) s += std::pow(a[i].get<double>() - b[i].get<double>(), 2);
  return std::sqrt(s);
}

double Norm(const nlohmann::json& a) {
  double s = 0;
  for (int i = 0; i < 3; ++i) s += std::pow(a[i].get<double>(), 2);
  return std::sqrt(s);
}

// One take for the whole suite: rendering it takes ~15 s.
class GazeCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("ensemble-gaze-cli-" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    const CliRun render = Ensemble("sim render --scenario handshake --frames 3 --out " + Take());
    render_ok_ = render.exit_code == 0;
    if (!render_ok_) render_output_ = render.output;
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  void SetUp() override { ASSERT_TRUE(render_ok_) << render_output_; }

  static std::string Take() { return (dir_ / "take").string(); }
  static std::string Path(const std::string& name) { return (dir_ / name).string(); }

  static fs::path dir_;
  static bool render_ok_;
  static std::string render_output_;
};

fs::path GazeCli::dir_;
bool GazeCli::render_ok_ = false;
std::string GazeCli::render_output_;

TEST_F(GazeCli, WritesEveryActorsGazeForEveryFrame) {
  // --step 2: frame 1 is only a straight-ahead frame (observed for the calibration), listed as
  // not processed; one run, as the estimator takes ~4-11 s per frame.
  const CliRun run = Ensemble("gaze --take " + Take() + " --out " + Path("gaze") +
                              " --straight-ahead 0-2 --step 2");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_THAT(run.output, HasSubstr("gaze: 3 frames processed"));
  EXPECT_FALSE(fs::exists(Path("gaze/gaze.json.tmp")));
  const nlohmann::json gaze = ReadJson(Path("gaze/gaze.json"));
  const nlohmann::json truth = ReadJson(Take() + "/truth/truth.json");
  ASSERT_TRUE(gaze.is_object());
  ASSERT_TRUE(truth.is_object());
  EXPECT_EQ(gaze.at("actors"), nlohmann::json({"A", "B"}));
  for (const char* actor : {"A", "B"}) {
    const nlohmann::json& e = gaze.at("eyeballs").at(actor);
    EXPECT_TRUE(e.at("calibrated").is_boolean());
    ASSERT_EQ(e.at("eyes").size(), 2u);
    EXPECT_GT(e.at("eyes")[0].at("radius_m").get<double>(), 0);
    // How the irises were found: as discs the skin partly hides, or dark blobs and why.
    const std::string iris_fit = e.at("iris_fit").get<std::string>();
    if (!iris_fit.empty()) {
      EXPECT_THAT(iris_fit, AnyOf(StartsWith("clipped disc"), StartsWith("dark blob (")));
    }
    // Three straight-ahead frames rarely give 3 usable observations per eye: then the typical
    // eyeball stands in, with a warning.
    if (!e.at("calibrated").get<bool>()) {
      EXPECT_THAT(run.output,
                  HasSubstr(std::string("actor ") + actor + "'s eyeballs could not be calibrated"));
    }
  }
  EXPECT_TRUE(gaze.at("timing_ms").at("face_area").is_number());
  EXPECT_EQ(gaze.at("options").at("straight_ahead"), nlohmann::json({0, 2}));

  const nlohmann::json& frames = gaze.at("frames");
  ASSERT_EQ(frames.size(), 3u);
  int confident = 0;
  for (int f = 0; f < 3; ++f) {
    EXPECT_EQ(frames[f].at("frame"), f);
    const nlohmann::json& actors = frames[f].at("actors");
    ASSERT_EQ(actors.size(), 2u) << "frame " << f;
    for (const nlohmann::json& a : actors) {
      const std::string name = a.at("actor");
      SCOPED_TRACE("frame " + std::to_string(f) + " actor " + name);
      const double c = a.at("confidence").get<double>();
      EXPECT_GE(c, 0);
      EXPECT_LE(c, 1);
      EXPECT_TRUE(a.at("failure").is_string());
      if (f == 1) {
        EXPECT_EQ(c, 0);
        EXPECT_EQ(a.at("failure"), "not processed");
        continue;
      }
      if (!(c > 0)) {
        EXPECT_FALSE(a.at("failure").get<std::string>().empty());
        continue;
      }
      ++confident;
      const nlohmann::json* t = nullptr;
      for (const nlohmann::json& ta : truth.at("frames")[f].at("actors")) {
        if (ta.at("actor") == name) t = &ta;
      }
      ASSERT_NE(t, nullptr);
      for (int e = 0; e < 2; ++e) {
        EXPECT_NEAR(Norm(a.at("gaze")[e]), 1.0, 1e-6);
        EXPECT_LT(Distance(a.at("eye_centres")[e], t->at("eye_centres")[e]), 0.2)
            << a.at("eye_centres")[e] << " vs " << t->at("eye_centres")[e];
      }
      EXPECT_NEAR(Norm(a.at("mean_gaze")), 1.0, 1e-6);
    }
  }
  // Not required: with the eyeballs uncalibrated, the typical eyeball (s = 0: the iris at the
  // dark-blob anchors' height, z = 0 of the face frame, ~30 mm below the simulator's eyes) finds
  // no gaze, so this is often 0.
  RecordProperty("confident_actor_frames", confident);
}

TEST_F(GazeCli, BadInputExitCodes) {
  const CliRun missing = Ensemble("gaze --take " + Path("no-such-take") + " --out " + Path("x"));
  EXPECT_EQ(missing.exit_code, 1) << missing.output;
  EXPECT_THAT(missing.output, HasSubstr("no-such-take"));

  const CliRun step = Ensemble("gaze --take " + Take() + " --step 0 --out " + Path("x"));
  EXPECT_EQ(step.exit_code, 2) << step.output;
  EXPECT_THAT(step.output, HasSubstr("--step"));

  const CliRun range = Ensemble("gaze --take " + Take() + " --straight-ahead 5 --out " + Path("x"));
  EXPECT_EQ(range.exit_code, 2) << range.output;
  EXPECT_THAT(range.output, HasSubstr("--straight-ahead"));

  fs::create_directories(Path("empty-recon"));
  const CliRun recon =
      Ensemble("gaze --take " + Take() + " --recon " + Path("empty-recon") + " --out " + Path("x"));
  EXPECT_EQ(recon.exit_code, 1) << recon.output;
  EXPECT_THAT(recon.output, HasSubstr("meshes"));
  EXPECT_FALSE(fs::exists(Path("x/gaze.json")));
}

}  // namespace
}  // namespace ensemble
