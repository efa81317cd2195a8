#include "core/calibration_io.h"

#include <cmath>
#include <filesystem>
#include <set>

#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>

namespace ensemble {

const Camera* StudioCalibration::Find(CameraId id) const {
  for (const auto& c : cameras) {
    if (c.id == id) return &c;
  }
  return nullptr;
}

Status WriteCalibration(const StudioCalibration& calibration, const std::string& path) {
  try {
    cv::FileStorage fs(path, cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
    if (!fs.isOpened()) return IoError("cannot write calibration '" + path + "'");
    fs << "cameras"
       << "[";
    for (const Camera& cam : calibration.cameras) {
      cv::Mat k, r, t;
      cv::eigen2cv(cam.intrinsics.K(), k);
      cv::eigen2cv(cam.cam_from_world.RotationMatrix(), r);
      cv::eigen2cv(cam.cam_from_world.translation, t);
      const std::vector<double> dist = cam.intrinsics.distortion.ToVector();
      fs << "{";
      fs << "id" << static_cast<int>(cam.id.value());
      fs << "image_width" << cam.intrinsics.width_px;
      fs << "image_height" << cam.intrinsics.height_px;
      fs << "camera_matrix" << k;
      fs << "distortion_coefficients" << cv::Mat(dist, /*copyData=*/true).reshape(1, 1);
      fs << "rotation_cam_from_world" << r;
      fs << "translation_cam_from_world" << t;
      fs << "}";
    }
    fs << "]";
    fs.release();
  } catch (const cv::Exception& e) {
    return IoError("cannot write calibration '" + path + "': " + e.what());
  }
  return Status::Ok();
}

namespace {
Result<cv::Mat> ReadMatrix(const cv::FileNode& node, const char* name, int rows, int cols,
                           const std::string& where) {
  cv::Mat m;
  node[name] >> m;
  if (m.empty()) return InvalidArgument(where + ": missing matrix '" + name + "'");
  if ((rows > 0 && m.rows != rows) || (cols > 0 && m.cols != cols)) {
    return InvalidArgument(where + ": '" + name + "' is " + std::to_string(m.rows) + "x" +
                           std::to_string(m.cols) + ", expected " + std::to_string(rows) + "x" +
                           std::to_string(cols));
  }
  m.convertTo(m, CV_64F);
  for (int i = 0; i < m.rows; ++i) {
    for (int j = 0; j < m.cols; ++j) {
      if (!std::isfinite(m.at<double>(i, j))) {
        return InvalidArgument(where + ": '" + name + "' has a non-finite entry");
      }
    }
  }
  return m;
}
}  // namespace

Result<StudioCalibration> ReadCalibration(const std::string& path) {
  if (!std::filesystem::exists(path))
    return NotFound("calibration file '" + path + "' does not exist");
  StudioCalibration calibration;
  try {
    cv::FileStorage fs(path, cv::FileStorage::READ);
    if (!fs.isOpened()) return InvalidArgument("'" + path + "' is not an OpenCV FileStorage file");
    const cv::FileNode cameras = fs["cameras"];
    if (!cameras.isSeq()) return InvalidArgument(path + ": missing the 'cameras' list");
    std::set<CameraId> seen;
    int index = 0;
    for (const auto& node : cameras) {
      const std::string where = path + ": cameras[" + std::to_string(index++) + "]";
      if (node["id"].empty() || !node["id"].isInt())
        return InvalidArgument(where + ": missing integer 'id'");
      const int id = static_cast<int>(node["id"]);
      if (id < 0 || id > 65535)
        return InvalidArgument(where + ": id " + std::to_string(id) + " outside 0..65535");
      Camera cam;
      cam.id = CameraId(static_cast<std::uint16_t>(id));
      if (!seen.insert(cam.id).second)
        return InvalidArgument(where + ": duplicate camera id " + std::to_string(id));
      cam.intrinsics.width_px = static_cast<int>(node["image_width"]);
      cam.intrinsics.height_px = static_cast<int>(node["image_height"]);
      ENSEMBLE_ASSIGN_OR_RETURN(const cv::Mat k, ReadMatrix(node, "camera_matrix", 3, 3, where));
      ENSEMBLE_ASSIGN_OR_RETURN(const cv::Mat r,
                                ReadMatrix(node, "rotation_cam_from_world", 3, 3, where));
      ENSEMBLE_ASSIGN_OR_RETURN(const cv::Mat t,
                                ReadMatrix(node, "translation_cam_from_world", 3, 1, where));
      cam.intrinsics.fx = k.at<double>(0, 0);
      cam.intrinsics.fy = k.at<double>(1, 1);
      cam.intrinsics.cx = k.at<double>(0, 2);
      cam.intrinsics.cy = k.at<double>(1, 2);
      std::vector<double> dist;
      if (!node["distortion_coefficients"].empty()) {
        cv::Mat d;
        node["distortion_coefficients"] >> d;
        d.convertTo(d, CV_64F);
        dist.assign(d.begin<double>(), d.end<double>());
      }
      auto distortion = Distortion::FromVector(dist);
      if (!distortion.ok()) return distortion.status().WithContext(where);
      cam.intrinsics.distortion = *distortion;
      if (Status s = cam.intrinsics.Validate(); !s.ok()) return s.WithContext(where);
      Eigen::Matrix3d rotation;
      Eigen::Vector3d translation;
      cv::cv2eigen(r, rotation);
      cv::cv2eigen(t, translation);
      if ((rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).norm() > 1e-6 ||
          rotation.determinant() < 0) {
        return InvalidArgument(where + ": 'rotation_cam_from_world' is not a rotation matrix");
      }
      cam.cam_from_world = Rigid3d(Eigen::Quaterniond(rotation), translation);
      calibration.cameras.push_back(cam);
    }
  } catch (const cv::Exception& e) {
    return InvalidArgument("cannot read calibration '" + path + "': " + e.what());
  }
  return calibration;
}

}  // namespace ensemble
