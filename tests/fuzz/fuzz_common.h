#pragma once
// Shared by the libFuzzer targets of tests/fuzz (one target per reader, see docs/reliability.md, "Fuzzing").
//
// Readers that take a path get the input through a scratch folder of this process (in /dev/shm when it
// exists, so nothing touches the disk), created on first use and removed at exit. Expected errors (the
// std::runtime_error / std::invalid_argument a reader throws for bad input) are caught by the targets with
// expect_errors(); anything else escapes: a crash, a sanitizer report, an uncaught exception of another
// type (std::bad_alloc, std::out_of_range, std::length_error, ...), a leak, a timeout or an allocation
// beyond -malloc_limit_mb is a finding.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>

namespace depthmot::fuzz {

/// This process's scratch folder ("/dev/shm/depthmot-fuzz-<pid>", or under the system temp folder).
inline const std::filesystem::path& scratch_dir() {
  struct Dir {
    std::filesystem::path path;
    Dir() {
      std::error_code ec;
      const std::filesystem::path base =
          std::filesystem::is_directory("/dev/shm", ec) ? "/dev/shm" : std::filesystem::temp_directory_path();
      path = base / ("depthmot-fuzz-" + std::to_string(::getpid()));
      std::filesystem::create_directories(path);
    }
    ~Dir() {
      std::error_code ec;
      std::filesystem::remove_all(path, ec);
    }
  };
  static const Dir dir;
  return dir.path;
}

/// Writes `size` bytes at `data` to `relative` inside the scratch folder (parent folders created) and
/// returns its path.
inline std::string write_scratch(const std::string& relative, const uint8_t* data, size_t size) {
  const std::filesystem::path p = scratch_dir() / relative;
  std::filesystem::create_directories(p.parent_path());
  std::FILE* f = std::fopen(p.c_str(), "wb");
  if (!f) throw std::logic_error("cannot create " + p.string());  // not an input problem: escapes
  if (size > 0 && std::fwrite(data, 1, size, f) != size) {
    std::fclose(f);
    throw std::logic_error("cannot write " + p.string());
  }
  std::fclose(f);
  return p.string();
}

inline std::string write_scratch(const std::string& relative, std::string_view text) {
  return write_scratch(relative, reinterpret_cast<const uint8_t*>(text.data()), text.size());
}

/// Runs `read`, swallowing the errors a reader documents for bad input; an empty message is a finding too
/// (every error must say what is wrong).
template <class Read>
void expect_errors(Read&& read) {
  auto check = [](const std::exception& e) {
    if (std::string_view(e.what()).empty()) throw std::logic_error("reader threw an empty message");
  };
  try {
    read();
  } catch (const std::invalid_argument& e) {
    check(e);
  } catch (const std::runtime_error& e) {
    check(e);
  }
}

}  // namespace depthmot::fuzz
