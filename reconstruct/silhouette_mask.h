// Binary silhouettes as bit masks: one bit per pixel, rows padded to whole 64-bit words.
//
// The common currency of reconstruct/: background subtraction produces them, the visual hull
// reads them (directly at the finest level, through SilhouetteTables above it).
#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core/mat.hpp>

namespace ensemble::reconstruct {

class SilhouetteMask {
 public:
  SilhouetteMask() = default;
  // An all-background mask. Width and height must be positive (checked).
  SilhouetteMask(int width_px, int height_px);
  // Foreground where `mask` (CV_8UC1) is non-zero.
  static SilhouetteMask FromMat(const cv::Mat& mask);
  // CV_8UC1: 255 foreground, 0 background.
  cv::Mat ToMat() const;

  int width_px() const { return width_px_; }
  int height_px() const { return height_px_; }
  int words_per_row() const { return words_per_row_; }
  bool empty() const { return width_px_ == 0; }

  bool At(int x, int y) const {
    return (bits_[static_cast<std::size_t>(y) * words_per_row_ + (x >> 6)] >> (x & 63)) & 1u;
  }
  void Set(int x, int y, bool foreground);
  const std::uint64_t* row(int y) const {
    return bits_.data() + static_cast<std::size_t>(y) * words_per_row_;
  }
  std::uint64_t* row(int y) { return bits_.data() + static_cast<std::size_t>(y) * words_per_row_; }

  std::int64_t CountForeground() const;

  // The mask grown by `radius_px` pixels in every direction (a square structuring element):
  // a margin for the hull, whose voxel centres within a pixel of a silhouette's edge would
  // otherwise round outside.
  SilhouetteMask Dilated(int radius_px) const;

 private:
  int width_px_ = 0;
  int height_px_ = 0;
  int words_per_row_ = 0;
  std::vector<std::uint64_t> bits_;  // bits past width_px in a row are always zero
};

// |a ∩ b|: pixels foreground in both. Sizes must match (checked).
std::int64_t SilhouetteIntersection(const SilhouetteMask& a, const SilhouetteMask& b);

// |a ∩ b| / |a ∪ b| over the foreground (1 when both are empty). Sizes must match (checked).
double SilhouetteIoU(const SilhouetteMask& a, const SilhouetteMask& b);

}  // namespace ensemble::reconstruct
