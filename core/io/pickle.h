#pragma once
// Internal to the torch.save reader (core/io/pth.cpp): a bounds-checked unpickler for the protocol-2
// opcodes torch.save emits (see core/io/pth.h for the list), that never executes anything. Not a public
// API: everything lives in depthmot::core::io::detail.

#include <cstdint>
#include <deque>
#include <functional>
#include <string>
#include <vector>

#include "core/io/zip.h"
#include "core/shape.h"

namespace depthmot::core::io::detail {

/// One saved storage (defined by the checkpoint loader, pth.cpp); pickled values only point at it.
struct StorageRef;

/// An unpickled value. Values live in an Arena and point at each other with raw pointers, so cyclic or
/// deeply nested garbage can neither leak nor overflow the stack on destruction.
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
  // Tensor (from _rebuild_tensor[_v2]): the Storage value, element offset, sizes and strides.
  Value* tensor_storage = nullptr;
  int64_t offset = 0;
  Shape sizes, strides;
};

/// Owns every Value of one checkpoint (a deque: pointers stay valid as it grows).
using Arena = std::deque<Value>;

/// A new Value of `kind` (all other fields default) in `arena`.
inline Value* make(Arena& arena, Value::Kind kind) {
  arena.emplace_back();
  arena.back().kind = kind;
  return &arena.back();
}

/// Python's type name of v ("NoneType", "bool", "int", "float", "str", "bytes", "tuple", "list", "dict",
/// "set", "storage", "tensor"); globals and opaque objects give their qualified name.
std::string kind_name(const Value* v);

/// Called on BINPERSID with the popped persistent id and the opcode's file offset; returns the value to
/// push (or throws).
using PersistentLoad = std::function<Value*(Value* pid, uint64_t file_offset)>;

/// What unpickle() read: the object (the value STOP popped) and the bytes consumed up to and including STOP.
struct Unpickled {
  Value* value;
  size_t consumed;
};

/// Unpickles one pickle from the start of `data`, which begins at byte `file_offset` of the file at `path`
/// (both only for error messages); `what` names the pickle (e.g. "archive/data.pkl"). Bytes after STOP are
/// not read. A GLOBAL yields an inert Global value; only the allowlist documented in pth.h may be called
/// (REDUCE: collections.OrderedDict, torch._utils._rebuild_tensor[_v2] -> Tensor values,
/// _rebuild_parameter[_with_state], torch.Size, and inert constructors -> Opaque values) or instantiated
/// (NEWOBJ: OrderedDict, argparse.Namespace, set / frozenset). BINPERSID calls `persistent_load`.
/// Throws (via fail) "<what>: truncated pickle: the opcode at file offset N needs ...", and
/// "<what>: <problem> at file offset N" for an unknown opcode (naming its byte), an unsupported protocol,
/// a disallowed global (naming it), stack underflow, a missing MARK or memo key, an opcode applied to the
/// wrong kind of value, malformed _rebuild_tensor arguments, or a persistent id without `persistent_load`.
Unpickled unpickle(Arena& arena, Bytes data, uint64_t file_offset, const std::string& path, std::string what,
                   PersistentLoad persistent_load = {});

}  // namespace depthmot::core::io::detail
