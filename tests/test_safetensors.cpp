#include <sys/resource.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

#include "core/core.h"
#include "core/io/json.h"
#include "core/io/safetensors.h"
#include "fixtures.h"

using namespace depthmot::core;
using Catch::Matchers::EndsWith;
using Catch::Matchers::StartsWith;
using depthmot::core::io::load_safetensors;
using depthmot::core::io::save_safetensors;
using depthmot::testing::fixture_tensor;
using depthmot::testing::load_fixture;
using depthmot::testing::require_close;
namespace fs = std::filesystem;

namespace {

// A fresh directory under the system temp dir, removed with everything in it at scope exit.
struct TempDir {
  fs::path path;
  TempDir() {
    std::string pattern = (fs::temp_directory_path() / "depthmot_safetensors_XXXXXX").string();
    REQUIRE(::mkdtemp(pattern.data()) != nullptr);
    path = pattern;
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  std::string file(const std::string& name) const { return (path / name).string(); }
  std::vector<std::string> listing() const {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(path)) names.push_back(e.path().filename().string());
    std::sort(names.begin(), names.end());
    return names;
  }
};

// The elements of t in row-major order, as raw bytes (exact comparison, NaN payloads included).
std::vector<unsigned char> bytes_of(const Tensor& t) {
  Tensor c = t.detach().contiguous();
  const auto* p = static_cast<const unsigned char*>(c.raw_data());
  return std::vector<unsigned char>(p, p + c.numel() * int64_t(dtype_size(c.dtype())));
}

void require_same(const Tensor& actual, const Tensor& expected) {
  REQUIRE(actual.dtype() == expected.dtype());
  REQUIRE(actual.sizes() == expected.sizes());
  REQUIRE(actual.is_contiguous());
  REQUIRE(bytes_of(actual) == bytes_of(expected));
}

// Writes a safetensors file by hand: the length field (header.size() unless overridden), header, data.
void write_raw(const std::string& path, const std::string& header, const std::string& data = "",
               int64_t length_field = -1) {
  std::ofstream f(path, std::ios::binary);
  uint64_t n = length_field < 0 ? header.size() : uint64_t(length_field);
  f.write(reinterpret_cast<const char*>(&n), 8);
  f << header << data;
  REQUIRE(f.good());
}

std::string load_error(const std::string& path, const std::string& message) {
  return "[load_safetensors] '" + path + "': " + message;
}

// A one-tensor header {"a": {...}} with the given entry fields.
std::string entry(const std::string& fields) {
  return "{\"a\":{" + fields + "}}";
}

// Lowers the soft file-size limit for its lifetime; writes past it fail with EFBIG instead of raising
// SIGXFSZ, which is ignored meanwhile.
struct FileSizeLimit {
  rlimit saved{};
  void (*saved_handler)(int) = nullptr;
  explicit FileSizeLimit(rlim_t bytes) {
    REQUIRE(::getrlimit(RLIMIT_FSIZE, &saved) == 0);
    saved_handler = std::signal(SIGXFSZ, SIG_IGN);
    rlimit lowered = saved;
    lowered.rlim_cur = bytes;
    REQUIRE(::setrlimit(RLIMIT_FSIZE, &lowered) == 0);
  }
  ~FileSizeLimit() {
    ::setrlimit(RLIMIT_FSIZE, &saved);
    std::signal(SIGXFSZ, saved_handler);
  }
};

}  // namespace

TEST_CASE("safetensors: round trip of every dtype, 0-dim and empty tensors", "[safetensors]") {
  TempDir dir;
  const std::string path = dir.file("all.safetensors");
  Generator gen(3);
  std::map<std::string, Tensor> tensors = {
      {"f32", randn({3, 5}, DType::Float32, &gen)},
      {"f64", randn({2, 3, 4}, DType::Float64, &gen)},
      {"i64",
       randint(std::numeric_limits<int64_t>::min() / 2, std::numeric_limits<int64_t>::max() / 2, {7}, &gen)},
      {"bool", gt(randn({4, 3}, DType::Float32, &gen), scalar_tensor(0.0))},
      {"f32_scalar", scalar_tensor(-1.25, DType::Float32)},
      {"f64_scalar", scalar_tensor(1.0 / 3.0, DType::Float64)},
      {"i64_scalar", scalar_tensor(-7, DType::Int64)},
      {"bool_scalar", scalar_tensor(1, DType::Bool)},
      {"empty_f32", empty({0, 3}, DType::Float32)},
      {"empty_f64", empty({2, 0, 4}, DType::Float64)},
      {"empty_i64", empty({0}, DType::Int64)},
      {"empty_bool", empty({3, 0}, DType::Bool)},
      {"", full({2}, 5.0, DType::Float64)},  // the empty name is a valid key
  };
  save_safetensors(path, tensors);
  std::map<std::string, std::string> metadata = {{"stale", "entry"}};
  auto loaded = load_safetensors(path, &metadata);
  REQUIRE(metadata.empty());
  REQUIRE(loaded.size() == tensors.size());
  for (const auto& [name, t] : tensors) {
    INFO("tensor '" << name << "'");
    REQUIRE(loaded.count(name) == 1);
    require_same(loaded.at(name), t);
    REQUIRE_FALSE(loaded.at(name).requires_grad());
  }
  // An empty map is a valid file too.
  save_safetensors(path, {});
  REQUIRE(load_safetensors(path).empty());
}

TEST_CASE("safetensors: metadata round trip", "[safetensors]") {
  TempDir dir;
  const std::string path = dir.file("meta.safetensors");
  const std::map<std::string, std::string> metadata = {
      {"format", "pt"},
      {"quotes \"and\" \\backslashes\\", "tab\tnewline\ncontrol\x01"},
      {"unicode", "é 😀 ünï"},
      {"empty", ""},
  };
  save_safetensors(path, {{"w", ones({2, 2})}}, metadata);
  std::map<std::string, std::string> read;
  auto loaded = load_safetensors(path, &read);
  REQUIRE(read == metadata);
  require_same(loaded.at("w"), ones({2, 2}));
  REQUIRE(load_safetensors(path).size() == 1);  // metadata may be ignored

  save_safetensors(path, {}, {{"only", "metadata"}});
  REQUIRE(load_safetensors(path, &read).empty());
  REQUIRE(read == std::map<std::string, std::string>{{"only", "metadata"}});
}

TEST_CASE("safetensors: views and non-contiguous tensors are written contiguous", "[safetensors]") {
  TempDir dir;
  const std::string path = dir.file("views.safetensors");
  Generator gen(5);
  Tensor base = randn({4, 6}, DType::Float64, &gen);
  Tensor leaf = randn({3, 4}, DType::Float32, &gen).set_requires_grad();
  Tensor ints = randint(-100, 100, {5, 4}, &gen);
  std::map<std::string, Tensor> tensors = {
      {"transposed", base.t()},
      {"stepped", base.slice(1, 1, 6, 2)},
      {"narrowed", base.narrow(0, 1, 2)},  // non-zero storage offset
      {"expanded", from_vector<float>({1, 2, 3}).unsqueeze(0).expand({4, 3})},
      {"selected", ints.select(1, 2)},
      {"permuted_bool", gt(base, scalar_tensor(0.0, DType::Float64)).view({2, 2, 6}).permute({2, 0, 1})},
      {"with_graph", (leaf * 2.0).t()},  // requires grad, has a grad_fn
  };
  for (const auto& [name, t] : tensors)
    if (name != "narrowed") REQUIRE_FALSE(t.is_contiguous());
  save_safetensors(path, tensors);
  auto loaded = load_safetensors(path);
  int64_t data_bytes = 0;
  for (const auto& [name, t] : tensors) {
    INFO("tensor '" << name << "'");
    require_same(loaded.at(name), t.detach().contiguous());
    data_bytes += t.numel() * int64_t(dtype_size(t.dtype()));
  }
  // Exactly the elements are stored (an expanded view is not written as its whole storage, a slice not as
  // its base): the file is the length field, the header and the data.
  std::ifstream f(path, std::ios::binary);
  uint64_t header_len = 0;
  f.read(reinterpret_cast<char*>(&header_len), 8);
  REQUIRE(int64_t(fs::file_size(path)) == 8 + int64_t(header_len) + data_bytes);
  REQUIRE(header_len % 8 == 0);
}

TEST_CASE("safetensors: reads the file written by PyTorch with exact values", "[safetensors]") {
  // tools/fixtures/safetensors_sample.py documents the formula behind every tensor.
  std::map<std::string, std::string> metadata;
  auto fx = load_safetensors(DEPTHMOT_FIXTURE_DIR "/safetensors_sample.safetensors", &metadata);
  REQUIRE(fx.size() == 12);
  REQUIRE(metadata ==
          std::map<std::string, std::string>{{"format", "pt"},
                                             {"generator", "tools/fixtures/safetensors_sample.py"},
                                             {"unicode", "é😀\n\t"}});

  Tensor f32 = fx.at("f32");
  REQUIRE(f32.dtype() == DType::Float32);
  REQUIRE(f32.sizes() == Shape{3, 4});
  auto v32 = f32.to_vector<float>();
  for (int i = 0; i < 12; ++i) REQUIRE(v32[i] == float((i - 5) / 7.0));

  Tensor f32_t = fx.at("f32_t");
  REQUIRE(f32_t.sizes() == Shape{3, 2});
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 2; ++c) REQUIRE(float(f32_t.at({r, c})) == float((2 * (c * 3 + r) - 5) / 3.0));

  Tensor f64 = fx.at("f64");
  REQUIRE(f64.dtype() == DType::Float64);
  REQUIRE(f64.sizes() == Shape{2, 3, 2});
  auto v64 = f64.to_vector<double>();
  for (int i = 0; i < 12; ++i) REQUIRE(v64[i] == (i - 6.0) / (i + 7.0));

  Tensor scalar = fx.at("scalar");
  REQUIRE(scalar.dim() == 0);
  REQUIRE(scalar.dtype() == DType::Float64);
  REQUIRE(scalar.item() == 1.0 / 3.0);

  Tensor i64 = fx.at("i64");
  REQUIRE(i64.dtype() == DType::Int64);
  auto vi64 = i64.to_vector<int64_t>();
  REQUIRE(vi64.size() == 5);
  for (int64_t i = 0; i < 5; ++i) REQUIRE(vi64[i] == (i - 2) * ((int64_t(1) << 61) + 1));

  Tensor i32 = fx.at("i32");  // widened
  REQUIRE(i32.dtype() == DType::Int64);
  REQUIRE(i32.to_vector<int64_t>() == std::vector<int64_t>{std::numeric_limits<int32_t>::min(), -1, 7,
                                                           std::numeric_limits<int32_t>::max()});

  Tensor b = fx.at("bool");
  REQUIRE(b.dtype() == DType::Bool);
  REQUIRE(b.sizes() == Shape{2, 3});
  auto vb = b.to_vector<int64_t>();
  for (int i = 0; i < 6; ++i) REQUIRE(vb[i] == (i % 3 == 0));

  Tensor f16 = fx.at("f16");  // widened
  REQUIRE(f16.dtype() == DType::Float32);
  auto vh = f16.to_vector<float>();
  REQUIRE(vh.size() == 12);
  for (int i = 0; i < 6; ++i) REQUIRE(vh[i] == (i - 3) / 2.0f);
  REQUIRE(vh[6] == std::numeric_limits<float>::infinity());
  REQUIRE(vh[7] == -std::numeric_limits<float>::infinity());
  REQUIRE(std::isnan(vh[8]));
  REQUIRE(vh[9] == std::ldexp(1.0f, -24));  // the smallest subnormal half
  REQUIRE(vh[10] == 65504.0f);              // the largest half
  REQUIRE(vh[11] == 0.0f);
  REQUIRE(std::signbit(vh[11]));

  Tensor bf16 = fx.at("bf16");  // widened
  REQUIRE(bf16.dtype() == DType::Float32);
  auto vbf = bf16.to_vector<float>();
  REQUIRE(vbf.size() == 6);
  for (int i = 0; i < 4; ++i) REQUIRE(vbf[i] == (i - 2) / 4.0f);
  REQUIRE(vbf[4] == std::ldexp(1.0f, 100));
  REQUIRE(vbf[5] == -std::ldexp(1.0f, -100));

  REQUIRE(fx.at("empty").sizes() == Shape{0, 3});
  REQUIRE(fx.at("empty").dtype() == DType::Float32);
  REQUIRE(fx.at("empty_i").sizes() == Shape{2, 0});
  REQUIRE(fx.at("empty_i").dtype() == DType::Int64);
  REQUIRE(fx.at("layer.0/ünï\"quoted\"").to_vector<float>() == std::vector<float>{42.0f});

  // What we write, PyTorch-side readers read; and we read back what we wrote from it.
  TempDir dir;
  save_safetensors(dir.file("again.safetensors"), fx, metadata);
  std::map<std::string, std::string> metadata2;
  auto again = load_safetensors(dir.file("again.safetensors"), &metadata2);
  REQUIRE(metadata2 == metadata);
  for (const auto& [name, t] : fx) require_same(again.at(name), t);
}

TEST_CASE("safetensors: corrupt files are refused with errors naming the file", "[safetensors][errors]") {
  TempDir dir;
  const std::string p = dir.file("bad.safetensors");
  const std::string f32_entry = "\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0,8]";

  REQUIRE_THROWS_WITH(
      load_safetensors(dir.file("missing.safetensors")),
      "[load_safetensors] cannot open '" + dir.file("missing.safetensors") + "': No such file or directory");
  REQUIRE_THROWS_WITH(load_safetensors(dir.path.string()),
                      load_error(dir.path.string(), "not a regular file"));

  {
    std::ofstream f(p, std::ios::binary);
    f << "12345";
  }
  REQUIRE_THROWS_WITH(load_safetensors(p),
                      load_error(p, "truncated file: 5 bytes, expected at least the 8-byte header length"));

  write_raw(p, "{}", "", 1000);
  REQUIRE_THROWS_WITH(load_safetensors(p), load_error(p,
                                                      "header length 1000 runs past the end of the file "
                                                      "(2 bytes follow the length field)"));

  SECTION("malformed JSON, with the byte position in the header") {
    auto json_error = [&](const std::string& header, size_t pos, const std::string& what) {
      INFO("header: " << header);
      write_raw(p, header);
      REQUIRE_THROWS_WITH(load_safetensors(p), load_error(p, "malformed JSON header at byte " +
                                                                 std::to_string(pos) + ": " + what));
    };
    json_error("", 0, "unexpected end of the text");
    json_error("{\"a\" 1}", 5, "expected ':' after an object key");
    json_error("{\"a\":{" + f32_entry + "},}", 54, "expected a string key");
    json_error("{\"a\":{" + f32_entry + "}", 53, "unexpected end of the text inside an object");
    json_error("{\"a\":\"unterminated", 18, "unterminated string");
    json_error("{} x", 3, "unexpected character after the top-level value");
    json_error("{\"a\\q\":1}", 3, "invalid escape");
    json_error("{\"a\":tru}", 5, "expected a value");
    json_error("{\"a\":01}", 6, "expected ',' or '}' in an object");
    json_error("{\"a\":[1 2]}", 8, "expected ',' or ']' in an array");
    json_error("{\"a\":-}", 6, "expected a digit");
    json_error("{\"a\":1.}", 7, "expected a digit after the decimal point");
    json_error("{\"a\":\"\\ud800\"}", 6, "unpaired high surrogate in a \\u escape");
    json_error("{\"a\":\"\\u12g4\"}", 8, "invalid hex digit in a \\u escape");
    json_error("{\"a\":\"x\ny\"}", 7, "unescaped control character in a string");
    json_error("{\"a\":\"\xff\"}", 6, "invalid UTF-8 in a string");
    json_error(std::string(100, '['), 65, "nesting deeper than 64 levels");
    json_error("{\"a\":{" + f32_entry + "},\"a\":{" + f32_entry + "}}", 54, "duplicate key \"a\"");
  }

  SECTION("header contents") {
    auto header_error = [&](const std::string& header, const std::string& data, const std::string& what) {
      INFO("header: " << header);
      write_raw(p, header, data);
      REQUIRE_THROWS_WITH(load_safetensors(p), load_error(p, what));
    };
    const std::string eight(8, '\0');
    header_error("[1]", "", "the header must be a JSON object");
    header_error("{\"a\":[1]}", "",
                 "the entry of tensor 'a' must be an object with dtype, shape and data_offsets");
    header_error(entry("\"dtype\":\"F32\",\"shape\":[2]"), eight,
                 "the entry of tensor 'a' lacks \"data_offsets\"");
    header_error(entry(f32_entry + ",\"strides\":[1]"), eight,
                 "the entry of tensor 'a' has an unexpected field \"strides\"");
    header_error(
        entry("\"dtype\":\"Q4\",\"shape\":[2],\"data_offsets\":[0,8]"), eight,
        "tensor 'a' has an unknown or unsupported dtype \"Q4\" (readable: F32, F64, I64, BOOL, F16, BF16, "
        "I32)");
    header_error(
        entry("\"dtype\":\"U8\",\"shape\":[8],\"data_offsets\":[0,8]"), eight,
        "tensor 'a' has an unknown or unsupported dtype \"U8\" (readable: F32, F64, I64, BOOL, F16, BF16, "
        "I32)");
    header_error(entry("\"dtype\":4,\"shape\":[2],\"data_offsets\":[0,8]"), eight,
                 "the dtype of tensor 'a' must be a string");
    header_error(entry("\"dtype\":\"F32\",\"shape\":2,\"data_offsets\":[0,8]"), eight,
                 "the shape of tensor 'a' must be an array");
    for (const char* bad : {"-1", "1.5", "2e0", "9223372036854775808", "\"2\""})
      header_error(entry("\"dtype\":\"F32\",\"shape\":[" + std::string(bad) + "],\"data_offsets\":[0,8]"),
                   eight, "the shape of tensor 'a' must hold non-negative integers below 2^63");
    header_error(entry("\"dtype\":\"F32\",\"shape\":[4294967296,4294967296],\"data_offsets\":[0,8]"), eight,
                 "the shape of tensor 'a' has more than 2^63 elements");
    header_error(entry("\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0]"), eight,
                 "the data_offsets of tensor 'a' must be an array [begin, end]");
    header_error(entry("\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0,-8]"), eight,
                 "the data_offsets of tensor 'a' must hold non-negative integers below 2^63");
    header_error(entry("\"dtype\":\"F32\",\"shape\":[0],\"data_offsets\":[8,0]"), eight,
                 "the data_offsets [8, 0] of tensor 'a' are reversed");
    header_error(
        entry("\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0,4]"), eight,
        "tensor 'a' of dtype F32 and shape [2] needs 2 x 4 bytes, but its data_offsets [0, 4] span 4");
    header_error(
        entry("\"dtype\":\"F64\",\"shape\":[2,1],\"data_offsets\":[0,8]"), eight,
        "tensor 'a' of dtype F64 and shape [2, 1] needs 2 x 8 bytes, but its data_offsets [0, 8] span 8");
    header_error(entry(f32_entry), std::string(4, '\0'),
                 "the data_offsets [0, 8] of tensor 'a' run past the 4-byte data section");
    header_error(
        "{\"a\":{" + f32_entry + "},\"b\":{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[4,12]}}",
        std::string(12, '\0'), "the data_offsets [4, 12] of tensor 'b' overlap those of tensor 'a' [0, 8]");
    header_error(
        "{\"b\":{\"dtype\":\"I64\",\"shape\":[3],\"data_offsets\":[0,24]},\"a\":{\"dtype\":\"F32\","
        "\"shape\":[1],\"data_offsets\":[8,12]}}",
        std::string(24, '\0'), "the data_offsets [8, 12] of tensor 'a' overlap those of tensor 'b' [0, 24]");
    header_error("{\"__metadata__\":[]}", "", "__metadata__ must be an object of strings");
    header_error("{\"__metadata__\":{\"k\":1}}", "",
                 "__metadata__ must be an object of strings, but \"k\" is not a string");
    header_error(entry("\"dtype\":\"BOOL\",\"shape\":[3],\"data_offsets\":[0,3]"), std::string("\1\2\0", 3),
                 "BOOL tensor 'a' holds the byte 2 at element 1 (expected 0 or 1)");
  }

  SECTION("what the checks allow") {
    // Empty tensors anywhere, gaps between tensors, padding spaces after the JSON, escapes in names.
    write_raw(
        p,
        "{\"e\":{\"dtype\":\"F32\",\"shape\":[0],\"data_offsets\":[4,4]},\"a\\u0062\":{\"dtype\":\"F32\","
        "\"shape\":[1],\"data_offsets\":[4,8]},\"z\":{\"dtype\":\"I64\",\"shape\":[],\"data_offsets\":[8,"
        "16]}}   ",
        std::string(8, '\0') + std::string("\x05\0\0\0\0\0\0\0", 8));
    auto loaded = load_safetensors(p);
    REQUIRE(loaded.size() == 3);
    REQUIRE(loaded.at("ab").item() == 0.0);
    REQUIRE(loaded.at("z").item() == 5.0);
    REQUIRE(loaded.at("e").numel() == 0);
  }
}

TEST_CASE("safetensors: failed saves leave the old file intact", "[safetensors][errors]") {
  TempDir dir;
  const std::string path = dir.file("model.safetensors");
  const std::map<std::string, Tensor> old = {{"w", from_vector<double>({1, 2, 3})}};
  save_safetensors(path, old, {{"version", "old"}});
  auto require_old_file = [&] {
    std::map<std::string, std::string> metadata;
    auto loaded = load_safetensors(path, &metadata);
    REQUIRE(metadata.at("version") == "old");
    REQUIRE(loaded.size() == 1);
    require_same(loaded.at("w"), old.at("w"));
    REQUIRE(dir.listing() == std::vector<std::string>{"model.safetensors"});  // no temporary left behind
  };

  REQUIRE_THROWS_WITH(
      save_safetensors(path, {{"w", ones({2})}, {"u", Tensor()}}),
      "[save_safetensors] expected defined tensors, got an undefined tensor 'u' for '" + path + "'");
  require_old_file();
  REQUIRE_THROWS_WITH(
      save_safetensors(path, {{"__metadata__", ones({2})}}),
      "[save_safetensors] expected tensor names other than the reserved \"__metadata__\", got it "
      "for '" +
          path + "'");
  require_old_file();
  REQUIRE_THROWS_WITH(
      save_safetensors(path, {{"bad\xff", ones({2})}}),
      "[save_safetensors] expected UTF-8 tensor names, got an invalid one for '" + path + "'");
  require_old_file();

  SECTION("a write that fails halfway (the file size limit is reached)") {
    Tensor big = zeros({64 * 1024}, DType::Float32);  // 256 KiB, over the 64 KiB limit below
    {
      FileSizeLimit limit(64 * 1024);
      REQUIRE_THROWS_WITH(save_safetensors(path, {{"w", big}}, {{"version", "new"}}),
                          "[save_safetensors] " + path + ": cannot write file (File too large)");
    }
    require_old_file();
    save_safetensors(path, {{"w", big}}, {{"version", "new"}});  // works again without the limit
    std::map<std::string, std::string> metadata;
    require_same(load_safetensors(path, &metadata).at("w"), big);
    REQUIRE(metadata.at("version") == "new");
    REQUIRE(dir.listing() == std::vector<std::string>{"model.safetensors"});
  }

  SECTION("the directory disappears") {
    const fs::path sub = dir.path / "run";
    fs::create_directory(sub);
    const std::string inner = (sub / "last.safetensors").string();
    save_safetensors(inner, old);
    fs::remove_all(sub);
    REQUIRE_THROWS_WITH(
        save_safetensors(inner, old),
        "[save_safetensors] " + inner + ": cannot create temporary file (No such file or directory)");
    REQUIRE_FALSE(fs::exists(sub));
    require_old_file();
  }
}

TEST_CASE("fixtures: load_fixture, fixture_tensor and require_close", "[safetensors]") {
  auto fx = load_fixture("safetensors_sample");
  REQUIRE(fx.size() == 12);
  REQUIRE(fixture_tensor(fx, "f64").sizes() == Shape{2, 3, 2});
  require_close(fixture_tensor(fx, "f32"), fixture_tensor(fx, "f32").to(DType::Float64), 0.0, 0.0);

  const std::string missing = std::string(DEPTHMOT_FIXTURE_DIR) + "/no_such_fixture.safetensors";
  REQUIRE_THROWS_WITH(
      load_fixture("no_such_fixture"),
      "[load_fixture] missing fixture file '" + missing +
          "' (generate it with /usr/bin/python3 tools/fixtures/<script>.py from the repo root)");

  const depthmot::testing::Fixture cases = {
      {"c0.input", ones({1})}, {"c0.out", ones({1})}, {"c1.input", ones({1})}, {"zz", ones({1})}};
  // Same case first; otherwise the keys closest by edit distance (ties by name).
  REQUIRE_THROWS_WITH(
      fixture_tensor(cases, "c0.grad_input"),
      "[fixture_tensor] no key 'c0.grad_input' in the fixture; nearby keys: c0.input, c0.out");
  REQUIRE_THROWS_WITH(
      fixture_tensor(cases, "c2.out"),
      "[fixture_tensor] no key 'c2.out' in the fixture; nearby keys: c0.out, c0.input, c1.input, zz");
  REQUIRE_THROWS_WITH(fixture_tensor({}, "c0.out"),
                      "[fixture_tensor] no key 'c0.out' in the fixture, which is empty");
  REQUIRE_THROWS_AS(fixture_tensor(cases, "x"), std::out_of_range);

  // Elementwise |a - e| <= atol + rtol |e|, across dtypes and layouts.
  Tensor e = from_vector<double>({1.0, -200.0, 0.0, 1e-9}, {2, 2});
  Tensor a = from_vector<float>({1.0f + 4e-7f, -200.0001f, 5e-9f, 0.0f}, {2, 2}).t().contiguous().t();
  require_close(a.t().contiguous(), e.t(), 1e-6, 1e-8);
  Tensor inf = from_vector<double>({INFINITY, -INFINITY});
  require_close(inf, inf, 0.0, 0.0);
}

TEST_CASE("parse_json keeps values, member order and offsets, json_line_column counts from 1",
          "[safetensors]") {
  using depthmot::core::io::JsonValue;
  const std::string text = "{\"b\": [1, -2.5e3, true, null],\n \"a\": \"x\\u00e9\\ud83d\\ude00\"}";
  const JsonValue v = depthmot::core::io::parse_json(text);
  REQUIRE(v.kind == JsonValue::Kind::Object);
  REQUIRE(v.members.size() == 2);
  CHECK(v.members[0].first == "b");  // file order, not sorted
  const JsonValue& b = v.members[0].second;
  REQUIRE(b.items.size() == 4);
  CHECK(b.items[1].text == "-2.5e3");
  CHECK(b.items[2].boolean);
  CHECK(b.items[3].kind == JsonValue::Kind::Null);
  CHECK(v.members[1].second.text == "x\xc3\xa9\xf0\x9f\x98\x80");
  CHECK(v.members[1].second.offset == text.find("\"x"));
  CHECK(depthmot::core::io::json_line_column(text, v.members[1].second.offset) ==
        std::pair<size_t, size_t>{2, 7});
  CHECK(std::string(depthmot::core::io::json_kind_name(b.kind)) == "an array");
  CHECK_THROWS_AS(depthmot::core::io::parse_json("{\"a\": 1, \"a\": 2}"), depthmot::core::io::JsonError);
}
