#include "core/io/pickle.h"

#include <bit>
#include <cstdio>
#include <cstring>
#include <unordered_map>
#include <utility>

namespace depthmot::core::io::detail {

// Python's type names, by Value::Kind; globals and opaque objects show their qualified name.
constexpr const char* kKindNames[] = {"NoneType", "bool",  "int",   "int",     "float",
                                      "str",      "bytes", "tuple", "list",    "dict",
                                      "set",      nullptr, nullptr, "storage", "tensor"};

namespace {
// A name from the file as an error message shows it: at most 100 bytes of it (a hostile file may hold a
// megabyte-long global name).
std::string clipped(const std::string& s) {
  return s.size() <= 120 ? s : s.substr(0, 100) + "... (" + std::to_string(s.size()) + " bytes)";
}
}  // namespace

std::string kind_name(const Value* v) {
  const char* name = kKindNames[size_t(v->kind)];
  return name ? name : clipped(v->s);
}

namespace {

// Python 2 module names (used by protocol 2) to their Python 3 spelling.
std::string normalize_global(std::string module, const std::string& name) {
  if (module == "__builtin__") module = "builtins";
  if (module == "copy_reg") module = "copyreg";
  return module + "." + name;
}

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
        Value* v = fresh(t->kind);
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
          if (marks_.size() == kMaxMarks)
            error("more than " + std::to_string(kMaxMarks) + " nested MARKs (no checkpoint nests this deep)");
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
          Value* v = fresh(Value::Kind::Float);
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
  // Every value of the pickle comes from here, so that a hostile file cannot grow the arena without bound
  // (a state_dict holds a few thousand values).
  Value* fresh(Value::Kind kind) {
    if (++values_ > kMaxValues)
      error("more than " + std::to_string(kMaxValues) + " values (no checkpoint holds this many)");
    return make(arena_, kind);
  }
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
    Value* v = fresh(kind);
    v->items = std::move(items);
    push(v);
  }
  void push_int(int64_t i) {
    Value* v = fresh(Value::Kind::Int);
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
    Value* v = fresh(Value::Kind::BigInt);
    v->s.assign(reinterpret_cast<const char*>(p), n);
    push(v);
  }
  void push_text(Value::Kind kind, uint64_t n) {
    const uint8_t* p = take(n);
    Value* v = fresh(kind);
    v->s.assign(reinterpret_cast<const char*>(p), size_t(n));
    push(v);
  }
  void push_global(std::string name) {
    Value* v = fresh(Value::Kind::Global);
    v->s = std::move(name);
    push(v);
  }
  Value* memo_get(uint32_t key) {
    auto it = memo_.find(key);
    if (it == memo_.end()) error("memo key " + std::to_string(key) + " was never stored");
    return it->second;
  }
  Value* opaque(const std::string& name) {
    Value* v = fresh(Value::Kind::Opaque);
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
      return fresh(Value::Kind::Dict);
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
    error("disallowed global '" + clipped(name) +
          "' would be called (REDUCE): only tensors, storages and plain "
          "containers are loaded");
  }

  Value* newobj(Value* cls, Value* args) {
    if (cls->kind != Value::Kind::Global) error("NEWOBJ on a " + kind_name(cls) + " instead of a global");
    if (args->kind != Value::Kind::Tuple)
      error("NEWOBJ with " + kind_name(args) + " arguments instead of a tuple");
    if (cls->s == "collections.OrderedDict") return fresh(Value::Kind::Dict);
    if (cls->s == "argparse.Namespace") return opaque(cls->s);
    if (cls->s == "builtins.set" || cls->s == "builtins.frozenset") return opaque("set");
    error("disallowed global '" + clipped(cls->s) + "' would be instantiated (NEWOBJ)");
  }

  // _rebuild_tensor(storage, offset, size, stride) and _rebuild_tensor_v2(..., requires_grad, hooks[, meta]).
  Value* rebuild_tensor(const std::string& name, const std::vector<Value*>& a) {
    using K = Value::Kind;
    if (a.size() < 4 || a[0]->kind != K::Storage || a[1]->kind != K::Int || a[2]->kind != K::Tuple ||
        a[3]->kind != K::Tuple)
      error(name + " expects (storage, offset, size tuple, stride tuple, ...)");
    Value* t = fresh(K::Tensor);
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
  static constexpr size_t kMaxMarks = 10000, kMaxValues = 2000000;
  size_t values_ = 0;
};

}  // namespace

Unpickled unpickle(Arena& arena, Bytes data, uint64_t file_offset, const std::string& path, std::string what,
                   PersistentLoad persistent_load) {
  Unpickler unpickler(arena, data, file_offset, path, std::move(what), std::move(persistent_load));
  Value* value = unpickler.load();
  return {value, unpickler.consumed()};
}

}  // namespace depthmot::core::io::detail
