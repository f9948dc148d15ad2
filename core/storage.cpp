#include "core/storage.h"

#include <sys/mman.h>

#include <atomic>
#include <cstdlib>
#include <map>
#include <mutex>
#include <new>
#include <vector>

#include "core/profiler.h"

namespace depthmot::core {
namespace {

constexpr size_t kMaxCachedBytes = size_t(8) << 30;

struct Cache {
  std::mutex mutex;
  std::multimap<size_t, void*> free_blocks;  // rounded size -> block
  AllocatorStats stats;
};

Cache& cache() {
  static Cache* c = new Cache();  // never destroyed: storages may outlive static destructors
  return *c;
}

// Small sizes round to 64 bytes, larger ones to 1/8 of their power of two, so reuse is likely and
// waste stays under 12.5%.
size_t round_size(size_t n) {
  if (n <= 4096) return (n + kAlignment - 1) / kAlignment * kAlignment;
  size_t p = 4096;
  while (p < n) p <<= 1;
  size_t step = p / 8;
  return (n + step - 1) / step * step;
}

// Big blocks start on a 2 MiB boundary and ask for transparent huge pages: one TLB entry then covers
// 2 MiB of an activation (convolutions read hundreds of channel planes at once), and first touch zeroes
// a huge page at a time instead of faulting in 4 KiB pages one by one.
constexpr size_t kHugePage = size_t(2) << 20, kHugeFrom = size_t(4) << 20;

void* fresh_block(size_t size) {
  void* p = nullptr;
  if (size >= kHugeFrom) {
    if (posix_memalign(&p, kHugePage, size) != 0) throw std::bad_alloc();
    madvise(p, size / kHugePage * kHugePage, MADV_HUGEPAGE);  // advice only: failure is harmless
    return p;
  }
  p = std::aligned_alloc(kAlignment, size);
  if (!p) throw std::bad_alloc();
  return p;
}

}  // namespace

void* allocate(size_t nbytes, size_t* rounded_size) {
  size_t size = round_size(std::max<size_t>(nbytes, 1));
  *rounded_size = size;
  profiler::note_allocation(size);
  Cache& c = cache();
  {
    std::lock_guard<std::mutex> lock(c.mutex);
    auto it = c.free_blocks.find(size);
    if (it != c.free_blocks.end()) {
      void* p = it->second;
      c.free_blocks.erase(it);
      c.stats.cached_bytes -= size;
      c.stats.allocated_bytes += size;
      ++c.stats.hits;
      return p;
    }
    ++c.stats.misses;
    c.stats.allocated_bytes += size;
  }
  return fresh_block(size);
}

void deallocate(void* ptr, size_t rounded_size) {
  Cache& c = cache();
  std::lock_guard<std::mutex> lock(c.mutex);
  c.stats.allocated_bytes -= rounded_size;
  if (c.stats.cached_bytes + rounded_size > kMaxCachedBytes) {
    std::free(ptr);
    return;
  }
  c.free_blocks.emplace(rounded_size, ptr);
  c.stats.cached_bytes += rounded_size;
}

void empty_cache() {
  Cache& c = cache();
  std::lock_guard<std::mutex> lock(c.mutex);
  for (auto& [size, p] : c.free_blocks) std::free(p);
  c.free_blocks.clear();
  c.stats.cached_bytes = 0;
}

AllocatorStats allocator_stats() {
  Cache& c = cache();
  std::lock_guard<std::mutex> lock(c.mutex);
  return c.stats;
}

namespace {
uint64_t next_storage_id() {
  static std::atomic<uint64_t> counter{0};
  return ++counter;
}
}  // namespace

Storage::Storage(size_t nbytes) : nbytes_(nbytes), id_(next_storage_id()) {
  data_ = allocate(nbytes, &capacity_);
}

Storage::Storage(void* external, size_t nbytes, std::function<void(void*)> deleter)
    : data_(external), nbytes_(nbytes), id_(next_storage_id()), deleter_(std::move(deleter)) {}

Storage::~Storage() {
  if (capacity_) {
    deallocate(data_, capacity_);
  } else if (deleter_) {
    deleter_(data_);
  }
}

}  // namespace depthmot::core
