#include "core/image.h"

#include <algorithm>

#include <array>
#include <cstring>

#include <opencv2/imgproc.hpp>

namespace ensemble {

namespace {
struct FormatInfo {
  PixelFormat format;
  std::string_view name;
  int bytes_per_pixel;
};
constexpr std::array<FormatInfo, 6> kFormats = {{
    {PixelFormat::kMono8, "Mono8", 1},
    {PixelFormat::kBayerRG8, "BayerRG8", 1},
    {PixelFormat::kBayerGR8, "BayerGR8", 1},
    {PixelFormat::kBayerGB8, "BayerGB8", 1},
    {PixelFormat::kBayerBG8, "BayerBG8", 1},
    {PixelFormat::kRGB8, "RGB8", 3},
}};

const FormatInfo& Info(PixelFormat format) {
  for (const auto& info : kFormats) {
    if (info.format == format) return info;
  }
  ENSEMBLE_CHECK(false, "unknown pixel format ", static_cast<int>(format));
  return kFormats[0];
}

// OpenCV names a Bayer pattern by the second and third pixels of its second row, so PFNC's RG
// (R G / G B) is OpenCV's BG.
int OpenCvBayerToRgbCode(PixelFormat format, bool edge_aware) {
  switch (format) {
    case PixelFormat::kBayerRG8:
      return edge_aware ? cv::COLOR_BayerBG2RGB_EA : cv::COLOR_BayerBG2RGB;
    case PixelFormat::kBayerGR8:
      return edge_aware ? cv::COLOR_BayerGB2RGB_EA : cv::COLOR_BayerGB2RGB;
    case PixelFormat::kBayerGB8:
      return edge_aware ? cv::COLOR_BayerGR2RGB_EA : cv::COLOR_BayerGR2RGB;
    case PixelFormat::kBayerBG8:
      return edge_aware ? cv::COLOR_BayerRG2RGB_EA : cv::COLOR_BayerRG2RGB;
    default: ENSEMBLE_CHECK(false, "not a Bayer format"); return 0;
  }
}
}  // namespace

// The colour (0 = R, 1 = G, 2 = B) of the filter at (x, y) of a PFNC Bayer mosaic.
int BayerChannel(PixelFormat format, int x, int y) {
  // Row-major 2×2 cell, PFNC naming: the letters read the top-left cell left to right, top row
  // first (RG8 = R G / G B).
  static constexpr int kRG[4] = {0, 1, 1, 2};
  static constexpr int kGR[4] = {1, 0, 2, 1};
  static constexpr int kGB[4] = {1, 2, 0, 1};
  static constexpr int kBG[4] = {2, 1, 1, 0};
  const int cell = (y & 1) * 2 + (x & 1);
  switch (format) {
    case PixelFormat::kBayerRG8: return kRG[cell];
    case PixelFormat::kBayerGR8: return kGR[cell];
    case PixelFormat::kBayerGB8: return kGB[cell];
    case PixelFormat::kBayerBG8: return kBG[cell];
    default: ENSEMBLE_CHECK(false, "not a Bayer format"); return 0;
  }
}

std::string_view PixelFormatName(PixelFormat format) {
  return Info(format).name;
}

std::optional<PixelFormat> PixelFormatFromName(std::string_view name) {
  for (const auto& info : kFormats) {
    if (info.name == name) return info.format;
  }
  return std::nullopt;
}

std::string SupportedPixelFormatNames() {
  std::string out;
  for (const auto& info : kFormats) {
    if (!out.empty()) out += ", ";
    out += info.name;
  }
  return out;
}

bool IsValidPixelFormat(std::uint8_t value) {
  for (const auto& info : kFormats) {
    if (static_cast<std::uint8_t>(info.format) == value) return true;
  }
  return false;
}

int BytesPerPixel(PixelFormat format) {
  return Info(format).bytes_per_pixel;
}

bool IsBayer(PixelFormat format) {
  return format == PixelFormat::kBayerRG8 || format == PixelFormat::kBayerGR8 ||
         format == PixelFormat::kBayerGB8 || format == PixelFormat::kBayerBG8;
}

Image::Image(int width_px, int height_px, PixelFormat format)
    : width_px_(width_px), height_px_(height_px), format_(format) {
  ENSEMBLE_CHECK(width_px > 0 && height_px > 0, "image size ", width_px, "x", height_px);
  data_.assign(static_cast<std::size_t>(width_px) * height_px * BytesPerPixel(format), 0);
}

namespace {
// Whether `bytes` is the size of a width × height image of `format`.
Status CheckImageSize(int width_px, int height_px, PixelFormat format, std::size_t bytes) {
  if (width_px <= 0 || height_px <= 0) {
    return InvalidArgument("image size must be positive, got " + std::to_string(width_px) + "x" +
                           std::to_string(height_px));
  }
  const std::size_t expected =
      static_cast<std::size_t>(width_px) * height_px * BytesPerPixel(format);
  if (bytes != expected) {
    return InvalidArgument("a " + std::to_string(width_px) + "x" + std::to_string(height_px) + " " +
                           std::string(PixelFormatName(format)) + " image needs " +
                           std::to_string(expected) + " bytes, got " + std::to_string(bytes));
  }
  return Status::Ok();
}
}  // namespace

Result<Image> Image::FromBytes(int width_px, int height_px, PixelFormat format,
                               std::vector<std::uint8_t> pixels) {
  ENSEMBLE_RETURN_IF_ERROR(CheckImageSize(width_px, height_px, format, pixels.size()));
  Image image;
  image.width_px_ = width_px;
  image.height_px_ = height_px;
  image.format_ = format;
  image.data_ = std::move(pixels);
  return image;
}

Result<Image> Image::Adopt(int width_px, int height_px, PixelFormat format,
                           std::span<const std::uint8_t> pixels,
                           std::shared_ptr<const void> keeper) {
  ENSEMBLE_RETURN_IF_ERROR(CheckImageSize(width_px, height_px, format, pixels.size()));
  if (!keeper) return InvalidArgument("adopted pixels need a keeper that holds them alive");
  Image image;
  image.width_px_ = width_px;
  image.height_px_ = height_px;
  image.format_ = format;
  image.keeper_ = std::move(keeper);
  image.adopted_ = pixels;
  return image;
}

std::vector<std::uint8_t>& Image::Own() {
  if (keeper_) {
    data_.assign(adopted_.begin(), adopted_.end());
    keeper_.reset();
    adopted_ = {};
  }
  return data_;
}

cv::Mat Image::AsMat() {
  const int type = format_ == PixelFormat::kRGB8 ? CV_8UC3 : CV_8UC1;
  return cv::Mat(height_px_, width_px_, type, data(), stride_bytes());
}

cv::Mat Image::AsMat() const {
  const int type = format_ == PixelFormat::kRGB8 ? CV_8UC3 : CV_8UC1;
  return cv::Mat(height_px_, width_px_, type, const_cast<std::uint8_t*>(data()), stride_bytes());
}

bool SamePixels(const Image& a, const Image& b) {
  return a.width_px() == b.width_px() && a.height_px() == b.height_px() &&
         a.format() == b.format() && std::ranges::equal(a.bytes(), b.bytes());
}

Result<Image> ToRgb8(const Image& image, bool edge_aware) {
  if (image.empty()) return InvalidArgument("cannot convert an empty image to RGB8");
  Image rgb(image.width_px(), image.height_px(), PixelFormat::kRGB8);
  cv::Mat out = rgb.AsMat();
  if (IsBayer(image.format())) {
    if (image.width_px() < 2 || image.height_px() < 2) {
      return InvalidArgument("a Bayer image needs at least 2x2 pixels to demosaic");
    }
    cv::cvtColor(image.AsMat(), out, OpenCvBayerToRgbCode(image.format(), edge_aware));
  } else if (image.format() == PixelFormat::kMono8) {
    cv::cvtColor(image.AsMat(), out, cv::COLOR_GRAY2RGB);
  } else {
    std::memcpy(rgb.data(), image.data(), image.size_bytes());
  }
  return rgb;
}

Result<Image> MosaicFromRgb8(const Image& rgb, PixelFormat bayer_format) {
  if (rgb.format() != PixelFormat::kRGB8) {
    return InvalidArgument("mosaicing needs an RGB8 image, got " +
                           std::string(PixelFormatName(rgb.format())));
  }
  if (!IsBayer(bayer_format)) {
    return InvalidArgument(std::string(PixelFormatName(bayer_format)) + " is not a Bayer format");
  }
  Image out(rgb.width_px(), rgb.height_px(), bayer_format);
  for (int y = 0; y < rgb.height_px(); ++y) {
    const std::uint8_t* src = rgb.row(y);
    std::uint8_t* dst = out.row(y);
    for (int x = 0; x < rgb.width_px(); ++x) dst[x] = src[3 * x + BayerChannel(bayer_format, x, y)];
  }
  return out;
}

}  // namespace ensemble
