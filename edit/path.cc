#include "edit/path.h"

#include <ceres/ceres.h>

#include <cmath>
#include <string>

namespace ensemble::edit {
namespace {

Eigen::Vector2d Unit(double rad) {
  return {std::cos(rad), std::sin(rad)};
}

bool Finite(const FloorPose& pose) {
  return pose.root_m.allFinite() && std::isfinite(pose.facing_rad);
}

// What Eq. 29 needs of the original at interior frame i: its second and (halved) central
// differences, of roots and of unit facings, and the weights of its speed terms.
struct OriginalFrame {
  Eigen::Vector2d accel_c, vel_c, accel_f, vel_f;
  double omega_c = 0, omega_f = 0;
};

std::vector<OriginalFrame> DescribeOriginal(const std::vector<FloorPose>& original,
                                            const PathWeights& w) {
  const std::size_t m = original.size() - 1;
  std::vector<Eigen::Vector2d> f(m + 1);
  for (std::size_t i = 0; i <= m; ++i) f[i] = Unit(original[i].facing_rad);
  std::vector<OriginalFrame> out(m + 1);  // entries 0 and m unused
  for (std::size_t i = 1; i < m; ++i) {
    const Eigen::Vector2d& c0 = original[i - 1].root_m;
    const Eigen::Vector2d& c1 = original[i].root_m;
    const Eigen::Vector2d& c2 = original[i + 1].root_m;
    OriginalFrame& o = out[i];
    o.accel_c = c0 - 2 * c1 + c2;
    o.vel_c = (c0 - c2) / 2;
    o.accel_f = f[i - 1] - 2 * f[i] + f[i + 1];
    o.vel_f = (f[i - 1] - f[i + 1]) / 2;
    const double v = ((c0 - c1).norm() + (c1 - c2).norm()) / 2;                  // Eq. 36
    const double r = ((f[i - 1] - f[i]).norm() + (f[i] - f[i + 1]).norm()) / 2;  // Eq. 37
    o.omega_c = SpeedWeight(v, w.v_k_m_per_frame, w.alpha);
    o.omega_f = SpeedWeight(r, w.r_k_rad_per_frame, w.alpha);
  }
  return out;
}

// Eq. 30 and 32 at one frame, each scaled by the square root of its weight so that the squared
// residual is the weighted term. Parameters: the roots of frames i−1, i, i+1.
struct TranslationTerm {
  Eigen::Vector2d accel, vel;
  double sqrt_accel_weight, sqrt_speed_weight;

  template <typename T>
  bool operator()(const T* c0, const T* c1, const T* c2, T* r) const {
    for (int k = 0; k < 2; ++k) {
      r[k] = sqrt_accel_weight * (accel[k] - (c0[k] - 2.0 * c1[k] + c2[k]));
      r[2 + k] = sqrt_speed_weight * (vel[k] - (c0[k] - c2[k]) / 2.0);
    }
    return true;
  }
};

// Eq. 31 and 33 at one frame, weighted like TranslationTerm (λ included). Parameters: the facing
// angles of frames i−1, i, i+1; the residual sees their unit vectors.
struct FacingTerm {
  Eigen::Vector2d accel, vel;
  double sqrt_accel_weight, sqrt_speed_weight;

  template <typename T>
  bool operator()(const T* p0, const T* p1, const T* p2, T* r) const {
    using std::cos;
    using std::sin;
    const T f0[2] = {cos(p0[0]), sin(p0[0])};
    const T f1[2] = {cos(p1[0]), sin(p1[0])};
    const T f2[2] = {cos(p2[0]), sin(p2[0])};
    for (int k = 0; k < 2; ++k) {
      r[k] = sqrt_accel_weight * (accel[k] - (f0[k] - 2.0 * f1[k] + f2[k]));
      r[2 + k] = sqrt_speed_weight * (vel[k] - (f0[k] - f2[k]) / 2.0);
    }
    return true;
  }
};

std::string Text(const FloorPose& p) {
  return "(" + std::to_string(p.root_m.x()) + ", " + std::to_string(p.root_m.y()) + " m, " +
         std::to_string(p.facing_rad) + " rad)";
}

Status CheckPoses(const std::vector<FloorPose>& poses, const char* what) {
  if (poses.size() < 3) {
    return InvalidArgument(std::string("path optimization needs a transitional segment of at least "
                                       "3 frames (m >= 2: two fixed ends and a free frame); the ") +
                           what + " has " + std::to_string(poses.size()));
  }
  for (std::size_t i = 0; i < poses.size(); ++i) {
    if (!Finite(poses[i])) {
      return InvalidArgument(std::string("path optimization: the ") + what + "'s frame " +
                             std::to_string(i) + " is not finite " + Text(poses[i]));
    }
  }
  return Status::Ok();
}

}  // namespace

Status PathWeights::Validate() const {
  auto bad = [](const char* name, double value, const char* want) {
    return InvalidArgument(std::string("path weight ") + name + " must be " + want + ", not " +
                           std::to_string(value));
  };
  if (!(std::isfinite(lambda) && lambda >= 0))
    return bad("lambda", lambda, "a finite number >= 0 (rotation against translation)");
  if (!(std::isfinite(delta) && delta >= 0 && delta <= 1))
    return bad("delta", delta, "in [0, 1] (acceleration against speed terms; 0.5 weighs both)");
  if (!(std::isfinite(alpha) && alpha >= 0))
    return bad("alpha", alpha, "a finite number >= 0 (steepness of Eq. 34-35, per unit/frame)");
  if (!(std::isfinite(v_k_m_per_frame) && v_k_m_per_frame >= 0))
    return bad("v_k_m_per_frame", v_k_m_per_frame, "a finite speed >= 0 in m/frame");
  if (!(std::isfinite(r_k_rad_per_frame) && r_k_rad_per_frame >= 0))
    return bad("r_k_rad_per_frame", r_k_rad_per_frame, "a finite rotation speed >= 0 in rad/frame");
  return Status::Ok();
}

double SpeedWeight(double speed, double knee, double alpha) {
  const double x = alpha * (speed - knee);
  if (x >= 0) {
    const double e = std::exp(-x);  // in (0, 1]: no overflow
    return e / (1 + e);
  }
  return 1 / (1 + std::exp(x));
}

Result<std::vector<FloorPose>> OptimizePath(const std::vector<FloorPose>& original,
                                            const FloorPose& edited_first,
                                            const FloorPose& edited_last,
                                            const PathWeights& weights) {
  ENSEMBLE_RETURN_IF_ERROR(weights.Validate());
  ENSEMBLE_RETURN_IF_ERROR(CheckPoses(original, "original segment"));
  if (!Finite(edited_first) || !Finite(edited_last)) {
    return InvalidArgument("path optimization: an edited end is not finite: first " +
                           Text(edited_first) + ", last " + Text(edited_last));
  }
  const std::size_t m = original.size() - 1;
  const std::vector<OriginalFrame> frames = DescribeOriginal(original, weights);

  // Start: the original moved by the end offsets blended over i/m. The facing offsets are taken
  // the short way: the last one within π of the first.
  const Eigen::Vector2d d0 = edited_first.root_m - original[0].root_m;
  const Eigen::Vector2d dm = edited_last.root_m - original[m].root_m;
  const double a0 = WrapAngle(edited_first.facing_rad - original[0].facing_rad);
  const double am = a0 + WrapAngle(edited_last.facing_rad - original[m].facing_rad - a0);
  std::vector<double> roots(2 * (m + 1)), facings(m + 1);
  for (std::size_t i = 0; i <= m; ++i) {
    const double t = static_cast<double>(i) / static_cast<double>(m);
    const Eigen::Vector2d c = original[i].root_m + (1 - t) * d0 + t * dm;
    roots[2 * i] = c.x();
    roots[2 * i + 1] = c.y();
    facings[i] = original[i].facing_rad + (1 - t) * a0 + t * am;
  }

  // Translations and facings share no term: two problems. The translation one is quadratic and
  // starts near Gauss-Newton, which solves it in one step (Ceres' default radius damps the flat
  // modes of Eq. 32, left nearly free, for many steps); the facing one is not, and keeps Ceres'
  // default radius so that a first step cannot leap to another branch of the turn.
  ceres::Problem translation, facing;
  const double d = weights.delta;
  for (std::size_t i = 1; i < m; ++i) {
    const OriginalFrame& o = frames[i];
    translation.AddResidualBlock(
        new ceres::AutoDiffCostFunction<TranslationTerm, 4, 2, 2, 2>(
            new TranslationTerm{o.accel_c, o.vel_c, std::sqrt(d), std::sqrt((1 - d) * o.omega_c)}),
        nullptr, &roots[2 * (i - 1)], &roots[2 * i], &roots[2 * (i + 1)]);
    // λ = 0 leaves the facings at the start: there is nothing to choose them by.
    if (weights.lambda > 0) {
      facing.AddResidualBlock(new ceres::AutoDiffCostFunction<FacingTerm, 4, 1, 1, 1>(
                                  new FacingTerm{o.accel_f, o.vel_f, std::sqrt(weights.lambda * d),
                                                 std::sqrt(weights.lambda * (1 - d) * o.omega_f)}),
                              nullptr, &facings[i - 1], &facings[i], &facings[i + 1]);
    }
  }
  // The key segments fix both ends.
  translation.SetParameterBlockConstant(&roots[0]);
  translation.SetParameterBlockConstant(&roots[2 * m]);
  if (weights.lambda > 0) {
    facing.SetParameterBlockConstant(&facings[0]);
    facing.SetParameterBlockConstant(&facings[m]);
  }

  ceres::Solver::Options options;
  // The normal equations are banded (each frame sees two neighbours on either side): sparse
  // Cholesky is linear in m, where dense QR is cubic.
  options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  if (!ceres::IsSparseLinearAlgebraLibraryTypeAvailable(
          options.sparse_linear_algebra_library_type)) {
    options.linear_solver_type = ceres::DENSE_QR;
  }
  options.num_threads = 1;  // a few hundred frames: threads cost more than they save
  options.max_num_iterations = 100;
  options.function_tolerance = 1e-12;
  options.gradient_tolerance = 1e-14;
  options.parameter_tolerance = 1e-12;
  options.logging_type = ceres::SILENT;  // libraries never print
  auto solve = [&](ceres::Problem& problem, double radius, const char* what) -> Status {
    if (problem.NumResidualBlocks() == 0) return Status::Ok();
    ceres::Solver::Options o = options;
    o.initial_trust_region_radius = radius;
    ceres::Solver::Summary summary;
    ceres::Solve(o, &problem, &summary);
    // NO_CONVERGENCE (the iteration limit) still returns a path no worse than the start.
    if (summary.termination_type == ceres::FAILURE || !summary.IsSolutionUsable()) {
      return Internal("path optimization of a " + std::to_string(m + 1) +
                      "-frame transitional segment failed in Ceres (" + what +
                      "): " + summary.message);
    }
    return Status::Ok();
  };
  ENSEMBLE_RETURN_IF_ERROR(solve(translation, 1e8, "translation"));
  ENSEMBLE_RETURN_IF_ERROR(
      solve(facing, ceres::Solver::Options().initial_trust_region_radius, "facing"));

  std::vector<FloorPose> out(m + 1);
  out[0] = edited_first;
  out[m] = edited_last;
  for (std::size_t i = 1; i < m; ++i) {
    out[i].root_m = {roots[2 * i], roots[2 * i + 1]};
    out[i].facing_rad = facings[i];
  }
  return out;
}

Result<double> PathObjective(const std::vector<FloorPose>& original,
                             const std::vector<FloorPose>& edited, const PathWeights& weights) {
  ENSEMBLE_RETURN_IF_ERROR(weights.Validate());
  ENSEMBLE_RETURN_IF_ERROR(CheckPoses(original, "original segment"));
  ENSEMBLE_RETURN_IF_ERROR(CheckPoses(edited, "edited segment"));
  if (edited.size() != original.size()) {
    return InvalidArgument("path objective: the edited segment has " +
                           std::to_string(edited.size()) + " frames, the original " +
                           std::to_string(original.size()) + "; they must match");
  }
  const std::vector<OriginalFrame> frames = DescribeOriginal(original, weights);
  const double d = weights.delta;
  double f = 0;
  for (std::size_t i = 1; i + 1 < edited.size(); ++i) {
    const OriginalFrame& o = frames[i];
    const Eigen::Vector2d& c0 = edited[i - 1].root_m;
    const Eigen::Vector2d& c1 = edited[i].root_m;
    const Eigen::Vector2d& c2 = edited[i + 1].root_m;
    const Eigen::Vector2d f0 = Unit(edited[i - 1].facing_rad);
    const Eigen::Vector2d f1 = Unit(edited[i].facing_rad);
    const Eigen::Vector2d f2 = Unit(edited[i + 1].facing_rad);
    f += d * (o.accel_c - (c0 - 2 * c1 + c2)).squaredNorm() +
         (1 - d) * o.omega_c * (o.vel_c - (c0 - c2) / 2).squaredNorm() +
         weights.lambda * (d * (o.accel_f - (f0 - 2 * f1 + f2)).squaredNorm() +
                           (1 - d) * o.omega_f * (o.vel_f - (f0 - f2) / 2).squaredNorm());
  }
  return f;
}

}  // namespace ensemble::edit
