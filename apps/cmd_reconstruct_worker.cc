// `ensemble reconstruct worker [--connect ENDPOINT] [--name NAME] [--threads N] [--job KIND]`:
// a live reconstruction worker. It connects to a dispatcher (reconstruct/dispatch.h), asks for
// frame sets, reconstructs each and sends the result back; it keeps retrying while no
// dispatcher answers. Start as many as the hosts allow: they share the load, and a frame set held
// by one that dies goes to another. Ctrl-C or SIGTERM: it takes no more work, finishes (or, after
// --drain-timeout, hands back) the frame set it holds, and exits 0; a second Ctrl-C kills it
// (what it held is re-dispatched all the same).
#include <pthread.h>
#include <signal.h>

#include <chrono>
#include <ctime>
#include <iostream>
#include <memory>

#include "apps/commands.h"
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
};

// The job function the worker runs. "reconstruct" is the reconstruction pipeline; "checksum"
// is a test job (CRC-32C of the frames, no reconstruction) for checking a deployment.
Result<reconstruct::JobFunction> MakeJobFunction(const WorkerFlags& flags,
                                                 const reconstruct::WorkerConfig& config) {
  ENSEMBLE_RETURN_IF_ERROR(config.Validate());
  if (flags.job == "checksum") return reconstruct::MakeChecksumJobFunction();
  if (flags.calib_path.empty() || flags.background_take.empty()) {
    return InvalidArgument(
        "the reconstruct job needs --calib (the studio calibration) and --background (a take of "
        "the empty studio)");
  }
  reconstruct::ReconstructOptions options;
  ENSEMBLE_ASSIGN_OR_RETURN(options.hull.grid,
                            reconstruct::VolumeFromText(flags.volume, flags.voxel_m));
  options.hull.threads = config.threads;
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
  return reconstruct::MakeReconstructionJobFunction(
      std::make_shared<const reconstruct::FrameSetReconstructor>(std::move(reconstructor)));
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
  auto job = MakeJobFunction(flags, config);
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
  std::cerr << "reconstruct worker " << (*worker)->display_name() << " (" << flags.job << " job, "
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
      "worker", "Run a live reconstruction worker: take frame sets from a dispatcher, send meshes");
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
                   "What to run: reconstruct (the pipeline), or checksum (a test job: frame "
                   "checksums, no meshes)")
      ->check(CLI::IsMember({"reconstruct", "checksum"}))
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
  worker->add_option("--calib", flags->calib_path, "Studio calibration (the reconstruct job)")
      ->check(CLI::ExistingFile);
  worker
      ->add_option("--background", flags->background_take,
                   "A take of the empty studio, for the background models (the reconstruct job)")
      ->check(CLI::ExistingDirectory);
  worker->add_option("--color", flags->color_path, "Colour correction from `ensemble calib color`")
      ->check(CLI::ExistingFile);
  worker->add_option("--voxel", flags->voxel_m, "Voxel size in metres")->capture_default_str();
  worker->add_option("--volume", flags->volume,
                     "The volume carved: xmin,ymin,zmin,xmax,ymax,zmax in metres (default: "
                     "-1,-1,0,1,1,2)");
  worker->callback([run, flags] { *run = [flags] { return RunWorker(*flags); }; });
}

}  // namespace ensemble::apps
