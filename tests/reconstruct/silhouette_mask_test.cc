#include "reconstruct/silhouette_mask.h"

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

namespace ensemble::reconstruct {
namespace {

TEST(SilhouetteMask, RoundTripsThroughMatAcrossWordBoundaries) {
  cv::Mat mat = cv::Mat::zeros(7, 130, CV_8UC1);  // 130: three words per row, the last partial
  cv::circle(mat, {64, 3}, 3, 255, cv::FILLED);
  mat.at<std::uint8_t>(6, 129) = 17;
  const SilhouetteMask mask = SilhouetteMask::FromMat(mat);
  EXPECT_EQ(mask.words_per_row(), 3);
  EXPECT_TRUE(mask.At(129, 6));
  EXPECT_TRUE(mask.At(63, 3));
  EXPECT_TRUE(mask.At(64, 3));
  EXPECT_FALSE(mask.At(0, 0));
  EXPECT_EQ(mask.CountForeground(), cv::countNonZero(mat));
  cv::Mat back = mask.ToMat();
  EXPECT_EQ(cv::countNonZero(back != (mat != 0)), 0);
}

TEST(SilhouetteMask, IoUCountsOverlap) {
  SilhouetteMask a(100, 10);
  SilhouetteMask b(100, 10);
  EXPECT_DOUBLE_EQ(SilhouetteIoU(a, b), 1.0);
  for (int x = 0; x < 60; ++x) a.Set(x, 2, true);
  for (int x = 30; x < 90; ++x) b.Set(x, 2, true);
  EXPECT_DOUBLE_EQ(SilhouetteIoU(a, b), 30.0 / 90.0);
  b.Set(50, 2, false);
  EXPECT_FALSE(b.At(50, 2));
  EXPECT_DOUBLE_EQ(SilhouetteIoU(a, b), 29.0 / 90.0);
}

TEST(SilhouetteMask, DilationMatchesOpenCvsSquareDilation) {
  cv::Mat mat = cv::Mat::zeros(40, 200, CV_8UC1);
  cv::circle(mat, {63, 20}, 6, 255, cv::FILLED);
  cv::rectangle(mat, {120, 0}, {128, 3}, 255, cv::FILLED);
  mat.at<std::uint8_t>(39, 199) = 255;
  mat.at<std::uint8_t>(10, 0) = 255;
  for (int r : {1, 2, 3}) {
    cv::Mat expected;
    cv::dilate(mat, expected, cv::Mat::ones(2 * r + 1, 2 * r + 1, CV_8UC1));
    const cv::Mat got = SilhouetteMask::FromMat(mat).Dilated(r).ToMat();
    EXPECT_EQ(cv::countNonZero(got != expected), 0) << "radius " << r;
  }
}

}  // namespace
}  // namespace ensemble::reconstruct
