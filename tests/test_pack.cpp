#include <catch2/catch.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <vector>

#include "core/kernels/pack.h"
#include "core/random.h"

using namespace depthmot::core;
using namespace depthmot::core::kernels;

namespace {

std::vector<float> uniform_floats(size_t n, Generator& gen) {
  std::vector<float> v(n);
  for (float& x : v) x = float(gen.uniform() * 2.0 - 1.0);
  return v;
}

// Same bits (NaN sentinels included), element by element.
void require_same_bits(const std::vector<float>& got, const std::vector<float>& want) {
  REQUIRE(got.size() == want.size());
  size_t mismatches = 0, first = 0;
  for (size_t i = 0; i < got.size(); ++i)
    if (std::memcmp(&got[i], &want[i], sizeof(float)) != 0 && mismatches++ == 0) first = i;
  INFO("first mismatch at " << first << ": " << got[first] << " vs " << want[first]);
  REQUIRE(mismatches == 0);
}

}  // namespace

TEST_CASE("pack: pack_a and pack_a_gather match the naive layout on random shapes and strides", "[gemm]") {
  const int64_t MR = kSgemmMR;
  Generator gen(11);
  for (int iter = 0; iter < 200; ++iter) {
    const int64_t m = gen.integer(1, 3 * MR + 3), k = gen.integer(0, 300);
    const int64_t kc = std::array<int64_t, 4>{1, 7, 16, 256}[size_t(gen.integer(0, 4))];
    // Layouts: rows contiguous along k (the transposing path), columns contiguous, both strided.
    const int layout = int(gen.integer(0, 3));
    const int64_t pad = gen.integer(0, 5);
    int64_t rs = 1, cs = 1;
    if (layout == 0) rs = k + pad;
    if (layout == 1) cs = m + pad;
    if (layout == 2) {
      cs = 3;
      rs = 3 * k + pad + 1;
    }
    const size_t extent = size_t((m - 1) * rs + std::max<int64_t>(k - 1, 0) * cs + 1);
    const std::vector<float> a = uniform_floats(extent, gen);
    const float alpha = gen.integer(0, 2) ? 1.0f : -0.75f;
    // Either every row or a panel-aligned part, as a thread packs it.
    const int64_t panels = (m + MR - 1) / MR;
    const int64_t p0 = gen.integer(0, panels), p1 = gen.integer(p0 + 1, panels + 1);
    const bool part = gen.integer(0, 2) == 1;
    const int64_t i_begin = part ? p0 * MR : 0, i_end = part ? std::min(m, p1 * MR) : -1;
    INFO("m " << m << " k " << k << " kc " << kc << " rs " << rs << " cs " << cs << " alpha " << alpha
              << " rows [" << i_begin << ", " << i_end << ")");
    // NaN everywhere first: the packers must write exactly the same elements.
    const size_t size = packed_a_size(m, k);
    std::vector<float> fast(size, std::nanf("")), gathered(fast), want(fast);
    pack_a(m, k, kc, a.data(), rs, cs, alpha, fast.data(), i_begin, i_end);
    pack_a_gather(
        m, k, kc, [&](int64_t i, int64_t p) { return alpha * a[size_t(i * rs + p * cs)]; }, gathered.data(),
        i_begin, i_end);
    pack_a_ref(m, k, kc, a.data(), rs, cs, alpha, want.data(), i_begin, i_end);
    require_same_bits(fast, want);
    require_same_bits(gathered, want);
    // packed_a_panel finds what the reference put at element (i, p).
    if (k > 0 && !part) {
      const int64_t i = gen.integer(0, m), p = gen.integer(0, k), k0 = p / kc * kc;
      const float* panel = packed_a_panel(fast.data(), m, k, kc, k0, i / MR * MR);
      REQUIRE(panel[(p - k0) * MR + i % MR] == alpha * a[size_t(i * rs + p * cs)]);
    }
  }
}

namespace {

// pack_a_columns<R> against its reference, columns scattered in reverse order (as the channel-vector
// kernels' tap flip does).
template <int64_t R>
void check_columns(Generator& gen) {
  for (int iter = 0; iter < 60; ++iter) {
    const int64_t rows = gen.integer(1, R + 1), ncols = gen.integer(1, 70), rs = ncols + gen.integer(0, 4);
    const float alpha = gen.integer(0, 2) ? 1.0f : 2.5f;
    const std::vector<float> src = uniform_floats(size_t((rows - 1) * rs + ncols), gen);
    INFO("R " << R << " rows " << rows << " ncols " << ncols << " rs " << rs << " alpha " << alpha);
    std::vector<float> fast(size_t(R * (ncols + 1)), std::nanf("")), want(fast);
    auto at = [&](std::vector<float>& v) {
      return [&v, ncols](int64_t q) { return v.data() + (ncols - 1 - q) * R; };
    };
    pack_a_columns<R>(src.data(), rs, rows, ncols, alpha, at(fast));
    pack_a_columns_ref<R>(src.data(), rs, rows, ncols, alpha, at(want));
    require_same_bits(fast, want);
    REQUIRE(std::isnan(fast.back()));  // nothing written past the last column
  }
}

}  // namespace

TEST_CASE("pack: pack_a_columns matches its reference for the sgemm and channel-vector panels", "[gemm]") {
  Generator gen(12);
  check_columns<kSgemmMR>(gen);
  check_columns<32>(gen);
}
