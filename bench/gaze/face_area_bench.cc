// The face area (3.1.1) over a simulated scenario, both actors, the 16-camera UXGA ring:
// how often it is found where the face is visible, how far off, and how long it takes.
//
//   face_area_bench [--scenario handshake] [--every 10] [--track] [--lbp] [--frontal FILE]
//                   [--profile FILE] [--scale-step S] [--neighbours N] [--face-px P]
//                   [--hint-age N] [--hint-radius M]
//
// --track times each frame's search with the previous frame's faces as hints (the previous
// frame searched in full, untimed), as a tracker on consecutive frames does; --hint-age N takes
// the hints from N frames before instead (a take observed every Nth frame), --hint-radius sets
// FaceAreaOptions::hint_radius_m. The others set
// FaceAreaOptions, to compare cascades: --lbp swaps both for OpenCV's LBP ones, --frontal and
// --profile name one, --face-px is detect_face_px.
//
// A face counts as visible to a camera when the camera stands within 60° of the head's forward
// direction; frames where at least 3 cameras see it are the ones the acceptance counts. A face
// area is "on" an actor when its centre lies within 5 cm of the front of that actor's head.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <string>

#include "bench/bench_stats.h"
#include "core/memory.h"
#include "simulators/scenario.h"
#include "tests/gaze/sim_views.h"

namespace ensemble::gaze {
namespace {

using bench::Percentile;

int Main(int argc, char** argv) {
  std::string scenario_name = "handshake";
  int every = 10;
  FaceAreaOptions options;
  bool track = false;
  int hint_age = 1;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--scenario" && i + 1 < argc) {
      scenario_name = argv[++i];
    } else if (a == "--every" && i + 1 < argc) {
      every = std::max(1, std::atoi(argv[++i]));
    } else if (a == "--track") {
      track = true;
    } else if (a == "--lbp") {
      options.cascades = {{"lbpcascades/lbpcascade_frontalface_improved.xml", false},
                          {"lbpcascades/lbpcascade_profileface.xml", true}};
    } else if (a == "--frontal" && i + 1 < argc) {
      options.cascades[0].file = argv[++i];
    } else if (a == "--profile" && i + 1 < argc) {
      options.cascades[1].file = argv[++i];
    } else if (a == "--neighbours" && i + 1 < argc) {
      options.cascade_min_neighbours = std::atoi(argv[++i]);
    } else if (a == "--face-px" && i + 1 < argc) {
      options.detect_face_px = std::atof(argv[++i]);
    } else if (a == "--scale-step" && i + 1 < argc) {
      options.cascade_scale_step = std::atof(argv[++i]);
    } else if (a == "--hint-age" && i + 1 < argc) {
      hint_age = std::max(1, std::atoi(argv[++i]));
    } else if (a == "--hint-radius" && i + 1 < argc) {
      options.hint_radius_m = std::atof(argv[++i]);
    } else {
      std::fprintf(stderr,
                   "usage: face_area_bench [--scenario NAME] [--every N] [--track] [--lbp] "
                   "[--frontal FILE] [--profile FILE] [--scale-step S] [--neighbours N] "
                   "[--face-px P] [--hint-age N] [--hint-radius M]\n");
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
  FaceAreaFinder finder = FaceAreaFinder::Create(options).value();
  const double cos_visible = std::cos(60 * std::numbers::pi / 180);

  int eligible = 0, found = 0, false_faces = 0, turned_away = 0, found_turned_away = 0;
  int hinted = 0;
  std::vector<double> direction_errors_deg, centre_errors_m, find_ms, full_ms;
  for (int frame = track ? hint_age : 0; frame < scenario->frame_count; frame += every) {
    std::vector<FaceHint> hints;
    if (track) {
      const sim::SceneFrame before = sim::SampleScene(*scenario, plan, frame - hint_age);
      const testing::RenderedScene scene =
          testing::RenderActors(before.actors, testing::AllCameras(), frame - hint_age);
      hints = HintsFrom(finder.Find(scene.mesh, scene.views).value().faces);
    }
    const sim::SceneFrame scene_frame = sim::SampleScene(*scenario, plan, frame);
    const testing::RenderedScene scene =
        testing::RenderActors(scene_frame.actors, testing::AllCameras(), frame);
    if (track) {  // the same frame searched in full, for the ratio
      const auto start = std::chrono::steady_clock::now();
      (void)finder.Find(scene.mesh, scene.views).value();
      full_ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
              .count());
    }
    const auto start = std::chrono::steady_clock::now();
    const FaceAreaResult result = finder.Find(scene.mesh, scene.views, hints).value();
    hinted += result.hinted;
    find_ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
            .count());
    std::vector<char> face_used(result.faces.size(), 0);
    for (const sim::PosedActor& actor : scene.actors) {
      const Eigen::Vector3d front = actor.head_centre_in_world + 0.08 * actor.head_forward_in_world;
      int seeing = 0;
      for (const GazeView& view : scene.views) {
        const Eigen::Vector3d to_camera = (view.camera.CentreInWorld() - front).normalized();
        const auto pixel = view.camera.PixelFromWorld(front);
        seeing += pixel && view.camera.intrinsics.Contains(*pixel) &&
                  to_camera.dot(actor.head_forward_in_world) > cos_visible;
      }
      int match = -1;
      for (std::size_t f = 0; f < result.faces.size(); ++f) {
        if ((result.faces[f].centre_in_world - front).norm() < 0.05) match = static_cast<int>(f);
      }
      if (match >= 0) face_used[match] = 1;
      if (seeing >= 3) {
        ++eligible;
        if (match >= 0) {
          ++found;
          const FaceArea& face = result.faces[match];
          direction_errors_deg.push_back(
              std::acos(
                  std::clamp(face.direction_in_world.dot(actor.head_forward_in_world), -1.0, 1.0)) *
              180 / std::numbers::pi);
          centre_errors_m.push_back((face.centre_in_world - front).norm());
        }
      } else if (seeing == 0) {
        ++turned_away;
        found_turned_away += match >= 0;
      }
    }
    for (char used : face_used) false_faces += !used;
    std::printf("frame %3d: %zu faces, %zu detections, %.0f ms%s\n", frame, result.faces.size(),
                result.detections.size(), find_ms.back(),
                track ? (result.hinted ? " (near the hints)" : " (searched in full)") : "");
  }
  std::printf(
      "\n%s, every %d frames: face area found on %d of %d actor-frames with the face visible to "
      ">= 3 cameras (%.1f %%); %d face areas on no actor; %d actor-frames with the face visible "
      "to no camera, %d with a face area\n",
      scenario_name.c_str(), every, found, eligible, 100.0 * found / std::max(eligible, 1),
      false_faces, turned_away, found_turned_away);
  std::printf(
      "direction error: median %.1f°, p90 %.1f°; centre error: median %.1f mm, p90 %.1f mm\n",
      Percentile(direction_errors_deg, 0.5), Percentile(direction_errors_deg, 0.9),
      1e3 * Percentile(centre_errors_m, 0.5), 1e3 * Percentile(centre_errors_m, 0.9));
  std::printf("FaceAreaFinder::Find per frame set (%zu actors, 16 views): median %.0f ms\n",
              plan.actors.size(), bench::Median(find_ms));
  if (track) {
    std::vector<double> ratio;
    for (std::size_t i = 0; i < find_ms.size(); ++i) ratio.push_back(full_ms[i] / find_ms[i]);
    std::printf(
        "tracked: %d of %zu frames found every face near the previous frame's; the full search "
        "of the same frames: median %.0f ms, %.1f times the tracked (median of the ratios)\n",
        hinted, find_ms.size(), bench::Median(full_ms), bench::Median(ratio));
  }
  return 0;
}

}  // namespace
}  // namespace ensemble::gaze

int main(int argc, char** argv) {
  ensemble::RetainFreedMemory();  // as the ensemble binary does: see core/memory.h
  return ensemble::gaze::Main(argc, argv);
}
