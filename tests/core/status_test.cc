#include "core/status.h"

#include <gtest/gtest.h>

#include "core/ids.h"
#include "core/time.h"

namespace ensemble {
namespace {

Result<int> Half(int x) {
  if (x % 2 != 0) return InvalidArgument(std::to_string(x) + " is odd");
  return x / 2;
}

Result<int> Quarter(int x) {
  ENSEMBLE_ASSIGN_OR_RETURN(const int half, Half(x));
  ENSEMBLE_ASSIGN_OR_RETURN(const int quarter, Half(half));
  return quarter;
}

TEST(Status, ResultCarriesValueOrError) {
  EXPECT_EQ(*Quarter(8), 2);
  const auto odd = Quarter(6);
  ASSERT_FALSE(odd.ok());
  EXPECT_EQ(odd.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(odd.status().message(), "3 is odd");
  EXPECT_EQ(odd.status().ToString(), "InvalidArgument: 3 is odd");
  EXPECT_EQ(odd.status().WithContext("in Quarter").message(), "in Quarter: 3 is odd");
}

TEST(Status, ResultFromOkStatusIsAnInternalError) {
  Result<int> r{Status::Ok()};
  EXPECT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInternal);
}

TEST(StatusDeathTest, ValueOfAnErrorAborts) {
  Result<int> r = InvalidArgument("nope");
  EXPECT_DEATH((void)r.value(), "nope");
}

TEST(Ids, StrongIdsCompareAndPrint) {
  const CameraId a(3), b(7);
  EXPECT_LT(a, b);
  EXPECT_EQ(ToString(a), "cam3");
  EXPECT_EQ(ToString(TriggerIndex(12)), "trigger#12");
  static_assert(!std::is_convertible_v<int, CameraId>, "ids must not convert from int");
  static_assert(!std::is_convertible_v<CameraId, TakeId>, "ids of different kinds must not mix");
}

TEST(Time, TimestampsOfOneClockSubtractToNanoseconds) {
  const DeviceNs t0(1'000), t1(41'001'000);
  EXPECT_EQ(t1 - t0, 41 * kNsPerMs);
  static_assert(!std::is_convertible_v<DeviceNs, HostNs>, "clocks must not mix");
  EXPECT_GT(HostNow().ns(), 1'600'000'000LL * kNsPerSecond);
}

}  // namespace
}  // namespace ensemble
