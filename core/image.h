// Images as cameras deliver them: Mono8, the four 8-bit Bayer mosaics, and RGB8.
//
// Pixel format names follow GenICam PFNC: BayerRG8 means the top-left 2×2 cell is R G / G B.
// (OpenCV names Bayer patterns differently; the mapping lives in image.cc and is tested.)
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "core/status.h"

namespace ensemble {

enum class PixelFormat : std::uint8_t {
  kMono8 = 1,
  kBayerRG8 = 2,
  kBayerGR8 = 3,
  kBayerGB8 = 4,
  kBayerBG8 = 5,
  kRGB8 = 6,
};

// "Mono8", "BayerGR8", ... (the GenICam PFNC names).
std::string_view PixelFormatName(PixelFormat format);
std::optional<PixelFormat> PixelFormatFromName(std::string_view name);
// The PFNC names of every supported format, comma-separated: for error messages.
std::string SupportedPixelFormatNames();
// Whether `value` is one of the PixelFormat enumerators (for decoding untrusted bytes).
bool IsValidPixelFormat(std::uint8_t value);

int BytesPerPixel(PixelFormat format);
bool IsBayer(PixelFormat format);
// The colour (0 = R, 1 = G, 2 = B) of the filter at pixel (x, y) of a Bayer mosaic (checked).
int BayerChannel(PixelFormat format, int x, int y);

// An owning, tightly packed image (row stride = width × bytes per pixel).
class Image {
 public:
  Image() = default;
  // A zero-filled image. Width and height must be positive (checked).
  Image(int width_px, int height_px, PixelFormat format);
  // Takes ownership of `pixels`, which must hold exactly width × height × bytes per pixel bytes.
  static Result<Image> FromBytes(int width_px, int height_px, PixelFormat format,
                                 std::vector<std::uint8_t> pixels);
  // Pixels that live elsewhere (a received ZeroMQ message), kept alive by `keeper`, without a
  // copy. They are read-only: the first write access (data(), row(), AsMat()) copies them into
  // the image's own buffer.
  static Result<Image> Adopt(int width_px, int height_px, PixelFormat format,
                             std::span<const std::uint8_t> pixels,
                             std::shared_ptr<const void> keeper);

  int width_px() const { return width_px_; }
  int height_px() const { return height_px_; }
  PixelFormat format() const { return format_; }
  std::size_t stride_bytes() const {
    return static_cast<std::size_t>(width_px_) * BytesPerPixel(format_);
  }
  std::size_t size_bytes() const { return bytes().size(); }
  bool empty() const { return size_bytes() == 0; }

  std::uint8_t* data() { return Own().data(); }
  const std::uint8_t* data() const { return bytes().data(); }
  std::span<const std::uint8_t> bytes() const {
    return keeper_ ? adopted_ : std::span<const std::uint8_t>(data_);
  }
  // Hands the pixel buffer over (for zero-copy sends); the image is left empty.
  std::vector<std::uint8_t> ReleaseBytes() && {
    Own();
    width_px_ = height_px_ = 0;
    return std::move(data_);
  }
  std::uint8_t* row(int y) { return data() + y * stride_bytes(); }
  const std::uint8_t* row(int y) const { return data() + y * stride_bytes(); }

  // A cv::Mat header over this image's pixels (no copy): CV_8UC1, or CV_8UC3 in RGB order.
  cv::Mat AsMat();
  cv::Mat AsMat() const;  // shares the pixels; do not write through it

 private:
  std::vector<std::uint8_t>& Own();  // adopted pixels become the image's own

  int width_px_ = 0;
  int height_px_ = 0;
  PixelFormat format_ = PixelFormat::kMono8;
  std::vector<std::uint8_t> data_;
  std::shared_ptr<const void> keeper_;  // set while the pixels are adopted
  std::span<const std::uint8_t> adopted_;
};

// Whether two images have the same size, format and pixels.
bool SamePixels(const Image& a, const Image& b);

// RGB8 from any format: Bayer mosaics are demosaiced by OpenCV (edge-aware when `edge_aware`),
// Mono8 is replicated into three channels, RGB8 is copied.
Result<Image> ToRgb8(const Image& image, bool edge_aware = false);

// Samples an RGB8 image through a Bayer colour filter array (the inverse of demosaicing):
// for simulated sensors and for tests.
Result<Image> MosaicFromRgb8(const Image& rgb, PixelFormat bayer_format);

}  // namespace ensemble
