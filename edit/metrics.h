// The editor's quantitative evaluation (the paper's Table 4, Eq. 38): per actor, how far the
// edited trajectory moved from the baseline and how much its dynamics changed.
//
// Both tracks are one actor's floor poses over the whole combined sequence, frame by frame
// (time-aligned: frame t of one is frame t of the other). Per frame t (N frames):
//   DOP_t  = |C_edited(t) − C_baseline(t)|                        (mm), t = 0 … N−1
//   TV_t   = |C(t+1) − C(t)|                                      (mm/frame), t = 0 … N−2
//   RV_t   = |wrap(φ(t+1) − φ(t))|, wrap to (−180°, 180°]         (deg/frame), t = 0 … N−2
//   DOTV_t = TV_edited(t) − TV_baseline(t),  DORV_t = RV_edited(t) − RV_baseline(t)
// "avg" is the mean over the frames where a quantity is defined; avg_dotv and avg_dorv are signed
// (the paper's "average difference": Table 4 prints a negative avg DOTV). "msd" is Eq. 38,
// (1/N) Σ (Ŷ_t − Y_t)², of the edited against the baseline quantity: msd_dop is the mean of DOP_t²
// (mm²), msd_dotv of DOTV_t² (mm²/frame²), msd_dorv of DORV_t² (deg²/frame²).
#pragma once

#include <vector>

#include <nlohmann/json.hpp>

#include "core/status.h"
#include "edit/placement.h"

namespace ensemble::edit {

struct DynamicsMetrics {
  double avg_dop_mm = 0, msd_dop = 0;             // difference of position: mm, mm²
  double avg_tv_baseline = 0, avg_tv_edited = 0;  // translation velocity, mm/frame
  double avg_dotv = 0, msd_dotv = 0;  // TV_edited − TV_baseline: mm/frame, mm²/frame²
  double avg_rv_baseline = 0, avg_rv_edited = 0;  // rotation speed, deg/frame
  double avg_dorv = 0, msd_dorv = 0;  // RV_edited − RV_baseline: deg/frame, deg²/frame²

  // Keys: avg_dop_mm, msd_dop, avg_tv_baseline, avg_tv_edited, avg_dotv, msd_dotv,
  // avg_rv_baseline, avg_rv_edited, avg_dorv, msd_dorv.
  nlohmann::json ToJson() const;
};

// One actor's baseline against its edited track. Fails unless both have the same number of
// frames, at least 2, and every pose is finite.
Result<DynamicsMetrics> CompareDynamics(const std::vector<FloorPose>& baseline,
                                        const std::vector<FloorPose>& edited);

}  // namespace ensemble::edit
