#include "core/calibration_io.h"

#include <cstdio>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

namespace ensemble {
namespace {

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          (name + "-" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "-" +
           std::to_string(std::hash<std::string>()(
               ::testing::UnitTest::GetInstance()->current_test_info()->name()))))
      .string();
}

TEST(CalibrationIo, WritesOpenCvReadableYamlThatReadsBackExactly) {
  StudioCalibration calib;
  for (int i = 0; i < 3; ++i) {
    Camera cam;
    cam.id = CameraId(static_cast<std::uint16_t>(10 + i));
    cam.intrinsics.fx = 1500 + i;
    cam.intrinsics.fy = 1501 + i;
    cam.intrinsics.cx = 799.5;
    cam.intrinsics.cy = 599.5;
    cam.intrinsics.width_px = 1600;
    cam.intrinsics.height_px = 1200;
    cam.intrinsics.distortion =
        Distortion::FromVector({-0.1 * i, 0.01, 1e-4, -2e-4, 0.001}).value();
    cam.cam_from_world = CamFromWorldLookAt({3.0 * std::cos(i), 3.0 * std::sin(i), 1.5}, {0, 0, 1});
    calib.cameras.push_back(cam);
  }
  const std::string path = TempPath("calib") + ".yaml";
  ASSERT_TRUE(WriteCalibration(calib, path).ok());

  cv::FileStorage fs(path, cv::FileStorage::READ);
  ASSERT_TRUE(fs.isOpened());
  cv::Mat k;
  fs["cameras"][1]["camera_matrix"] >> k;
  EXPECT_DOUBLE_EQ(k.at<double>(0, 0), 1501);
  fs.release();

  const auto back = ReadCalibration(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ASSERT_EQ(back->cameras.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    const Camera& a = calib.cameras[i];
    const Camera& b = back->cameras[i];
    EXPECT_EQ(a.id, b.id);
    EXPECT_DOUBLE_EQ(a.intrinsics.fy, b.intrinsics.fy);
    EXPECT_EQ(a.intrinsics.distortion.ToVector(), b.intrinsics.distortion.ToVector());
    EXPECT_LT((a.CentreInWorld() - b.CentreInWorld()).norm(), 1e-12);
    EXPECT_LT(a.cam_from_world.rotation.angularDistance(b.cam_from_world.rotation), 1e-12);
  }
  std::remove(path.c_str());
}

TEST(CalibrationIo, RejectsBadFiles) {
  EXPECT_EQ(ReadCalibration("/nonexistent.yaml").status().code(), StatusCode::kNotFound);
  const std::string path = TempPath("badcalib") + ".yaml";
  {
    std::ofstream out(path);
    out << "%YAML:1.0\ncameras:\n  - { id: 0, image_width: 10, image_height: 10 }\n";
  }
  const auto result = ReadCalibration(path);
  ASSERT_FALSE(result.ok());
  EXPECT_NE(result.status().message().find("missing matrix 'camera_matrix'"), std::string::npos)
      << result.status().message();
  std::remove(path.c_str());
}

}  // namespace
}  // namespace ensemble
