#include "reconstruct/silhouette_mask.h"

#include <bit>

#include <opencv2/core.hpp>

#include "core/status.h"

namespace ensemble::reconstruct {

SilhouetteMask::SilhouetteMask(int width_px, int height_px)
    : width_px_(width_px), height_px_(height_px), words_per_row_((width_px + 63) / 64) {
  ENSEMBLE_CHECK(width_px > 0 && height_px > 0);
  bits_.assign(static_cast<std::size_t>(words_per_row_) * height_px_, 0);
}

SilhouetteMask SilhouetteMask::FromMat(const cv::Mat& mask) {
  ENSEMBLE_CHECK(mask.type() == CV_8UC1);
  SilhouetteMask out(mask.cols, mask.rows);
  for (int y = 0; y < mask.rows; ++y) {
    const std::uint8_t* src = mask.ptr<std::uint8_t>(y);
    std::uint64_t* dst = out.row(y);
    for (int x = 0; x < mask.cols; ++x) {
      dst[x >> 6] |= std::uint64_t{src[x] != 0} << (x & 63);
    }
  }
  return out;
}

cv::Mat SilhouetteMask::ToMat() const {
  cv::Mat mat(height_px_, width_px_, CV_8UC1);
  for (int y = 0; y < height_px_; ++y) {
    std::uint8_t* dst = mat.ptr<std::uint8_t>(y);
    for (int x = 0; x < width_px_; ++x) dst[x] = At(x, y) ? 255 : 0;
  }
  return mat;
}

void SilhouetteMask::Set(int x, int y, bool foreground) {
  std::uint64_t& word = row(y)[x >> 6];
  const std::uint64_t bit = std::uint64_t{1} << (x & 63);
  word = foreground ? (word | bit) : (word & ~bit);
}

std::int64_t SilhouetteMask::CountForeground() const {
  std::int64_t count = 0;
  for (std::uint64_t word : bits_) count += std::popcount(word);
  return count;
}

double SilhouetteIoU(const SilhouetteMask& a, const SilhouetteMask& b) {
  ENSEMBLE_CHECK(a.width_px() == b.width_px() && a.height_px() == b.height_px());
  std::int64_t both = 0;
  std::int64_t either = 0;
  for (int y = 0; y < a.height_px(); ++y) {
    for (int w = 0; w < a.words_per_row(); ++w) {
      both += std::popcount(a.row(y)[w] & b.row(y)[w]);
      either += std::popcount(a.row(y)[w] | b.row(y)[w]);
    }
  }
  return either == 0 ? 1.0 : static_cast<double>(both) / static_cast<double>(either);
}

}  // namespace ensemble::reconstruct
