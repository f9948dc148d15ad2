#pragma once
// A one-line progress bar with rate and ETA on stderr, for long loops (tracking, training, synthesis).
#include <cstdint>
#include <string>
#include <vector>

namespace depthmot::core {

class ProgressBar {
 public:
  /// total <= 0: unknown length (count and rate only). Draws only when stderr is a terminal, or always with
  /// force (then one line per redraw instead of a carriage return).
  ProgressBar(std::string label, int64_t total, bool force = false);
  /// Sets the number of finished items and redraws at most every 0.25 s.
  void update(int64_t done, const std::string& suffix = "");
  /// Final redraw and newline.
  void finish(const std::string& suffix = "");

 private:
  void draw(const std::string& suffix);
  std::string label_;
  int64_t total_, done_ = 0;
  bool enabled_, tty_;
  double start_ms_, last_draw_ms_ = -1e30;
};

/// Milliseconds on the steady clock.
double now_ms();
/// Median of v (the mean of the two middle values for an even count).
double median(std::vector<double> v);

/// "1:23" / "1:02:03" for a duration in seconds.
std::string format_duration(double seconds);

}  // namespace depthmot::core
