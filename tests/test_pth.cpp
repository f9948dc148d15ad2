#include <stdlib.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "core/core.h"
#include "core/io/pth.h"
#include "core/io/pickle.h"
#include "core/io/safetensors.h"
#include "fixtures.h"

// Fixtures: tools/fixtures/checkpoints.py (torch 1.13's torch.save in both formats, expected values in
// ckpt_expected.safetensors). The error cases are built here from the good files.

using namespace depthmot::core;
using Catch::Matchers::Contains;
using depthmot::core::io::CheckpointInfo;
using depthmot::core::io::load_checkpoint;
using depthmot::core::io::load_pytorch_checkpoint;
using depthmot::core::io::load_safetensors;
using depthmot::testing::load_fixture;
namespace fs = std::filesystem;

namespace {

using Bytes = std::vector<uint8_t>;

std::string fixture(const std::string& name) {
  return std::string(DEPTHMOT_FIXTURE_DIR) + "/" + name;
}

Bytes read_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  REQUIRE(f.good());
  return Bytes(std::istreambuf_iterator<char>(f), {});
}

struct TempDir {
  fs::path path;
  TempDir() {
    std::string pattern = (fs::temp_directory_path() / "depthmot_pth_XXXXXX").string();
    REQUIRE(::mkdtemp(pattern.data()) != nullptr);
    path = pattern;
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  std::string write(const std::string& name, const Bytes& bytes) const {
    std::string p = (path / name).string();
    std::error_code ec;
    fs::remove(p, ec);  // a fresh file: truncating one makes ext4 flush it on close, which is slow
    std::ofstream f(p, std::ios::binary | std::ios::trunc);
    f.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
    REQUIRE(f.good());
    return p;
  }
};

void require_same(const Tensor& actual, const Tensor& expected) {
  REQUIRE(actual.dtype() == expected.dtype());
  REQUIRE(actual.sizes() == expected.sizes());
  REQUIRE(actual.is_contiguous());
  REQUIRE_FALSE(actual.requires_grad());
  Tensor e = expected.contiguous();
  const size_t n = size_t(actual.numel()) * dtype_size(actual.dtype());
  REQUIRE(std::memcmp(actual.raw_data(), e.raw_data(), n) == 0);
}

// The loaded tensors must be exactly the `<prefix>.*` entries of ckpt_expected.safetensors.
void require_expected(const std::map<std::string, Tensor>& loaded, const std::string& prefix) {
  std::map<std::string, Tensor> expected;
  for (const auto& [k, v] : load_fixture("ckpt_expected"))
    if (k.rfind(prefix + ".", 0) == 0) expected.emplace(k.substr(prefix.size() + 1), v);
  REQUIRE(!expected.empty());
  std::vector<std::string> got, want;
  for (const auto& kv : loaded) got.push_back(kv.first);
  for (const auto& kv : expected) want.push_back(kv.first);
  REQUIRE(got == want);
  for (const auto& [k, v] : expected) {
    INFO("tensor " << k);
    require_same(loaded.at(k), v);
  }
}

// Loading must throw std::runtime_error naming the file and containing every one of `parts`.
void require_load_error(const std::string& path, const std::vector<std::string>& parts) {
  INFO("loading " << path);
  try {
    load_pytorch_checkpoint(path);
  } catch (const std::runtime_error& e) {
    const std::string message = e.what();
    CHECK_THAT(message, Contains("[load_pytorch_checkpoint] '" + path + "'"));
    for (const auto& p : parts) CHECK_THAT(message, Contains(p));
    return;
  }
  FAIL("no error");
}

uint32_t crc32(const uint8_t* p, size_t n) {
  uint32_t c = 0xFFFFFFFFu;
  for (size_t i = 0; i < n; ++i) {
    c ^= p[i];
    for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
  }
  return c ^ 0xFFFFFFFFu;
}

uint64_t get_le(const Bytes& b, size_t at, int n) {
  uint64_t v = 0;
  for (int k = n - 1; k >= 0; --k) v = (v << 8) | b[at + size_t(k)];
  return v;
}

void put_le(Bytes& b, size_t at, uint64_t v, int n) {
  for (int k = 0; k < n; ++k) b[at + size_t(k)] = uint8_t(v >> (8 * k));
}

// Where a (non-zip64) test archive keeps the entry whose name ends with `suffix`.
struct ZipSpot {
  size_t eocd = 0, central = 0, local = 0, data = 0, size = 0;
};

ZipSpot find_entry(const Bytes& b, const std::string& suffix) {
  ZipSpot s;
  s.eocd = b.size() - 22;
  while (get_le(b, s.eocd, 4) != 0x06054B50) --s.eocd;
  size_t pos = get_le(b, s.eocd + 16, 4);
  for (uint64_t i = 0, count = get_le(b, s.eocd + 10, 2); i < count; ++i) {
    size_t name_len = get_le(b, pos + 28, 2);
    std::string name(b.begin() + std::ptrdiff_t(pos + 46), b.begin() + std::ptrdiff_t(pos + 46 + name_len));
    if (name.size() >= suffix.size() &&
        name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0) {
      s.central = pos;
      s.local = get_le(b, pos + 42, 4);
      s.data = s.local + 30 + get_le(b, s.local + 26, 2) + get_le(b, s.local + 28, 2);
      s.size = get_le(b, pos + 24, 4);
      return s;
    }
    pos += 46 + name_len + get_le(b, pos + 30, 2) + get_le(b, pos + 32, 2);
  }
  FAIL("no zip entry ending with " << suffix);
  return s;
}

// Rewrites the CRC-32 and sizes of an entry after its bytes were edited (or it was shortened to `size`).
void reseal(Bytes& b, const ZipSpot& s, size_t size) {
  uint32_t crc = crc32(b.data() + s.data, size);
  put_le(b, s.central + 16, crc, 4);
  put_le(b, s.local + 14, crc, 4);
  for (size_t at : {s.central + 20, s.central + 24, s.local + 18, s.local + 22}) put_le(b, at, size, 4);
}

// The only offset where `pattern` occurs in [begin, end) of b.
size_t find_once(const Bytes& b, const std::string& text, size_t begin = 0, size_t end = SIZE_MAX) {
  const Bytes pattern(text.begin(), text.end());
  end = std::min(end, b.size());
  auto first = b.begin() + std::ptrdiff_t(begin), last = b.begin() + std::ptrdiff_t(end);
  auto it = std::search(first, last, pattern.begin(), pattern.end());
  REQUIRE(it != last);
  REQUIRE(std::search(it + 1, last, pattern.begin(), pattern.end()) == last);
  return size_t(it - b.begin());
}

const char* const kFormats[] = {"zip", "legacy"};

}  // namespace

TEST_CASE("load_pytorch_checkpoint reads a bare Sequential state_dict in both formats", "[io][pth]") {
  for (const char* format : kFormats) {
    INFO("format " << format);
    CheckpointInfo info;
    info.skipped = {"stale"};
    auto sd = load_pytorch_checkpoint(fixture(std::string("ckpt_seq_") + format + ".pth"), &info);
    CHECK(info.format == format);
    CHECK(info.container.empty());
    CHECK_FALSE(info.had_module_prefix);
    CHECK(info.skipped.empty());  // OrderedDict._metadata is an attribute, not an entry
    require_expected(sd, "seq");
    const Tensor& tracked = sd.at("1.num_batches_tracked");
    CHECK(tracked.dim() == 0);
    CHECK(tracked.dtype() == DType::Int64);
    CHECK(tracked.item() == 1.0);
    CHECK(sd.at("0.weight").sizes() == Shape{3, 2, 3, 3});
  }
}

TEST_CASE("load_pytorch_checkpoint unwraps FairMOT's {epoch, state_dict, optimizer} and strips 'module.'",
          "[io][pth]") {
  for (const char* format : kFormats) {
    INFO("format " << format);
    CheckpointInfo info;
    auto sd = load_pytorch_checkpoint(fixture(std::string("ckpt_fairmot_") + format + ".pth"), &info);
    CHECK(info.format == format);
    CHECK(info.container == "state_dict");
    CHECK(info.had_module_prefix);
    CHECK(info.skipped == std::vector<std::string>{"epoch (int)", "optimizer (dict)"});
    require_expected(sd, "fairmot");
  }
}

TEST_CASE("load_pytorch_checkpoint honours views, shared storages and widens narrow dtypes", "[io][pth]") {
  for (const char* format : kFormats) {
    INFO("format " << format);
    CheckpointInfo info;
    auto sd = load_pytorch_checkpoint(fixture(std::string("ckpt_misc_") + format + ".pth"), &info);
    require_expected(sd, "misc");
    CHECK(info.skipped == std::vector<std::string>{"name (str)", "lr (float)", "sizes (list)",
                                                   "nothing (NoneType)", "device (torch.device)",
                                                   "ids (set)"});
    CHECK(sd.at("f16").dtype() == DType::Float32);
    CHECK(sd.at("bf16").dtype() == DType::Float32);
    CHECK(sd.at("i32").dtype() == DType::Int64);
    CHECK(sd.at("u8").dtype() == DType::Int64);
    CHECK(sd.at("bool").dtype() == DType::Bool);
    CHECK(sd.at("scalar").dim() == 0);
    CHECK(sd.at("share_b").at({1, 2}) == 1.25);                             // element 9 of arange(12) / 4 - 1
    CHECK_FALSE(sd.at("share_a").storage() == sd.at("share_b").storage());  // copies, not views
  }
}

TEST_CASE("load_pytorch_checkpoint reads zip64 archives", "[io][pth]") {
  CheckpointInfo info;
  auto sd = load_pytorch_checkpoint(fixture("ckpt_seq_zip64.pth"), &info);
  CHECK(info.format == "zip");
  require_expected(sd, "seq");
}

TEST_CASE("load_checkpoint dispatches on content: safetensors or torch.save", "[io][pth]") {
  CheckpointInfo info;
  const std::string st = fixture("ckpt_expected.safetensors");
  auto from_st = load_checkpoint(st, &info);
  CHECK(info.format == "safetensors");
  auto direct = load_safetensors(st);
  REQUIRE(from_st.size() == direct.size());
  for (const auto& [k, v] : direct) require_same(from_st.at(k), v);

  for (const char* format : kFormats) {
    auto sd = load_checkpoint(fixture(std::string("ckpt_fairmot_") + format + ".pth"), &info);
    CHECK(info.format == format);
    CHECK(info.container == "state_dict");
    require_expected(sd, "fairmot");
  }
  TempDir dir;  // the name does not matter
  std::string renamed = dir.write("model.safetensors", read_bytes(fixture("ckpt_seq_legacy.pth")));
  require_expected(load_checkpoint(renamed, &info), "seq");
  CHECK(info.format == "legacy");
  CHECK_THROWS_WITH(load_checkpoint(dir.write("absent", {}) + ".missing"), Contains("cannot open"));
}

TEST_CASE("load_pytorch_checkpoint rejects missing, empty and foreign files", "[io][pth][errors]") {
  TempDir dir;
  require_load_error((dir.path / "nope.pth").string(), {"cannot open"});
  require_load_error(dir.path.string(), {"cannot read"});
  require_load_error(dir.write("empty.pth", {}), {"empty"});
  require_load_error(dir.write("text.pth", {'h', 'e', 'l', 'l', 'o'}), {"not a PyTorch checkpoint"});
  // A pickle that is not torch's: pickle.dumps({}, protocol=2).
  require_load_error(dir.write("dict.pkl", {0x80, 0x02, '}', 'q', 0x00, '.'}), {"magic number"});
  require_load_error(fixture("ckpt_seq_deflate.pth"), {"compressed", "deflate", "data.pkl"});
}

TEST_CASE("load_pytorch_checkpoint rejects every truncation of a checkpoint", "[io][pth][errors]") {
  TempDir dir;
  for (const char* format : kFormats) {
    const Bytes good = read_bytes(fixture(std::string("ckpt_seq_") + format + ".pth"));
    for (size_t n = 0; n < good.size(); ++n) {
      INFO("format " << format << ", first " << n << " bytes");
      require_load_error(dir.write("cut.pth", Bytes(good.begin(), good.begin() + std::ptrdiff_t(n))), {});
    }
  }
  const Bytes legacy = read_bytes(fixture("ckpt_seq_legacy.pth"));
  require_load_error(dir.write("a.pth", Bytes(legacy.begin(), legacy.begin() + 400)), {"truncated pickle"});
  require_load_error(dir.write("b.pth", Bytes(legacy.begin() + 1, legacy.end())),
                     {"not a PyTorch checkpoint"});
  require_load_error(dir.write("c.pth", Bytes(legacy.begin(), legacy.end() - 3)), {"truncated storage"});
  const Bytes zip = read_bytes(fixture("ckpt_seq_zip.pth"));
  require_load_error(dir.write("d.pth", Bytes(zip.begin(), zip.end() - 30)), {"end of central directory"});
}

TEST_CASE("load_pytorch_checkpoint names unknown opcodes with their file offset", "[io][pth][errors]") {
  TempDir dir;
  Bytes legacy = read_bytes(fixture("ckpt_seq_legacy.pth"));
  REQUIRE(legacy[137] == 0x80);  // PROTO of the object pickle, after magic, version and sys_info
  legacy[139] = 0xFF;
  require_load_error(dir.write("legacy.pth", legacy),
                     {"unknown or unsupported pickle opcode 0xff", "file offset 139"});

  Bytes zip = read_bytes(fixture("ckpt_seq_zip.pth"));
  ZipSpot pkl = find_entry(zip, "/data.pkl");
  zip[pkl.data + 2] = 'I';  // protocol 0's text INT: a real opcode, but torch.save never writes it
  reseal(zip, pkl, pkl.size);
  require_load_error(dir.write("zip.pth", zip),
                     {"opcode 0x49 ('I')", "file offset " + std::to_string(pkl.data + 2), "data.pkl"});
}

TEST_CASE("load_pytorch_checkpoint rejects corrupt zip directories and CRC mismatches", "[io][pth][errors]") {
  TempDir dir;
  const Bytes good = read_bytes(fixture("ckpt_seq_zip.pth"));
  ZipSpot pkl = find_entry(good, "/data.pkl");
  Bytes b = good;
  b[get_le(b, pkl.eocd + 16, 4)] ^= 0xFF;  // the first central header's signature
  require_load_error(dir.write("sig.pth", b), {"corrupt zip directory", "no header"});
  // torch writes a zip64 end record too (offset from its locator, 20 bytes before the classic one).
  REQUIRE(get_le(good, pkl.eocd - 20, 4) == 0x07064B50);
  const size_t z64 = get_le(good, pkl.eocd - 20 + 8, 8);
  b = good;
  put_le(b, pkl.eocd + 16, good.size() - 10, 4);  // central directory offset past the end
  require_load_error(dir.write("disagree.pth", b), {"corrupt zip directory", "disagree"});
  put_le(b, z64 + 48, good.size() - 10, 8);
  require_load_error(dir.write("off.pth", b), {"corrupt zip directory", "outside"});
  b = good;
  for (size_t at : {pkl.eocd + 8, pkl.eocd + 10}) put_le(b, at, 1000, 2);  // more entries than fit
  for (size_t at : {z64 + 24, z64 + 32}) put_le(b, at, 1000, 8);
  require_load_error(dir.write("count.pth", b), {"corrupt zip directory", "cannot fit"});
  b = good;
  put_le(b, z64, 0, 4);
  require_load_error(dir.write("z64.pth", b), {"corrupt zip directory", "zip64"});
  b = good;
  put_le(b, pkl.central + 42, good.size() - 5, 4);  // local header offset of data.pkl
  require_load_error(dir.write("local.pth", b), {"no local header", "data.pkl"});
  b = good;
  ZipSpot storage = find_entry(good, "/data/0");
  b[storage.data + 1] ^= 0x10;
  require_load_error(dir.write("crc.pth", b), {"CRC-32 mismatch", "data/0"});
}

TEST_CASE("load_pytorch_checkpoint refuses to call globals outside its allowlist", "[io][pth][errors]") {
  for (const char* format : kFormats)
    require_load_error(fixture(std::string("ckpt_evil_") + format + ".pth"),
                       {"disallowed global 'posix.getcwd'", "REDUCE"});
}

TEST_CASE("load_pytorch_checkpoint rejects tensors that do not fit their storage", "[io][pth][errors]") {
  TempDir dir;
  // 0.weight has size (3, 2, 3, 3): BININT1 3, 2, 3, 3. Make it (4, 2, 3, 3), 72 elements of 54.
  const std::string sizes = "K\x03K\x02K\x03K\x03";
  Bytes legacy = read_bytes(fixture("ckpt_seq_legacy.pth"));
  legacy[find_once(legacy, sizes) + 1] = 4;
  require_load_error(dir.write("legacy.pth", legacy),
                     {"tensor '0.weight'", "too small", "need 72", "holds 54"});

  Bytes zip = read_bytes(fixture("ckpt_seq_zip.pth"));
  ZipSpot pkl = find_entry(zip, "/data.pkl");
  zip[find_once(zip, sizes, pkl.data, pkl.data + pkl.size) + 1] = 4;
  reseal(zip, pkl, pkl.size);
  require_load_error(dir.write("zip.pth", zip), {"tensor '0.weight'", "too small"});

  zip = read_bytes(fixture("ckpt_seq_zip.pth"));
  ZipSpot weight = find_entry(zip, "/data/0");  // 0.weight's storage, one float shorter
  REQUIRE(weight.size == 54 * 4);
  reseal(zip, weight, weight.size - 4);
  require_load_error(dir.write("short.pth", zip), {"tensor '0.weight'", "need 54", "holds 53"});
}

TEST_CASE("load_pytorch_checkpoint rejects unsupported dtypes and big-endian files", "[io][pth][errors]") {
  TempDir dir;
  Bytes zip = read_bytes(fixture("ckpt_misc_zip.pth"));
  ZipSpot pkl = find_entry(zip, "/data.pkl");
  size_t at = find_once(zip, "ShortStorage", pkl.data, pkl.data + pkl.size);
  std::memcpy(zip.data() + at, "QInt8Storage", 12);  // same length: int16 -> quantized int8
  reseal(zip, pkl, pkl.size);
  require_load_error(dir.write("q.pth", zip), {"tensor 'i16'", "unsupported dtype (QInt8Storage)"});

  Bytes legacy = read_bytes(fixture("ckpt_seq_legacy.pth"));
  legacy[find_once(legacy, "little_endianq\x02\x88") + 15] = 0x89;  // NEWTRUE -> NEWFALSE
  require_load_error(dir.write("big.pth", legacy), {"big-endian"});
}

TEST_CASE("load_pytorch_checkpoint survives random byte corruption", "[io][pth][errors]") {
  TempDir dir;
  uint64_t state = 12345;
  auto next = [&] {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    return state >> 33;
  };
  int failures = 0, loads = 0;
  for (const char* name : {"ckpt_fairmot_legacy.pth", "ckpt_misc_legacy.pth", "ckpt_misc_zip.pth"}) {
    const Bytes good = read_bytes(fixture(name));
    for (int trial = 0; trial < 300; ++trial) {
      Bytes b = good;
      for (int k = 0, flips = 1 + int(next() % 3); k < flips; ++k) b[next() % b.size()] = uint8_t(next());
      const std::string path = dir.write("fuzz.pth", b);
      try {
        load_pytorch_checkpoint(path);
        ++loads;
      } catch (const std::runtime_error& e) {
        ++failures;
        REQUIRE_THAT(std::string(e.what()), Contains(path));
      }
    }
  }
  CHECK(failures > 0);
  CHECK(failures + loads == 900);
}

TEST_CASE("load_checkpoint names a directory and a safetensors header longer than the file",
          "[io][pth][errors]") {
  depthmot::testing::TempDir d("ckpt_messages");
  std::string head(8, '\0');
  const uint64_t len = uint64_t(1) << 62;
  std::memcpy(head.data(), &len, 8);
  const std::string path = d.write("big.safetensors", head + "{}");
  CHECK_THROWS_WITH(depthmot::core::io::load_checkpoint(path),
                    "[load_checkpoint] '" + path +
                        "': a safetensors header of 4611686018427387904 bytes in a file of "
                        "10 bytes (truncated or corrupt)");
  CHECK_THROWS_WITH(
      depthmot::core::io::load_checkpoint(d.path.string()),
      "[load_checkpoint] '" + d.path.string() + "': is a directory, expected a checkpoint file");
}

TEST_CASE("the pickle reader bounds nesting, values and the names it echoes", "[io][pth][errors]") {
  namespace io = depthmot::core::io;
  auto error_of = [](const std::string& text) -> std::string {
    io::detail::Arena arena;
    const std::vector<uint8_t> bytes(text.begin(), text.end());
    try {
      io::detail::unpickle(arena, io::detail::Bytes(bytes.data(), bytes.size()), 0, "x.pkl", "data.pkl");
    } catch (const std::exception& e) {
      return e.what();
    }
    return "(no error)";
  };
  const std::string proto = "\x80\x02";
  // A deeply nested pickle (it took 810 MB for 4 MB of MARKs) and one of millions of values.
  CHECK_THAT(error_of(proto + std::string(10001, '(')), Catch::Contains("more than 10000 nested MARKs"));
  CHECK_THAT(error_of(proto + std::string(2000001, 'N')), Catch::Contains("more than 2000000 values"));
  CHECK(error_of(proto + "(" + std::string(100, 'N') + "l.").find("more than") == std::string::npos);
  // A megabyte-long global name is shown by its first 100 bytes and its length.
  const std::string msg = error_of(proto + "cos\n" + std::string(1000000, 'y') + "\n)R.");
  CHECK_THAT(msg, Catch::Contains("disallowed global 'os.yyyy") && Catch::Contains("... (1000003 bytes)"));
  CHECK(msg.size() < 400);
}
