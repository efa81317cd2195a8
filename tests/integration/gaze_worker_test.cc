// `ensemble reconstruct worker --job gaze` as it runs live: the worker process on the ZeroMQ
// fabric, calibrated (or not) from a recorded take, a dispatcher in this process submitting frame
// sets of a rendered simulated take (handshake: actors A and B, the 16-camera UXGA ring), and the
// "gaze/json" results checked against the simulator's truth. A frame set with nothing to see (one
// camera only, the empty studio) must fail or give confidence 0, never a made-up gaze. The
// estimator takes seconds per frame on a small machine: the takes are a few frames.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "core/take.h"
#include "reconstruct/dispatch.h"
#include "tests/integration/run_cli.h"

namespace ensemble {
namespace {

namespace fs = std::filesystem;
using reconstruct::FrameSetJob;
using testing::CliRun;
using testing::Ensemble;
using ::testing::HasSubstr;

constexpr double kPi = 3.14159265358979323846;
constexpr std::int64_t kTakeFrames = 3;  // 0-1 calibrate, 2 is "live"

nlohmann::json ReadJson(const fs::path& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in) << path;
  return nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
}

Eigen::Vector3d Vec(const nlohmann::json& j) {
  return Eigen::Vector3d(j[0].get<double>(), j[1].get<double>(), j[2].get<double>());
}

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double c = a.normalized().dot(b.normalized());
  return std::acos(std::clamp(c, -1.0, 1.0)) * 180 / kPi;
}

// The worker as a child process (stdout and stderr into `log`); SIGTERM on destruction.
class WorkerProcess {
 public:
  WorkerProcess(const std::string& args, const std::string& log) : log_(log) {
    const std::string command =
        "exec " + std::string(ENSEMBLE_BIN) + " reconstruct worker " + args + " >" + log + " 2>&1";
    pid_ = fork();
    if (pid_ == 0) {
      execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
  }
  ~WorkerProcess() { Stop(); }

  // SIGTERM, then the exit code (-1: killed, or never started).
  int Stop() {
    if (pid_ <= 0) return exit_code_;
    kill(pid_, SIGTERM);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return exit_code_;
  }
  // Whether the process has exited (its code in exit_code()).
  bool Exited() {
    if (pid_ <= 0) return true;
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) != pid_) return false;
    pid_ = -1;
    exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return true;
  }
  int exit_code() const { return exit_code_; }
  std::string Log() const {
    std::ifstream in(log_);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }

 private:
  std::string log_;
  pid_t pid_ = -1;
  int exit_code_ = -1;
};

class GazeWorker : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("ensemble-gaze-worker-" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    const auto t0 = std::chrono::steady_clock::now();
    const CliRun empty =
        Ensemble("sim render --scenario empty --frames 5 --no-truth-frames --out " + Empty());
    const CliRun take = Ensemble("sim render --scenario handshake --frames " +
                                 std::to_string(kTakeFrames) + " --out " + Take());
    render_ok_ = empty.exit_code == 0 && take.exit_code == 0;
    if (!render_ok_) render_output_ = empty.output + take.output;
    render_s_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  void SetUp() override {
    ASSERT_TRUE(render_ok_) << render_output_;
    RecordProperty("render_s", std::to_string(render_s_));
  }

  static std::string Take() { return (dir_ / "take").string(); }
  static std::string Empty() { return (dir_ / "empty").string(); }
  static std::string Path(const std::string& name) { return (dir_ / name).string(); }
  static std::string Endpoint(const std::string& name) { return "ipc://" + Path(name + ".ipc"); }
  // The flags every gaze worker of the test needs. The handshake starts with the actors 2.8 m
  // apart: the default volume (x in -1..1 m) misses them.
  static std::string StudioFlags() {
    return "--job gaze --calib " + Take() + "/calibration.yaml --background " + Empty() +
           " --volume=-1.8,-0.5,0,1.8,0.5,2.0 --dispatcher-timeout 30";
  }

  // Frame `frame` of `take_dir` as a job of trigger `trigger`: every camera's, or only the first
  // `max_cameras`.
  static FrameSetJob Job(const std::string& take_dir, std::int64_t frame, std::int64_t trigger,
                         std::size_t max_cameras = 1000) {
    FrameSetJob job;
    job.meta.trigger_index = TriggerIndex(trigger);
    auto reader = TakeReader::Open(take_dir);
    EXPECT_TRUE(reader.ok()) << reader.status().message();
    if (!reader.ok()) return job;
    for (const TakeCamera& camera : (*reader)->manifest().cameras) {
      if (job.frames.size() >= max_cameras) {
        job.meta.missing.push_back(camera.id);
        continue;
      }
      auto f = (*reader)->Read(camera.id, FrameIndex(frame));
      EXPECT_TRUE(f.ok()) << f.status().message();
      if (!f.ok()) continue;
      f->meta.trigger_index = TriggerIndex(trigger);
      job.frames.push_back(std::move(*f));
    }
    return job;
  }

  // Submits `jobs` to a dispatcher at `endpoint` and waits for every outcome (by trigger).
  static std::map<std::int64_t, reconstruct::JobOutcome> RunJobs(const std::string& endpoint,
                                                                 std::vector<FrameSetJob> jobs,
                                                                 WorkerProcess* worker) {
    std::mutex mutex;
    std::map<std::int64_t, reconstruct::JobOutcome> outcomes;
    reconstruct::DispatcherOptions options;
    options.endpoint = endpoint;
    options.job_timeout = std::chrono::milliseconds(0);  // seconds per frame set: never re-sent
    options.heartbeat_timeout = std::chrono::milliseconds(5000);
    options.on_outcome = [&](reconstruct::JobOutcome&& o) {
      std::lock_guard<std::mutex> lock(mutex);
      outcomes[o.trigger_index.value()] = std::move(o);
    };
    auto dispatcher = reconstruct::Dispatcher::Start(options);
    EXPECT_TRUE(dispatcher.ok()) << dispatcher.status().message();
    if (!dispatcher.ok()) return {};
    for (FrameSetJob& job : jobs) {
      const auto id = (*dispatcher)->Submit(std::move(job));
      EXPECT_TRUE(id.ok()) << id.status().message();
    }
    // Calibration, backgrounds and seconds per frame set: up to a few minutes on a small host.
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::minutes(5);
    while (!(*dispatcher)->WaitUntilIdle(std::chrono::milliseconds(500))) {
      if (worker->Exited()) {
        ADD_FAILURE() << "the worker exited (" << worker->exit_code() << "):\n" << worker->Log();
        break;
      }
      if (std::chrono::steady_clock::now() > deadline) {
        ADD_FAILURE() << "no outcome within 5 minutes:\n" << worker->Log();
        break;
      }
    }
    (*dispatcher)->Stop();
    std::lock_guard<std::mutex> lock(mutex);
    return outcomes;
  }

  static fs::path dir_;
  static bool render_ok_;
  static std::string render_output_;
  static double render_s_;
};

fs::path GazeWorker::dir_;
bool GazeWorker::render_ok_ = false;
std::string GazeWorker::render_output_;
double GazeWorker::render_s_ = 0;

// The truth's mean gaze of `actor` in frame `frame`.
Eigen::Vector3d TruthMeanGaze(const nlohmann::json& truth, std::int64_t frame,
                              const std::string& actor) {
  for (const nlohmann::json& a : truth.at("frames")[frame].at("actors")) {
    if (a.at("actor") == actor) {
      return (Vec(a.at("gaze")[0]).normalized() + Vec(a.at("gaze")[1]).normalized()).normalized();
    }
  }
  ADD_FAILURE() << "no actor " << actor << " in the truth of frame " << frame;
  return Eigen::Vector3d::Zero();
}

nlohmann::json ResultJson(const reconstruct::JobOutcome& o) {
  return nlohmann::json::parse(std::string(o.result.bytes.begin(), o.result.bytes.end()), nullptr,
                               /*allow_exceptions=*/false);
}

TEST_F(GazeWorker, CalibratedWorkerGivesEachActorsGaze) {
  const auto t0 = std::chrono::steady_clock::now();
  WorkerProcess worker(StudioFlags() + " --connect " + Endpoint("calibrated") +
                           " --gaze-calibration " + Take() + " --gaze-straight-ahead 0-1",
                       Path("calibrated.log"));
  std::vector<FrameSetJob> jobs;
  jobs.push_back(Job(Take(), 2, 2));
  jobs.push_back(Job(Take(), 2, 20, /*max_cameras=*/1));  // one camera: nothing to carve
  jobs.push_back(Job(Empty(), 0, 100));                   // the empty studio: no one
  auto outcomes = RunJobs(Endpoint("calibrated"), std::move(jobs), &worker);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(worker.Stop(), 0) << worker.Log();
  const std::string log = worker.Log();
  EXPECT_THAT(log, HasSubstr("calibrated from " + Take()));
  EXPECT_THAT(log, HasSubstr("actors A, B recognised"));
  RecordProperty("worker_s", std::to_string(seconds));

  ASSERT_EQ(outcomes.count(2), 1u) << log;
  const reconstruct::JobOutcome& live = outcomes.at(2);
  ASSERT_EQ(live.state, reconstruct::OutcomeState::kDone) << live.status.message() << "\n" << log;
  EXPECT_EQ(live.result.kind, "gaze/json");
  const nlohmann::json result = ResultJson(live);
  ASSERT_TRUE(result.is_object()) << std::string(live.result.bytes.begin(),
                                                 live.result.bytes.end());
  EXPECT_EQ(result.at("trigger_index"), 2);
  EXPECT_EQ(result.at("calibrated"), true);
  EXPECT_GE(live.result.stats.at("faces").get<int>(), 2) << live.result.stats;
  EXPECT_TRUE(live.result.stats.at("compute_ms").at("face_area").is_number());
  EXPECT_TRUE(live.result.stats.at("compute_ms").at("hull").is_number());

  const nlohmann::json truth = ReadJson(Take() + "/truth/truth.json");
  std::map<std::string, nlohmann::json> by_actor;
  for (const nlohmann::json& a : result.at("actors")) by_actor[a.at("actor")] = a;
  int with_gaze = 0, named_right = 0;
  for (const char* name : {"A", "B"}) {
    SCOPED_TRACE(std::string("actor ") + name);
    ASSERT_EQ(by_actor.count(name), 1u) << result.dump(1);
    const nlohmann::json& a = by_actor.at(name);
    // gaze.json's per-actor schema.
    for (const char* key : {"confidence", "eye_confidence", "eye_centres", "gaze", "mean_gaze",
                            "eyes_midpoint", "face_centre", "failure"}) {
      EXPECT_TRUE(a.contains(key)) << key;
    }
    const double c = a.at("confidence").get<double>();
    EXPECT_GE(c, 0);
    EXPECT_LE(c, 1);
    if (a.at("face_centre").is_null()) {
      EXPECT_EQ(c, 0);
      continue;
    }
    // The face is a real one: within 15 cm of the front of a truth head. Its gaze is judged
    // against that actor's truth, whatever it is named (the simulator's actors share one face
    // texture: the registration cannot always tell them apart; "identity" says when).
    std::string truth_actor;
    for (const nlohmann::json& ta : truth.at("frames")[2].at("actors")) {
      const Eigen::Vector3d front =
          Vec(ta.at("head_centre")) + 0.08 * Vec(ta.at("head_forward")).normalized();
      if ((Vec(a.at("face_centre")) - front).norm() < 0.15) truth_actor = ta.at("actor");
    }
    ASSERT_FALSE(truth_actor.empty()) << a.dump();
    if (truth_actor == name) ++named_right;
    if (!(c > 0)) {
      EXPECT_FALSE(a.at("failure").get<std::string>().empty());
      continue;
    }
    ++with_gaze;
    const double error_deg = AngleDeg(Vec(a.at("mean_gaze")), TruthMeanGaze(truth, 2, truth_actor));
    RecordProperty(std::string("gaze_error_deg_") + name, std::to_string(error_deg));
    EXPECT_LT(error_deg, 15) << a.dump();
  }
  RecordProperty("named_right", named_right);
  RecordProperty("result", result.dump());
  RecordProperty("stats", live.result.stats.dump());
  for (const nlohmann::json& id : result.at("identity")) {
    EXPECT_TRUE(id.at("ambiguous").is_boolean());
    EXPECT_GE(id.at("correlation").get<double>(), 0.9);  // RegisterEyeAnchors' minimum
  }
  EXPECT_EQ(live.result.stats.at("actors_with_gaze").get<int>(), with_gaze);
  // Both faces are seen from the ring; at least one follows its reference (measured: one).
  EXPECT_GE(with_gaze, 1) << "no actor's gaze in the live frame set: " << result.dump(1);
  RecordProperty("actors_with_gaze", with_gaze);

  // Nothing to see: a clear failure, or no one with a gaze.
  for (const std::int64_t trigger : {20, 100}) {
    SCOPED_TRACE("trigger " + std::to_string(trigger));
    ASSERT_EQ(outcomes.count(trigger), 1u);
    const reconstruct::JobOutcome& o = outcomes.at(trigger);
    if (o.state == reconstruct::OutcomeState::kFailed) {
      EXPECT_FALSE(o.status.message().empty());
      continue;
    }
    ASSERT_EQ(o.state, reconstruct::OutcomeState::kDone) << o.status.message();
    const nlohmann::json r = ResultJson(o);
    for (const nlohmann::json& a : r.at("actors")) EXPECT_EQ(a.at("confidence"), 0) << a.dump();
  }
}

// Without --gaze-calibration the worker says so at start-up, and still fails a frame set it
// cannot see anything in. (Its faces are named face0, face1, ...: that takes a real frame set,
// ~20 s more, left out to keep the suite short.)
TEST_F(GazeWorker, UncalibratedWorkerSaysSo) {
  WorkerProcess worker(StudioFlags() + " --connect " + Endpoint("uncalibrated"),
                       Path("uncalibrated.log"));
  std::vector<FrameSetJob> jobs;
  jobs.push_back(Job(Take(), 2, 2, /*max_cameras=*/1));
  auto outcomes = RunJobs(Endpoint("uncalibrated"), std::move(jobs), &worker);
  EXPECT_EQ(worker.Stop(), 0) << worker.Log();
  EXPECT_THAT(worker.Log(), HasSubstr("UNCALIBRATED (no --gaze-calibration)"));
  ASSERT_EQ(outcomes.count(2), 1u);
  EXPECT_EQ(outcomes.at(2).state, reconstruct::OutcomeState::kFailed);
  EXPECT_FALSE(outcomes.at(2).status.message().empty());
}

TEST_F(GazeWorker, BadGazeFlagsAreUsageErrors) {
  const CliRun no_take =
      Ensemble("reconstruct worker " + StudioFlags() + " --gaze-calibration-recon " + Path(""));
  EXPECT_EQ(no_take.exit_code, 2) << no_take.output;
  EXPECT_THAT(no_take.output, HasSubstr("--gaze-calibration"));

  const CliRun wrong_job =
      Ensemble("reconstruct worker --job reconstruct --calib " + Take() +
               "/calibration.yaml --background " + Empty() + " --gaze-calibration " + Take());
  EXPECT_EQ(wrong_job.exit_code, 2) << wrong_job.output;
  EXPECT_THAT(wrong_job.output, HasSubstr("--job gaze"));

  const CliRun range = Ensemble("reconstruct worker " + StudioFlags() + " --gaze-calibration " +
                                Take() + " --gaze-straight-ahead 7");
  EXPECT_EQ(range.exit_code, 2) << range.output;
  EXPECT_THAT(range.output, HasSubstr("--gaze-straight-ahead"));
}

}  // namespace
}  // namespace ensemble
