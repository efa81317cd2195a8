#include "edit/metrics.h"

#include <cmath>
#include <numbers>
#include <string>

namespace ensemble::edit {
namespace {

constexpr double kMmPerM = 1000.0;
constexpr double kDegPerRad = 180.0 / std::numbers::pi;

double TranslationSpeedMm(const std::vector<FloorPose>& track, std::size_t t) {
  return (track[t + 1].root_m - track[t].root_m).norm() * kMmPerM;
}
double RotationSpeedDeg(const std::vector<FloorPose>& track, std::size_t t) {
  return std::abs(WrapAngle(track[t + 1].facing_rad - track[t].facing_rad)) * kDegPerRad;
}

Status CheckFinite(const std::vector<FloorPose>& track, const char* name) {
  for (std::size_t t = 0; t < track.size(); ++t) {
    if (!track[t].root_m.allFinite() || !std::isfinite(track[t].facing_rad)) {
      return InvalidArgument(std::string("the ") + name + " track's frame " + std::to_string(t) +
                             " is not finite (root or facing is NaN or infinite)");
    }
  }
  return Status::Ok();
}

}  // namespace

nlohmann::json DynamicsMetrics::ToJson() const {
  return {{"avg_dop_mm", avg_dop_mm},
          {"msd_dop", msd_dop},
          {"avg_tv_baseline", avg_tv_baseline},
          {"avg_tv_edited", avg_tv_edited},
          {"avg_dotv", avg_dotv},
          {"msd_dotv", msd_dotv},
          {"avg_rv_baseline", avg_rv_baseline},
          {"avg_rv_edited", avg_rv_edited},
          {"avg_dorv", avg_dorv},
          {"msd_dorv", msd_dorv}};
}

Result<DynamicsMetrics> CompareDynamics(const std::vector<FloorPose>& baseline,
                                        const std::vector<FloorPose>& edited) {
  if (baseline.size() != edited.size()) {
    return InvalidArgument("the baseline track has " + std::to_string(baseline.size()) +
                           " frames and the edited track " + std::to_string(edited.size()) +
                           "; compare one actor's tracks over the same combined sequence");
  }
  if (baseline.size() < 2) {
    return InvalidArgument(
        "comparing dynamics needs at least 2 frames (velocities are "
        "differences of consecutive frames), got " +
        std::to_string(baseline.size()));
  }
  ENSEMBLE_RETURN_IF_ERROR(CheckFinite(baseline, "baseline"));
  ENSEMBLE_RETURN_IF_ERROR(CheckFinite(edited, "edited"));

  DynamicsMetrics m;
  const std::size_t n = baseline.size();
  for (std::size_t t = 0; t < n; ++t) {
    const double dop = (edited[t].root_m - baseline[t].root_m).norm() * kMmPerM;
    m.avg_dop_mm += dop;
    m.msd_dop += dop * dop;
  }
  m.avg_dop_mm /= double(n);
  m.msd_dop /= double(n);

  for (std::size_t t = 0; t + 1 < n; ++t) {
    const double tv_b = TranslationSpeedMm(baseline, t), tv_e = TranslationSpeedMm(edited, t);
    const double rv_b = RotationSpeedDeg(baseline, t), rv_e = RotationSpeedDeg(edited, t);
    m.avg_tv_baseline += tv_b;
    m.avg_tv_edited += tv_e;
    m.avg_dotv += tv_e - tv_b;
    m.msd_dotv += (tv_e - tv_b) * (tv_e - tv_b);
    m.avg_rv_baseline += rv_b;
    m.avg_rv_edited += rv_e;
    m.avg_dorv += rv_e - rv_b;
    m.msd_dorv += (rv_e - rv_b) * (rv_e - rv_b);
  }
  const double steps = double(n - 1);
  for (double* v : {&m.avg_tv_baseline, &m.avg_tv_edited, &m.avg_dotv, &m.msd_dotv,
                    &m.avg_rv_baseline, &m.avg_rv_edited, &m.avg_dorv, &m.msd_dorv}) {
    *v /= steps;
  }
  return m;
}

}  // namespace ensemble::edit
