#include <random>
#include <set>
#include <vector>

#include <gtest/gtest.h>

#include "sync/assembler.h"
#include "sync/clock_model.h"
#include "sync/frame_id.h"

namespace ensemble::sync {
namespace {

TEST(FrameIdUnwrapper, CountsAcrossTheSixteenBitWrapWhereZeroIsSkipped) {
  FrameIdUnwrapper u(16, /*zero_is_invalid=*/true);
  std::int64_t expected = 0;
  for (std::uint64_t raw : {65533, 65534, 65535, 1, 2, 3}) {
    const auto r = u.Push(raw);
    ASSERT_TRUE(r.has_value()) << raw;
    EXPECT_EQ(r->count, expected++);
    EXPECT_EQ(r->skipped, 0);
  }
  EXPECT_FALSE(u.Push(0).has_value());  // 0 is never a valid GigE Vision block id
  EXPECT_FALSE(u.Push(3).has_value());  // the same frame again
  EXPECT_FALSE(u.Push(1).has_value());  // reordered: older than the last
  const auto gap = u.Push(7);           // 4, 5, 6 lost
  ASSERT_TRUE(gap.has_value());
  EXPECT_EQ(gap->count, 9);
  EXPECT_EQ(gap->skipped, 3);
}

TEST(FrameIdUnwrapper, LongRunsStayContiguousOverManyWraps) {
  FrameIdUnwrapper u(16, true);
  std::uint64_t raw = 65401;  // where Aravis' fake camera starts
  for (std::int64_t i = 0; i < 300000; ++i) {
    const auto r = u.Push(raw);
    ASSERT_TRUE(r && r->count == i && r->skipped == 0) << i;
    raw = raw == 65535 ? 1 : raw + 1;
  }
}

TEST(FrameIdUnwrapper, TellsARestartFromAGapWithTheTimestampHint) {
  FrameIdUnwrapper a(16, true), b(16, true);
  ASSERT_TRUE(a.Push(40000) && b.Push(40000));
  // The camera rebooted and starts again at 1; two frame periods have passed.
  const auto restart = a.Push(1, /*expected_advance=*/2);
  ASSERT_TRUE(restart.has_value());
  EXPECT_TRUE(restart->restarted);
  EXPECT_EQ(restart->count, 2);
  // The same jump with the timestamps saying 25,536 frames passed is a gap.
  const auto gap = b.Push(1, 25536);
  ASSERT_TRUE(gap.has_value());
  EXPECT_FALSE(gap->restarted);
  EXPECT_EQ(gap->skipped, 25535);
}

TEST(ClockModel, FollowsTheLatencyFloorDespiteJitterAndSpikes) {
  std::mt19937_64 rng(5);
  std::exponential_distribution<double> jitter(1.0 / 100e3);  // mean 100 µs
  std::uniform_real_distribution<double> unit(0, 1);
  const double drift = 50e-6;
  const std::int64_t device0 = 123'456'789'000;          // the camera booted a while ago
  const std::int64_t host0 = 1'765'000'000'000'000'000;  // Unix time in 2025, in ns
  const double floor_ns = 200e3;
  auto true_host = [&](std::int64_t device) {
    return static_cast<double>(host0) + (1 + drift) * static_cast<double>(device - device0) +
           floor_ns;
  };
  ClockModel model;
  for (int i = 0; i < 2000; ++i) {
    const std::int64_t device = device0 + i * 40'000'000LL;
    const double spike = unit(rng) < 0.02 ? 5e6 : 0;
    model.Add(DeviceNs(device),
              HostNs(static_cast<std::int64_t>(true_host(device) + jitter(rng) + spike)));
  }
  ASSERT_TRUE(model.ready());
  EXPECT_NEAR(model.drift_ppm(), 50.0, 1.0);
  for (std::int64_t later : {0LL, 10'000'000'000LL}) {  // now and 10 s ahead
    const std::int64_t device = device0 + 1999 * 40'000'000LL + later;
    const double error =
        static_cast<double>(model.HostFromDevice(DeviceNs(device)).ns()) - true_host(device);
    EXPECT_GE(error, -5e3);  // never ahead of the floor by more than 5 µs
    EXPECT_LE(error, 40e3);  // and within 40 µs of it (the lowest quartile of the jitter)
  }
}

// A camera's first 16 frames in a loaded 16-camera take (device ms, then reception latency ms):
// the two lowest-latency ones of the first 8 fit a line 10 % steep. No clock drifts so: the model
// keeps the latency floor within a few milliseconds from its first estimate on, as numbering
// frames (half a period, 20 ms) and assembling sets need.
TEST(ClockModel, WarmUpJitterIsNotTakenForDrift) {
  const double samples_ms[][2] = {{0, 19.47},  {4, 16.47},  {42, 7.44},  {83, 3.24},
                                  {122, 7.02}, {162, 6.09}, {204, 6.41}, {243, 6.33},
                                  {284, 1.54}, {322, 2.74}, {362, 3.43}, {403, 2.52},
                                  {442, 2.94}, {484, 1.21}, {523, 2.10}, {564, 1.26}};
  const std::int64_t device0 = 987'654'321'000;
  const std::int64_t host0 = 1'765'000'000'000'000'000;
  ClockModel model;
  for (const auto& [device_ms, latency_ms] : samples_ms) {
    const std::int64_t device = device0 + std::llround(device_ms * 1e6);
    if (model.ready()) {
      const double latency_estimate_ms =
          (model.HostFromDevice(DeviceNs(device)).ns() - host0 - (device - device0)) / 1e6;
      EXPECT_GE(latency_estimate_ms, 1.0) << "at " << device_ms << " ms";
      EXPECT_LE(latency_estimate_ms, 5.0) << "at " << device_ms << " ms";
      EXPECT_LE(std::abs(model.drift_ppm()), 1000.0 + 1e-6);
    }
    model.Add(DeviceNs(device),
              HostNs(host0 + (device - device0) + std::llround(latency_ms * 1e6)));
  }
}

Frame MakeFrame(CameraId camera, std::int64_t trigger, std::int64_t host_ns,
                FrameStatus status = FrameStatus::kOk) {
  Frame f;
  f.meta.camera_id = camera;
  f.meta.trigger_index = TriggerIndex(trigger);
  f.meta.host_ns = HostNs(host_ns);
  f.meta.status = status;
  f.image = Image(4, 2, PixelFormat::kMono8);
  f.image.data()[0] = static_cast<std::uint8_t>(trigger);
  f.image.data()[1] = static_cast<std::uint8_t>(camera.value());
  return f;
}

AssemblerOptions Options(int cameras) {
  AssemblerOptions o;
  for (int c = 0; c < cameras; ++c) o.cameras.push_back(CameraId(static_cast<std::uint16_t>(c)));
  return o;
}

// 16 cameras, 500 triggers, frames arriving out of order within 25 ms of each trigger; some lost,
// some damaged, some late (after the deadline), some with a wrong trigger index.
class AssemblerSeeds : public ::testing::TestWithParam<int> {};

TEST_P(AssemblerSeeds, SetsAreCompleteOrNameTheirMissingCamerasAndNeverMix) {
  constexpr int kCameras = 16, kTriggers = 500;
  constexpr std::int64_t kPeriod = 40'000'000;
  std::vector<FrameSet> sets;
  FrameSetAssembler assembler(Options(kCameras),
                              [&](FrameSet&& s) { sets.push_back(std::move(s)); });
  std::mt19937 rng(GetParam());
  std::uniform_real_distribution<double> unit(0, 1);
  struct Arrival {
    std::int64_t at_ns;
    Frame frame;
  };
  std::vector<Arrival> arrivals;
  std::map<std::int64_t, std::set<int>> should_miss;
  int lost = 0, damaged = 0, late = 0, foreign = 0;
  for (int t = 0; t < kTriggers; ++t) {
    for (int c = 0; c < kCameras; ++c) {
      const std::int64_t trigger_ns = 1'000'000'000 + t * kPeriod;
      std::int64_t at = trigger_ns + 2'000'000 + static_cast<std::int64_t>(unit(rng) * 25'000'000);
      const double r = unit(rng);
      if (r < 0.01) {  // lost in transit
        ++lost;
        should_miss[t].insert(c);
        continue;
      }
      FrameStatus status = FrameStatus::kOk;
      std::int64_t labelled = t;
      if (r < 0.02) {
        status = FrameStatus::kMissingPackets;
        ++damaged;
        should_miss[t].insert(c);
      } else if (r < 0.025) {
        at += 200'000'000;  // far past the deadline
        ++late;
        should_miss[t].insert(c);
      } else if (r < 0.03 && t + 3 < kTriggers) {
        labelled = t + 3;  // a frame of this trigger carrying a later trigger's index
        ++foreign;
        should_miss[t].insert(c);
      }
      Frame f = MakeFrame(CameraId(static_cast<std::uint16_t>(c)), labelled, at, status);
      f.image.data()[0] = static_cast<std::uint8_t>(t);  // the trigger it really belongs to
      arrivals.push_back({at, std::move(f)});
    }
  }
  std::sort(arrivals.begin(), arrivals.end(),
            [](const Arrival& a, const Arrival& b) { return a.at_ns < b.at_ns; });
  for (auto& a : arrivals) assembler.Add(std::move(a.frame), HostNs(a.at_ns));
  assembler.Flush(HostNs(1LL << 62));

  ASSERT_EQ(static_cast<int>(sets.size()), kTriggers);
  for (int t = 0; t < kTriggers; ++t) {
    const FrameSet& s = sets[t];
    EXPECT_EQ(s.meta.trigger_index.value(), t) << "sets come out in trigger order";
    EXPECT_EQ(s.meta.present.size() + s.meta.missing.size(), static_cast<std::size_t>(kCameras));
    std::set<int> missing;
    for (CameraId id : s.meta.missing) missing.insert(id.value());
    // A foreign frame landing in a set that has its own frame of that camera is a duplicate;
    // either way the set holds only frames of its own trigger.
    for (const Frame& f : s.frames) {
      EXPECT_EQ(f.image.data()[0], static_cast<std::uint8_t>(t))
          << "a frame of another trigger in set " << t;
      EXPECT_EQ(f.meta.trigger_index.value(), t);
    }
    EXPECT_EQ(missing, should_miss[t]) << "set " << t;
    EXPECT_EQ(s.meta.complete(), should_miss[t].empty());
  }
  const AssemblerStats& st = assembler.stats();
  EXPECT_EQ(st.damaged_frames, damaged);
  EXPECT_EQ(st.late_frames, late);
  EXPECT_EQ(st.foreign_frames + st.duplicate_frames, foreign);
  EXPECT_EQ(st.complete_sets + st.incomplete_sets, kTriggers);
  std::int64_t missing_total = 0;
  for (const auto& [id, n] : st.missing_per_camera) missing_total += n;
  EXPECT_EQ(missing_total, lost + damaged + late + foreign);
}

INSTANTIATE_TEST_SUITE_P(Seeds, AssemblerSeeds, ::testing::Values(11, 12, 13, 14, 15));

TEST(FrameSetAssembler, ACompleteSetLeavesAtOnceAndAnIncompleteOneAtItsDeadline) {
  std::vector<FrameSet> sets;
  AssemblerOptions options = Options(3);
  options.deadline_ns = 30'000'000;
  FrameSetAssembler a(options, [&](FrameSet&& s) { sets.push_back(std::move(s)); });
  a.Add(MakeFrame(CameraId(0), 0, 100), HostNs(100));
  a.Add(MakeFrame(CameraId(1), 0, 200), HostNs(200));
  EXPECT_TRUE(sets.empty());
  a.Add(MakeFrame(CameraId(2), 0, 300), HostNs(300));
  ASSERT_EQ(sets.size(), 1u);
  EXPECT_TRUE(sets[0].meta.complete());
  EXPECT_EQ(sets[0].emitted_host_ns.ns(), 300);
  a.Add(MakeFrame(CameraId(0), 1, 40'000'000), HostNs(40'000'000));
  a.Poll(HostNs(69'000'000));
  EXPECT_EQ(sets.size(), 1u);
  a.Poll(HostNs(70'001'000));  // trigger 1 expected at ~40 ms + 200 ns, deadline 30 ms later
  ASSERT_EQ(sets.size(), 2u);
  EXPECT_EQ(sets[1].meta.missing, (std::vector<CameraId>{CameraId(1), CameraId(2)}));
  a.Add(MakeFrame(CameraId(1), 1, 71'000'000), HostNs(71'000'000));  // too late now
  EXPECT_EQ(a.stats().late_frames, 1);
  a.Add(MakeFrame(CameraId(9), 2, 80'000'000), HostNs(80'000'000));
  EXPECT_EQ(a.stats().unknown_camera_frames, 1);
}

TEST(FrameSetAssembler, OptionsAreChecked) {
  AssemblerOptions o;
  EXPECT_FALSE(o.Validate().ok());
  o = Options(2);
  o.cameras.push_back(CameraId(1));
  EXPECT_FALSE(o.Validate().ok());
  o = Options(2);
  o.deadline_ns = 0;
  EXPECT_FALSE(o.Validate().ok());
}

}  // namespace
}  // namespace ensemble::sync

#include "sync/trigger_index.h"

namespace ensemble::sync {
namespace {

// Three cameras with their own clock offsets and drifts, lost frames, latency jitter and spikes,
// and one camera restarting its counter: every camera numbers every exposure alike.
TEST(TriggerIndexer, EveryCameraNumbersTheSameExposureAlike) {
  constexpr std::int64_t kPeriod = 40'000'000;
  const HostNs epoch(1'765'000'000'000'000'000);
  TriggerIndexOptions options;
  options.studio_epoch = epoch;
  options.period_ns = kPeriod;
  options.nominal_latency_ns = 12'000'000;
  std::mt19937 rng(21);
  std::exponential_distribution<double> jitter(1.0 / 2e6);
  std::uniform_real_distribution<double> unit(0, 1);
  const std::int64_t device_offset[3] = {5'000'000'000, 77'000'000'000, 123'000'000};
  const double drift[3] = {20e-6, -35e-6, 80e-6};
  int checked = 0;
  for (int c = 0; c < 3; ++c) {
    TriggerIndexer indexer(options);
    std::uint64_t block = 65000 + 100 * c;
    for (std::int64_t k = 5; k < 3000; ++k) {
      const bool lost = unit(rng) < 0.02;
      if (c == 2 && k == 1500) block = 1;  // the camera restarted its counter
      const std::uint64_t this_block = block;
      block = block == 65535 ? 1 : block + 1;
      if (lost) continue;
      const std::int64_t exposure_host = epoch.ns() + k * kPeriod;
      FrameMeta meta;
      meta.camera_frame_id = this_block;
      meta.device_ns =
          DeviceNs(device_offset[c] + static_cast<std::int64_t>((k * kPeriod) * (1 + drift[c])));
      const double spike = unit(rng) < 0.01 ? 30e6 : 0;
      meta.host_ns =
          HostNs(exposure_host + 12'000'000 + static_cast<std::int64_t>(jitter(rng) + spike));
      const auto index = indexer.Assign(meta);
      if (!indexer.clock().ready() ||
          indexer.clock().sample_count() <= ClockModelOptions().min_samples) {
        EXPECT_FALSE(index.has_value());  // warm-up: the first frames train the clock model
        continue;
      }
      ASSERT_TRUE(index.has_value());
      EXPECT_EQ(index->value(), k) << "camera " << c;
      ++checked;
    }
    EXPECT_LE(indexer.rebases(), c == 2 ? 1 : 0);
  }
  EXPECT_GT(checked, 8500);
}

// Software triggers at known times, and cameras whose reception latency floors straddle half a
// period (19–23 ms at 25 Hz; a busy host reading UXGA frames): with the epoch fixed on the phase
// of the first exposure numbered, every camera still numbers every exposure alike. The latency
// is not known to the indexer (nominal_latency_ns 0), as in the capture pipeline.
TEST(TriggerIndexer, CamerasWithLatenciesAroundHalfAPeriodNumberExposuresAlike) {
  constexpr std::int64_t kPeriod = 40'000'000;
  const HostNs nominal(1'765'000'000'000'000'000);
  TriggerIndexOptions options;
  options.studio_epoch = nominal;
  options.period_ns = kPeriod;
  options.shared_epoch = std::make_shared<SharedEpoch>(nominal, kPeriod);
  const std::int64_t latency_floor_ns[4] = {21'000'000, 19'000'000, 23'000'000, 19'500'000};
  std::mt19937 rng(4);
  std::exponential_distribution<double> jitter(1.0 / 3e6);
  std::vector<TriggerIndexer> indexers(4, TriggerIndexer(options));
  std::vector<std::set<std::int64_t>> offsets(4);  // trigger index − exposure number
  for (std::int64_t k = 0; k < 500; ++k) {
    for (int c = 0; c < 4; ++c) {
      const std::int64_t exposure_host = nominal.ns() + k * kPeriod + 150'000 * c;
      FrameMeta meta;
      meta.camera_frame_id = static_cast<std::uint64_t>(k + 1);
      meta.device_ns =
          DeviceNs(exposure_host - nominal.ns() + std::int64_t{1'000'000'000} * (c + 1));
      meta.host_ns =
          HostNs(exposure_host + latency_floor_ns[c] + static_cast<std::int64_t>(jitter(rng)));
      if (const auto index = indexers[c].Assign(meta)) offsets[c].insert(index->value() - k);
    }
  }
  for (int c = 0; c < 4; ++c) {
    ASSERT_EQ(offsets[c].size(), 1u) << "camera " << c << " numbered exposures inconsistently";
    EXPECT_EQ(*offsets[c].begin(), *offsets[0].begin()) << "camera " << c;
    EXPECT_EQ(indexers[c].rebases(), 0) << "camera " << c;
  }
}

}  // namespace
}  // namespace ensemble::sync
