#include "core/studio_config.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace ensemble {
namespace {

using ::testing::HasSubstr;

constexpr const char* kGood = R"(studio:
  name: test-studio
  fps: 25
  trigger: free-run
cameras:
  - id: 0
    backend: aravis
    address: 127.0.0.2
    width: 640
    height: 480
    pixel_format: Mono8
    exposure_us: 1000
  - id: 1
    backend: sim
transport:
  frames: tcp://127.0.0.1:5555
recording:
  dir: /tmp/takes
)";

std::string ErrorOf(const std::string& yaml) {
  const auto result = ParseStudioConfig(yaml, "studio.yaml");
  EXPECT_FALSE(result.ok()) << "config was accepted:\n" << yaml;
  return result.ok() ? std::string() : result.status().message();
}

std::string Replace(std::string text, const std::string& from, const std::string& to) {
  const auto pos = text.find(from);
  EXPECT_NE(pos, std::string::npos) << from;
  return text.replace(pos, from.size(), to);
}

TEST(StudioConfig, ReadsAGoodConfig) {
  const auto config = ParseStudioConfig(kGood, "studio.yaml");
  ASSERT_TRUE(config.ok()) << config.status().ToString();
  EXPECT_EQ(config->studio.name, "test-studio");
  EXPECT_EQ(config->studio.trigger, TriggerMode::kFreeRun);
  ASSERT_EQ(config->cameras.size(), 2u);
  EXPECT_EQ(config->cameras[0].backend, CameraBackend::kAravis);
  EXPECT_EQ(config->cameras[0].pixel_format, PixelFormat::kMono8);
  EXPECT_EQ(config->cameras[0].width_px, 640);
  // Defaults fill what is left out.
  EXPECT_EQ(config->cameras[1].width_px, 1600);
  EXPECT_EQ(config->cameras[1].pixel_format, PixelFormat::kBayerGR8);
  EXPECT_EQ(config->transport.frames_endpoint, "tcp://127.0.0.1:5555");
  EXPECT_EQ(config->transport.health_endpoint, TransportOptions().health_endpoint);
}

TEST(StudioConfig, DefaultSimStudioRoundTripsThroughYaml) {
  const StudioConfig config = DefaultSimStudioConfig(16);
  ASSERT_TRUE(config.Validate().ok()) << config.Validate().ToString();
  const auto back = ParseStudioConfig(StudioConfigToYaml(config), "roundtrip.yaml");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ASSERT_EQ(back->cameras.size(), 16u);
  EXPECT_EQ(back->cameras[15].id, CameraId(15));
  EXPECT_EQ(back->cameras[15].address, "sim-15");
  EXPECT_EQ(back->cameras[3].exposure_us, 1000);
  EXPECT_EQ(back->studio.fps, 25.0);
}

TEST(StudioConfig, UnknownKeyNamesFileLineKeyAndSuggestion) {
  const std::string error = ErrorOf(Replace(kGood, "  fps: 25", "  fpz: 25"));
  EXPECT_THAT(error, HasSubstr("studio.yaml:3:3: unknown key 'studio.fpz'"));
  EXPECT_THAT(error, HasSubstr("did you mean 'fps'?"));
  EXPECT_THAT(error, HasSubstr("expected one of: name, fps, trigger"));
}

TEST(StudioConfig, UnknownKeyInsideACamera) {
  const std::string error = ErrorOf(Replace(kGood, "    exposure_us: 1000", "    exposure: 1000"));
  EXPECT_THAT(error, HasSubstr("studio.yaml:12:5: unknown key 'cameras[0].exposure'"));
  EXPECT_THAT(error, HasSubstr("did you mean 'exposure_us'?"));
}

TEST(StudioConfig, UnknownTopLevelKey) {
  EXPECT_THAT(ErrorOf(std::string(kGood) + "lights: 3\n"),
              HasSubstr("studio.yaml:19:1: unknown key 'lights'"));
}

TEST(StudioConfig, WrongTypeSaysWhatIsExpected) {
  const std::string error = ErrorOf(Replace(kGood, "    width: 640", "    width: wide"));
  EXPECT_THAT(
      error,
      HasSubstr(
          "studio.yaml:9:12: 'cameras[0].width' must be an integer width in pixels, got 'wide'"));
  EXPECT_THAT(ErrorOf(Replace(kGood, "  fps: 25", "  fps: [25]")),
              HasSubstr("studio.yaml:3:8: 'studio.fps' must be a number"));
}

TEST(StudioConfig, MissingRequiredField) {
  EXPECT_THAT(ErrorOf(Replace(kGood, "    backend: sim\n", "    address: x\n")),
              HasSubstr("missing required key 'cameras[1].backend'"));
  EXPECT_THAT(ErrorOf("studio:\n  fps: 25\n"), HasSubstr("missing required key 'cameras'"));
}

TEST(StudioConfig, UnknownEnumValueListsTheChoices) {
  const std::string error = ErrorOf(Replace(kGood, "backend: aravis", "backend: gige"));
  EXPECT_THAT(
      error,
      HasSubstr(
          "studio.yaml:7:14: 'cameras[0].backend' is 'gige'; expected one of: aravis, v4l2, sim"));
  EXPECT_THAT(ErrorOf(Replace(kGood, "pixel_format: Mono8", "pixel_format: YUV")),
              HasSubstr("expected a pixel format: Mono8, BayerRG8"));
}

TEST(StudioConfig, ValuesOutOfRangeAreLocated) {
  EXPECT_THAT(ErrorOf(Replace(kGood, "  fps: 25", "  fps: -5")),
              HasSubstr("studio.yaml:3:8: 'studio.fps' is -5; expected a rate in (0, 1000] Hz"));
  EXPECT_THAT(
      ErrorOf(Replace(kGood, "exposure_us: 1000", "exposure_us: 50000")),
      HasSubstr("studio.yaml:12:18: 'cameras[0].exposure_us' is 50000; expected 1..40000 us"));
  EXPECT_THAT(ErrorOf(Replace(kGood, "  - id: 1", "  - id: 0")),
              HasSubstr("'cameras[1].id' 0 is used by another camera"));
  EXPECT_THAT(ErrorOf(Replace(kGood, "frames: tcp://127.0.0.1:5555", "frames: localhost")),
              HasSubstr("expected a ZeroMQ endpoint"));
  EXPECT_THAT(ErrorOf(Replace(kGood, "    address: 127.0.0.2\n", "")),
              HasSubstr("uses backend 'aravis' and needs an 'address'"));
}

TEST(StudioConfig, GigEPacketSettings) {
  const std::string yaml =
      Replace(kGood, "exposure_us: 1000",
              "exposure_us: 1000\n    packet_size: 8972\n    packet_delay_ns: 2500");
  const auto config = ParseStudioConfig(yaml, "studio.yaml");
  ASSERT_TRUE(config.ok()) << config.status().ToString();
  EXPECT_EQ(config->cameras[0].packet_size_bytes, 8972);
  EXPECT_EQ(config->cameras[0].packet_delay_ns, 2500);
  const auto back = ParseStudioConfig(StudioConfigToYaml(*config), "roundtrip.yaml");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->cameras[0].packet_size_bytes, 8972);
  EXPECT_THAT(
      ErrorOf(Replace(kGood, "exposure_us: 1000", "exposure_us: 1000\n    packet_size: 100")),
      HasSubstr("'cameras[0].packet_size' is 100; expected 0 (negotiate) or 576..16384"));
}

TEST(StudioConfig, ReportsEveryStructuralErrorAtOnce) {
  std::string yaml = Replace(kGood, "  fps: 25", "  fpz: 25");
  yaml = Replace(yaml, "    width: 640", "    widht: 640");
  const std::string error = ErrorOf(yaml);
  EXPECT_THAT(error, HasSubstr("'studio.fpz'"));
  EXPECT_THAT(error, HasSubstr("'cameras[0].widht'"));
}

TEST(StudioConfig, SyntaxErrorsAndOtherShapes) {
  EXPECT_THAT(ErrorOf("studio: [unclosed\n"), HasSubstr("studio.yaml:"));
  EXPECT_THAT(ErrorOf("studio: [unclosed\n"), HasSubstr("YAML syntax error"));
  EXPECT_THAT(ErrorOf(""), HasSubstr("the config is empty"));
  EXPECT_THAT(ErrorOf("- 1\n- 2\n"), HasSubstr("must be a mapping"));
  EXPECT_THAT(ErrorOf("cameras: 3\n"), HasSubstr("'cameras' must be a list"));
  EXPECT_THAT(ErrorOf("cameras: []\n"), HasSubstr("'cameras' is empty"));
  EXPECT_THAT(ErrorOf("cameras:\n  - id: 0\n    backend: sim\n    backend: sim\n"),
              HasSubstr("duplicate key 'cameras[0].backend'"));
}

TEST(StudioConfig, MissingFileSaysHowToMakeOne) {
  const auto result = LoadStudioConfig("/nonexistent/studio.yaml");
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(result.status().message(), HasSubstr("ensemble config default"));
}

}  // namespace
}  // namespace ensemble
