// ThreadSanitizer self-test (scripts/test_tsan.sh): proves that the TSan + libomp + Archer setup reports a
// data race in an OpenMP loop and stays silent on correctly synchronised ones.
//   depthmot_tsan_selftest race   every thread adds into one shared double without synchronisation
//   depthmot_tsan_selftest clean  a reduction, and a second parallel loop reading what other threads of the
//                                 first one wrote (ordered only by the implicit barrier: without Archer,
//                                 TSan cannot see libomp's barriers and reports it)
#include <omp.h>

#include <cstdio>
#include <cstring>
#include <vector>

namespace {

double racy_sum(const std::vector<double>& v) {
  double sum = 0;
  const long n = long(v.size());
#pragma omp parallel for schedule(static)
  for (long i = 0; i < n; ++i) sum += v[size_t(i)];  // the deliberate race
  return sum;
}

double clean_sum(const std::vector<double>& v) {
  const long n = long(v.size());
  std::vector<double> doubled(v.size());
#pragma omp parallel for schedule(static)
  for (long i = 0; i < n; ++i) doubled[size_t(i)] = 2 * v[size_t(i)];
  double sum = 0;
  // Reversed, so each thread reads elements another thread wrote.
#pragma omp parallel for schedule(static) reduction(+ : sum)
  for (long i = 0; i < n; ++i) sum += doubled[size_t(n - 1 - i)];
  return sum / 2;
}

}  // namespace

int main(int argc, char** argv) {
  const bool race = argc == 2 && std::strcmp(argv[1], "race") == 0;
  if (argc != 2 || (!race && std::strcmp(argv[1], "clean") != 0)) {
    std::fprintf(stderr, "usage: depthmot_tsan_selftest race|clean\n");
    return 2;
  }
  std::vector<double> v(1 << 16);
  for (size_t i = 0; i < v.size(); ++i) v[i] = double(i % 7);
  const double sum = race ? racy_sum(v) : clean_sum(v);
  std::printf("%s: %d threads, sum %.0f\n", argv[1], omp_get_max_threads(), sum);
  return 0;
}
