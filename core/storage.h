#pragma once
// Reference-counted, 64-byte-aligned memory shared by tensors and their views.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>

namespace depthmot::core {

constexpr size_t kAlignment = 64;

/// Caching allocator: freed blocks are kept in size-rounded bins and reused, because a fresh page costs
/// about 10 us to touch and glibc returns big blocks to the OS on free. Thread-safe.
struct AllocatorStats {
  size_t allocated_bytes = 0;  // held by live storages
  size_t cached_bytes = 0;     // kept for reuse
  size_t hits = 0;             // allocations served from the cache
  size_t misses = 0;           // allocations that went to the system
};
void* allocate(size_t nbytes, size_t* rounded_size);
void deallocate(void* ptr, size_t rounded_size);
/// Returns every cached block to the system.
void empty_cache();
AllocatorStats allocator_stats();

/// A flat buffer. Either owned (from the caching allocator) or borrowed (from_blob) with an optional deleter.
class Storage {
 public:
  explicit Storage(size_t nbytes);
  Storage(void* external, size_t nbytes, std::function<void(void*)> deleter);
  ~Storage();
  Storage(const Storage&) = delete;
  Storage& operator=(const Storage&) = delete;

  void* data() const { return data_; }
  size_t nbytes() const { return nbytes_; }
  /// Bumped by every in-place update through a Tensor; saved tensors use it to detect modification.
  uint64_t version() const { return version_; }
  void bump_version() { ++version_; }
  /// Unique over the process's lifetime (never reused, unlike addresses): with version(), identifies
  /// the contents for caches of derived data (packed convolution weights).
  uint64_t id() const { return id_; }

 private:
  void* data_ = nullptr;
  size_t nbytes_ = 0;
  size_t capacity_ = 0;  // rounded size when owned, 0 when borrowed
  uint64_t version_ = 0;
  uint64_t id_;
  std::function<void(void*)> deleter_;
};

}  // namespace depthmot::core
