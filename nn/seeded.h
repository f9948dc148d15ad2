#pragma once
// Deterministic pseudo-random weights for tests and benchmarks, reproducible bit for bit in Python
// (tools/fixtures/models.py implements the same formula), so that a whole network can be compared with
// PyTorch without committing its weights.
//
// Entry k (0-based, state_dict order) with shape S and element i (row-major) gets, with
//   u = (splitmix64((seed * 1000003 + k) * 2^32 + i) >> 40) * 2^-24     (in [0, 1), exact in float32)
// (arithmetic modulo 2^64; splitmix64 as in Vigna's reference: z += 0x9E3779B97F4A7C15,
// z = (z ^ z >> 30) * 0xBF58476D1CE4E5B9, z = (z ^ z >> 27) * 0x94D049BB133111EB, z ^ z >> 31):
//   name ending "num_batches_tracked": 0
//   "running_var": 0.5 + u;  "running_mean": 0.2 (u - 0.5)
//   other 1-D entries named "weight" whose module has a "running_mean" (BatchNorm): 0.5 + u
//   other entries named "bias" (any module): 0.2 (u - 0.5)
//   everything else: (2 u - 1) sqrt(6 / fan_in), fan_in = numel / S[0]
// computed in double and rounded to the entry's dtype.

#include <cstdint>

#include "nn/module.h"

namespace depthmot::nn {

uint64_t splitmix64(uint64_t x);
/// Overwrites every parameter and buffer of m as described above (no autograd recording).
void fill_seeded(Module& m, uint64_t seed);

}  // namespace depthmot::nn
