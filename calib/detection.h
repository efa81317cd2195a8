// Board detection with subpixel refinement, and the per-image cache of detections.
//
// ChArUco: OpenCV 4.6's aruco markers, its corner interpolation, then every corner re-refined by
// cv::cornerSubPix, because OpenCV 4.6 returns ChArUco corners 0.5 px off (opencv/opencv#25539)
// and misplaces some (opencv/opencv_contrib#3367). Chessboard: cv::findChessboardCornersSB.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "calib/board.h"
#include "core/ids.h"
#include "core/status.h"

namespace ensemble::calib {

// The corners of one board seen in one image: ids (BoardSpec corner ids) and pixels.
struct BoardDetection {
  std::vector<int> ids;
  std::vector<Eigen::Vector2d> pixels;

  bool empty() const { return ids.empty(); }
  std::size_t size() const { return ids.size(); }
};

// Finds the board in an 8-bit grey image. An image without the board gives an empty detection.
Result<BoardDetection> DetectBoard(const cv::Mat& gray8, const BoardSpec& board);

// Everything one camera saw: detections keyed by view (a take's frame index as text, or an image
// file's stem, so the same key in two cameras is the same instant).
struct CameraObservations {
  CameraId id;
  std::string name;  // "cam3", or the name given on the command line
  int width_px = 0;
  int height_px = 0;
  std::map<std::string, BoardDetection> views;
};

}  // namespace ensemble::calib
