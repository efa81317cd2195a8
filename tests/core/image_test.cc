#include "core/image.h"

#include <gtest/gtest.h>

namespace ensemble {
namespace {

Image SolidRgb(int w, int h, std::uint8_t r, std::uint8_t g, std::uint8_t b) {
  Image img(w, h, PixelFormat::kRGB8);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      img.row(y)[3 * x + 0] = r;
      img.row(y)[3 * x + 1] = g;
      img.row(y)[3 * x + 2] = b;
    }
  }
  return img;
}

class BayerFormats : public ::testing::TestWithParam<PixelFormat> {};

// Mosaic a solid colour with our PFNC layout, demosaic with OpenCV: the colour must survive,
// which holds only if the PFNC→OpenCV pattern mapping is right.
TEST_P(BayerFormats, DemosaicRecoversSolidColours) {
  for (const auto& [r, g, b] : {std::tuple{200, 30, 10}, {10, 220, 40}, {5, 40, 250}}) {
    const Image rgb = SolidRgb(16, 12, r, g, b);
    const Image mosaic = MosaicFromRgb8(rgb, GetParam()).value();
    for (bool edge_aware : {false, true}) {
      const Image back = ToRgb8(mosaic, edge_aware).value();
      // Interior pixels only: borders are extrapolated.
      for (int y = 2; y < 10; ++y) {
        for (int x = 2; x < 14; ++x) {
          EXPECT_NEAR(back.row(y)[3 * x + 0], r, 2) << PixelFormatName(GetParam());
          EXPECT_NEAR(back.row(y)[3 * x + 1], g, 2) << PixelFormatName(GetParam());
          EXPECT_NEAR(back.row(y)[3 * x + 2], b, 2) << PixelFormatName(GetParam());
        }
      }
    }
  }
}

TEST_P(BayerFormats, TopLeftPixelHasTheFilterThePfncNameSays) {
  const Image rgb = SolidRgb(4, 4, 1, 2, 3);
  const Image mosaic = MosaicFromRgb8(rgb, GetParam()).value();
  const std::string_view name = PixelFormatName(GetParam());  // "BayerXY8"
  const char first = name[5];
  const std::uint8_t expected = first == 'R' ? 1 : first == 'G' ? 2 : 3;
  EXPECT_EQ(mosaic.row(0)[0], expected);
}

INSTANTIATE_TEST_SUITE_P(Pfnc, BayerFormats,
                         ::testing::Values(PixelFormat::kBayerRG8, PixelFormat::kBayerGR8,
                                           PixelFormat::kBayerGB8, PixelFormat::kBayerBG8),
                         [](const auto& param_info) {
                           return std::string(PixelFormatName(param_info.param));
                         });

TEST(Image, FromBytesChecksTheSize) {
  EXPECT_TRUE(Image::FromBytes(4, 2, PixelFormat::kRGB8, std::vector<std::uint8_t>(24)).ok());
  const auto wrong = Image::FromBytes(4, 2, PixelFormat::kRGB8, std::vector<std::uint8_t>(8));
  ASSERT_FALSE(wrong.ok());
  EXPECT_NE(wrong.status().message().find("needs 24 bytes"), std::string::npos);
  EXPECT_FALSE(Image::FromBytes(0, 2, PixelFormat::kMono8, {}).ok());
}

TEST(Image, MonoToRgbReplicatesChannels) {
  Image mono(3, 2, PixelFormat::kMono8);
  mono.data()[4] = 77;
  const Image rgb = ToRgb8(mono).value();
  EXPECT_EQ(rgb.row(1)[3], 77);
  EXPECT_EQ(rgb.row(1)[4], 77);
  EXPECT_EQ(rgb.row(1)[5], 77);
}

TEST(Image, PixelFormatNamesRoundTrip) {
  for (auto f : {PixelFormat::kMono8, PixelFormat::kBayerRG8, PixelFormat::kBayerGR8,
                 PixelFormat::kBayerGB8, PixelFormat::kBayerBG8, PixelFormat::kRGB8}) {
    EXPECT_EQ(PixelFormatFromName(PixelFormatName(f)), f);
    EXPECT_TRUE(IsValidPixelFormat(static_cast<std::uint8_t>(f)));
  }
  EXPECT_FALSE(PixelFormatFromName("YUV422").has_value());
  EXPECT_FALSE(IsValidPixelFormat(0));
  EXPECT_FALSE(IsValidPixelFormat(7));
}

}  // namespace
}  // namespace ensemble
