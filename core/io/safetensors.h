#pragma once
// safetensors files: read and write name -> Tensor maps (the format of Hugging Face's `safetensors`).
//
// Layout: an unsigned 64-bit little-endian header length n, then n bytes of JSON
//   {"name": {"dtype": "F32", "shape": [2, 3], "data_offsets": [begin, end]}, ...,
//    "__metadata__": {"key": "value", ...}}
// (the writer pads it with spaces to a multiple of 8 bytes), then the data section: each tensor's elements
// in row-major order, little-endian, at [begin, end) counted from the start of the data section.
//
// Dtypes read: F32, F64, I64 and BOOL as themselves; F16 and BF16 widen to Float32 and I32 to Int64 on
// load (real checkpoints use them). Anything else (U8, I8, I16, U16, U32, U64, F8_*, ...) is refused,
// since we have no dtype to hold it. Dtypes written: Float32 -> F32, Float64 -> F64, Int64 -> I64,
// Bool -> BOOL.

#include <map>
#include <string>

#include "core/tensor.h"

namespace depthmot::core::io {

/// Reads every tensor of the safetensors file at `path` into new contiguous tensors (requires_grad false),
/// and its "__metadata__" into *metadata when given (cleared first; left empty when the file has none).
/// The header is checked strictly: valid JSON, every entry an object with exactly "dtype", "shape" (non-
/// negative integers) and "data_offsets" ([begin, end] inside the data section, spanning exactly
/// numel * element size bytes, overlapping no other tensor), metadata values strings; BOOL bytes must be
/// 0 or 1. Throws std::runtime_error naming the file ("[load_safetensors] '<path>': ...") when the file
/// cannot be read, is truncated, its header length runs past the end, its JSON is malformed (with the
/// byte position inside the header), a dtype is unknown or unsupported, or offsets are out of range,
/// overlapping or of the wrong size.
std::map<std::string, Tensor> load_safetensors(const std::string& path,
                                               std::map<std::string, std::string>* metadata = nullptr);

/// Reads only the header of the safetensors file at `path` and returns its "__metadata__" (empty when it
/// has none), with load_safetensors' checks of the header and its errors.
std::map<std::string, std::string> load_safetensors_metadata(const std::string& path);

/// Writes `tensors` (in key order; views and non-contiguous tensors are written as their contiguous
/// values, the autograd graph is ignored) and `metadata` to `path`, atomically: the bytes go to a
/// temporary file in the same directory, which is fsync'ed and renamed over `path`, so `path` holds
/// either its old contents or the complete new file, never a partial one. Throws std::invalid_argument
/// ("[save_safetensors] ...") for an undefined tensor or the reserved name "__metadata__", and
/// std::runtime_error naming the path when the file cannot be created or written (the temporary file is
/// removed, `path` is left untouched).
void save_safetensors(const std::string& path, const std::map<std::string, Tensor>& tensors,
                      const std::map<std::string, std::string>& metadata = {});

}  // namespace depthmot::core::io
