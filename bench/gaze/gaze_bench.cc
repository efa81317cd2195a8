// The gaze steps end to end (GazeEstimator) over a simulated scenario, both actors, the
// 16-camera UXGA ring, the truth mesh as the reconstruction: the gaze error per eye (Eq. 21,
// and its horizontal and vertical parts in the head's frame), how often a gaze is found, and
// each step's time.
//
//   gaze_bench [--scenario handshake] [--every 5] [--frames N] [--px-per-mm 2] [--face-surface]
//              [--track] [--no-head-profile] [--no-level-gaze] [--clipped-iris] [--eyes]
//              [--save DIR]
//
// Each frame's face search and symmetry plane start from the previous frame's faces (FaceHint)
// when the previous frame was observed; --track gives every frame such hints (the frame before
// observed, untimed), as on a live take. --no-head-profile keeps the face frame of the symmetry
// plane and the face area (GazeEstimatorOptions::use_head_profile false). --no-level-gaze
// calibrates the eyeballs with the straight-ahead gaze along the face frame's x instead of level
// (EyeballCalibrationOptions::level_gaze false). --clipped-iris refines the dark blob's iris centre
// as a disc the skin partly hides (EyeAnchorOptions::clipped_iris). --eyes prints, per frame
// (numbered) and eye, where the estimate puts the iris centre p_c and the eyeball centre p_o
// against the truth, both in the estimated face frame (mm, y to the actor's left, z up), and their
// medians: which of the two carries an eye's error.
//
// The ablation of the paper's Table 3: without --face-surface the frontal image is rendered from
// the mesh (no symmetry prior), with it from the face surface of 3.1.5; --px-per-mm sets the
// super-resolution.
//
// Each actor's eyeballs are calibrated from the frames of the scenario's first 0.8 s, in which
// the simulator has the actors look straight ahead; the rest are measured. --save writes each
// measured face's frontal image (PNG) into DIR.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <numbers>
#include <string>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "bench/bench_stats.h"
#include "core/memory.h"
#include "reconstruct/gaze/gaze_estimator.h"
#include "simulators/actor.h"
#include "simulators/scenario.h"
#include "tests/gaze/sim_views.h"

namespace ensemble::gaze {
namespace {

constexpr double kDeg = 180 / std::numbers::pi;

using bench::Percentile;

// Yaw (to the head's left) and pitch (up) of a direction in the head's frame.
Eigen::Vector2d YawPitch(const Eigen::Vector3d& d_in_world, const sim::PosedActor& actor) {
  const Eigen::Vector3d x = actor.head_forward_in_world;
  const Eigen::Vector3d y = actor.head_left_in_world;
  const Eigen::Vector3d z = x.cross(y);
  const Eigen::Vector3d d = d_in_world.normalized();
  return {std::atan2(d.dot(y), d.dot(x)), std::asin(std::clamp(d.dot(z), -1.0, 1.0))};
}

struct Measured {
  int frames = 0, found = 0;
  std::vector<double> angle_deg[2], horizontal_deg[2], vertical_deg[2], mean_gaze_deg;
  // Estimate minus truth in the estimated face frame (mm): the iris centre's and the eyeball
  // centre's y and z.
  std::vector<double> iris_dy_mm[2], iris_dz_mm[2], centre_dy_mm[2], centre_dz_mm[2];
};

int Main(int argc, char** argv) {
  std::string scenario_name = "handshake";
  std::string save_dir;
  int every = 5, max_frames = 0;
  double px_per_mm = FrontalImageOptions().pixels_per_mm;
  bool face_surface = false, track = false, head_profile = true, level_gaze = true, eyes = false;
  EyeAnchorOptions anchor_options;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--scenario" && i + 1 < argc) {
      scenario_name = argv[++i];
    } else if (a == "--every" && i + 1 < argc) {
      every = std::max(1, std::atoi(argv[++i]));
    } else if (a == "--frames" && i + 1 < argc) {
      max_frames = std::atoi(argv[++i]);
    } else if (a == "--px-per-mm" && i + 1 < argc) {
      px_per_mm = std::atof(argv[++i]);
    } else if (a == "--face-surface") {
      face_surface = true;
    } else if (a == "--track") {
      track = true;
    } else if (a == "--no-head-profile") {
      head_profile = false;
    } else if (a == "--no-level-gaze") {
      level_gaze = false;
    } else if (a == "--clipped-iris") {
      anchor_options.clipped_iris = true;
    } else if (a == "--eyes") {
      eyes = true;
    } else if (a == "--save" && i + 1 < argc) {
      save_dir = argv[++i];
    } else {
      std::fprintf(stderr,
                   "usage: gaze_bench [--scenario NAME] [--every N] [--frames N] "
                   "[--px-per-mm S] [--face-surface] [--track] [--no-head-profile] "
                   "[--no-level-gaze] [--clipped-iris] [--eyes] [--save DIR]\n");
      return 2;
    }
  }
  const sim::Scenario* scenario = sim::FindScenario(scenario_name);
  if (scenario == nullptr || scenario->kind != sim::SceneKind::kInteraction) {
    std::fprintf(stderr, "no interaction scenario '%s' (%s)\n", scenario_name.c_str(),
                 sim::ScenarioNames().c_str());
    return 2;
  }
  sim::TakePlan plan;
  plan.actors = {0, 1};
  plan.frame_count = scenario->frame_count;
  GazeEstimatorOptions options;
  options.frontal_image.pixels_per_mm = px_per_mm;
  options.face_surface = face_surface;
  options.use_head_profile = head_profile;
  options.calibration.level_gaze = level_gaze;
  GazeEstimator estimator = GazeEstimator::Create(options).value();

  const int calibration_frames = static_cast<int>(0.8 * 25);
  const int last =
      max_frames > 0 ? std::min(max_frames, scenario->frame_count) : scenario->frame_count;
  // Per actor: straight-ahead observations, then measured frames with their truth.
  struct ObservedFace {
    FaceObservation face;
    sim::PosedActor actor;
    int frame = 0;
  };
  std::array<std::vector<ObservedFace>, 2> ahead, measured;
  std::vector<GazeStepTimes> times;
  std::vector<double> faces_per_frame;
  std::vector<FaceHint> hints;
  int previous = -2, hinted = 0;
  for (int frame = 0; frame < last; frame += frame < calibration_frames ? 2 : every) {
    if (previous != frame - 1) hints.clear();
    if (track && previous != frame - 1 && frame > 0) {
      const sim::SceneFrame before = sim::SampleScene(*scenario, plan, frame - 1);
      const testing::RenderedScene scene =
          testing::RenderActors(before.actors, testing::AllCameras(), frame - 1);
      const auto before_observed = estimator.Observe(scene.mesh, scene.views);
      if (before_observed.ok()) hints = FaceHintsOf(*before_observed);
    }
    const sim::SceneFrame scene_frame = sim::SampleScene(*scenario, plan, frame);
    const testing::RenderedScene scene =
        testing::RenderActors(scene_frame.actors, testing::AllCameras(), frame);
    auto observed = estimator.Observe(scene.mesh, scene.views, hints);
    previous = frame;
    if (!observed.ok()) {
      std::fprintf(stderr, "frame %d: %s\n", frame, observed.status().message().c_str());
      continue;
    }
    hints = FaceHintsOf(*observed);
    hinted += observed->hinted;
    times.push_back(observed->times);
    faces_per_frame.push_back(static_cast<double>(observed->faces.size()));
    for (std::size_t a = 0; a < scene.actors.size() && a < 2; ++a) {
      const sim::PosedActor& actor = scene.actors[a];
      // The face area nearest the front of this actor's head.
      const FaceObservation* best = nullptr;
      double best_m = 0.1;
      for (const FaceObservation& o : observed->faces) {
        const double d = (o.face.centre_in_world -
                          (actor.head_centre_in_world + 0.08 * actor.head_forward_in_world))
                             .norm();
        if (d < best_m) best_m = d, best = &o;
      }
      if (best == nullptr) {
        std::printf("frame %3d actor %zu: no face area\n", frame, a);
        if (frame >= calibration_frames) measured[a].push_back({FaceObservation{}, actor, frame});
        continue;
      }
      // The face frame against the truth: the symmetry normal's angle, and where the truth
      // eyes' midpoint lies in the estimated frame (the frontal window is centred on its origin).
      const Eigen::Vector3d eyes_mid_in_face =
          best->face_frame.world_from_face.Inverse() *
          (0.5 * (actor.eye_centre_in_world[0] + actor.eye_centre_in_world[1]));
      std::printf(
          "frame %3d actor %zu: %d points, plane %s (normal off %.1f°, forward off %.1f°%s), truth "
          "eyes at y %.0f"
          " z %.0f mm, %s\n",
          frame, a, best->feature_points, best->symmetry_plane_found ? "yes" : "no",
          std::acos(
              std::clamp(best->face_frame.LeftInWorld().dot(actor.head_left_in_world), -1.0, 1.0)) *
              kDeg,
          std::acos(std::clamp(best->face_frame.ForwardInWorld().dot(actor.head_forward_in_world),
                               -1.0, 1.0)) *
              kDeg,
          best->head_profile_found ? " profile" : "", eyes_mid_in_face.y() * 1e3,
          eyes_mid_in_face.z() * 1e3, best->eyes_found() ? "eyes found" : best->failure.c_str());
      if (!save_dir.empty() && best->frontal) {
        cv::Mat bgr;
        cv::cvtColor(best->frontal->image, bgr, cv::COLOR_RGB2BGR);
        cv::imwrite(save_dir + "/f" + std::to_string(frame) + "_a" + std::to_string(a) + ".png",
                    bgr);
      }
      if (frame < calibration_frames) {
        ahead[a].push_back({*best, actor, frame});
      } else {
        measured[a].push_back({*best, actor, frame});
      }
    }
  }

  const bool register_anchors = std::getenv("GAZE_BENCH_NO_REGISTRATION") == nullptr;
  std::vector<double> anchor_ms;  // per face: the registration, the colours and the iris fits
  for (int a = 0; a < 2; ++a) {
    // The anchors follow the face's texture from the actor's first straight-ahead face.
    const FaceObservation* reference = nullptr;
    for (const ObservedFace& f : ahead[a]) {
      if (reference == nullptr && f.face.eyes_found()) reference = &f.face;
    }
    int registered = 0, tried = 0;
    if (register_anchors && reference != nullptr) {
      const FaceObservation ref = *reference;
      auto move = [&](FaceObservation* o) {
        if (!o->frontal) return;
        ++tried;
        const auto start = std::chrono::steady_clock::now();
        const Status s = RegisterEyeAnchors(ref, o, anchor_options);
        anchor_ms.push_back(
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                .count());
        if (s.ok()) ++registered;
        if (!s.ok()) std::printf("  %s\n", s.message().c_str());
      };
      for (ObservedFace& f : ahead[a]) move(&f.face);
      for (ObservedFace& f : measured[a]) move(&f.face);
      std::printf("actor %d: anchors registered on %d of %d faces; irises: %s\n", a, registered,
                  tried, reference->iris_fit.c_str());
    }
    std::vector<const FaceObservation*> pointers;
    for (const ObservedFace& f : ahead[a]) pointers.push_back(&f.face);
    auto models = CalibrateEyeballs(pointers, options.calibration);
    std::array<EyeballModel, 2> eyeballs = {options.typical_eyeball, options.typical_eyeball};
    if (models.ok()) {
      eyeballs = *models;
      std::printf(
          "actor %d eyeballs: left d %.1f mm t %.3f s %.3f, right d %.1f mm t %.3f s %.3f"
          " (%d frames)\n",
          a, eyeballs[0].radius_m * 1e3, eyeballs[0].t, eyeballs[0].s, eyeballs[1].radius_m * 1e3,
          eyeballs[1].t, eyeballs[1].s, eyeballs[0].frames);
    } else {
      std::printf("actor %d: calibration failed (%s); the typical eyeball stands in\n", a,
                  models.status().message().c_str());
    }
    // The straight-ahead frames too, with --eyes: what the calibration saw.
    Measured measured_eyes, ahead_eyes;
    auto measure = [&](const FaceObservation& o, const sim::PosedActor& actor, int frame,
                       Measured& m, const char* tag) {
      ++m.frames;
      const Gaze gaze = GazeFromObservation(o, eyeballs, options.iris_depth);
      if (!(gaze.confidence > 0)) return;
      ++m.found;
      const Rigid3d& world_from_face = o.face_frame.world_from_face;
      for (int e = 0; e < 2; ++e) {
        if (!(gaze.eyes[e].confidence > 0)) continue;
        const Eigen::Vector3d g = world_from_face.rotation * gaze.eyes[e].gaze_in_face;
        const Eigen::Vector3d t = actor.gaze_in_world[e];
        m.angle_deg[e].push_back(std::acos(std::clamp(g.dot(t), -1.0, 1.0)) * kDeg);
        const Eigen::Vector2d d = YawPitch(g, actor) - YawPitch(t, actor);
        m.horizontal_deg[e].push_back(std::abs(d.x()) * kDeg);
        m.vertical_deg[e].push_back(std::abs(d.y()) * kDeg);
        const Rigid3d face_from_world = world_from_face.Inverse();
        const Eigen::Vector3d centre = face_from_world * actor.eye_centre_in_world[e];
        const Eigen::Vector3d iris =
            face_from_world * (actor.eye_centre_in_world[e] + sim::body::kEyeRadius * t);
        const Eigen::Vector3d d_iris = 1e3 * (gaze.eyes[e].iris_centre_in_face - iris);
        const Eigen::Vector3d d_centre = 1e3 * (gaze.eyes[e].eyeball_centre_in_face - centre);
        m.iris_dy_mm[e].push_back(d_iris.y());
        m.iris_dz_mm[e].push_back(d_iris.z());
        m.centre_dy_mm[e].push_back(d_centre.y());
        m.centre_dz_mm[e].push_back(d_centre.z());
        if (eyes) {
          std::printf(
              "  %sframe %3d actor %d eye %d: %.1f° | iris y %+.1f z %+.1f mm (truth y %.1f z "
              "%.1f) | "
              "centre y %+.1f z %+.1f mm | truth gaze yaw %.0f° pitch %.0f°\n",
              tag, frame, a, e, m.angle_deg[e].back(), d_iris.y(), d_iris.z(), 1e3 * iris.y(),
              1e3 * iris.z(), d_centre.y(), d_centre.z(), YawPitch(t, actor).x() * kDeg,
              YawPitch(t, actor).y() * kDeg);
        }
      }
      const Eigen::Vector3d truth_mean =
          (actor.gaze_in_world[0] + actor.gaze_in_world[1]).normalized();
      m.mean_gaze_deg.push_back(
          std::acos(std::clamp(gaze.mean_gaze_in_world.dot(truth_mean), -1.0, 1.0)) * kDeg);
    };
    if (eyes) {
      for (const auto& [o, actor, frame] : ahead[a]) measure(o, actor, frame, ahead_eyes, "ahead ");
    }
    for (const auto& [o, actor, frame] : measured[a]) measure(o, actor, frame, measured_eyes, "");
    const Measured& m = measured_eyes;
    std::printf("actor %d: gaze on %d of %d measured frames\n", a, m.found, m.frames);
    const char* names[2] = {"left ", "right"};
    for (int e = 0; e < 2; ++e) {
      std::printf(
          "  %s eye (%zu): angle median %.1f° p90 %.1f° | horizontal median %.1f° p90 "
          "%.1f° | vertical median %.1f° p90 %.1f°\n",
          names[e], m.angle_deg[e].size(), Percentile(m.angle_deg[e], 0.5),
          Percentile(m.angle_deg[e], 0.9), Percentile(m.horizontal_deg[e], 0.5),
          Percentile(m.horizontal_deg[e], 0.9), Percentile(m.vertical_deg[e], 0.5),
          Percentile(m.vertical_deg[e], 0.9));
    }
    if (eyes) {
      for (int e = 0; e < 2; ++e) {
        std::printf(
            "  %s eye, estimate − truth (median mm): iris y %+.2f z %+.2f, centre y %+.2f z "
            "%+.2f\n",
            names[e], Percentile(m.iris_dy_mm[e], 0.5), Percentile(m.iris_dz_mm[e], 0.5),
            Percentile(m.centre_dy_mm[e], 0.5), Percentile(m.centre_dz_mm[e], 0.5));
      }
    }
    std::printf("  mean gaze: median %.1f° p90 %.1f°\n", Percentile(m.mean_gaze_deg, 0.5),
                Percentile(m.mean_gaze_deg, 0.9));
  }
  std::vector<double> steps[7];
  for (std::size_t i = 0; i < times.size(); ++i) {
    const double faces = std::max(1.0, faces_per_frame[i]);
    steps[0].push_back(times[i].face_area_s / faces * 1e3);
    steps[1].push_back(times[i].feature_points_s / faces * 1e3);
    steps[2].push_back(times[i].symmetry_plane_s / faces * 1e3);
    steps[3].push_back(times[i].face_surface_s / faces * 1e3);
    steps[4].push_back(times[i].frontal_image_s / faces * 1e3);
    steps[5].push_back(times[i].eye_features_s / faces * 1e3);
    steps[6].push_back(times[i].Total() / faces * 1e3);
  }
  const char* step_names[7] = {"face area",     "feature points", "symmetry plane", "face surface",
                               "frontal image", "eye features",   "total"};
  std::printf("faces found near the previous frame's on %d of %zu frames\n", hinted, times.size());
  std::printf("per face (ms, median over %zu frames):", times.size());
  for (int s = 0; s < 7; ++s) std::printf(" %s %.0f;", step_names[s], Percentile(steps[s], 0.5));
  std::printf("\n");
  if (!anchor_ms.empty()) {
    std::printf("eye anchors per face (RegisterEyeAnchors, after the steps): %.1f ms median\n",
                Percentile(anchor_ms, 0.5));
  }
  return 0;
}

}  // namespace
}  // namespace ensemble::gaze

int main(int argc, char** argv) {
  ensemble::RetainFreedMemory();  // as the ensemble binary does: see core/memory.h
  return ensemble::gaze::Main(argc, argv);
}
