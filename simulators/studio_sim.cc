#include "simulators/studio_sim.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>

#include <opencv2/imgcodecs.hpp>

#include "core/take.h"

namespace ensemble::sim {

namespace fs = std::filesystem;

namespace {
constexpr double kCaptureRadiusM = 1.7;

nlohmann::json Vec(const Eigen::Vector3d& v) {
  return {v.x(), v.y(), v.z()};
}

std::string FrameName(int frame, const char* extension) {
  char name[32];
  std::snprintf(name, sizeof(name), "%05d%s", frame, extension);
  return name;
}
}  // namespace

std::optional<ActorsMode> ActorsModeFromName(std::string_view name) {
  if (name == "both") return ActorsMode::kBoth;
  if (name == "A") return ActorsMode::kA;
  if (name == "B") return ActorsMode::kB;
  if (name == "separate") return ActorsMode::kSeparate;
  return std::nullopt;
}

Rigid3d CaptureOffset::world_from_scenario() const {
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(rotation_rad, Eigen::Vector3d::UnitZ())),
                 Eigen::Vector3d(translation_m.x(), translation_m.y(), 0));
}

bool CaptureOffset::IsIdentity() const {
  return rotation_rad == 0 && translation_m.isZero() && lead_s == 0 && speed == 1;
}

Status SimOptions::Validate() const {
  const Scenario* s = FindScenario(scenario);
  if (s == nullptr) {
    return InvalidArgument("unknown scenario '" + scenario + "'; known: " + ScenarioNames());
  }
  if (s->kind != SceneKind::kInteraction && actors != ActorsMode::kBoth) {
    return InvalidArgument("scenario '" + scenario +
                           "' has no actors; --actors applies to interactions");
  }
  if (frames < 0 || frames > 100000) return InvalidArgument("frames must be in 0..100000");
  if (frame_step < 1 || frame_step > 1000) return InvalidArgument("frame_step must be in 1..1000");
  if (!(voxel_m >= 0.002 && voxel_m <= 0.2))
    return InvalidArgument("voxel size must be in [0.002, 0.2] m");
  ENSEMBLE_RETURN_IF_ERROR(rig.Validate());
  for (const auto& o : given_offsets) {
    if (o && (!(o->speed >= 0.5 && o->speed <= 2.0) || o->lead_s < 0 || o->lead_s > 10 ||
              o->translation_m.norm() > 3.0)) {
      return InvalidArgument(
          "separate-capture offsets out of range: speed 0.5..2, lead 0..10 s, translation <= 3 m");
    }
  }
  if (IsBayer(pixel_format) && (rig.width_px % 2 || rig.height_px % 2)) {
    return InvalidArgument("Bayer images need an even width and height");
  }
  return Status::Ok();
}

std::vector<TakePlan> PlanTakes(const Scenario& scenario, const SimOptions& options) {
  const auto frames_for = [&](const CaptureOffset& o) {
    if (options.frames > 0) return options.frames;
    if (o.IsIdentity()) return scenario.frame_count;
    return static_cast<int>(
        std::ceil((o.lead_s + scenario.duration_s() / o.speed + 0.5) * scenario.fps));
  };
  std::vector<TakePlan> plans;
  if (options.actors != ActorsMode::kSeparate) {
    TakePlan plan;
    plan.name = options.actors == ActorsMode::kA   ? "A"
                : options.actors == ActorsMode::kB ? "B"
                                                   : "both";
    if (scenario.kind == SceneKind::kInteraction) {
      if (options.actors != ActorsMode::kB) plan.actors.push_back(0);
      if (options.actors != ActorsMode::kA) plan.actors.push_back(1);
    }
    plan.frame_step = options.frame_step;
    plan.frame_count = (frames_for(plan.offsets[0]) + plan.frame_step - 1) / plan.frame_step;
    plans.push_back(plan);
    return plans;
  }
  std::mt19937 rng(options.seed * 7919u + 17u);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  for (int actor = 0; actor < 2; ++actor) {
    TakePlan plan;
    plan.name = actor == 0 ? "A" : "B";
    plan.actors = {actor};
    CaptureOffset& o = plan.offsets[actor];
    if (options.given_offsets[actor]) {
      o = *options.given_offsets[actor];
      plan.frame_step = options.frame_step;
      plan.frame_count = (frames_for(o) + plan.frame_step - 1) / plan.frame_step;
      plans.push_back(plan);
      continue;
    }
    for (int attempt = 0; attempt < 10000; ++attempt) {
      o.rotation_rad = std::numbers::pi * unit(rng);
      o.translation_m = Eigen::Vector2d(1.5 * unit(rng), 1.5 * unit(rng));
      const Rigid3d world_from_scenario = o.world_from_scenario();
      bool inside = true;
      for (int k = 0; k <= 50 && inside; ++k) {
        const ActorPose pose = scenario.pose(actor, scenario.duration_s() * k / 50);
        inside = (world_from_scenario * pose.pelvis_in_world).head<2>().norm() < kCaptureRadiusM;
      }
      if (inside) break;
    }
    o.offset_s = unit(rng);
    o.lead_s = 1.0 + o.offset_s;  // a second of standing still before, so offsets stay >= 0
    o.speed = 1.0 + 0.15 * unit(rng);
    plan.frame_step = options.frame_step;
    plan.frame_count = (frames_for(o) + plan.frame_step - 1) / plan.frame_step;
    plans.push_back(plan);
  }
  return plans;
}

Primitive BoardPrimitive(SceneKind kind, const BoardPose& pose) {
  Primitive p;
  p.shape = Shape::kBox;
  p.owner = 2;
  p.part = 1;
  p.material.kind = MaterialKind::kBoard;
  if (kind == SceneKind::kCharuco) {
    const CharucoSpec spec;
    p.material.texture_id = 0;
    p.size = Eigen::Vector3d(spec.width_m() / 2, spec.height_m() / 2, kBoardThicknessM / 2);
  } else {
    const ColorChartSpec spec;
    p.material.texture_id = 1;
    p.size = Eigen::Vector3d(spec.width_m() / 2, spec.height_m() / 2, kBoardThicknessM / 2);
  }
  // The box's printed face is the board frame's z = 0 plane; its thickness lies behind (+z).
  p.world_from_local =
      Rigid3d(pose.world_from_board.rotation,
              pose.world_from_board * Eigen::Vector3d(p.size.x(), p.size.y(), p.size.z()));
  return p;
}

SceneFrame SampleScene(const Scenario& scenario, const TakePlan& plan, int frame) {
  SceneFrame scene;
  const double take_time = static_cast<double>(frame) * plan.frame_step / scenario.fps;
  if (scenario.board) {
    scene.board = scenario.board(take_time);
    scene.primitives.push_back(BoardPrimitive(scenario.kind, *scene.board));
  }
  for (int actor : plan.actors) {
    const CaptureOffset& o = plan.offsets[actor];
    const double t = o.ScenarioTime(take_time);
    ActorPose pose = scenario.pose(actor, t);
    // Move the whole performance: every world point of the pose goes through the offset.
    const Rigid3d m = o.world_from_scenario();
    pose.pelvis_in_world = m * pose.pelvis_in_world;
    pose.facing_rad += o.rotation_rad;
    for (int s = 0; s < 2; ++s) {
      pose.hand_in_world[s] = m * pose.hand_in_world[s];
      pose.foot_in_world[s] = m * pose.foot_in_world[s];
    }
    pose.gaze_target_in_world = m * pose.gaze_target_in_world;
    pose.sword_direction_in_world = m.rotation * pose.sword_direction_in_world;
    PosedActor posed =
        PoseActor(pose, scenario.appearance[actor], static_cast<std::uint8_t>(actor));
    scene.primitives.insert(scene.primitives.end(), posed.parts.begin(), posed.parts.end());
    scene.actor_ids.push_back(actor);
    scene.actors.push_back(std::move(posed));
    scene.scenario_time_s.push_back(t);
  }
  return scene;
}

Result<std::shared_ptr<const Textures>> LoadTextures() {
  auto textures = std::make_shared<Textures>();
  ENSEMBLE_ASSIGN_OR_RETURN(textures->face, LoadFaceTexture());
  textures->boards.push_back(MakeCharucoTexture(CharucoSpec()));
  textures->boards.push_back(MakeColorChartTexture(ColorChartSpec()));
  return std::shared_ptr<const Textures>(std::move(textures));
}

SimOptions ColorChartTakeOptions(int cameras, std::uint32_t seed) {
  SimOptions options;
  options.scenario = "colorchart";
  options.color_variation = true;
  options.seed = seed;
  options.rig.camera_count = cameras;
  options.rig.width_px = 800;
  options.rig.height_px = 600;
  options.rig.vertical_fov_deg = 32;
  options.rig.look_at_in_world = Eigen::Vector3d(0, 0, 1.4);
  options.write_silhouettes = options.write_occupancy = options.write_meshes = false;
  return options;
}

std::vector<ColorResponse> DrawColorResponses(int camera_count, std::uint32_t seed, bool vary) {
  std::vector<ColorResponse> responses(camera_count);
  if (!vary) return responses;
  std::mt19937 rng(seed * 31u + 5u);
  std::uniform_real_distribution<float> unit(-1.0f, 1.0f);
  for (ColorResponse& r : responses) {
    r.gain = Eigen::Vector3f(1 + 0.4f * unit(rng), 1 + 0.2f * unit(rng), 1 + 0.4f * unit(rng));
    r.gamma = 2.2f + 0.5f * unit(rng);
    Eigen::Matrix3f crosstalk = Eigen::Matrix3f::Identity();
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        if (i != j) crosstalk(i, j) = 0.15f * (unit(rng) + 1.0f) / 2;  // sensors differ this much
      }
      crosstalk(i, i) = 1.0f - crosstalk.row(i).sum() + 1.0f;  // rows sum to one: grey stays grey
    }
    r.mix = crosstalk;
    r.vignetting = 0.15f + 0.15f * (unit(rng) + 1) / 2;
  }
  return responses;
}

VoxelGridSpec StudioGrid(double voxel_m) {
  return VoxelGridSpec::Covering({-2.0, -2.0, 0.0}, {2.0, 2.0, 2.2}, voxel_m);
}

OccupancyGrid ComputeOccupancy(const std::vector<Primitive>& primitives, std::uint8_t owner,
                               const VoxelGridSpec& grid) {
  OccupancyGrid occ;
  occ.grid = grid;
  for (const Primitive& p : primitives) {
    if (p.owner != owner) continue;
    Eigen::Vector3d lo, hi;
    WorldBounds(p, &lo, &hi);
    std::array<int, 3> i0, i1;
    for (int a = 0; a < 3; ++a) {
      i0[a] = std::max(
          0, static_cast<int>(std::floor((lo[a] - grid.origin_in_world[a]) / grid.voxel_m - 0.5)));
      i1[a] = std::min(
          grid.dims[a] - 1,
          static_cast<int>(std::ceil((hi[a] - grid.origin_in_world[a]) / grid.voxel_m - 0.5)));
    }
    for (int k = i0[2]; k <= i1[2]; ++k) {
      for (int j = i0[1]; j <= i1[1]; ++j) {
        for (int i = i0[0]; i <= i1[0]; ++i) {
          if (Contains(p, grid.Centre(i, j, k))) {
            occ.occupied.push_back(grid.Linear(i, j, k));
            occ.labels.push_back(p.part);
          }
        }
      }
    }
  }
  occ.Normalize();
  return occ;
}

TriangleMesh ActorMesh(const PosedActor& actor) {
  TriangleMesh mesh;
  for (const Primitive& p : actor.parts)
    mesh.Append(Tessellate(p, p.size.maxCoeff() < 0.03 ? 10 : 20));
  return mesh;
}

namespace {

nlohmann::json OffsetJson(const CaptureOffset& o) {
  return {{"rotation_rad", o.rotation_rad},
          {"translation_m", {o.translation_m.x(), o.translation_m.y()}},
          {"time_offset_s", o.offset_s},
          {"speed", o.speed},
          {"lead_s", o.lead_s},
          {"meaning",
           "take time T shows scenario time (T - lead_s) * speed; world = Rz(rotation) * scenario "
           "+ translation"}};
}

nlohmann::json ColorResponseJson(const std::vector<ColorResponse>& responses,
                                 const StudioCalibration& calib) {
  nlohmann::json out = nlohmann::json::array();
  for (std::size_t i = 0; i < responses.size(); ++i) {
    const ColorResponse& r = responses[i];
    nlohmann::json mix = nlohmann::json::array();
    for (int row = 0; row < 3; ++row) mix.push_back({r.mix(row, 0), r.mix(row, 1), r.mix(row, 2)});
    out.push_back({{"camera", calib.cameras[i].id.value()},
                   {"gain", {r.gain.x(), r.gain.y(), r.gain.z()}},
                   {"mix", mix},
                   {"gamma", r.gamma},
                   {"vignetting", r.vignetting},
                   {"model",
                    "dn = 255 * clamp(exposure * (1 - vignetting * (r/r_corner)^4) * diag(gain) * "
                    "mix * rgb_linear)^(1/gamma)"}});
  }
  return out;
}

}  // namespace

Result<RenderSummary> RenderTakes(const SimOptions& options, const std::string& out_dir,
                                  const std::function<void(std::int64_t, std::int64_t)>& progress) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  const Scenario& scenario = *FindScenario(options.scenario);
  const std::vector<TakePlan> plans = PlanTakes(scenario, options);
  ENSEMBLE_ASSIGN_OR_RETURN(const StudioCalibration calibration, MakeRingRig(options.rig));
  ENSEMBLE_ASSIGN_OR_RETURN(const auto textures, LoadTextures());
  const std::vector<ColorResponse> responses =
      DrawColorResponses(options.rig.camera_count, options.seed, options.color_variation);
  LookOptions look = options.look;
  look.seed = options.seed;
  const Renderer renderer(calibration, responses, look, textures);
  const int cameras = renderer.camera_count();
  const VoxelGridSpec grid = StudioGrid(options.voxel_m);

  std::int64_t total = 0, done = 0;
  for (const auto& plan : plans) total += plan.frame_count;
  RenderSummary summary;
  const auto start = std::chrono::steady_clock::now();
  for (const TakePlan& plan : plans) {
    const std::string dir = options.actors == ActorsMode::kSeparate
                                ? (fs::path(out_dir) / plan.name).string()
                                : out_dir;
    TakeManifest manifest;
    manifest.studio_name = "sim-studio";
    manifest.fps = scenario.fps / plan.frame_step;
    manifest.frame_count = plan.frame_count;
    manifest.source = "sim";
    for (const Camera& cam : calibration.cameras) {
      manifest.cameras.push_back(
          {cam.id, cam.intrinsics.width_px, cam.intrinsics.height_px, options.pixel_format, 0, {}});
    }
    manifest.extra = {{"scenario", scenario.name}, {"actors", plan.name}, {"seed", options.seed}};
    const int floor_first =
        (scenario.floor_first_frame + plan.frame_step - 1) / plan.frame_step;  // in take frames
    if (scenario.floor_first_frame >= 0 && floor_first < plan.frame_count) {
      // What an operator notes on set: the frames where the board lay on the floor.
      manifest.extra["floor_frames"] = {floor_first, plan.frame_count - 1};
    }
    ENSEMBLE_ASSIGN_OR_RETURN(auto writer, TakeWriter::Create(dir, manifest, &calibration));
    const fs::path truth = fs::path(dir) / "truth";
    std::error_code ec;
    fs::create_directories(truth, ec);
    ENSEMBLE_RETURN_IF_ERROR(WriteCalibration(calibration, (truth / "calibration.yaml").string()));
    std::ofstream(truth / "color_response.json")
        << ColorResponseJson(responses, calibration).dump(2) << "\n";
    if (options.write_silhouettes) {
      for (const Camera& cam : calibration.cameras)
        fs::create_directories(truth / "silhouettes" / ToString(cam.id), ec);
    }
    for (int actor : plan.actors) {
      const std::string name = actor == 0 ? "A" : "B";
      if (options.write_occupancy) fs::create_directories(truth / "occupancy" / name, ec);
      if (options.write_meshes) fs::create_directories(truth / "meshes" / name, ec);
    }
    if (ec) return IoError("cannot create '" + truth.string() + "': " + ec.message());

    nlohmann::json frames_json = nlohmann::json::array();
    std::vector<Image> images(cameras);
    std::vector<std::vector<std::uint8_t>> labels(cameras);
    std::vector<Status> camera_status(cameras);
    const std::int64_t period_ns =
        static_cast<std::int64_t>(std::llround(1e9 * plan.frame_step / scenario.fps));
    for (int f = 0; f < plan.frame_count; ++f) {
      const SceneFrame scene = SampleScene(scenario, plan, f);
      ParallelFor(cameras, options.threads, [&](int c) {
        renderer.Render(c, scene.primitives, f, options.pixel_format, &images[c], &labels[c]);
        camera_status[c] = Status::Ok();
        if (options.write_silhouettes) {
          const cv::Mat label_mat(images[c].height_px(), images[c].width_px(), CV_8UC1,
                                  labels[c].data());
          const std::string path =
              (truth / "silhouettes" / ToString(calibration.cameras[c].id) / FrameName(f, ".png"))
                  .string();
          if (!cv::imwrite(path, label_mat, {cv::IMWRITE_PNG_COMPRESSION, 1})) {
            camera_status[c] = IoError("cannot write '" + path + "'");
          }
        }
      });
      for (const Status& s : camera_status) ENSEMBLE_RETURN_IF_ERROR(s);
      for (int c = 0; c < cameras; ++c) {
        Frame frame;
        frame.meta.camera_id = calibration.cameras[c].id;
        frame.meta.trigger_index = TriggerIndex(f);
        frame.meta.camera_frame_id = static_cast<std::uint64_t>(f + 1);
        frame.meta.device_ns = DeviceNs(f * period_ns);
        frame.meta.host_ns = HostNs(f * period_ns);
        frame.meta.exposure_us = 1000;
        frame.image = std::move(images[c]);
        ENSEMBLE_RETURN_IF_ERROR(writer->Append(FrameIndex(f), frame));
        images[c] = std::move(frame.image);
      }
      nlohmann::json frame_json = {{"frame", f}};
      nlohmann::json actors_json = nlohmann::json::array();
      for (std::size_t a = 0; a < scene.actors.size(); ++a) {
        const PosedActor& p = scene.actors[a];
        const std::string name = scene.actor_ids[a] == 0 ? "A" : "B";
        actors_json.push_back(
            {{"actor", name},
             {"scenario_time_s", scene.scenario_time_s[a]},
             {"root", Vec(p.root_in_world)},
             {"facing_rad", p.facing_rad},
             {"head_centre", Vec(p.head_centre_in_world)},
             {"head_forward", Vec(p.head_forward_in_world)},
             {"face_symmetry_normal", Vec(p.head_left_in_world)},
             {"eye_centres", {Vec(p.eye_centre_in_world[0]), Vec(p.eye_centre_in_world[1])}},
             {"gaze", {Vec(p.gaze_in_world[0]), Vec(p.gaze_in_world[1])}}});
        if (options.write_occupancy) {
          const OccupancyGrid occ = ComputeOccupancy(
              scene.primitives, static_cast<std::uint8_t>(scene.actor_ids[a]), grid);
          ENSEMBLE_RETURN_IF_ERROR(
              WriteOccupancy(occ, (truth / "occupancy" / name / FrameName(f, ".occ")).string()));
        }
        if (options.write_meshes) {
          ENSEMBLE_RETURN_IF_ERROR(
              WritePly(ActorMesh(p), (truth / "meshes" / name / FrameName(f, ".ply")).string()));
        }
      }
      frame_json["actors"] = actors_json;
      if (scene.board) {
        const Eigen::Matrix3d r = scene.board->world_from_board.RotationMatrix();
        frame_json["board"] = {
            {"rotation_world_from_board", {Vec(r.row(0)), Vec(r.row(1)), Vec(r.row(2))}},
            {"translation_world_from_board", Vec(scene.board->world_from_board.translation)}};
      }
      frames_json.push_back(frame_json);
      ++done;
      ++summary.frames_written;
      if (progress) progress(done, total);
    }
    ENSEMBLE_RETURN_IF_ERROR(writer->Finalize());

    nlohmann::json segments = nlohmann::json::array();
    for (const KeySegment& k : scenario.key_segments) {
      nlohmann::json seg = {{"type", k.type},
                            {"part_a", std::string(BodyPartName(k.part_a))},
                            {"part_b", std::string(BodyPartName(k.part_b))},
                            {"scenario_frames", {k.start_frame, k.end_frame}},
                            {"contact_frame", k.contact_frame}};
      for (int actor : plan.actors) {
        const CaptureOffset& o = plan.offsets[actor];
        auto take_frame = [&](int scenario_frame) {
          return static_cast<int>(std::lround(o.TakeTime(scenario_frame / scenario.fps) *
                                              scenario.fps / plan.frame_step));
        };
        seg[actor == 0 ? "take_frames_A" : "take_frames_B"] = {take_frame(k.start_frame),
                                                               take_frame(k.end_frame)};
      }
      segments.push_back(seg);
    }
    nlohmann::json actors = nlohmann::json::array();
    for (int actor : plan.actors) {
      actors.push_back(
          {{"actor", actor == 0 ? "A" : "B"}, {"offset", OffsetJson(plan.offsets[actor])}});
    }
    nlohmann::json labels_json = nlohmann::json::object();
    for (int i = 1; i < kBodyPartCount; ++i)
      labels_json[std::string(BodyPartName(static_cast<BodyPart>(i)))] = i;
    const nlohmann::json truth_json = {
        {"scenario", scenario.name},
        {"description", scenario.description},
        {"fps", scenario.fps / plan.frame_step},
        {"scenario_frames", scenario.frame_count},
        {"take", plan.name},
        {"frame_count", plan.frame_count},
        {"actors", actors},
        {"key_segments", segments},
        {"part_labels", labels_json},
        {"silhouette_label", "0 background, owner * 32 + part (A = 0, B = 1, board = 2)"},
        {"voxel_grid",
         {{"origin", Vec(grid.origin_in_world)}, {"voxel_m", grid.voxel_m}, {"dims", grid.dims}}},
        {"frames", frames_json}};
    std::ofstream(truth / "truth.json") << truth_json.dump(1) << "\n";
    summary.take_dirs.push_back(dir);
  }
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace ensemble::sim
