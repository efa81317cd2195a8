// `ensemble gaze`: a recorded take's actors' 3D gaze per frame (reconstruct/gaze), written as
// OUT/gaze.json in the schema of the simulator's truth.json plus a per-actor confidence, which
// `ensemble edit` reads in its place.
//
//   take (views + calibration) + meshes (--recon, or the simulator's truth meshes)
//     ──straight-ahead frames──► GazeEstimator::Observe ──► each actor's reference face
//     ──RegisterEyeAnchors onto it──► CalibrateEyeballs per actor
//     ──every frame first..last──► Observe ──► faces assigned to actors ──► RegisterEyeAnchors
//     ──► GazeFromObservation
#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "apps/gaze_common.h"
#include "core/calibration_io.h"
#include "core/image.h"
#include "core/mesh.h"
#include "core/take.h"
#include "reconstruct/gaze/gaze_estimator.h"

namespace ensemble::apps {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

int Fail(const Status& status) {
  std::cerr << "ensemble gaze: " << status.message() << "\n";
  return status.code() == StatusCode::kInvalidArgument ? kExitUsage : kExitFailure;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

Status WriteAtomically(const nlohmann::json& j, const fs::path& path) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    if (!out) return IoError("cannot write '" + tmp.string() + "'");
    out << j.dump(1) << "\n";
    out.flush();
    if (!out) return IoError("cannot write '" + tmp.string() + "'");
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec)
    return IoError("cannot rename '" + tmp.string() + "' to '" + path.string() +
                   "': " + ec.message());
  return Status::Ok();
}

}  // namespace

int RunGaze(const GazeFlags& flags) {
  const Clock::time_point start = Clock::now();
  // Flags first: nothing is read before they are known good.
  if (flags.step < 1)
    return Fail(InvalidArgument("--step " + std::to_string(flags.step) + ": must be at least 1"));
  if (flags.first < 0)
    return Fail(InvalidArgument("--first " + std::to_string(flags.first) + ": must be at least 0"));
  if (flags.last < -1)
    return Fail(
        InvalidArgument("--last " + std::to_string(flags.last) + ": must be a frame or -1"));
  if (flags.last >= 0 && flags.last < flags.first) {
    return Fail(InvalidArgument("--last " + std::to_string(flags.last) + " is before --first " +
                                std::to_string(flags.first)));
  }
  Result<std::pair<std::int64_t, std::int64_t>> ahead_range =
      ParseFrameRange(flags.straight_ahead, "--straight-ahead");
  if (!ahead_range.ok()) return Fail(ahead_range.status());
  gaze::GazeEstimatorOptions options;
  options.frontal_image.pixels_per_mm = flags.px_per_mm;
  if (flags.iris_depth == "surface") {
    options.iris_depth = gaze::IrisDepth::kOnSurface;
  } else if (flags.iris_depth != "eyeball") {
    return Fail(
        InvalidArgument("--iris-depth '" + flags.iris_depth + "': expected eyeball or surface"));
  }
  if (Status s = options.Validate(); !s.ok()) {
    return Fail(InvalidArgument("--px-per-mm: " + s.message()));
  }

  Result<std::unique_ptr<TakeReader>> reader = TakeReader::Open(flags.take_dir);
  if (!reader.ok()) return Fail(reader.status());
  const TakeManifest& manifest = (*reader)->manifest();
  const std::int64_t frame_count = manifest.frame_count;
  if (frame_count <= 0)
    return Fail(FailedPrecondition("the take " + flags.take_dir + " has no frames"));

  StudioCalibration calibration;
  if (!flags.calib_path.empty()) {
    Result<StudioCalibration> read = ReadCalibration(flags.calib_path);
    if (!read.ok()) return Fail(read.status());
    calibration = std::move(*read);
  } else {
    Result<StudioCalibration> stored = (*reader)->ReadCalibration();
    if (!stored.ok()) {
      return Fail(FailedPrecondition("the take " + flags.take_dir +
                                     " has no calibration.yaml: give one with --calib (" +
                                     stored.status().message() + ")"));
    }
    calibration = std::move(*stored);
  }
  std::vector<const Camera*> cameras;
  for (const Camera& camera : calibration.cameras) {
    if (manifest.Find(camera.id) != nullptr) cameras.push_back(&camera);
  }
  if (cameras.empty()) {
    return Fail(
        FailedPrecondition("no camera of the calibration is in the take " + flags.take_dir));
  }

  Result<GazeMeshSource> meshes = GazeMeshSource::Create(flags.take_dir, flags.recon_dir);
  if (!meshes.ok()) return Fail(meshes.status());

  const std::int64_t first = flags.first;
  const std::int64_t last = flags.last < 0 ? frame_count - 1 : flags.last;
  if (first >= frame_count) {
    return Fail(InvalidArgument("--first " + std::to_string(first) + ": the take has " +
                                std::to_string(frame_count) + " frames"));
  }
  if (last >= frame_count) {
    return Fail(InvalidArgument("--last " + std::to_string(last) + ": the take has " +
                                std::to_string(frame_count) + " frames"));
  }
  const std::int64_t ahead_first = ahead_range->first;
  const std::int64_t ahead_last = std::min(ahead_range->second, frame_count - 1);
  if (ahead_first >= frame_count) {
    return Fail(InvalidArgument("--straight-ahead " + flags.straight_ahead + ": the take has " +
                                std::to_string(frame_count) + " frames"));
  }
  if (ahead_last < ahead_range->second) {
    std::fprintf(stderr,
                 "ensemble gaze: warning: --straight-ahead %s ends after the take's last "
                 "frame %lld; using %lld-%lld\n",
                 flags.straight_ahead.c_str(), static_cast<long long>(frame_count - 1),
                 static_cast<long long>(ahead_first), static_cast<long long>(ahead_last));
  }

  // Actors: the truth's, else take.json's single actor, else named by face order.
  TakeActors take_actors = ChooseTakeActors(flags.take_dir, manifest);
  const std::vector<std::string>& actors = take_actors.actors;
  const std::string& naming = take_actors.naming;

  // Each frame's face search starts from the frame observed before, `step` frames back at the
  // take's rate: the farther back, the farther a head may have moved (a light take of every 8th
  // frame leaves 0.32 s), so the search round a hint widens beyond one 25 Hz frame's, up to
  // 25 cm (wider crops cost nearly a full search, and lost a face in the demo's every-25th take),
  // and the symmetry plane is searched afresh when the last one is too old to track.
  constexpr double kHeadSpeed_m_per_s = 0.5, kMaxHintRadius_m = 0.25;
  const double gap_s = flags.step / std::max(manifest.fps, 1e-3);
  options.face_area.hint_radius_m = std::clamp(
      options.face_area.hint_radius_m + kHeadSpeed_m_per_s * (gap_s - 1.0 / 25),
      options.face_area.hint_radius_m, std::max(kMaxHintRadius_m, options.face_area.hint_radius_m));
  options.track_symmetry_plane =
      gap_s <= gaze::GazeEstimatorOptions::kMaxTrackedPlaneAgeFrames / 25.0 + 1e-9;
  Result<gaze::GazeEstimator> estimator = gaze::GazeEstimator::Create(options);
  if (!estimator.ok()) return Fail(estimator.status());

  std::vector<std::int64_t> ahead_frames, main_frames;
  for (std::int64_t f = ahead_first; f <= ahead_last; ++f) ahead_frames.push_back(f);
  for (std::int64_t f = first; f <= last; f += flags.step) main_frames.push_back(f);
  std::vector<std::int64_t> order = ahead_frames;
  for (std::int64_t f : main_frames) {
    if (f < ahead_first || f > ahead_last) order.push_back(f);
  }
  const std::set<std::int64_t> wanted(main_frames.begin(), main_frames.end());

  std::vector<gaze::GazeStepTimes> times;
  std::vector<double> read_s, frame_s;
  std::int64_t done = 0, frames_failed = 0;
  auto last_print = start - std::chrono::seconds(10);
  const auto run_start = Clock::now();

  std::vector<gaze::FaceHint> hints;  // the last observed frame's faces
  auto observe = [&](std::int64_t f) {
    const Clock::time_point t0 = Clock::now();
    Observed out =
        ObserveTakeFrame(**reader, cameras, *meshes, *estimator, &take_actors, f, &hints);
    if (out.read_s) read_s.push_back(*out.read_s);
    if (!out.status.ok()) return out;
    times.push_back(out.observation.times);
    frame_s.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
    return out;
  };
  auto progress = [&](std::int64_t f, const Observed& o, bool ahead) {
    ++done;
    if (!o.status.ok()) ++frames_failed;
    const auto now = Clock::now();
    if (now - last_print < std::chrono::seconds(1) &&
        done != static_cast<std::int64_t>(order.size()))
      return;
    last_print = now;
    const double per_frame = std::chrono::duration<double>(now - run_start).count() / done;
    if (o.status.ok()) {
      std::fprintf(stderr, "gaze: frame %lld%s %lld/%zu, %zu faces, %.1f s per frame\n",
                   static_cast<long long>(f), ahead ? " (straight ahead)" : "",
                   static_cast<long long>(done), order.size(), o.observation.faces.size(),
                   per_frame);
    } else {
      std::fprintf(stderr, "gaze: frame %lld%s %lld/%zu failed: %s, %.1f s per frame\n",
                   static_cast<long long>(f), ahead ? " (straight ahead)" : "",
                   static_cast<long long>(done), order.size(), o.status.message().c_str(),
                   per_frame);
    }
  };

  // 1.-3. The straight-ahead frames observed, each actor's reference face and eyeballs.
  GazeActorCalibration actor_calibration = CalibrateGazeActors(
      ahead_frames, observe,
      [&](std::int64_t f, const Observed& o) {
        progress(f, o, true);
        if (!o.status.ok()) {
          std::fprintf(stderr, "ensemble gaze: frame %lld: %s\n", static_cast<long long>(f),
                       o.status.message().c_str());
        }
      },
      take_actors, options, ahead_first, ahead_last, "ensemble gaze");
  std::map<std::int64_t, Observed>& ahead_observed = actor_calibration.ahead_observed;
  auto register_anchors = [&](const std::string& actor, gaze::FaceObservation* face) {
    actor_calibration.RegisterAnchors(actor, face);
  };
  auto eyeballs_of = [&](const std::string& actor) -> const ActorEyeballs& {
    return actor_calibration.EyeballsOf(actor);
  };

  // 4. Every wanted frame's gaze.
  std::map<std::int64_t, std::map<std::string, ActorGaze>> results;
  std::map<std::int64_t, std::string> frame_failure;
  auto record = [&](std::int64_t f, const Observed& o) {
    if (!o.status.ok()) {
      frame_failure[f] = o.status.message();
      return;
    }
    auto& r = results[f];
    for (const auto& [actor, face] : o.assigned) {
      gaze::FaceObservation registered = o.observation.faces[face];
      register_anchors(actor, &registered);
      r[actor] = GazeOf(registered, eyeballs_of(actor).models, options.iris_depth);
    }
  };
  for (const auto& [f, o] : ahead_observed) {
    if (wanted.count(f)) record(f, o);
  }
  ahead_observed.clear();
  for (std::size_t i = ahead_frames.size(); i < order.size(); ++i) {
    const std::int64_t f = order[i];
    const Observed o = observe(f);
    progress(f, o, false);
    record(f, o);
  }

  // 5. gaze.json: every frame, every actor.
  std::map<std::string, int> confident;
  nlohmann::json frames_json = nlohmann::json::array();
  for (std::int64_t f = 0; f < frame_count; ++f) {
    nlohmann::json actors_json = nlohmann::json::array();
    const auto rf = results.find(f);
    for (const std::string& actor : actors) {
      ActorGaze a;
      if (!wanted.count(f)) {
        a.failure = "not processed";
      } else if (const auto ff = frame_failure.find(f); ff != frame_failure.end()) {
        a.failure = ff->second;
      } else if (rf == results.end() || !rf->second.count(actor)) {
        a.failure = "no face found for this actor";
      } else {
        a = rf->second.at(actor);
      }
      if (a.confidence > 0) ++confident[actor];
      actors_json.push_back(ActorGazeJson(actor, a));
    }
    frames_json.push_back({{"frame", f}, {"actors", actors_json}});
  }
  nlohmann::json eyeballs_json = nlohmann::json::object();
  for (const std::string& actor : actors) {
    const ActorEyeballs& e = eyeballs_of(actor);
    eyeballs_json[actor] = {{"calibrated", e.calibrated},
                            {"straight_ahead_faces", e.observations},
                            {"message", e.message},
                            {"iris_fit", e.iris_fit},
                            {"eyes", {EyeballJson(e.models[0]), EyeballJson(e.models[1])}}};
  }
  std::vector<double> face_area, feature_points, symmetry_plane, frontal_image, eye_features, total;
  for (const gaze::GazeStepTimes& t : times) {
    face_area.push_back(1e3 * t.face_area_s);
    feature_points.push_back(1e3 * t.feature_points_s);
    symmetry_plane.push_back(1e3 * t.symmetry_plane_s);
    frontal_image.push_back(1e3 * t.frontal_image_s);
    eye_features.push_back(1e3 * t.eye_features_s);
    total.push_back(1e3 * t.Total());
  }
  std::vector<double> read_ms, frame_ms;
  for (double s : read_s) read_ms.push_back(1e3 * s);
  for (double s : frame_s) frame_ms.push_back(1e3 * s);
  const nlohmann::json timing = {{"read", Median(read_ms)},
                                 {"face_area", Median(face_area)},
                                 {"feature_points", Median(feature_points)},
                                 {"symmetry_plane", Median(symmetry_plane)},
                                 {"frontal_image", Median(frontal_image)},
                                 {"eye_features", Median(eye_features)},
                                 {"steps_total", Median(total)},
                                 {"frame", Median(frame_ms)}};
  const fs::path out_dir =
      flags.out_dir.empty() ? fs::path(flags.take_dir) / "gaze" : fs::path(flags.out_dir);
  nlohmann::json out = {
      {"source", "ensemble gaze"},
      {"take", flags.take_dir},
      {"fps", manifest.fps},
      {"frame_count", frame_count},
      {"actors", actors},
      {"options",
       {{"meshes", meshes->description()},
        {"calibration", flags.calib_path.empty()
                            ? (fs::path(flags.take_dir) / "calibration.yaml").string()
                            : flags.calib_path},
        {"cameras", cameras.size()},
        {"first", first},
        {"last", last},
        {"step", flags.step},
        {"straight_ahead", {ahead_first, ahead_last}},
        {"actor_naming", naming},
        {"pixels_per_mm", options.frontal_image.pixels_per_mm},
        {"iris_depth", flags.iris_depth},
        {"eye_locator",
         options.eye_features.locator == gaze::EyeLocator::kDarkBlob ? "dark_blob" : "edges"}}},
      {"eyeballs", eyeballs_json},
      {"timing_ms", timing},
      {"frames", frames_json}};
  // The simulator's part labels, so that an edit spec naming parts reads this file as it reads
  // truth.json.
  if (std::ifstream truth_file(fs::path(flags.take_dir) / "truth" / "truth.json"); truth_file) {
    const nlohmann::json truth = nlohmann::json::parse(truth_file, nullptr, false);
    if (truth.is_object() && truth.contains("part_labels"))
      out["part_labels"] = truth["part_labels"];
  }
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) return Fail(IoError("cannot create '" + out_dir.string() + "': " + ec.message()));
  if (Status s = WriteAtomically(out, out_dir / "gaze.json"); !s.ok()) return Fail(s);

  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  std::printf("gaze: %lld frames processed (%lld failed) of %lld in %.1f s, into %s\n",
              static_cast<long long>(done), static_cast<long long>(frames_failed),
              static_cast<long long>(frame_count), seconds,
              (out_dir / "gaze.json").string().c_str());
  for (const std::string& actor : actors) {
    std::printf("  actor %s: a confident gaze in %d of %zu frames, eyeballs %s\n", actor.c_str(),
                confident[actor], main_frames.size(),
                eyeballs_of(actor).calibrated ? "calibrated" : "typical (not calibrated)");
  }
  std::printf(
      "  median ms per frame: read %.0f, face area %.0f, feature points %.0f, symmetry plane "
      "%.0f, frontal image %.0f, eye features %.0f\n",
      Median(read_ms), Median(face_area), Median(feature_points), Median(symmetry_plane),
      Median(frontal_image), Median(eye_features));
  return kExitOk;
}

void RegisterGazeCommand(CLI::App& app, RunFn* run) {
  auto flags = std::make_shared<GazeFlags>();
  CLI::App* cmd = app.add_subcommand(
      "gaze",
      "Estimate every actor's 3D gaze per frame of a recorded take (the paper's Section 3): faces "
      "found on each frame's mesh, a face frame, a virtual frontal image, the eyes; each actor's "
      "eyeballs calibrated from the --straight-ahead frames. Writes OUT/gaze.json in the schema "
      "of the simulator's truth.json (frames[f].actors[]: actor, confidence (0: no gaze), "
      "eye_centres and gaze (left, right; world frame), mean_gaze, eyes_midpoint, face_centre, "
      "failure) for every frame of the take, plus eyeballs (per actor: the models and iris_fit, "
      "how its irises were found), options and timing_ms; `ensemble "
      "edit` reads it as a take's gaze. Slow: seconds per frame");
  cmd->add_option("--take", flags->take_dir, "The take (views and calibration.yaml)")->required();
  cmd->add_option("--recon", flags->recon_dir,
                  "Output of `ensemble reconstruct` (its meshes/FFFFF.ply); default: the "
                  "simulator's truth meshes TAKE/truth/meshes/ACTOR/FFFFF.ply");
  cmd->add_option("--calib", flags->calib_path,
                  "Studio calibration (OpenCV YAML; default: the take's calibration.yaml)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", flags->out_dir, "Output directory for gaze.json (default: TAKE/gaze)");
  cmd->add_option("--first", flags->first, "First frame")->capture_default_str();
  cmd->add_option("--last", flags->last, "Last frame, inclusive (-1: the take's last)")
      ->capture_default_str();
  cmd->add_option("--step", flags->step,
                  "Every N-th frame (the others are listed with confidence 0, \"not processed\"). "
                  "Each frame's face search starts near the last processed frame's faces, wider "
                  "for larger steps")
      ->capture_default_str();
  cmd->add_option("--straight-ahead", flags->straight_ahead,
                  "FIRST-LAST: frames in which every actor looks straight ahead at a mark at "
                  "eye height (a level gaze), to calibrate the eyeballs (always processed, even "
                  "outside --first..--last; the "
                  "simulator's scenarios do so for 0.8 s). When the calibration fails the "
                  "typical eyeball stands in (gaze.json: eyeballs.ACTOR.calibrated false)")
      ->capture_default_str();
  cmd->add_option("--px-per-mm", flags->px_per_mm, "Resolution of the virtual frontal face image")
      ->capture_default_str();
  cmd->add_option("--iris-depth", flags->iris_depth,
                  "The iris centre in 3D: eyeball (on the eyeball sphere) or surface (on the face "
                  "surface, the paper's)")
      ->capture_default_str();
  cmd->callback([run, flags] { *run = [flags] { return RunGaze(*flags); }; });
}

}  // namespace ensemble::apps
