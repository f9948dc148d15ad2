#pragma once
// A training run's logs: TensorBoard event files (without TensorFlow), a CSV step log and PNG loss curves.
//
// TensorBoard event file: "events.out.tfevents.<unix seconds>.<hostname>" in the log folder, a TFRecord
// stream. Each record is
//   uint64 length (little-endian) | uint32 masked_crc32c(length bytes) | data | uint32 masked_crc32c(data)
// with masked_crc32c(x) = ((c >> 15) | (c << 17)) + 0xa282ead8, c = CRC-32C (Castagnoli) of x, all
// integers little-endian. Each data is one protobuf Event, encoded by hand with the field numbers of
// tensorflow/core/util/event.proto and tensorflow/core/framework/summary.proto:
//   Event         { double wall_time = 1; int64 step = 2; string file_version = 3; Summary summary = 5;
//                   SessionLog session_log = 7; }
//   SessionLog    { SessionStatus status = 1; }  (START = 1)
//   Summary       { repeated Value value = 1; }
//   Summary.Value { string tag = 1; float simple_value = 2; }
// The first record is Event{wall_time, file_version = "brain.Event:2"}; every add_scalar / add_scalars
// call then appends Event{wall_time, step, summary{value{tag, simple_value}...}}.
//
// CSV step log: a header line of column names, then one row of numbers per step ("%.9g", so a float32
// round-trips; NaN / inf print as "nan" / "inf"), comma separated, '\n' line ends.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace depthmot::train {

/// CRC-32C (Castagnoli, reflected polynomial 0x82F63B78) of `size` bytes, continuing from `crc` (0 to start),
/// from a 256-entry software table. crc32c("123456789") = 0xE3069283 (RFC 3720).
uint32_t crc32c(const void* data, size_t size, uint32_t crc = 0);
/// TFRecord's masked CRC: ((c >> 15) | (c << 17)) + 0xa282ead8 with c = crc32c(data, size).
uint32_t masked_crc32c(const void* data, size_t size);

/// Seconds since the Unix epoch (system clock, sub-second resolution).
double unix_time_now();

/// Closes a C stream (the owner of a log's open file).
struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};

struct EventWriterOptions {
  /// Flush to the OS after every this many add_scalar / add_scalars calls (1 = each call).
  int flush_every = 1;
  /// >= 0: a resumed run's first step. The file then starts with Event{step, session_log{status: START}},
  /// which makes TensorBoard drop the events of earlier files at this step and later (the steps a crashed
  /// run logged after its last checkpoint), as PyTorch's SummaryWriter(purge_step=...).
  int64_t purge_from_step = -1;
};

/// Appends scalar summaries to a fresh TensorBoard event file in `dir` (created when missing). The file
/// name is "events.out.tfevents.<unix seconds>.<hostname>"; should that exist already, ".1", ".2", ... is
/// appended so an earlier run's file is never touched. Failed opens and writes throw std::runtime_error
/// naming the file. Not thread-safe.
class EventWriter {
 public:
  explicit EventWriter(const std::string& dir, EventWriterOptions options = {});
  ~EventWriter();  // flushes and closes; errors are swallowed here (call flush() to see them)
  EventWriter(EventWriter&&) = default;
  EventWriter& operator=(EventWriter&&) = default;

  /// One Event with one Summary.Value; the value is stored as float (simple_value).
  void add_scalar(const std::string& tag, double value, int64_t step, double wall_time = unix_time_now());
  /// One Event whose Summary holds all `scalars` in order (as TensorBoard shows them: one chart per tag).
  void add_scalars(int64_t step, const std::vector<std::pair<std::string, double>>& scalars,
                   double wall_time = unix_time_now());
  void flush();
  const std::string& path() const { return path_; }

 private:
  void write_record(const std::string& data);
  std::string path_;
  std::unique_ptr<std::FILE, FileCloser> file_;
  EventWriterOptions options_;
  int unflushed_ = 0;
};

struct CsvLogOptions {
  /// Existing non-empty file: true appends after checking that its header equals `columns` (else
  /// std::runtime_error naming both headers); false truncates it.
  bool append = true;
  /// Flush to the OS after every this many rows.
  int flush_every = 1;
  /// With append: rows from the first one whose first column (the step) exceeds this on are cut off (the
  /// steps a crashed run logged after the checkpoint it resumes from).
  double keep_until = std::numeric_limits<double>::infinity();
};

/// A CSV step log, append-only and flushed per row by default so a crashed run keeps what it logged. On
/// resume (append to an existing file) a partial last line left by a crash is cut off first. Column names
/// may not contain ',', '"' or line breaks (std::invalid_argument). Failed opens and writes throw
/// std::runtime_error naming the file.
class CsvLog {
 public:
  CsvLog(const std::string& path, std::vector<std::string> columns, CsvLogOptions options = {});
  ~CsvLog();  // flushes and closes; errors are swallowed here
  CsvLog(CsvLog&&) = default;
  CsvLog& operator=(CsvLog&&) = default;

  /// One line; values.size() must equal the number of columns (std::invalid_argument otherwise).
  void row(const std::vector<double>& values);
  void flush();
  const std::string& path() const { return path_; }
  const std::vector<std::string>& columns() const { return columns_; }

 private:
  void write(const std::string& text);
  std::string path_;
  std::vector<std::string> columns_;
  std::unique_ptr<std::FILE, FileCloser> file_;
  CsvLogOptions options_;
  int unflushed_ = 0;
};

/// The trainer's step-log columns, in order: step, epoch, total, hm, wh, reg, id, photometric, smoothness,
/// s_det, s_depth, lr, grad_norm, samples_per_s, data_wait_ms (the losses and the two uncertainty weights
/// of the detection / depth tasks, then the optimiser and the throughput).
std::vector<std::string> trainer_log_columns();

/// One curve: y over x (steps). Non-finite points are skipped (and non-positive ones on a log axis).
struct Series {
  std::string name;
  std::vector<double> x, y;
  /// Series with the same panel index share a panel; -1 gives the series a panel of its own. Panels are
  /// laid out in order of first appearance.
  int panel = -1;
};

struct PlotOptions {
  std::string title;       // drawn above the panels when not empty
  int width = 1200;        // image width in pixels
  int panel_height = 280;  // height of one row of panels
  int columns = 2;         // panels per row (fewer when there are fewer panels)
  bool log_y = false;      // log10 y axes
  /// EMA weight of the smoothed line, as TensorBoard's slider: s_i = w s_{i-1} + (1 - w) y_i, debiased by
  /// 1 - w^i; 0 draws no smoothed line.
  double smoothing = 0.9;
};

/// The BGR colour (blue, green, red bytes) of the series at `index` in plot_curves' list (the same in every
/// panel, cycling through ten): its smoothed line has exactly this colour, the raw points a lighter tint.
void curve_color(int index, uint8_t bgr[3]);

/// Reads `y_columns` of a CsvLog file as series over `x_column` (for instance to redraw the curves of a
/// resumed run from its whole log). Empty cells and "nan" are NaN. Throws std::runtime_error naming the file
/// (and the line) when it cannot be read, a column is missing or a cell is not a number.
std::vector<Series> read_csv_series(const std::string& csv_path, const std::string& x_column,
                                    const std::vector<std::string>& y_columns);

/// Draws the series into panels (white background, axes with tick labels, grid, raw points as a thin light
/// line and the EMA-smoothed line over them, a legend with each series' last smoothed value) and writes a
/// PNG atomically (core::io::write_file_atomic). Throws std::invalid_argument on bad options or a series
/// whose x and y differ in length, std::runtime_error when encoding or writing fails.
void plot_curves(const std::string& png_path, const std::vector<Series>& series,
                 const PlotOptions& options = {});

}  // namespace depthmot::train
