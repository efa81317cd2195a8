#include "calib/detection.h"

#include <algorithm>
#include <cmath>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

namespace ensemble::calib {

namespace {

// OpenCV 4.6's ChArUco corners are 0.5 px off (opencv/opencv#25539) and some misplaced
// (opencv/opencv_contrib#3367); cornerSubPix is unbiased where the window holds only the two
// edges that cross at the corner, so each corner is refined again from where OpenCV put it: a
// wide window first (it reaches misplaced corners), then a narrow one that stays inside the white
// margin around the markers. A window that reaches the markers' edges is pulled towards them:
// face on, the pulls of the two markers at a corner cancel, but in a foreshortened view they do
// not, and the bias is the same in every view of a camera. It made the bundle adjustment's errors
// 1.4–2.6 times the σ it reported (docs/decisions.md, "ChArUco corners").
void RefineCorners(const cv::Mat& gray8, double last_fraction, std::vector<cv::Point2f>* corners) {
  for (std::size_t k = 0; k < corners->size(); ++k) {
    double nearest = 1e9;
    for (std::size_t j = 0; j < corners->size(); ++j) {
      if (j != k) nearest = std::min(nearest, cv::norm((*corners)[j] - (*corners)[k]));
    }
    std::vector<cv::Point2f> one = {(*corners)[k]};
    for (double fraction : {0.35, last_fraction}) {
      const int half = std::clamp(static_cast<int>(fraction * nearest), 2, 10);
      cv::cornerSubPix(gray8, one, cv::Size(half, half), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 50, 1e-3));
    }
    (*corners)[k] = one[0];
  }
}

Result<BoardDetection> DetectCharuco(const cv::Mat& gray8, const BoardSpec& board) {
  ENSEMBLE_ASSIGN_OR_RETURN(const int dictionary_id, board.DictionaryId());
  const auto dictionary = cv::aruco::getPredefinedDictionary(dictionary_id);
  const auto charuco =
      cv::aruco::CharucoBoard::create(board.cols, board.rows, static_cast<float>(board.square_m),
                                      static_cast<float>(board.marker_m), dictionary);
  auto params = cv::aruco::DetectorParameters::create();
  params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_SUBPIX;
  std::vector<int> marker_ids;
  std::vector<std::vector<cv::Point2f>> marker_corners, rejected;
  cv::aruco::detectMarkers(gray8, dictionary, marker_corners, marker_ids, params, rejected);
  BoardDetection detection;
  if (marker_ids.empty()) return detection;
  // Markers the first pass missed, looked for where the board says they must be.
  cv::aruco::refineDetectedMarkers(gray8, charuco, marker_corners, marker_ids, rejected);
  std::vector<cv::Point2f> corners;
  std::vector<int> ids;
  cv::aruco::interpolateCornersCharuco(marker_corners, marker_ids, gray8, charuco, corners, ids);
  if (ids.empty()) return detection;
  // The white margin between a corner and the markers beside it, as a fraction of the square
  // (nearest corners are a square apart); 0.8 of it leaves room for the edges' blur.
  const double margin = (board.square_m - board.marker_m) / (2 * board.square_m);
  RefineCorners(gray8, std::min(0.15, 0.8 * margin), &corners);

  for (std::size_t k = 0; k < ids.size(); ++k) {
    if (ids[k] < 0 || ids[k] >= board.corner_count()) continue;
    detection.ids.push_back(ids[k]);
    detection.pixels.emplace_back(corners[k].x, corners[k].y);
  }
  return detection;
}

Result<BoardDetection> DetectChessboard(const cv::Mat& gray8, const BoardSpec& board) {
  std::vector<cv::Point2f> corners;
  BoardDetection detection;
  if (!cv::findChessboardCornersSB(gray8, cv::Size(board.cols - 1, board.rows - 1), corners,
                                   cv::CALIB_CB_EXHAUSTIVE | cv::CALIB_CB_ACCURACY)) {
    return detection;
  }
  // A chessboard is found whole, row by row, but OpenCV may start from either end. Square (0, 0)
  // (diagonally before corner 0) is black on our boards; when it is white here, the board was
  // numbered from the other end (Validate() refuses boards that look the same turned round).
  const int per_row = board.cols - 1;
  const cv::Point2f outside =
      corners[0] - 0.5f * (corners[1] - corners[0]) - 0.5f * (corners[per_row] - corners[0]);
  // Square (0, 1), beside it in the first row, is the other colour.
  const cv::Point2f beside =
      corners[0] + 0.5f * (corners[1] - corners[0]) - 0.5f * (corners[per_row] - corners[0]);
  auto at = [&](cv::Point2f p) {
    const int x = std::clamp(static_cast<int>(std::lround(p.x)), 0, gray8.cols - 1);
    const int y = std::clamp(static_cast<int>(std::lround(p.y)), 0, gray8.rows - 1);
    return static_cast<int>(gray8.at<std::uint8_t>(y, x));
  };
  if (at(outside) > at(beside)) std::reverse(corners.begin(), corners.end());
  for (std::size_t k = 0; k < corners.size(); ++k) {
    detection.ids.push_back(static_cast<int>(k));
    detection.pixels.emplace_back(corners[k].x, corners[k].y);
  }
  return detection;
}

}  // namespace

Result<BoardDetection> DetectBoard(const cv::Mat& gray8, const BoardSpec& board) {
  if (gray8.empty() || gray8.type() != CV_8UC1) {
    return InvalidArgument("board detection needs an 8-bit single-channel image");
  }
  return board.type == BoardType::kCharuco ? DetectCharuco(gray8, board)
                                           : DetectChessboard(gray8, board);
}

}  // namespace ensemble::calib
