// The `ensemble` binary as a user runs it: help, version, config errors and the demo.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/integration/run_cli.h"

#include "core/calibration_io.h"
#include "core/studio_config.h"

namespace ensemble {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

using testing::CliRun;
using testing::Ensemble;

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("ensemble-cli-" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  void MakeSmallSimStudio();
  pid_t SpawnSmallCapture();
  std::filesystem::path dir_;
};

TEST_F(Cli, HelpListsTheSubcommands) {
  const CliRun run = Ensemble("--help");
  EXPECT_EQ(run.exit_code, 0);
  for (const char* command : {"config", "demo", "sim", "take"})
    EXPECT_THAT(run.output, HasSubstr(command));
  EXPECT_THAT(Ensemble("sim render --help").output, HasSubstr("--actors"));
  EXPECT_THAT(Ensemble("sim list").output, HasSubstr("chambara"));
  EXPECT_THAT(Ensemble("demo --help").output, HasSubstr("--out"));
  EXPECT_THAT(Ensemble("config check --help").output, HasSubstr("--config"));
}

TEST_F(Cli, VersionAndUsageErrors) {
  const CliRun version = Ensemble("--version");
  EXPECT_EQ(version.exit_code, 0);
  EXPECT_THAT(version.output, HasSubstr("ensemble 0."));
  const CliRun unknown = Ensemble("capturee");
  EXPECT_EQ(unknown.exit_code, 2);
  EXPECT_THAT(unknown.output, HasSubstr("unknown command 'capturee'"));
  EXPECT_EQ(Ensemble("").exit_code, 2);
  EXPECT_EQ(Ensemble("demo --cameras 0").exit_code, 2);
}

TEST_F(Cli, ConfigWithAnUnknownKeyIsRefusedNamingFileLineAndKey) {
  ASSERT_EQ(Ensemble("config default --cameras 3 > " + Path("studio.yaml")).exit_code, 0);
  EXPECT_EQ(Ensemble("config check " + Path("studio.yaml")).exit_code, 0);
  std::string text;
  {
    std::ifstream in(Path("studio.yaml"));
    text.assign(std::istreambuf_iterator<char>(in), {});
  }
  const auto pos = text.find("trigger:");
  ASSERT_NE(pos, std::string::npos);
  text.replace(pos, 8, "triger:");
  std::ofstream(Path("bad.yaml")) << text;
  for (const std::string& command : std::vector<std::string>{
           "config check --config ", "demo --out " + Path("out") + " --config "}) {
    const CliRun run = Ensemble(command + Path("bad.yaml"));
    EXPECT_EQ(run.exit_code, 2) << command;
    EXPECT_THAT(run.output, HasSubstr(Path("bad.yaml") + ":5:3: unknown key 'studio.triger'"));
    EXPECT_THAT(run.output, HasSubstr("did you mean 'trigger'?"));
  }
}

TEST_F(Cli, DemoRunsEveryStageAndWritesReadableOutputs) {
  // Every 6th frame of the board's path (45 poses); the sanitizers would take most of the
  // suite's time rendering it, so there the demo uses the true calibration.
#if defined(__SANITIZE_ADDRESS__)
  const std::string calibration = "--no-calibrate";
#else
  const std::string calibration = "--calib-frame-step 6";
#endif
  const CliRun run =
      Ensemble("demo --cameras 4 --frames 3 " + calibration + " --out " + Path("demo"));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_THAT(run.output, HasSubstr("all stages passed"));
  EXPECT_THAT(run.output, Not(HasSubstr("ensemble demo:")));  // the prefix of every failure
  // Four cameras are too few for the face votes: the editor is told to use the true gaze.
  EXPECT_THAT(run.output, HasSubstr("this studio has 4; the edit stage uses the simulator's true"));
  const auto config = LoadStudioConfig(Path("demo/studio.yaml"));
  ASSERT_TRUE(config.ok()) << config.status().ToString();
  EXPECT_EQ(config->cameras.size(), 4u);
  for (const char* take : {"A", "B"}) {
    const std::string dir = Path("demo/takes/handshake/") + take;
    const auto calib = ReadCalibration(dir + "/calibration.yaml");
    ASSERT_TRUE(calib.ok()) << calib.status().ToString();
    EXPECT_EQ(calib->cameras.size(), 4u);
    EXPECT_EQ(Ensemble("take verify " + dir).exit_code, 0);
    const CliRun info = Ensemble("take info --json " + dir);
    EXPECT_EQ(info.exit_code, 0);
    EXPECT_THAT(info.output, HasSubstr("\"frame_sets\""));
  }
  EXPECT_TRUE(std::filesystem::exists(Path("demo/demo.json")));
  EXPECT_TRUE(std::filesystem::exists(Path("demo/reconstruction/A/meshes/00000.glb")));
  EXPECT_TRUE(std::filesystem::exists(Path("demo/reconstruction/A/occupancy/00002.occ")));
  EXPECT_TRUE(std::filesystem::exists(Path("demo/takes/captured/results/reconstruction.json")));
}

TEST_F(Cli, DemoEstimatesEachActorsGazeAndTheEditorUsesIt) {
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "16 UXGA views per gaze frame: a minute here, far longer under the sanitizers";
#endif
  // A full ring (the face votes need it), one frame per capture take, every 25th frame of the
  // performance for the gaze.
  const CliRun run = Ensemble(
      "demo --frames 1 --no-calibrate --no-reconstruct "
      "--gaze-frame-step 25 --out " +
      Path("demo-gaze"));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_THAT(run.output, HasSubstr("gazing cones from the gaze stage's"));
  std::ifstream summary_file(Path("demo-gaze/demo.json"));
  const nlohmann::json summary = nlohmann::json::parse(summary_file);
  const nlohmann::json& actors = summary.at("gaze").at("actors");
  ASSERT_EQ(actors.size(), 2u);
  for (const nlohmann::json& a : actors) {
    EXPECT_EQ(a.at("with_gaze"), a.at("frames")) << a.dump();
    EXPECT_LT(a.at("mean_gaze_error_median_deg").get<double>(), 10) << a.dump();
  }
  for (const char* take : {"A", "B"}) {
    const std::string gaze = Path("demo-gaze/takes/handshake-whole/") + take + "/gaze/gaze.json";
    EXPECT_TRUE(std::filesystem::exists(gaze)) << gaze;
  }
  // The frames between the gaze's every 25th were filled from their neighbours.
  const auto filled = summary.at("edit").at("gaze_frames_filled");
  EXPECT_GT(filled.at(0).get<int>(), 200);
  EXPECT_GT(filled.at(1).get<int>(), 200);
}

}  // namespace
}  // namespace ensemble

namespace ensemble {
namespace {

TEST_F(Cli, SimRenderWritesATakeThatTheTakeToolsRead) {
  const std::string dir = Path("take");
  const CliRun render = Ensemble(
      "sim render --scenario kungfu --frames 2 --cameras 2 --width 320 --height 240 --out " + dir);
  ASSERT_EQ(render.exit_code, 0) << render.output;
  const CliRun info = Ensemble("take info " + dir);
  EXPECT_THAT(info.output, HasSubstr("frame sets: 2 complete, 0 incomplete"));
  EXPECT_EQ(
      Ensemble("take export " + dir + " --camera 1 --frame 1 --out " + Path("f.png")).exit_code, 0);
  EXPECT_TRUE(std::filesystem::exists(Path("f.png")));
  EXPECT_EQ(
      Ensemble("take export " + dir + " --camera 1 --frame 9 --out " + Path("g.png")).exit_code, 2);
  // Rendering over an existing take is refused; bad arguments are usage errors.
  EXPECT_EQ(Ensemble("sim render --frames 1 --cameras 1 --out " + dir).exit_code, 2);
  const CliRun bad = Ensemble("sim render --scenario tango --out " + Path("x"));
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_THAT(bad.output, HasSubstr("unknown scenario 'tango'"));
  EXPECT_EQ(Ensemble("sim render --actors C --out " + Path("y")).exit_code, 2);
}

}  // namespace
}  // namespace ensemble

namespace ensemble {
namespace {

// `ensemble capture` of the small studio for a minute into `rec`, as a child process.
pid_t Cli::SpawnSmallCapture() {
  const pid_t pid = ::fork();
  if (pid == 0) {
    if (std::FILE* null = std::fopen("/dev/null", "w")) ::dup2(::fileno(null), STDERR_FILENO);
    ::execl(ENSEMBLE_BIN, ENSEMBLE_BIN, "capture", "--config", Path("small.yaml").c_str(),
            "--duration", "60", "--sim-take", Path("src").c_str(), "--record", Path("rec").c_str(),
            static_cast<char*>(nullptr));
    ::_exit(127);
  }
  return pid;
}

// A rendered take `src` of 3 small cameras and `small.yaml`, a default config for them.
void Cli::MakeSmallSimStudio() {
  ASSERT_EQ(
      Ensemble("sim render --scenario highfive --frames 3 --cameras 3 --width 320 --height 240 "
               "--no-truth-frames --out " +
               Path("src"))
          .exit_code,
      0);
  std::string config;
  ASSERT_EQ(Ensemble("config default --cameras 3 > " + Path("studio.yaml")).exit_code, 0);
  {
    std::ifstream in(Path("studio.yaml"));
    config.assign(std::istreambuf_iterator<char>(in), {});
  }
  // A set may wait 1 s for its last frame: CI runs tests in parallel, under ASan too (latency is
  // bench/'s).
  // Health goes to this test's own socket.
  for (auto [from, to] : {std::pair<std::string, std::string>{"width: 1600", "width: 320"},
                          {"height: 1200", "height: 240"},
                          {"assembly_deadline_ms: 40", "assembly_deadline_ms: 1000"},
                          {"ipc:///tmp/ensemble-health.ipc", "ipc://" + Path("health.ipc")}}) {
    for (auto pos = config.find(from); pos != std::string::npos; pos = config.find(from))
      config.replace(pos, from.size(), to);
  }
  std::ofstream(Path("small.yaml")) << config;
}

TEST_F(Cli, CaptureRecordsSimulatedCamerasIntoACompleteTake) {
  ASSERT_NO_FATAL_FAILURE(MakeSmallSimStudio());
  const CliRun run =
      Ensemble("capture --config " + Path("small.yaml") + " --duration 1.5 --sim-take " +
               Path("src") + " --record " + Path("rec"));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_THAT(run.output, HasSubstr(" 0 incomplete"));
  EXPECT_EQ(Ensemble("take verify " + Path("rec")).exit_code, 0);
  EXPECT_THAT(Ensemble("take info " + Path("rec")).output, HasSubstr(", 0 incomplete"));
  // Without a take to play, a sim camera says what to do.
  const CliRun no_take = Ensemble("capture --config " + Path("small.yaml") + " --duration 1");
  EXPECT_EQ(no_take.exit_code, 2);
  EXPECT_THAT(no_take.output, HasSubstr("--sim-take"));
}

TEST_F(Cli, CtrlCStopsACaptureCleanlyAndFinalizesTheTake) {
  ASSERT_NO_FATAL_FAILURE(MakeSmallSimStudio());
  const pid_t pid = SpawnSmallCapture();
  ASSERT_GT(pid, 0);
  std::this_thread::sleep_for(std::chrono::seconds(3));
  ASSERT_EQ(::kill(pid, SIGINT), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  EXPECT_EQ(Ensemble("take verify " + Path("rec")).exit_code, 0);
  const CliRun info = Ensemble("take info --json " + Path("rec"));
  ASSERT_EQ(info.exit_code, 0) << info.output;
  const auto json = nlohmann::json::parse(info.output);
  EXPECT_GE(json.at("frame_count").get<int>(), 25);
  EXPECT_EQ(json.at("frame_sets").at("incomplete").get<int>(), 0);
  EXPECT_TRUE(
      nlohmann::json::parse(std::ifstream(Path("rec/take.json"))).at("finalized").get<bool>());
}

TEST_F(Cli, ARecorderKilledMidTakeLeavesEveryFullyWrittenFrameToRecover) {
  ASSERT_NO_FATAL_FAILURE(MakeSmallSimStudio());
  const pid_t pid = SpawnSmallCapture();
  ASSERT_GT(pid, 0);
  // Status from the running daemon, then the kill while frames are being written.
  const CliRun status = Ensemble("status --timeout 10 --endpoint ipc://" + Path("health.ipc"));
  EXPECT_EQ(status.exit_code, 0) << status.output;
  EXPECT_THAT(status.output, HasSubstr("cam2    ok"));
  std::this_thread::sleep_for(std::chrono::seconds(2));
  ASSERT_EQ(::kill(pid, SIGKILL), 0);
  ASSERT_EQ(::waitpid(pid, nullptr, 0), pid);

  // Every record wholly on disk before the kill: header and pixels.
  const std::uintmax_t record_bytes = 84 + 320 * 240;
  std::vector<std::uintmax_t> complete_records;
  for (int c = 0; c < 3; ++c) {
    const auto size =
        std::filesystem::file_size(Path("rec/cameras/cam" + std::to_string(c) + ".frames"));
    complete_records.push_back(size / record_bytes);
    EXPECT_GE(size / record_bytes, 25u) << "cam" << c << " recorded too little to test";
  }
  const CliRun recover = Ensemble("take recover " + Path("rec"));
  ASSERT_EQ(recover.exit_code, 0) << recover.output;
  EXPECT_EQ(Ensemble("take verify " + Path("rec")).exit_code, 0);
  const CliRun info = Ensemble("take info --json " + Path("rec"));
  ASSERT_EQ(info.exit_code, 0) << info.output;
  const auto json = nlohmann::json::parse(info.output);
  for (int c = 0; c < 3; ++c) {
    const auto& camera = json.at("cameras").at(c);
    EXPECT_EQ(camera.at("frames").get<std::uintmax_t>() + camera.at("missing").size(),
              json.at("frame_count").get<std::uintmax_t>());
    EXPECT_EQ(camera.at("frames").get<std::uintmax_t>(), complete_records[c]) << "cam" << c;
  }
}

}  // namespace
}  // namespace ensemble
