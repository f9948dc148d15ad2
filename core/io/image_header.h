#pragma once
// Image file headers read without decoding (no OpenCV: core does not link it), and the size limit every
// image loader checks before it lets OpenCV decode a file.
#include <cstdint>
#include <exception>
#include <new>
#include <stdexcept>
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
/// The longest side an image file may have (OpenCV throws cv::Exception beyond 2^20, JPEG stops at 65535).
inline constexpr int kMaxImageSide = 65535;

/// Throws std::runtime_error "path: the image header says W x H pixels, ..." when the file's JPEG / PNG /
/// BMP header claims more than kMaxImagePixels pixels or a side above kMaxImageSide, "path: a JPEG, PNG or
/// BMP file whose header gives no valid image size" when it has one of their signatures but
/// read_image_header cannot read its size, and "path: not a JPEG, PNG or BMP image ..." for any other
/// content (OpenCV would try every decoder it has on it: DICOM, GDAL, EXR, ..., with unchecked sizes, and
/// libgdcm aborts on a malformed file). A missing file passes (the decoder reports it). Call it before
/// cv::imread.
void check_image_size(const std::string& path);

/// How every loader decodes an image file: check_image_size(path), then decode(path) (a cv::imread call;
/// core does not name OpenCV). An exception of decode other than std::runtime_error and std::bad_alloc
/// (OpenCV throws cv::Exception, e.g. for a side beyond its limit in a format check_image_size does not
/// read) becomes std::runtime_error "path: cannot decode the image (...)".
template <class Decode>
auto decode_image(const std::string& path, Decode&& decode) {
  check_image_size(path);
  try {
    return decode(path);
  } catch (const std::runtime_error&) {
    throw;
  } catch (const std::bad_alloc&) {
    throw;
  } catch (const std::exception& e) {
    throw std::runtime_error(path + ": cannot decode the image (" + e.what() + ")");
  }
}

}  // namespace depthmot::core::io
