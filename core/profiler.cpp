#include "core/profiler.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string_view>
#include <unordered_map>

#include "core/io/atomic_file.h"
#include "core/io/json.h"
#include "core/storage.h"

namespace depthmot::core::profiler {

std::atomic<bool> detail::g_enabled{false};

const char* phase_name(Phase p) {
  switch (p) {
    case Phase::Forward:
      return "forward";
    case Phase::Backward:
      return "backward";
    case Phase::Optimizer:
      return "optimizer";
  }
  return "?";
}

namespace {

double now_us() {
  using namespace std::chrono;
  return duration<double, std::micro>(steady_clock::now().time_since_epoch()).count();
}

struct Event {
  uint32_t name;
  Phase phase;
  uint16_t depth;
  double t0, t1;
  double flops;
  size_t bytes;
};

struct Open {
  uint32_t name;
  Phase phase;
  double t0;
  double flops;
  size_t bytes0;
};

struct Agg {
  int64_t calls = 0;
  double us = 0, flops = 0;
  size_t bytes = 0;
};

// One thread's record; kept after the thread ends (the registry owns it).
struct ThreadLog {
  std::mutex mutex;
  int tid = 0;
  std::deque<std::string> names;  // interned, stable addresses
  std::unordered_map<std::string_view, uint32_t> ids;
  std::vector<Open> stack;
  std::vector<Event> events;
  std::map<std::pair<uint32_t, Phase>, Agg> agg;
  size_t dropped = 0;
  size_t alloc_bytes = 0;
  Phase phase = Phase::Forward;

  uint32_t intern(const char* name) {
    auto it = ids.find(std::string_view(name));
    if (it != ids.end()) return it->second;
    names.emplace_back(name);
    const uint32_t id = uint32_t(names.size() - 1);
    ids.emplace(std::string_view(names.back()), id);
    return id;
  }
  void clear() {
    stack.clear();
    events.clear();
    agg.clear();
    dropped = 0;
  }
};

struct Registry {
  std::mutex mutex;
  std::vector<std::unique_ptr<ThreadLog>> logs;
  double start_us = 0, stop_us = 0;
  AllocatorStats alloc0;
};

Registry& registry() {
  static Registry* r = new Registry();  // never destroyed: threads may record during static destruction
  return *r;
}

ThreadLog& thread_log() {
  thread_local ThreadLog* log = nullptr;
  if (!log) {
    Registry& r = registry();
    std::lock_guard<std::mutex> lock(r.mutex);
    r.logs.push_back(std::make_unique<ThreadLog>());
    log = r.logs.back().get();
    log->tid = int(r.logs.size()) - 1;
  }
  return *log;
}

std::atomic<size_t> g_trace_events{0};

}  // namespace

void detail::begin(const char* name) {
  ThreadLog& t = thread_log();
  std::lock_guard<std::mutex> lock(t.mutex);
  t.stack.push_back({t.intern(name), t.phase, now_us(), 0.0, t.alloc_bytes});
}

void detail::end() {
  const double t1 = now_us();
  ThreadLog& t = thread_log();
  std::lock_guard<std::mutex> lock(t.mutex);
  if (t.stack.empty()) return;  // start() cleared the stack while this scope was open
  const Open o = t.stack.back();
  t.stack.pop_back();
  const size_t bytes = t.alloc_bytes - o.bytes0;
  if (!t.stack.empty()) {
    t.stack.back().flops += o.flops;
  } else {
    Agg& a = t.agg[{o.name, o.phase}];
    ++a.calls;
    a.us += t1 - o.t0;
    a.flops += o.flops;
    a.bytes += bytes;
  }
  if (g_trace_events.fetch_add(1, std::memory_order_relaxed) < kMaxTraceEvents) {
    t.events.push_back(
        {o.name, o.phase, uint16_t(std::min<size_t>(t.stack.size(), 65535)), o.t0, t1, o.flops, bytes});
  } else {
    ++t.dropped;
  }
}

void add_flops(double flops) {
  if (!enabled()) return;
  ThreadLog& t = thread_log();
  std::lock_guard<std::mutex> lock(t.mutex);
  if (!t.stack.empty()) t.stack.back().flops += flops;
}

void note_allocation(size_t bytes) {
  if (!enabled()) return;
  thread_log().alloc_bytes += bytes;  // only this thread writes it
}

PhaseGuard::PhaseGuard(Phase p) {
  ThreadLog& t = thread_log();
  previous_ = t.phase;
  t.phase = p;
}

PhaseGuard::~PhaseGuard() {
  thread_log().phase = previous_;
}

void start() {
  Registry& r = registry();
  std::lock_guard<std::mutex> lock(r.mutex);
  for (auto& log : r.logs) {
    std::lock_guard<std::mutex> l(log->mutex);
    log->clear();
  }
  g_trace_events = 0;
  r.alloc0 = allocator_stats();
  r.start_us = now_us();
  r.stop_us = 0;
  detail::g_enabled = true;
}

void stop() {
  detail::g_enabled = false;
  registry().stop_us = now_us();
}

Report report() {
  Registry& r = registry();
  std::lock_guard<std::mutex> lock(r.mutex);
  std::map<std::pair<std::string, Phase>, Agg> merged;
  Report rep;
  for (auto& log : r.logs) {
    std::lock_guard<std::mutex> l(log->mutex);
    for (const auto& [key, a] : log->agg) {
      Agg& m = merged[{log->names[key.first], key.second}];
      m.calls += a.calls;
      m.us += a.us;
      m.flops += a.flops;
      m.bytes += a.bytes;
    }
    rep.trace_events += log->events.size();
    rep.dropped_events += log->dropped;
  }
  for (const auto& [key, a] : merged) {
    rep.ops.push_back({key.first, key.second, a.calls, a.us / 1e3, a.flops, double(a.bytes)});
    rep.op_ms += a.us / 1e3;
  }
  std::sort(rep.ops.begin(), rep.ops.end(), [](const OpStat& a, const OpStat& b) { return a.ms > b.ms; });
  rep.wall_ms = ((r.stop_us > 0 && !enabled() ? r.stop_us : now_us()) - r.start_us) / 1e3;
  const AllocatorStats s = allocator_stats();
  rep.alloc_hits = int64_t(s.hits - r.alloc0.hits);
  rep.alloc_misses = int64_t(s.misses - r.alloc0.misses);
  return rep;
}

std::string format_table(const Report& r, int steps) {
  const double per = steps > 1 ? double(steps) : 1.0;
  const double wall = r.wall_ms > 0 ? r.wall_ms : 1.0;
  std::string out;
  char buf[512];
  std::snprintf(buf, sizeof buf, "| # | op | phase | calls | ms%s | share | GFLOP/s | MB allocated |\n",
                steps > 1 ? " per step" : "");
  out += buf;
  out += "|---:|---|---|---:|---:|---:|---:|---:|\n";
  int rank = 0;
  for (const OpStat& o : r.ops) {
    char gf[32] = "";
    if (o.flops > 0 && o.ms > 0) std::snprintf(gf, sizeof gf, "%.1f", o.flops / (o.ms * 1e6));
    std::snprintf(buf, sizeof buf, "| %d | %s | %s | %.0f | %.2f | %.1f%% | %s | %.1f |\n", ++rank,
                  o.name.c_str(), phase_name(o.phase), double(o.calls) / per, o.ms / per, 100.0 * o.ms / wall,
                  gf, o.bytes / per / 1e6);
    out += buf;
  }
  const double hits = double(r.alloc_hits), total = double(r.alloc_hits + r.alloc_misses);
  std::snprintf(buf, sizeof buf,
                "\nops %.2f ms of %.2f ms wall%s (%.1f%%; the rest is module code and graph bookkeeping "
                "between ops); allocator: %.0f allocations, %.1f%% served from the cache\n",
                r.op_ms / per, r.wall_ms / per, steps > 1 ? " per step" : "", 100.0 * r.op_ms / wall,
                total / per, total > 0 ? 100.0 * hits / total : 100.0);
  out += buf;
  if (r.dropped_events) {
    std::snprintf(buf, sizeof buf,
                  "trace: %zu slices kept, %zu beyond the cap dropped (all are counted above)\n",
                  r.trace_events, r.dropped_events);
    out += buf;
  }
  return out;
}

std::string chrome_trace() {
  Registry& r = registry();
  std::lock_guard<std::mutex> lock(r.mutex);
  std::string out = "{\"displayTimeUnit\": \"ms\", \"traceEvents\": [\n";
  bool first = true;
  char buf[256];
  for (auto& log : r.logs) {
    std::lock_guard<std::mutex> l(log->mutex);
    if (log->events.empty()) continue;
    std::snprintf(
        buf, sizeof buf,
        "%s{\"name\": \"thread_name\", \"ph\": \"M\", \"pid\": 1, \"tid\": %d, \"args\": {\"name\": "
        "\"%s %d\"}}",
        first ? "" : ",\n", log->tid, log->tid == 0 ? "main" : "thread", log->tid);
    out += buf;
    first = false;
    for (const Event& e : log->events) {
      out += ",\n{\"name\": ";
      out += io::json_quote(log->names[e.name]);
      std::snprintf(buf, sizeof buf,
                    ", \"cat\": \"%s\", \"ph\": \"X\", \"ts\": %.3f, \"dur\": %.3f, \"pid\": 1, \"tid\": %d, "
                    "\"args\": {\"flops\": %.0f, \"bytes\": %zu}}",
                    phase_name(e.phase), e.t0 - r.start_us, e.t1 - e.t0, log->tid, e.flops, e.bytes);
      out += buf;
    }
  }
  out += "\n]}\n";
  return out;
}

namespace {

// DEPTHMOT_PROFILE=FILE: on from static initialisation (before main), written when the process exits. The
// path lives on the heap and is never freed: static destructors may run before the exit handler.
const std::string* g_env_path = nullptr;

void write_env_profile() {
  const std::string& path = *g_env_path;
  try {
    stop();
    io::write_file_atomic(path, format_table(report()));
    io::write_file_atomic(path + ".trace.json", chrome_trace());
    std::fprintf(stderr, "profile: table in %s, Chrome trace in %s.trace.json\n", path.c_str(), path.c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "profile: could not write %s: %s\n", path.c_str(), e.what());
  }
}

bool start_env_profile() {
  const char* p = std::getenv("DEPTHMOT_PROFILE");
  if (!p || !*p) return false;
  g_env_path = new std::string(p);
  start();
  std::atexit(write_env_profile);
  return true;
}

// The object file is always linked (every op reads g_enabled), so this runs in every binary.
const bool g_env_profile = start_env_profile();

}  // namespace

}  // namespace depthmot::core::profiler
