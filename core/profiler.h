#pragma once
// Op profiler: wall time, calls, FLOPs and allocated bytes per op, forward and backward apart, plus a Chrome
// trace (chrome://tracing / Perfetto JSON, one slice per op and thread).
//
// Ops open a Scope (DM_PROFILE_OP) at entry; the autograd engine opens one per backward node. Scopes nest:
// the table counts only outermost scopes (an op that calls other ops is one row, its inner ops show in the
// trace), so its rows add up to the profiled time without double counting. The phase of a row is the
// innermost PhaseGuard of the thread (forward by default; the engine sets backward, optimizers optimizer).
//
// Off by default. Off, a Scope costs one relaxed atomic load and a branch. Environment: DEPTHMOT_PROFILE=FILE
// turns it on for the whole process and, at exit, writes the table to FILE and the trace to FILE.trace.json
// (both atomically). The trace keeps the first kMaxTraceEvents slices; the table counts every call.

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

namespace depthmot::core::profiler {

enum class Phase : uint8_t { Forward, Backward, Optimizer };
const char* phase_name(Phase p);

constexpr size_t kMaxTraceEvents = size_t(1) << 21;

namespace detail {
extern std::atomic<bool> g_enabled;
void begin(const char* name);
void end();
}  // namespace detail

inline bool enabled() {
  return detail::g_enabled.load(std::memory_order_relaxed);
}

/// Clears everything recorded so far and starts recording.
void start();
/// Stops recording (what was recorded stays for report()).
void stop();

/// One row: an op in one phase.
struct OpStat {
  std::string name;
  Phase phase = Phase::Forward;
  int64_t calls = 0;
  double ms = 0;     // wall time of the outermost scopes
  double flops = 0;  // 0 where the op defines none
  double bytes = 0;  // bytes the caching allocator handed out inside the scopes
};

struct Report {
  std::vector<OpStat> ops;  // sorted by ms, largest first
  double wall_ms = 0;       // from start() to stop() (or to now while recording)
  double op_ms = 0;         // sum of ops[].ms
  int64_t alloc_hits = 0;   // caching allocator over the same span
  int64_t alloc_misses = 0;
  size_t trace_events = 0;
  size_t dropped_events = 0;  // slices beyond kMaxTraceEvents (still counted in the table)
};
Report report();

/// The table as Markdown: rank, op, phase, calls, ms (per `steps` steps when steps > 1), share of the
/// wall time, GFLOP/s, MB allocated; a totals line and the allocator hit rate below it.
std::string format_table(const Report& r, int steps = 1);
/// Chrome trace JSON of everything recorded (timestamps in microseconds from start()).
std::string chrome_trace();

/// Adds FLOPs to the innermost open scope of this thread (counted once, in its outermost scope).
void add_flops(double flops);

/// Counts an allocation of `bytes` (called by the caching allocator).
void note_allocation(size_t bytes);

class Scope {
 public:
  explicit Scope(const char* name) : active_(enabled()) {
    if (active_) detail::begin(name);
  }
  ~Scope() {
    if (active_) detail::end();
  }
  Scope(const Scope&) = delete;
  Scope& operator=(const Scope&) = delete;

 private:
  bool active_;
};

/// Sets this thread's phase for its lifetime.
class PhaseGuard {
 public:
  explicit PhaseGuard(Phase p);
  ~PhaseGuard();
  PhaseGuard(const PhaseGuard&) = delete;
  PhaseGuard& operator=(const PhaseGuard&) = delete;

 private:
  Phase previous_;
};

}  // namespace depthmot::core::profiler

#define DM_PROFILE_CAT2(a, b) a##b
#define DM_PROFILE_CAT(a, b) DM_PROFILE_CAT2(a, b)
/// Profiles the rest of the enclosing block as op `name` (a string that outlives the call).
#define DM_PROFILE_OP(name)                                                       \
  ::depthmot::core::profiler::Scope DM_PROFILE_CAT(dm_profile_scope_, __LINE__) { \
    name                                                                          \
  }
