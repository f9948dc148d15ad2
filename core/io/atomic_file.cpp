#include "core/io/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <utility>

namespace depthmot::core::io {

namespace fs = std::filesystem;

namespace {

std::atomic<unsigned long long> g_counter{0};

}  // namespace

AtomicFile::AtomicFile(std::string path, AtomicFileOptions options) : path_(std::move(path)) {
  const fs::path target(path_);
  std::error_code ec;
  if (options.create_parents && target.has_parent_path() && !fs::exists(target.parent_path(), ec)) {
    fs::create_directories(target.parent_path(), ec);
    if (ec) throw std::runtime_error(path_ + ": cannot create parent folder (" + ec.message() + ")");
  }
  if (fs::is_directory(target, ec))
    throw std::runtime_error(path_ + ": is a directory, expected a file path");
  // O_EXCL with a fresh counter: two writers of one process or of two processes never share a temporary.
  for (int attempt = 0;; ++attempt) {
    if (attempt == 1000)
      throw std::runtime_error(path_ + ": cannot create a temporary file beside it (1000 names taken)");
    const std::string name = "." + target.stem().string() + ".tmp." + std::to_string(::getpid()) + "." +
                             std::to_string(g_counter.fetch_add(1)) + target.extension().string();
    temp_ = (target.parent_path() / name).string();
    fd_ = ::open(temp_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd_ >= 0) break;
    if (errno != EEXIST) {
      const int err = errno;
      temp_.clear();
      throw std::runtime_error(path_ + ": cannot create temporary file (" + std::strerror(err) + ")");
    }
  }
  if (!options.open) {
    ::close(fd_);
    fd_ = -1;
  }
}

AtomicFile::AtomicFile(AtomicFile&& other) noexcept
    : path_(std::move(other.path_)), temp_(std::move(other.temp_)), fd_(other.fd_), done_(other.done_) {
  other.fd_ = -1;
  other.done_ = true;
}

AtomicFile::~AtomicFile() {
  discard();
}

void AtomicFile::discard() noexcept {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  if (!done_ && !temp_.empty()) ::unlink(temp_.c_str());
  done_ = true;
}

void AtomicFile::fail(const std::string& what, int err) {
  discard();
  throw std::runtime_error(path_ + ": " + what + " (" + std::strerror(err) + ")");
}

void AtomicFile::write(const void* data, size_t size) {
  if (done_ || fd_ < 0) throw std::logic_error(path_ + ": write after commit or without an open file");
  const char* p = static_cast<const char*>(data);
  for (size_t done = 0; done < size;) {
    const ssize_t n = ::write(fd_, p + done, size - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) fail("cannot write file", n < 0 ? errno : EIO);
    done += static_cast<size_t>(n);
  }
}

void AtomicFile::commit() {
  if (done_) throw std::logic_error(path_ + ": commit after commit or discard");
  if (fd_ < 0) {
    fd_ = ::open(temp_.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd_ < 0) fail("cannot reopen the temporary file", errno);
  }
  if (::fsync(fd_) != 0) fail("cannot write file", errno);
  const int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0) fail("cannot write file", errno);
  if (::rename(temp_.c_str(), path_.c_str()) != 0) fail("cannot write file", errno);
  done_ = true;
  // Makes the rename itself durable; best effort (some file systems refuse fsync on folders).
  const fs::path parent = fs::path(path_).parent_path();
  const int dir = ::open(parent.empty() ? "." : parent.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    ::fsync(dir);
    ::close(dir);
  }
}

void write_file_atomic(const std::string& path, std::string_view data) {
  AtomicFile f(path);
  f.write(data);
  f.commit();
}

}  // namespace depthmot::core::io
