// The simulator's realism figures (issue 3's acceptance), over whole scenarios:
//   realism_bench faces [SCENARIO] [STEP] [DUMP_DIR]   Haar face detection, frontal views (≤ 30°)
//   realism_bench charuco [STEP]               ChArUco corners found and their error (≤ 45°)
//   realism_bench hull [SCENARIO] [FRAME]      visual hull of true silhouettes ⊇ true occupancy
#include <cstdio>
#include <cstdlib>
#include <string>

#include "core/memory.h"
#include "simulators/realism_checks.h"

int main(int argc, char** argv) {
  ensemble::RetainFreedMemory();  // as the ensemble binary does: see core/memory.h
  using namespace ensemble::sim;
  const std::string what = argc > 1 ? argv[1] : "faces";
  if (what == "faces") {
    const std::string scenario = argc > 2 ? argv[2] : "handshake";
    const int step = argc > 3 ? std::atoi(argv[3]) : 1;
    for (int upsample : {1, 2}) {
      const auto r = EvaluateFaceDetection(scenario, step, 30.0, upsample, argc > 4 ? argv[4] : "");
      if (!r.ok()) return std::fprintf(stderr, "%s\n", r.status().ToString().c_str()), 1;
      std::printf("faces %s step %d upsample %d: %d/%d frontal views detected (%.1f %%)\n",
                  scenario.c_str(), step, upsample, r->detected, r->views,
                  100.0 * r->detected / std::max(1, r->views));
    }
  } else if (what == "charuco") {
    const int step = argc > 2 ? std::atoi(argv[2]) : 1;
    for (bool refine : {false, true}) {
      const auto r = EvaluateCharucoDetection(step, 45.0, 16, refine);
      if (!r.ok()) return std::fprintf(stderr, "%s\n", r.status().ToString().c_str()), 1;
      std::printf(
          "%s charuco step %d: %d views, %d/%d corners (%.1f %%), %d wrong ids, error median %.3f "
          "px, p90 %.3f px, mean offset (%.3f, %.3f) px\n",
          refine ? "OpenCV + cornerSubPix" : "OpenCV 4.6 as is", step, r->views, r->corners_found,
          r->corners_expected, 100.0 * r->corners_found / std::max(1, r->corners_expected),
          r->wrong_ids, r->median_error_px, r->p90_error_px, r->mean_offset_px.x(),
          r->mean_offset_px.y());
    }
  } else if (what == "hull") {
    const std::string scenario = argc > 2 ? argv[2] : "handshake";
    const int frame = argc > 3 ? std::atoi(argv[3]) : 120;
    const auto r = CheckHullContainsOccupancy(scenario, frame, 0.01, 16);
    if (!r.ok()) return std::fprintf(stderr, "%s\n", r.status().ToString().c_str()), 1;
    std::printf("hull %s frame %d: %lld true voxels, %lld carved (%lld with a 1-pixel margin)\n",
                scenario.c_str(), frame, r->true_voxels, r->carved_true_voxels,
                r->carved_with_one_pixel_margin);
  } else {
    std::fprintf(stderr, "usage: realism_bench faces|charuco|hull ...\n");
    return 2;
  }
  return 0;
}
