// `ensemble demo`: the main job on the simulated studio, end to end, with every stage that has
// landed. Each stage checks its own result; the demo exits non-zero when a check fails.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <numbers>
#include <thread>

#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "apps/gaze_common.h"
#include "calib/calibrate.h"
#include "calib/observations.h"
#include "calib/report.h"
#include "calib/truth_comparison.h"
#include "capture/pipeline.h"
#include "core/calibration_io.h"
#include "core/studio_config.h"
#include "core/take.h"
#include "core/time.h"
#include "core/transport.h"
#include "core/wire.h"
#include "edit/editor.h"
#include "edit/spec.h"
#include "reconstruct/pipeline.h"
#include "reconstruct/truth_comparison.h"
#include "simulators/edit_spec_writer.h"
#include "simulators/sim_camera.h"
#include "simulators/studio_sim.h"

namespace ensemble::apps {

namespace {

struct DemoOptions {
  std::string out_dir = "demo-out";
  std::string config_path;  // empty: the default simulated studio
  int cameras = 16;
  int frames = 25;
  std::string scenario = "handshake";
  std::uint32_t seed = 1;
  int calib_frame_step = 3;  // every N-th frame of the board's path
  bool calibrate = true;     // false: the later stages use the simulator's true calibration
  bool reconstruct = true;
  bool gaze = true;
  int gaze_frame_step = 8;  // the gaze's light takes: every N-th frame of the performance
};

// The face detection votes across views: a ring of fewer cameras sees a face from too few.
constexpr std::size_t kGazeMinCameras = 8;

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

// The simulator rendering `scenario` with the studio's cameras.
sim::SimOptions StudioSimOptions(const StudioConfig& config, const std::string& scenario,
                                 std::uint32_t seed) {
  sim::SimOptions sim;
  sim.scenario = scenario;
  sim.rig.camera_count = static_cast<int>(config.cameras.size());
  sim.rig.width_px = config.cameras.front().width_px;
  sim.rig.height_px = config.cameras.front().height_px;
  sim.pixel_format = config.cameras.front().pixel_format;
  sim.seed = seed;
  return sim;
}

// Stage: the studio calibrated from a take of the ChArUco board moved through the volume and
// laid on the floor, checked against the simulator's truth; the later stages use this calibration.
Result<nlohmann::json> StageCalibrate(const DemoOptions& options, const StudioConfig& config,
                                      const std::filesystem::path& out,
                                      StudioCalibration* calibrated) {
  if (!options.calibrate) {
    ENSEMBLE_ASSIGN_OR_RETURN(*calibrated,
                              sim::MakeRingRig(StudioSimOptions(config, "empty", 0).rig));
    std::cout << "      skipped (--no-calibrate): the simulator's true calibration\n";
    return nlohmann::json{{"calibration", "truth"}};
  }
  sim::SimOptions sim = StudioSimOptions(config, "charuco", options.seed);
  sim.frame_step = options.calib_frame_step;  // 3: 89 board poses, 2.7 GB for 16 cameras
  sim.write_silhouettes = sim.write_occupancy = sim.write_meshes = false;
  const std::string take = (out / "takes" / "charuco").string();
  std::error_code ec;
  std::filesystem::remove_all(take, ec);  // the demo's own output from an earlier run
  auto last = std::chrono::steady_clock::now();
  const auto rendered = sim::RenderTakes(sim, take, [&](std::int64_t done, std::int64_t total) {
    if (std::chrono::steady_clock::now() - last > std::chrono::seconds(5) || done == total) {
      last = std::chrono::steady_clock::now();
      std::cout << "      rendered " << done << "/" << total << " board frame sets" << std::endl;
    }
  });
  if (!rendered.ok()) return rendered.status();
  calib::BoardSpec board;  // the sim's board: 7 x 5 squares of 10 cm, DICT_4X4_50
  board.thickness_m = sim::kBoardThicknessM;
  calib::ObservationOptions observe;
  observe.board = board;
  observe.cache_dir = take + "/results/calib-detections";
  auto last_line = std::chrono::steady_clock::now();
  observe.progress = [&](const std::string& line) {
    if (std::chrono::steady_clock::now() - last_line > std::chrono::seconds(5)) {
      last_line = std::chrono::steady_clock::now();
      std::cout << "      " << line << std::endl;
    }
  };
  calib::CalibrateOptions calibrate;
  calibrate.board = board;
  ENSEMBLE_ASSIGN_OR_RETURN(calibrate.floor_views, calib::TakeFloorViews(take));
  ENSEMBLE_ASSIGN_OR_RETURN(const auto observations,
                            calib::ObserveTake(take, observe, calibrate.floor_views));
  ENSEMBLE_ASSIGN_OR_RETURN(const calib::CalibrationReport report,
                            calib::Calibrate(observations, calibrate));
  if (!report.unconnected_cameras.empty()) {
    return FailedPrecondition("cameras left uncalibrated: " + report.warnings.front());
  }
  const std::string path = (out / "calibration.yaml").string();
  ENSEMBLE_RETURN_IF_ERROR(WriteCalibration(report.calibration, path));
  ENSEMBLE_RETURN_IF_ERROR(calib::WriteCalibrationReport(report, (out / "calib-report").string()));
  ENSEMBLE_ASSIGN_OR_RETURN(const StudioCalibration truth,
                            ReadCalibration(take + "/truth/calibration.yaml"));
  ENSEMBLE_ASSIGN_OR_RETURN(const calib::TruthComparison compared,
                            calib::CompareWithTruth(report, truth));
  std::cout << "      " << report.cameras.size() << " cameras from " << report.board_poses
            << " board poses: RMS " << report.rms_px << " px, " << report.outliers.size()
            << " outlier corners; against the truth: focal length <= "
            << 100 * compared.worst_focal_relative
            << " %, principal point <= " << compared.worst_principal_point_px
            << " px, camera centres <= " << 1e3 * compared.worst_centre_m << " mm, floor tilt "
            << compared.floor_tilt_deg << " deg; the true error is within the reported 3σ for "
            << compared.covered_3sigma << " of " << compared.parameters << " parameters\n      "
            << path << ", report in " << (out / "calib-report").string() << "/index.html\n";
  if (report.rms_px > 0.5) return Internal("the calibration's reprojection RMS exceeds 0.5 px");
  *calibrated = report.calibration;
  return nlohmann::json{{"calibration", path},
                        {"rms_px", report.rms_px},
                        {"board_poses", report.board_poses},
                        {"worst_focal_error", compared.worst_focal_relative},
                        {"worst_principal_point_px", compared.worst_principal_point_px},
                        {"worst_rotation_deg", compared.worst_rotation_deg},
                        {"worst_centre_error_m", compared.worst_centre_m},
                        {"floor_tilt_deg", compared.floor_tilt_deg},
                        {"parameters_within_3sigma", compared.covered_3sigma},
                        {"parameters", compared.parameters}};
}

// Stage: the simulated studio performs the scenario twice, each actor alone, with its own
// spatial offset and time warp: the separately captured takes the editor composes.
Result<std::vector<std::string>> StageSimulate(const DemoOptions& options,
                                               const StudioConfig& config,
                                               const std::filesystem::path& out) {
  sim::SimOptions sim = StudioSimOptions(config, options.scenario, options.seed);
  sim.actors = sim::ActorsMode::kSeparate;
  sim.frames = options.frames;
  const std::string dir = (out / "takes" / options.scenario).string();
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);  // the demo's own output from an earlier run
  auto last = std::chrono::steady_clock::now();
  const auto summary = sim::RenderTakes(sim, dir, [&](std::int64_t done, std::int64_t total) {
    if (std::chrono::steady_clock::now() - last > std::chrono::seconds(2) || done == total) {
      last = std::chrono::steady_clock::now();
      std::cout << "      rendered " << done << "/" << total << " frame sets" << std::endl;
    }
  });
  if (!summary.ok()) return summary.status();
  for (const auto& take : summary->take_dirs) {
    ENSEMBLE_ASSIGN_OR_RETURN(const TakeManifest manifest, ReadTakeManifest(take));
    std::cout << "      " << take << ": " << manifest.cameras.size() << " cameras x "
              << manifest.frame_count << " frames, truth in " << take << "/truth\n";
  }
  std::cout << "      " << summary->frames_written << " frame sets in " << summary->seconds
            << " s\n";
  return summary->take_dirs;
}

// Stage: every recorded frame's checksum, the calibration read back, and the camera model's
// pixel -> ray -> pixel round trip over the capture volume.
Result<nlohmann::json> StageVerify(const std::vector<std::string>& takes) {
  nlohmann::json out = nlohmann::json::array();
  for (const auto& take : takes) {
    ENSEMBLE_ASSIGN_OR_RETURN(const TakeScanReport report, VerifyTake(take));
    if (report.bad_records != 0 || report.torn_bytes != 0) {
      return DataLoss(take + ": " + std::to_string(report.bad_records) + " damaged records");
    }
    ENSEMBLE_ASSIGN_OR_RETURN(const auto reader, TakeReader::Open(take));
    ENSEMBLE_ASSIGN_OR_RETURN(const StudioCalibration calib, reader->ReadCalibration());
    double worst_roundtrip_px = 0;
    int worst_visible = 1 << 30;
    int points = 0;
    for (const Camera& cam : calib.cameras) {
      int visible = 0;
      points = 0;
      for (double x : {-1.0, 0.0, 1.0})
        for (double y : {-1.0, 0.0, 1.0})
          for (double z : {0.0, 1.0, 2.0}) {
            ++points;
            const Eigen::Vector3d p(x, y, z);
            const auto pixel = cam.PixelFromWorld(p);
            if (!pixel || !cam.intrinsics.Contains(*pixel)) continue;
            ++visible;
            ENSEMBLE_ASSIGN_OR_RETURN(const Ray3d ray, cam.WorldRayFromPixel(*pixel));
            const auto back = cam.PixelFromWorld(ray.At((p - ray.origin_in_world).norm()));
            worst_roundtrip_px = std::max(worst_roundtrip_px, (*back - *pixel).norm());
          }
      worst_visible = std::min(worst_visible, visible);
    }
    std::cout << "      " << take << ": " << report.records
              << " frames, checksums OK; every camera sees >= " << worst_visible << "/" << points
              << " capture-volume points; pixel->ray->pixel <= " << worst_roundtrip_px << " px\n";
    if (worst_roundtrip_px > 1e-6) return Internal("camera model round trip exceeds 1e-6 px");
    out.push_back({{"take", take},
                   {"records", report.records},
                   {"min_visible_volume_points", worst_visible},
                   {"worst_roundtrip_px", worst_roundtrip_px}});
  }
  return out;
}

// Stage: one recorded frame set through the wire format over in-process ZeroMQ, decoded and
// compared byte for byte.
Result<nlohmann::json> StageTransport(const std::string& take) {
  ENSEMBLE_ASSIGN_OR_RETURN(const auto reader, TakeReader::Open(take));
  zmq::context_t context(1);
  zmq::socket_t pull(context, zmq::socket_type::pull);
  zmq::socket_t push(context, zmq::socket_type::push);
  pull.bind("inproc://demo-frames");
  push.connect("inproc://demo-frames");
  std::size_t bytes = 0, matched = 0;
  const std::int64_t start_ns = MonotonicNowNs();
  for (const TakeCamera& camera : reader->manifest().cameras) {
    ENSEMBLE_ASSIGN_OR_RETURN(const Frame frame, reader->Read(camera.id, FrameIndex(0)));
    ENSEMBLE_RETURN_IF_ERROR(
        SendMessage(push, wire::EncodeFrameMetadata(frame), frame.image.bytes()));
    ENSEMBLE_ASSIGN_OR_RETURN(auto received, ReceiveMessage(pull, std::chrono::milliseconds(5000)));
    if (!received) return DeadlineExceeded("a frame did not arrive over inproc ZeroMQ within 5 s");
    ENSEMBLE_ASSIGN_OR_RETURN(const Frame decoded, wire::DecodeFrame(received->metadata_bytes(),
                                                                     received->payload_bytes()));
    bytes += decoded.image.size_bytes();
    if (decoded.meta == frame.meta && SamePixels(decoded.image, frame.image)) ++matched;
  }
  const double seconds = static_cast<double>(MonotonicNowNs() - start_ns) * 1e-9;
  const std::size_t cameras = reader->manifest().cameras.size();
  std::cout << "      " << matched << "/" << cameras << " recorded frames bit-identical after "
            << "encode -> ZeroMQ -> decode, " << bytes / 1e6 << " MB at " << bytes / 1e6 / seconds
            << " MB/s\n";
  if (matched != cameras) return DataLoss("frames changed in transit");
  return nlohmann::json{{"frames", cameras}, {"bytes", bytes}, {"mb_per_s", bytes / 1e6 / seconds}};
}

// Stage: the live path. Simulated cameras play the first take at the studio rate through
// trigger indexing, ZeroMQ, frame-set assembly and the recorder into a new take.
Result<nlohmann::json> StageCapture(const StudioConfig& config, const std::string& source,
                                    const StudioCalibration& calibration,
                                    const std::filesystem::path& out) {
  ENSEMBLE_ASSIGN_OR_RETURN(auto reader, TakeReader::Open(source));
  std::shared_ptr<const TakeReader> take(std::move(reader));
  std::vector<std::unique_ptr<capture::Camera>> cameras;
  std::vector<capture::CameraSettings> settings;
  for (const CameraConfig& c : config.cameras) {
    ENSEMBLE_ASSIGN_OR_RETURN(auto camera, sim::SimCamera::Open(take, c.id, c.id));
    cameras.push_back(std::move(camera));
    settings.push_back(capture::CameraSettings::FromConfig(c, config.studio));
  }
  capture::PipelineOptions options;
  options.studio = config.studio;
  // The demo checks that nothing is lost, on whatever else the machine is doing: a set waits up to
  // 250 ms for its last frame (the studio's own deadline is for latency, bench/ measures it).
  options.studio.assembly_deadline_ms = std::max(options.studio.assembly_deadline_ms, 250);
  options.frames_endpoint = "inproc://demo-capture";
  options.record_dir = (out / "takes" / "captured").string();
  std::error_code ec;
  std::filesystem::remove_all(options.record_dir, ec);  // the demo's own output from an earlier run
  options.calibration = calibration;                    // recorded with the take
  ENSEMBLE_ASSIGN_OR_RETURN(
      auto pipeline, capture::CapturePipeline::Create(std::move(cameras), settings, options));
  ENSEMBLE_RETURN_IF_ERROR(pipeline->Start());
  std::this_thread::sleep_for(std::chrono::seconds(2));
  ENSEMBLE_ASSIGN_OR_RETURN(const capture::PipelineReport report, pipeline->Stop());
  ENSEMBLE_ASSIGN_OR_RETURN(const TakeScanReport verified, VerifyTake(report.take_dir));
  std::int64_t shed = 0, underruns = 0, triggers_missed = 0;
  for (const auto& c : report.cameras) {
    shed += c.frames_shed;
    underruns += c.health.frames_underrun;
    triggers_missed += c.health.triggers_missed;
  }
  std::cout << "      " << report.assembly.complete_sets << " complete and "
            << report.assembly.incomplete_sets << " incomplete frame sets from "
            << report.cameras.size() << " simulated cameras, " << shed << " frames shed, "
            << underruns << " underruns; recorded to " << report.take_dir << ", "
            << verified.records << " frames, checksums OK\n";
  if (report.frame_sets_not_recorded != 0) {
    std::cout
        << "      note: " << report.frame_sets_not_recorded
        << " frame sets not recorded: the recorder fell behind (a busy host or a slow disk)\n";
  }
  if (report.assembly.incomplete_sets != 0) {
    // Every loss is counted and named in the take; on a machine busy with other work two cores
    // may not keep up with 16 UXGA cameras, which is a figure to report, not a broken pipeline.
    std::cout << "      note: " << report.assembly.incomplete_sets
              << " sets incomplete (the take names the missing frames): "
              << report.assembly.late_frames << " frames late for their set, "
              << report.assembly.foreign_frames << " off their set's time, "
              << report.assembly.duplicate_frames << " duplicates, " << triggers_missed
              << " triggers missed; missing per camera:";
    for (const auto& [id, missing] : report.assembly.missing_per_camera)
      std::cout << " " << ToString(id) << " " << missing;
    std::cout << "\n";
  }
  if (verified.bad_records != 0 || report.assembly.complete_sets == 0) {
    return DataLoss("the live capture recorded damaged frames or no complete frame set");
  }
  return nlohmann::json{{"take", report.take_dir},
                        {"complete_sets", report.assembly.complete_sets},
                        {"incomplete_sets", report.assembly.incomplete_sets},
                        {"sets_not_recorded", report.frame_sets_not_recorded},
                        {"triggers_missed", triggers_missed},
                        {"frames_shed", shed},
                        {"underruns", underruns}};
}

// Stage: the empty studio recorded for the background models, then the first separately
// captured take reconstructed with the studio's calibration and checked against the simulator's
// truth, and the live-captured take reconstructed into meshes.
Result<nlohmann::json> StageReconstruct(const DemoOptions& options, const StudioConfig& config,
                                        const std::filesystem::path& out,
                                        const std::string& source_take,
                                        const std::string& captured_take,
                                        const std::string& calibration_path) {
  if (!options.reconstruct) {
    std::cout << "      skipped (--no-reconstruct)\n";
    return nlohmann::json{{"reconstruction", "skipped"}};
  }
  sim::SimOptions empty = StudioSimOptions(config, "empty", options.seed);
  empty.frames = 10;
  empty.write_silhouettes = empty.write_occupancy = empty.write_meshes = false;
  const std::string empty_dir = (out / "takes" / "empty").string();
  std::error_code ec;
  std::filesystem::remove_all(empty_dir, ec);
  ENSEMBLE_RETURN_IF_ERROR(sim::RenderTakes(empty, empty_dir, nullptr).status());
  std::cout << "      " << empty_dir << ": 10 frames of the empty studio (the background)\n";

  reconstruct::TakeReconstructOptions recon;
  recon.background_take = empty_dir;
  recon.calibration_path = calibration_path;
  // The truth's grid (the studio floor, 4 x 4 x 2.2 m at 1 cm), so the hull compares voxel for
  // voxel; the carver spends nothing on the empty part of it.
  recon.reconstruct.hull.grid = sim::StudioGrid(0.01);
  recon.write_silhouettes = true;
  auto last = std::chrono::steady_clock::now();
  auto progress = [&](std::int64_t done, std::int64_t total) {
    if (std::chrono::steady_clock::now() - last > std::chrono::seconds(5) || done == total) {
      last = std::chrono::steady_clock::now();
      std::cout << "      reconstructed " << done << "/" << total << " frame sets" << std::endl;
    }
  };
  const std::string source_out = (out / "reconstruction" / "A").string();
  std::filesystem::remove_all(source_out, ec);
  ENSEMBLE_ASSIGN_OR_RETURN(const reconstruct::TakeReconstructSummary source,
                            reconstruct::ReconstructTake(source_take, source_out, recon, progress));
  if (!source.failures.empty()) return Internal(source.failures.front());
  ENSEMBLE_ASSIGN_OR_RETURN(const reconstruct::TruthComparison truth,
                            reconstruct::CompareReconstructionWithTruth(source_take, source_out));
  std::cout << "      " << source_take << ": " << source.frames_done << " frame sets, "
            << 1e3 * source.median_frame_s << " ms each (hull + mesh "
            << 1e3 * source.median_hull_mesh_s
            << " ms); against the truth: silhouette IoU >= " << truth.worst_median_silhouette_iou
            << " (median per camera), hull IoU >= " << truth.worst_hull_iou << ", meshes "
            << (truth.all_meshes_watertight_and_manifold ? "watertight and manifold"
                                                         : "NOT all watertight and manifold")
            << "\n";
  if (truth.worst_median_silhouette_iou < 0.98 || !truth.all_meshes_watertight_and_manifold) {
    return Internal("the reconstruction of " + source_take + " misses the truth");
  }
  // Fewer than 8 views leave a hull far larger than the body: only a full studio is held to it.
  if (config.cameras.size() >= 8 && truth.worst_hull_iou < 0.9) {
    return Internal("the hull of " + source_take + " has IoU " +
                    std::to_string(truth.worst_hull_iou) + " against the truth (< 0.9)");
  }

  recon.write_silhouettes = false;
  recon.calibration_path.clear();  // the captured take carries the calibration it was recorded with
  const std::string captured_out = captured_take + "/results";
  ENSEMBLE_ASSIGN_OR_RETURN(
      const reconstruct::TakeReconstructSummary captured,
      reconstruct::ReconstructTake(captured_take, captured_out, recon, progress));
  std::cout << "      " << captured_take << ": " << captured.frames_done << " meshes in "
            << captured_out << "/meshes (" << captured.failures.size() << " frame sets failed)\n";
  if (captured.frames_done == 0) return Internal("no frame set of the captured take reconstructed");
  return nlohmann::json{{"source_take", source_take},
                        {"source_results", source_out},
                        {"median_frame_ms", 1e3 * source.median_frame_s},
                        {"median_hull_mesh_ms", 1e3 * source.median_hull_mesh_s},
                        {"worst_median_silhouette_iou", truth.worst_median_silhouette_iou},
                        {"worst_hull_iou", truth.worst_hull_iou},
                        {"captured_results", captured_out},
                        {"captured_meshes", captured.frames_done},
                        {"captured_failures", captured.failures}};
}

// Per actor of a take, how its estimated gaze compares with the truth.
struct GazeCheck {
  int frames = 0, confident = 0;
  std::vector<double> mean_gaze_error_deg;
};

Eigen::Vector3d JsonVec3(const nlohmann::json& j) {
  return {j.at(0).get<double>(), j.at(1).get<double>(), j.at(2).get<double>()};
}

Result<GazeCheck> CheckGazeAgainstTruth(const std::string& take, const std::string& actor) {
  std::ifstream gaze_file(take + "/gaze/gaze.json"), truth_file(take + "/truth/truth.json");
  if (!gaze_file || !truth_file) return NotFound("no gaze.json or truth.json in " + take);
  GazeCheck check;
  try {
    const nlohmann::json gaze = nlohmann::json::parse(gaze_file);
    const nlohmann::json truth = nlohmann::json::parse(truth_file);
    const auto& frames = gaze.at("frames");
    for (std::size_t f = 0; f < frames.size() && f < truth.at("frames").size(); ++f) {
      ++check.frames;
      for (const auto& a : frames[f].at("actors")) {
        if (a.at("actor") != actor || !(a.at("confidence").get<double>() > 0)) continue;
        for (const auto& t : truth.at("frames")[f].at("actors")) {
          if (t.at("actor") != actor) continue;
          ++check.confident;
          const Eigen::Vector3d truth_mean =
              (JsonVec3(t.at("gaze").at(0)) + JsonVec3(t.at("gaze").at(1))).normalized();
          const double c =
              std::clamp(JsonVec3(a.at("mean_gaze")).normalized().dot(truth_mean), -1.0, 1.0);
          check.mean_gaze_error_deg.push_back(std::acos(c) * 180 / std::numbers::pi);
        }
      }
    }
  } catch (const nlohmann::json::exception& e) {
    return DataLoss("the gaze of " + take + " does not read back: " + e.what());
  }
  return check;
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(std::lround(q * static_cast<double>(v.size() - 1)))];
}

// Stage: each separately captured actor's 3D gaze (`ensemble gaze`, reconstruct/gaze) from a
// light take of its whole performance through the studio's cameras, every gaze_frame_step-th
// frame, the simulator's truth meshes standing in for the reconstruction; checked against the
// truth. `gaze_files` gets each take's gaze.json (A, B) for the edit stage.
Result<nlohmann::json> StageGaze(const DemoOptions& options, const StudioConfig& config,
                                 const std::filesystem::path& out,
                                 std::vector<std::string>* gaze_files) {
  if (!options.gaze) {
    std::cout << "      skipped (--no-gaze): the edit stage uses the simulator's true gaze\n";
    return nlohmann::json{{"gaze", "skipped"}};
  }
  if (config.cameras.size() < kGazeMinCameras) {
    std::cout << "      skipped: faces are found by votes of at least " << kGazeMinCameras
              << " cameras round the actors, this studio has " << config.cameras.size()
              << "; the edit stage uses the simulator's true gaze\n";
    return nlohmann::json{{"gaze", "skipped: too few cameras"}};
  }
  sim::SimOptions sim = StudioSimOptions(config, options.scenario, options.seed);
  sim.actors = sim::ActorsMode::kSeparate;
  sim.frame_step = options.gaze_frame_step;
  sim.write_silhouettes = sim.write_occupancy = false;
  const sim::Scenario& scenario = *sim::FindScenario(options.scenario);
  const std::string dir = (out / "takes" / (options.scenario + "-gaze")).string();
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);  // the demo's own output from an earlier run
  auto last = std::chrono::steady_clock::now();
  ENSEMBLE_ASSIGN_OR_RETURN(
      const sim::RenderSummary rendered,
      sim::RenderTakes(sim, dir, [&](std::int64_t done, std::int64_t total) {
        if (std::chrono::steady_clock::now() - last > std::chrono::seconds(5) || done == total) {
          last = std::chrono::steady_clock::now();
          std::cout << "      rendered " << done << "/" << total << " frame sets" << std::endl;
        }
      }));
  const std::vector<sim::TakePlan> plans = sim::PlanTakes(scenario, sim);
  nlohmann::json actors = nlohmann::json::array();
  for (std::size_t t = 0; t < rendered.take_dirs.size() && t < plans.size(); ++t) {
    const std::string& take = rendered.take_dirs[t];
    const sim::TakePlan& plan = plans[t];
    // The scenarios look straight ahead for their first 0.9 s, and stand so before the action
    // starts: the frames to 0.8 s in calibrate the eyeballs.
    const double ahead_s = plan.offsets[plan.actors.front()].TakeTime(0.8);
    const int ahead_last = static_cast<int>(std::floor(ahead_s * scenario.fps / sim.frame_step));
    GazeFlags flags;
    flags.take_dir = take;
    flags.out_dir = take + "/gaze";
    flags.straight_ahead = "0-" + std::to_string(ahead_last);
    std::cout << "      " << take << ": " << plan.frame_count << " frames (every " << sim.frame_step
              << "th of the performance), straight ahead in 0-" << ahead_last << std::endl;
    const auto start = std::chrono::steady_clock::now();
    if (RunGaze(flags) != kExitOk) return Internal("ensemble gaze failed on " + take);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    ENSEMBLE_ASSIGN_OR_RETURN(const GazeCheck check, CheckGazeAgainstTruth(take, plan.name));
    const double median = Quantile(check.mean_gaze_error_deg, 0.5);
    const double p90 = Quantile(check.mean_gaze_error_deg, 0.9);
    std::cout << "      actor " << plan.name << ": a gaze on " << check.confident << " of "
              << check.frames << " frames; the mean gaze against the truth: median " << median
              << " deg, p90 " << p90 << " deg; " << seconds / std::max(check.frames, 1)
              << " s per frame\n";
    // A studio preview's bar, not the gaze's acceptance (bench/gaze measures that).
    if (2 * check.confident < check.frames || median > 15) {
      return Internal("the gaze of actor " + plan.name + " misses the truth: a gaze on " +
                      std::to_string(check.confident) + " of " + std::to_string(check.frames) +
                      " frames, median error " + std::to_string(median) + " deg");
    }
    gaze_files->push_back(take + "/gaze/gaze.json");
    actors.push_back({{"actor", plan.name},
                      {"take", take},
                      {"frames", check.frames},
                      {"with_gaze", check.confident},
                      {"mean_gaze_error_median_deg", median},
                      {"mean_gaze_error_p90_deg", p90},
                      {"seconds", seconds}});
  }
  return nlohmann::json{{"frame_step", sim.frame_step}, {"actors", actors}};
}

// The gaze of a light take (every `step`-th frame) spread over the full-rate take of
// `frame_count` frames, as `ensemble gaze --step` writes it: the frames between have confidence
// 0, and the editor fills them from their neighbours (FillGazeGaps).
Status SpreadGaze(const std::string& sparse_path, int step, std::int64_t frame_count,
                  const std::string& out_path) {
  std::ifstream in(sparse_path);
  if (!in) return NotFound("cannot read " + sparse_path);
  nlohmann::json gaze = nlohmann::json::parse(in, nullptr, false);
  if (!gaze.is_object() || !gaze.contains("frames") || !gaze.contains("actors")) {
    return DataLoss(sparse_path + " is not ensemble gaze's output");
  }
  const nlohmann::json sparse = gaze["frames"];
  nlohmann::json frames = nlohmann::json::array();
  for (std::int64_t f = 0; f < frame_count; ++f) {
    const std::int64_t s = f / step;
    if (f % step == 0 && s < static_cast<std::int64_t>(sparse.size())) {
      nlohmann::json frame = sparse[s];
      frame["frame"] = f;
      frames.push_back(frame);
      continue;
    }
    nlohmann::json actors = nlohmann::json::array();
    for (const auto& actor : gaze["actors"]) {
      actors.push_back({{"actor", actor}, {"confidence", 0.0}, {"failure", "not processed"}});
    }
    frames.push_back({{"frame", f}, {"actors", actors}});
  }
  gaze["frames"] = frames;
  gaze["frame_count"] = frame_count;
  gaze["options"]["step"] = step;
  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(out_path).parent_path(), ec);
  std::ofstream out(out_path);
  out << gaze.dump(1) << "\n";
  if (!out.flush()) return IoError("cannot write " + out_path);
  return Status::Ok();
}

// Stage: the two separately captured actors composed into one interaction by the edit spec the
// simulator writes for them, from a rough initial placement (the truth 0.2 m and 10° off), checked:
// every key segment's constraints hold in the output, and the dynamics are kept.
Result<nlohmann::json> StageEdit(const DemoOptions& options, const StudioConfig& config,
                                 const std::filesystem::path& out,
                                 const std::vector<std::string>& gaze_files) {
  // The editor reads the takes' truth (occupancy, gaze, meshes) and needs every key segment: the
  // whole scenario, whatever --frames is, rendered through two small cameras.
  sim::SimOptions sim = StudioSimOptions(config, options.scenario, options.seed);
  sim.actors = sim::ActorsMode::kSeparate;
  sim.rig.camera_count = 2;
  sim.rig.width_px = 64;
  sim.rig.height_px = 48;
  sim.write_silhouettes = false;
  const sim::Scenario& scenario = *sim::FindScenario(options.scenario);
  const std::string takes = (out / "takes" / (options.scenario + "-whole")).string();
  std::error_code ec;
  std::filesystem::remove_all(takes, ec);  // the demo's own output from an earlier run
  ENSEMBLE_ASSIGN_OR_RETURN(const sim::RenderSummary rendered,
                            sim::RenderTakes(sim, takes, nullptr));
  std::cout << "      the whole scenario's truth: " << rendered.frames_written << " frames in "
            << rendered.seconds << " s, " << takes << "\n";
  // The director's initial placement: the truth, 0.2 m and 10° off.
  const std::vector<sim::TakePlan> plans = sim::PlanTakes(scenario, sim);
  const sim::EditSpecBaseline guess = sim::TrueEditSpecBaseline(
      plans, 10, Eigen::Vector2d(0.2 * std::cos(0.7), 0.2 * std::sin(0.7)));
  ENSEMBLE_ASSIGN_OR_RETURN(const std::string spec_path,
                            sim::WriteEditSpec(scenario, plans, takes, guess));
  ENSEMBLE_ASSIGN_OR_RETURN(edit::EditSpec spec, edit::ReadEditSpec(spec_path));
  std::string gaze_source = "the simulator's truth";
  if (gaze_files.size() == 2 && rendered.take_dirs.size() == 2) {
    edit::TakeInputs* inputs[2] = {&spec.take_a, &spec.take_b};
    for (int t = 0; t < 2; ++t) {
      ENSEMBLE_ASSIGN_OR_RETURN(const TakeManifest manifest,
                                ReadTakeManifest(rendered.take_dirs[t]));
      const std::string path = rendered.take_dirs[t] + "/gaze/gaze.json";
      ENSEMBLE_RETURN_IF_ERROR(
          SpreadGaze(gaze_files[t], options.gaze_frame_step, manifest.frame_count, path));
      inputs[t]->gaze_path = path;
    }
    gaze_source = "the gaze stage's, every " + std::to_string(options.gaze_frame_step) +
                  "th frame, filled between";
  }
  std::cout << "      gazing cones from " << gaze_source << "\n";
  edit::EditOptions edit_options;
  edit_options.progress = [](const std::string& stage, int done, int total) {
    std::cout << "      " << stage << " " << done << "/" << total << std::endl;
  };
  const auto start = std::chrono::steady_clock::now();
  ENSEMBLE_ASSIGN_OR_RETURN(const edit::EditResult result, edit::RunEdit(spec, edit_options));
  const double edit_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const std::string edit_dir = (out / "edit").string();
  ENSEMBLE_RETURN_IF_ERROR(edit::WriteEditOutputs(spec, result, edit_dir));
  nlohmann::json segments = nlohmann::json::array();
  for (const edit::KeySegmentOutcome& k : result.key_segments) {
    std::cout << "      " << k.name << " (" << k.type << "): " << k.accepted_samples
              << " placements accepted of " << k.tests_run << " tested; the baseline "
              << (k.baseline_satisfied ? "satisfies it" : "violates it: " + k.baseline_failed)
              << "\n";
    if (!k.constraints_satisfied) {
      return Internal("key segment '" + k.name + "' fails in the output: " + k.failed);
    }
    segments.push_back({{"name", k.name},
                        {"accepted_samples", k.accepted_samples},
                        {"tests_run", k.tests_run},
                        {"baseline_satisfied", k.baseline_satisfied}});
  }
  for (const auto* m : {&result.metrics_a, &result.metrics_b}) {
    // The paper's Table 4 figures: the edit moves actors, not their dynamics.
    if (std::abs(m->avg_dotv) >= 2.0 || m->avg_dorv >= 0.25) {
      return Internal("the edit changed an actor's dynamics beyond Table 4's bounds: " +
                      m->ToJson().dump());
    }
  }
  std::cout << "      " << result.a.size() << " frames edited in " << edit_s << " s; report in "
            << edit_dir << "/report.html\n";
  if (result.gaze_frames_held_a + result.gaze_frames_held_b > 0) {
    std::cout << "      frames without an estimated gaze, filled from their neighbours: A "
              << result.gaze_frames_held_a << ", B " << result.gaze_frames_held_b << "\n";
  }
  return nlohmann::json{
      {"spec", spec_path},
      {"out", edit_dir},
      {"gaze", gaze_source},
      {"gaze_frames_filled", {result.gaze_frames_held_a, result.gaze_frames_held_b}},
      {"seconds", edit_s},
      {"frames", result.a.size()},
      {"key_segments", segments},
      {"A", result.metrics_a.ToJson()},
      {"B", result.metrics_b.ToJson()}};
}

int RunDemo(const DemoOptions& options) {
  const sim::Scenario* scenario = sim::FindScenario(options.scenario);
  if (scenario == nullptr || scenario->kind != sim::SceneKind::kInteraction) {
    std::cerr << "ensemble demo: '" << options.scenario
              << "' is not a two-actor scenario; use handshake, highfive, chambara or kungfu\n";
    return kExitUsage;
  }
  const std::filesystem::path out(options.out_dir);
  std::error_code ec;
  std::filesystem::create_directories(out, ec);
  if (ec) {
    std::cerr << "ensemble demo: cannot create '" << out.string() << "': " << ec.message() << "\n";
    return kExitFailure;
  }
  constexpr int kStages = 9;
  int stage = 0;
  nlohmann::json summary;
  // Runs one stage: its title, its result into the summary under `key`, or the failure.
  auto run = [&](const std::string& title, const char* key, auto&& fn) -> bool {
    Stage(++stage, kStages, title);
    auto result = fn();
    if (!result.ok()) {
      std::cerr << "ensemble demo: " << key << ": " << result.status().ToString() << "\n";
      return false;
    }
    summary[key] = *result;
    return true;
  };
  Stage(++stage, kStages, "studio config");
  auto config = StageConfig(options, out);
  if (!config.ok()) {
    std::cerr << "ensemble demo: " << config.status().message() << "\n";
    return kExitUsage;
  }
  std::vector<std::string> takes;
  std::vector<std::string> gaze_files;  // the gaze stage's, per take (A, B)
  StudioCalibration calibration;
  const bool passed =
      run("studio calibration from a ChArUco board take", "calibration",
          [&] { return StageCalibrate(options, *config, out, &calibration); }) &&
      run("simulated studio: '" + options.scenario + "', each actor captured separately", "takes",
          [&]() -> Result<std::vector<std::string>> {
            ENSEMBLE_ASSIGN_OR_RETURN(takes, StageSimulate(options, *config, out));
            return takes;
          }) &&
      run("takes verified: checksums, calibration, camera model", "verify",
          [&] { return StageVerify(takes); }) &&
      run("live capture: simulated cameras -> trigger index -> ZeroMQ -> assembly -> recorder",
          "capture", [&] { return StageCapture(*config, takes.front(), calibration, out); }) &&
      run("frame transport (wire format over ZeroMQ)", "transport",
          [&] { return StageTransport(takes.front()); }) &&
      run("reconstruction: silhouettes -> visual hull -> coloured meshes", "reconstruction",
          [&] {
            return StageReconstruct(options, *config, out, takes.front(),
                                    summary["capture"]["take"].get<std::string>(),
                                    options.calibrate ? (out / "calibration.yaml").string() : "");
          }) &&
      run("gaze: each actor's 3D gaze from the studio's views", "gaze",
          [&] { return StageGaze(options, *config, out, &gaze_files); }) &&
      run("edit: the separately captured actors composed into one interaction", "edit",
          [&] { return StageEdit(options, *config, out, gaze_files); });
  if (!passed) return kExitFailure;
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
  demo->add_option("--scenario", options->scenario, "The scenario the simulated actors perform")
      ->capture_default_str();
  demo->add_option("--frames", options->frames,
                   "Frames per separately captured take (0: the whole scenario)")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  demo->add_option("--seed", options->seed, "Seed of everything random")->capture_default_str();
  demo->add_option("--calib-frame-step", options->calib_frame_step,
                   "Render every N-th frame of the calibration board's path")
      ->check(CLI::Range(1, 50))
      ->capture_default_str();
  demo->add_flag(
      "--no-calibrate{false}", options->calibrate,
      "Skip the calibration stage: the later stages use the simulator's true calibration");
  demo->add_flag("--no-reconstruct{false}", options->reconstruct, "Skip the reconstruction stage");
  demo->add_flag("--no-gaze{false}", options->gaze,
                 "Skip the gaze stage: the editor uses the simulator's true gaze");
  demo->add_option("--gaze-frame-step", options->gaze_frame_step,
                   "The gaze stage's takes: every N-th frame of each actor's performance (the "
                   "editor fills the frames between)")
      ->check(CLI::Range(1, 50))
      ->capture_default_str();
  demo->callback([run, options] { *run = [options] { return RunDemo(*options); }; });
}

}  // namespace ensemble::apps
