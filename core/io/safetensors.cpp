#include "core/io/safetensors.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <limits>
#include <set>
#include <stdexcept>
#include <string_view>
#include <utility>
#include <vector>

#include "core/autograd/grad_mode.h"
#include "core/check.h"
#include "core/io/atomic_file.h"
#include "core/io/json.h"

namespace depthmot::core::io {
namespace {

constexpr int kMaxJsonDepth = 64;

static_assert(std::endian::native == std::endian::little, "safetensors I/O assumes a little-endian host");

constexpr const char* kReadable = "F32, F64, I64, BOOL, F16, BF16, I32";

[[noreturn]] void fail_load(const std::string& path, const std::string& message) {
  throw std::runtime_error("[load_safetensors] '" + path + "': " + message);
}

std::string errno_text() {
  return std::strerror(errno);
}

// ---- dtypes ------------------------------------------------------------------------------------------

enum class Widen { None, F16, BF16, I32 };

struct FileDType {
  const char* name;
  size_t size;  // bytes per element in the file
  DType dtype;  // what it loads as
  Widen widen;
};

constexpr FileDType kFileDTypes[] = {
    {"F32", 4, DType::Float32, Widen::None}, {"F64", 8, DType::Float64, Widen::None},
    {"I64", 8, DType::Int64, Widen::None},   {"BOOL", 1, DType::Bool, Widen::None},
    {"F16", 2, DType::Float32, Widen::F16},  {"BF16", 2, DType::Float32, Widen::BF16},
    {"I32", 4, DType::Int64, Widen::I32},
};

const char* file_dtype_name(DType dtype) {
  switch (dtype) {
    case DType::Float32:
      return "F32";
    case DType::Float64:
      return "F64";
    case DType::Int64:
      return "I64";
    case DType::Bool:
      return "BOOL";
  }
  return "?";
}

float half_to_float(uint16_t h) {
  int exponent = (h >> 10) & 0x1F;
  int mantissa = h & 0x3FF;
  float magnitude;
  if (exponent == 0) {
    magnitude = std::ldexp(float(mantissa), -24);  // zero or subnormal
  } else if (exponent == 31) {
    magnitude = mantissa ? std::numeric_limits<float>::quiet_NaN() : std::numeric_limits<float>::infinity();
  } else {
    magnitude = std::ldexp(float(mantissa | 0x400), exponent - 25);
  }
  return std::copysign(magnitude, (h & 0x8000) ? -1.0f : 1.0f);
}

float bfloat16_to_float(uint16_t b) {
  return std::bit_cast<float>(uint32_t(b) << 16);
}

// ---- header interpretation ---------------------------------------------------------------------------

// A non-negative integer literal that fits in int64.
int64_t json_index(const JsonValue& v, const std::string& path, const std::string& what) {
  bool ok = v.kind == JsonValue::Kind::Number && !v.text.empty() &&
            v.text.find_first_not_of("0123456789") == std::string::npos;
  uint64_t value = 0;
  for (size_t k = 0; ok && k < v.text.size(); ++k) {
    uint64_t d = uint64_t(v.text[k] - '0');
    if (value > (uint64_t(std::numeric_limits<int64_t>::max()) - d) / 10) ok = false;
    value = value * 10 + d;
  }
  if (!ok) fail_load(path, what + " must hold non-negative integers below 2^63");
  return int64_t(value);
}

struct Entry {
  std::string name;
  const FileDType* file_dtype;
  Shape shape;
  int64_t begin, end;
};

Entry parse_entry(const std::string& name, const JsonValue& v, const std::string& path) {
  const std::string who = "tensor '" + name + "'";
  if (v.kind != JsonValue::Kind::Object)
    fail_load(path, "the entry of " + who + " must be an object with dtype, shape and data_offsets");
  const JsonValue *dtype = nullptr, *shape = nullptr, *offsets = nullptr;
  for (const auto& [key, value] : v.members) {
    if (key == "dtype") {
      dtype = &value;
    } else if (key == "shape") {
      shape = &value;
    } else if (key == "data_offsets") {
      offsets = &value;
    } else {
      fail_load(path, "the entry of " + who + " has an unexpected field \"" + key + "\"");
    }
  }
  if (!dtype || !shape || !offsets)
    fail_load(path, "the entry of " + who + " lacks \"" +
                        (!dtype   ? "dtype"
                         : !shape ? "shape"
                                  : "data_offsets") +
                        "\"");
  if (dtype->kind != JsonValue::Kind::String) fail_load(path, "the dtype of " + who + " must be a string");
  Entry e{name, nullptr, {}, 0, 0};
  for (const FileDType& fd : kFileDTypes)
    if (dtype->text == fd.name) e.file_dtype = &fd;
  if (!e.file_dtype)
    fail_load(path, who + " has an unknown or unsupported dtype \"" + dtype->text +
                        "\" (readable: " + kReadable + ")");
  if (shape->kind != JsonValue::Kind::Array) fail_load(path, "the shape of " + who + " must be an array");
  int64_t numel = 1;
  for (const JsonValue& d : shape->items) {
    int64_t size = json_index(d, path, "the shape of " + who);
    if (size != 0 && numel > std::numeric_limits<int64_t>::max() / size)
      fail_load(path, "the shape of " + who + " has more than 2^63 elements");
    numel *= size;
    e.shape.push_back(size);
  }
  if (offsets->kind != JsonValue::Kind::Array || offsets->items.size() != 2)
    fail_load(path, "the data_offsets of " + who + " must be an array [begin, end]");
  e.begin = json_index(offsets->items[0], path, "the data_offsets of " + who);
  e.end = json_index(offsets->items[1], path, "the data_offsets of " + who);
  const std::string span = "data_offsets [" + std::to_string(e.begin) + ", " + std::to_string(e.end) + "]";
  if (e.begin > e.end) fail_load(path, "the " + span + " of " + who + " are reversed");
  int64_t elem = int64_t(e.file_dtype->size);
  if (numel > std::numeric_limits<int64_t>::max() / elem || numel * elem != e.end - e.begin)
    fail_load(path, who + " of dtype " + e.file_dtype->name + " and shape " + shape_str(e.shape) + " needs " +
                        std::to_string(numel) + " x " + std::to_string(elem) + " bytes, but its " + span +
                        " span " + std::to_string(e.end - e.begin));
  return e;
}

// ---- file access -------------------------------------------------------------------------------------

class Fd {
 public:
  explicit Fd(int fd) : fd_(fd) {}
  ~Fd() {
    if (fd_ >= 0) ::close(fd_);
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  int get() const { return fd_; }

 private:
  int fd_;
};

// Reads exactly n bytes at `offset`; false on a short read (the file shrank), throws on an I/O error.
bool pread_all(int fd, void* buf, size_t n, uint64_t offset, const std::string& path) {
  char* p = static_cast<char*>(buf);
  while (n > 0) {
    ssize_t r = ::pread(fd, p, std::min<size_t>(n, size_t(1) << 30), off_t(offset));
    if (r < 0) {
      if (errno == EINTR) continue;
      fail_load(path, "read failed: " + errno_text());
    }
    if (r == 0) return false;
    p += r;
    n -= size_t(r);
    offset += uint64_t(r);
  }
  return true;
}

// The header of an open file: its JSON object, and the sizes the data section is checked against.
struct Header {
  JsonValue root;
  uint64_t file_size = 0, header_len = 0;
};

Header read_header(int fd, const std::string& path) {
  struct stat st;
  if (::fstat(fd, &st) != 0) fail_load(path, "stat failed: " + errno_text());
  if (!S_ISREG(st.st_mode)) fail_load(path, "not a regular file");
  Header h;
  h.file_size = uint64_t(st.st_size);
  if (h.file_size < 8)
    fail_load(path, "truncated file: " + std::to_string(h.file_size) +
                        " bytes, expected at least the 8-byte header length");
  if (!pread_all(fd, &h.header_len, 8, 0, path)) fail_load(path, "truncated file while reading");
  if (h.header_len > h.file_size - 8)
    fail_load(path, "header length " + std::to_string(h.header_len) + " runs past the end of the file (" +
                        std::to_string(h.file_size - 8) + " bytes follow the length field)");
  std::string header(size_t(h.header_len), '\0');
  if (!pread_all(fd, header.data(), header.size(), 8, path)) fail_load(path, "truncated file while reading");
  try {
    h.root = parse_json(header, kMaxJsonDepth);
  } catch (const JsonError& e) {
    fail_load(path, "malformed JSON header at byte " + std::to_string(e.offset()) + ": " + e.what());
  }
  if (h.root.kind != JsonValue::Kind::Object) fail_load(path, "the header must be a JSON object");
  return h;
}

void read_metadata(const JsonValue& value, const std::string& path, std::map<std::string, std::string>* out) {
  if (value.kind != JsonValue::Kind::Object) fail_load(path, "__metadata__ must be an object of strings");
  for (const auto& [key, v] : value.members) {
    if (v.kind != JsonValue::Kind::String)
      fail_load(path, "__metadata__ must be an object of strings, but \"" + key + "\" is not a string");
    if (out) (*out)[key] = v.text;
  }
}

Fd open_for_load(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw std::runtime_error("[load_safetensors] cannot open '" + path + "': " + errno_text());
  return Fd(fd);
}

}  // namespace

std::map<std::string, std::string> load_safetensors_metadata(const std::string& path) {
  const Fd fd = open_for_load(path);
  const Header h = read_header(fd.get(), path);
  std::map<std::string, std::string> metadata;
  for (const auto& [name, value] : h.root.members)
    if (name == "__metadata__") read_metadata(value, path, &metadata);
  return metadata;
}

std::map<std::string, Tensor> load_safetensors(const std::string& path,
                                               std::map<std::string, std::string>* metadata) {
  if (metadata) metadata->clear();
  const Fd fd = open_for_load(path);
  const Header h = read_header(fd.get(), path);
  const JsonValue& root = h.root;
  const uint64_t file_size = h.file_size, header_len = h.header_len;
  const uint64_t data_start = 8 + header_len;
  const int64_t data_size = int64_t(file_size - data_start);
  std::vector<Entry> entries;
  for (const auto& [name, value] : root.members) {
    if (name == "__metadata__") {
      read_metadata(value, path, metadata);
      continue;
    }
    Entry e = parse_entry(name, value, path);
    if (e.end > data_size)
      fail_load(path, "the data_offsets [" + std::to_string(e.begin) + ", " + std::to_string(e.end) +
                          "] of tensor '" + name + "' run past the " + std::to_string(data_size) +
                          "-byte data section");
    entries.push_back(std::move(e));
  }

  // Sorted by position, for the overlap check and for sequential reads.
  std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) {
    return a.begin != b.begin ? a.begin < b.begin : a.end < b.end;
  });
  const Entry* reach = nullptr;  // the non-empty entry that ends furthest so far
  for (const Entry& e : entries) {
    if (e.begin == e.end) continue;
    if (reach && e.begin < reach->end)
      fail_load(path, "the data_offsets [" + std::to_string(e.begin) + ", " + std::to_string(e.end) +
                          "] of tensor '" + e.name + "' overlap those of tensor '" + reach->name + "' [" +
                          std::to_string(reach->begin) + ", " + std::to_string(reach->end) + "]");
    if (!reach || e.end > reach->end) reach = &e;
  }

  std::map<std::string, Tensor> out;
  std::vector<unsigned char> scratch;
  for (const Entry& e : entries) {
    Tensor t = empty(e.shape, e.file_dtype->dtype);
    const size_t nbytes = size_t(e.end - e.begin);
    const uint64_t at = data_start + uint64_t(e.begin);
    const int64_t n = t.numel();
    if (e.file_dtype->widen == Widen::None) {
      if (!pread_all(fd.get(), t.raw_data(), nbytes, at, path))
        fail_load(path, "truncated file while reading");
      if (t.dtype() == DType::Bool) {
        const unsigned char* p = static_cast<const unsigned char*>(t.raw_data());
        for (int64_t i = 0; i < n; ++i)
          if (p[i] > 1)
            fail_load(path, "BOOL tensor '" + e.name + "' holds the byte " + std::to_string(p[i]) +
                                " at element " + std::to_string(i) + " (expected 0 or 1)");
      }
    } else {
      scratch.resize(nbytes);
      if (!pread_all(fd.get(), scratch.data(), nbytes, at, path))
        fail_load(path, "truncated file while reading");
      if (e.file_dtype->widen == Widen::I32) {
        int64_t* dst = t.data<int64_t>();
        for (int64_t i = 0; i < n; ++i) {
          int32_t v;
          std::memcpy(&v, scratch.data() + 4 * i, 4);
          dst[i] = v;
        }
      } else {
        float* dst = t.data<float>();
        const bool half = e.file_dtype->widen == Widen::F16;
        for (int64_t i = 0; i < n; ++i) {
          uint16_t v;
          std::memcpy(&v, scratch.data() + 2 * i, 2);
          dst[i] = half ? half_to_float(v) : bfloat16_to_float(v);
        }
      }
    }
    out.emplace(e.name, std::move(t));
  }
  return out;
}

void save_safetensors(const std::string& path, const std::map<std::string, Tensor>& tensors,
                      const std::map<std::string, std::string>& metadata) {
  for (const auto& [name, t] : tensors) {
    DM_CHECK(name != "__metadata__", "save_safetensors",
             "expected tensor names other than the reserved \"__metadata__\", got it for '", path, "'");
    DM_CHECK(t.defined(), "save_safetensors", "expected defined tensors, got an undefined tensor '", name,
             "' for '", path, "'");
    DM_CHECK(valid_utf8(name), "save_safetensors", "expected UTF-8 tensor names, got an invalid one for '",
             path, "'");
  }
  for (const auto& [key, value] : metadata)
    DM_CHECK(valid_utf8(key) && valid_utf8(value), "save_safetensors",
             "expected UTF-8 metadata, got an invalid key or value for '", path, "'");

  std::vector<Tensor> data;
  std::string header = "{";
  if (!metadata.empty()) {
    header += "\"__metadata__\":{";
    bool first = true;
    for (const auto& [key, value] : metadata) {
      if (!first) header += ',';
      first = false;
      header += json_quote(key);
      header += ':';
      header += json_quote(value);
    }
    header += '}';
  }
  {
    NoGradGuard no_grad;
    uint64_t offset = 0;
    for (const auto& [name, t] : tensors) {
      Tensor c = t.detach().contiguous();
      const uint64_t nbytes = uint64_t(c.numel()) * dtype_size(c.dtype());
      if (header.size() > 1) header += ',';
      header += json_quote(name);
      header += ":{\"dtype\":\"";
      header += file_dtype_name(c.dtype());
      header += "\",\"shape\":[";
      for (int64_t d = 0; d < c.dim(); ++d) {
        if (d) header += ',';
        header += std::to_string(c.size(d));
      }
      header +=
          "],\"data_offsets\":[" + std::to_string(offset) + "," + std::to_string(offset + nbytes) + "]}";
      offset += nbytes;
      data.push_back(std::move(c));
    }
  }
  header += '}';
  header.append((8 - header.size() % 8) % 8, ' ');  // keeps the data section 8-byte aligned

  try {
    AtomicFile file(path, {.create_parents = false});
    const uint64_t header_len = header.size();
    file.write(&header_len, 8);
    file.write(header);
    for (const Tensor& c : data) file.write(c.raw_data(), size_t(c.numel()) * dtype_size(c.dtype()));
    file.commit();
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(std::string("[save_safetensors] ") + e.what());
  }
}

}  // namespace depthmot::core::io
