#pragma once
// PyTorch checkpoints (torch.save files, `.pth` / `.pt`) read directly: no Python, nothing executed.
//
// Formats (detected from the content, never from the file name):
//   zip     torch >= 1.6's default: a ZIP archive with `<prefix>/data.pkl` (the pickled object),
//           `<prefix>/data/<key>` (each storage's raw little-endian bytes), `<prefix>/version` and maybe
//           `<prefix>/byteorder` ("little"; "big" is refused). <prefix> is the archive's top folder, any
//           name. Entries must be STORED (method 0, what torch writes); compressed entries (e.g. an archive
//           re-zipped with deflate) are refused. Zip64 end records and extra fields are understood; CRC-32s
//           of the entries read are verified; encrypted and multi-disk archives are refused.
//   legacy  torch < 1.6, or `_use_new_zipfile_serialization=False`: consecutive pickles of the magic
//           number 0x1950a86a20f9469cfc6c, the protocol version 1001, a sys_info dict (little_endian must
//           be true), the object, and the sorted list of storage keys; then for each key an 8-byte little-
//           endian element count followed by the storage's raw bytes.
//   (The tar format of torch < 0.4 is not supported.)
//
// The pickle reader implements the opcodes of protocol 2 that torch.save emits (plus a few harmless
// neighbours from protocols 3-5: BINBYTES, SHORT_BINBYTES, BINBYTES8, SHORT_BINUNICODE, BINUNICODE8,
// STACK_GLOBAL, MEMOIZE, FRAME, EMPTY_SET, ADDITEMS, FROZENSET, LONG4). Storages are persistent ids
// `('storage', <torch.*Storage global>, key, location, numel[, view_metadata])`; the location ("cpu",
// "cuda:0", ...) is ignored. A GLOBAL merely names something and is kept as an inert value; only an
// allowlist may be called (REDUCE) or instantiated (NEWOBJ): collections.OrderedDict,
// torch._utils._rebuild_tensor_v2 / _rebuild_tensor / _rebuild_parameter / _rebuild_parameter_with_state,
// and the inert constructors torch.device, torch.Size, builtins.set / frozenset / slice / complex /
// bytearray, _codecs.encode and argparse.Namespace (their results are opaque values). Calling anything
// else is an error naming it.
//
// Accepted layouts: a bare state_dict (dict / OrderedDict name -> tensor), or a dict whose 'state_dict'
// (FairMOT's `{'epoch', 'state_dict'[, 'optimizer']}`) or else 'model' entry is such a dict. Its keys lose a
// leading "module." (torch.nn.DataParallel). Entries that are not tensors (at the top of a container dict,
// or inside the state dict) are ignored and listed in CheckpointInfo::skipped.
//
// Tensors come back as new contiguous tensors with requires_grad false (Parameters are plain tensors),
// honouring the storage offset, sizes and strides of each saved view (non-contiguous views, several
// tensors sharing one storage, 0-dim tensors). Dtypes: float32, float64, int64 as themselves; float16 and
// bfloat16 widen to Float32; int32, int16, int8 and uint8 widen to Int64; bool loads as Bool (bytes must be
// 0 or 1). Complex, quantized and other storages are refused when a returned tensor uses them.

#include <map>
#include <string>
#include <vector>

#include "core/tensor.h"

namespace depthmot::core::io {

/// What load_pytorch_checkpoint / load_checkpoint found besides the tensors.
struct CheckpointInfo {
  /// "zip" or "legacy" for torch.save files, "safetensors" from load_checkpoint on a safetensors file.
  std::string format;
  /// Non-tensor entries that were ignored, in file order, as "<key> (<type>)": e.g. "epoch (int)",
  /// "optimizer (dict)", "lr (float)", "device (torch.device)". Types: NoneType, bool, int, float, str,
  /// bytes, tuple, list, dict, set, storage, or the qualified name of an opaque object / global.
  std::vector<std::string> skipped;
  /// True when at least one key started with "module." (which was stripped).
  bool had_module_prefix = false;
  /// "state_dict" or "model" when the tensors were unwrapped from {'state_dict': ...} / {'model': ...},
  /// else "".
  std::string container;
};

/// Reads the state dict of the torch.save file at `path` (zip or legacy format, see above) into
/// name -> tensor, and fills *info when given (reset first). Throws std::runtime_error
/// "[load_pytorch_checkpoint] '<path>': ..." when the file is missing or unreadable, is neither a zip
/// archive nor a legacy pickle, is truncated (archive, pickle or storage), has a corrupt zip directory or a
/// CRC mismatch, holds an unknown pickle opcode (naming the byte and its file offset), calls a disallowed
/// global (naming it), has a tensor that does not fit its storage (offset + sum((size - 1) * stride) past
/// the end), an unsupported dtype, a compressed or encrypted zip entry, a big-endian byte order, keys that
/// collide once "module." is stripped, or no dict of tensors at the top. Malformed input never crashes:
/// every read is bounds-checked.
std::map<std::string, Tensor> load_pytorch_checkpoint(const std::string& path,
                                                      CheckpointInfo* info = nullptr);

/// Dispatch on content: a safetensors file (recognised by its header: an 8-byte length followed by '{')
/// goes to load_safetensors (names unchanged, info->format = "safetensors"), anything else to
/// load_pytorch_checkpoint. Throws their errors, or "[load_checkpoint] '<path>': ..." when the file
/// cannot be opened.
std::map<std::string, Tensor> load_checkpoint(const std::string& path, CheckpointInfo* info = nullptr);

}  // namespace depthmot::core::io
