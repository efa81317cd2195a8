#include "edit/editor.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>

#include <nlohmann/json.hpp>

#include "core/parallel.h"
#include "edit/grid.h"
#include "edit/inter_key.h"
#include "edit/key_segment.h"
#include "edit/path.h"
#include "edit/render.h"
#include "edit/report.h"
#include "edit/search.h"

namespace ensemble::edit {
namespace {

namespace fs = std::filesystem;

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// One take's editor inputs, loaded: per frame its occupancy, gazing cone and floor pose (in the
// take's own world).
struct TakeData {
  std::string name;
  std::vector<OccupancyGrid> occupancy;
  std::vector<GazeCone> gaze;
  int gaze_frames_held = 0;  // frames without a confident gaze, filled by FillGazeGaps
  std::vector<FloorPose> pose;
  std::map<std::string, std::uint8_t> part_labels;
  int frame_count() const { return static_cast<int>(occupancy.size()); }
};

// Files NNNNN.<extension> of a directory, by frame index; they must run from 0 without a gap.
Result<std::vector<std::string>> FramesIn(const std::string& dir, const std::string& extension,
                                          const std::string& what) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return NotFound(what + " '" + dir + "' is not a directory");
  std::map<int, std::string> by_frame;
  for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
    const fs::path& p = e.path();
    if (p.extension() != extension) continue;
    const std::string stem = p.stem().string();
    if (stem.empty() || !std::all_of(stem.begin(), stem.end(), ::isdigit)) continue;
    by_frame[std::stoi(stem)] = p.string();
  }
  if (by_frame.empty()) return NotFound(what + " '" + dir + "' holds no NNNNN" + extension);
  std::vector<std::string> out;
  for (const auto& [frame, path] : by_frame) {
    if (frame != static_cast<int>(out.size())) {
      return InvalidArgument(what + " '" + dir + "' lacks frame " + std::to_string(out.size()) +
                             ": frames must run from 0 without a gap");
    }
    out.push_back(path);
  }
  return out;
}

Eigen::Vector3d Vec3(const nlohmann::json& j) {
  return {j.at(0).get<double>(), j.at(1).get<double>(), j.at(2).get<double>()};
}

Result<TakeData> LoadTake(const TakeInputs& in, const std::string& name, int threads) {
  TakeData take;
  take.name = name;
  ENSEMBLE_ASSIGN_OR_RETURN(std::vector<std::string> files,
                            FramesIn(in.occupancy_dir, ".occ", "take " + name + "'s occupancy"));
  take.occupancy.resize(files.size());
  std::vector<Status> status(files.size());
  ParallelFor(static_cast<int>(files.size()), threads, [&](int f) {
    auto occ = ReadOccupancy(files[f]);
    if (occ.ok()) {
      take.occupancy[f] = std::move(*occ);
    } else {
      status[f] = occ.status();
    }
  });
  for (const Status& s : status) ENSEMBLE_RETURN_IF_ERROR(s);

  std::vector<char> confident;
  std::ifstream stream(in.gaze_path);
  if (!stream) return NotFound("cannot read take " + name + "'s gaze '" + in.gaze_path + "'");
  try {
    const nlohmann::json truth = nlohmann::json::parse(stream);
    if (truth.contains("part_labels")) {
      for (const auto& [part, label] : truth.at("part_labels").items())
        take.part_labels[part] = label.get<std::uint8_t>();
    }
    const nlohmann::json& frames = truth.at("frames");
    if (frames.size() < files.size()) {
      return InvalidArgument("take " + name + "'s gaze '" + in.gaze_path + "' has " +
                             std::to_string(frames.size()) + " frames, its occupancy " +
                             std::to_string(files.size()));
    }
    for (std::size_t f = 0; f < files.size(); ++f) {
      const nlohmann::json* actor = nullptr;
      for (const nlohmann::json& a : frames[f].at("actors")) {
        if (a.at("actor") == in.actor) actor = &a;
      }
      if (actor == nullptr) {
        return InvalidArgument("take " + name + "'s gaze '" + in.gaze_path + "' has no actor '" +
                               in.actor + "' at frame " + std::to_string(f));
      }
      GazeCone cone;
      // `ensemble gaze` output carries a confidence (0: no gaze found); the truth does not.
      confident.push_back(actor->value("confidence", 1.0) > 0);
      if (confident.back()) {
        const auto& eyes = actor->at("eye_centres");
        const auto& gaze = actor->at("gaze");
        cone.apex_in_world = 0.5 * (Vec3(eyes.at(0)) + Vec3(eyes.at(1)));
        cone.axis_in_world = Vec3(gaze.at(0)) + Vec3(gaze.at(1));
      }
      take.gaze.push_back(cone);
    }
  } catch (const nlohmann::json::exception& e) {
    return InvalidArgument("take " + name + "'s gaze '" + in.gaze_path +
                           "' is not the simulator's truth.json: " + e.what());
  }
  // A frame without a gaze takes one between its neighbours' (FillGazeGaps).
  Result<int> filled = FillGazeGaps(confident, &take.gaze);
  if (!filled.ok()) {
    return InvalidArgument("take " + name + "'s gaze '" + in.gaze_path +
                           "' has no frame with a gaze (confidence 0 throughout): check `ensemble "
                           "gaze`'s output, or give the take's truth.json");
  }
  take.gaze_frames_held = *filled;
  // Poses: the body's centroid on the floor, the gaze's facing (the previous one where the gaze
  // is vertical).
  for (int f = 0; f < take.frame_count(); ++f) {
    const OccupancyGrid& occ = take.occupancy[f];
    if (occ.occupied.empty()) {
      return InvalidArgument("take " + name + " frame " + std::to_string(f) +
                             " has no occupied voxel: the actor left the volume");
    }
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();
    for (std::int64_t v : occ.occupied) {
      const auto [i, j, k] = occ.grid.Unlinear(v);
      sum += occ.grid.Centre(i, j, k).head<2>();
    }
    FloorPose pose;
    pose.root_m = sum / static_cast<double>(occ.occupied.size());
    auto facing = MeanFacingRad({take.gaze[f].axis_in_world});
    pose.facing_rad = facing.ok() ? *facing : (f > 0 ? take.pose.back().facing_rad : 0.0);
    take.pose.push_back(pose);
  }
  return take;
}

Result<InterestVolume> Resolve(const InterestByName& by_name, const TakeData& take,
                               const std::string& where) {
  if (!by_name.IsBody() && take.part_labels.empty()) {
    return InvalidArgument(where + " names parts, but take " + take.name +
                           " has no part labels (its truth.json lists none): use the whole body");
  }
  auto volume = ResolveInterestByName(by_name, take.part_labels);
  if (!volume.ok())
    return InvalidArgument(where + " (take " + take.name + "): " + volume.status().message());
  return volume;
}

// The frames of one segment pair: take frames of A and B per output frame.
struct SegmentFrames {
  std::vector<int> a, b;
};

// `first..last` of each take (inclusive; empty when last < first), aligned.
SegmentFrames AlignRange(int first_a, int last_a, int first_b, int last_b) {
  SegmentFrames out;
  const int na = last_a - first_a + 1, nb = last_b - first_b + 1;
  if (na < 1 || nb < 1) return out;  // one actor has no frames there: the pair has none
  const AlignedSegments aligned = AlignSegments(na, nb).value();
  for (int f : aligned.frames_a) out.a.push_back(first_a + f);
  for (int f : aligned.frames_b) out.b.push_back(first_b + f);
  return out;
}

}  // namespace

Result<EditResult> RunEdit(const EditSpec& spec, const EditOptions& options) {
  auto report = [&](const std::string& stage, int done, int total) {
    if (options.progress) options.progress(stage, done, total);
  };
  EditResult result;
  auto start = std::chrono::steady_clock::now();
  report("load", 0, 2);
  ENSEMBLE_ASSIGN_OR_RETURN(TakeData a, LoadTake(spec.take_a, "A", options.threads));
  report("load", 1, 2);
  ENSEMBLE_ASSIGN_OR_RETURN(TakeData b, LoadTake(spec.take_b, "B", options.threads));
  report("load", 2, 2);
  result.seconds_load = SecondsSince(start);
  result.gaze_frames_held_a = a.gaze_frames_held;
  result.gaze_frames_held_b = b.gaze_frames_held;
  if (!SameGrid(a.occupancy.front().grid, b.occupancy.front().grid)) {
    return InvalidArgument(
        "takes A and B are voxelized on different grids: reconstruct them at the same voxel size "
        "and bounds");
  }

  // Segments: [head transitional] key0 [transitional] key1 ... [tail transitional].
  const std::size_t keys = spec.key_segments.size();
  if (keys == 0) return InvalidArgument(spec.source + ": the spec has no key segment");
  for (std::size_t k = 0; k < keys; ++k) {
    const KeySegmentEdit& s = spec.key_segments[k];
    auto check = [&](const TakeFrames& f, const TakeData& take) -> Status {
      if (f.first < 0 || f.last >= take.frame_count() || f.first > f.last) {
        return InvalidArgument(spec.source + ": key segment '" + s.name + "' asks frames " +
                               std::to_string(f.first) + ".." + std::to_string(f.last) +
                               " of take " + take.name + ", which has frames 0.." +
                               std::to_string(take.frame_count() - 1));
      }
      return Status::Ok();
    };
    ENSEMBLE_RETURN_IF_ERROR(check(s.frames_a, a));
    ENSEMBLE_RETURN_IF_ERROR(check(s.frames_b, b));
  }
  std::vector<SegmentFrames> key_frames(keys), transitional(keys + 1);
  for (std::size_t k = 0; k < keys; ++k) {
    const KeySegmentEdit& s = spec.key_segments[k];
    key_frames[k] =
        AlignRange(s.frames_a.first, s.frames_a.last, s.frames_b.first, s.frames_b.last);
    const int after_a = k == 0 ? 0 : spec.key_segments[k - 1].frames_a.last + 1;
    const int after_b = k == 0 ? 0 : spec.key_segments[k - 1].frames_b.last + 1;
    transitional[k] = AlignRange(after_a, s.frames_a.first - 1, after_b, s.frames_b.first - 1);
  }
  transitional[keys] = AlignRange(spec.key_segments.back().frames_a.last + 1, a.frame_count() - 1,
                                  spec.key_segments.back().frames_b.last + 1, b.frame_count() - 1);

  // Baseline poses in the combined world: A as captured, B through the spec's baseline.
  auto baseline_a = [&](int f) { return a.pose[f]; };
  auto baseline_b = [&](int f) { return Moved(spec.baseline_b, b.pose[f]); };

  // Key segments: constraints, search, the baseline's verdict.
  start = std::chrono::steady_clock::now();
  std::vector<KeySegmentConstraints> constraints;
  std::vector<KeySegmentChoices> choices(keys);
  result.key_segments.resize(keys);
  for (std::size_t k = 0; k < keys; ++k) {
    const KeySegmentEdit& s = spec.key_segments[k];
    const std::string where = spec.source + ": key segment '" + s.name + "'";
    ActorSegment seg_a, seg_b;
    for (int f : key_frames[k].a) {
      seg_a.occupancy.push_back(a.occupancy[f]);
      seg_a.gaze.push_back(a.gaze[f]);
    }
    for (int f : key_frames[k].b) {
      seg_b.occupancy.push_back(b.occupancy[f]);
      seg_b.gaze.push_back(b.gaze[f]);
    }
    KeySegmentSpec ks = s.constraints;
    ENSEMBLE_ASSIGN_OR_RETURN(ks.interest_a, Resolve(s.interest_a, a, where + " interest_A"));
    ENSEMBLE_ASSIGN_OR_RETURN(ks.interest_b, Resolve(s.interest_b, b, where + " interest_B"));
    ENSEMBLE_ASSIGN_OR_RETURN(ks.visible_a, Resolve(s.visible_a, a, where + " visible_A"));
    ENSEMBLE_ASSIGN_OR_RETURN(ks.visible_b, Resolve(s.visible_b, b, where + " visible_B"));
    ks.never_touch.clear();
    for (std::size_t n = 0; n < s.never_touch.size(); ++n) {
      const std::string w = where + " never_touch[" + std::to_string(n) + "]";
      ENSEMBLE_ASSIGN_OR_RETURN(InterestVolume va, Resolve(s.never_touch[n].first, a, w + ".A"));
      ENSEMBLE_ASSIGN_OR_RETURN(InterestVolume vb, Resolve(s.never_touch[n].second, b, w + ".B"));
      ks.never_touch.emplace_back(std::move(va), std::move(vb));
    }
    // A take's contact frame becomes the first aligned frame that shows it or a later one.
    for (const auto& [frame, aligned] : {std::pair{s.contact_frame_a, &key_frames[k].a},
                                         std::pair{s.contact_frame_b, &key_frames[k].b}}) {
      if (frame < 0) continue;
      const auto at = std::lower_bound(aligned->begin(), aligned->end(), frame);
      ks.contact_frames.push_back(static_cast<int>(at - aligned->begin()));
    }
    auto created = KeySegmentConstraints::Create(seg_a, seg_b, ks);
    if (!created.ok()) return InvalidArgument(where + ": " + created.status().message());
    constraints.push_back(std::move(*created));
    const KeySegmentConstraints& c = constraints.back();

    KeySegmentOutcome& out = result.key_segments[k];
    out.name = s.name;
    out.type = std::string(InteractionTypeName(ks.type));
    // B's segment pose through the baseline, in A's world: where the baseline puts the pair.
    choices[k].baseline_a = c.pose_a();
    choices[k].baseline_b = Moved(spec.baseline_b, c.pose_b());
    out.baseline = PlacementOf(choices[k].baseline_a, choices[k].baseline_b);
    const PlacementVerdict at_baseline = c.Test(out.baseline);
    out.baseline_satisfied = at_baseline.satisfied;
    out.baseline_failed = at_baseline.failed;
    if (options.baseline_only) continue;

    const PlacementTest test = [&c](const RelativePlacement& p) { return c.Test(p).satisfied; };
    const SearchResult found = SearchCoarseToFine(s.search, test);
    out.accepted_samples = static_cast<std::int64_t>(found.accepted.size());
    out.tests_run = found.tests_run;
    result.tests_run += found.tests_run;
    if (options.exhaustive_too) {
      const SearchResult all = SearchExhaustive(s.search, test);
      out.exhaustive_tests = all.tests_run;
      out.exhaustive_accepted = static_cast<std::int64_t>(all.accepted.size());
      out.exhaustive_same = all.accepted == found.accepted;
    }
    if (found.accepted.empty()) {
      return InvalidArgument(where + " (" + out.type + ") has no placement that satisfies its " +
                             "constraints among " + std::to_string(found.tests_run) +
                             " tested; at the baseline's placement: " +
                             (at_baseline.satisfied ? "satisfied" : at_baseline.failed) +
                             ". Widen its search ranges or loosen its tolerances");
    }
    for (const auto& index : found.accepted) {
      choices[k].accepted.push_back(s.search.At(index));
      const RelativePlacement& p = choices[k].accepted.back();
      choices[k].misfit.push_back(spec.weights.gaze * c.GazeMisfit(p) +
                                  spec.weights.contact_moment * c.ContactMomentMisfit(p) +
                                  spec.weights.grip * c.GripMisfit(p));
    }
    report("search", static_cast<int>(k + 1), static_cast<int>(keys));
  }
  result.seconds_search = SecondsSince(start);
  if (options.baseline_only) return result;

  // One placement per key segment, then the transitional paths.
  start = std::chrono::steady_clock::now();
  InterKeyOptions inter;
  inter.lambda = spec.weights.lambda;
  inter.heading_step_deg = spec.weights.heading_step_deg;
  inter.prior = spec.weights.prior;
  ENSEMBLE_ASSIGN_OR_RETURN(InterKeySolution solution, SolveInterKey(choices, inter));
  // Per key segment and actor, the edit applied to the baseline (constant over the segment).
  std::vector<FloorTransform> edit_a(keys), edit_b(keys);
  for (std::size_t k = 0; k < keys; ++k) {
    edit_a[k] = solution.segments[k].a_from_baseline;
    edit_b[k] = solution.segments[k].b_from_baseline;
    result.key_segments[k].chosen = choices[k].accepted[solution.segments[k].sample];
  }
  PathWeights path;
  path.lambda = spec.weights.lambda;
  path.delta = spec.weights.delta;
  path.alpha = spec.weights.alpha;
  path.v_k_m_per_frame = spec.weights.v_k_m_per_frame;
  path.r_k_rad_per_frame = spec.weights.r_k_rad_per_frame;

  // Appends a segment's frames: `edits` per output frame (moves the baseline pose).
  auto append = [&](const SegmentFrames& frames, const std::vector<FloorTransform>& edits_a,
                    const std::vector<FloorTransform>& edits_b) {
    // Consecutive key segments may share their boundary frame: it is shown once.
    const bool repeats = !frames.a.empty() && !result.a.empty() &&
                         frames.a.front() == result.a.back().take_frame &&
                         frames.b.front() == result.b.back().take_frame;
    for (std::size_t m = repeats ? 1 : 0; m < frames.a.size(); ++m) {
      ActorFrame fa;
      fa.take_frame = frames.a[m];
      fa.baseline = baseline_a(fa.take_frame);
      fa.edited = Moved(edits_a[m], fa.baseline);
      fa.world_from_take = edits_a[m];
      result.a.push_back(fa);
      ActorFrame fb;
      fb.take_frame = frames.b[m];
      fb.baseline = baseline_b(fb.take_frame);
      fb.edited = Moved(edits_b[m], fb.baseline);
      fb.world_from_take = Compose(edits_b[m], spec.baseline_b);
      result.b.push_back(fb);
    }
  };
  auto constant = [](const SegmentFrames& f, const FloorTransform& t) {
    return std::vector<FloorTransform>(f.a.size(), t);
  };
  // A transitional segment between key segments k − 1 and k, optimized per actor.
  auto optimized = [&](std::size_t k, const std::vector<int>& frames, int before, int after,
                       const std::function<FloorPose(int)>& baseline,
                       const FloorTransform& edit_before,
                       const FloorTransform& edit_after) -> Result<std::vector<FloorTransform>> {
    std::vector<FloorPose> original = {baseline(before)};
    for (int f : frames) original.push_back(baseline(f));
    original.push_back(baseline(after));
    auto edited = OptimizePath(original, Moved(edit_before, original.front()),
                               Moved(edit_after, original.back()), path);
    if (!edited.ok()) {
      return Internal("path optimization before key segment '" + spec.key_segments[k].name +
                      "' failed: " + edited.status().message());
    }
    std::vector<FloorTransform> out;
    for (std::size_t m = 1; m + 1 < edited->size(); ++m)
      out.push_back(TransformBetween(original[m], (*edited)[m]));
    return out;
  };
  for (std::size_t k = 0; k <= keys; ++k) {
    const SegmentFrames& t = transitional[k];
    if (k == 0) {
      append(t, constant(t, edit_a[0]), constant(t, edit_b[0]));
    } else if (k == keys) {
      append(t, constant(t, edit_a[keys - 1]), constant(t, edit_b[keys - 1]));
    } else if (!t.a.empty()) {
      ENSEMBLE_ASSIGN_OR_RETURN(
          auto ea, optimized(k, t.a, key_frames[k - 1].a.back(), key_frames[k].a.front(),
                             baseline_a, edit_a[k - 1], edit_a[k]));
      ENSEMBLE_ASSIGN_OR_RETURN(
          auto eb, optimized(k, t.b, key_frames[k - 1].b.back(), key_frames[k].b.front(),
                             baseline_b, edit_b[k - 1], edit_b[k]));
      append(t, ea, eb);
    }
    if (k == keys) break;
    KeySegmentOutcome& out = result.key_segments[k];
    out.first_output_frame = static_cast<int>(result.a.size());
    append(key_frames[k], constant(key_frames[k], edit_a[k]), constant(key_frames[k], edit_b[k]));
    out.last_output_frame = static_cast<int>(result.a.size()) - 1;
  }
  result.seconds_optimize = SecondsSince(start);

  // The output, checked: each key segment's constraints at the placement its transforms make.
  for (std::size_t k = 0; k < keys; ++k) {
    KeySegmentOutcome& out = result.key_segments[k];
    const ActorFrame& fa = result.a[out.first_output_frame];
    const ActorFrame& fb = result.b[out.first_output_frame];
    const FloorPose pose_a = Moved(fa.world_from_take, constraints[k].pose_a());
    const FloorPose pose_b = Moved(fb.world_from_take, constraints[k].pose_b());
    const PlacementVerdict verdict = constraints[k].Test(PlacementOf(pose_a, pose_b));
    out.constraints_satisfied = verdict.satisfied;
    out.failed = verdict.failed;
  }
  std::vector<FloorPose> base_a, base_b, edited_a, edited_b;
  for (std::size_t m = 0; m < result.a.size(); ++m) {
    base_a.push_back(result.a[m].baseline);
    edited_a.push_back(result.a[m].edited);
    base_b.push_back(result.b[m].baseline);
    edited_b.push_back(result.b[m].edited);
  }
  ENSEMBLE_ASSIGN_OR_RETURN(result.metrics_a, CompareDynamics(base_a, edited_a));
  ENSEMBLE_ASSIGN_OR_RETURN(result.metrics_b, CompareDynamics(base_b, edited_b));
  return result;
}

namespace {

nlohmann::json TransformJson(const FloorTransform& t) {
  return {{"yaw_rad", t.yaw_rad},
          {"pivot_m", {t.pivot_on_floor.x(), t.pivot_on_floor.y()}},
          {"translation_m", {t.translation_m.x(), t.translation_m.y()}}};
}

nlohmann::json PlacementJson(const RelativePlacement& p) {
  return {{"distance_m", p.distance_m},
          {"theta_a_deg", p.theta_a_rad * 180 / std::numbers::pi},
          {"theta_b_deg", p.theta_b_rad * 180 / std::numbers::pi}};
}

std::string FrameName(int frame, const char* extension) {
  char name[32];
  std::snprintf(name, sizeof name, "%05d%s", frame, extension);
  return name;
}

Status WriteJson(const nlohmann::json& j, const fs::path& path) {
  std::ofstream out(path);
  out << j.dump(1) << "\n";
  if (!out) return IoError("cannot write '" + path.string() + "'");
  return Status::Ok();
}

// An actor's mesh of a take frame, moved into the combined world.
Result<TriangleMesh> MovedMesh(const std::string& dir, int take_frame, const FloorTransform& t) {
  ENSEMBLE_ASSIGN_OR_RETURN(TriangleMesh mesh,
                            ReadPly((fs::path(dir) / FrameName(take_frame, ".ply")).string()));
  for (Eigen::Vector3f& v : mesh.vertices_in_world) v = t.Apply(v.cast<double>()).cast<float>();
  return mesh;
}

}  // namespace

Status WriteEditOutputs(const EditSpec& spec, const EditResult& result, const std::string& out_dir,
                        const EditOutputOptions& options) {
  const fs::path out(out_dir);
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) return IoError("cannot create '" + out_dir + "': " + ec.message());

  nlohmann::json frames = nlohmann::json::array();
  for (std::size_t m = 0; m < result.a.size(); ++m) {
    frames.push_back({{"frame", m},
                      {"A",
                       {{"take_frame", result.a[m].take_frame},
                        {"world_from_take", TransformJson(result.a[m].world_from_take)}}},
                      {"B",
                       {{"take_frame", result.b[m].take_frame},
                        {"world_from_take", TransformJson(result.b[m].world_from_take)}}}});
  }
  ENSEMBLE_RETURN_IF_ERROR(WriteJson(
      {{"spec", spec.source},
       {"transform", "p' = R(yaw) (p - pivot) + pivot + translation, on the floor (x, y)"},
       {"frames", frames}},
      out / "transforms.json"));

  nlohmann::json segments = nlohmann::json::array();
  std::int64_t tests = 0, exhaustive_tests = 0;
  for (const KeySegmentOutcome& k : result.key_segments) {
    nlohmann::json j = {{"name", k.name},
                        {"type", k.type},
                        {"output_frames", {k.first_output_frame, k.last_output_frame}},
                        {"constraints_satisfied", k.constraints_satisfied},
                        {"accepted_samples", k.accepted_samples},
                        {"tests_run", k.tests_run},
                        {"chosen", PlacementJson(k.chosen)},
                        {"baseline", PlacementJson(k.baseline)},
                        {"baseline_satisfied", k.baseline_satisfied}};
    if (!k.failed.empty()) j["failed"] = k.failed;
    if (!k.baseline_failed.empty()) j["baseline_failed"] = k.baseline_failed;
    if (k.exhaustive_tests > 0) {
      j["exhaustive"] = {{"tests_run", k.exhaustive_tests},
                         {"accepted_samples", k.exhaustive_accepted},
                         {"same_accepted_samples", k.exhaustive_same}};
    }
    tests += k.tests_run;
    exhaustive_tests += k.exhaustive_tests;
    segments.push_back(j);
  }
  nlohmann::json metrics = {
      {"frames", result.a.size()},
      {"key_segments", segments},
      {"actors", {{"A", result.metrics_a.ToJson()}, {"B", result.metrics_b.ToJson()}}},
      {"tests_run", tests},
      {"gaze_frames_held", {{"A", result.gaze_frames_held_a}, {"B", result.gaze_frames_held_b}}},
      {"seconds",
       {{"load", result.seconds_load},
        {"search", result.seconds_search},
        {"optimize", result.seconds_optimize}}}};
  if (exhaustive_tests > 0) {
    metrics["exhaustive_tests_run"] = exhaustive_tests;
    metrics["coarse_to_fine_test_ratio"] = static_cast<double>(exhaustive_tests) /
                                           static_cast<double>(std::max<std::int64_t>(1, tests));
  }
  ENSEMBLE_RETURN_IF_ERROR(WriteJson(metrics, out / "metrics.json"));

  ReportInputs report;
  report.title = "Ensemble edit: " + spec.source;
  ReportTrack track_a{"A", {}, {}}, track_b{"B", {}, {}};
  for (std::size_t m = 0; m < result.a.size(); ++m) {
    track_a.baseline.push_back(result.a[m].baseline);
    track_a.edited.push_back(result.a[m].edited);
    track_b.baseline.push_back(result.b[m].baseline);
    track_b.edited.push_back(result.b[m].edited);
  }
  report.tracks = {track_a, track_b};
  for (const KeySegmentOutcome& k : result.key_segments) {
    report.key_segments.push_back({k.name, k.type, k.first_output_frame, k.last_output_frame,
                                   k.constraints_satisfied, k.accepted_samples, k.tests_run,
                                   k.failed});
  }
  report.metrics = {{"A", result.metrics_a}, {"B", result.metrics_b}};

  const bool meshes = !spec.take_a.meshes_dir.empty() && !spec.take_b.meshes_dir.empty();
  if (meshes && (options.write_meshes || options.render_every > 0)) {
    fs::create_directories(out / "meshes", ec);
    fs::create_directories(out / "frames", ec);
    if (ec) return IoError("cannot create '" + (out / "meshes").string() + "': " + ec.message());
    for (std::size_t m = 0; m < result.a.size(); ++m) {
      // Every render_every-th frame, and each key segment's middle.
      bool render = options.render_every > 0 && m % options.render_every == 0;
      for (const KeySegmentOutcome& k : result.key_segments) {
        render |= options.render_every > 0 &&
                  static_cast<int>(m) == (k.first_output_frame + k.last_output_frame) / 2;
      }
      if (!options.write_meshes && !render) continue;
      ENSEMBLE_ASSIGN_OR_RETURN(
          TriangleMesh mesh_a,
          MovedMesh(spec.take_a.meshes_dir, result.a[m].take_frame, result.a[m].world_from_take));
      ENSEMBLE_ASSIGN_OR_RETURN(
          TriangleMesh mesh_b,
          MovedMesh(spec.take_b.meshes_dir, result.b[m].take_frame, result.b[m].world_from_take));
      const int frame = static_cast<int>(m);
      if (options.write_meshes) {
        TriangleMesh both = mesh_a;
        both.Append(mesh_b);
        ENSEMBLE_RETURN_IF_ERROR(
            WritePly(both, (out / "meshes" / FrameName(frame, ".ply")).string()));
      }
      if (render) {
        const std::vector<ColoredMesh> scene = {{&mesh_a, {60, 120, 230}},
                                                {&mesh_b, {230, 150, 60}}};
        const std::string png = (fs::path("frames") / FrameName(frame, ".png")).string();
        ENSEMBLE_RETURN_IF_ERROR(
            WritePng(RenderMeshes(scene, ViewOf(BoundsOf(scene))), (out / png).string()));
        report.frame_images.emplace_back(frame, png);
      }
    }
  }
  return WriteReport(report, (out / "report.html").string());
}

}  // namespace ensemble::edit
