#include "apps/cli/heap.h"

#include <malloc.h>
#include <sys/mman.h>

#include <cstdint>
#include <cstdlib>

namespace depthmot::cli {

void use_batch_heap(unsigned long long reserve_bytes) {
#if defined(__GLIBC__) && defined(MADV_HUGEPAGE)
  mallopt(M_ARENA_MAX, 1);
  mallopt(M_MMAP_MAX, 0);  // large blocks come from the heap too, so freed ones are reused
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_TOP_PAD, 16 << 20);
  // Grow the heap once, mark the range for huge pages, and hand it back to malloc untouched.
  void* p = std::malloc(static_cast<size_t>(reserve_bytes));
  if (!p) return;
  constexpr uintptr_t kHuge = uintptr_t(2) << 20;
  const uintptr_t b = (reinterpret_cast<uintptr_t>(p) + kHuge - 1) & ~(kHuge - 1);
  const uintptr_t e = (reinterpret_cast<uintptr_t>(p) + reserve_bytes) & ~(kHuge - 1);
  if (e > b) madvise(reinterpret_cast<void*>(b), e - b, MADV_HUGEPAGE);
  std::free(p);
#else
  (void)reserve_bytes;
#endif
}

}  // namespace depthmot::cli
