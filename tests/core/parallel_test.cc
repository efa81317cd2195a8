#include "core/parallel.h"

#include <atomic>
#include <barrier>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace ensemble {
namespace {

TEST(ParallelFor, CallsEveryIndexOnceOnTheCallerAndTheOtherThreads) {
  for (const int threads : {1, 2, 4}) {
    std::vector<std::atomic<int>> calls(1000);
    std::mutex mutex;
    std::set<std::thread::id> ran_on;
    ParallelFor(static_cast<int>(calls.size()), threads, [&](int i) {
      ++calls[i];
      std::lock_guard lock(mutex);
      ran_on.insert(std::this_thread::get_id());
    });
    for (std::size_t i = 0; i < calls.size(); ++i) ASSERT_EQ(calls[i], 1) << i;
    EXPECT_LE(static_cast<int>(ran_on.size()), threads);
    if (threads == 1) {
      EXPECT_EQ(*ran_on.begin(), std::this_thread::get_id());
    }
  }
  ParallelFor(0, 2, [](int) { FAIL() << "no index to call"; });
}

TEST(RunTogether, EveryCallRunsAtOnceSoTheyCanMeetAtABarrier) {
  for (const int threads : {1, 2, 3}) {
    std::barrier meet(threads);
    std::atomic<int> before{0}, seen_all{0};
    std::vector<std::thread::id> ids(threads);
    RunTogether(threads, [&](int t) {
      ids[t] = std::this_thread::get_id();
      ++before;
      meet.arrive_and_wait();  // deadlocks unless all calls run at once
      seen_all += before == threads;
    });
    EXPECT_EQ(seen_all, threads);
    EXPECT_EQ(ids[0], std::this_thread::get_id());
    EXPECT_EQ(std::set<std::thread::id>(ids.begin(), ids.end()).size(),
              static_cast<std::size_t>(threads));
  }
}

}  // namespace
}  // namespace ensemble
