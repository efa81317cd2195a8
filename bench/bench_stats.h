// What the benchmarks share: medians and CPU clocks (the machines are shared: CPU time is the
// comparable figure, medians the reported one).
#pragma once

#include <time.h>

#include <algorithm>
#include <limits>
#include <vector>

namespace ensemble::bench {

// The upper median; 0 for no samples.
inline double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// The q-quantile (q in [0, 1], nearest rank); NaN for no samples.
inline double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * (v.size() - 1) + 0.5))];
}

// CPU time of the process (all threads) or of the calling thread, in milliseconds.
inline double ProcessCpuMs() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return 1e3 * t.tv_sec + 1e-6 * t.tv_nsec;
}
inline double ThreadCpuMs() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return 1e3 * t.tv_sec + 1e-6 * t.tv_nsec;
}

}  // namespace ensemble::bench
