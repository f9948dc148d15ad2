#pragma once
// Image file headers read without decoding (no OpenCV: core does not link it), and the size limit every
// image loader checks before it lets OpenCV decode a file.
#include <cstdint>
#include <string>

namespace depthmot::core::io {

/// Image width and height in pixels.
struct ImageSize {
  int width = 0, height = 0;
};

/// Width and height from a JPEG (SOF marker), PNG (IHDR) or BMP (BITMAPINFOHEADER) header without decoding
/// the pixels; false when the file is missing, too short or of another format. EXIF orientation is
/// ignored (the stored size is returned).
bool read_image_header(const std::string& path, ImageSize* size);

/// The most pixels an image file may have (8192 x 8192): a 100-byte file whose header claims 30000 x 30000
/// would otherwise make OpenCV allocate 2.7 GB before it finds the data missing.
inline constexpr int64_t kMaxImagePixels = int64_t(1) << 26;

/// Throws std::runtime_error "path: the image header says W x H pixels, more than ..." when the file's JPEG
/// / PNG / BMP header claims more than kMaxImagePixels pixels. Files of other formats (or none) pass: OpenCV
/// decodes them with its own limit (2^30 pixels). Call it before cv::imread.
void check_image_size(const std::string& path);

}  // namespace depthmot::core::io
