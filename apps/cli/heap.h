#pragma once
// Process-wide heap set-up for the short-lived batch tools.

namespace depthmot::cli {

/// Makes glibc's malloc keep one heap (no per-thread arenas, no separately mapped large blocks, nothing
/// trimmed or unmapped on free) and backs its first `reserve_bytes` with transparent huge pages (where the
/// kernel allows them on request, /sys/kernel/mm/transparent_hugepage/enabled = madvise or always).
/// Why: on this machine the first touch of a 4 KiB page costs several microseconds; a tool that reads and
/// groups a few hundred thousand rows otherwise spends a third of its time in page faults. Call once, at
/// the start of main, before any thread is started. Does nothing where it does not apply.
void use_batch_heap(unsigned long long reserve_bytes);

}  // namespace depthmot::cli
