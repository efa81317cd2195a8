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
#include <regex>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "core/calibration_io.h"
#include "core/image.h"
#include "core/mesh.h"
#include "core/take.h"
#include "reconstruct/gaze/gaze_estimator.h"

namespace ensemble::apps {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct GazeFlags {
  std::string take_dir;
  std::string recon_dir;
  std::string calib_path;
  std::string out_dir;
  std::int64_t first = 0;
  std::int64_t last = -1;
  int step = 1;
  std::string straight_ahead = "0-19";
  double px_per_mm = 4;
  std::string iris_depth = "eyeball";
};

int Fail(const Status& status) {
  std::cerr << "ensemble gaze: " << status.message() << "\n";
  return status.code() == StatusCode::kInvalidArgument ? kExitUsage : kExitFailure;
}

std::string FrameName(std::int64_t frame) {
  char name[32];
  std::snprintf(name, sizeof name, "%05lld.ply", static_cast<long long>(frame));
  return name;
}

nlohmann::json Vec(const Eigen::Vector3d& v) {
  return {v.x(), v.y(), v.z()};
}

std::optional<Eigen::Vector3d> JsonVec(const nlohmann::json& j) {
  if (!j.is_array() || j.size() != 3) return std::nullopt;
  for (const auto& x : j)
    if (!x.is_number()) return std::nullopt;
  return Eigen::Vector3d(j[0].get<double>(), j[1].get<double>(), j[2].get<double>());
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// "FIRST-LAST", both frame numbers, FIRST <= LAST.
Result<std::pair<std::int64_t, std::int64_t>> ParseRange(const std::string& text,
                                                         const std::string& flag) {
  static const std::regex kRange(R"(\s*(\d+)\s*-\s*(\d+)\s*)");
  std::smatch m;
  if (!std::regex_match(text, m, kRange)) {
    return InvalidArgument(flag + " '" + text +
                           "': expected FIRST-LAST (frame numbers, e.g. 0-19)");
  }
  try {
    const std::int64_t a = std::stoll(m[1].str());
    const std::int64_t b = std::stoll(m[2].str());
    if (a > b) return InvalidArgument(flag + " '" + text + "': FIRST is after LAST");
    return std::make_pair(a, b);
  } catch (const std::exception&) {
    return InvalidArgument(flag + " '" + text + "': frame number out of range");
  }
}

// Where the meshes come from: OUT/meshes/FFFFF.ply of `ensemble reconstruct`, or the
// simulator's per-actor truth meshes, appended.
class MeshSource {
 public:
  static Result<MeshSource> Create(const std::string& take_dir, const std::string& recon_dir) {
    MeshSource source;
    if (!recon_dir.empty()) {
      const fs::path dir = fs::path(recon_dir) / "meshes";
      if (!fs::is_directory(dir)) {
        return NotFound("--recon '" + recon_dir + "' has no meshes/ directory (the output of " +
                        "`ensemble reconstruct --out DIR`)");
      }
      source.dirs_ = {dir};
      source.description_ = dir.string();
      return source;
    }
    const fs::path truth = fs::path(take_dir) / "truth" / "meshes";
    std::error_code ec;
    if (fs::is_directory(truth, ec)) {
      for (const auto& entry : fs::directory_iterator(truth, ec)) {
        if (entry.is_directory()) source.dirs_.push_back(entry.path());
      }
      std::sort(source.dirs_.begin(), source.dirs_.end());
    }
    if (source.dirs_.empty()) {
      return FailedPrecondition("the take " + take_dir +
                                " has no meshes of its own (no truth/meshes/ACTOR/): reconstruct "
                                "it with `ensemble reconstruct` and pass its output with --recon");
    }
    source.description_ = truth.string() + " (the simulator's truth)";
    return source;
  }

  Result<TriangleMesh> Load(std::int64_t frame) const {
    TriangleMesh mesh;
    for (const fs::path& dir : dirs_) {
      const fs::path path = dir / FrameName(frame);
      if (!fs::exists(path)) {
        if (dirs_.size() > 1) continue;  // an actor not in this frame's truth
        return NotFound("no mesh " + path.string());
      }
      ENSEMBLE_ASSIGN_OR_RETURN(TriangleMesh part, ReadPly(path.string()));
      mesh.Append(part);
    }
    if (mesh.faces.empty()) return NotFound("no mesh for frame " + std::to_string(frame));
    return mesh;
  }

  const std::string& description() const { return description_; }

 private:
  std::vector<fs::path> dirs_;
  std::string description_;
};

// Per frame, where each actor's head front is (from the simulator's truth.json), when known.
struct ActorTruth {
  std::map<std::int64_t, std::map<std::string, Eigen::Vector3d>> head_front;  // frame → actor
  std::vector<std::string> actors;
};

std::optional<ActorTruth> ReadActorTruth(const std::string& take_dir) {
  const fs::path path = fs::path(take_dir) / "truth" / "truth.json";
  std::ifstream in(path);
  if (!in) return std::nullopt;
  const nlohmann::json j = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) {
    std::fprintf(stderr, "ensemble gaze: warning: %s is not JSON; faces are named by order\n",
                 path.string().c_str());
    return std::nullopt;
  }
  ActorTruth truth;
  std::set<std::string> names;
  auto add_name = [&](const std::string& name) {
    if (names.insert(name).second) truth.actors.push_back(name);
  };
  if (j.contains("actors") && j["actors"].is_array()) {
    for (const auto& a : j["actors"]) {
      if (a.is_object() && a.contains("actor") && a["actor"].is_string()) add_name(a["actor"]);
    }
  }
  if (j.contains("frames") && j["frames"].is_array()) {
    std::int64_t index = 0;
    for (const auto& f : j["frames"]) {
      const std::int64_t frame = f.contains("frame") && f["frame"].is_number_integer()
                                     ? f["frame"].get<std::int64_t>()
                                     : index;
      ++index;
      if (!f.contains("actors") || !f["actors"].is_array()) continue;
      for (const auto& a : f["actors"]) {
        if (!a.is_object() || !a.contains("actor") || !a["actor"].is_string()) continue;
        const auto centre = JsonVec(a.value("head_centre", nlohmann::json()));
        const auto forward = JsonVec(a.value("head_forward", nlohmann::json()));
        const std::string name = a["actor"];
        add_name(name);
        if (centre && forward) truth.head_front[frame][name] = *centre + 0.08 * *forward;
      }
    }
  }
  return truth;
}

// One actor in one frame, as written.
struct ActorGaze {
  double confidence = 0;
  std::array<double, 2> eye_confidence = {0, 0};
  std::optional<std::array<Eigen::Vector3d, 2>> eye_centres, gaze;
  std::optional<Eigen::Vector3d> mean_gaze, eyes_midpoint, face_centre;
  std::string failure;
};

ActorGaze GazeOf(const gaze::FaceObservation& o, const std::array<gaze::EyeballModel, 2>& eyeballs,
                 gaze::IrisDepth iris_depth) {
  ActorGaze out;
  out.face_centre = o.face.centre_in_world;
  out.failure = o.failure;
  if (!o.eyes_found()) return out;
  const gaze::Gaze g = gaze::GazeFromObservation(o, eyeballs, iris_depth);
  out.confidence = g.confidence;
  if (!(g.confidence > 0)) {
    out.confidence = 0;
    out.failure = "no gaze: neither eye's gaze could be estimated from its features";
    return out;
  }
  const Rigid3d& world_from_face = o.face_frame.world_from_face;
  std::array<Eigen::Vector3d, 2> centres, dirs;
  for (int e = 0; e < 2; ++e) {
    out.eye_confidence[e] = g.eyes[e].confidence;
    const int source = g.eyes[e].confidence > 0 ? e : 1 - e;
    Eigen::Vector3d centre_in_face = g.eyes[source].eyeball_centre_in_face;
    // An eye without a gaze: the other eyeball mirrored in the face's symmetry plane (y = 0),
    // and the other eye's gaze (the mean gaze).
    if (source != e) centre_in_face.y() = -centre_in_face.y();
    centres[e] = world_from_face * centre_in_face;
    dirs[e] = source == e ? (world_from_face.rotation * g.eyes[e].gaze_in_face).normalized()
                          : g.mean_gaze_in_world.normalized();
  }
  out.eye_centres = centres;
  out.gaze = dirs;
  out.mean_gaze = g.mean_gaze_in_world.normalized();
  out.eyes_midpoint = g.eyes_midpoint_in_world;
  return out;
}

nlohmann::json ToJson(const std::string& actor, const ActorGaze& a) {
  auto opt = [](const std::optional<Eigen::Vector3d>& v) {
    return v ? Vec(*v) : nlohmann::json(nullptr);
  };
  auto pair = [](const std::optional<std::array<Eigen::Vector3d, 2>>& v) {
    return v ? nlohmann::json{Vec((*v)[0]), Vec((*v)[1])} : nlohmann::json(nullptr);
  };
  return {{"actor", actor},
          {"confidence", a.confidence},
          {"eye_confidence", {a.eye_confidence[0], a.eye_confidence[1]}},
          {"eye_centres", pair(a.eye_centres)},
          {"gaze", pair(a.gaze)},
          {"mean_gaze", opt(a.mean_gaze)},
          {"eyes_midpoint", opt(a.eyes_midpoint)},
          {"face_centre", opt(a.face_centre)},
          {"failure", a.failure}};
}

nlohmann::json EyeballJson(const gaze::EyeballModel& m) {
  return {{"radius_m", m.radius_m}, {"t", m.t}, {"s", m.s}, {"frames", m.frames}};
}

// One frame observed, or why not.
struct Observed {
  Status status;  // of reading the frame or observing it
  gaze::FrameObservation observation;
  // Actor name → index into observation.faces.
  std::map<std::string, std::size_t> assigned;
};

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

int Run(const GazeFlags& flags) {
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
      ParseRange(flags.straight_ahead, "--straight-ahead");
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

  Result<MeshSource> meshes = MeshSource::Create(flags.take_dir, flags.recon_dir);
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
  const std::optional<ActorTruth> truth = ReadActorTruth(flags.take_dir);
  std::vector<std::string> actors;
  std::string naming;
  if (truth && !truth->head_front.empty()) {
    actors = truth->actors;
    naming = "truth";
  } else {
    std::string single;
    if (manifest.extra.contains("actors") && manifest.extra["actors"].is_string()) {
      const std::string a = manifest.extra["actors"];
      if (a == "A" || a == "B") single = a;
    }
    if (!single.empty()) {
      actors = {single};
      naming = "single";
    } else {
      if (truth) actors = truth->actors;
      naming = "order";
    }
  }
  auto add_actor = [&](const std::string& name) {
    if (std::find(actors.begin(), actors.end(), name) == actors.end()) actors.push_back(name);
  };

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

  auto observe = [&](std::int64_t f) {
    const Clock::time_point t0 = Clock::now();
    Observed out;
    Result<TriangleMesh> mesh = meshes->Load(f);
    if (!mesh.ok()) {
      out.status = mesh.status();
      return out;
    }
    std::vector<gaze::GazeView> views;
    for (const Camera* camera : cameras) {
      if (!(*reader)->Has(camera->id, FrameIndex(f))) continue;
      Result<Frame> frame = (*reader)->Read(camera->id, FrameIndex(f));
      if (!frame.ok()) continue;  // a view fewer
      Result<Image> rgb = ToRgb8(frame->image);
      if (!rgb.ok()) continue;
      views.push_back({*camera, rgb->AsMat().clone()});
    }
    read_s.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
    if (views.empty()) {
      out.status = NotFound("no camera has frame " + std::to_string(f));
      return out;
    }
    Result<gaze::FrameObservation> observed = estimator->Observe(*mesh, views);
    if (!observed.ok()) {
      out.status = observed.status();
      return out;
    }
    out.observation = std::move(*observed);
    times.push_back(out.observation.times);
    const auto& faces = out.observation.faces;
    // Faces to actors.
    if (naming == "truth") {
      const auto it = truth->head_front.find(f);
      if (it != truth->head_front.end()) {
        struct Pair {
          double d;
          std::string actor;
          std::size_t face;
        };
        std::vector<Pair> pairs;
        for (const auto& [name, front] : it->second) {
          for (std::size_t i = 0; i < faces.size(); ++i) {
            const double d = (faces[i].face.centre_in_world - front).norm();
            if (d <= 0.15) pairs.push_back({d, name, i});
          }
        }
        std::sort(pairs.begin(), pairs.end(),
                  [](const Pair& a, const Pair& b) { return a.d < b.d; });
        std::set<std::size_t> used;
        for (const Pair& p : pairs) {
          if (out.assigned.count(p.actor) || used.count(p.face)) continue;
          out.assigned[p.actor] = p.face;
          used.insert(p.face);
        }
      }
    } else if (naming == "single") {
      if (!faces.empty()) out.assigned[actors.front()] = 0;
    } else {
      for (std::size_t i = 0; i < faces.size(); ++i) {
        const std::string name(1, static_cast<char>('A' + std::min<std::size_t>(i, 25)));
        if (out.assigned.count(name)) break;
        out.assigned[name] = i;
        add_actor(name);
      }
    }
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

  // 1. The straight-ahead frames, kept for the calibration (and for their own gaze when wanted).
  std::map<std::int64_t, Observed> ahead_observed;
  for (std::int64_t f : ahead_frames) {
    Observed o = observe(f);
    progress(f, o, true);
    if (!o.status.ok()) {
      std::fprintf(stderr, "ensemble gaze: frame %lld: %s\n", static_cast<long long>(f),
                   o.status.message().c_str());
    }
    ahead_observed.emplace(f, std::move(o));
  }

  // 2. Each actor's reference face (its first straight-ahead one with both eyes), on whose
  // texture every face's eye anchors are registered, and its eyeballs.
  std::map<std::string, gaze::FaceObservation> references;
  for (const auto& [f, o] : ahead_observed) {
    for (const auto& [actor, face] : o.assigned) {
      const gaze::FaceObservation& candidate = o.observation.faces[face];
      if (!references.count(actor) && candidate.eyes_found()) references[actor] = candidate;
    }
  }
  // A face whose anchors cannot follow the reference's texture gives no gaze: its anchors would
  // be the face frame's, which wanders by millimetres.
  auto register_anchors = [&](const std::string& actor, gaze::FaceObservation* face) {
    if (!face->frontal) return;
    const auto ref = references.find(actor);
    const Status registered =
        ref == references.end()
            ? FailedPrecondition("eye anchors: no straight-ahead face of this actor with both eyes")
            : gaze::RegisterEyeAnchors(ref->second, face);
    if (!registered.ok()) face->failure = registered.message();
  };
  for (auto& [f, o] : ahead_observed) {
    for (const auto& [actor, face] : o.assigned) {
      register_anchors(actor, &o.observation.faces[face]);
    }
  }

  // 3. Each actor's eyeballs.
  struct Eyeballs {
    std::array<gaze::EyeballModel, 2> models;
    bool calibrated = false;
    int observations = 0;
    std::string message;
  };
  std::map<std::string, Eyeballs> eyeballs;
  for (const std::string& actor : actors) eyeballs[actor];
  {
    std::map<std::string, std::vector<const gaze::FaceObservation*>> straight;
    for (const auto& [f, o] : ahead_observed) {
      for (const auto& [actor, face] : o.assigned) {
        straight[actor].push_back(&o.observation.faces[face]);
      }
    }
    for (const std::string& actor : actors) {
      Eyeballs& e = eyeballs[actor];
      e.observations = static_cast<int>(straight[actor].size());
      Result<std::array<gaze::EyeballModel, 2>> models =
          gaze::CalibrateEyeballs(straight[actor], options.calibration);
      if (models.ok()) {
        e.models = *models;
        e.calibrated = true;
        std::fprintf(stderr,
                     "gaze: actor %s eyeballs from %d straight-ahead faces: left d %.1f mm t "
                     "%.3f s %.3f, right d %.1f mm t %.3f s %.3f\n",
                     actor.c_str(), e.observations, 1e3 * e.models[0].radius_m, e.models[0].t,
                     e.models[0].s, 1e3 * e.models[1].radius_m, e.models[1].t, e.models[1].s);
      } else {
        e.models = {options.typical_eyeball, options.typical_eyeball};
        e.message = models.status().message();
        std::fprintf(stderr,
                     "ensemble gaze: warning: actor %s's eyeballs could not be calibrated from "
                     "frames %lld-%lld (%d faces: %s); the typical eyeball stands in for both "
                     "eyes\n",
                     actor.c_str(), static_cast<long long>(ahead_first),
                     static_cast<long long>(ahead_last), e.observations, e.message.c_str());
      }
    }
  }
  auto eyeballs_of = [&](const std::string& actor) -> const Eyeballs& {
    auto it = eyeballs.find(actor);
    if (it == eyeballs.end()) {
      // An actor first seen after the calibration (faces named by order): uncalibrated.
      Eyeballs e;
      e.models = {options.typical_eyeball, options.typical_eyeball};
      e.message = "not seen in the straight-ahead frames";
      it = eyeballs.emplace(actor, e).first;
    }
    return it->second;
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
      actors_json.push_back(ToJson(actor, a));
    }
    frames_json.push_back({{"frame", f}, {"actors", actors_json}});
  }
  nlohmann::json eyeballs_json = nlohmann::json::object();
  for (const std::string& actor : actors) {
    const Eyeballs& e = eyeballs_of(actor);
    eyeballs_json[actor] = {{"calibrated", e.calibrated},
                            {"straight_ahead_faces", e.observations},
                            {"message", e.message},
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
  const nlohmann::json out = {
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

}  // namespace

void RegisterGazeCommand(CLI::App& app, RunFn* run) {
  auto flags = std::make_shared<GazeFlags>();
  CLI::App* cmd = app.add_subcommand(
      "gaze",
      "Estimate every actor's 3D gaze per frame of a recorded take (the paper's Section 3): faces "
      "found on each frame's mesh, a face frame, a virtual frontal image, the eyes; each actor's "
      "eyeballs calibrated from the --straight-ahead frames. Writes OUT/gaze.json in the schema "
      "of the simulator's truth.json (frames[f].actors[]: actor, confidence (0: no gaze), "
      "eye_centres and gaze (left, right; world frame), mean_gaze, eyes_midpoint, face_centre, "
      "failure) for every frame of the take, plus eyeballs, options and timing_ms; `ensemble "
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
                  "Every N-th frame (the others are listed with confidence 0, \"not processed\")")
      ->capture_default_str();
  cmd->add_option("--straight-ahead", flags->straight_ahead,
                  "FIRST-LAST: frames in which every actor looks straight ahead, to calibrate "
                  "the eyeballs (always processed, even outside --first..--last; the "
                  "simulator's scenarios do so for 0.8 s). When the calibration fails the "
                  "typical eyeball stands in (gaze.json: eyeballs.ACTOR.calibrated false)")
      ->capture_default_str();
  cmd->add_option("--px-per-mm", flags->px_per_mm, "Resolution of the virtual frontal face image")
      ->capture_default_str();
  cmd->add_option("--iris-depth", flags->iris_depth,
                  "The iris centre in 3D: eyeball (on the eyeball sphere) or surface (on the face "
                  "surface, the paper's)")
      ->capture_default_str();
  cmd->callback([run, flags] { *run = [flags] { return Run(*flags); }; });
}

}  // namespace ensemble::apps
