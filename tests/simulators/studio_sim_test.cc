#include "simulators/studio_sim.h"

#include <filesystem>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/take.h"

namespace ensemble::sim {
namespace {

namespace fs = std::filesystem;

class SmallStudio : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    RingRigOptions rig;
    rig.camera_count = 4;
    rig.width_px = 320;
    rig.height_px = 240;
    calibration_ = new StudioCalibration(MakeRingRig(rig).value());
    textures_ = new std::shared_ptr<const Textures>(LoadTextures().value());
  }
  static void TearDownTestSuite() {
    delete calibration_;
    delete textures_;
  }
  static StudioCalibration* calibration_;
  static std::shared_ptr<const Textures>* textures_;
};
StudioCalibration* SmallStudio::calibration_ = nullptr;
std::shared_ptr<const Textures>* SmallStudio::textures_ = nullptr;

TEST_F(SmallStudio, LabelsAreExactlyTheForegroundOfTheImage) {
  LookOptions quiet;
  quiet.read_noise_dn = 0;
  quiet.shot_noise = 0;
  const Renderer renderer(*calibration_, {}, quiet, *textures_);
  const Scenario& s = *FindScenario("handshake");
  TakePlan plan;
  plan.actors = {0, 1};
  const SceneFrame scene = SampleScene(s, plan, 120);
  for (int c = 0; c < renderer.camera_count(); ++c) {
    Image with, without;
    std::vector<std::uint8_t> labels, no_labels;
    renderer.Render(c, scene.primitives, 120, PixelFormat::kRGB8, &with, &labels);
    renderer.Render(c, {}, 120, PixelFormat::kRGB8, &without, &no_labels);
    int foreground = 0, foreground_changed = 0;
    for (std::size_t i = 0; i < labels.size(); ++i) {
      const bool same =
          std::equal(with.data() + 3 * i, with.data() + 3 * i + 3, without.data() + 3 * i);
      if (labels[i] == 0) {
        ASSERT_TRUE(same) << "camera " << c << " pixel " << i
                          << " is background in the labels but not in the image";
      } else {
        ++foreground;
        foreground_changed += !same;
        const int owner = labels[i] / 32, part = labels[i] % 32;
        ASSERT_TRUE((owner == 0 || owner == 1) && part > 0 && part < kBodyPartCount);
      }
    }
    EXPECT_GT(foreground, 1000) << "camera " << c;
    EXPECT_GT(foreground_changed, 0.99 * foreground) << "camera " << c;
  }
}

TEST_F(SmallStudio, NoiseIsDeterministicAndOfTheConfiguredSize) {
  const Renderer renderer(*calibration_, {}, LookOptions(), *textures_);
  LookOptions quiet;
  quiet.read_noise_dn = 0;
  quiet.shot_noise = 0;
  const Renderer clean(*calibration_, {}, quiet, *textures_);
  Image a, b, c;
  renderer.Render(0, {}, 7, PixelFormat::kBayerGR8, &a, nullptr);
  renderer.Render(0, {}, 7, PixelFormat::kBayerGR8, &b, nullptr);
  clean.Render(0, {}, 7, PixelFormat::kBayerGR8, &c, nullptr);
  EXPECT_TRUE(SamePixels(a, b));
  double sum2 = 0;
  for (std::size_t i = 0; i < a.size_bytes(); ++i) sum2 += std::pow(a.data()[i] - c.data()[i], 2);
  const double sigma = std::sqrt(sum2 / a.size_bytes());
  // read noise 1 DN plus 1.5 % of a mid-grey signal, after rounding
  EXPECT_GT(sigma, 1.5);
  EXPECT_LT(sigma, 4.0);
}

TEST(SeparateCapture, OffsetsStayWithinTheirRangesAndKeepActorsInTheVolume) {
  const Scenario& s = *FindScenario("kungfu");
  for (std::uint32_t seed = 1; seed <= 5; ++seed) {
    SimOptions options;
    options.scenario = "kungfu";
    options.actors = ActorsMode::kSeparate;
    options.seed = seed;
    const auto plans = PlanTakes(s, options);
    ASSERT_EQ(plans.size(), 2u);
    for (int actor = 0; actor < 2; ++actor) {
      const TakePlan& plan = plans[actor];
      ASSERT_EQ(plan.actors, std::vector<int>{actor});
      const CaptureOffset& o = plan.offsets[actor];
      EXPECT_LE(std::abs(o.translation_m.x()), 1.5);
      EXPECT_LE(std::abs(o.translation_m.y()), 1.5);
      EXPECT_LE(std::abs(o.offset_s), 1.0);
      EXPECT_NEAR(o.speed, 1.0, 0.15);
      // The whole action fits in the take.
      EXPECT_GE(plan.frame_count / s.fps, o.TakeTime(s.duration_s()));
      // The take's actor is the scenario's, moved by the offset, at the warped time.
      for (int f : {0, 60, 180}) {
        const SceneFrame scene = SampleScene(s, plan, f);
        ASSERT_EQ(scene.actors.size(), 1u);
        const ActorPose original = s.pose(actor, o.ScenarioTime(f / s.fps));
        const Eigen::Vector3d expected = o.world_from_scenario() * original.pelvis_in_world;
        EXPECT_LT((scene.actors[0].root_in_world - expected).norm(), 1e-9);
        EXPECT_LT(scene.actors[0].root_in_world.head<2>().norm(), 1.7);
      }
    }
    EXPECT_NE(plans[0].offsets[0].translation_m, plans[1].offsets[1].translation_m);
  }
}

TEST(SeparateCapture, AFrameStepKeepsTheOffsetsAndShowsEveryNthFrameOfTheFullTake) {
  const Scenario& s = *FindScenario("handshake");
  SimOptions options;
  options.actors = ActorsMode::kSeparate;
  options.seed = 3;
  const auto full = PlanTakes(s, options);
  options.frame_step = 8;
  const auto sparse = PlanTakes(s, options);
  ASSERT_EQ(sparse.size(), 2u);
  for (int actor = 0; actor < 2; ++actor) {
    EXPECT_EQ(sparse[actor].offsets[actor].translation_m, full[actor].offsets[actor].translation_m);
    EXPECT_EQ(sparse[actor].offsets[actor].speed, full[actor].offsets[actor].speed);
    EXPECT_EQ(sparse[actor].frame_count, (full[actor].frame_count + 7) / 8);
    for (int f : {0, 1, 13, sparse[actor].frame_count - 1}) {
      const PosedActor a = SampleScene(s, sparse[actor], f).actors.at(0);
      const PosedActor b = SampleScene(s, full[actor], 8 * f).actors.at(0);
      EXPECT_LT((a.head_centre_in_world - b.head_centre_in_world).norm(), 1e-12) << f;
      EXPECT_LT((a.gaze_in_world[0] - b.gaze_in_world[0]).norm(), 1e-12) << f;
    }
  }
}

TEST(StudioSim, RendersATakeWithTruthThatReadsBackAndIsBitIdenticalPerSeed) {
  const fs::path base = fs::temp_directory_path() / "ensemble-sim-test";
  fs::remove_all(base);
  SimOptions options;
  options.scenario = "highfive";
  options.actors = ActorsMode::kSeparate;
  options.frames = 3;
  options.rig.camera_count = 3;
  options.rig.width_px = 160;
  options.rig.height_px = 120;
  options.voxel_m = 0.04;
  std::int64_t last_done = 0;
  const auto summary =
      RenderTakes(options, (base / "a").string(), [&](std::int64_t done, std::int64_t total) {
        EXPECT_EQ(done, last_done + 1);
        EXPECT_EQ(total, 6);
        last_done = done;
      });
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  ASSERT_EQ(summary->take_dirs.size(), 2u);
  ASSERT_TRUE(RenderTakes(options, (base / "b").string(), nullptr).ok());
  for (const char* take : {"A", "B"}) {
    const fs::path dir = base / "a" / take;
    const auto reader = TakeReader::Open(dir.string()).value();
    EXPECT_EQ(reader->manifest().frame_count, 3);
    EXPECT_EQ(reader->manifest().source, "sim");
    EXPECT_EQ(VerifyTake(dir.string()).value().bad_records, 0);
    EXPECT_EQ(reader->ReadCalibration().value().cameras.size(), 3u);
    for (const char* file :
         {"truth/truth.json", "truth/calibration.yaml", "truth/color_response.json",
          "truth/silhouettes/cam2/00002.png", "truth/meshes/", "truth/occupancy/"}) {
      EXPECT_TRUE(fs::exists(dir / file)) << file;
    }
    const std::string actor = std::string(take);
    EXPECT_TRUE(fs::exists(dir / "truth/occupancy" / actor / "00001.occ"));
    EXPECT_TRUE(ReadOccupancy((dir / "truth/occupancy" / actor / "00001.occ").string()).ok());
    EXPECT_TRUE(ReadPly((dir / "truth/meshes" / actor / "00001.ply").string()).ok());
    const auto truth = nlohmann::json::parse(std::ifstream(dir / "truth/truth.json"));
    EXPECT_EQ(truth["actors"][0]["actor"], actor);
    EXPECT_TRUE(truth["actors"][0]["offset"].contains("speed"));
    EXPECT_EQ(truth["frames"].size(), 3u);
    EXPECT_EQ(truth["frames"][2]["actors"][0]["gaze"].size(), 2u);
    // Bit-identical for the same arguments.
    for (int c = 0; c < 3; ++c) {
      const std::string name = TakeCameraFileName(CameraId(static_cast<std::uint16_t>(c)));
      std::ifstream x(dir / name, std::ios::binary), y(base / "b" / take / name, std::ios::binary);
      const std::string xs((std::istreambuf_iterator<char>(x)), {}),
          ys((std::istreambuf_iterator<char>(y)), {});
      EXPECT_FALSE(xs.empty());
      EXPECT_EQ(xs, ys) << take << " " << name;
    }
  }
  // The output directory holds a take now: a second render there is refused.
  EXPECT_EQ(RenderTakes(options, (base / "a").string(), nullptr).status().code(),
            StatusCode::kAlreadyExists);
  fs::remove_all(base);
}

TEST(StudioSim, OptionsRefuseNonsense) {
  SimOptions options;
  options.scenario = "tango";
  EXPECT_THAT(options.Validate().message(), ::testing::HasSubstr("known: handshake"));
  options = {};
  options.scenario = "charuco";
  options.actors = ActorsMode::kSeparate;
  EXPECT_FALSE(options.Validate().ok());
  options = {};
  options.voxel_m = 0;
  EXPECT_FALSE(options.Validate().ok());
}

TEST(StudioSim, ColorResponsesDifferPerCameraAndKeepGreyGrey) {
  const auto responses = DrawColorResponses(16, 3, true);
  ASSERT_EQ(responses.size(), 16u);
  EXPECT_NE(responses[0].gain, responses[1].gain);
  for (const auto& r : responses) {
    EXPECT_NEAR((r.mix * Eigen::Vector3f::Ones() - Eigen::Vector3f::Ones()).norm(), 0, 1e-5);
  }
  for (const auto& r : DrawColorResponses(4, 3, false)) EXPECT_EQ(r.gain, Eigen::Vector3f::Ones());
}

}  // namespace
}  // namespace ensemble::sim
