// The training run's logs (train/run_log.h): TensorBoard event files read back by a small independent
// TFRecord + protobuf reader, the CSV step log, and the PNG loss curves.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "tests/fixtures.h"
#include "train/run_log.h"

namespace {

using namespace depthmot::train;
namespace fs = std::filesystem;

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// Bit-at-a-time CRC-32C, deliberately not the table form of the library.
uint32_t slow_crc32c(const std::string& bytes) {
  uint32_t crc = 0xffffffffu;
  for (unsigned char b : bytes) {
    crc ^= b;
    for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0x82F63B78u & (0u - (crc & 1u)));
  }
  return ~crc;
}

uint32_t slow_masked(const std::string& bytes) {
  const uint32_t c = slow_crc32c(bytes);
  return ((c >> 15) | (c << 17)) + 0xa282ead8u;
}

/// An unsigned little-endian integer of sizeof(T) bytes at `at`.
template <typename T>
T load_le(const std::string& s, size_t at) {
  REQUIRE(at + sizeof(T) <= s.size());
  T v = 0;
  for (size_t i = 0; i < sizeof(T); ++i)
    v |= static_cast<T>(static_cast<unsigned char>(s[at + i])) << (8 * i);
  return v;
}

/// TFRecord payloads, both CRCs of every record checked.
std::vector<std::string> read_records(const std::string& path) {
  const std::string file = read_bytes(path);
  std::vector<std::string> records;
  size_t at = 0;
  while (at < file.size()) {
    const uint64_t length = load_le<uint64_t>(file, at);
    REQUIRE(load_le<uint32_t>(file, at + 8) == slow_masked(file.substr(at, 8)));
    REQUIRE(at + 12 + length + 4 <= file.size());
    const std::string data = file.substr(at + 12, length);
    REQUIRE(load_le<uint32_t>(file, at + 12 + length) == slow_masked(data));
    records.push_back(data);
    at += 12 + length + 4;
  }
  return records;
}

struct Field {
  int number = 0, wire = 0;
  uint64_t varint = 0;  // wire 0
  std::string bytes;    // wire 1, 2, 5 (raw)
};

std::vector<Field> parse_message(const std::string& m) {
  std::vector<Field> fields;
  size_t at = 0;
  auto varint = [&]() {
    uint64_t v = 0;
    for (int shift = 0;; shift += 7) {
      REQUIRE(at < m.size());
      const auto b = static_cast<unsigned char>(m[at++]);
      v |= static_cast<uint64_t>(b & 0x7f) << shift;
      if (!(b & 0x80)) return v;
    }
  };
  while (at < m.size()) {
    const uint64_t key = varint();
    Field f;
    f.number = static_cast<int>(key >> 3), f.wire = static_cast<int>(key & 7);
    if (f.wire == 0) {
      f.varint = varint();
    } else {
      const size_t n = f.wire == 1 ? 8 : f.wire == 5 ? 4 : f.wire == 2 ? varint() : 0;
      REQUIRE(n > 0);
      REQUIRE(at + n <= m.size());
      f.bytes = m.substr(at, n);
      at += n;
    }
    fields.push_back(f);
  }
  return fields;
}

struct ScalarEvent {
  double wall_time = 0;
  int64_t step = -999;
  std::vector<std::pair<std::string, float>> values;
};

ScalarEvent decode_scalar_event(const std::string& data) {
  ScalarEvent e;
  for (const Field& f : parse_message(data)) {
    if (f.number == 1) {
      REQUIRE(f.wire == 1);
      std::memcpy(&e.wall_time, f.bytes.data(), 8);
    } else if (f.number == 2) {
      REQUIRE(f.wire == 0);
      e.step = static_cast<int64_t>(f.varint);
    } else {
      REQUIRE(f.number == 5);
      REQUIRE(f.wire == 2);
      for (const Field& v : parse_message(f.bytes)) {
        REQUIRE(v.number == 1);
        std::string tag;
        float value = NAN;
        for (const Field& g : parse_message(v.bytes)) {
          if (g.number == 1) tag = g.bytes;
          if (g.number == 2) {
            REQUIRE(g.wire == 5);
            std::memcpy(&value, g.bytes.data(), 4);
          }
        }
        e.values.emplace_back(tag, value);
      }
    }
  }
  return e;
}

}  // namespace

TEST_CASE("crc32c: RFC 3720 vectors and the TFRecord mask", "[train-log]") {
  const std::string digits = "123456789";
  CHECK(crc32c(digits.data(), digits.size()) == 0xE3069283u);
  const std::string zeros(32, '\0');
  CHECK(crc32c(zeros.data(), zeros.size()) == 0x8A9136AAu);
  const std::string ones(32, '\xff');
  CHECK(crc32c(ones.data(), ones.size()) == 0x62A8AB43u);
  // Incremental equals one pass.
  CHECK(crc32c(digits.data() + 4, 5, crc32c(digits.data(), 4)) == 0xE3069283u);
  CHECK(masked_crc32c(digits.data(), digits.size()) == slow_masked(digits));
  CHECK(crc32c(nullptr, 0) == 0u);
}

TEST_CASE("EventWriter: records, CRCs and protobuf fields read back", "[train-log]") {
  depthmot::testing::TempDir tmp("run_log_events");
  const std::string dir = tmp.file("tb/run1");
  std::string path;
  {
    EventWriter w(dir);
    path = w.path();
    w.add_scalar("loss/total", 1.25, 0, 1000.5);
    w.add_scalars(10, {{"loss/hm", 0.5}, {"lr", 1e-4}}, 1001.25);
    w.add_scalar("loss/total", -3.0e7, 123456789012LL, 1002.0);
    w.add_scalar("neg", 2.0, -5, 1003.0);
  }
  REQUIRE(fs::path(path).parent_path() == fs::path(dir));
  const std::string name = fs::path(path).filename().string();
  CHECK(name.rfind("events.out.tfevents.", 0) == 0);

  const auto records = read_records(path);
  REQUIRE(records.size() == 5);
  {
    const auto fields = parse_message(records[0]);
    REQUIRE(fields.size() == 2);
    CHECK(fields[0].number == 1);
    CHECK(fields[0].wire == 1);
    double wall = 0;
    std::memcpy(&wall, fields[0].bytes.data(), 8);
    CHECK(std::abs(wall - unix_time_now()) < 600);
    CHECK(fields[1].number == 3);
    CHECK(fields[1].bytes == "brain.Event:2");
  }
  const auto e1 = decode_scalar_event(records[1]);
  CHECK(e1.wall_time == 1000.5);
  CHECK(e1.step == 0);
  REQUIRE(e1.values.size() == 1);
  CHECK(e1.values[0].first == "loss/total");
  CHECK(e1.values[0].second == 1.25f);

  const auto e2 = decode_scalar_event(records[2]);
  CHECK(e2.wall_time == 1001.25);
  CHECK(e2.step == 10);
  REQUIRE(e2.values.size() == 2);
  CHECK(e2.values[0].first == "loss/hm");
  CHECK(e2.values[0].second == 0.5f);
  CHECK(e2.values[1].first == "lr");
  CHECK(e2.values[1].second == 1e-4f);

  const auto e3 = decode_scalar_event(records[3]);
  CHECK(e3.step == 123456789012LL);
  CHECK(e3.values.at(0).second == -3.0e7f);
  CHECK(decode_scalar_event(records[4]).step == -5);

  SECTION("a second writer in the same folder never reuses the file") {
    EventWriter again(dir);
    CHECK(again.path() != path);
    CHECK(read_records(path).size() == 5);
  }
  SECTION("an uncreatable folder throws naming it") {
    const std::string blocker = tmp.write("plain_file", "x");
    try {
      EventWriter bad(blocker + "/sub");
      FAIL("expected an exception");
    } catch (const std::runtime_error& e) {
      CHECK_THAT(e.what(), Catch::Contains(blocker));
    }
  }
}

TEST_CASE("EventWriter: a resumed run's file starts with SessionLog START at its first step", "[train-log]") {
  depthmot::testing::TempDir tmp("run_log_purge");
  std::string path;
  {
    EventWriterOptions o;
    o.purge_from_step = 41;
    EventWriter w(tmp.path.string(), o);
    w.add_scalar("loss", 0.5, 41);
    path = w.path();
  }
  const auto records = read_records(path);
  REQUIRE(records.size() == 3);
  // Event{wall_time = 1, step = 2, session_log = 7 {status = 1: START}}, as TensorBoard purges by.
  const auto fields = parse_message(records[1]);
  REQUIRE(fields.size() == 3);
  CHECK((fields[0].number == 1 && fields[0].wire == 1));
  CHECK((fields[1].number == 2 && fields[1].varint == 41));
  CHECK((fields[2].number == 7 && fields[2].wire == 2));
  const auto session_log = parse_message(fields[2].bytes);
  REQUIRE(session_log.size() == 1);
  CHECK((session_log[0].number == 1 && session_log[0].varint == 1));
  CHECK(decode_scalar_event(records[2]).step == 41);
}

TEST_CASE("EventWriter: flush_every keeps records in the buffer until due", "[train-log]") {
  depthmot::testing::TempDir tmp("run_log_flush");
  EventWriter w(tmp.path.string(), {.flush_every = 3});
  w.add_scalar("a", 1, 1, 1);
  w.add_scalar("a", 2, 2, 2);
  CHECK(read_records(w.path()).size() == 1);  // only the file_version record, flushed at creation
  w.add_scalar("a", 3, 3, 3);
  CHECK(read_records(w.path()).size() == 4);
  w.add_scalar("a", 4, 4, 4);
  w.flush();
  CHECK(read_records(w.path()).size() == 5);
}

TEST_CASE("CsvLog: header once, rows flushed, resume appends, header mismatch is an error", "[train-log]") {
  depthmot::testing::TempDir tmp("run_log_csv");
  const std::string path = tmp.file("logs/steps.csv");
  {
    CsvLog log(path, {"step", "loss", "lr"});
    log.row({0, 1.0 / 3.0, 1e-4});
    log.row({1, 0.123456789012, NAN});
    // Flushed per row: readable while the log is still open.
    CHECK(read_bytes(path) == "step,loss,lr\n0,0.333333333,0.0001\n1,0.123456789,nan\n");
    CHECK_THROWS_AS(log.row({1, 2}), std::invalid_argument);
  }
  SECTION("resume appends without a second header") {
    {
      CsvLog log(path, {"step", "loss", "lr"});
      log.row({2, 100000000.5, -2.5e-12});
    }
    CHECK(read_bytes(path) ==
          "step,loss,lr\n0,0.333333333,0.0001\n1,0.123456789,nan\n2,100000000,-2.5e-12\n");
  }
  SECTION("resume cuts a partial line a crash left") {
    std::ofstream(path, std::ios::app) << "2,0.5";
    {
      CsvLog log(path, {"step", "loss", "lr"});
      log.row({2, 0.25, 1});
    }
    CHECK(read_bytes(path) == "step,loss,lr\n0,0.333333333,0.0001\n1,0.123456789,nan\n2,0.25,1\n");
  }
  SECTION("resume at a step cuts the rows logged after it, and a partial line") {
    std::ofstream(path, std::ios::app) << "2,0.5,1\n3,0.";
    {
      CsvLogOptions at_step;
      at_step.keep_until = 1;
      CsvLog log(path, {"step", "loss", "lr"}, at_step);
      log.row({2, 0.75, 1});
    }
    CHECK(read_bytes(path) == "step,loss,lr\n0,0.333333333,0.0001\n1,0.123456789,nan\n2,0.75,1\n");
  }
  SECTION("a different header is a clear error, the file untouched") {
    const std::string before = read_bytes(path);
    try {
      CsvLog log(path, {"step", "loss"});
      FAIL("expected an exception");
    } catch (const std::runtime_error& e) {
      CHECK_THAT(e.what(), Catch::Contains(path) && Catch::Contains("step,loss,lr"));
    }
    CHECK(read_bytes(path) == before);
  }
  SECTION("a header cut before its line end is written again") {
    std::ofstream(path, std::ios::trunc) << "step,loss,lr";
    {
      CsvLog log(path, {"step", "loss", "lr"});
      log.row({0, 1, 2});
    }
    CHECK(read_bytes(path) == "step,loss,lr\n0,1,2\n");
  }
  SECTION("append = false starts over") {
    {
      CsvLogOptions fresh;
      fresh.append = false;
      CsvLog log(path, {"a"}, fresh);
    }
    CHECK(read_bytes(path) == "a\n");
  }
  SECTION("bad column names") {
    CHECK_THROWS_AS(CsvLog(tmp.file("x.csv"), {"a,b"}), std::invalid_argument);
    CHECK_THROWS_AS(CsvLog(tmp.file("y.csv"), {}), std::invalid_argument);
  }
}

TEST_CASE("read_csv_series: a CsvLog read back as series", "[train-log]") {
  depthmot::testing::TempDir tmp("run_log_csv_series");
  const std::string path = tmp.file("steps.csv");
  {
    CsvLog log(path, {"step", "total", "lr"});
    log.row({0, 1.0 / 3.0, 1e-4});
    log.row({5, NAN, 2.5e-5});
    log.row({10, 0.125, 1e-5});
  }
  const auto s = read_csv_series(path, "step", {"lr", "total"});
  REQUIRE(s.size() == 2);
  CHECK(s[0].name == "lr");
  CHECK(s[0].x == std::vector<double>{0, 5, 10});
  CHECK(s[0].y == std::vector<double>{1e-4, 2.5e-5, 1e-5});
  CHECK(s[1].y[0] == Approx(1.0 / 3.0).epsilon(1e-8));
  CHECK(std::isnan(s[1].y[1]));
  CHECK(s[1].y[2] == 0.125);
  CHECK_THROWS_WITH(read_csv_series(path, "step", {"hm"}), Catch::Contains("no column 'hm'"));
  std::ofstream(path, std::ios::app) << "15,oops,1\n";
  CHECK_THROWS_WITH(read_csv_series(path, "step", {"total"}), Catch::Contains(path + ":5: 'oops'"));
  CHECK_THROWS_AS(read_csv_series(tmp.file("missing.csv"), "step", {}), std::runtime_error);
}

TEST_CASE("CsvLog: a failed write throws naming the file", "[train-log]") {
  if (!fs::exists("/dev/full")) return;
  try {
    CsvLog log("/dev/full", {"step"});
    FAIL("expected an exception");
  } catch (const std::runtime_error& e) {
    CHECK_THAT(e.what(), Catch::Contains("/dev/full"));
  }
}

TEST_CASE("trainer_log_columns: the documented order", "[train-log]") {
  const auto c = trainer_log_columns();
  REQUIRE(c.size() == 15);
  CHECK(c.front() == "step");
  CHECK(c[2] == "total");
  CHECK(c.back() == "data_wait_ms");
}

namespace {

/// Pixels of `img` inside `r` within `tol` of the BGR colour.
int count_colour(const cv::Mat& img, const cv::Rect& r, const uint8_t bgr[3], int tol) {
  int n = 0;
  for (int y = r.y; y < r.y + r.height; ++y) {
    for (int x = r.x; x < r.x + r.width; ++x) {
      const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
      if (std::abs(p[0] - bgr[0]) <= tol && std::abs(p[1] - bgr[1]) <= tol && std::abs(p[2] - bgr[2]) <= tol)
        ++n;
    }
  }
  return n;
}

PlotOptions plot_options(int width, int panel_height, int columns, bool log_y, double smoothing,
                         std::string title = "") {
  PlotOptions o;
  o.title = std::move(title);
  o.width = width, o.panel_height = panel_height, o.columns = columns;
  o.log_y = log_y, o.smoothing = smoothing;
  return o;
}

}  // namespace

TEST_CASE("plot_curves: size, panels, curve colours, log axis", "[train-log]") {
  depthmot::testing::TempDir tmp("run_log_plot");
  Series a{"total", {}, {}}, b{"hm", {}, {}}, c{"lr", {}, {}};
  for (int i = 0; i < 200; ++i) {
    a.x.push_back(i), a.y.push_back(5.0 * std::exp(-i / 50.0) + 0.3 * std::sin(i * 1.7));
    b.x.push_back(i), b.y.push_back(i % 2 ? 2.0 : 1.0);
    c.x.push_back(i), c.y.push_back(1e-3 * std::pow(0.98, i));
  }
  b.y[17] = NAN;  // skipped, not drawn

  const std::string path = tmp.file("plots/curves.png");
  plot_curves(path, {a, b}, plot_options(800, 240, 2, false, 0.9, "losses"));
  const cv::Mat img = cv::imread(path, cv::IMREAD_COLOR);
  REQUIRE(!img.empty());
  CHECK(img.cols == 800);
  CHECK(img.rows == 30 + 240);
  cv::Scalar mean, stddev;
  cv::meanStdDev(img, mean, stddev);
  CHECK(stddev[0] > 10);  // not blank

  uint8_t first[3], second[3];
  curve_color(0, first);
  curve_color(1, second);
  // Each series' smoothed line in its own panel, and not in the other's.
  const cv::Rect left(62, 30 + 22, 400 - 62 - 12, 240 - 22 - 24),
      right(400 + 62, 30 + 22, 400 - 62 - 12, 240 - 22 - 24);
  CHECK(count_colour(img, left, first, 8) > 150);
  CHECK(count_colour(img, right, second, 8) > 150);
  CHECK(count_colour(img, left, second, 8) == 0);
  CHECK(count_colour(img, right, first, 8) == 0);

  SECTION("shared panel, log scale, one row per two panels") {
    a.panel = b.panel = 0;
    plot_curves(path, {a, b, c}, plot_options(600, 200, 1, true, 0.9));
    const cv::Mat two = cv::imread(path, cv::IMREAD_COLOR);
    REQUIRE(!two.empty());
    CHECK(two.cols == 600);
    CHECK(two.rows == 2 * 200);
    const cv::Rect top(62, 22, 600 - 74, 200 - 46), bottom(62, 200 + 22, 600 - 74, 200 - 46);
    CHECK(count_colour(two, top, first, 8) > 100);
    CHECK(count_colour(two, top, second, 8) > 100);
    uint8_t third[3];
    curve_color(2, third);
    CHECK(count_colour(two, bottom, third, 8) > 100);  // lr, the third series, alone in its panel
    CHECK(count_colour(two, bottom, first, 8) == 0);
  }
  SECTION("no smoothing, empty and degenerate series") {
    plot_curves(path,
                {Series{"empty", {}, {}}, Series{"one", {3}, {7}}, Series{"flat", {0, 1, 2}, {2, 2, 2}}},
                plot_options(1200, 280, 2, false, 0));
    const cv::Mat m = cv::imread(path, cv::IMREAD_COLOR);
    REQUIRE(!m.empty());
    CHECK(m.rows == 2 * 280);
  }
  SECTION("bad input") {
    CHECK_THROWS_AS(plot_curves(path, {Series{"x", {1, 2}, {1}}}), std::invalid_argument);
    CHECK_THROWS_AS(plot_curves(path, {a}, plot_options(1200, 280, 2, false, 1)), std::invalid_argument);
  }
}
