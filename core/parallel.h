// The project's parallel loops: indices handed out one at a time to a few threads, or a few
// threads that run side by side and may wait for each other.
#pragma once

#include <functional>

namespace ensemble {

// `threads`, or one per core when it is 0 or less: what a `threads` option's 0 means.
int ThreadsOrCores(int threads);

// Calls fn(i) for every i in [0, n) on up to `threads` threads (0: one per core), the caller's
// among them; returns when all calls have returned. Calls run in any order; fn must be safe to
// call concurrently.
void ParallelFor(int n, int threads, const std::function<void(int)>& fn);

// Calls fn(t) for every t in [0, threads), each on its own thread (the caller's is t = 0), all
// at once: the calls may wait for each other (a std::barrier of `threads`). Returns when all
// calls have returned.
void RunTogether(int threads, const std::function<void(int)>& fn);

}  // namespace ensemble
