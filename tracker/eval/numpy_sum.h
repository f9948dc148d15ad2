#pragma once
// numpy's float64 summation order, dense and sparse (internal to tracker_eval; include only from files
// compiled with fp-contract=off). np.sum of a contiguous array runs a pairwise sum (8 accumulators in blocks
// of up to 128, halves above) over buffers of 8192 elements and adds the buffers in order.
//
// The sparse forms sum a length-n array that is zero except at ascending positions pos[0..cnt) (relative
// to `base`) holding val[]: the same tree with the zeros skipped, which is exact because x + 0 == x for
// the non-negative values summed here.
#include <algorithm>
#include <cstddef>
#include <vector>

namespace depthmot::tracker::eval::detail {

inline double pairwise_sum(const double* a, long long n) {
  if (n < 8) {
    double res = 0.0;
    for (long long i = 0; i < n; ++i) res += a[i];
    return res;
  }
  if (n <= 128) {
    double r[8];
    for (int j = 0; j < 8; ++j) r[j] = a[j];
    long long i = 8;
    for (; i < n - (n % 8); i += 8)
      for (int j = 0; j < 8; ++j) r[j] += a[i + j];
    double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for (; i < n; ++i) res += a[i];
    return res;
  }
  long long n2 = n / 2;
  n2 -= n2 % 8;
  return pairwise_sum(a, n2) + pairwise_sum(a + n2, n - n2);
}

template <class Index>
double sparse_pairwise_sum(const Index* pos, const double* val, size_t cnt, long long base, long long n) {
  if (cnt == 0) return 0.0;
  if (n < 8) {
    double res = 0.0;
    for (size_t e = 0; e < cnt; ++e) res += val[e];
    return res;
  }
  if (n <= 128) {
    double r[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    const long long tail = n - n % 8;
    size_t e = 0;
    for (; e < cnt && pos[e] - base < tail; ++e) r[(pos[e] - base) % 8] += val[e];
    double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for (; e < cnt; ++e) res += val[e];
    return res;
  }
  long long n2 = n / 2;
  n2 -= n2 % 8;
  const size_t split = static_cast<size_t>(std::lower_bound(pos, pos + cnt, base + n2) - pos);
  return sparse_pairwise_sum(pos, val, split, base, n2) +
         sparse_pairwise_sum(pos + split, val + split, cnt - split, base + n2, n - n2);
}

template <class Index>
double sparse_numpy_sum(const Index* pos, const double* val, size_t cnt, long long n) {
  constexpr long long kBuffer = 8192;
  if (n <= kBuffer) return sparse_pairwise_sum(pos, val, cnt, 0, n);
  double res = 0.0;
  size_t lo = 0;
  for (long long start = 0; start < n; start += kBuffer) {
    const long long m = std::min(kBuffer, n - start);
    const size_t hi = static_cast<size_t>(std::lower_bound(pos + lo, pos + cnt, start + m) - pos);
    const double block = sparse_pairwise_sum(pos + lo, val + lo, hi - lo, start, m);
    res = start == 0 ? block : res + block;
    lo = hi;
  }
  return res;
}

}  // namespace depthmot::tracker::eval::detail

namespace depthmot::tracker::eval::detail {

// Dense numbering of (gt id, tracker id) pairs in order of first appearance, keyed by the row-major index
// g * num_tracker_ids + k of TrackEval's dense id grids (open addressing, power-of-two table).
class PairTable {
 public:
  explicit PairTable(size_t expected = 1024) { rehash(std::max<size_t>(64, 2 * expected)); }
  // Index of `key`, inserted when new.
  int index(long long key) {
    if (2 * (keys_.size() + 1) > slots_.size()) rehash(2 * slots_.size());
    size_t h = slot_of(key);
    while (slots_[h] >= 0) {
      if (keys_[static_cast<size_t>(slots_[h])] == key) return slots_[h];
      h = (h + 1) & (slots_.size() - 1);
    }
    slots_[h] = static_cast<int>(keys_.size());
    keys_.push_back(key);
    return slots_[h];
  }
  // Keys by index.
  const std::vector<long long>& keys() const { return keys_; }

 private:
  size_t slot_of(long long key) const {
    return static_cast<size_t>((static_cast<unsigned long long>(key) * 0x9E3779B97F4A7C15ull) >> 20) &
           (slots_.size() - 1);
  }
  void rehash(size_t n) {
    size_t p = 64;
    while (p < n) p *= 2;
    slots_.assign(p, -1);
    for (size_t i = 0; i < keys_.size(); ++i) {
      size_t h = slot_of(keys_[i]);
      while (slots_[h] >= 0) h = (h + 1) & (slots_.size() - 1);
      slots_[h] = static_cast<int>(i);
    }
  }
  std::vector<int> slots_;
  std::vector<long long> keys_;
};

}  // namespace depthmot::tracker::eval::detail
