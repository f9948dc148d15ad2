#include "core/io/pth.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string_view>
#include <unordered_map>
#include <utility>

#include "core/io/pickle.h"
#include "core/io/safetensors.h"
#include "core/io/zip.h"

namespace depthmot::core::io {
namespace detail {

// Copies the strided elements at base[offset + sum_k i_k * strides[k]] into out in row-major order.
using GatherFn = void (*)(void* out, const uint8_t* base, int64_t offset, const Shape& sizes,
                          const Shape& strides, int64_t numel);

struct StorageType {
  const char* name;
  int64_t size;     // bytes per element
  DType dtype;      // what it loads as
  GatherFn gather;  // null: a dtype we cannot hold (complex, quantized)
};

// One saved storage: its dtype from the persistent id, its bytes once known (declared in pickle.h).
struct StorageRef {
  std::string key;
  const StorageType* type = nullptr;
  bool loaded = false;
  const uint8_t* bytes = nullptr;
  int64_t numel = 0;  // elements present in the file
};

}  // namespace detail

namespace {

using detail::Arena;
using detail::Bytes;
using detail::fail;
using detail::kind_name;
using detail::le;
using detail::make;
using detail::PersistentLoad;
using detail::StorageRef;
using detail::StorageType;
using detail::unpickle;
using detail::Value;
using detail::ZipArchive;
using detail::ZipEntry;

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

// ---- storages and tensors -------------------------------------------------------------------------------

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
  // Appended rather than "<" + ... + " key>": GCC 12 warns falsely (-Wrestrict) on that inlined
  // concatenation.
  std::string text = "<";
  text += kind_name(k);
  text += " key>";
  return text;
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
  const Value* root = unpickle(arena, pickle, at, path, pkl->name, [&](Value* pid, uint64_t off) {
                        return storages.persistent_load(pid, off);
                      }).value;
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
    auto [v, consumed] = unpickle(arena, file.subspan(pos), pos, path, what, std::move(pl));
    pos += consumed;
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
  if (stat_ok && S_ISDIR(st.st_mode))
    throw std::runtime_error("[load_checkpoint] '" + path + "': is a directory, expected a checkpoint file");
  const uint64_t header_len = le(head, 8);
  if (stat_ok && got == ssize_t(sizeof head) && head[8] == '{' && header_len > uint64_t(st.st_size) - 8)
    throw std::runtime_error("[load_checkpoint] '" + path + "': a safetensors header of " +
                             std::to_string(header_len) + " bytes in a file of " +
                             std::to_string(st.st_size) + " bytes (truncated or corrupt)");
  if (stat_ok && got == ssize_t(sizeof head) && head[8] == '{') {
    if (info) {
      *info = CheckpointInfo{};
      info->format = "safetensors";
    }
    return load_safetensors(path);
  }
  return load_pytorch_checkpoint(path, info);
}

}  // namespace depthmot::core::io
