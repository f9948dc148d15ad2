#include "core/io/image_header.h"

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <stdexcept>

namespace depthmot::core::io {

namespace {

uint32_t be16(const unsigned char* p) {
  return uint32_t(p[0]) << 8 | p[1];
}
uint32_t be32(const unsigned char* p) {
  return uint32_t(p[0]) << 24 | uint32_t(p[1]) << 16 | uint32_t(p[2]) << 8 | p[3];
}
uint32_t le32(const unsigned char* p) {
  return uint32_t(p[3]) << 24 | uint32_t(p[2]) << 16 | uint32_t(p[1]) << 8 | p[0];
}

bool jpeg_size(std::ifstream& f, ImageSize* size) {
  unsigned char b[8];
  for (int guard = 0; guard < 100000; ++guard) {
    int c = f.get();
    if (c != 0xFF) return false;  // each segment starts with a marker
    while (c == 0xFF) c = f.get();
    if (c == EOF) return false;
    if (c == 0xD8 || c == 0x01 || (c >= 0xD0 && c <= 0xD7)) continue;  // no length
    if (c == 0xD9 || c == 0xDA) return false;                          // no frame header before the scan
    if (!f.read(reinterpret_cast<char*>(b), 2)) return false;
    const uint32_t len = be16(b);
    if (len < 2) return false;
    const bool sof = c >= 0xC0 && c <= 0xCF && c != 0xC4 && c != 0xC8 && c != 0xCC;
    if (sof) {
      if (len < 7 || !f.read(reinterpret_cast<char*>(b), 5)) return false;
      size->height = static_cast<int>(be16(b + 1));
      size->width = static_cast<int>(be16(b + 3));
      return true;
    }
    f.seekg(static_cast<std::streamoff>(len - 2), std::ios::cur);
  }
  return false;
}

}  // namespace

bool read_image_header(const std::string& path, ImageSize* size) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return false;
  unsigned char h[26] = {};
  f.read(reinterpret_cast<char*>(h), sizeof(h));
  const std::streamsize n = f.gcount();
  ImageSize s;
  static const unsigned char kPng[8] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
  if (n >= 24 && std::equal(kPng, kPng + 8, h) && std::equal(h + 12, h + 16, "IHDR")) {
    s.width = static_cast<int>(be32(h + 16));
    s.height = static_cast<int>(be32(h + 20));
  } else if (n >= 26 && h[0] == 'B' && h[1] == 'M') {
    if (le32(h + 14) == 12) {  // BITMAPCOREHEADER: 16-bit sizes
      s.width = h[18] | h[19] << 8;
      s.height = h[20] | h[21] << 8;
    } else {
      s.width = static_cast<int32_t>(le32(h + 18));
      s.height = std::abs(static_cast<int32_t>(le32(h + 22)));  // negative: top-down rows
    }
  } else if (n >= 2 && h[0] == 0xFF && h[1] == 0xD8) {
    f.clear();
    f.seekg(2);
    if (!jpeg_size(f, &s)) return false;
  } else {
    return false;
  }
  if (s.width <= 0 || s.height <= 0) return false;
  *size = s;
  return true;
}

void check_image_size(const std::string& path) {
  ImageSize s;
  if (!read_image_header(path, &s)) {
    std::ifstream f(path, std::ios::binary);
    if (!f) return;  // missing: the caller's decoder reports it
    unsigned char h[8] = {};
    f.read(reinterpret_cast<char*>(h), sizeof(h));
    const std::streamsize n = f.gcount();
    static const unsigned char kPng[8] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
    // A JPEG / PNG / BMP signature whose size cannot be read: the decoders are more lenient than
    // read_image_header (libjpeg skips junk before the frame header), so its size would go unchecked.
    if ((n >= 2 && h[0] == 0xFF && h[1] == 0xD8) || (n >= 2 && h[0] == 'B' && h[1] == 'M') ||
        (n == 8 && std::equal(kPng, kPng + 8, h)))
      throw std::runtime_error(path + ": a JPEG, PNG or BMP file whose header gives no valid image size");
    // Anything else would reach every decoder OpenCV has (DICOM, GDAL, EXR, TIFF, ...), whose sizes are
    // unchecked and some of which abort the process on a malformed file.
    throw std::runtime_error(path + ": not a JPEG, PNG or BMP image (the formats the loaders read)");
  }
  if (s.width > kMaxImageSide || s.height > kMaxImageSide)
    throw std::runtime_error(path + ": the image header says " + std::to_string(s.width) + " x " +
                             std::to_string(s.height) + " pixels, a side above the " +
                             std::to_string(kMaxImageSide) + " an image may have");
  if (int64_t(s.width) * s.height > kMaxImagePixels)
    throw std::runtime_error(path + ": the image header says " + std::to_string(s.width) + " x " +
                             std::to_string(s.height) + " pixels, more than the " +
                             std::to_string(kMaxImagePixels) + " (8192 x 8192) an image may have");
}

}  // namespace depthmot::core::io
