#pragma once
// SIGINT / SIGTERM as a request to stop cleanly (a training run writes a checkpoint, then exits 128 +
// signal).
#include <atomic>

namespace depthmot::cli {

/// While alive, SIGINT and SIGTERM set stop_signal() to the signal's number instead of killing the process;
/// a second signal of the same kind ends the process at once (the default action). The previous handlers
/// come back on destruction. One instance at a time.
class StopOnSignals {
 public:
  StopOnSignals();
  ~StopOnSignals();
  StopOnSignals(const StopOnSignals&) = delete;
  StopOnSignals& operator=(const StopOnSignals&) = delete;
};

/// 0, or the number of the first SIGINT / SIGTERM received under StopOnSignals. Long loops poll it.
const std::atomic<int>& stop_signal();

/// The conventional exit status after a signal: 128 + signal (130 for SIGINT, 143 for SIGTERM).
inline int exit_status_for_signal(int signal) {
  return 128 + signal;
}

}  // namespace depthmot::cli
