#include "core/camera_model.h"

#include <random>

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>

namespace ensemble {
namespace {

Intrinsics RandomIntrinsics(std::mt19937& rng, int coeff_count) {
  std::uniform_real_distribution<double> f(900, 2200), c(-30, 30);
  Intrinsics in;
  in.width_px = 1600;
  in.height_px = 1200;
  in.fx = f(rng);
  in.fy = in.fx * std::uniform_real_distribution<double>(0.98, 1.02)(rng);
  in.cx = 799.5 + c(rng);
  in.cy = 599.5 + c(rng);
  // Realistic lens: moderate barrel/pincushion, small tangential terms.
  std::uniform_real_distribution<double> k1(-0.3, 0.15), k2(-0.1, 0.1), p(-1e-3, 1e-3),
      k3(-0.02, 0.02), krat(-0.05, 0.05);
  std::vector<double> d = {k1(rng), k2(rng), p(rng), p(rng)};
  if (coeff_count >= 5) d.push_back(k3(rng));
  if (coeff_count == 8) {
    d.push_back(krat(rng));
    d.push_back(krat(rng));
    d.push_back(krat(rng) * 0.2);
  }
  in.distortion = Distortion::FromVector(d).value();
  return in;
}

// A real lens maps the image one-to-one: the distortion stays monotonic out past the corners.
bool IsOneToOneOverImage(const Intrinsics& in) {
  const double corner_r = std::hypot(in.width_px / in.fx, in.height_px / in.fy) * 0.6;
  for (double angle = 0; angle < 6.3; angle += 0.1) {
    for (double r = 0; r <= corner_r * 1.5; r += corner_r / 50) {
      if (in.distortion.DistortJacobian({r * std::cos(angle), r * std::sin(angle)}).determinant() <=
          0.05) {
        return false;
      }
    }
  }
  return true;
}

Intrinsics RandomRealisticIntrinsics(std::mt19937& rng, int coeff_count) {
  while (true) {
    Intrinsics in = RandomIntrinsics(rng, coeff_count);
    if (IsOneToOneOverImage(in)) return in;
  }
}

cv::Mat CvK(const Intrinsics& in) {
  return (cv::Mat_<double>(3, 3) << in.fx, 0, in.cx, 0, in.fy, in.cy, 0, 0, 1);
}

class CameraModelVsOpenCv : public ::testing::TestWithParam<int> {};

TEST_P(CameraModelVsOpenCv, ProjectionMatchesProjectPoints) {
  std::mt19937 rng(1234 + GetParam());
  for (int trial = 0; trial < 20; ++trial) {
    Camera cam;
    cam.intrinsics = RandomRealisticIntrinsics(rng, GetParam());
    const Eigen::Vector3d axis = Eigen::Vector3d::Random().normalized();
    cam.cam_from_world =
        Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.7, axis)), Eigen::Vector3d::Random());
    std::vector<cv::Point3d> points;
    std::vector<Eigen::Vector3d> eigen_points;
    std::uniform_real_distribution<double> xy(-0.45, 0.45), z(1.0, 6.0);
    const Rigid3d world_from_cam = cam.cam_from_world.Inverse();
    for (int i = 0; i < 200; ++i) {
      const double depth = z(rng);
      const Eigen::Vector3d p_in_cam(xy(rng) * depth, xy(rng) * depth * 0.75, depth);
      const Eigen::Vector3d p_in_world = world_from_cam * p_in_cam;
      eigen_points.push_back(p_in_world);
      points.emplace_back(p_in_world.x(), p_in_world.y(), p_in_world.z());
    }
    cv::Mat rvec, tvec;
    cv::Mat r(3, 3, CV_64F);
    const Eigen::Matrix3d rot = cam.cam_from_world.RotationMatrix();
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) r.at<double>(i, j) = rot(i, j);
    cv::Rodrigues(r, rvec);
    tvec = (cv::Mat_<double>(3, 1) << cam.cam_from_world.translation.x(),
            cam.cam_from_world.translation.y(), cam.cam_from_world.translation.z());
    std::vector<cv::Point2d> projected;
    cv::projectPoints(points, rvec, tvec, CvK(cam.intrinsics), cam.intrinsics.distortion.ToVector(),
                      projected);
    for (std::size_t i = 0; i < points.size(); ++i) {
      const auto pixel = cam.PixelFromWorld(eigen_points[i]);
      ASSERT_TRUE(pixel.has_value());
      EXPECT_NEAR(pixel->x(), projected[i].x, 1e-6);
      EXPECT_NEAR(pixel->y(), projected[i].y, 1e-6);
    }
  }
}

TEST_P(CameraModelVsOpenCv, UnprojectionMatchesUndistortPoints) {
  std::mt19937 rng(99 + GetParam());
  for (int trial = 0; trial < 20; ++trial) {
    const Intrinsics in = RandomRealisticIntrinsics(rng, GetParam());
    std::vector<cv::Point2d> pixels;
    std::uniform_real_distribution<double> u(0, in.width_px - 1), v(0, in.height_px - 1);
    for (int i = 0; i < 200; ++i) pixels.emplace_back(u(rng), v(rng));
    std::vector<cv::Point2d> normalized;
    // Iterate OpenCV's fixed-point undistortion to convergence (its default is 5 iterations).
    cv::undistortPoints(pixels, normalized, CvK(in), in.distortion.ToVector(), cv::noArray(),
                        cv::noArray(), cv::TermCriteria(cv::TermCriteria::COUNT, 2000, 0));
    for (std::size_t i = 0; i < pixels.size(); ++i) {
      const auto ray = in.CamRayFromPixel({pixels[i].x, pixels[i].y});
      ASSERT_TRUE(ray.ok()) << ray.status().ToString();
      const Eigen::Vector3d cv_ray =
          Eigen::Vector3d(normalized[i].x, normalized[i].y, 1).normalized();
      const double angle_rad = std::atan2(ray->cross(cv_ray).norm(), ray->dot(cv_ray));
      EXPECT_LE(angle_rad, 1e-9) << "pixel " << pixels[i];
      // And our own model maps the ray back onto the pixel.
      const auto back = in.PixelFromCam(*ray);
      ASSERT_TRUE(back.has_value());
      EXPECT_NEAR(back->x(), pixels[i].x, 1e-6);
      EXPECT_NEAR(back->y(), pixels[i].y, 1e-6);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(DistortionModels, CameraModelVsOpenCv, ::testing::Values(4, 5, 8),
                         [](const auto& param_info) {
                           return std::to_string(param_info.param) + "coeffs";
                         });

TEST(CameraModel, PointsBehindTheCameraDoNotProject) {
  Intrinsics in;
  in.fx = in.fy = 1000;
  in.width_px = 640;
  in.height_px = 480;
  EXPECT_FALSE(in.PixelFromCam({0, 0, -1}).has_value());
  EXPECT_FALSE(in.PixelFromCam({0, 0, 0}).has_value());
}

TEST(CameraModel, WorldRayPassesThroughTheProjectedPoint) {
  Camera cam;
  cam.intrinsics.fx = cam.intrinsics.fy = 1200;
  cam.intrinsics.cx = 799.5;
  cam.intrinsics.cy = 599.5;
  cam.intrinsics.width_px = 1600;
  cam.intrinsics.height_px = 1200;
  cam.intrinsics.distortion = Distortion::FromVector({-0.2, 0.05, 0.001, -0.0005, 0.01}).value();
  cam.cam_from_world = CamFromWorldLookAt({3, 0, 1.5}, {0, 0, 1});
  const Eigen::Vector3d p_in_world(0.2, -0.3, 0.8);
  const auto pixel = cam.PixelFromWorld(p_in_world);
  ASSERT_TRUE(pixel.has_value());
  const auto ray = cam.WorldRayFromPixel(*pixel);
  ASSERT_TRUE(ray.ok());
  const Eigen::Vector3d to_point = p_in_world - ray->origin_in_world;
  const double distance_from_ray =
      (to_point - to_point.dot(ray->direction_in_world) * ray->direction_in_world).norm();
  EXPECT_LT(distance_from_ray, 1e-9);
  EXPECT_NEAR((ray->origin_in_world - Eigen::Vector3d(3, 0, 1.5)).norm(), 0, 1e-12);
}

TEST(CameraModel, DistortionRejectsUnsupportedCoefficientCounts) {
  EXPECT_FALSE(Distortion::FromVector({0.1, 0.2, 0.3}).ok());
  EXPECT_FALSE(Distortion::FromVector(std::vector<double>(14, 0.0)).ok());
  EXPECT_FALSE(Distortion::FromVector({0.1, NAN, 0, 0}).ok());
  EXPECT_TRUE(Distortion::FromVector({}).ok());
}

TEST(CameraModel, DistortJacobianMatchesFiniteDifferences) {
  const Distortion d =
      Distortion::FromVector({-0.25, 0.08, 0.0012, -0.0007, -0.01, 0.02, -0.01, 0.003}).value();
  const Eigen::Vector2d u(0.31, -0.22);
  const Eigen::Matrix2d j = d.DistortJacobian(u);
  constexpr double h = 1e-7;
  for (int c = 0; c < 2; ++c) {
    Eigen::Vector2d step = Eigen::Vector2d::Zero();
    step[c] = h;
    const Eigen::Vector2d numeric = (d.Distort(u + step) - d.Distort(u - step)) / (2 * h);
    EXPECT_NEAR(j(0, c), numeric.x(), 1e-7);
    EXPECT_NEAR(j(1, c), numeric.y(), 1e-7);
  }
}

TEST(CameraModel, UndistortFailsWhereTheLensFoldsOver) {
  // Strong barrel distortion has a maximum distorted radius; beyond it there is no preimage.
  const Distortion d = Distortion::FromVector({-0.5, 0, 0, 0}).value();
  EXPECT_FALSE(d.Undistort({2.0, 0.0}).ok());
  EXPECT_TRUE(d.Undistort({0.3, 0.1}).ok());
}

TEST(CameraModel, ValidateRejectsBadIntrinsics) {
  Intrinsics in;
  in.width_px = 640;
  in.height_px = 480;
  in.fx = 0;
  EXPECT_FALSE(in.Validate().ok());
  in.fx = 500;
  in.fy = 500;
  EXPECT_TRUE(in.Validate().ok());
  in.height_px = 0;
  EXPECT_FALSE(in.Validate().ok());
}

}  // namespace
}  // namespace ensemble
