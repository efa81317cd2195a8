// Board observations of every camera, from a take or from folders of images, with detections
// cached per image so that a second run (another board threshold, another floor choice) does not
// detect again.
//
// Cache: one JSON file per camera in the cache directory, keyed by each image's identity (a take's
// frame index, or an image file's name, size and modification time) and the board's fingerprint;
// entries of another board or a changed file are detected again.
#pragma once

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "calib/board.h"
#include "calib/detection.h"

namespace ensemble::calib {

struct ObservationOptions {
  BoardSpec board;
  std::string cache_dir;  // empty: no cache
  int frame_step = 1;     // takes: every frame_step-th frame (the floor frames always)
  int threads = 0;        // 0: one per core
  std::function<void(const std::string&)> progress;

  Status Validate() const;
};

// Detects the board in every frame of every camera of a take. Views are frame indices as text.
Result<std::vector<CameraObservations>> ObserveTake(const std::string& take_dir,
                                                    const ObservationOptions& options,
                                                    const std::vector<std::string>& always_views);

// Detects the board in folders of images, one folder per camera (`camera name`, `folder`): every
// .png, .jpg, .jpeg, .bmp, .tif or .tiff in it, sorted by name. Views are file stems, so images of
// one instant must share a stem across folders (0001.png in every camera's folder). A file that is
// not a readable image is an error naming it.
Result<std::vector<CameraObservations>> ObserveImageFolders(
    const std::vector<std::pair<std::string, std::string>>& camera_folders,
    const ObservationOptions& options);

// The frames a take's manifest marks as the board lying on the floor (`floor_frames`: [first,
// last] in take.json's extra), as view keys; empty when it marks none.
Result<std::vector<std::string>> TakeFloorViews(const std::string& take_dir);

}  // namespace ensemble::calib
