#include "core/io/zip.h"

#include <array>
#include <stdexcept>
#include <string_view>

namespace depthmot::core::io::detail {

void fail(const std::string& path, const std::string& message) {
  throw std::runtime_error("[load_pytorch_checkpoint] '" + path + "': " + message);
}

uint32_t crc32(Bytes data) {
  static const std::array<uint32_t, 256> table = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  uint32_t c = 0xFFFFFFFFu;
  for (uint8_t b : data) c = table[(c ^ b) & 0xFF] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

std::pair<Bytes, uint64_t> ZipArchive::read(const ZipEntry& e) const {
  const std::string what = "zip entry '" + e.name + "'";
  if (e.flags & 1) fail(path_, what + " is encrypted, which is not supported");
  const uint64_t n = file_.size(), lo = e.local_offset;
  if (lo > n || n - lo < 30 || le(at(lo), 4) != 0x04034B50)
    fail(path_, "corrupt zip archive: " + what + " has no local header at offset " + std::to_string(lo));
  uint64_t name_len = le(at(lo + 26), 2), extra_len = le(at(lo + 28), 2);
  uint64_t data = lo + 30 + name_len + extra_len;
  if (data > n) fail(path_, "truncated zip archive: the local header of " + what + " runs past the end");
  if (std::string_view(reinterpret_cast<const char*>(at(lo + 30)), name_len) != e.name)
    fail(path_, "corrupt zip archive: the local header of " + what + " names another file");
  if (e.method == 8)
    fail(path_, what +
                    " is compressed (method 8, deflate), which is not supported: torch.save writes "
                    "uncompressed (stored) entries, so re-save the checkpoint with torch.save");
  if (e.method != 0)
    fail(path_, what + " uses compression method " + std::to_string(e.method) + ", which is not supported");
  if (e.csize != e.usize)
    fail(path_, "corrupt zip archive: stored " + what + " has different compressed and plain sizes");
  if (e.usize > n - data)
    fail(path_, "truncated zip archive: " + what + " needs bytes [" + std::to_string(data) + ", " +
                    std::to_string(data + e.usize) + ") but the file has " + std::to_string(n));
  Bytes bytes = file_.subspan(data, e.usize);
  if (crc32(bytes) != e.crc) fail(path_, "corrupt zip archive: CRC-32 mismatch in " + what);
  return {bytes, data};
}

void ZipArchive::corrupt(const std::string& what) const {
  fail(path_, "corrupt zip directory: " + what);
}

void ZipArchive::parse() {
  const uint64_t n = file_.size();
  if (n < 22) fail(path_, "truncated zip archive: no end of central directory record");
  uint64_t eocd = n, lowest = n > 22 + 0xFFFF ? n - 22 - 0xFFFF : 0;
  for (uint64_t pos = n - 22;; --pos) {
    if (le(at(pos), 4) == 0x06054B50 && pos + 22 + le(at(pos + 20), 2) <= n) {
      eocd = pos;
      break;
    }
    if (pos == lowest) break;
  }
  if (eocd == n) fail(path_, "truncated or corrupt zip archive: no end of central directory record");
  uint64_t disk = le(at(eocd + 4), 2), cd_disk = le(at(eocd + 6), 2);
  uint64_t count_disk = le(at(eocd + 8), 2), count = le(at(eocd + 10), 2);
  uint64_t cd_size = le(at(eocd + 12), 4), cd_offset = le(at(eocd + 16), 4);
  if (eocd >= 20 && le(at(eocd - 20), 4) == 0x07064B50) {  // zip64 locator
    uint64_t z = le(at(eocd - 20 + 8), 8);
    if (n < 56 || z > n - 56 || le(at(z), 4) != 0x06064B50)
      corrupt("the zip64 locator points to no zip64 end of central directory record");
    // A classic field holds its value unless saturated; then the zip64 record has it. Both must agree.
    auto merge = [&](uint64_t& field, uint64_t saturated, uint64_t offset, int width) {
      uint64_t wide = le(at(z + offset), width);
      if (field != saturated && field != wide) corrupt("the zip64 and classic end records disagree");
      field = wide;
    };
    merge(disk, 0xFFFF, 16, 4);
    merge(cd_disk, 0xFFFF, 20, 4);
    merge(count_disk, 0xFFFF, 24, 8);
    merge(count, 0xFFFF, 32, 8);
    merge(cd_size, 0xFFFFFFFF, 40, 8);
    merge(cd_offset, 0xFFFFFFFF, 48, 8);
  }
  if (disk != 0 || cd_disk != 0 || count_disk != count)
    fail(path_, "multi-disk zip archives are not supported");
  if (cd_offset > n || cd_size > n - cd_offset)
    corrupt("the central directory [" + std::to_string(cd_offset) + ", +" + std::to_string(cd_size) +
            ") lies outside the " + std::to_string(n) + "-byte file");
  if (count > cd_size / 46)
    corrupt(std::to_string(count) + " entries cannot fit in its " + std::to_string(cd_size) + " bytes");
  uint64_t pos = cd_offset, end = cd_offset + cd_size;
  for (uint64_t i = 0; i < count; ++i) {
    if (end - pos < 46 || le(at(pos), 4) != 0x02014B50)
      corrupt("entry " + std::to_string(i) + " at offset " + std::to_string(pos) + " has no header");
    ZipEntry e;
    e.flags = uint16_t(le(at(pos + 8), 2));
    e.method = uint16_t(le(at(pos + 10), 2));
    e.crc = uint32_t(le(at(pos + 16), 4));
    e.csize = le(at(pos + 20), 4);
    e.usize = le(at(pos + 24), 4);
    uint64_t name_len = le(at(pos + 28), 2), extra_len = le(at(pos + 30), 2),
             comment_len = le(at(pos + 32), 2);
    e.local_offset = le(at(pos + 42), 4);
    if (46 + name_len + extra_len + comment_len > end - pos)
      corrupt("entry " + std::to_string(i) + " runs past the end of the central directory");
    e.name.assign(reinterpret_cast<const char*>(at(pos + 46)), name_len);
    parse_zip64_extra(e, pos + 46 + name_len, extra_len);
    pos += 46 + name_len + extra_len + comment_len;
    index_.emplace(e.name, entries_.size());
    entries_.push_back(std::move(e));
  }
}

// The zip64 extended information (id 1) holds, in this order, the 64-bit values of the fields whose
// 32-bit slots are saturated.
void ZipArchive::parse_zip64_extra(ZipEntry& e, uint64_t p, uint64_t len) {
  const uint64_t end = p + len;
  while (end - p >= 4) {
    uint64_t id = le(at(p), 2), size = le(at(p + 2), 2);
    if (size > end - p - 4) corrupt("entry '" + e.name + "' has a malformed extra field");
    if (id == 1) {
      uint64_t q = p + 4, stop = q + size;
      for (uint64_t* field : {&e.usize, &e.csize, &e.local_offset}) {
        if (*field != 0xFFFFFFFFu) continue;
        if (stop - q < 8) corrupt("entry '" + e.name + "' has a short zip64 extra field");
        *field = le(at(q), 8);
        q += 8;
      }
    }
    p += 4 + size;
  }
}

}  // namespace depthmot::core::io::detail
