// `ensemble demo`: the main job on the simulated studio, end to end, with every stage that has
// landed. Each stage checks its own result; the demo exits non-zero when a check fails.
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <random>

#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "core/calibration_io.h"
#include "core/log.h"
#include "core/studio_config.h"
#include "core/time.h"
#include "core/transport.h"
#include "core/wire.h"
#include "simulators/studio_rig.h"

namespace ensemble::apps {

namespace {

struct DemoOptions {
  std::string out_dir = "demo-out";
  std::string config_path;  // empty: the default simulated studio
  int cameras = 16;
  std::uint32_t seed = 1;
};

void Stage(int index, int count, const std::string& title) {
  std::cout << "[" << index << "/" << count << "] " << title << std::endl;
}

// Stage: the studio config, written and read back so the file on disk is known to be valid.
Result<StudioConfig> StageConfig(const DemoOptions& options, const std::filesystem::path& out) {
  StudioConfig config;
  if (!options.config_path.empty()) {
    ENSEMBLE_ASSIGN_OR_RETURN(config, LoadStudioConfig(options.config_path));
  } else {
    config = DefaultSimStudioConfig(options.cameras);
  }
  const std::string path = (out / "studio.yaml").string();
  std::ofstream(path) << StudioConfigToYaml(config);
  ENSEMBLE_ASSIGN_OR_RETURN(StudioConfig reread, LoadStudioConfig(path));
  std::cout << "      " << reread.cameras.size() << " cameras, " << reread.studio.fps << " Hz, "
            << TriggerModeName(reread.studio.trigger) << " trigger -> " << path << "\n";
  return reread;
}

// Stage: the simulated rig's calibration; every camera must see the capture volume, and
// pixel -> ray -> pixel must close to numerical precision.
Result<nlohmann::json> StageRig(const StudioConfig& config, std::uint32_t seed,
                                const std::filesystem::path& out) {
  sim::RingRigOptions rig;
  rig.camera_count = static_cast<int>(config.cameras.size());
  rig.width_px = config.cameras.front().width_px;
  rig.height_px = config.cameras.front().height_px;
  rig.seed = seed;
  ENSEMBLE_ASSIGN_OR_RETURN(StudioCalibration calib, sim::MakeRingRig(rig));
  for (std::size_t i = 0; i < calib.cameras.size(); ++i) calib.cameras[i].id = config.cameras[i].id;
  const std::string path = (out / "calibration.yaml").string();
  ENSEMBLE_RETURN_IF_ERROR(WriteCalibration(calib, path));
  ENSEMBLE_ASSIGN_OR_RETURN(const StudioCalibration reread, ReadCalibration(path));

  // The capture volume the reconstruction will carve: 2 × 2 m of floor, 2 m high.
  std::vector<Eigen::Vector3d> volume;
  for (double x : {-1.0, 0.0, 1.0})
    for (double y : {-1.0, 0.0, 1.0})
      for (double z : {0.0, 1.0, 2.0}) volume.emplace_back(x, y, z);
  double worst_roundtrip_px = 0;
  int worst_visible = static_cast<int>(volume.size());
  for (const Camera& cam : reread.cameras) {
    int visible = 0;
    for (const auto& p : volume) {
      const auto pixel = cam.PixelFromWorld(p);
      if (!pixel || !cam.intrinsics.Contains(*pixel)) continue;
      ++visible;
      ENSEMBLE_ASSIGN_OR_RETURN(const Ray3d ray, cam.WorldRayFromPixel(*pixel));
      const auto back = cam.PixelFromWorld(ray.At((p - ray.origin_in_world).norm()));
      worst_roundtrip_px = std::max(worst_roundtrip_px, (*back - *pixel).norm());
    }
    worst_visible = std::min(worst_visible, visible);
  }
  std::cout << "      " << reread.cameras.size() << " cameras on a " << rig.radius_m
            << " m ring; every camera sees >= " << worst_visible << "/" << volume.size()
            << " capture-volume sample points; worst pixel->ray->pixel error " << worst_roundtrip_px
            << " px -> " << path << "\n";
  if (worst_visible < static_cast<int>(volume.size()) * 2 / 3) {
    return FailedPrecondition("a camera of the rig sees less than 2/3 of the capture volume");
  }
  if (worst_roundtrip_px > 1e-6) return Internal("camera model round trip exceeds 1e-6 px");
  return nlohmann::json{{"cameras", reread.cameras.size()},
                        {"min_visible_volume_points", worst_visible},
                        {"volume_points", volume.size()},
                        {"worst_roundtrip_px", worst_roundtrip_px}};
}

// Stage: one frame set of full-size frames through the wire format over in-process ZeroMQ,
// decoded and compared byte for byte. (Test-pattern pixels until the renderer lands.)
Result<nlohmann::json> StageTransport(const StudioConfig& config, std::uint32_t seed) {
  zmq::context_t context(1);
  zmq::socket_t pull(context, zmq::socket_type::pull);
  zmq::socket_t push(context, zmq::socket_type::push);
  pull.bind("inproc://demo-frames");
  push.connect("inproc://demo-frames");
  std::mt19937 rng(seed);
  std::vector<Frame> sent;
  for (const CameraConfig& c : config.cameras) {
    Frame frame;
    frame.meta.camera_id = c.id;
    frame.meta.trigger_index = TriggerIndex(0);
    frame.meta.host_ns = HostNow();
    frame.meta.exposure_us = static_cast<std::uint32_t>(c.exposure_us);
    frame.image = Image(c.width_px, c.height_px, c.pixel_format);
    for (std::size_t i = 0; i < frame.image.size_bytes(); i += 4) {
      const std::uint32_t r = rng();
      std::memcpy(frame.image.data() + i, &r,
                  std::min<std::size_t>(4, frame.image.size_bytes() - i));
    }
    sent.push_back(std::move(frame));
  }
  std::size_t bytes = 0;
  const std::int64_t start_ns = MonotonicNowNs();
  std::size_t matched = 0;
  for (const Frame& frame : sent) {
    ENSEMBLE_RETURN_IF_ERROR(
        SendMessage(push, wire::EncodeFrameMetadata(frame), frame.image.bytes()));
    ENSEMBLE_ASSIGN_OR_RETURN(auto received, ReceiveMessage(pull, std::chrono::milliseconds(5000)));
    if (!received) return DeadlineExceeded("a frame did not arrive over inproc ZeroMQ within 5 s");
    ENSEMBLE_ASSIGN_OR_RETURN(const Frame decoded, wire::DecodeFrame(received->metadata_bytes(),
                                                                     received->payload_bytes()));
    bytes += decoded.image.size_bytes();
    if (decoded.meta == frame.meta && decoded.image.bytes() == frame.image.bytes()) ++matched;
  }
  const double seconds = static_cast<double>(MonotonicNowNs() - start_ns) * 1e-9;
  std::cout << "      " << matched << "/" << sent.size() << " frames bit-identical after "
            << "encode -> ZeroMQ -> decode, " << bytes / 1e6 << " MB at " << bytes / 1e6 / seconds
            << " MB/s\n";
  if (matched != sent.size()) return DataLoss("frames changed in transit");
  return nlohmann::json{
      {"frames", sent.size()}, {"bytes", bytes}, {"mb_per_s", bytes / 1e6 / seconds}};
}

int RunDemo(const DemoOptions& options) {
  auto log = log::Get("demo");
  const std::filesystem::path out(options.out_dir);
  std::error_code ec;
  std::filesystem::create_directories(out, ec);
  if (ec) {
    std::cerr << "ensemble demo: cannot create '" << out.string() << "': " << ec.message() << "\n";
    return kExitFailure;
  }
  constexpr int kStages = 3;
  nlohmann::json summary;
  Stage(1, kStages, "studio config");
  auto config = StageConfig(options, out);
  if (!config.ok()) {
    std::cerr << "ensemble demo: " << config.status().message() << "\n";
    return kExitUsage;
  }
  Stage(2, kStages, "simulated camera rig and calibration");
  auto rig = StageRig(*config, options.seed, out);
  if (!rig.ok()) {
    std::cerr << "ensemble demo: rig: " << rig.status().ToString() << "\n";
    return kExitFailure;
  }
  summary["rig"] = *rig;
  Stage(3, kStages, "frame transport (wire format over ZeroMQ)");
  auto transport = StageTransport(*config, options.seed);
  if (!transport.ok()) {
    std::cerr << "ensemble demo: transport: " << transport.status().ToString() << "\n";
    return kExitFailure;
  }
  summary["transport"] = *transport;
  std::ofstream((out / "demo.json").string()) << summary.dump(2) << "\n";
  std::cout << "demo: all stages passed; summary in " << (out / "demo.json").string() << "\n";
  return kExitOk;
}

}  // namespace

void RegisterDemoCommand(CLI::App& app, RunFn* run) {
  auto options = std::make_shared<DemoOptions>();
  CLI::App* demo = app.add_subcommand(
      "demo",
      "Run the main job on the simulated studio, stage by stage, checking each stage's result");
  demo->add_option("--out", options->out_dir, "Output directory")->capture_default_str();
  demo->add_option("--config", options->config_path,
                   "A studio config to use instead of the default simulated studio");
  demo->add_option("--cameras", options->cameras, "Number of simulated cameras (default studio)")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  demo->add_option("--seed", options->seed, "Seed of everything random")->capture_default_str();
  demo->callback([run, options] { *run = [options] { return RunDemo(*options); }; });
}

}  // namespace ensemble::apps
