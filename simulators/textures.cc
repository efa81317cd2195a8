#include "simulators/textures.h"

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#ifndef ENSEMBLE_SOURCE_DIR
#define ENSEMBLE_SOURCE_DIR "."
#endif

namespace ensemble::sim {

float SrgbToLinear(float s) {
  return s <= 0.04045f ? s / 12.92f : std::pow((s + 0.055f) / 1.055f, 2.4f);
}
float LinearToSrgb(float l) {
  l = std::clamp(l, 0.0f, 1.0f);
  return l <= 0.0031308f ? 12.92f * l : 1.055f * std::pow(l, 1.0f / 2.4f) - 0.055f;
}

Eigen::Vector3f Texture::Sample(float u, float v) const {
  u = std::clamp(u, 0.0f, static_cast<float>(width_px - 1));
  v = std::clamp(v, 0.0f, static_cast<float>(height_px - 1));
  const int x0 = std::min(static_cast<int>(u), width_px - 2 < 0 ? 0 : width_px - 2);
  const int y0 = std::min(static_cast<int>(v), height_px - 2 < 0 ? 0 : height_px - 2);
  const int x1 = std::min(x0 + 1, width_px - 1), y1 = std::min(y0 + 1, height_px - 1);
  const float fx = u - x0, fy = v - y0;
  const auto& a = texels[y0 * width_px + x0];
  const auto& b = texels[y0 * width_px + x1];
  const auto& c = texels[y1 * width_px + x0];
  const auto& d = texels[y1 * width_px + x1];
  return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy;
}

Texture Texture::FromSrgbMat(const cv::Mat& bgr8) {
  Texture t;
  t.width_px = bgr8.cols;
  t.height_px = bgr8.rows;
  t.texels.resize(static_cast<std::size_t>(t.width_px) * t.height_px);
  float lut[256];
  for (int i = 0; i < 256; ++i) lut[i] = SrgbToLinear(i / 255.0f);
  for (int y = 0; y < bgr8.rows; ++y) {
    for (int x = 0; x < bgr8.cols; ++x) {
      const auto& p = bgr8.at<cv::Vec3b>(y, x);
      t.texels[y * t.width_px + x] = {lut[p[2]], lut[p[1]], lut[p[0]]};
    }
  }
  return t;
}

std::string FaceTexturePath() {
  if (const char* env = std::getenv("ENSEMBLE_ASSETS"); env != nullptr && *env != '\0') {
    return std::string(env) + "/face/astronaut.png";
  }
  return std::string(ENSEMBLE_SOURCE_DIR) + "/assets/face/astronaut.png";
}

Result<Texture> LoadFaceTexture() {
  const std::string path = FaceTexturePath();
  if (!std::filesystem::exists(path)) {
    return NotFound("face texture '" + path +
                    "' is missing; run scripts/install-deps (it extracts "
                    "astronaut.png from Debian's python3-skimage) or set ENSEMBLE_ASSETS");
  }
  const cv::Mat image = cv::imread(path, cv::IMREAD_COLOR);
  if (image.empty()) return InvalidArgument("cannot decode face texture '" + path + "'");
  return Texture::FromSrgbMat(image);
}

Texture MakeCharucoTexture(const CharucoSpec& spec) {
  const auto dictionary = cv::aruco::getPredefinedDictionary(spec.dictionary);
  const auto board = cv::aruco::CharucoBoard::create(spec.squares_x, spec.squares_y,
                                                     static_cast<float>(spec.square_m),
                                                     static_cast<float>(spec.marker_m), dictionary);
  const int margin_px = static_cast<int>(std::lround(spec.margin_m * spec.px_per_m));
  const int w =
      static_cast<int>(std::lround(spec.squares_x * spec.square_m * spec.px_per_m)) + 2 * margin_px;
  const int h =
      static_cast<int>(std::lround(spec.squares_y * spec.square_m * spec.px_per_m)) + 2 * margin_px;
  cv::Mat gray;
  board->draw(cv::Size(w, h), gray, margin_px, 1);
  cv::Mat bgr;
  cv::cvtColor(gray, bgr, cv::COLOR_GRAY2BGR);
  return Texture::FromSrgbMat(bgr);
}

std::vector<Eigen::Vector3d> CharucoCornersInBoard(const CharucoSpec& spec) {
  // OpenCV 4.6 numbers inner corners row by row from the board's top-left square as drawn.
  std::vector<Eigen::Vector3d> corners;
  for (int j = 1; j < spec.squares_y; ++j) {
    for (int i = 1; i < spec.squares_x; ++i) {
      corners.emplace_back(spec.margin_m + i * spec.square_m, spec.margin_m + j * spec.square_m,
                           0.0);
    }
  }
  return corners;
}

const std::vector<Eigen::Vector3f>& ColorChartSrgb() {
  static const std::vector<Eigen::Vector3f> colors = [] {
    const int rgb[24][3] = {{115, 82, 68},   {194, 150, 130}, {98, 122, 157},  {87, 108, 67},
                            {133, 128, 177}, {103, 189, 170}, {214, 126, 44},  {80, 91, 166},
                            {193, 90, 99},   {94, 60, 108},   {157, 188, 64},  {224, 163, 46},
                            {56, 61, 150},   {70, 148, 73},   {175, 54, 60},   {231, 199, 31},
                            {187, 86, 149},  {8, 133, 161},   {243, 243, 242}, {200, 200, 200},
                            {160, 160, 160}, {122, 122, 121}, {85, 85, 85},    {52, 52, 52}};
    std::vector<Eigen::Vector3f> out;
    for (const auto& c : rgb) out.emplace_back(c[0] / 255.0f, c[1] / 255.0f, c[2] / 255.0f);
    return out;
  }();
  return colors;
}

Texture MakeColorChartTexture(const ColorChartSpec& spec) {
  const int w = static_cast<int>(std::lround(spec.width_m() * spec.px_per_m));
  const int h = static_cast<int>(std::lround(spec.height_m() * spec.px_per_m));
  cv::Mat bgr(h, w, CV_8UC3, cv::Scalar(20, 20, 20));
  const auto& colors = ColorChartSrgb();
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 6; ++c) {
      const Eigen::Vector3f& s = colors[r * 6 + c];
      const int x0 = static_cast<int>(
          std::lround((spec.gap_m + c * (spec.patch_m + spec.gap_m)) * spec.px_per_m));
      const int y0 = static_cast<int>(
          std::lround((spec.gap_m + r * (spec.patch_m + spec.gap_m)) * spec.px_per_m));
      const int size = static_cast<int>(std::lround(spec.patch_m * spec.px_per_m));
      cv::rectangle(bgr, cv::Rect(x0, y0, size, size),
                    cv::Scalar(s.z() * 255, s.y() * 255, s.x() * 255), cv::FILLED);
    }
  }
  return Texture::FromSrgbMat(bgr);
}

}  // namespace ensemble::sim
