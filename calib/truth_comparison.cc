#include "calib/truth_comparison.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <Eigen/SVD>

namespace ensemble::calib {

namespace {

double AngleDeg(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return a.angularDistance(b) * 180.0 / std::numbers::pi;
}

// truth_from_estimate that best maps the estimated camera centres onto the true ones (Kabsch).
Rigid3d AlignCentres(const StudioCalibration& estimate, const StudioCalibration& truth) {
  std::vector<Eigen::Vector3d> a, b;
  for (const Camera& cam : estimate.cameras) {
    a.push_back(cam.CentreInWorld());
    b.push_back(truth.Find(cam.id)->CentreInWorld());
  }
  Eigen::Vector3d ca = Eigen::Vector3d::Zero(), cb = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < a.size(); ++i) ca += a[i], cb += b[i];
  ca /= static_cast<double>(a.size());
  cb /= static_cast<double>(b.size());
  if (a.size() < 3) return Rigid3d(Eigen::Quaterniond::Identity(), cb - ca);
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < a.size(); ++i) h += (a[i] - ca) * (b[i] - cb).transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d v = svd.matrixV();
  if ((v * svd.matrixU().transpose()).determinant() < 0) v.col(2) *= -1;
  const Eigen::Matrix3d r = v * svd.matrixU().transpose();
  return Rigid3d(Eigen::Quaterniond(r), cb - r * ca);
}

}  // namespace

Result<TruthComparison> CompareWithTruth(const CalibrationReport& report,
                                         const StudioCalibration& truth) {
  for (const Camera& cam : report.calibration.cameras) {
    if (truth.Find(cam.id) == nullptr)
      return NotFound(ToString(cam.id) + " is not in the true calibration");
  }
  const Camera* ref_truth = truth.Find(report.reference_camera);
  if (ref_truth == nullptr) return NotFound("the reference camera is not in the true calibration");
  TruthComparison out;
  const Rigid3d truth_from_estimate = AlignCentres(report.calibration, truth);
  for (const Camera& cam : report.calibration.cameras) {
    const Camera& t = *truth.Find(cam.id);
    out.worst_focal_relative =
        std::max({out.worst_focal_relative, std::abs(cam.intrinsics.fx / t.intrinsics.fx - 1),
                  std::abs(cam.intrinsics.fy / t.intrinsics.fy - 1)});
    out.worst_principal_point_px = std::max(
        out.worst_principal_point_px,
        std::hypot(cam.intrinsics.cx - t.intrinsics.cx, cam.intrinsics.cy - t.intrinsics.cy));
    const Rigid3d aligned = cam.cam_from_world * truth_from_estimate.Inverse();
    out.worst_rotation_deg =
        std::max(out.worst_rotation_deg, AngleDeg(aligned.rotation, t.cam_from_world.rotation));
    out.worst_centre_m = std::max(
        out.worst_centre_m, (truth_from_estimate * cam.CentreInWorld() - t.CentreInWorld()).norm());
  }
  const Eigen::Vector3d normal = truth_from_estimate.rotation * Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d origin = truth_from_estimate * Eigen::Vector3d::Zero();
  out.floor_tilt_deg = std::acos(std::clamp(normal.z(), -1.0, 1.0)) * 180 / std::numbers::pi;
  out.floor_height_m = origin.dot(normal) / normal.z();

  constexpr const char* kIntrinsicNames[9] = {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"};
  constexpr const char* kPoseNames[6] = {"rx", "ry", "rz", "tx", "ty", "tz"};
  auto count = [&out](const char* name, double error, double sigma) {
    ++out.parameters;
    out.covered_3sigma += std::abs(error) <= 3 * sigma;
    out.normalized_errors[name].push_back(error / sigma);
  };
  for (const CameraReport& c : report.cameras) {
    const Camera& t = *truth.Find(c.id);
    const auto& d = t.intrinsics.distortion.coeffs;
    const double true_intr[9] = {t.intrinsics.fx,
                                 t.intrinsics.fy,
                                 t.intrinsics.cx,
                                 t.intrinsics.cy,
                                 d[0],
                                 d[1],
                                 d[2],
                                 d[3],
                                 d[4]};
    for (int k = 0; k < 9; ++k) {
      if (c.intrinsics[k].sigma == 0) continue;  // held fixed
      count(kIntrinsicNames[k], c.intrinsics[k].value - true_intr[k], c.intrinsics[k].sigma);
    }
    if (c.id == report.reference_camera) continue;
    const Rigid3d true_cam_from_ref = t.cam_from_world * ref_truth->cam_from_world.Inverse();
    const Eigen::AngleAxisd aa(true_cam_from_ref.rotation);
    Eigen::Vector3d true_rotation = aa.angle() * aa.axis();
    // Near 180° one rotation has two angle-axis vectors: compare with the estimate's.
    const Eigen::Vector3d other = true_rotation - 2 * std::numbers::pi * aa.axis();
    if ((other - c.pose_in_reference.head<3>()).norm() <
        (true_rotation - c.pose_in_reference.head<3>()).norm())
      true_rotation = other;
    Eigen::Matrix<double, 6, 1> true_pose;
    true_pose << true_rotation, true_cam_from_ref.translation;
    for (int k = 0; k < 6; ++k)
      count(kPoseNames[k], c.pose_in_reference[k] - true_pose[k],
            std::sqrt(c.pose_covariance(k, k)));
  }
  return out;
}

}  // namespace ensemble::calib
