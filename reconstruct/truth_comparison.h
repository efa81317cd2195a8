// A reconstructed take against the truth the simulator wrote beside it (DIR/truth/: silhouettes,
// occupancy and meshes per actor; simulators/studio_sim.h): for tests, the benchmark and the demo.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/status.h"

namespace ensemble::reconstruct {

struct FrameTruthComparison {
  std::int64_t frame = 0;
  std::vector<double>
      silhouette_iou;            // per camera (the take's order), when silhouettes were written
  double silhouette_missed = 0;  // true foreground pixels the silhouettes lack, all cameras
  double silhouette_extra = 0;   // silhouette pixels that are background, against the foreground
  double hull_iou = 0;           // the hull against every actor's true occupancy, together
  double true_voxels_kept = 0;   // the fraction of true voxels inside the hull
  bool mesh_watertight = false;
  bool mesh_manifold = false;
  double chamfer_m = -1;  // symmetric mean surface distance to the true meshes (-1: not asked)
  double truth_to_mesh_m = -1;  // from the true surface to the mesh (the hull's miss)
  double hausdorff_m = -1;
};

struct TruthComparison {
  std::vector<FrameTruthComparison> frames;
  // Per camera, the median over frames of its silhouette IoU; and the worst of those.
  std::vector<double> median_silhouette_iou;
  double worst_median_silhouette_iou = 0;
  double worst_hull_iou = 0;
  double median_chamfer_m = -1;
  bool all_meshes_watertight_and_manifold = false;
};

// Compares the results in `results_dir` (ReconstructTake's layout) with `take_dir`/truth for
// every frame reconstructed there. The hull's grid must be the truth's (sim::StudioGrid of the
// take's voxel size). `chamfer_samples` > 0 also measures the meshes' Chamfer distance. Fails
// when the take has no truth, or a reconstructed frame's truth is missing.
Result<TruthComparison> CompareReconstructionWithTruth(const std::string& take_dir,
                                                       const std::string& results_dir,
                                                       int chamfer_samples = 0);

}  // namespace ensemble::reconstruct
