// Studio calibration files: every camera's intrinsics and pose, in OpenCV FileStorage YAML so
// that OpenCV tools (and cv::FileStorage in any language) read them directly.
//
//   %YAML:1.0
//   cameras:
//     - id: 0
//       image_width: 1600
//       image_height: 1200
//       camera_matrix: !!opencv-matrix {rows: 3, cols: 3, dt: d, data: [...]}
//       distortion_coefficients: !!opencv-matrix {rows: 1, cols: 5, ...}   k1 k2 p1 p2 k3 [k4 k5
//       k6] rotation_cam_from_world: !!opencv-matrix {rows: 3, cols: 3, ...}
//       translation_cam_from_world: !!opencv-matrix {rows: 3, cols: 1, ...}  metres
#pragma once

#include <string>
#include <vector>

#include "core/camera_model.h"
#include "core/status.h"

namespace ensemble {

struct StudioCalibration {
  std::vector<Camera> cameras;

  const Camera* Find(CameraId id) const;
};

Status WriteCalibration(const StudioCalibration& calibration, const std::string& path);
Result<StudioCalibration> ReadCalibration(const std::string& path);

}  // namespace ensemble
