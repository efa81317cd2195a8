// Textures of the simulated studio: the photographic face, the ChArUco board, the colour chart.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "core/status.h"

namespace ensemble::sim {

// Linear RGB texels, bilinearly sampled at pixel coordinates (pixel centres at integers).
struct Texture {
  int width_px = 0;
  int height_px = 0;
  std::vector<Eigen::Vector3f> texels;

  Eigen::Vector3f Sample(float u, float v) const;
  bool empty() const { return texels.empty(); }
  static Texture FromSrgbMat(const cv::Mat& bgr8);
};

float SrgbToLinear(float srgb01);
float LinearToSrgb(float linear01);

// The face photograph: NASA's public-domain portrait of Eileen Collins (astronaut.png), which
// Debian ships in python3-skimage; scripts/install-deps extracts it into assets/.
// Searched at $ENSEMBLE_ASSETS/face/astronaut.png, then <source tree>/assets/face/astronaut.png.
Result<Texture> LoadFaceTexture();
std::string FaceTexturePath();

// Where the face texture's features are (pixels of astronaut.png) and its scale.
struct FaceTextureLayout {
  float eye_midpoint_u = 223.5f;
  float eye_midpoint_v = 101.5f;
  float metres_per_px = 0.0014f;  // 45 px between the eyes for 63 mm
  float hair_u = 226.0f;          // a texel of hair, for the back of the head
  float hair_v = 30.0f;
};

// The ChArUco board of the calibration scenes (OpenCV 4.6 aruco: an odd number of rows).
struct CharucoSpec {
  int squares_x = 9;
  int squares_y = 11;
  double square_m = 0.10;
  double marker_m = 0.075;
  int dictionary = 0;      // cv::aruco::DICT_4X4_50
  double margin_m = 0.02;  // white border around the squares
  int px_per_m = 1000;

  double width_m() const { return squares_x * square_m + 2 * margin_m; }
  double height_m() const { return squares_y * square_m + 2 * margin_m; }
};
Texture MakeCharucoTexture(const CharucoSpec& spec);
// The inner chessboard corners in the board frame (x right, y down the board, origin at the
// board's top-left outer corner, metres), indexed by the ChArUco corner id OpenCV reports.
std::vector<Eigen::Vector3d> CharucoCornersInBoard(const CharucoSpec& spec);

// The 24-patch colour chart (Macbeth ColorChecker layout, 4 rows × 6 columns, sRGB values of the
// published chart) on a black card.
struct ColorChartSpec {
  double patch_m = 0.05;
  double gap_m = 0.012;
  int px_per_m = 1000;
  double width_m() const { return 6 * patch_m + 7 * gap_m; }
  double height_m() const { return 4 * patch_m + 5 * gap_m; }
};
Texture MakeColorChartTexture(const ColorChartSpec& spec);
// The chart's sRGB patch colours, row by row.
const std::vector<Eigen::Vector3f>& ColorChartSrgb();

}  // namespace ensemble::sim
