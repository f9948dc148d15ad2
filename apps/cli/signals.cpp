#include "apps/cli/signals.h"

#include <csignal>
#include <stdexcept>

namespace depthmot::cli {

namespace {

std::atomic<int> g_signal{0};
std::atomic<bool> g_installed{false};
struct sigaction g_old_int, g_old_term;

extern "C" void on_stop_signal(int sig) {
  int expected = 0;
  if (!g_signal.compare_exchange_strong(expected, sig) && expected == sig) {
    // The same signal again: the user insists.
    std::signal(sig, SIG_DFL);
    std::raise(sig);
  }
}

}  // namespace

StopOnSignals::StopOnSignals() {
  if (g_installed.exchange(true)) throw std::logic_error("[StopOnSignals] expected one instance at a time");
  g_signal = 0;
  struct sigaction sa {};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, &g_old_int);
  sigaction(SIGTERM, &sa, &g_old_term);
}

StopOnSignals::~StopOnSignals() {
  sigaction(SIGINT, &g_old_int, nullptr);
  sigaction(SIGTERM, &g_old_term, nullptr);
  g_installed = false;
}

const std::atomic<int>& stop_signal() {
  return g_signal;
}

}  // namespace depthmot::cli
