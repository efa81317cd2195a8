#include "core/memory.h"

#include <climits>  // first: it defines __GLIBC__ (through <features.h>)

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace ensemble {

void RetainFreedMemory() {
#if defined(__GLIBC__)
  // 32 MiB is glibc's largest mmap threshold (HEAP_MAX_SIZE / 2 on 64-bit systems).
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, INT_MAX);
#endif
}

}  // namespace ensemble
