#include "train/run_log.h"

#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "core/io/atomic_file.h"

namespace depthmot::train {

namespace fs = std::filesystem;

namespace {

constexpr std::array<uint32_t, 256> make_crc32c_table() {
  std::array<uint32_t, 256> table{};
  for (uint32_t i = 0; i < 256; ++i) {
    uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1) ? (c >> 1) ^ 0x82F63B78u : c >> 1;
    table[i] = c;
  }
  return table;
}

constexpr std::array<uint32_t, 256> kCrc32cTable = make_crc32c_table();

std::string system_error(const std::string& path, const std::string& what, int err) {
  return path + ": " + what + " (" + std::strerror(err) + ")";
}

// Protobuf wire format: key = (field << 3) | wire type; 0 varint, 1 fixed64, 2 length-delimited, 5 fixed32.
void put_varint(std::string& out, uint64_t v) {
  while (v >= 0x80) {
    out.push_back(static_cast<char>((v & 0x7f) | 0x80));
    v >>= 7;
  }
  out.push_back(static_cast<char>(v));
}

void put_fixed(std::string& out, const void* bytes, size_t n) {
  // Little-endian on every platform we build for (x86-64, aarch64).
  out.append(static_cast<const char*>(bytes), n);
}

void put_double(std::string& out, int field, double v) {
  put_varint(out, (static_cast<uint64_t>(field) << 3) | 1);
  put_fixed(out, &v, 8);
}

void put_float(std::string& out, int field, float v) {
  put_varint(out, (static_cast<uint64_t>(field) << 3) | 5);
  put_fixed(out, &v, 4);
}

void put_int64(std::string& out, int field, int64_t v) {
  put_varint(out, static_cast<uint64_t>(field) << 3);
  put_varint(out, static_cast<uint64_t>(v));  // negative int64: ten bytes of two's complement, as protobuf
}

void put_bytes(std::string& out, int field, const std::string& bytes) {
  put_varint(out, (static_cast<uint64_t>(field) << 3) | 2);
  put_varint(out, bytes.size());
  out += bytes;
}

std::string hostname() {
  char name[256] = {};
  if (::gethostname(name, sizeof(name) - 1) != 0 || name[0] == '\0') return "localhost";
  return name;
}

void write_all(std::FILE* file, const std::string& path, const std::string& data) {
  if (std::fwrite(data.data(), 1, data.size(), file) != data.size())
    throw std::runtime_error(system_error(path, "write failed", errno));
}

void flush_file(std::FILE* file, const std::string& path) {
  if (std::fflush(file) != 0) throw std::runtime_error(system_error(path, "write failed", errno));
}

}  // namespace

uint32_t crc32c(const void* data, size_t size, uint32_t crc) {
  const auto* p = static_cast<const uint8_t*>(data);
  crc = ~crc;
  for (size_t i = 0; i < size; ++i) crc = kCrc32cTable[(crc ^ p[i]) & 0xff] ^ (crc >> 8);
  return ~crc;
}

uint32_t masked_crc32c(const void* data, size_t size) {
  const uint32_t c = crc32c(data, size);
  return ((c >> 15) | (c << 17)) + 0xa282ead8u;
}

double unix_time_now() {
  using namespace std::chrono;
  return duration<double>(system_clock::now().time_since_epoch()).count();
}

// ---------------------------------------------------------------------------------------------------------
// EventWriter

EventWriter::EventWriter(const std::string& dir, EventWriterOptions options) : options_(options) {
  if (options_.flush_every < 1) throw std::invalid_argument("EventWriter: flush_every must be >= 1");
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir, ec))
    throw std::runtime_error(dir + ": cannot create the event file folder (" +
                             (ec ? ec.message() : std::string("not a folder")) + ")");
  const std::string base =
      (fs::path(dir) / ("events.out.tfevents." + std::to_string(std::time(nullptr)) + "." + hostname()))
          .string();
  for (int n = 0; !file_; ++n) {
    path_ = n == 0 ? base : base + "." + std::to_string(n);
    file_.reset(std::fopen(path_.c_str(), "wbx"));  // "x": exclusive, never reopens an earlier run's file
    if (!file_ && errno != EEXIST) throw std::runtime_error(system_error(path_, "cannot create", errno));
  }
  std::string event;
  put_double(event, 1, unix_time_now());
  put_bytes(event, 3, "brain.Event:2");
  write_record(event);
  if (options_.purge_from_step >= 0) {
    std::string session_log, start;
    put_int64(session_log, 1, 1);  // status START
    put_double(start, 1, unix_time_now());
    put_int64(start, 2, options_.purge_from_step);
    put_bytes(start, 7, session_log);
    write_record(start);
  }
  flush();
}

EventWriter::~EventWriter() = default;

void EventWriter::write_record(const std::string& data) {
  const uint64_t length = data.size();
  std::string record;
  record.reserve(data.size() + 16);
  put_fixed(record, &length, 8);
  const uint32_t length_crc = masked_crc32c(&length, 8), data_crc = masked_crc32c(data.data(), data.size());
  put_fixed(record, &length_crc, 4);
  record += data;
  put_fixed(record, &data_crc, 4);
  write_all(file_.get(), path_, record);
}

void EventWriter::add_scalar(const std::string& tag, double value, int64_t step, double wall_time) {
  add_scalars(step, {{tag, value}}, wall_time);
}

void EventWriter::add_scalars(int64_t step, const std::vector<std::pair<std::string, double>>& scalars,
                              double wall_time) {
  std::string summary;
  for (const auto& [tag, value] : scalars) {
    std::string v;
    put_bytes(v, 1, tag);
    put_float(v, 2, static_cast<float>(value));
    put_bytes(summary, 1, v);
  }
  std::string event;
  put_double(event, 1, wall_time);
  put_int64(event, 2, step);
  put_bytes(event, 5, summary);
  write_record(event);
  if (++unflushed_ >= options_.flush_every) flush();
}

void EventWriter::flush() {
  flush_file(file_.get(), path_);
  unflushed_ = 0;
}

// ---------------------------------------------------------------------------------------------------------
// CsvLog

std::vector<std::string> trainer_log_columns() {
  return {"step",       "epoch", "total",   "hm", "wh",        "reg",           "id",          "photometric",
          "smoothness", "s_det", "s_depth", "lr", "grad_norm", "samples_per_s", "data_wait_ms"};
}

CsvLog::CsvLog(const std::string& path, std::vector<std::string> columns, CsvLogOptions options)
    : path_(path), columns_(std::move(columns)), options_(options) {
  if (columns_.empty()) throw std::invalid_argument("CsvLog " + path_ + ": no columns");
  if (options_.flush_every < 1) throw std::invalid_argument("CsvLog: flush_every must be >= 1");
  std::string header;
  for (size_t i = 0; i < columns_.size(); ++i) {
    if (columns_[i].find_first_of(",\"\r\n") != std::string::npos)
      throw std::invalid_argument("CsvLog " + path_ + ": column name '" + columns_[i] +
                                  "' contains ',', '\"' or a line break");
    header += (i ? "," : "") + columns_[i];
  }

  std::error_code ec;
  const fs::path p(path_);
  if (p.has_parent_path()) fs::create_directories(p.parent_path(), ec);
  bool resume = false;
  if (options_.append && fs::is_regular_file(p, ec) && fs::file_size(p, ec) > 0) {
    std::ifstream in(p, std::ios::binary);
    std::string existing((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (!in.good() && !in.eof()) throw std::runtime_error(path_ + ": cannot read the existing log");
    const size_t eol = existing.find('\n');
    const std::string found = existing.substr(0, eol == std::string::npos ? existing.size() : eol);
    if (found != header)
      throw std::runtime_error(path_ + ": cannot append, its header '" + found + "' differs from '" + header +
                               "' (use another file, or append = false to overwrite)");
    // A crash mid-row leaves a line without its '\n': cut it so the next row starts a line of its own. A
    // header without its '\n' is written again. Rows past keep_until go as well.
    size_t keep = existing.rfind('\n') + 1;  // 0 when there is no complete line
    for (size_t at = eol == std::string::npos ? keep : eol + 1; at < keep;) {
      const size_t end = existing.find('\n', at);
      if (std::strtod(existing.c_str() + at, nullptr) > options_.keep_until) {
        keep = at;
        break;
      }
      at = end + 1;
    }
    if (keep > 0 && keep < existing.size()) {
      fs::resize_file(p, keep, ec);
      if (ec) throw std::runtime_error(path_ + ": cannot shorten the log (" + ec.message() + ")");
    }
    resume = keep > 0;
  }
  file_.reset(std::fopen(path_.c_str(), resume ? "ab" : "wb"));
  if (!file_) throw std::runtime_error(system_error(path_, "cannot open", errno));
  if (!resume) {
    write(header + "\n");
    flush();
  }
}

CsvLog::~CsvLog() = default;

void CsvLog::write(const std::string& text) {
  write_all(file_.get(), path_, text);
}

void CsvLog::row(const std::vector<double>& values) {
  if (values.size() != columns_.size())
    throw std::invalid_argument("CsvLog " + path_ + ": row has " + std::to_string(values.size()) +
                                " values, expected " + std::to_string(columns_.size()));
  std::string line;
  char cell[40];
  for (size_t i = 0; i < values.size(); ++i) {
    std::snprintf(cell, sizeof(cell), "%.9g", values[i]);
    if (i) line += ',';
    line += cell;
  }
  line += '\n';
  write(line);
  if (++unflushed_ >= options_.flush_every) flush();
}

void CsvLog::flush() {
  flush_file(file_.get(), path_);
  unflushed_ = 0;
}

std::vector<Series> read_csv_series(const std::string& csv_path, const std::string& x_column,
                                    const std::vector<std::string>& y_columns) {
  std::ifstream in(csv_path);
  if (!in) throw std::runtime_error(system_error(csv_path, "cannot open", errno));
  auto split = [](const std::string& line) {
    std::vector<std::string> cells;
    size_t start = 0;
    for (size_t comma; (comma = line.find(',', start)) != std::string::npos; start = comma + 1)
      cells.push_back(line.substr(start, comma - start));
    cells.push_back(line.substr(start));
    return cells;
  };
  std::string line;
  if (!std::getline(in, line)) throw std::runtime_error(csv_path + ": empty file, no header");
  const std::vector<std::string> header = split(line);
  auto column = [&](const std::string& name) {
    const auto it = std::find(header.begin(), header.end(), name);
    if (it == header.end())
      throw std::runtime_error(csv_path + ": no column '" + name + "' in '" + line + "'");
    return static_cast<size_t>(it - header.begin());
  };
  const size_t xc = column(x_column);
  std::vector<size_t> ycs;
  std::vector<Series> series;
  for (const std::string& name : y_columns)
    ycs.push_back(column(name)), series.push_back(Series{name, {}, {}});

  for (int line_no = 2; std::getline(in, line); ++line_no) {
    if (line.empty()) continue;
    const std::vector<std::string> cells = split(line);
    auto number = [&](size_t c) {
      if (c >= cells.size() || cells[c].empty()) return std::numeric_limits<double>::quiet_NaN();
      char* end = nullptr;
      const double v = std::strtod(cells[c].c_str(), &end);
      if (end == cells[c].c_str() || *end != '\0')
        throw std::runtime_error(csv_path + ":" + std::to_string(line_no) + ": '" + cells[c] +
                                 "' in column '" + header[c] + "' is not a number");
      return v;
    };
    const double x = number(xc);
    for (size_t k = 0; k < ycs.size(); ++k) series[k].x.push_back(x), series[k].y.push_back(number(ycs[k]));
  }
  return series;
}

// ---------------------------------------------------------------------------------------------------------
// Loss curves

void curve_color(int index, uint8_t bgr[3]) {
  // Matplotlib's tab10 colours, as BGR.
  static constexpr uint8_t kPalette[][3] = {{180, 119, 31},  {14, 127, 255}, {44, 160, 44},   {40, 39, 214},
                                            {189, 103, 148}, {75, 86, 140},  {194, 119, 227}, {127, 127, 127},
                                            {34, 189, 188},  {207, 190, 23}};
  const int n = static_cast<int>(std::size(kPalette));
  const int i = ((index % n) + n) % n;
  for (int c = 0; c < 3; ++c) bgr[c] = kPalette[i][c];
}

namespace {

struct Axis {
  double lo = 0, hi = 1;  // in plot coordinates (log10 of the value on a log axis)
  bool log = false;
  double to_plot(double v) const { return log ? std::log10(v) : v; }
};

/// Ticks at 1, 2 or 5 times a power of ten, about `target` of them over [lo, hi].
std::vector<double> nice_ticks(double lo, double hi, int target) {
  const double span = hi - lo;
  if (!(span > 0) || !std::isfinite(span)) return {lo};
  const double raw = span / std::max(1, target);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    step = m * mag;
    if (step >= raw) break;
  }
  std::vector<double> ticks;
  for (double t = std::ceil(lo / step) * step; t <= hi + step * 1e-9; t += step)
    ticks.push_back(std::abs(t) < step * 1e-9 ? 0.0 : t);
  return ticks;
}

/// Ticks in log10 coordinates over [lo, hi] at m * 10^k, with the mantissas m of the sparsest of {1},
/// {1, 2, 5}, {1, ..., 9} that gives at least three ticks (at most `max_ticks` unless even {1} has more).
std::vector<double> log_ticks(double lo, double hi, int max_ticks) {
  static const std::vector<std::vector<double>> kMantissas = {{1}, {1, 2, 5}, {1, 2, 3, 4, 5, 6, 7, 8, 9}};
  std::vector<double> best;
  for (const auto& mantissas : kMantissas) {
    std::vector<double> ticks;
    for (double e = std::floor(lo); e <= std::ceil(hi); ++e)
      for (double m : mantissas) {
        const double t = e + std::log10(m);
        if (t >= lo && t <= hi) ticks.push_back(t);
      }
    if (!best.empty() && static_cast<int>(ticks.size()) > max_ticks) break;
    best = ticks;
    if (best.size() >= 3) break;
  }
  return best.size() >= 2 ? best : nice_ticks(lo, hi, max_ticks);
}

std::string tick_label(double v) {
  char buf[32];
  // Whole numbers (steps) in full up to seven digits; everything else with three significant digits.
  if (std::isfinite(v) && v == std::round(v) && std::abs(v) < 1e7)
    std::snprintf(buf, sizeof(buf), "%.0f", v);
  else
    std::snprintf(buf, sizeof(buf), "%.3g", v);
  return buf;
}

/// Debiased EMA over the finite points (TensorBoard's smoothing); NaN where y is not usable.
std::vector<double> ema(const std::vector<double>& y, double w, const std::vector<bool>& usable) {
  std::vector<double> out(y.size(), std::numeric_limits<double>::quiet_NaN());
  double last = 0;
  int n = 0;
  for (size_t i = 0; i < y.size(); ++i) {
    if (!usable[i]) continue;
    last = last * w + (1 - w) * y[i];
    ++n;
    const double debias = 1 - std::pow(w, n);
    out[i] = debias > 0 ? last / debias : y[i];
  }
  return out;
}

cv::Scalar scalar_color(int index, double tint) {
  uint8_t bgr[3];
  curve_color(index, bgr);
  return cv::Scalar(bgr[0] + (255 - bgr[0]) * tint, bgr[1] + (255 - bgr[1]) * tint,
                    bgr[2] + (255 - bgr[2]) * tint);
}

void draw_panel(cv::Mat& img, const cv::Rect& area, const std::vector<const Series*>& series,
                const std::vector<int>& colors, const PlotOptions& options) {
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  const double font_scale = 0.4;
  const cv::Scalar black(0, 0, 0), grid(225, 225, 225), axis_grey(90, 90, 90);
  const int left = 62, right = 12, top = 22, bottom = 24;
  const cv::Rect plot(area.x + left, area.y + top, std::max(10, area.width - left - right),
                      std::max(10, area.height - top - bottom));

  // Usable points and data ranges.
  std::vector<std::vector<bool>> usable(series.size());
  double x_lo = INFINITY, x_hi = -INFINITY, y_lo = INFINITY, y_hi = -INFINITY;
  for (size_t s = 0; s < series.size(); ++s) {
    const Series& sr = *series[s];
    usable[s].resize(sr.y.size());
    for (size_t i = 0; i < sr.y.size(); ++i) {
      const bool ok = std::isfinite(sr.x[i]) && std::isfinite(sr.y[i]) && (!options.log_y || sr.y[i] > 0);
      usable[s][i] = ok;
      if (!ok) continue;
      x_lo = std::min(x_lo, sr.x[i]), x_hi = std::max(x_hi, sr.x[i]);
      const double y = options.log_y ? std::log10(sr.y[i]) : sr.y[i];
      y_lo = std::min(y_lo, y), y_hi = std::max(y_hi, y);
    }
  }
  cv::rectangle(img, plot, axis_grey, 1);
  int legend_x = plot.x;
  const bool empty = !(x_lo <= x_hi);
  if (empty) {
    cv::putText(img, "no data", cv::Point(plot.x + plot.width / 2 - 25, plot.y + plot.height / 2), font,
                font_scale, axis_grey, 1, cv::LINE_AA);
  } else {
    if (x_hi - x_lo <= 0) x_lo -= 1, x_hi += 1;
    if (y_hi - y_lo <= 0) {
      const double pad = options.log_y ? 0.5 : std::max(1e-12, std::abs(y_lo) * 0.1 + (y_lo == 0 ? 1 : 0));
      y_lo -= pad, y_hi += pad;
    } else {
      const double pad = (y_hi - y_lo) * 0.05;
      y_lo -= pad, y_hi += pad;
    }
    const Axis xa{x_lo, x_hi, false}, ya{y_lo, y_hi, options.log_y};
    auto px = [&](double x) { return plot.x + (x - xa.lo) / (xa.hi - xa.lo) * (plot.width - 1); };
    auto py = [&](double y) {
      return plot.y + plot.height - 1 - (ya.to_plot(y) - ya.lo) / (ya.hi - ya.lo) * (plot.height - 1);
    };

    // Grid and tick labels; a log axis has its ticks at 1, 2, 5 (or 1..9) times powers of ten.
    const int max_y_ticks = std::max(2, plot.height / 40);
    const std::vector<double> y_ticks =
        options.log_y ? log_ticks(y_lo, y_hi, max_y_ticks) : nice_ticks(y_lo, y_hi, max_y_ticks);
    for (double t : y_ticks) {
      const int y = static_cast<int>(
          std::lround(plot.y + plot.height - 1 - (t - y_lo) / (y_hi - y_lo) * (plot.height - 1)));
      cv::line(img, {plot.x + 1, y}, {plot.x + plot.width - 2, y}, grid, 1);
      cv::line(img, {plot.x - 4, y}, {plot.x, y}, axis_grey, 1);
      const std::string label = tick_label(options.log_y ? std::pow(10.0, t) : t);
      int base = 0;
      const cv::Size ts = cv::getTextSize(label, font, font_scale, 1, &base);
      cv::putText(img, label, {plot.x - 7 - ts.width, y + ts.height / 2}, font, font_scale, black, 1,
                  cv::LINE_AA);
    }
    for (double t : nice_ticks(x_lo, x_hi, std::max(2, plot.width / 90))) {
      const int x = static_cast<int>(std::lround(px(t)));
      cv::line(img, {x, plot.y + 1}, {x, plot.y + plot.height - 2}, grid, 1);
      cv::line(img, {x, plot.y + plot.height}, {x, plot.y + plot.height + 3}, axis_grey, 1);
      const std::string label = tick_label(t);
      int base = 0;
      const cv::Size ts = cv::getTextSize(label, font, font_scale, 1, &base);
      cv::putText(img, label, {x - ts.width / 2, plot.y + plot.height + 6 + ts.height}, font, font_scale,
                  black, 1, cv::LINE_AA);
    }

    cv::Mat roi = img(plot);
    const cv::Point offset(plot.x, plot.y);
    for (size_t s = 0; s < series.size(); ++s) {
      const Series& sr = *series[s];
      std::vector<cv::Point> raw, smooth;
      const std::vector<double> sm =
          options.smoothing > 0 ? ema(sr.y, options.smoothing, usable[s]) : std::vector<double>();
      for (size_t i = 0; i < sr.y.size(); ++i) {
        if (!usable[s][i]) continue;
        const cv::Point2d p(px(sr.x[i]), py(sr.y[i]));
        raw.emplace_back(static_cast<int>(std::lround(p.x)) - offset.x,
                         static_cast<int>(std::lround(p.y)) - offset.y);
        if (!sm.empty() && (!options.log_y || sm[i] > 0))
          smooth.emplace_back(static_cast<int>(std::lround(px(sr.x[i]))) - offset.x,
                              static_cast<int>(std::lround(py(sm[i]))) - offset.y);
      }
      const bool has_smooth = !smooth.empty();
      // The raw line is a light tint when a smoothed line goes over it, else the full colour.
      const cv::Scalar raw_color = scalar_color(colors[s], has_smooth ? 0.6 : 0.0);
      if (raw.size() == 1) cv::circle(roi, raw[0], 2, raw_color, cv::FILLED);
      if (raw.size() > 1) cv::polylines(roi, raw, false, raw_color, 1, cv::LINE_AA);
      if (smooth.size() == 1) cv::circle(roi, smooth[0], 2, scalar_color(colors[s], 0), cv::FILLED);
      if (smooth.size() > 1) cv::polylines(roi, smooth, false, scalar_color(colors[s], 0), 2, cv::LINE_8);

      // Legend entry: name and last (smoothed) value.
      double last = NAN;
      for (size_t i = sr.y.size(); i-- > 0;) {
        if (!usable[s][i]) continue;
        last = has_smooth ? sm[i] : sr.y[i];
        break;
      }
      const std::string text = sr.name + " " + tick_label(last);
      int base = 0;
      const cv::Size ts = cv::getTextSize(text, font, font_scale + 0.05, 1, &base);
      cv::putText(img, text, {legend_x, area.y + 15}, font, font_scale + 0.05, scalar_color(colors[s], 0), 1,
                  cv::LINE_AA);
      legend_x += ts.width + 14;
    }
  }
  if (empty) {
    for (size_t s = 0; s < series.size(); ++s) {
      int base = 0;
      const cv::Size ts = cv::getTextSize(series[s]->name, font, font_scale + 0.05, 1, &base);
      cv::putText(img, series[s]->name, {legend_x, area.y + 15}, font, font_scale + 0.05,
                  scalar_color(colors[s], 0), 1, cv::LINE_AA);
      legend_x += ts.width + 14;
    }
  }
}

}  // namespace

void plot_curves(const std::string& png_path, const std::vector<Series>& series, const PlotOptions& options) {
  if (options.width < 100 || options.panel_height < 60 || options.columns < 1)
    throw std::invalid_argument("plot_curves: width >= 100, panel_height >= 60 and columns >= 1 expected");
  if (!(options.smoothing >= 0 && options.smoothing < 1))
    throw std::invalid_argument("plot_curves: smoothing must be in [0, 1)");
  for (const Series& s : series)
    if (s.x.size() != s.y.size())
      throw std::invalid_argument("plot_curves: series '" + s.name + "' has " + std::to_string(s.x.size()) +
                                  " x and " + std::to_string(s.y.size()) + " y values");

  // Group into panels in order of first appearance.
  std::vector<std::vector<const Series*>> panels;
  std::vector<std::vector<int>> colors;  // a series' colour is its index in `series`, in every panel
  std::map<int, size_t> panel_of;
  for (size_t i = 0; i < series.size(); ++i) {
    const Series& s = series[i];
    size_t p = panels.size();
    if (s.panel >= 0) p = panel_of.emplace(s.panel, panels.size()).first->second;
    if (p == panels.size()) panels.emplace_back(), colors.emplace_back();
    panels[p].push_back(&s);
    colors[p].push_back(static_cast<int>(i));
  }
  if (panels.empty()) panels.emplace_back(), colors.emplace_back();

  const int cols = std::min<int>(options.columns, static_cast<int>(panels.size()));
  const int rows = (static_cast<int>(panels.size()) + cols - 1) / cols;
  const int title_h = options.title.empty() ? 0 : 30;
  cv::Mat img(title_h + rows * options.panel_height, options.width, CV_8UC3, cv::Scalar(255, 255, 255));
  if (!options.title.empty()) {
    int base = 0;
    const cv::Size ts = cv::getTextSize(options.title, cv::FONT_HERSHEY_SIMPLEX, 0.6, 1, &base);
    cv::putText(img, options.title, {(options.width - ts.width) / 2, 21}, cv::FONT_HERSHEY_SIMPLEX, 0.6,
                cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  const int panel_w = options.width / cols;
  for (size_t i = 0; i < panels.size(); ++i) {
    const int r = static_cast<int>(i) / cols, c = static_cast<int>(i) % cols;
    draw_panel(img, cv::Rect(c * panel_w, title_h + r * options.panel_height, panel_w, options.panel_height),
               panels[i], colors[i], options);
  }

  std::vector<uchar> png;
  if (!cv::imencode(".png", img, png)) throw std::runtime_error(png_path + ": PNG encoding failed");
  core::io::write_file_atomic(png_path,
                              std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
}

}  // namespace depthmot::train
