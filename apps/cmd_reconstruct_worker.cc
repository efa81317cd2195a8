// `ensemble reconstruct worker [--connect ENDPOINT] [--name NAME] [--threads N] [--job KIND]`:
// a live reconstruction (or gaze: --job gaze) worker. It connects to a dispatcher
// (reconstruct/dispatch.h), asks for frame sets, reconstructs each and sends the result back; it
// keeps retrying while no dispatcher answers. Start as many as the hosts allow: they share the
// load, and a frame set held by one that dies goes to another. Ctrl-C or SIGTERM: it takes no more
// work, finishes (or, after --drain-timeout, hands back) the frame set it holds, and exits 0; a
// second Ctrl-C kills it (what it held is re-dispatched all the same).
#include <pthread.h>
#include <signal.h>

#include <chrono>
#include <ctime>
#include <iostream>
#include <memory>

#include "apps/commands.h"
#include "apps/gaze_common.h"
#include "reconstruct/dispatch.h"
#include "reconstruct/pipeline.h"

namespace ensemble::apps {

namespace {

struct WorkerFlags {
  std::string connect = reconstruct::WorkerOptions().endpoint;
  std::string name = reconstruct::WorkerOptions().name;
  int threads = 1;
  int prefetch = 0;
  std::string job = "reconstruct";
  double drain_timeout_s = 10;
  double dispatcher_timeout_s = 2;
  std::string calib_path;
  std::string background_take;
  std::string color_path;
  double voxel_m = 0.005;
  std::string volume;
  LiveGazeCalibrationFlags gaze;
};

// The job function the worker runs. "reconstruct" is the reconstruction pipeline; "gaze" the
// pipeline's mesh and the frames' gaze (apps/gaze_common.h); "checksum" is a test job (CRC-32C
// of the frames, no reconstruction) for checking a deployment. `description`: what it runs,
// for the startup line.
Result<reconstruct::JobFunction> MakeJobFunction(const WorkerFlags& flags,
                                                 const reconstruct::WorkerConfig& config,
                                                 std::string* description) {
  ENSEMBLE_RETURN_IF_ERROR(config.Validate());
  *description = flags.job + " job";
  if (flags.job == "checksum") return reconstruct::MakeChecksumJobFunction();
  if (flags.calib_path.empty() || flags.background_take.empty()) {
    return InvalidArgument("the " + flags.job +
                           " job needs --calib (the studio calibration) and --background (a "
                           "take of the empty studio)");
  }
  if (flags.job != "gaze" && (!flags.gaze.take_dir.empty() || !flags.gaze.recon_dir.empty())) {
    return InvalidArgument("--gaze-calibration and --gaze-calibration-recon are for --job gaze");
  }
  if (flags.gaze.take_dir.empty() && !flags.gaze.recon_dir.empty()) {
    return InvalidArgument(
        "--gaze-calibration-recon needs --gaze-calibration (the take whose meshes it holds)");
  }
  // The gaze calibration first: it fails on the user's input, and the backgrounds take longer.
  std::shared_ptr<const LiveGazeCalibration> gaze_calibration;
  const gaze::GazeEstimatorOptions gaze_options;
  if (flags.job == "gaze") {
    ENSEMBLE_ASSIGN_OR_RETURN(LiveGazeCalibration c,
                              MakeLiveGazeCalibration(flags.gaze, gaze_options));
    if (c.calibrated()) {
      std::string names;
      int calibrated_eyeballs = 0;
      for (const std::string& actor : c.actors) {
        names += (names.empty() ? "" : ", ") + actor;
        if (c.eyeballs.at(actor).calibrated) ++calibrated_eyeballs;
      }
      *description += " calibrated from " + c.source + ": actors " + names + " recognised by " +
                      "their reference faces, " + std::to_string(calibrated_eyeballs) + " of " +
                      std::to_string(c.actors.size()) + " with calibrated eyeballs";
    } else {
      *description +=
          " UNCALIBRATED (no --gaze-calibration): faces named face0, face1, ... by size, the "
          "typical eyeball, no eye-anchor registration";
    }
    gaze_calibration = std::make_shared<const LiveGazeCalibration>(std::move(c));
  }
  reconstruct::ReconstructOptions options;
  ENSEMBLE_ASSIGN_OR_RETURN(options.hull.grid,
                            reconstruct::VolumeFromText(flags.volume, flags.voxel_m));
  options.hull.threads = config.threads;
  options.mesh.threads = config.threads;
  options.color.threads = config.threads;
  ENSEMBLE_ASSIGN_OR_RETURN(StudioCalibration calibration, ReadCalibration(flags.calib_path));
  ENSEMBLE_ASSIGN_OR_RETURN(
      std::vector<reconstruct::BackgroundModel> backgrounds,
      reconstruct::LearnBackgrounds(flags.background_take, calibration, options.silhouettes));
  std::optional<calib::StudioColorCorrection> colors;
  if (!flags.color_path.empty()) {
    ENSEMBLE_ASSIGN_OR_RETURN(colors, calib::ReadColorCorrection(flags.color_path));
  }
  ENSEMBLE_ASSIGN_OR_RETURN(
      reconstruct::FrameSetReconstructor reconstructor,
      reconstruct::FrameSetReconstructor::Create(std::move(calibration), std::move(backgrounds),
                                                 options, std::move(colors)));
  auto shared =
      std::make_shared<const reconstruct::FrameSetReconstructor>(std::move(reconstructor));
  if (flags.job == "gaze") {
    return MakeGazeJobFunction(std::move(shared), std::move(gaze_calibration), gaze_options);
  }
  return reconstruct::MakeReconstructionJobFunction(std::move(shared));
}

int RunWorker(const WorkerFlags& flags) {
  reconstruct::WorkerOptions options;
  options.endpoint = flags.connect;
  options.name = flags.name;
  options.prefetch = flags.prefetch;
  options.drain_timeout =
      std::chrono::milliseconds(static_cast<std::int64_t>(flags.drain_timeout_s * 1000));
  options.dispatcher_timeout =
      std::chrono::milliseconds(static_cast<std::int64_t>(flags.dispatcher_timeout_s * 1000));
  if (Status s = options.Validate(); !s.ok()) {
    std::cerr << "ensemble reconstruct worker: " << s.message() << "\n";
    return kExitUsage;
  }
  reconstruct::WorkerConfig config;
  config.name = flags.name;
  config.threads = flags.threads;
  std::string description;
  auto job = MakeJobFunction(flags, config, &description);
  if (!job.ok()) {
    std::cerr << "ensemble reconstruct worker: " << job.status().message() << "\n";
    return job.status().code() == StatusCode::kInvalidArgument ? kExitUsage : kExitFailure;
  }
  // SIGINT and SIGTERM are taken by this thread only (sigtimedwait below): the worker's threads,
  // started after this, inherit the blocked mask and are never interrupted.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  auto worker = reconstruct::Worker::Start(options, std::move(*job));
  if (!worker.ok()) {
    pthread_sigmask(SIG_UNBLOCK, &stop_signals, nullptr);
    std::cerr << "ensemble reconstruct worker: " << worker.status().message() << "\n";
    return kExitFailure;
  }
  std::cerr << "reconstruct worker " << (*worker)->display_name() << " (" << description << ", "
            << flags.threads << " thread(s)) for the dispatcher at " << flags.connect
            << "; Ctrl-C stops\n";
  int received = 0;
  while (received <= 0) {
    timespec wait{1, 0};
    received = sigtimedwait(&stop_signals, nullptr, &wait);
  }
  // A second Ctrl-C kills at once: the default action, delivered to this thread.
  signal(SIGINT, SIG_DFL);
  signal(SIGTERM, SIG_DFL);
  pthread_sigmask(SIG_UNBLOCK, &stop_signals, nullptr);
  std::cerr << "reconstruct worker: " << (received == SIGINT ? "SIGINT" : "SIGTERM")
            << ": finishing the frame set it holds (up to " << flags.drain_timeout_s << " s)\n";
  (*worker)->Stop();
  const reconstruct::WorkerStats s = (*worker)->stats();
  std::cout << "worker " << (*worker)->display_name() << ": " << s.jobs_received
            << " frame sets received, " << s.completed << " results acknowledged, " << s.failed
            << " failed, " << s.returned << " handed back, " << s.dropped << " dropped, "
            << s.results_resent << " results resent, " << s.reconnects << " reconnects, "
            << s.malformed << " malformed messages\n";
  return kExitOk;
}

}  // namespace

void RegisterReconstructWorkerCommand(CLI::App& reconstruct, RunFn* run) {
  auto flags = std::make_shared<WorkerFlags>();
  CLI::App* worker = reconstruct.add_subcommand(
      "worker",
      "Run a live reconstruction worker: take frame sets from a dispatcher, send meshes (or, "
      "with --job gaze, each frame's actors' gaze)");
  worker
      ->add_option("--connect", flags->connect,
                   "The dispatcher's endpoint (tcp://host:port, ipc://)")
      ->capture_default_str();
  worker->add_option("--name", flags->name, "This worker's name in the dispatcher's stats")
      ->capture_default_str();
  worker->add_option("--threads", flags->threads, "Threads the reconstruction may use")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  worker
      ->add_option("--prefetch", flags->prefetch,
                   "Frame sets received ahead of the one being reconstructed")
      ->check(CLI::Range(0, reconstruct::kMaxWorkerCredit - 1))
      ->capture_default_str();
  worker
      ->add_option("--job", flags->job,
                   "What to run: reconstruct (the pipeline), gaze (the pipeline's mesh, then "
                   "every face's 3D gaze as `ensemble gaze` finds it; result kind gaze/json: "
                   "{trigger_index, calibrated, actors: [the per-actor objects of gaze.json's "
                   "frames]}), or checksum (a test job: frame checksums, no meshes)")
      ->check(CLI::IsMember({"reconstruct", "gaze", "checksum"}))
      ->capture_default_str();
  worker
      ->add_option("--drain-timeout", flags->drain_timeout_s,
                   "Seconds a stopping worker may take to finish its frame set before handing "
                   "it back")
      ->check(CLI::Range(0.0, 3600.0))
      ->capture_default_str();
  worker
      ->add_option("--dispatcher-timeout", flags->dispatcher_timeout_s,
                   "Seconds without a word from the dispatcher before reconnecting")
      ->check(CLI::Range(0.05, 3600.0))
      ->capture_default_str();
  worker
      ->add_option("--calib", flags->calib_path,
                   "Studio calibration (the reconstruct and gaze jobs)")
      ->check(CLI::ExistingFile);
  worker
      ->add_option("--background", flags->background_take,
                   "A take of the empty studio, for the background models (the reconstruct and "
                   "gaze jobs)")
      ->check(CLI::ExistingDirectory);
  worker->add_option("--color", flags->color_path, "Colour correction from `ensemble calib color`")
      ->check(CLI::ExistingFile);
  worker->add_option("--voxel", flags->voxel_m, "Voxel size in metres")->capture_default_str();
  worker->add_option("--volume", flags->volume,
                     "The volume carved: xmin,ymin,zmin,xmax,ymax,zmax in metres (default: "
                     "-1,-1,0,1,1,2)");
  worker
      ->add_option("--gaze-calibration", flags->gaze.take_dir,
                   "The gaze job: a recorded take of the actors who will be live, looking "
                   "straight ahead in its --gaze-straight-ahead frames (with its "
                   "calibration.yaml). At start-up each actor's reference face and eyeballs are "
                   "calibrated from it as `ensemble gaze` does; live, each face is the actor "
                   "whose reference face registers best on it. Without it: faces are named "
                   "face0, face1, ... by size, with the typical eyeball and no registration "
                   "(gazes are rougher)")
      ->check(CLI::ExistingDirectory);
  worker
      ->add_option("--gaze-calibration-recon", flags->gaze.recon_dir,
                   "The --gaze-calibration take's meshes: the output of `ensemble reconstruct` "
                   "(its meshes/FFFFF.ply); default: the simulator's truth meshes "
                   "TAKE/truth/meshes/ACTOR/FFFFF.ply")
      ->check(CLI::ExistingDirectory);
  worker
      ->add_option("--gaze-straight-ahead", flags->gaze.straight_ahead,
                   "FIRST-LAST: the --gaze-calibration take's frames in which every actor looks "
                   "straight ahead at a mark at eye height (the simulator's scenarios do for "
                   "0.8 s)")
      ->capture_default_str();
  worker->callback([run, flags] { *run = [flags] { return RunWorker(*flags); }; });
}

}  // namespace ensemble::apps
