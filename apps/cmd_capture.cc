// `ensemble capture --config studio.yaml [--duration S] [--record DIR]`: run the studio's cameras
// through trigger indexing, ZeroMQ and frame-set assembly, and record a take. Ctrl-C stops
// cleanly and finalizes the take.
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <iostream>
#include <memory>
#include <thread>

#include "apps/commands.h"
#include "capture/aravis_camera.h"
#include "capture/pipeline.h"
#include "capture/v4l2_camera.h"
#include "core/studio_config.h"
#include "simulators/sim_camera.h"
#include "simulators/trigger_box_sim.h"
#include "sync/trigger_box.h"

namespace ensemble::apps {

namespace {

std::atomic<bool> g_interrupted{false};

struct CaptureFlags {
  std::string config;
  double duration_s = 10;
  std::string record;
  int record_buffer_mib = capture::PipelineOptions().record_buffer_mib;
  std::string sim_take;
};

// Aravis cameras by their address, V4L2 cameras by their device path; simulated cameras play a
// rendered take: the camera's address, or --sim-take.
Result<std::unique_ptr<capture::Camera>> OpenCamera(
    const CameraConfig& c, const std::string& sim_take,
    std::map<std::string, std::shared_ptr<const TakeReader>>& takes) {
  if (c.backend == CameraBackend::kAravis) {
    capture::AravisOptions options;
    // Aravis' packet socket sees nothing sent over loopback (fake cameras).
    options.disable_packet_socket = c.address.rfind("127.", 0) == 0;
    options.packet_size_bytes = c.packet_size_bytes;
    options.packet_delay_ns = c.packet_delay_ns;
    ENSEMBLE_ASSIGN_OR_RETURN(auto camera, capture::AravisCamera::Open(c.id, c.address, options));
    return std::unique_ptr<capture::Camera>(std::move(camera));
  }
  if (c.backend == CameraBackend::kV4l2) {
    ENSEMBLE_ASSIGN_OR_RETURN(auto camera, capture::V4l2Camera::Open(c.id, c.address));
    return std::unique_ptr<capture::Camera>(std::move(camera));
  }
  const std::string dir = std::filesystem::exists(c.address + "/take.json") ? c.address : sim_take;
  if (dir.empty()) {
    return InvalidArgument(
        ToString(c.id) + ": a sim camera plays a rendered take, but its address '" + c.address +
        "' is not one; render one with `ensemble sim render --out DIR` and pass --sim-take DIR "
        "(or set the camera's address to DIR)");
  }
  auto& take = takes[dir];
  if (!take) {
    ENSEMBLE_ASSIGN_OR_RETURN(auto reader, TakeReader::Open(dir));
    take = std::move(reader);
  }
  ENSEMBLE_ASSIGN_OR_RETURN(auto camera, sim::SimCamera::Open(take, c.id, c.id));
  return std::unique_ptr<capture::Camera>(std::move(camera));
}

int RunCapture(const CaptureFlags& flags) {
  const auto config = LoadStudioConfig(flags.config);
  if (!config.ok()) {
    std::cerr << "ensemble capture: " << config.status().message() << "\n";
    return kExitUsage;
  }
  if (!(flags.duration_s > 0)) {
    std::cerr << "ensemble capture: --duration must be positive\n";
    return kExitUsage;
  }
  std::map<std::string, std::shared_ptr<const TakeReader>> takes;
  std::vector<std::unique_ptr<capture::Camera>> cameras;
  std::vector<capture::CameraSettings> settings;
  std::vector<sim::SimCamera*> trigger_lines;  // what a simulated trigger box fires
  for (const CameraConfig& c : config->cameras) {
    auto camera = OpenCamera(c, flags.sim_take, takes);
    if (!camera.ok()) {
      std::cerr << "ensemble capture: " << camera.status().message() << "\n";
      return camera.status().code() == StatusCode::kInvalidArgument ? kExitUsage : kExitFailure;
    }
    if (auto* sim_camera = dynamic_cast<sim::SimCamera*>(camera->get()))
      trigger_lines.push_back(sim_camera);
    cameras.push_back(std::move(*camera));
    settings.push_back(capture::CameraSettings::FromConfig(c, config->studio));
  }
  capture::PipelineOptions options;
  options.studio = config->studio;
  options.frames_endpoint = config->transport.frames_endpoint;
  options.health_endpoint = config->transport.health_endpoint;
  options.record_dir = flags.record;
  options.record_buffer_mib = flags.record_buffer_mib;
  if (!takes.empty()) {
    if (auto calib = takes.begin()->second->ReadCalibration(); calib.ok())
      options.calibration = *calib;
  }
  auto pipeline = capture::CapturePipeline::Create(std::move(cameras), settings, options);
  if (!pipeline.ok()) {
    std::cerr << "ensemble capture: " << pipeline.status().message() << "\n";
    return pipeline.status().code() == StatusCode::kAlreadyExists ||
                   pipeline.status().code() == StatusCode::kInvalidArgument
               ? kExitUsage
               : kExitFailure;
  }
  // The hardware trigger: a box on a serial port, or a simulated one wired to the sim cameras.
  std::unique_ptr<sim::TriggerBoxSimulator> box_sim;
  std::unique_ptr<sync::TriggerBox> box;
  if (config->studio.trigger == TriggerMode::kHardware) {
    std::string port = config->studio.trigger_box;
    if (port == "sim") {
      if (trigger_lines.size() != config->cameras.size()) {
        std::cerr << "ensemble capture: a simulated trigger box fires only sim cameras; set "
                     "studio.trigger_box to the box's serial port\n";
        return kExitUsage;
      }
      sim::TriggerBoxSimOptions o;
      o.on_pulse = [&trigger_lines](std::int64_t) {
        for (sim::SimCamera* camera : trigger_lines) camera->TriggerLine();
      };
      auto started = sim::TriggerBoxSimulator::Start(o);
      if (!started.ok()) {
        std::cerr << "ensemble capture: " << started.status().message() << "\n";
        return kExitFailure;
      }
      box_sim = std::move(*started);
      port = box_sim->device_path();
    }
    auto opened = sync::TriggerBox::Open(port);
    Status s = opened.ok() ? (*opened)->SetRate(config->studio.fps) : opened.status();
    if (!s.ok()) {
      std::cerr << "ensemble capture: " << s.message() << "\n";
      return kExitFailure;
    }
    box = std::move(*opened);
  }
  std::signal(SIGINT, [](int) { g_interrupted = true; });
  std::signal(SIGTERM, [](int) { g_interrupted = true; });
  if (Status s = (*pipeline)->Start(); !s.ok()) {
    std::cerr << "ensemble capture: " << s.message() << "\n";
    return kExitFailure;
  }
  if (box) {
    if (Status s = box->Start(); !s.ok()) {
      std::cerr << "ensemble capture: " << s.message() << "\n";
      (void)(*pipeline)->Stop();
      return kExitFailure;
    }
  }
  std::cerr << "capture: " << config->cameras.size() << " cameras at " << config->studio.fps
            << " Hz (" << TriggerModeName(config->studio.trigger) << " trigger) for "
            << flags.duration_s << " s"
            << (flags.record.empty() ? "" : ", recording to " + flags.record) << "; health on "
            << config->transport.health_endpoint << " (`ensemble status`); Ctrl-C stops\n";
  const auto end =
      std::chrono::steady_clock::now() + std::chrono::duration<double>(flags.duration_s);
  while (!g_interrupted && std::chrono::steady_clock::now() < end)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  std::optional<std::int64_t> pulses;
  if (box) {
    if (auto stopped = box->Stop(); stopped.ok()) pulses = *stopped;
  }
  const auto report = (*pipeline)->Stop();
  if (!report.ok()) {
    std::cerr << "ensemble capture: " << report.status().message() << "\n";
    return kExitFailure;
  }
  std::vector<double> latency = report->assembly_latency_ms;
  std::sort(latency.begin(), latency.end());
  auto percentile = [&](double q) {
    return latency.empty() ? 0.0 : latency[static_cast<std::size_t>(q * (latency.size() - 1))];
  };
  std::cout << "frame sets: " << report->assembly.complete_sets << " complete, "
            << report->assembly.incomplete_sets << " incomplete; assembly latency p50 "
            << percentile(0.5) << " ms, p99 " << percentile(0.99) << " ms\n";
  for (const auto& c : report->cameras) {
    std::cout << "  " << ToString(c.id) << ": " << c.frames_sent << " frames sent, "
              << c.frames_shed << " shed, " << c.health.frames_underrun << " underruns, "
              << report->assembly.missing_per_camera.at(c.id) << " missing from sets\n";
  }
  if (pulses) std::cout << "trigger box " << box->serial() << ": " << *pulses << " pulses\n";
  if (!report->take_dir.empty()) {
    std::cout << "recorded " << report->frame_sets_recorded << " frame sets to " << report->take_dir
              << " (at most " << std::llround(report->record_backlog_peak_mib)
              << " MiB waiting for the disk)\n";
  }
  if (report->frame_sets_not_recorded > 0) {
    std::cerr << "ensemble capture: " << report->frame_sets_not_recorded
              << " frame sets were NOT recorded: the disk did not keep up. Record to a faster "
                 "disk or raise --record-buffer.\n";
    return kExitFailure;
  }
  return kExitOk;
}

}  // namespace

void RegisterCaptureCommand(CLI::App& app, RunFn* run) {
  auto flags = std::make_shared<CaptureFlags>();
  CLI::App* capture = app.add_subcommand(
      "capture",
      "Capture from the studio's cameras: trigger index, ZeroMQ, frame-set assembly, recording");
  capture->add_option("--config", flags->config, "The studio config (YAML)")->required();
  capture->add_option("--duration", flags->duration_s, "Seconds to capture (Ctrl-C stops earlier)")
      ->capture_default_str();
  capture->add_option("--record", flags->record,
                      "Record a take into this directory (must not hold one)");
  capture
      ->add_option("--record-buffer", flags->record_buffer_mib,
                   "MiB of RAM for frame sets not yet on disk: how long a disk stall the take "
                   "survives (16 VGA cameras at 25 Hz fill 117 MiB a second)")
      ->capture_default_str();
  capture->add_option(
      "--sim-take", flags->sim_take,
      "A rendered take (`ensemble sim render`) that sim cameras play, unless their address is one");
  capture->callback([run, flags] { *run = [flags] { return RunCapture(*flags); }; });
}

}  // namespace ensemble::apps
