#pragma once
// Per-call scratch from the caching allocator (core/storage.h): returned at scope exit to the pool that
// tensors draw from, so a kernel's image-sized buffers reuse freed activations' memory instead of adding
// buffers of their own to the process's peak (thread_local buffers stay allocated between calls).

#include <cstddef>

#include "core/storage.h"

namespace depthmot::core::kernels {

template <class T>
class Pooled {
 public:
  explicit Pooled(size_t n) {
    if (n) data_ = static_cast<T*>(allocate(n * sizeof(T), &capacity_));
  }
  ~Pooled() {
    if (data_) deallocate(data_, capacity_);
  }
  Pooled(const Pooled&) = delete;
  Pooled& operator=(const Pooled&) = delete;
  T* data() const { return data_; }

 private:
  T* data_ = nullptr;
  size_t capacity_ = 0;
};

}  // namespace depthmot::core::kernels
