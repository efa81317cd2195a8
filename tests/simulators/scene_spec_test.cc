#include "simulators/scene_spec.h"

#include <numbers>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace ensemble::sim {
namespace {

using ::testing::HasSubstr;

TEST(SceneSpec, TheDocumentedExampleReadsAndSetsEveryField) {
  SimOptions options;
  const Status s =
      LoadSceneSpec(std::string(ENSEMBLE_SOURCE_DIR) + "/docs/examples/scene.yaml", &options);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(options.rig.camera_count, 16);
  EXPECT_EQ(options.rig.heights_m, (std::vector<double>{1.0, 2.3}));
  EXPECT_EQ(options.pixel_format, PixelFormat::kBayerGR8);
  EXPECT_EQ(options.look.backdrop, Backdrop::kUniform);
  ASSERT_TRUE(options.given_offsets[0] && options.given_offsets[1]);
  EXPECT_NEAR(options.given_offsets[1]->rotation_rad, -75 * std::numbers::pi / 180, 1e-12);
  EXPECT_NEAR(options.given_offsets[0]->lead_s, 1.25, 1e-12);
  // Given offsets are used as they are.
  options.actors = ActorsMode::kSeparate;
  const auto plans = PlanTakes(*FindScenario("handshake"), options);
  EXPECT_EQ(plans[1].offsets[1].speed, 0.9);
}

TEST(SceneSpec, OverridesOnlyWhatItNames) {
  SimOptions options;
  ASSERT_TRUE(
      ApplySceneSpec("rig: {cameras: 8}\nstudio: {backdrop: green}\n", "s.yaml", &options).ok());
  EXPECT_EQ(options.rig.camera_count, 8);
  EXPECT_EQ(options.rig.width_px, 1600);
  EXPECT_EQ(options.look.backdrop, Backdrop::kChromaGreen);
  EXPECT_TRUE(ApplySceneSpec("", "empty.yaml", &options).ok());
}

TEST(SceneSpec, MistakesAreLocated) {
  SimOptions options;
  EXPECT_THAT(ApplySceneSpec("rig:\n  camera: 8\n", "s.yaml", &options).message(),
              HasSubstr("s.yaml:2:3: unknown key 'rig.camera' (did you mean 'cameras'?)"));
  EXPECT_THAT(ApplySceneSpec("lights:\n  key: {direction: [1, 2]}\n", "s.yaml", &options).message(),
              HasSubstr("'lights.key.direction' must be a list of 3 numbers"));
  EXPECT_THAT(ApplySceneSpec("image: {pixel_format: YUV}\n", "s.yaml", &options).message(),
              HasSubstr("'image.pixel_format' is 'YUV'"));
  EXPECT_THAT(ApplySceneSpec("rig: {cameras: 0}\n", "s.yaml", &options).message(),
              HasSubstr("camera_count"));
  EXPECT_EQ(options.rig.camera_count, 16);  // a refused spec changes nothing
}

}  // namespace
}  // namespace ensemble::sim
