// The multi-party interaction dictionary (the paper's Table 1, Eq. 2–11): the spatiotemporal
// constraints a pair of Action History Volumes (A, B) must satisfy to be an interaction of a type.
//
// An AHV's surface has three regions: − where the action starts (voxels occupied from the
// segment's first frame), + where it ends (occupied up to its last), 0 the rest. A type pairs a
// region of A's with one of B's:
//
//   +&−     push / pull            Eq. 3: at shared voxels A lasts to T_end, B was there at T_start
//   0&0(a)  contact throughout     Eq. 4: the interest volumes touch at every frame
//   0&0(b)  contact at some moment Eq. 5: they touch at some frame
//   0&0(c)  no contact, A after B  Eq. 6: at shared voxels A arrives after B left; or, augmented
//                                  (Eq. 11): no shared voxel is held by both at the same time
//   +&+     attack / guard         Eq. 7: at shared voxels both last to T_end
//   −&−     after attack / guard   Eq. 8: at shared voxels both were there at T_start
//   +&0     punch                  Eq. 9: at shared voxels A lasts to T_end
//   −&0     after punch            Eq. 10: at shared voxels A was there at T_start
//
// and every type asks the two AHVs to touch (Eq. 2). "Shared voxels" are pairs (a, b) of A's and
// B's voxels within `contact_voxels` of each other (Chebyshev distance; 0: the same voxel), and
// "= T_start" / "= T_end" hold within `same_time_frames`. A voxel's start is its first interval's
// start and its end its last interval's end (the paper's directional types are for simple AHVs,
// one interval per voxel; 0&0 types use every interval).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"
#include "edit/ahv.h"

namespace ensemble::edit {

enum class InteractionType {
  kPushPull,             // "+&-"
  kContactThroughout,    // "0&0a"
  kContactAtSomeMoment,  // "0&0b"
  kNoContactAfter,       // "0&0c"
  kAttackGuard,          // "+&+"
  kAfterAttackGuard,     // "-&-"
  kPunch,                // "+&0"
  kAfterPunch,           // "-&0"
};
inline constexpr InteractionType kAllInteractionTypes[] = {InteractionType::kPushPull,
                                                           InteractionType::kContactThroughout,
                                                           InteractionType::kContactAtSomeMoment,
                                                           InteractionType::kNoContactAfter,
                                                           InteractionType::kAttackGuard,
                                                           InteractionType::kAfterAttackGuard,
                                                           InteractionType::kPunch,
                                                           InteractionType::kAfterPunch};

std::string_view InteractionTypeName(InteractionType type);  // "+&-", "0&0a", ...
// Accepts the names above, and "push", "contact", "touch", "dodge", "attack_guard",
// "after_attack_guard", "punch", "after_punch"; the error lists them.
Result<InteractionType> InteractionTypeFromName(std::string_view name);

// Which voxel pairs the directional conditions (Eq. 3, 7–10) are asked of.
enum class ContactPairs {
  // The paper's: every pair of A's and B's voxels that touch in space, whenever each was held.
  // Swept volumes that cross (two blades passing where the other was a moment before) then
  // break +&+ although the blades meet only at the end.
  kSpatial,
  // Only pairs held by both at one frame, i.e. where the parts actually meet: +&+ then reads
  // "they meet, and only at the end", as the paper's text explains the type. For the types
  // whose parts meet (+&+, −&−, +&0, −&0), and Eq. 2 then asks that they meet at some frame;
  // +&− and 0&0 (one actor where the other was, or contact by frames) stay spatial.
  kSimultaneous,
};

// A type and which actor's region comes first: "+&0" is A's punch on B, "0&+" B's punch on A.
struct InteractionRoles {
  InteractionType type = InteractionType::kContactAtSomeMoment;
  bool b_first = false;  // the type's first region is B's ("0&+", "0&-", "-&+")
};
// Every name above, and the role-swapped "0&+", "0&-", "-&+".
Result<InteractionRoles> ParseInteraction(std::string_view name);

struct InteractionTolerances {
  int same_time_frames = 1;  // |t − T_start| or |t − T_end| up to this is "at T_start / T_end"
  int contact_voxels = 1;    // voxels this close (Chebyshev) touch
  // 0&0(c) as augmented by Eq. 11: no shared voxel held by both at once, whichever comes first
  // (for AHVs of several intervals per voxel, as gaze cones are). False: Eq. 6, A after B.
  bool augmented_no_contact = false;
  ContactPairs pairs = ContactPairs::kSpatial;

  Status Validate() const;
};

struct InteractionCheck {
  bool satisfied = false;
  // Empty when satisfied; else the first constraint that failed, with its equation and a case,
  // e.g. "Eq. 7 (+&+): B leaves voxel (12, 30, 88) at frame 20 of 25, before the end".
  std::string violation;
  std::int64_t contact_pairs = 0;      // (a, b) voxel pairs that touch in space
  std::int64_t frames_in_contact = 0;  // frames at which some touching pair is held by both
  int first_contact_frame = -1;        // the first of them; -1 when none
};

// Whether A and B (same grid, same τ), B moved by `b_moved`, form an interaction of `type`.
// A moved B is compared without voxelizing it anew: each of A's voxels is compared with B's
// voxel containing its centre taken back by `b_moved` (for the identity, the voxel itself).
// Fails (a Status) only on input that cannot be compared: other grids, other durations, bad
// tolerances. An empty AHV touches nothing: the check is then unsatisfied by Eq. 2.
Result<InteractionCheck> CheckInteraction(InteractionType type, const ActionHistoryVolume& a,
                                          const ActionHistoryVolume& b,
                                          const InteractionTolerances& tolerances = {},
                                          const FloorTransform& b_moved = {});

// Fidelity (Section 4.1.3.1, Eq. 25): bodies that must not touch never hold voxels within
// `tolerances.contact_voxels` of each other at the same frame (Eq. 11 on the pair).
Result<InteractionCheck> CheckNeverTouch(const ActionHistoryVolume& a, const ActionHistoryVolume& b,
                                         const InteractionTolerances& tolerances = {},
                                         const FloorTransform& b_moved = {});

}  // namespace ensemble::edit
