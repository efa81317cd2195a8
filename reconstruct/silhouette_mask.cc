#include "reconstruct/silhouette_mask.h"

#include <algorithm>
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

SilhouetteMask SilhouetteMask::Dilated(int radius_px) const {
  ENSEMBLE_CHECK(radius_px >= 0);
  SilhouetteMask out = *this;
  if (radius_px == 0 || empty()) return out;
  // Rows: each word ORed with itself shifted by 1..r bits either way (carrying across words).
  std::vector<std::uint64_t> grown(bits_.size());
  const std::uint64_t tail =
      (width_px_ % 64) == 0 ? ~std::uint64_t{0} : (std::uint64_t{1} << (width_px_ % 64)) - 1;
  for (int y = 0; y < height_px_; ++y) {
    const std::uint64_t* src = row(y);
    std::uint64_t* dst = grown.data() + static_cast<std::size_t>(y) * words_per_row_;
    for (int w = 0; w < words_per_row_; ++w) {
      const std::uint64_t prev = w > 0 ? src[w - 1] : 0;
      const std::uint64_t next = w + 1 < words_per_row_ ? src[w + 1] : 0;
      std::uint64_t acc = src[w];
      for (int k = 1; k <= radius_px && k < 64; ++k) {
        acc |= (src[w] << k) | (prev >> (64 - k)) | (src[w] >> k) | (next << (64 - k));
      }
      dst[w] = acc;
    }
    dst[words_per_row_ - 1] &= tail;
  }
  // Columns: each row ORed with the r rows above and below.
  for (int y = 0; y < height_px_; ++y) {
    std::uint64_t* dst = out.row(y);
    const int y0 = std::max(0, y - radius_px), y1 = std::min(height_px_ - 1, y + radius_px);
    for (int w = 0; w < words_per_row_; ++w) {
      std::uint64_t acc = 0;
      for (int yy = y0; yy <= y1; ++yy)
        acc |= grown[static_cast<std::size_t>(yy) * words_per_row_ + w];
      dst[w] = acc;
    }
  }
  return out;
}

std::int64_t SilhouetteIntersection(const SilhouetteMask& a, const SilhouetteMask& b) {
  ENSEMBLE_CHECK(a.width_px() == b.width_px() && a.height_px() == b.height_px());
  std::int64_t both = 0;
  for (int y = 0; y < a.height_px(); ++y) {
    for (int w = 0; w < a.words_per_row(); ++w) both += std::popcount(a.row(y)[w] & b.row(y)[w]);
  }
  return both;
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
