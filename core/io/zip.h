#pragma once
// Internal to the torch.save reader (core/io/pth.cpp): a bounds-checked reader for ZIP archives whose
// entries are STORED, plus the byte helpers shared by the checkpoint readers (zip.h, pickle.h, pth.cpp).
// Not a public API: everything lives in depthmot::core::io::detail.

#include <bit>
#include <cstdint>
#include <span>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

namespace depthmot::core::io::detail {

static_assert(std::endian::native == std::endian::little, "checkpoint I/O assumes a little-endian host");

/// A read-only view of (part of) a checkpoint file held in memory.
using Bytes = std::span<const uint8_t>;

/// Throws std::runtime_error "[load_pytorch_checkpoint] '<path>': <message>", the error of every problem
/// found in a torch.save file.
[[noreturn]] void fail(const std::string& path, const std::string& message);

/// The unsigned little-endian integer in the n (0..8) bytes at p. The caller checks that they exist.
inline uint64_t le(const uint8_t* p, int n) {
  uint64_t v = 0;
  for (int k = n - 1; k >= 0; --k) v = (v << 8) | p[k];
  return v;
}

/// The CRC-32 (ISO-HDLC, as ZIP uses it: polynomial 0xEDB88320 reflected, init and final xor 0xFFFFFFFF).
uint32_t crc32(Bytes data);

/// One central directory record; sizes and local_offset are already widened from a zip64 extra field.
struct ZipEntry {
  std::string name;
  uint16_t flags = 0, method = 0;
  uint32_t crc = 0;
  uint64_t csize = 0, usize = 0, local_offset = 0;
};

/// The central directory of a ZIP archive held in memory. `file` and `path` (used in error messages)
/// must outlive the archive; read() returns views into `file`.
class ZipArchive {
 public:
  /// Parses the end of central directory record (classic, or zip64 through its locator; the two must
  /// agree) and every central directory entry. Throws (via fail) "truncated zip archive: ...",
  /// "truncated or corrupt zip archive: no end of central directory record", "corrupt zip directory: ..."
  /// (records outside the file, entries that do not fit, malformed extra fields) or "multi-disk zip
  /// archives are not supported". Entry data is not looked at here.
  ZipArchive(Bytes file, const std::string& path) : file_(file), path_(path) { parse(); }

  /// All entries in central directory order.
  const std::vector<ZipEntry>& entries() const { return entries_; }
  /// The entry named exactly `name`, or null.
  const ZipEntry* find(const std::string& name) const {
    auto it = index_.find(name);
    return it == index_.end() ? nullptr : &entries_[it->second];
  }

  /// The bytes of the STORED entry `e` (CRC-checked) and their offset in the file. Throws (via fail) when
  /// the entry is encrypted, compressed (deflate or any other method), has no matching local header, or
  /// its data runs past the end of the file, or on a CRC-32 mismatch.
  std::pair<Bytes, uint64_t> read(const ZipEntry& e) const;

 private:
  const uint8_t* at(uint64_t offset) const { return file_.data() + offset; }
  [[noreturn]] void corrupt(const std::string& what) const;
  void parse();
  void parse_zip64_extra(ZipEntry& e, uint64_t p, uint64_t len);

  Bytes file_;
  const std::string& path_;
  std::vector<ZipEntry> entries_;
  std::unordered_map<std::string, size_t> index_;
};

}  // namespace depthmot::core::io::detail
