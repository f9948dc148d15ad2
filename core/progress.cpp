#include "core/progress.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <utility>

namespace depthmot::core {

double now_ms() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::string format_duration(double seconds) {
  const auto s = static_cast<int64_t>(std::llround(std::max(0.0, seconds)));
  char buf[32];
  if (s >= 3600)
    std::snprintf(buf, sizeof buf, "%lld:%02lld:%02lld", static_cast<long long>(s / 3600),
                  static_cast<long long>(s / 60 % 60), static_cast<long long>(s % 60));
  else
    std::snprintf(buf, sizeof buf, "%lld:%02lld", static_cast<long long>(s / 60),
                  static_cast<long long>(s % 60));
  return buf;
}

ProgressBar::ProgressBar(std::string label, int64_t total, bool force)
    : label_(std::move(label)), total_(total), tty_(::isatty(2) != 0), start_ms_(now_ms()) {
  enabled_ = tty_ || force;
}

void ProgressBar::update(int64_t done, const std::string& suffix) {
  done_ = done;
  if (!enabled_) return;
  const double now = now_ms();
  if (now - last_draw_ms_ < (tty_ ? 250 : 5000)) return;
  last_draw_ms_ = now;
  draw(suffix);
}

void ProgressBar::finish(const std::string& suffix) {
  if (!enabled_) return;
  draw(suffix);
  if (tty_) std::fputc('\n', stderr);
}

void ProgressBar::draw(const std::string& suffix) {
  const double secs = (now_ms() - start_ms_) / 1000;
  const double rate = secs > 0 ? static_cast<double>(done_) / secs : 0;
  std::string line = label_ + " ";
  if (total_ > 0) {
    const int width = 30;
    const double frac = std::min(1.0, static_cast<double>(done_) / static_cast<double>(total_));
    const int filled = static_cast<int>(frac * width);
    line.push_back('[');
    line.append(static_cast<size_t>(filled), '#');
    line.append(static_cast<size_t>(width - filled), '.');
    line.append("] ");
    line.append(std::to_string(done_));
    line.push_back('/');
    line.append(std::to_string(total_));
    char buf[96];
    const double eta = rate > 0 ? static_cast<double>(total_ - done_) / rate : 0;
    std::snprintf(buf, sizeof buf, " %.1f/s elapsed %s ETA %s", rate, format_duration(secs).c_str(),
                  format_duration(eta).c_str());
    line += buf;
  } else {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%lld done, %.1f/s, %s", static_cast<long long>(done_), rate,
                  format_duration(secs).c_str());
    line += buf;
  }
  if (!suffix.empty()) line += " " + suffix;
  std::fprintf(stderr, tty_ ? "\r%s\033[K" : "%s\n", line.c_str());
  std::fflush(stderr);
}

}  // namespace depthmot::core
