#pragma once
// Files the user keeps are written atomically: under a temporary name next to the target, then renamed
// into place. Readers never see a partial file, and a failed or abandoned write leaves an existing target
// untouched.
#include <cstddef>
#include <string>
#include <string_view>

namespace depthmot::core::io {

/// How an AtomicFile starts: `create_parents` makes missing parent folders; with `open = false` only the
/// temporary's name is reserved, for a writer that opens it itself (a video writer): commit() then syncs
/// and renames whatever that writer left there.
struct AtomicFileOptions {
  bool create_parents = true;
  bool open = true;
};

/// One atomic write. The constructor (optionally) creates missing parent folders and a fresh temporary file
/// ".<stem>.tmp.<pid>.<n><ext>" beside `path` (the extension is kept so that writers choosing a format by
/// name, such as a video writer, see the right one). write() appends; commit() flushes to disk, renames the
/// temporary over `path` and syncs the folder (best effort). Destroyed without commit(), the temporary is
/// removed. Failures throw std::runtime_error "path: reason (system message)" and remove the temporary.
class AtomicFile {
 public:
  explicit AtomicFile(std::string path, AtomicFileOptions options = {});
  AtomicFile(AtomicFile&& other) noexcept;
  AtomicFile& operator=(AtomicFile&&) = delete;
  AtomicFile(const AtomicFile&) = delete;
  ~AtomicFile();

  void write(const void* data, size_t size);
  void write(std::string_view text) { write(text.data(), text.size()); }
  void commit();
  /// Removes the temporary; the target is not touched. Safe to call more than once.
  void discard() noexcept;

  const std::string& path() const { return path_; }
  const std::string& temp_path() const { return temp_; }

 private:
  [[noreturn]] void fail(const std::string& what, int err);
  std::string path_, temp_;
  int fd_ = -1;
  bool done_ = false;
};

/// write_file_atomic(path, data): AtomicFile(path), write(data), commit().
void write_file_atomic(const std::string& path, std::string_view data);

}  // namespace depthmot::core::io
