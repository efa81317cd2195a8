#include "apps/gaze_common.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <mutex>
#include <regex>
#include <set>

#include "core/calibration_io.h"
#include "core/image.h"

namespace ensemble::apps {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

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

// Two actors' references whose correlations on a face differ by less than this name it by
// chance (actors with the same face texture, as the simulator's).
constexpr double kAmbiguousCorrelation = 0.01;

double Ms(Clock::duration d) {
  return std::chrono::duration<double, std::milli>(d).count();
}

}  // namespace

Result<std::pair<std::int64_t, std::int64_t>> ParseFrameRange(const std::string& text,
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

Result<GazeMeshSource> GazeMeshSource::Create(const std::string& take_dir,
                                              const std::string& recon_dir,
                                              const std::string& recon_flag) {
  GazeMeshSource source;
  if (!recon_dir.empty()) {
    const fs::path dir = fs::path(recon_dir) / "meshes";
    if (!fs::is_directory(dir)) {
      return NotFound(recon_flag + " '" + recon_dir + "' has no meshes/ directory (the output of " +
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
                              "it with `ensemble reconstruct` and pass its output with " +
                              recon_flag);
  }
  source.description_ = truth.string() + " (the simulator's truth)";
  return source;
}

Result<TriangleMesh> GazeMeshSource::Load(std::int64_t frame) const {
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

void TakeActors::Add(const std::string& name) {
  if (std::find(actors.begin(), actors.end(), name) == actors.end()) actors.push_back(name);
}

TakeActors ChooseTakeActors(const std::string& take_dir, const TakeManifest& manifest) {
  TakeActors out;
  out.truth = ReadActorTruth(take_dir);
  if (out.truth && !out.truth->head_front.empty()) {
    out.actors = out.truth->actors;
    out.naming = "truth";
    return out;
  }
  std::string single;
  if (manifest.extra.contains("actors") && manifest.extra["actors"].is_string()) {
    const std::string a = manifest.extra["actors"];
    if (a == "A" || a == "B") single = a;
  }
  if (!single.empty()) {
    out.actors = {single};
    out.naming = "single";
  } else {
    if (out.truth) out.actors = out.truth->actors;
    out.naming = "order";
  }
  return out;
}

Observed ObserveTakeFrame(const TakeReader& reader, const std::vector<const Camera*>& cameras,
                          const GazeMeshSource& meshes, gaze::GazeEstimator& estimator,
                          TakeActors* actors, std::int64_t f, std::vector<gaze::FaceHint>* hints) {
  const Clock::time_point t0 = Clock::now();
  Observed out;
  Result<TriangleMesh> mesh = meshes.Load(f);
  if (!mesh.ok()) {
    out.status = mesh.status();
    return out;
  }
  std::vector<gaze::GazeView> views;
  for (const Camera* camera : cameras) {
    if (!reader.Has(camera->id, FrameIndex(f))) continue;
    Result<Frame> frame = reader.Read(camera->id, FrameIndex(f));
    if (!frame.ok()) continue;  // a view fewer
    Result<Image> rgb = ToRgb8(frame->image);
    if (!rgb.ok()) continue;
    views.push_back({*camera, rgb->AsMat().clone()});
  }
  out.read_s = std::chrono::duration<double>(Clock::now() - t0).count();
  if (views.empty()) {
    out.status = NotFound("no camera has frame " + std::to_string(f));
    return out;
  }
  Result<gaze::FrameObservation> observed = estimator.Observe(*mesh, views, *hints);
  if (!observed.ok()) {
    out.status = observed.status();
    return out;
  }
  out.observation = std::move(*observed);
  *hints = gaze::FaceHintsOf(out.observation);
  const auto& faces = out.observation.faces;
  // Faces to actors.
  if (actors->naming == "truth") {
    const auto it = actors->truth->head_front.find(f);
    if (it != actors->truth->head_front.end()) {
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
      std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) { return a.d < b.d; });
      std::set<std::size_t> used;
      for (const Pair& p : pairs) {
        if (out.assigned.count(p.actor) || used.count(p.face)) continue;
        out.assigned[p.actor] = p.face;
        used.insert(p.face);
      }
    }
  } else if (actors->naming == "single") {
    if (!faces.empty()) out.assigned[actors->actors.front()] = 0;
  } else {
    for (std::size_t i = 0; i < faces.size(); ++i) {
      const std::string name(1, static_cast<char>('A' + std::min<std::size_t>(i, 25)));
      if (out.assigned.count(name)) break;
      out.assigned[name] = i;
      actors->Add(name);
    }
  }
  return out;
}

void GazeActorCalibration::RegisterAnchors(const std::string& actor,
                                           gaze::FaceObservation* face) const {
  if (!face->frontal) return;
  const auto ref = references.find(actor);
  const Status registered =
      ref == references.end()
          ? FailedPrecondition("eye anchors: no straight-ahead face of this actor with both eyes")
          : gaze::RegisterEyeAnchors(ref->second, face);
  if (!registered.ok()) face->failure = registered.message();
}

const ActorEyeballs& GazeActorCalibration::EyeballsOf(const std::string& actor) {
  auto it = eyeballs.find(actor);
  if (it == eyeballs.end()) {
    // An actor first seen after the calibration (faces named by order): uncalibrated.
    ActorEyeballs e;
    e.models = typical;
    e.message = "not seen in the straight-ahead frames";
    it = eyeballs.emplace(actor, e).first;
  }
  return it->second;
}

GazeActorCalibration CalibrateGazeActors(
    const std::vector<std::int64_t>& ahead_frames,
    const std::function<Observed(std::int64_t)>& observe,
    const std::function<void(std::int64_t, const Observed&)>& observed, const TakeActors& actors,
    const gaze::GazeEstimatorOptions& options, std::int64_t ahead_first, std::int64_t ahead_last,
    const std::string& who) {
  GazeActorCalibration out;
  out.typical = {options.typical_eyeball, options.typical_eyeball};
  // 1. The straight-ahead frames, kept for the calibration (and for their own gaze when wanted).
  for (std::int64_t f : ahead_frames) {
    Observed o = observe(f);
    observed(f, o);
    out.ahead_observed.emplace(f, std::move(o));
  }

  // 2. Each actor's reference face (its first straight-ahead one with both eyes), on whose
  // texture every face's eye anchors are registered, and its eyeballs. A face whose anchors
  // cannot follow the reference's texture gives no gaze: its anchors would be the face frame's,
  // which wanders by millimetres.
  for (const auto& [f, o] : out.ahead_observed) {
    for (const auto& [actor, face] : o.assigned) {
      const gaze::FaceObservation& candidate = o.observation.faces[face];
      if (!out.references.count(actor) && candidate.eyes_found()) out.references[actor] = candidate;
    }
  }
  for (auto& [f, o] : out.ahead_observed) {
    for (const auto& [actor, face] : o.assigned) {
      out.RegisterAnchors(actor, &o.observation.faces[face]);
    }
  }

  // 3. Each actor's eyeballs.
  for (const std::string& actor : actors.actors) out.eyeballs[actor];
  std::map<std::string, std::vector<const gaze::FaceObservation*>> straight;
  for (const auto& [f, o] : out.ahead_observed) {
    for (const auto& [actor, face] : o.assigned) {
      straight[actor].push_back(&o.observation.faces[face]);
    }
  }
  for (const std::string& actor : actors.actors) {
    ActorEyeballs& e = out.eyeballs[actor];
    e.observations = static_cast<int>(straight[actor].size());
    for (const gaze::FaceObservation* o : straight[actor]) {
      if (!o->iris_fit.empty()) e.iris_fit = o->iris_fit;
      if (o->eyes_found()) break;
    }
    Result<std::array<gaze::EyeballModel, 2>> models =
        gaze::CalibrateEyeballs(straight[actor], options.calibration);
    if (models.ok()) {
      e.models = *models;
      e.calibrated = true;
      std::fprintf(stderr,
                   "gaze: actor %s eyeballs from %d straight-ahead faces: left d %.1f mm t "
                   "%.3f s %.3f, right d %.1f mm t %.3f s %.3f; irises: %s\n",
                   actor.c_str(), e.observations, 1e3 * e.models[0].radius_m, e.models[0].t,
                   e.models[0].s, 1e3 * e.models[1].radius_m, e.models[1].t, e.models[1].s,
                   e.iris_fit.c_str());
    } else {
      e.models = out.typical;
      e.message = models.status().message();
      std::fprintf(stderr,
                   "%s: warning: actor %s's eyeballs could not be calibrated from "
                   "frames %lld-%lld (%d faces: %s); the typical eyeball stands in for both "
                   "eyes\n",
                   who.c_str(), actor.c_str(), static_cast<long long>(ahead_first),
                   static_cast<long long>(ahead_last), e.observations, e.message.c_str());
    }
  }
  return out;
}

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

nlohmann::json ActorGazeJson(const std::string& actor, const ActorGaze& a) {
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

// ---------------------------------------------------------------------------------------------
// The live gaze job.

Result<LiveGazeCalibration> MakeLiveGazeCalibration(const LiveGazeCalibrationFlags& flags,
                                                    const gaze::GazeEstimatorOptions& options) {
  LiveGazeCalibration out;
  out.typical = {options.typical_eyeball, options.typical_eyeball};
  if (flags.take_dir.empty()) return out;
  out.source = flags.take_dir;
  ENSEMBLE_ASSIGN_OR_RETURN(const auto range,
                            ParseFrameRange(flags.straight_ahead, "--gaze-straight-ahead"));
  ENSEMBLE_ASSIGN_OR_RETURN(std::unique_ptr<TakeReader> reader, TakeReader::Open(flags.take_dir));
  const TakeManifest& manifest = reader->manifest();
  if (manifest.frame_count <= 0) {
    return FailedPrecondition("the --gaze-calibration take " + flags.take_dir + " has no frames");
  }
  if (range.first >= manifest.frame_count) {
    return InvalidArgument("--gaze-straight-ahead " + flags.straight_ahead +
                           ": the --gaze-calibration take has " +
                           std::to_string(manifest.frame_count) + " frames");
  }
  const std::int64_t ahead_last = std::min(range.second, manifest.frame_count - 1);
  Result<StudioCalibration> calibration = reader->ReadCalibration();
  if (!calibration.ok()) {
    return FailedPrecondition("the --gaze-calibration take " + flags.take_dir +
                              " has no calibration.yaml (" + calibration.status().message() +
                              "): record it with the studio's calibration");
  }
  std::vector<const Camera*> cameras;
  for (const Camera& camera : calibration->cameras) {
    if (manifest.Find(camera.id) != nullptr) cameras.push_back(&camera);
  }
  if (cameras.empty()) {
    return FailedPrecondition("no camera of the calibration is in the --gaze-calibration take " +
                              flags.take_dir);
  }
  ENSEMBLE_ASSIGN_OR_RETURN(
      GazeMeshSource meshes,
      GazeMeshSource::Create(flags.take_dir, flags.recon_dir, "--gaze-calibration-recon"));
  TakeActors actors = ChooseTakeActors(flags.take_dir, manifest);
  ENSEMBLE_ASSIGN_OR_RETURN(gaze::GazeEstimator estimator, gaze::GazeEstimator::Create(options));
  std::vector<std::int64_t> ahead_frames;
  for (std::int64_t f = range.first; f <= ahead_last; ++f) ahead_frames.push_back(f);
  std::vector<gaze::FaceHint> hints;
  GazeActorCalibration calibrated = CalibrateGazeActors(
      ahead_frames,
      [&](std::int64_t f) {
        return ObserveTakeFrame(*reader, cameras, meshes, estimator, &actors, f, &hints);
      },
      [&](std::int64_t f, const Observed& o) {
        if (o.status.ok()) {
          std::fprintf(stderr, "gaze calibration: frame %lld (straight ahead), %zu faces\n",
                       static_cast<long long>(f), o.observation.faces.size());
        } else {
          std::fprintf(stderr, "gaze calibration: frame %lld failed: %s\n",
                       static_cast<long long>(f), o.status.message().c_str());
        }
      },
      actors, options, range.first, ahead_last, "reconstruct worker");
  out.references = std::move(calibrated.references);
  for (const std::string& actor : actors.actors) {
    // An actor without a reference face cannot be recognised live.
    if (!out.references.count(actor)) {
      std::fprintf(stderr,
                   "reconstruct worker: warning: actor %s has no straight-ahead face with both "
                   "eyes in frames %lld-%lld of %s: it is not recognised live\n",
                   actor.c_str(), static_cast<long long>(range.first),
                   static_cast<long long>(ahead_last), flags.take_dir.c_str());
      continue;
    }
    out.actors.push_back(actor);
    out.eyeballs[actor] = calibrated.EyeballsOf(actor);
  }
  if (out.actors.empty()) {
    return FailedPrecondition(
        "the --gaze-calibration take " + flags.take_dir + " has no face with both eyes in " +
        "frames " + std::to_string(range.first) + "-" + std::to_string(ahead_last) +
        ": record the actors looking straight ahead there (--gaze-straight-ahead), or give "
        "its meshes with --gaze-calibration-recon");
  }
  return out;
}

reconstruct::JobFunction MakeGazeJobFunction(
    std::shared_ptr<const reconstruct::FrameSetReconstructor> reconstructor,
    std::shared_ptr<const LiveGazeCalibration> calibration,
    const gaze::GazeEstimatorOptions& options) {
  // The estimator keeps state (the face detector): one per job function, one job at a time.
  struct State {
    std::mutex mutex;
    std::optional<gaze::GazeEstimator> estimator;
    std::vector<gaze::FaceHint> hints;          // the last frame set's faces
    std::optional<std::int64_t> hints_trigger;  // and its trigger
  };
  auto state = std::make_shared<State>();
  return [reconstructor, calibration, options,
          state](const reconstruct::FrameSetJob& job) -> Result<reconstruct::JobResult> {
    const Clock::time_point t0 = Clock::now();
    ENSEMBLE_ASSIGN_OR_RETURN(const reconstruct::FrameSetResult r,
                              reconstructor->Reconstruct(job.frames));
    const Clock::time_point t_views = Clock::now();
    std::vector<gaze::GazeView> views;
    for (const Frame& frame : job.frames) {
      const Camera* camera = reconstructor->calibration().Find(frame.meta.camera_id);
      if (camera == nullptr) continue;  // not of this studio: Reconstruct ignored it too
      ENSEMBLE_ASSIGN_OR_RETURN(Image rgb, ToRgb8(frame.image));
      views.push_back({*camera, rgb.AsMat().clone()});
    }
    const Clock::time_point t_observe = Clock::now();
    std::lock_guard<std::mutex> lock(state->mutex);
    if (!state->estimator) {
      ENSEMBLE_ASSIGN_OR_RETURN(gaze::GazeEstimator e, gaze::GazeEstimator::Create(options));
      state->estimator.emplace(std::move(e));
    }
    // Workers share a take's frame sets: the last one this worker saw may be frames back, and
    // a symmetry plane too old to track no longer seeds the face's (as in ensemble gaze).
    const std::int64_t trigger = job.meta.trigger_index.value();
    if (state->hints_trigger && std::abs(trigger - *state->hints_trigger) >
                                    gaze::GazeEstimatorOptions::kMaxTrackedPlaneAgeFrames) {
      for (gaze::FaceHint& hint : state->hints) hint.symmetry_normal_in_world.setZero();
    }
    ENSEMBLE_ASSIGN_OR_RETURN(const gaze::FrameObservation observed,
                              state->estimator->Observe(r.mesh, views, state->hints));
    state->hints = gaze::FaceHintsOf(observed);
    state->hints_trigger = trigger;
    const Clock::time_point t_identity = Clock::now();

    // Faces to actors: each calibrated actor's reference registered on each face; the pairs
    // that register, best correlation first, each actor and face used once.
    nlohmann::json actors_json = nlohmann::json::array();
    int with_gaze = 0;
    auto add = [&](const std::string& name, const ActorGaze& a) {
      if (a.confidence > 0) ++with_gaze;
      actors_json.push_back(ActorGazeJson(name, a));
    };
    const auto& faces = observed.faces;
    std::vector<bool> face_used(faces.size(), false);
    nlohmann::json identity = nlohmann::json::array();
    if (calibration->calibrated()) {
      struct Pair {
        double correlation;
        std::size_t actor;
        std::size_t face;
        gaze::FaceObservation registered;
      };
      std::vector<Pair> pairs;
      std::vector<std::string> why_not(faces.size());
      // correlation[a][i]: actor a's reference registered on face i; -1: it does not register.
      std::vector<std::vector<double>> correlation(calibration->actors.size(),
                                                   std::vector<double>(faces.size(), -1));
      for (std::size_t a = 0; a < calibration->actors.size(); ++a) {
        const gaze::FaceObservation& reference = calibration->references.at(calibration->actors[a]);
        for (std::size_t i = 0; i < faces.size(); ++i) {
          if (!faces[i].frontal) {
            why_not[i] = faces[i].failure;
            continue;
          }
          gaze::FaceObservation registered = faces[i];
          const Status s = gaze::RegisterEyeAnchors(reference, &registered);
          if (s.ok()) {
            correlation[a][i] = registered.anchor_correlation;
            pairs.push_back({registered.anchor_correlation, a, i, std::move(registered)});
          } else if (why_not[i].empty()) {
            why_not[i] = s.message();
          }
        }
      }
      std::sort(pairs.begin(), pairs.end(),
                [](const Pair& x, const Pair& y) { return x.correlation > y.correlation; });
      std::vector<const Pair*> of_actor(calibration->actors.size(), nullptr);
      for (const Pair& p : pairs) {
        if (of_actor[p.actor] != nullptr || face_used[p.face]) continue;
        of_actor[p.actor] = &p;
        face_used[p.face] = true;
      }
      for (std::size_t a = 0; a < calibration->actors.size(); ++a) {
        const std::string& name = calibration->actors[a];
        ActorGaze g;
        if (of_actor[a] != nullptr) {
          // How sure the naming is: the face's correlation with the other actors' references.
          const std::size_t i = of_actor[a]->face;
          double runner_up = -1;
          for (std::size_t b = 0; b < calibration->actors.size(); ++b) {
            if (b != a) runner_up = std::max(runner_up, correlation[b][i]);
          }
          identity.push_back({{"actor", name},
                              {"face", i},
                              {"correlation", of_actor[a]->correlation},
                              {"runner_up_correlation", runner_up},
                              {"ambiguous", runner_up >= 0 && of_actor[a]->correlation - runner_up <
                                                                  kAmbiguousCorrelation}});
          g = GazeOf(of_actor[a]->registered, calibration->eyeballs.at(name).models,
                     options.iris_depth);
        } else {
          g.failure = faces.empty() ? "no face found" : "no face found for this actor";
        }
        add(name, g);
      }
      // The faces that are none of the calibrated actors': listed, without a gaze.
      for (std::size_t i = 0; i < faces.size(); ++i) {
        if (face_used[i]) continue;
        ActorGaze g;
        g.face_centre = faces[i].face.centre_in_world;
        g.failure = "matches no calibrated actor's reference face" +
                    (why_not[i].empty() ? std::string() : ": " + why_not[i]);
        add("face" + std::to_string(i), g);
      }
    } else {
      for (std::size_t i = 0; i < faces.size(); ++i) {
        add("face" + std::to_string(i), GazeOf(faces[i], calibration->typical, options.iris_depth));
      }
    }
    const Clock::time_point t_end = Clock::now();

    const nlohmann::json out = {{"trigger_index", job.meta.trigger_index.value()},
                                {"calibrated", calibration->calibrated()},
                                {"actors", actors_json},
                                {"identity", identity}};
    const std::string text = out.dump();
    reconstruct::JobResult result;
    result.kind = "gaze/json";
    result.bytes.assign(text.begin(), text.end());
    const gaze::GazeStepTimes& t = observed.times;
    result.stats = {{"trigger_index", job.meta.trigger_index.value()},
                    {"faces", faces.size()},
                    {"actors_with_gaze", with_gaze},
                    {"compute_ms",
                     {{"silhouettes", 1e3 * r.silhouettes_s},
                      {"hull", 1e3 * r.hull_s},
                      {"mesh", 1e3 * r.mesh_s},
                      {"color", 1e3 * r.color_s},
                      {"reconstruct", Ms(t_views - t0)},
                      {"views", Ms(t_observe - t_views)},
                      {"face_area", 1e3 * t.face_area_s},
                      {"feature_points", 1e3 * t.feature_points_s},
                      {"symmetry_plane", 1e3 * t.symmetry_plane_s},
                      {"face_surface", 1e3 * t.face_surface_s},
                      {"frontal_image", 1e3 * t.frontal_image_s},
                      {"eye_features", 1e3 * t.eye_features_s},
                      {"observe", Ms(t_identity - t_observe)},
                      {"identity", Ms(t_end - t_identity)},
                      {"total", Ms(t_end - t0)}}}};
    return result;
  };
}

}  // namespace ensemble::apps
