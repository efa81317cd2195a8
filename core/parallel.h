// The one parallel loop the project uses: indices handed out one at a time to a few threads.
#pragma once

#include <functional>

namespace ensemble {

// Calls fn(i) for every i in [0, n) on up to `threads` threads (0: one per core); returns when
// all calls have returned. Calls run in any order; fn must be safe to call concurrently.
void ParallelFor(int n, int threads, const std::function<void(int)>& fn);

}  // namespace ensemble
