// Every dictionary type on hand-built fixtures (blocks of 4 × 3 × 3 voxels moving along x over
// τ = 10 frames): one pair that must satisfy it and one that must not, failing on the equation
// the type adds (Eq. 2 holds in every failing case but the one that tests Eq. 2 itself).
#include "edit/interaction.h"

#include <cstdlib>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/edit/fixtures.h"

namespace ensemble::edit {
namespace {

using testing::AhvOf;
using testing::Block;
using ::testing::HasSubstr;

constexpr int kTau = 10;
using X0 = std::optional<int>;

// A ends at x 9..12 at the last frame, moving one voxel a frame from x 0..3.
ActionHistoryVolume ArrivesAtTheEnd() {
  return AhvOf(Block(kTau, [](int f) { return X0(f); }));
}
// A at x 9..12 at the first frame, moving away.
ActionHistoryVolume LeavesFromTheStart() {
  return AhvOf(Block(kTau, [](int f) { return X0(9 - f); }));
}
// Still at x 13..16 for every frame (the side facing A is x 13).
ActionHistoryVolume StillNextTo() {
  return AhvOf(Block(kTau, [](int) { return X0(13); }));
}

InteractionCheck Check(InteractionType type, const ActionHistoryVolume& a,
                       const ActionHistoryVolume& b, InteractionTolerances tolerances = {}) {
  return CheckInteraction(type, a, b, tolerances).value();
}

void ExpectSatisfied(const InteractionCheck& c) {
  EXPECT_TRUE(c.satisfied) << c.violation;
  EXPECT_GT(c.contact_pairs, 0);
}
void ExpectViolated(const InteractionCheck& c, const std::string& equation) {
  EXPECT_FALSE(c.satisfied);
  EXPECT_THAT(c.violation, HasSubstr(equation));
  EXPECT_GT(c.contact_pairs, 0) << "Eq. 2 must hold in these cases";
}

TEST(Interaction, PushPull) {
  // A's end region meets B's start region: B was at x 13.. at the start and is pushed away.
  const ActionHistoryVolume pushed = AhvOf(Block(kTau, [](int f) { return X0(13 + f); }));
  ExpectSatisfied(Check(InteractionType::kPushPull, ArrivesAtTheEnd(), pushed));
  // B only arrives at x 13 at frame 5: there was nothing to push at the start.
  const ActionHistoryVolume late = AhvOf(Block(kTau, [](int f) { return f >= 5 ? X0(13) : X0(); }));
  const InteractionCheck c = Check(InteractionType::kPushPull, ArrivesAtTheEnd(), late);
  ExpectViolated(c, "Eq. 3 (+&-)");
  EXPECT_THAT(c.violation, HasSubstr("B reaches"));
  EXPECT_THAT(c.violation, HasSubstr("frame 5 of 10"));
}

TEST(Interaction, AttackGuard) {
  // Both move in and meet at the end (A's x 12 against B's x 13 at frame 9).
  const ActionHistoryVolume guard = AhvOf(Block(kTau, [](int f) { return X0(22 - f); }));
  ExpectSatisfied(Check(InteractionType::kAttackGuard, ArrivesAtTheEnd(), guard));
  // B was at x 13 until frame 4 and retreats: the blades do not meet at the end.
  const ActionHistoryVolume retreats =
      AhvOf(Block(kTau, [](int f) { return X0(f < 5 ? 13 : 13 + (f - 4)); }));
  const InteractionCheck c = Check(InteractionType::kAttackGuard, ArrivesAtTheEnd(), retreats);
  ExpectViolated(c, "Eq. 7 (+&+)");
  EXPECT_THAT(c.violation, HasSubstr("B leaves"));
}

TEST(Interaction, AttackGuardOnSimultaneousPairsLetsSweptVolumesCross) {
  // B's blade swept through x 9..12 at frames 0-2, then waits at x 13: A's blade passes where B
  // was and meets B's at the end. The paper's spatial pairs see B leave x 9..12 early.
  const ActionHistoryVolume swept = AhvOf(Block(kTau, [](int f) { return X0(f <= 2 ? 9 : 13); }));
  ExpectViolated(Check(InteractionType::kAttackGuard, ArrivesAtTheEnd(), swept), "Eq. 7 (+&+)");
  InteractionTolerances meeting;
  meeting.pairs = ContactPairs::kSimultaneous;
  const InteractionCheck c =
      Check(InteractionType::kAttackGuard, ArrivesAtTheEnd(), swept, meeting);
  ExpectSatisfied(c);
  EXPECT_EQ(c.frames_in_contact, 1);
  // They also met at frame 5 (B came back early): not "only at the end".
  const ActionHistoryVolume early = AhvOf(Block(kTau, [](int f) { return X0(f == 5 ? 9 : 13); }));
  ExpectViolated(Check(InteractionType::kAttackGuard, ArrivesAtTheEnd(), early, meeting),
                 "Eq. 7 (+&+)");
  // Never at one frame: Eq. 2 in its simultaneous reading.
  const ActionHistoryVolume gone = AhvOf(Block(kTau, [](int f) { return f <= 3 ? X0(13) : X0(); }));
  EXPECT_THAT(Check(InteractionType::kAttackGuard, ArrivesAtTheEnd(), gone, meeting).violation,
              HasSubstr("never meet at the same frame"));
}

TEST(Interaction, AfterAttackGuard) {
  const ActionHistoryVolume parts = AhvOf(Block(kTau, [](int f) { return X0(13 + f); }));
  ExpectSatisfied(Check(InteractionType::kAfterAttackGuard, LeavesFromTheStart(), parts));
  // B comes from far away to where A was: they were not together at the start.
  const ActionHistoryVolume arrives =
      AhvOf(Block(kTau, [](int f) { return X0(std::max(13, 25 - 2 * f)); }));
  ExpectViolated(Check(InteractionType::kAfterAttackGuard, LeavesFromTheStart(), arrives),
                 "Eq. 8 (-&-)");
}

TEST(Interaction, Punch) {
  ExpectSatisfied(Check(InteractionType::kPunch, ArrivesAtTheEnd(), StillNextTo()));
  // A's fist reaches B at frame 5 and is pulled back: the punch does not end on B.
  const ActionHistoryVolume pulled_back =
      AhvOf(Block(kTau, [](int f) { return X0(9 - std::abs(f - 5)); }));
  const InteractionCheck c = Check(InteractionType::kPunch, pulled_back, StillNextTo());
  ExpectViolated(c, "Eq. 9 (+&0)");
  EXPECT_THAT(c.violation, HasSubstr("A leaves"));
}

TEST(Interaction, AfterPunch) {
  ExpectSatisfied(Check(InteractionType::kAfterPunch, LeavesFromTheStart(), StillNextTo()));
  ExpectViolated(Check(InteractionType::kAfterPunch, ArrivesAtTheEnd(), StillNextTo()),
                 "Eq. 10 (-&0)");
}

TEST(Interaction, ContactThroughout) {
  const ActionHistoryVolume still = AhvOf(Block(kTau, [](int) { return X0(9); }));
  const InteractionCheck c = Check(InteractionType::kContactThroughout, still, StillNextTo());
  ExpectSatisfied(c);
  EXPECT_EQ(c.frames_in_contact, kTau);
  // A stays until frame 4, then steps back: no contact from frame 5 on (2 voxels apart).
  const ActionHistoryVolume steps_back =
      AhvOf(Block(kTau, [](int f) { return X0(f <= 4 ? 9 : 9 - (f - 4)); }));
  const InteractionCheck d = Check(InteractionType::kContactThroughout, steps_back, StillNextTo());
  ExpectViolated(d, "Eq. 4 (0&0a)");
  EXPECT_THAT(d.violation, HasSubstr("frame 5 of 10"));
  EXPECT_EQ(d.frames_in_contact, 5);
}

TEST(Interaction, ContactAtSomeMoment) {
  // A touches B at frame 5 only.
  const ActionHistoryVolume taps =
      AhvOf(Block(kTau, [](int f) { return X0(9 - std::abs(f - 5)); }));
  const InteractionCheck c = Check(InteractionType::kContactAtSomeMoment, taps, StillNextTo());
  ExpectSatisfied(c);
  EXPECT_EQ(c.frames_in_contact, 1);
  // B leaves after frame 3, A arrives at frame 9: they share space, never at one time.
  const ActionHistoryVolume gone = AhvOf(Block(kTau, [](int f) { return f <= 3 ? X0(13) : X0(); }));
  ExpectViolated(Check(InteractionType::kContactAtSomeMoment, ArrivesAtTheEnd(), gone),
                 "Eq. 5 (0&0b)");
}

TEST(Interaction, NoContactAfter) {
  // The dodge: B leaves after frame 3, A's blade passes there at frame 9.
  const ActionHistoryVolume dodger =
      AhvOf(Block(kTau, [](int f) { return f <= 3 ? X0(13) : X0(); }));
  ExpectSatisfied(Check(InteractionType::kNoContactAfter, ArrivesAtTheEnd(), dodger));
  // They touch at frame 5: A is there before B left.
  const ActionHistoryVolume taps =
      AhvOf(Block(kTau, [](int f) { return X0(9 - std::abs(f - 5)); }));
  ExpectViolated(Check(InteractionType::kNoContactAfter, taps, StillNextTo()), "Eq. 6 (0&0c)");
  // B arrives after A left: not "A after B" (Eq. 6), yet no contact (the augmented Eq. 11).
  const ActionHistoryVolume comes_later =
      AhvOf(Block(kTau, [](int f) { return f >= 6 ? X0(13) : X0(); }));
  const ActionHistoryVolume leaves_early =
      AhvOf(Block(kTau, [](int f) { return f <= 3 ? X0(9) : X0(); }));
  ExpectViolated(Check(InteractionType::kNoContactAfter, leaves_early, comes_later),
                 "Eq. 6 (0&0c)");
  InteractionTolerances augmented;
  augmented.augmented_no_contact = true;
  ExpectSatisfied(Check(InteractionType::kNoContactAfter, leaves_early, comes_later, augmented));
  ExpectViolated(Check(InteractionType::kNoContactAfter, taps, StillNextTo(), augmented),
                 "Eq. 11 (0&0c)");
}

TEST(Interaction, EveryTypeAsksTheVolumesToTouch) {
  const ActionHistoryVolume far = AhvOf(Block(kTau, [](int) { return X0(30); }));
  for (InteractionType type : kAllInteractionTypes) {
    const InteractionCheck c = Check(type, ArrivesAtTheEnd(), far);
    EXPECT_FALSE(c.satisfied) << InteractionTypeName(type);
    EXPECT_THAT(c.violation, HasSubstr("Eq. 2")) << InteractionTypeName(type);
    EXPECT_EQ(c.contact_pairs, 0);
  }
}

TEST(Interaction, TolerancesAreExplicit) {
  // One empty voxel between the blocks: touching only with a contact tolerance of 2.
  const ActionHistoryVolume still = AhvOf(Block(kTau, [](int) { return X0(9); }));
  const ActionHistoryVolume gap = AhvOf(Block(kTau, [](int) { return X0(14); }));
  InteractionTolerances t;
  EXPECT_FALSE(Check(InteractionType::kContactThroughout, still, gap, t).satisfied);
  t.contact_voxels = 2;
  EXPECT_TRUE(Check(InteractionType::kContactThroughout, still, gap, t).satisfied);
  t.contact_voxels = 0;  // the same voxel only: adjacent blocks do not touch
  EXPECT_FALSE(Check(InteractionType::kContactThroughout, still, StillNextTo(), t).satisfied);

  // The punch lands a frame early: A's front reaches x 12 at frame 8, and A is gone at frame 9.
  const ActionHistoryVolume early =
      AhvOf(Block(kTau, [](int f) { return f <= 8 ? X0(f + 1) : X0(); }));
  InteractionTolerances loose;
  EXPECT_TRUE(Check(InteractionType::kPunch, early, StillNextTo(), loose).satisfied);
  InteractionTolerances exact;
  exact.same_time_frames = 0;
  EXPECT_FALSE(Check(InteractionType::kPunch, early, StillNextTo(), exact).satisfied);
}

TEST(Interaction, FidelityForbidsTouchingAtTheSameTime) {
  const ActionHistoryVolume dodger =
      AhvOf(Block(kTau, [](int f) { return f <= 3 ? X0(13) : X0(); }));
  const InteractionCheck apart = CheckNeverTouch(ArrivesAtTheEnd(), dodger).value();
  EXPECT_TRUE(apart.satisfied) << apart.violation;
  EXPECT_GT(apart.contact_pairs, 0);  // the same space, at other times
  const InteractionCheck touch = CheckNeverTouch(ArrivesAtTheEnd(), StillNextTo()).value();
  EXPECT_FALSE(touch.satisfied);
  EXPECT_THAT(touch.violation, HasSubstr("Eq. 25"));
  EXPECT_EQ(touch.frames_in_contact, 1);
}

TEST(Interaction, IncomparableVolumesAndBadNamesAreErrors) {
  const ActionHistoryVolume shorter = AhvOf(Block(kTau - 2, [](int) { return X0(13); }));
  const auto r = CheckInteraction(InteractionType::kPunch, ArrivesAtTheEnd(), shorter);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("align the segments"));
  InteractionTolerances bad;
  bad.contact_voxels = -1;
  EXPECT_FALSE(
      CheckInteraction(InteractionType::kPunch, ArrivesAtTheEnd(), StillNextTo(), bad).ok());

  for (InteractionType type : kAllInteractionTypes) {
    EXPECT_EQ(InteractionTypeFromName(InteractionTypeName(type)).value(), type);
  }
  EXPECT_EQ(InteractionTypeFromName("punch").value(), InteractionType::kPunch);
  const InteractionRoles b_punches = ParseInteraction("0&+").value();
  EXPECT_EQ(b_punches.type, InteractionType::kPunch);
  EXPECT_TRUE(b_punches.b_first);
  EXPECT_FALSE(ParseInteraction("+&0").value().b_first);
  EXPECT_THAT(ParseInteraction("0&9").status().message(), HasSubstr("0&+, 0&-, -&+"));
  const auto unknown = InteractionTypeFromName("hug");
  ASSERT_FALSE(unknown.ok());
  EXPECT_THAT(unknown.status().message(), HasSubstr("0&0c"));
}

}  // namespace
}  // namespace ensemble::edit
