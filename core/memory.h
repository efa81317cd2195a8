// How this process hands freed memory back to the operating system.
#pragma once

namespace ensemble {

// Keeps memory the process frees for its next allocations instead of returning it to the kernel:
// blocks up to 32 MiB come from the heap (not a fresh mmap each), and the heap is never trimmed.
// Per-frame work allocates and frees the same large buffers 25 times a second; fresh pages cost a
// fault each, and on a VM that reports free pages to its host (virtio-balloon) far more: meshing a
// 5 mm hull took 85-115 ms with fresh pages and 15-17 ms without. The process's resident memory
// stays at its peak. Call once, first thing in main(). No effect where the C library is not glibc.
void RetainFreedMemory();

}  // namespace ensemble
