#include "core/take.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/checksum.h"

namespace ensemble {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

TEST(Checksum, Crc32cMatchesTheStandardCheckValue) {
  const std::string check = "123456789";
  const std::span<const std::uint8_t> bytes(reinterpret_cast<const std::uint8_t*>(check.data()),
                                            check.size());
  EXPECT_EQ(Crc32c(bytes), 0xE3069283u);
  // Incremental use gives the same value.
  EXPECT_EQ(Crc32c(bytes.subspan(4), Crc32c(bytes.first(4))), 0xE3069283u);
  EXPECT_EQ(Crc32c({}), 0u);
}

class TakeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = (fs::temp_directory_path() /
            ("ensemble-take-" +
             std::string(::testing::UnitTest::GetInstance()->current_test_info()->name())))
               .string();
    fs::remove_all(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  TakeManifest Manifest() const {
    TakeManifest m;
    m.studio_name = "test";
    m.source = "test";
    for (int i = 0; i < 2; ++i) {
      TakeCamera c;
      c.id = CameraId(static_cast<std::uint16_t>(i + 4));
      c.width_px = 32;
      c.height_px = 24;
      c.pixel_format = PixelFormat::kBayerGR8;
      m.cameras.push_back(c);
    }
    return m;
  }

  static Frame MakeFrame(CameraId id, int index) {
    Frame f;
    f.meta.camera_id = id;
    f.meta.trigger_index = TriggerIndex(1000 + index);
    f.meta.device_ns = DeviceNs(index * 40'000'000LL);
    f.image = Image(32, 24, PixelFormat::kBayerGR8);
    std::mt19937 rng(id.value() * 1000 + index);
    for (std::size_t i = 0; i < f.image.size_bytes(); ++i) f.image.data()[i] = rng() & 0xff;
    return f;
  }

  std::string dir_;
};

TEST_F(TakeTest, WritesAndReadsFramesBitExactlyAndCountsMissingOnes) {
  auto writer = TakeWriter::Create(dir_, Manifest(), nullptr).value();
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(writer->Append(FrameIndex(i), MakeFrame(CameraId(4), i)).ok());
    if (i != 2) {
      ASSERT_TRUE(writer->Append(FrameIndex(i), MakeFrame(CameraId(5), i)).ok());
    }
  }
  EXPECT_FALSE(writer->Append(FrameIndex(1), MakeFrame(CameraId(4), 1)).ok());  // duplicate
  EXPECT_FALSE(writer->Append(FrameIndex(9), MakeFrame(CameraId(6), 9)).ok());  // unknown camera
  ASSERT_TRUE(writer->Finalize().ok());

  auto reader = TakeReader::Open(dir_).value();
  EXPECT_TRUE(reader->manifest().finalized);
  EXPECT_EQ(reader->manifest().frame_count, 5);
  EXPECT_EQ(reader->manifest().Find(CameraId(4))->frames, 5);
  EXPECT_EQ(reader->manifest().Find(CameraId(5))->missing, std::vector<std::int64_t>{2});
  for (int i = 0; i < 5; ++i) {
    const Frame f = reader->Read(CameraId(4), FrameIndex(i)).value();
    const Frame expected = MakeFrame(CameraId(4), i);
    EXPECT_TRUE(SamePixels(f.image, expected.image));
    EXPECT_EQ(f.meta, expected.meta);
  }
  EXPECT_EQ(reader->Read(CameraId(5), FrameIndex(2)).status().code(), StatusCode::kNotFound);
  const auto report = VerifyTake(dir_).value();
  EXPECT_EQ(report.records, 9);
  EXPECT_EQ(report.bad_records, 0);
}

TEST_F(TakeTest, RecoverKeepsEveryCompleteFrameOfATornTake) {
  {
    auto writer = TakeWriter::Create(dir_, Manifest(), nullptr).value();
    for (int i = 0; i < 4; ++i) {
      ASSERT_TRUE(writer->Append(FrameIndex(i), MakeFrame(CameraId(4), i)).ok());
      ASSERT_TRUE(writer->Append(FrameIndex(i), MakeFrame(CameraId(5), i)).ok());
    }
    // No Finalize: as if the recorder was killed. Then half a record lands at the end.
  }
  const std::string path = (fs::path(dir_) / TakeCameraFileName(CameraId(5))).string();
  const auto full_size = fs::file_size(path);
  {
    std::ofstream out(path, std::ios::app | std::ios::binary);
    out << std::string(100, 'x');
  }
  const auto verify = VerifyTake(dir_).value();
  EXPECT_EQ(verify.torn_bytes, 100);
  EXPECT_THAT(verify.problems.at(0), HasSubstr("run `ensemble take recover`"));

  const auto report = RecoverTake(dir_).value();
  EXPECT_EQ(report.records, 8);
  EXPECT_EQ(fs::file_size(path), full_size);
  auto reader = TakeReader::Open(dir_).value();
  EXPECT_TRUE(reader->manifest().recovered);
  EXPECT_EQ(reader->manifest().frame_count, 4);
  EXPECT_EQ(reader->manifest().Find(CameraId(5))->frames, 4);
  EXPECT_TRUE(SamePixels(reader->Read(CameraId(5), FrameIndex(3)).value().image,
                         MakeFrame(CameraId(5), 3).image));
  EXPECT_EQ(VerifyTake(dir_).value().torn_bytes, 0);
}

TEST_F(TakeTest, VerifyFindsACorruptedPayload) {
  {
    auto writer = TakeWriter::Create(dir_, Manifest(), nullptr).value();
    for (int i = 0; i < 3; ++i)
      ASSERT_TRUE(writer->Append(FrameIndex(i), MakeFrame(CameraId(4), i)).ok());
    ASSERT_TRUE(writer->Finalize().ok());
  }
  const std::string path = (fs::path(dir_) / TakeCameraFileName(CameraId(4))).string();
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(kFrameRecordHeaderBytes * 2 + 32 * 24 + 10));
    f.put('\x5a');
  }
  const auto report = VerifyTake(dir_).value();
  EXPECT_EQ(report.bad_records, 1);
  EXPECT_THAT(report.problems.at(0), HasSubstr("cam4 frame 1: payload checksum mismatch"));
  auto reader = TakeReader::Open(dir_).value();
  EXPECT_EQ(reader->Read(CameraId(4), FrameIndex(1)).status().code(), StatusCode::kDataLoss);
}

TEST_F(TakeTest, RefusesToOverwriteATakeAndExplainsBadDirectories) {
  ASSERT_TRUE(TakeWriter::Create(dir_, Manifest(), nullptr).ok());
  EXPECT_EQ(TakeWriter::Create(dir_, Manifest(), nullptr).status().code(),
            StatusCode::kAlreadyExists);
  EXPECT_THAT(TakeReader::Open("/nonexistent-take").status().message(), HasSubstr("is not a take"));
  std::ofstream(fs::path(dir_) / "take.json") << "{ not json";
  EXPECT_THAT(TakeReader::Open(dir_).status().message(), HasSubstr("ensemble take recover"));
}

}  // namespace
}  // namespace ensemble
