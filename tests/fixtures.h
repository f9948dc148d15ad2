#pragma once
// PyTorch-generated test fixtures and a tensor comparison helper for Catch2 tests.
//
// A fixture is tests/fixtures/<name>.safetensors, written by a script in tools/fixtures/ (run from the
// repo root with /usr/bin/python3; the files are committed, CI never runs Python). Keys follow
// `<case>.<tensor>`, e.g. `c0.input`, `c0.weight`, `c0.out`, `c0.grad_out`, `c0.grad_input`; per-case
// integer parameters are an int64 tensor `c0.params` whose layout the test documents.

#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "core/tensor.h"
#include "nn/module.h"

namespace depthmot::testing {

using Fixture = std::map<std::string, core::Tensor>;

/// Loads DEPTHMOT_FIXTURE_DIR "/" name ".safetensors". Throws std::runtime_error naming the path (and how
/// to regenerate it) when the file is missing, and the loader's errors when it is corrupt.
Fixture load_fixture(const std::string& name);

/// fixture.at(key), but an absent key throws std::out_of_range naming it and listing the nearby keys
/// (those of the same case, or else the closest by edit distance).
core::Tensor fixture_tensor(const Fixture& fixture, const std::string& key);

/// Catch2 REQUIRE that `actual` and `expected` have equal shapes and that every element satisfies
/// |actual - expected| <= atol + rtol * |expected| (compared in double; dtypes may differ; NaN never
/// matches). On failure INFO shows the worst element: its index, both values, the difference, the
/// tolerance there, and how many elements fail.
/// REQUIRE max |a - b| <= rel * max |b| + atol over all elements (a norm-wise check, compared in double).
void require_rel_close(const core::Tensor& a, const core::Tensor& b, double rel = 1e-5, double atol = 1e-7);
void require_close(const core::Tensor& actual, const core::Tensor& expected, double rtol, double atol);

/// A fresh, empty folder under the system temp directory ("depthmot_<tag>_<pid>"), removed with its
/// contents when the object goes out of scope.
struct TempDir {
  std::filesystem::path path;
  explicit TempDir(const std::string& tag);
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  /// path / name as a string.
  std::string file(const std::string& name) const;
  /// Writes `text` to path / name (creating parent folders) and returns that path.
  std::string write(const std::string& name, const std::string& text) const;
};

/// Converts every floating parameter and buffer of `m` to float64 in place: the layers keep handles to the
/// same TensorImpl, so swapping its storage retypes them too (nn::Module has no to(dtype) yet).
void module_to_float64(nn::Module& m);

/// What a tool run printed and returned.
struct ToolRun {
  int exit_code = -1;  // the process's exit status; 128 + N when killed by signal N
  std::string out, err;
  bool killed = false;  // by ToolRunOptions::kill_after_ms
  double ms = 0;        // wall time
};

struct ToolRunOptions {
  double kill_after_ms = -1;  // >= 0: SIGKILL the tool this long after its start, if it still runs
  // Polled every half millisecond while the tool runs: once it returns true, SIGKILL the tool
  // kill_delay_ms later.
  std::function<bool()> kill_when;
  double kill_delay_ms = 0;
  uint64_t file_size_limit = 0;  // > 0: RLIMIT_FSIZE in bytes, SIGXFSZ ignored (a write past it: EFBIG)
  // Non-empty: run `launcher[0] launcher[1..] <tool> args` instead (e.g. mpirun -np 2), by absolute path.
  std::vector<std::string> launcher;
  std::vector<std::pair<std::string, std::string>> env;  // set in the child before exec
};

/// Runs DEPTHMOT_BIN_DIR "/" tool with `args` (no shell: arguments are passed as they are), stdin from
/// /dev/null, and returns its exit status and captured stdout / stderr.
ToolRun run_tool(const std::string& tool, const std::vector<std::string>& args,
                 const ToolRunOptions& options = {});

}  // namespace depthmot::testing
