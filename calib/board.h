// Calibration boards: a chessboard or a ChArUco board (OpenCV 4.6 aruco), described in a YAML
// board file.
//
//   type: charuco          # charuco | chessboard
//   rows: 11               # squares down the board (ChArUco: OpenCV 4.6 needs an odd count)
//   cols: 9                # squares across
//   square_m: 0.10         # side of one square, metres
//   marker_m: 0.075        # ChArUco only: side of one marker, metres (< square_m)
//   dictionary: DICT_4X4_50  # ChArUco only: an OpenCV predefined dictionary
//   thickness_m: 0.003     # optional: printed face above the floor when the board lies on it
//
// The board frame is OpenCV's object frame: origin at the outer top-left corner of the squares,
// x across (cols), y down (rows), z into the board, so the printed side faces -z. Corners are the
// inner chessboard corners, (rows - 1) × (cols - 1) of them, numbered row by row from the top-left:
// the ids OpenCV's ChArUco interpolation reports.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/status.h"

namespace ensemble::calib {

enum class BoardType { kChessboard, kCharuco };

struct BoardSpec {
  BoardType type = BoardType::kCharuco;
  // Defaults: the simulated studio's board (simulators/textures.h CharucoSpec).
  int rows = 11;
  int cols = 9;
  double square_m = 0.10;
  double marker_m = 0.075;
  std::string dictionary = "DICT_4X4_50";
  double thickness_m = 0.0;

  // Names the field that is wrong and what it must be.
  Status Validate() const;

  int corner_count() const { return (rows - 1) * (cols - 1); }
  // Inner corners in the board frame (metres, z = 0), indexed by corner id.
  std::vector<Eigen::Vector3d> CornersInBoard() const;
  // The OpenCV predefined dictionary id of `dictionary` (cv::aruco::PREDEFINED_DICTIONARY_NAME).
  Result<int> DictionaryId() const;
  // A short text that changes whenever anything that affects detection changes (cache key).
  std::string Fingerprint() const;
};

std::string BoardTypeName(BoardType type);

// Reads a board file; errors name the file and the field.
Result<BoardSpec> LoadBoardFile(const std::string& path);
Result<BoardSpec> ParseBoardYaml(const std::string& yaml_text, const std::string& source_name);
std::string BoardToYaml(const BoardSpec& spec);

}  // namespace ensemble::calib
