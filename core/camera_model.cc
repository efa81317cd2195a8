#include "core/camera_model.h"

#include <cmath>
#include <sstream>

namespace ensemble {

Result<Distortion> Distortion::FromVector(const std::vector<double>& coeffs) {
  const int n = static_cast<int>(coeffs.size());
  if (n != 0 && n != 4 && n != 5 && n != 8) {
    return InvalidArgument("distortion has " + std::to_string(n) +
                           " coefficients; expected 0, 4, 5 or 8 (OpenCV order k1 k2 p1 p2 [k3 "
                           "[k4 k5 k6]]); tilted and thin-prism models are not supported");
  }
  Distortion d;
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(coeffs[i])) {
      return InvalidArgument("distortion coefficient " + std::to_string(i) + " is not finite");
    }
    d.coeffs[i] = coeffs[i];
  }
  d.count = n;
  return d;
}

bool Distortion::IsZero() const {
  for (double c : coeffs) {
    if (c != 0.0) return false;
  }
  return true;
}

namespace {
struct RadialTerms {
  double radial;         // N / D
  double d_radial_d_r2;  // derivative of N / D by r²
};

RadialTerms Radial(const std::array<double, 8>& c, double r2) {
  const double k1 = c[0], k2 = c[1], k3 = c[4], k4 = c[5], k5 = c[6], k6 = c[7];
  const double r4 = r2 * r2, r6 = r4 * r2;
  const double num = 1.0 + k1 * r2 + k2 * r4 + k3 * r6;
  const double den = 1.0 + k4 * r2 + k5 * r4 + k6 * r6;
  const double d_num = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4;
  const double d_den = k4 + 2.0 * k5 * r2 + 3.0 * k6 * r4;
  return {num / den, (d_num * den - num * d_den) / (den * den)};
}
}  // namespace

Eigen::Vector2d Distortion::Distort(const Eigen::Vector2d& u) const {
  const double x = u.x(), y = u.y();
  const double p1 = coeffs[2], p2 = coeffs[3];
  const double r2 = x * x + y * y;
  const double radial = Radial(coeffs, r2).radial;
  return {x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
          y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y};
}

Eigen::Matrix2d Distortion::DistortJacobian(const Eigen::Vector2d& u) const {
  const double x = u.x(), y = u.y();
  const double p1 = coeffs[2], p2 = coeffs[3];
  const RadialTerms r = Radial(coeffs, x * x + y * y);
  Eigen::Matrix2d j;
  j(0, 0) = r.radial + 2.0 * x * x * r.d_radial_d_r2 + 2.0 * p1 * y + 6.0 * p2 * x;
  j(0, 1) = 2.0 * x * y * r.d_radial_d_r2 + 2.0 * p1 * x + 2.0 * p2 * y;
  j(1, 0) = 2.0 * x * y * r.d_radial_d_r2 + 2.0 * p1 * x + 2.0 * p2 * y;
  j(1, 1) = r.radial + 2.0 * y * y * r.d_radial_d_r2 + 6.0 * p1 * y + 2.0 * p2 * x;
  return j;
}

Result<Eigen::Vector2d> Distortion::Undistort(const Eigen::Vector2d& distorted) const {
  if (IsZero()) return distorted;
  Eigen::Vector2d u = distorted;
  constexpr int kMaxIterations = 100;
  for (int i = 0; i < kMaxIterations; ++i) {
    const Eigen::Vector2d residual = Distort(u) - distorted;
    if (residual.norm() < 1e-15 * (1.0 + distorted.norm())) return u;
    const Eigen::Matrix2d j = DistortJacobian(u);
    const double det = j.determinant();
    if (!(std::abs(det) > 1e-12)) break;
    Eigen::Vector2d step = j.inverse() * residual;
    // Damped steps keep Newton inside the region where the lens model is one-to-one.
    const double max_step = 0.5 * (1.0 + u.norm());
    if (step.norm() > max_step) step *= max_step / step.norm();
    u -= step;
  }
  const Eigen::Vector2d residual = Distort(u) - distorted;
  if (residual.norm() < 1e-12 * (1.0 + distorted.norm()) && DistortJacobian(u).determinant() > 0) {
    return u;
  }
  std::ostringstream msg;
  msg << "cannot undistort normalized point (" << distorted.x() << ", " << distorted.y()
      << "): the lens model is not invertible there (is the point far outside the image?)";
  return OutOfRange(msg.str());
}

Status Intrinsics::Validate() const {
  if (!(std::isfinite(fx) && std::isfinite(fy) && fx > 0 && fy > 0)) {
    return InvalidArgument("focal lengths must be positive and finite (fx=" + std::to_string(fx) +
                           ", fy=" + std::to_string(fy) + ")");
  }
  if (!(std::isfinite(cx) && std::isfinite(cy))) {
    return InvalidArgument("principal point must be finite");
  }
  if (width_px <= 0 || height_px <= 0) {
    return InvalidArgument("image size must be positive (" + std::to_string(width_px) + "x" +
                           std::to_string(height_px) + ")");
  }
  return Status::Ok();
}

Eigen::Matrix3d Intrinsics::K() const {
  Eigen::Matrix3d k;
  k << fx, 0, cx, 0, fy, cy, 0, 0, 1;
  return k;
}

std::optional<Eigen::Vector2d> Intrinsics::PixelFromCam(const Eigen::Vector3d& p_in_cam) const {
  if (!(p_in_cam.z() > 0)) return std::nullopt;
  const Eigen::Vector2d normalized(p_in_cam.x() / p_in_cam.z(), p_in_cam.y() / p_in_cam.z());
  const Eigen::Vector2d d = distortion.Distort(normalized);
  return Eigen::Vector2d(fx * d.x() + cx, fy * d.y() + cy);
}

Result<Eigen::Vector3d> Intrinsics::CamRayFromPixel(const Eigen::Vector2d& pixel) const {
  const Eigen::Vector2d distorted((pixel.x() - cx) / fx, (pixel.y() - cy) / fy);
  ENSEMBLE_ASSIGN_OR_RETURN(const Eigen::Vector2d u, distortion.Undistort(distorted));
  return Eigen::Vector3d(u.x(), u.y(), 1.0).normalized();
}

bool Intrinsics::Contains(const Eigen::Vector2d& pixel) const {
  return pixel.x() >= -0.5 && pixel.y() >= -0.5 && pixel.x() < width_px - 0.5 &&
         pixel.y() < height_px - 0.5;
}

Eigen::Vector3d Camera::OpticalAxisInWorld() const {
  return cam_from_world.rotation.conjugate() * Eigen::Vector3d::UnitZ();
}

Result<Ray3d> Camera::WorldRayFromPixel(const Eigen::Vector2d& pixel) const {
  ENSEMBLE_ASSIGN_OR_RETURN(const Eigen::Vector3d ray_in_cam, intrinsics.CamRayFromPixel(pixel));
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  return Ray3d{world_from_cam.translation, world_from_cam.rotation * ray_in_cam};
}

Eigen::Matrix<double, 3, 4> Camera::ProjectionMatrix() const {
  return intrinsics.K() * cam_from_world.Matrix3x4();
}

}  // namespace ensemble
