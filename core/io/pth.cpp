#include "core/io/pth.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <deque>
#include <functional>
#include <limits>
#include <span>
#include <stdexcept>
#include <string_view>
#include <unordered_map>
#include <utility>

#include "core/io/safetensors.h"

namespace depthmot::core::io {
namespace {

static_assert(std::endian::native == std::endian::little, "checkpoint I/O assumes a little-endian host");

using Bytes = std::span<const uint8_t>;

[[noreturn]] void fail(const std::string& path, const std::string& message) {
  throw std::runtime_error("[load_pytorch_checkpoint] '" + path + "': " + message);
}

uint64_t le(const uint8_t* p, int n) {
  uint64_t v = 0;
  for (int k = n - 1; k >= 0; --k) v = (v << 8) | p[k];
  return v;
}

// Reads the whole file (checkpoints are at most a few hundred MB; every tensor is copied out anyway).
std::vector<uint8_t> read_file(const std::string& path, const char* op) {
  auto bad = [&](const std::string& what) {
    throw std::runtime_error(std::string("[") + op + "] '" + path + "': " + what + ": " +
                             std::strerror(errno));
  };
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) bad("cannot open");
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    ::close(fd);
    bad("stat failed");
  }
  if (S_ISDIR(st.st_mode)) {
    ::close(fd);
    errno = EISDIR;
    bad("cannot read");
  }
  std::vector<uint8_t> data(size_t(std::max<off_t>(st.st_size, 0)));
  size_t done = 0;
  while (done < data.size()) {
    ssize_t r =
        ::pread(fd, data.data() + done, std::min<size_t>(data.size() - done, size_t(1) << 30), off_t(done));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) {
      ::close(fd);
      if (r == 0) errno = EIO;
      bad("read failed");
    }
    done += size_t(r);
  }
  ::close(fd);
  return data;
}

// ---- ZIP archives ---------------------------------------------------------------------------------------

uint32_t crc32(Bytes data) {
  static const std::array<uint32_t, 256> table = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  uint32_t c = 0xFFFFFFFFu;
  for (uint8_t b : data) c = table[(c ^ b) & 0xFF] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

struct ZipEntry {
  std::string name;
  uint16_t flags = 0, method = 0;
  uint32_t crc = 0;
  uint64_t csize = 0, usize = 0, local_offset = 0;
};

class ZipArchive {
 public:
  ZipArchive(Bytes file, const std::string& path) : file_(file), path_(path) { parse(); }

  const std::vector<ZipEntry>& entries() const { return entries_; }
  const ZipEntry* find(const std::string& name) const {
    auto it = index_.find(name);
    return it == index_.end() ? nullptr : &entries_[it->second];
  }

  // The bytes of a STORED entry (CRC-checked) and their offset in the file.
  std::pair<Bytes, uint64_t> read(const ZipEntry& e) const {
    const std::string what = "zip entry '" + e.name + "'";
    if (e.flags & 1) fail(path_, what + " is encrypted, which is not supported");
    const uint64_t n = file_.size(), lo = e.local_offset;
    if (lo > n || n - lo < 30 || le(at(lo), 4) != 0x04034B50)
      fail(path_, "corrupt zip archive: " + what + " has no local header at offset " + std::to_string(lo));
    uint64_t name_len = le(at(lo + 26), 2), extra_len = le(at(lo + 28), 2);
    uint64_t data = lo + 30 + name_len + extra_len;
    if (data > n) fail(path_, "truncated zip archive: the local header of " + what + " runs past the end");
    if (std::string_view(reinterpret_cast<const char*>(at(lo + 30)), name_len) != e.name)
      fail(path_, "corrupt zip archive: the local header of " + what + " names another file");
    if (e.method == 8)
      fail(path_, what +
                      " is compressed (method 8, deflate), which is not supported: torch.save writes "
                      "uncompressed (stored) entries, so re-save the checkpoint with torch.save");
    if (e.method != 0)
      fail(path_, what + " uses compression method " + std::to_string(e.method) + ", which is not supported");
    if (e.csize != e.usize)
      fail(path_, "corrupt zip archive: stored " + what + " has different compressed and plain sizes");
    if (e.usize > n - data)
      fail(path_, "truncated zip archive: " + what + " needs bytes [" + std::to_string(data) + ", " +
                      std::to_string(data + e.usize) + ") but the file has " + std::to_string(n));
    Bytes bytes = file_.subspan(data, e.usize);
    if (crc32(bytes) != e.crc) fail(path_, "corrupt zip archive: CRC-32 mismatch in " + what);
    return {bytes, data};
  }

 private:
  const uint8_t* at(uint64_t offset) const { return file_.data() + offset; }
  [[noreturn]] void corrupt(const std::string& what) const { fail(path_, "corrupt zip directory: " + what); }

  void parse() {
    const uint64_t n = file_.size();
    if (n < 22) fail(path_, "truncated zip archive: no end of central directory record");
    uint64_t eocd = n, lowest = n > 22 + 0xFFFF ? n - 22 - 0xFFFF : 0;
    for (uint64_t pos = n - 22;; --pos) {
      if (le(at(pos), 4) == 0x06054B50 && pos + 22 + le(at(pos + 20), 2) <= n) {
        eocd = pos;
        break;
      }
      if (pos == lowest) break;
    }
    if (eocd == n) fail(path_, "truncated or corrupt zip archive: no end of central directory record");
    uint64_t disk = le(at(eocd + 4), 2), cd_disk = le(at(eocd + 6), 2);
    uint64_t count_disk = le(at(eocd + 8), 2), count = le(at(eocd + 10), 2);
    uint64_t cd_size = le(at(eocd + 12), 4), cd_offset = le(at(eocd + 16), 4);
    if (eocd >= 20 && le(at(eocd - 20), 4) == 0x07064B50) {  // zip64 locator
      uint64_t z = le(at(eocd - 20 + 8), 8);
      if (n < 56 || z > n - 56 || le(at(z), 4) != 0x06064B50)
        corrupt("the zip64 locator points to no zip64 end of central directory record");
      // A classic field holds its value unless saturated; then the zip64 record has it. Both must agree.
      auto merge = [&](uint64_t& field, uint64_t saturated, uint64_t offset, int width) {
        uint64_t wide = le(at(z + offset), width);
        if (field != saturated && field != wide) corrupt("the zip64 and classic end records disagree");
        field = wide;
      };
      merge(disk, 0xFFFF, 16, 4);
      merge(cd_disk, 0xFFFF, 20, 4);
      merge(count_disk, 0xFFFF, 24, 8);
      merge(count, 0xFFFF, 32, 8);
      merge(cd_size, 0xFFFFFFFF, 40, 8);
      merge(cd_offset, 0xFFFFFFFF, 48, 8);
    }
    if (disk != 0 || cd_disk != 0 || count_disk != count)
      fail(path_, "multi-disk zip archives are not supported");
    if (cd_offset > n || cd_size > n - cd_offset)
      corrupt("the central directory [" + std::to_string(cd_offset) + ", +" + std::to_string(cd_size) +
              ") lies outside the " + std::to_string(n) + "-byte file");
    if (count > cd_size / 46)
      corrupt(std::to_string(count) + " entries cannot fit in its " + std::to_string(cd_size) + " bytes");
    uint64_t pos = cd_offset, end = cd_offset + cd_size;
    for (uint64_t i = 0; i < count; ++i) {
      if (end - pos < 46 || le(at(pos), 4) != 0x02014B50)
        corrupt("entry " + std::to_string(i) + " at offset " + std::to_string(pos) + " has no header");
      ZipEntry e;
      e.flags = uint16_t(le(at(pos + 8), 2));
      e.method = uint16_t(le(at(pos + 10), 2));
      e.crc = uint32_t(le(at(pos + 16), 4));
      e.csize = le(at(pos + 20), 4);
      e.usize = le(at(pos + 24), 4);
      uint64_t name_len = le(at(pos + 28), 2), extra_len = le(at(pos + 30), 2),
               comment_len = le(at(pos + 32), 2);
      e.local_offset = le(at(pos + 42), 4);
      if (46 + name_len + extra_len + comment_len > end - pos)
        corrupt("entry " + std::to_string(i) + " runs past the end of the central directory");
      e.name.assign(reinterpret_cast<const char*>(at(pos + 46)), name_len);
      parse_zip64_extra(e, pos + 46 + name_len, extra_len);
      pos += 46 + name_len + extra_len + comment_len;
      index_.emplace(e.name, entries_.size());
      entries_.push_back(std::move(e));
    }
  }

  // The zip64 extended information (id 1) holds, in this order, the 64-bit values of the fields whose
  // 32-bit slots are saturated.
  void parse_zip64_extra(ZipEntry& e, uint64_t p, uint64_t len) {
    const uint64_t end = p + len;
    while (end - p >= 4) {
      uint64_t id = le(at(p), 2), size = le(at(p + 2), 2);
      if (size > end - p - 4) corrupt("entry '" + e.name + "' has a malformed extra field");
      if (id == 1) {
        uint64_t q = p + 4, stop = q + size;
        for (uint64_t* field : {&e.usize, &e.csize, &e.local_offset}) {
          if (*field != 0xFFFFFFFFu) continue;
          if (stop - q < 8) corrupt("entry '" + e.name + "' has a short zip64 extra field");
          *field = le(at(q), 8);
          q += 8;
        }
      }
      p += 4 + size;
    }
  }

  Bytes file_;
  const std::string& path_;
  std::vector<ZipEntry> entries_;
  std::unordered_map<std::string, size_t> index_;
};

// ---- pickle values --------------------------------------------------------------------------------------

float half_to_float(uint16_t h) {
  const int exponent = (h >> 10) & 0x1F, mantissa = h & 0x3FF;
  float magnitude;
  if (exponent == 0)
    magnitude = std::ldexp(float(mantissa), -24);  // zero or subnormal
  else if (exponent == 31)
    magnitude = mantissa ? std::numeric_limits<float>::quiet_NaN() : std::numeric_limits<float>::infinity();
  else
    magnitude = std::ldexp(float(mantissa | 0x400), exponent - 25);
  return (h & 0x8000) ? -magnitude : magnitude;
}

float bfloat16_to_float(uint16_t b) {
  return std::bit_cast<float>(uint32_t(b) << 16);
}

template <class Src, class Dst>
Dst widen(Src v) {
  return Dst(v);
}

// Copies the strided elements at base[offset + sum_k i_k * strides[k]] into out in row-major order.
using GatherFn = void (*)(void* out, const uint8_t* base, int64_t offset, const Shape& sizes,
                          const Shape& strides, int64_t numel);

template <class Dst, class Src, Dst (*Convert)(Src)>
void gather(void* out, const uint8_t* base, int64_t offset, const Shape& sizes, const Shape& strides,
            int64_t numel) {
  Dst* dst = static_cast<Dst*>(out);
  const size_t ndim = sizes.size();
  std::vector<int64_t> index(ndim, 0);
  int64_t src = offset;
  for (int64_t k = 0; k < numel; ++k) {
    Src raw;
    std::memcpy(&raw, base + src * int64_t(sizeof(Src)), sizeof(Src));
    dst[k] = Convert(raw);
    for (size_t d = ndim; d-- > 0;) {
      if (++index[d] < sizes[d]) {
        src += strides[d];
        break;
      }
      src -= (sizes[d] - 1) * strides[d];
      index[d] = 0;
    }
  }
}

struct StorageType {
  const char* name;
  int64_t size;     // bytes per element
  DType dtype;      // what it loads as
  GatherFn gather;  // null: a dtype we cannot hold (complex, quantized)
};

constexpr StorageType kStorageTypes[] = {
    {"FloatStorage", 4, DType::Float32, gather<float, float, widen<float, float>>},
    {"DoubleStorage", 8, DType::Float64, gather<double, double, widen<double, double>>},
    {"HalfStorage", 2, DType::Float32, gather<float, uint16_t, half_to_float>},
    {"BFloat16Storage", 2, DType::Float32, gather<float, uint16_t, bfloat16_to_float>},
    {"LongStorage", 8, DType::Int64, gather<int64_t, int64_t, widen<int64_t, int64_t>>},
    {"IntStorage", 4, DType::Int64, gather<int64_t, int32_t, widen<int32_t, int64_t>>},
    {"ShortStorage", 2, DType::Int64, gather<int64_t, int16_t, widen<int16_t, int64_t>>},
    {"CharStorage", 1, DType::Int64, gather<int64_t, int8_t, widen<int8_t, int64_t>>},
    {"ByteStorage", 1, DType::Int64, gather<int64_t, uint8_t, widen<uint8_t, int64_t>>},
    {"BoolStorage", 1, DType::Bool, gather<uint8_t, uint8_t, widen<uint8_t, uint8_t>>},
    {"ComplexFloatStorage", 8, DType::Float32, nullptr},
    {"ComplexDoubleStorage", 16, DType::Float32, nullptr},
    {"QInt8Storage", 1, DType::Float32, nullptr},
    {"QUInt8Storage", 1, DType::Float32, nullptr},
    {"QInt32Storage", 4, DType::Float32, nullptr},
    {"QUInt4x2Storage", 1, DType::Float32, nullptr},
    {"QUInt2x4Storage", 1, DType::Float32, nullptr}};

// One saved storage: its dtype from the persistent id, its bytes once known.
struct StorageRef {
  std::string key;
  const StorageType* type = nullptr;
  bool loaded = false;
  const uint8_t* bytes = nullptr;
  int64_t numel = 0;  // elements present in the file
};

// Values live in an arena owned by the loader and point at each other with raw pointers, so cyclic or
// deeply nested garbage can neither leak nor overflow the stack on destruction.
struct Value {
  // clang-format off
  enum class Kind { None, Bool, Int, BigInt, Float, Str, Bytes, Tuple, List, Dict, Set, Global, Opaque,
                    Storage, Tensor };
  // clang-format on
  Kind kind = Kind::None;
  int64_t i = 0;  // Bool, Int
  double f = 0;   // Float
  std::string s;  // Str, Bytes, BigInt (little-endian two's complement), Global / Opaque (qualified name)
  std::vector<Value*> items;  // Tuple, List, Set; Dict: key, value, key, value, ... in insertion order
  // Storage: the root storage and the element range of a (legacy) storage view; view_numel -1 = all of it.
  StorageRef* storage = nullptr;
  int64_t view_offset = 0, view_numel = -1;
  // Tensor (from _rebuild_tensor[_v2]).
  Value* tensor_storage = nullptr;
  int64_t offset = 0;
  Shape sizes, strides;
};

// Python's type names, by Value::Kind; globals and opaque objects show their qualified name.
constexpr const char* kKindNames[] = {"NoneType", "bool",  "int",   "int",     "float",
                                      "str",      "bytes", "tuple", "list",    "dict",
                                      "set",      nullptr, nullptr, "storage", "tensor"};

std::string kind_name(const Value* v) {
  const char* name = kKindNames[size_t(v->kind)];
  return name ? name : v->s;
}

using Arena = std::deque<Value>;

Value* make(Arena& arena, Value::Kind kind) {
  arena.emplace_back();
  arena.back().kind = kind;
  return &arena.back();
}

// Python 2 module names (used by protocol 2) to their Python 3 spelling.
std::string normalize_global(std::string module, const std::string& name) {
  if (module == "__builtin__") module = "builtins";
  if (module == "copy_reg") module = "copyreg";
  return module + "." + name;
}

// Maps "torch.FloatStorage" (or torch.cuda.*, from legacy GPU checkpoints) to its type; null if unknown.
const StorageType* storage_type(const std::string& global) {
  std::string_view g = global;
  for (std::string_view prefix : {"torch.cuda.", "torch."}) {
    if (!g.starts_with(prefix)) continue;
    std::string_view rest = g.substr(prefix.size());
    for (const auto& t : kStorageTypes)
      if (rest == t.name) return &t;
  }
  return nullptr;
}

// ---- the unpickler --------------------------------------------------------------------------------------

struct TextOp {
  uint8_t op;
  Value::Kind kind;
  int width;  // bytes of the length prefix
};
// BINUNICODE, SHORT_BINUNICODE, BINUNICODE8, BINSTRING, SHORT_BINSTRING, BINBYTES, SHORT_BINBYTES, BINBYTES8.
constexpr TextOp kTextOps[] = {{'X', Value::Kind::Str, 4},   {0x8C, Value::Kind::Str, 1},
                               {0x8D, Value::Kind::Str, 8},  {'T', Value::Kind::Str, 4},
                               {'U', Value::Kind::Str, 1},   {'B', Value::Kind::Bytes, 4},
                               {'C', Value::Kind::Bytes, 1}, {0x8E, Value::Kind::Bytes, 8}};
struct NewOp {
  uint8_t op;
  Value::Kind kind;
};
constexpr NewOp kNewOps[] = {{'}', Value::Kind::Dict}, {']', Value::Kind::List}, {')', Value::Kind::Tuple},
                             {0x8F, Value::Kind::Set}, {'N', Value::Kind::None}, {0x88, Value::Kind::Bool},
                             {0x89, Value::Kind::Bool}};  // EMPTY_*, NONE, NEWTRUE, NEWFALSE

template <class Op, size_t N>
const Op* find_op(const Op (&table)[N], uint8_t op) {
  for (const Op& t : table)
    if (t.op == op) return &t;
  return nullptr;
}

using PersistentLoad = std::function<Value*(Value* pid, uint64_t file_offset)>;

class Unpickler {
 public:
  // `data` starts at byte `file_offset` of the file (for error messages); `what` names the pickle.
  Unpickler(Arena& arena, Bytes data, uint64_t file_offset, const std::string& path, std::string what,
            PersistentLoad persistent_load = {})
      : arena_(arena),
        data_(data),
        base_(file_offset),
        path_(path),
        what_(std::move(what)),
        persistent_load_(std::move(persistent_load)) {}

  Value* load() {
    while (true) {
      op_pos_ = pos_;
      const uint8_t op = u8();
      if (const auto* t = find_op(kTextOps, op)) {  // length-prefixed str / bytes
        push_text(t->kind, le(take(t->width), t->width));
        continue;
      }
      if (const auto* t = find_op(kNewOps, op)) {  // a fresh empty container or a constant
        Value* v = make(arena_, t->kind);
        v->i = op == 0x88;
        push(v);
        continue;
      }
      switch (op) {
        case 0x80: {  // PROTO
          uint8_t v = u8();
          if (v < 2 || v > 5) error("unsupported pickle protocol " + std::to_string(v));
          break;
        }
        case 0x95:  // FRAME: only a hint for buffered readers
          take(8);
          break;
        case '.':  // STOP
          return pop();
        case '(':
          marks_.push_back(stack_.size());
          break;
        case 't':
          push_sequence(Value::Kind::Tuple, pop_mark());
          break;
        case 0x91:  // FROZENSET
          push_sequence(Value::Kind::Set, pop_mark());
          break;
        case 0x85:
        case 0x86:
        case 0x87: {  // TUPLE1..3
          size_t n = op - 0x84;
          std::vector<Value*> items(n);
          for (size_t k = n; k-- > 0;) items[k] = pop();
          push_sequence(Value::Kind::Tuple, std::move(items));
          break;
        }
        case 'a': {
          Value* v = pop();
          container(Value::Kind::List, "APPEND")->items.push_back(v);
          break;
        }
        case 'e':
        case 0x90: {  // APPENDS, ADDITEMS
          std::vector<Value*> items = pop_mark();
          Value* c =
              container(op == 'e' ? Value::Kind::List : Value::Kind::Set, op == 'e' ? "APPENDS" : "ADDITEMS");
          c->items.insert(c->items.end(), items.begin(), items.end());
          break;
        }
        case 's': {
          Value* v = pop();
          Value* k = pop();
          Value* d = container(Value::Kind::Dict, "SETITEM");
          d->items.push_back(k);
          d->items.push_back(v);
          break;
        }
        case 'u': {
          std::vector<Value*> items = pop_mark();
          if (items.size() % 2) error("SETITEMS with an odd number of items");
          Value* d = container(Value::Kind::Dict, "SETITEMS");
          d->items.insert(d->items.end(), items.begin(), items.end());
          break;
        }
        case 'q':
        case 'r':
        case 0x94:  // BINPUT, LONG_BINPUT, MEMOIZE
          memo_[op == 'q' ? u8() : op == 'r' ? uint32_t(le(take(4), 4)) : uint32_t(memo_.size())] = top();
          break;
        case 'h':
        case 'j':  // BINGET, LONG_BINGET
          push(memo_get(op == 'h' ? u8() : uint32_t(le(take(4), 4))));
          break;
        case 'J':  // BININT: signed
          push_int(int32_t(uint32_t(le(take(4), 4))));
          break;
        case 'K':
        case 'M':  // BININT1, BININT2: unsigned
          push_int(int64_t(le(take(op == 'K' ? 1 : 2), op == 'K' ? 1 : 2)));
          break;
        case 0x8A:  // LONG1
          push_long(u8());
          break;
        case 0x8B: {  // LONG4
          int32_t n = int32_t(uint32_t(le(take(4), 4)));
          if (n < 0) error("LONG4 with a negative length");
          push_long(uint64_t(n));
          break;
        }
        case 'G': {  // BINFLOAT: big-endian IEEE double
          const uint8_t* p = take(8);
          uint64_t bits = 0;
          for (int k = 0; k < 8; ++k) bits = (bits << 8) | p[k];
          Value* v = make(arena_, Value::Kind::Float);
          v->f = std::bit_cast<double>(bits);
          push(v);
          break;
        }
        case 'c': {
          std::string module = line();
          std::string name = line();
          push_global(normalize_global(module, name));
          break;
        }
        case 0x93: {  // STACK_GLOBAL
          Value* name = pop();
          Value* module = pop();
          if (module->kind != Value::Kind::Str || name->kind != Value::Kind::Str)
            error("STACK_GLOBAL needs two strings");
          push_global(normalize_global(module->s, name->s));
          break;
        }
        case 'R': {
          Value* args = pop();
          Value* fn = pop();
          push(reduce(fn, args));
          break;
        }
        case 0x81: {  // NEWOBJ
          Value* args = pop();
          Value* cls = pop();
          push(newobj(cls, args));
          break;
        }
        case 'b': {  // BUILD: attribute state (OrderedDict._metadata, ...) carries no tensors we need
          pop();
          Value* obj = top();
          using K = Value::Kind;
          if (obj->kind != K::Dict && obj->kind != K::Opaque && obj->kind != K::Tensor)
            error("BUILD on a " + kind_name(obj));
          break;
        }
        case 'Q': {  // BINPERSID
          Value* pid = pop();
          if (!persistent_load_) error("persistent id outside the object pickle");
          push(persistent_load_(pid, base_ + op_pos_));
          break;
        }
        default: {
          char text[16];
          std::snprintf(text, sizeof text, "0x%02x", op);
          std::string shown = text;
          if (op >= 0x20 && op < 0x7F) shown += std::string(" ('") + char(op) + "')";
          error("unknown or unsupported pickle opcode " + shown);
        }
      }
    }
  }

  size_t consumed() const { return pos_; }

  [[noreturn]] void error(const std::string& what) const {
    fail(path_, what_ + ": " + what + " at file offset " + std::to_string(base_ + op_pos_));
  }

 private:
  const uint8_t* take(uint64_t n) {
    if (n > data_.size() - pos_)
      fail(path_, what_ + ": truncated pickle: the opcode at file offset " + std::to_string(base_ + op_pos_) +
                      " needs " + std::to_string(n) + " more bytes, " + std::to_string(data_.size() - pos_) +
                      " are left");
    const uint8_t* p = data_.data() + pos_;
    pos_ += size_t(n);
    return p;
  }
  uint8_t u8() { return *take(1); }
  std::string line() {
    const uint8_t* start = data_.data() + pos_;
    const void* nl = std::memchr(start, '\n', data_.size() - pos_);
    if (!nl) take(data_.size() - pos_ + 1);  // throws "truncated"
    size_t n = size_t(static_cast<const uint8_t*>(nl) - start);
    take(n + 1);
    return std::string(reinterpret_cast<const char*>(start), n);
  }

  void push(Value* v) { stack_.push_back(v); }
  size_t floor() const { return marks_.empty() ? 0 : marks_.back(); }
  Value* pop() {
    if (stack_.size() <= floor()) error("pickle stack underflow");
    Value* v = stack_.back();
    stack_.pop_back();
    return v;
  }
  Value* top() {
    if (stack_.size() <= floor()) error("pickle stack underflow");
    return stack_.back();
  }
  std::vector<Value*> pop_mark() {
    if (marks_.empty()) error("no MARK on the pickle stack");
    size_t m = marks_.back();
    marks_.pop_back();
    std::vector<Value*> items(stack_.begin() + std::ptrdiff_t(m), stack_.end());
    stack_.resize(m);
    return items;
  }
  Value* container(Value::Kind kind, const char* op) {
    Value* c = top();
    if (c->kind != kind) error(std::string(op) + " on a " + kind_name(c));
    return c;
  }
  void push_sequence(Value::Kind kind, std::vector<Value*> items) {
    Value* v = make(arena_, kind);
    v->items = std::move(items);
    push(v);
  }
  void push_int(int64_t i) {
    Value* v = make(arena_, Value::Kind::Int);
    v->i = i;
    push(v);
  }
  void push_long(uint64_t n) {
    const uint8_t* p = take(n);
    if (n <= 8) {
      uint64_t u = n ? le(p, int(n)) : 0;
      if (n && n < 8 && (p[n - 1] & 0x80)) u |= ~uint64_t(0) << (8 * n);  // sign-extend
      push_int(int64_t(u));
      return;
    }
    Value* v = make(arena_, Value::Kind::BigInt);
    v->s.assign(reinterpret_cast<const char*>(p), n);
    push(v);
  }
  void push_text(Value::Kind kind, uint64_t n) {
    const uint8_t* p = take(n);
    Value* v = make(arena_, kind);
    v->s.assign(reinterpret_cast<const char*>(p), size_t(n));
    push(v);
  }
  void push_global(std::string name) {
    Value* v = make(arena_, Value::Kind::Global);
    v->s = std::move(name);
    push(v);
  }
  Value* memo_get(uint32_t key) {
    auto it = memo_.find(key);
    if (it == memo_.end()) error("memo key " + std::to_string(key) + " was never stored");
    return it->second;
  }
  Value* opaque(const std::string& name) {
    Value* v = make(arena_, Value::Kind::Opaque);
    v->s = name;
    return v;
  }

  Value* reduce(Value* fn, Value* args) {
    if (fn->kind != Value::Kind::Global) error("REDUCE on a " + kind_name(fn) + " instead of a global");
    if (args->kind != Value::Kind::Tuple)
      error("REDUCE with " + kind_name(args) + " arguments instead of a tuple");
    const std::string& name = fn->s;
    const std::vector<Value*>& a = args->items;
    if (name == "collections.OrderedDict") {
      if (!a.empty()) error("collections.OrderedDict called with arguments");
      return make(arena_, Value::Kind::Dict);
    }
    if (name == "torch._utils._rebuild_tensor_v2" || name == "torch._utils._rebuild_tensor")
      return rebuild_tensor(name, a);
    if (name == "torch._utils._rebuild_parameter" || name == "torch._utils._rebuild_parameter_with_state") {
      if (a.empty() || a[0]->kind != Value::Kind::Tensor) error(name + " expects a tensor");
      return a[0];
    }
    if (name == "torch.Size") {
      if (a.size() != 1 || a[0]->kind != Value::Kind::Tuple) error("torch.Size expects a tuple");
      return a[0];
    }
    if (name == "builtins.set" || name == "builtins.frozenset") return opaque("set");
    if (name == "_codecs.encode") return opaque("bytes");
    if (name == "torch.device" || name == "builtins.slice" || name == "builtins.complex" ||
        name == "builtins.bytearray")
      return opaque(name);
    error("disallowed global '" + name +
          "' would be called (REDUCE): only tensors, storages and plain "
          "containers are loaded");
  }

  Value* newobj(Value* cls, Value* args) {
    if (cls->kind != Value::Kind::Global) error("NEWOBJ on a " + kind_name(cls) + " instead of a global");
    if (args->kind != Value::Kind::Tuple)
      error("NEWOBJ with " + kind_name(args) + " arguments instead of a tuple");
    if (cls->s == "collections.OrderedDict") return make(arena_, Value::Kind::Dict);
    if (cls->s == "argparse.Namespace") return opaque(cls->s);
    if (cls->s == "builtins.set" || cls->s == "builtins.frozenset") return opaque("set");
    error("disallowed global '" + cls->s + "' would be instantiated (NEWOBJ)");
  }

  // _rebuild_tensor(storage, offset, size, stride) and _rebuild_tensor_v2(..., requires_grad, hooks[, meta]).
  Value* rebuild_tensor(const std::string& name, const std::vector<Value*>& a) {
    using K = Value::Kind;
    if (a.size() < 4 || a[0]->kind != K::Storage || a[1]->kind != K::Int || a[2]->kind != K::Tuple ||
        a[3]->kind != K::Tuple)
      error(name + " expects (storage, offset, size tuple, stride tuple, ...)");
    Value* t = make(arena_, K::Tensor);
    t->tensor_storage = a[0];
    t->offset = a[1]->i;
    for (auto [src, dst] : {std::pair{a[2], &t->sizes}, std::pair{a[3], &t->strides}}) {
      for (Value* v : src->items) {
        if (v->kind != K::Int) error(name + " expects integer sizes and strides");
        dst->push_back(v->i);
      }
    }
    if (t->sizes.size() != t->strides.size())
      error(name + " got " + std::to_string(t->sizes.size()) + " sizes but " +
            std::to_string(t->strides.size()) + " strides");
    return t;
  }

  Arena& arena_;
  Bytes data_;
  size_t pos_ = 0, op_pos_ = 0;
  uint64_t base_;
  const std::string& path_;
  std::string what_;
  PersistentLoad persistent_load_;
  std::vector<Value*> stack_;
  std::vector<size_t> marks_;
  std::unordered_map<uint32_t, Value*> memo_;
};

// ---- storages and tensors -------------------------------------------------------------------------------

// Persistent ids ('storage', <torch.*Storage>, key, location, numel[, (view_key, offset, numel) | None]).
class StorageTable {
 public:
  StorageTable(Arena& arena, const std::string& path) : arena_(arena), path_(path) {}

  Value* persistent_load(Value* pid, uint64_t at) {
    using K = Value::Kind;
    auto bad = [&](const std::string& what) {
      fail(path_, "persistent id at file offset " + std::to_string(at) + ": " + what);
    };
    if (pid->kind != K::Tuple || pid->items.empty() || pid->items[0]->kind != K::Str)
      bad("expected a tuple starting with a string, got a " + kind_name(pid));
    const auto& f = pid->items;
    if (f[0]->s != "storage") bad("unsupported kind '" + f[0]->s + "' (only storages are loaded)");
    if (f.size() != 5 && f.size() != 6)
      bad("a storage id has 5 or 6 fields, got " + std::to_string(f.size()));
    if (f[1]->kind != K::Global) bad("the storage type is a " + kind_name(f[1]) + ", not a global");
    const StorageType* type = storage_type(f[1]->s);
    if (!type) bad("unknown storage type '" + f[1]->s + "'");
    std::string key = f[2]->kind == K::Str ? f[2]->s : f[2]->kind == K::Int ? std::to_string(f[2]->i) : "";
    if (f[2]->kind != K::Str && f[2]->kind != K::Int) bad("the storage key is a " + kind_name(f[2]));
    if (f[4]->kind != K::Int || f[4]->i < 0) bad("the storage size is not a non-negative integer");
    auto& ref = by_key_[key];
    if (!ref) {
      ref = std::make_unique<StorageRef>();
      ref->key = key;
      ref->type = type;
    } else if (ref->type != type) {
      bad("storage '" + key + "' is saved as both " + ref->type->name + " and " + type->name);
    }
    Value* v = make(arena_, K::Storage);
    v->storage = ref.get();
    if (f.size() == 6 && f[5]->kind != K::None) {  // a legacy view of part of the root storage
      const auto& m = f[5]->items;
      if (f[5]->kind != K::Tuple || m.size() != 3 || m[1]->kind != K::Int || m[2]->kind != K::Int ||
          m[1]->i < 0 || m[2]->i < 0)
        bad("malformed storage view metadata");
      v->view_offset = m[1]->i;
      v->view_numel = m[2]->i;
    }
    return v;
  }

  StorageRef* find(const std::string& key) {
    auto it = by_key_.find(key);
    return it == by_key_.end() ? nullptr : it->second.get();
  }

 private:
  Arena& arena_;
  const std::string& path_;
  std::unordered_map<std::string, std::unique_ptr<StorageRef>> by_key_;
};

// Expanded (stride-0) tensors may hold more elements than their storage; beyond this many we refuse
// rather than let a malformed file allocate without bound.
constexpr int64_t kMaxExpandedNumel = int64_t(1) << 26;

Tensor materialize(const Value& t, const std::string& name, const std::string& path,
                   const std::function<void(StorageRef&)>& resolve) {
  const Value& sv = *t.tensor_storage;
  StorageRef& ref = *sv.storage;
  auto bad = [&](const std::string& what) { fail(path, "tensor '" + name + "': " + what); };
  if (!ref.type->gather) bad(std::string("unsupported dtype (") + ref.type->name + ")");
  if (!ref.loaded) resolve(ref);
  if (!ref.loaded) bad("storage '" + ref.key + "' has no data in the file");
  int64_t avail = ref.numel;
  const uint8_t* base = ref.bytes;
  if (sv.view_numel >= 0) {
    if (sv.view_offset > ref.numel || sv.view_numel > ref.numel - sv.view_offset)
      bad("its storage view [" + std::to_string(sv.view_offset) + ", +" + std::to_string(sv.view_numel) +
          ") lies outside storage '" + ref.key + "' of " + std::to_string(ref.numel) + " elements");
    base += sv.view_offset * ref.type->size;
    avail = sv.view_numel;
  }
  const Shape& sizes = t.sizes;
  const Shape& strides = t.strides;
  const std::string layout = "size " + shape_str(sizes) + ", stride " + shape_str(strides) + " and offset " +
                             std::to_string(t.offset);
  int64_t numel = 1, last = t.offset;
  bool overflow = t.offset < 0;
  for (size_t d = 0; d < sizes.size(); ++d) {
    if (sizes[d] < 0 || strides[d] < 0) bad("negative size or stride: " + layout);
    overflow = overflow || __builtin_mul_overflow(numel, sizes[d], &numel);
  }
  if (overflow) bad("invalid " + layout);
  const DType out_dtype = ref.type->dtype;
  if (numel == 0) return empty(sizes, out_dtype);
  for (size_t d = 0; d < sizes.size(); ++d) {
    int64_t step;
    overflow = overflow || __builtin_mul_overflow(sizes[d] - 1, strides[d], &step) ||
               __builtin_add_overflow(last, step, &last);
  }
  if (overflow || last >= avail)
    bad("storage '" + ref.key + "' is too small: " + layout + " need " +
        (overflow ? std::string("more than 2^63") : std::to_string(last + 1)) + " elements, it holds " +
        std::to_string(avail));
  if (numel > avail && numel > kMaxExpandedNumel)
    bad("expanded tensor of " + std::to_string(numel) + " elements from a storage of " +
        std::to_string(avail) + " is too large");
  Tensor out = empty(sizes, out_dtype);
  ref.type->gather(out.raw_data(), base, t.offset, sizes, strides, numel);
  if (out_dtype == DType::Bool) {
    const uint8_t* values = out.data<uint8_t>();
    for (int64_t k = 0; k < numel; ++k)
      if (values[k] > 1) bad("a bool element holds the byte " + std::to_string(values[k]));
  }
  return out;
}

// ---- from the unpickled object to name -> tensor --------------------------------------------------------

std::string key_text(const Value* k) {
  if (k->kind == Value::Kind::Str) return k->s;
  if (k->kind == Value::Kind::Int) return std::to_string(k->i);
  return "<" + kind_name(k) + " key>";
}

std::map<std::string, Tensor> collect(const Value* root, const std::string& path, CheckpointInfo& info,
                                      const std::function<void(StorageRef&)>& resolve) {
  using K = Value::Kind;
  if (root->kind != K::Dict)
    fail(path,
         "expected a dict of tensors (a state_dict) at the top of the checkpoint, got a " + kind_name(root));
  const Value* sd = root;
  for (const char* name : {"state_dict", "model"}) {
    for (size_t k = 0; k < root->items.size(); k += 2) {
      const Value* key = root->items[k];
      if (key->kind == K::Str && key->s == name && root->items[k + 1]->kind == K::Dict)
        sd = root->items[k + 1];
    }
    if (sd != root) {
      info.container = name;
      break;
    }
  }
  if (sd != root) {
    for (size_t k = 0; k < root->items.size(); k += 2)
      if (root->items[k + 1] != sd)
        info.skipped.push_back(key_text(root->items[k]) + " (" + kind_name(root->items[k + 1]) + ")");
  }
  std::map<std::string, Tensor> out;
  std::map<std::string, std::string> origin;  // stripped name -> key in the file
  for (size_t k = 0; k < sd->items.size(); k += 2) {
    const std::string name = key_text(sd->items[k]);
    const Value* v = sd->items[k + 1];
    if (v->kind != K::Tensor) {
      info.skipped.push_back(name + " (" + kind_name(v) + ")");
      continue;
    }
    std::string stripped = name;
    if (stripped.starts_with("module.")) {
      stripped.erase(0, 7);
      info.had_module_prefix = true;
    }
    auto [it, fresh] = origin.emplace(stripped, name);
    if (!fresh && it->second != name)
      fail(path, "keys '" + it->second + "' and '" + name + "' collide once 'module.' is stripped");
    out[stripped] = materialize(*v, name, path, resolve);
  }
  return out;
}

std::map<std::string, Tensor> load_zip(Bytes file, const std::string& path, CheckpointInfo& info) {
  info.format = "zip";
  ZipArchive zip(file, path);
  const ZipEntry* pkl = nullptr;
  for (const ZipEntry& e : zip.entries()) {
    std::string_view n = e.name;
    if (n.ends_with("/data.pkl") && n.find('/') == n.size() - 9) {
      pkl = &e;
      break;
    }
  }
  if (!pkl) fail(path, "the zip archive has no '<prefix>/data.pkl': not a torch.save checkpoint");
  const std::string prefix = pkl->name.substr(0, pkl->name.size() - 9);
  if (const ZipEntry* order = zip.find(prefix + "/byteorder")) {
    auto [bytes, at] = zip.read(*order);
    std::string text(bytes.begin(), bytes.end());
    while (!text.empty() && std::isspace(static_cast<unsigned char>(text.back()))) text.pop_back();
    if (text == "big") fail(path, "the checkpoint is big-endian (byteorder 'big'), which is not supported");
    if (text != "little") fail(path, "unknown byteorder '" + text + "'");
  }
  Arena arena;
  StorageTable storages(arena, path);
  auto [pickle, at] = zip.read(*pkl);
  Unpickler unpickler(arena, pickle, at, path, pkl->name,
                      [&](Value* pid, uint64_t off) { return storages.persistent_load(pid, off); });
  const Value* root = unpickler.load();
  auto resolve = [&](StorageRef& ref) {
    const std::string name = prefix + "/data/" + ref.key;
    const ZipEntry* e = zip.find(name);
    if (!e) fail(path, "storage '" + ref.key + "' is missing from the archive (no entry '" + name + "')");
    Bytes bytes = zip.read(*e).first;
    if (bytes.size() % uint64_t(ref.type->size))
      fail(path, "storage '" + ref.key + "' has " + std::to_string(bytes.size()) +
                     " bytes, not a multiple of " + std::to_string(ref.type->size));
    ref.bytes = bytes.data();
    ref.numel = int64_t(bytes.size() / uint64_t(ref.type->size));
    ref.loaded = true;
  };
  return collect(root, path, info, resolve);
}

// torch's legacy magic number 0x1950a86a20f9469cfc6c as LONG1 bytes (little-endian two's complement).
constexpr std::string_view kLegacyMagic("\x6C\xFC\x9C\x46\xF9\x20\x6A\xA8\x50\x19", 10);

std::map<std::string, Tensor> load_legacy(Bytes file, const std::string& path, CheckpointInfo& info) {
  info.format = "legacy";
  Arena arena;
  StorageTable storages(arena, path);
  size_t pos = 0;
  auto next = [&](const std::string& what, PersistentLoad pl = {}) {
    Unpickler u(arena, file.subspan(pos), pos, path, what, std::move(pl));
    Value* v = u.load();
    pos += u.consumed();
    return v;
  };
  const Value* magic = next("magic number pickle");
  if (magic->kind != Value::Kind::BigInt || magic->s != kLegacyMagic)
    fail(path,
         "not a PyTorch checkpoint: a pickle without torch's magic number (neither a zip archive nor a "
         "legacy torch.save file)");
  const Value* version = next("protocol version pickle");
  if (version->kind != Value::Kind::Int || version->i != 1001)
    fail(path, "unsupported legacy protocol version (expected 1001)");
  const Value* sys_info = next("sys_info pickle");
  if (sys_info->kind != Value::Kind::Dict) fail(path, "malformed sys_info (not a dict)");
  for (size_t k = 0; k < sys_info->items.size(); k += 2) {
    const Value* key = sys_info->items[k];
    const Value* v = sys_info->items[k + 1];
    if (key->kind == Value::Kind::Str && key->s == "little_endian" && !(v->kind == Value::Kind::Bool && v->i))
      fail(path, "the checkpoint is big-endian (little_endian false), which is not supported");
  }
  const Value* root =
      next("object pickle", [&](Value* pid, uint64_t off) { return storages.persistent_load(pid, off); });
  const Value* keys = next("storage key list pickle");
  if (keys->kind != Value::Kind::List) fail(path, "malformed storage key list (not a list)");
  for (const Value* key : keys->items) {
    if (key->kind != Value::Kind::Str)
      fail(path, "malformed storage key list (a " + kind_name(key) + " key)");
    StorageRef* ref = storages.find(key->s);
    if (!ref) fail(path, "storage '" + key->s + "' is listed but no tensor refers to it");
    const std::string what = "truncated storage '" + key->s + "' at file offset " + std::to_string(pos);
    if (file.size() - pos < 8) fail(path, what + ": its element count is missing");
    uint64_t count = le(file.data() + pos, 8);
    const uint64_t esize = uint64_t(ref->type->size), left = file.size() - pos - 8;
    if (count > left / esize)
      fail(path, what + ": " + std::to_string(count) + " elements of " + std::to_string(esize) + " bytes, " +
                     std::to_string(left) + " bytes left");
    ref->bytes = file.data() + pos + 8;
    ref->numel = int64_t(count);
    ref->loaded = true;
    pos += 8 + size_t(count * esize);
  }
  return collect(root, path, info, [](StorageRef&) {});
}

}  // namespace

std::map<std::string, Tensor> load_pytorch_checkpoint(const std::string& path, CheckpointInfo* info) {
  CheckpointInfo local;
  CheckpointInfo& out = info ? *info : local;
  out = CheckpointInfo{};
  const std::vector<uint8_t> data = read_file(path, "load_pytorch_checkpoint");
  const Bytes file(data);
  if (file.size() >= 4 && file[0] == 'P' && file[1] == 'K' && (file[2] == 3 || file[2] == 5))
    return load_zip(file, path, out);
  if (!file.empty() && file[0] == 0x80) return load_legacy(file, path, out);  // pickle PROTO
  if (file.size() >= 262 && std::memcmp(file.data() + 257, "ustar", 5) == 0)
    fail(path, "tar-format checkpoints (torch < 0.4) are not supported");
  fail(path, file.empty() ? "the file is empty"
                          : "not a PyTorch checkpoint: neither a zip archive nor a legacy torch.save pickle");
}

std::map<std::string, Tensor> load_checkpoint(const std::string& path, CheckpointInfo* info) {
  uint8_t head[9] = {};
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0)
    throw std::runtime_error("[load_checkpoint] '" + path + "': cannot open: " + std::strerror(errno));
  struct stat st {};
  const bool stat_ok = ::fstat(fd, &st) == 0;
  const ssize_t got = ::pread(fd, head, sizeof head, 0);
  ::close(fd);
  const uint64_t header_len = le(head, 8);
  if (stat_ok && got == ssize_t(sizeof head) && head[8] == '{' && header_len <= uint64_t(st.st_size) - 8) {
    if (info) {
      *info = CheckpointInfo{};
      info->format = "safetensors";
    }
    return load_safetensors(path);
  }
  return load_pytorch_checkpoint(path, info);
}

}  // namespace depthmot::core::io
