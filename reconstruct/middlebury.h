// Real images through the reconstruction: the Middlebury multi-view sets (dinoSparseRing,
// templeSparseRing, ...; Seitz et al., CVPR 2006), whose `*_par.txt` gives P = K [R | t] per view.
//
// A set's objects stand on a black background, so their silhouettes come from the recipe of the
// sets' README rather than a background model: threshold the brightest channel at 0.19 of full
// scale, dilate by 10 px, erode by 7 px (a slightly generous, conservative silhouette), with an
// optional saturation test for objects whose background cloth is not quite black.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/calibration_io.h"
#include "core/image.h"
#include "core/status.h"
#include "reconstruct/silhouette_mask.h"

namespace ensemble::reconstruct {

struct MiddleburySet {
  std::string name;                      // "dinoSR", from the par file's name
  StudioCalibration calibration;         // camera i ↔ image i, ids 0..N-1, no distortion
  std::vector<std::string> image_names;  // "dinoSR0001.png"
  std::vector<Image> images;             // RGB8
  // The views the set's authors list in `*_good_silhouette_images.txt` (every view when the set
  // has no such list): the others have shadows that thresholding takes for the object.
  std::vector<bool> good_silhouette;
  // The object's tight bounding box, when the set's README gives it (world frame, metres).
  std::optional<std::pair<Eigen::Vector3d, Eigen::Vector3d>> bounding_box;
};

// Reads the set in `dir`: its one `*_par.txt`, every image it names, the good-silhouette list and
// the README's bounding box. Errors name the file.
Result<MiddleburySet> ReadMiddleburySet(const std::string& dir);

struct ThresholdSilhouetteOptions {
  double threshold = 0.19;  // of full scale, on the brightest of R, G, B
  // Pixels brighter than `threshold` but not than this are foreground only when saturated,
  // (max − min) / max ≥ min_saturation: for a coloured object on a dark, neutral cloth whose
  // sheen passes the threshold (the temple on its black cloth). Off at `threshold`.
  double unsaturated_threshold = 0.19;
  double min_saturation = 0.4;
  int dilate_px = 10;
  int erode_px = 7;

  Status Validate() const;
};

// The README's recipe on one RGB8 image.
Result<SilhouetteMask> ThresholdSilhouette(const Image& rgb8,
                                           const ThresholdSilhouetteOptions& options = {});

}  // namespace ensemble::reconstruct
