#include "calib/color.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/take.h"
#include "simulators/studio_sim.h"
#include "simulators/textures.h"

namespace ensemble::calib {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

// A directory under the system's temp directory, removed with everything in it.
class TempDir {
 public:
  explicit TempDir(const std::string& name)
      : path_(fs::temp_directory_path() / (name + "-" + std::to_string(getpid()))) {
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  std::string Sub(const std::string& name) const { return (path_ / name).string(); }

 private:
  fs::path path_;
};

// ---- CIEDE2000 ----------------------------------------------------------------------------

struct Pair {
  Lab x, y;
  double de00;
};

// Sharma, Wu and Dalal (2005), Table 1: pairs 1, 2, 4, 7, 8, 9, 11, 13, 16, 17, 19, 21, 25, 27,
// 29, 31, 33 and 34 (chroma and hue differences, the hue-angle wrap, the mean-hue cases,
// large differences, near-neutrals and darks).
const std::vector<Pair>& SharmaPairs() {
  static const std::vector<Pair> pairs = {
      {{50.0, 2.6772, -79.7751}, {50.0, 0.0, -82.7485}, 2.0425},
      {{50.0, 3.1571, -77.2803}, {50.0, 0.0, -82.7485}, 2.8615},
      {{50.0, -1.3802, -84.2814}, {50.0, 0.0, -82.7485}, 1.0000},
      {{50.0, 0.0, 0.0}, {50.0, -1.0, 2.0}, 2.3669},
      {{50.0, -1.0, 2.0}, {50.0, 0.0, 0.0}, 2.3669},
      {{50.0, 2.4900, -0.0010}, {50.0, -2.4900, 0.0009}, 7.1792},
      {{50.0, 2.4900, -0.0010}, {50.0, -2.4900, 0.0011}, 7.2195},
      {{50.0, -0.0010, 2.4900}, {50.0, 0.0009, -2.4900}, 4.8045},
      {{50.0, 2.5, 0.0}, {50.0, 0.0, -2.5}, 4.3065},
      {{50.0, 2.5, 0.0}, {73.0, 25.0, -18.0}, 27.1492},
      {{50.0, 2.5, 0.0}, {56.0, -27.0, -3.0}, 31.9030},
      {{50.0, 2.5, 0.0}, {50.0, 3.1736, 0.5854}, 1.0000},
      {{60.2574, -34.0099, 36.2677}, {60.4626, -34.1751, 39.4387}, 1.2644},
      {{61.2901, 3.7196, -5.3901}, {61.4292, 2.2480, -4.9620}, 1.8731},
      {{22.7233, 20.0904, -46.6940}, {23.0331, 14.9730, -42.5619}, 2.0373},
      {{90.8027, -2.0831, 1.4410}, {91.1528, -1.6435, 0.0447}, 1.4441},
      {{6.7747, -0.2908, -2.4247}, {5.8714, -0.0985, -2.2286}, 0.6377},
      {{2.0776, 0.0795, -1.1350}, {0.9033, -0.0636, -0.5514}, 0.9082},
  };
  return pairs;
}

TEST(Ciede2000, MatchesThePublishedTestPairs) {
  for (const Pair& p : SharmaPairs()) {
    EXPECT_NEAR(Ciede2000(p.x, p.y), p.de00, 1e-4)
        << "(" << p.x.l << ", " << p.x.a << ", " << p.x.b << ") vs (" << p.y.l << ", " << p.y.a
        << ", " << p.y.b << ")";
    EXPECT_NEAR(Ciede2000(p.y, p.x), p.de00, 1e-4) << "the formula is symmetric";
  }
  EXPECT_EQ(Ciede2000({40, 10, -5}, {40, 10, -5}), 0.0);
}

TEST(SrgbToLab, GivesTheD65ValuesOfWhiteGreyAndPrimaries) {
  const Lab white = SrgbToLab({255, 255, 255});
  EXPECT_NEAR(white.l, 100.0, 1e-4);
  EXPECT_NEAR(white.a, 0.0, 1e-4);
  EXPECT_NEAR(white.b, 0.0, 1e-4);
  const Lab grey = SrgbToLab({119, 119, 119});
  EXPECT_NEAR(grey.l, 50.0, 0.1);
  EXPECT_NEAR(grey.a, 0.0, 1e-4);
  const Lab red = SrgbToLab({255, 0, 0});  // the textbook sRGB red
  EXPECT_NEAR(red.l, 53.24, 0.01);
  EXPECT_NEAR(red.a, 80.09, 0.01);
  EXPECT_NEAR(red.b, 67.20, 0.01);
  EXPECT_NEAR(SrgbToLab({0, 0, 0}).l, 0.0, 1e-9);
}

TEST(ColorChart, IsTheChartTheSimulatorPrints) {
  const auto& sim_chart = sim::ColorChartSrgb();
  ASSERT_EQ(sim_chart.size(), static_cast<std::size_t>(kChartPatchCount));
  for (int p = 0; p < kChartPatchCount; ++p) {
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(ColorCheckerSrgb()[p][c], 255 * sim_chart[p][c], 1e-3);
  }
  EXPECT_EQ(ChartPatchName(0), "dark skin");
  EXPECT_EQ(ChartPatchName(kFirstNeutralPatch), "white");
  EXPECT_EQ(ChartPatchName(23), "black");
  EXPECT_EQ(ChartPatchName(24), "?");
}

// ---- Fits on synthetic charts -------------------------------------------------------------

double SrgbToLinear(double v01) {
  return v01 <= 0.04045 ? v01 / 12.92 : std::pow((v01 + 0.055) / 1.055, 2.4);
}

// The chart as a camera with the simulator's sensor model records it (no noise, no vignetting).
PatchColors SeenBy(const cv::Matx33d& gain_times_mix, double gamma) {
  PatchColors out;
  for (int p = 0; p < kChartPatchCount; ++p) {
    cv::Vec3d linear;
    for (int c = 0; c < 3; ++c) linear[c] = SrgbToLinear(ColorCheckerSrgb()[p][c] / 255.0);
    const cv::Vec3d v = gain_times_mix * linear;
    for (int c = 0; c < 3; ++c) out[p][c] = 255.0 * std::pow(std::clamp(v[c], 0.0, 1.0), 1 / gamma);
  }
  return out;
}

TEST(FitColorCorrection, RecoversTheGammasAndMapsOneSensorOntoAnother) {
  const cv::Matx33d camera(0.85 * 0.92, 0.85 * 0.05, 0.85 * 0.03,  //
                           1.05 * 0.02, 1.05 * 0.95, 1.05 * 0.03,  //
                           0.80 * 0.04, 0.80 * 0.01, 0.80 * 0.95);
  const cv::Matx33d reference(1.0, 0.0, 0.0, 0.0, 0.9, 0.0, 0.0, 0.0, 1.05);
  const PatchColors camera_rgb = SeenBy(camera, 1.9);
  const PatchColors reference_rgb = SeenBy(reference, 2.4);
  // Not exact: crosstalk mixes the published neutrals' slightly unequal channels.
  EXPECT_NEAR(FitResponseGamma(camera_rgb).value(), 1.9, 1e-3);
  EXPECT_NEAR(FitResponseGamma(reference_rgb).value(), 2.4, 1e-3);

  const ChartDifference before = CompareCharts(camera_rgb, reference_rgb);
  EXPECT_GT(before.mean_de00, 8.0);
  for (CcmShape shape : {CcmShape::k3x3, CcmShape::k4x3}) {
    ColorFitOptions options;
    options.shape = shape;
    const auto fit = FitColorCorrection(CameraId(4), camera_rgb, reference_rgb, options);
    ASSERT_TRUE(fit.ok()) << fit.status().ToString();
    EXPECT_EQ(fit->camera, CameraId(4));
    EXPECT_EQ(fit->ccm.rows, shape == CcmShape::k3x3 ? 3 : 4);
    PatchColors corrected;
    for (int p = 0; p < kChartPatchCount; ++p) corrected[p] = fit->Apply(camera_rgb[p]);
    EXPECT_LT(CompareCharts(corrected, reference_rgb).mean_de00, 0.3) << CcmShapeName(shape);
  }
}

TEST(FitColorCorrection, RefusesChartsThatAreMostlyClipped) {
  const PatchColors bright = SeenBy(cv::Matx33d::eye() * 4.0, 2.2);  // four stops over
  const auto fit = FitColorCorrection(CameraId(2), bright, SeenBy(cv::Matx33d::eye(), 2.2), {});
  ASSERT_FALSE(fit.ok());
  EXPECT_THAT(fit.status().message(), HasSubstr("cam2"));
  EXPECT_THAT(fit.status().message(), HasSubstr("exposure"));
}

TEST(CameraColorCorrection, IdentityLeavesImagesAlone) {
  const CameraColorCorrection identity = CameraColorCorrection::Identity(CameraId(1));
  EXPECT_TRUE(identity.IsIdentity());
  const cv::Vec3d c = identity.Apply({12.5, 128, 250});
  EXPECT_NEAR(c[0], 12.5, 1e-9);
  EXPECT_NEAR(c[2], 250, 1e-9);
  Image image(4, 2, PixelFormat::kRGB8);
  for (std::size_t i = 0; i < image.size_bytes(); ++i)
    image.data()[i] = static_cast<std::uint8_t>(i * 9);
  EXPECT_TRUE(SamePixels(ApplyColorCorrection(image, identity).value(), image));
  EXPECT_FALSE(ApplyColorCorrection(Image(4, 2, PixelFormat::kBayerGR8), identity).ok());
}

TEST(ColorCorrectionFile, RoundTripsAndNamesWhatIsWrong) {
  const TempDir dir("ensemble-color-file");
  StudioColorCorrection set;
  set.reference = CameraId(2);
  set.cameras.push_back(CameraColorCorrection::Identity(CameraId(2)));
  CameraColorCorrection other;
  other.camera = CameraId(7);
  other.source_gamma = 1.93;
  other.reference_gamma = 2.41;
  other.ccm = (cv::Mat_<double>(4, 3) << 1.1, 0.02, -0.01, 0.03, 0.9, 0.0, -0.02, 0.01, 1.2, 0.001,
               0.002, 0.003);
  set.cameras.push_back(other);
  const std::string path = dir.Sub("color.yaml");
  ASSERT_TRUE(WriteColorCorrection(set, path).ok());
  const auto back = ReadColorCorrection(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->reference, CameraId(2));
  ASSERT_EQ(back->cameras.size(), 2u);
  EXPECT_TRUE(back->Find(CameraId(2))->IsIdentity());
  const CameraColorCorrection* seven = back->Find(CameraId(7));
  ASSERT_NE(seven, nullptr);
  EXPECT_DOUBLE_EQ(seven->source_gamma, 1.93);
  EXPECT_DOUBLE_EQ(seven->reference_gamma, 2.41);
  EXPECT_EQ(cv::norm(seven->ccm, other.ccm, cv::NORM_INF), 0.0);

  auto write = [&](const std::string& text) {
    std::ofstream(path) << "%YAML:1.0\n" << text;
    return ReadColorCorrection(path).status().message();
  };
  EXPECT_THAT(write("cameras: []\n"), HasSubstr("reference_camera"));
  EXPECT_THAT(write("reference_camera: 1\ncameras:\n  - id: 1\n    source_gamma: 2.2\n"),
              HasSubstr("cameras[0]: missing number 'reference_gamma'"));
  EXPECT_THAT(write("reference_camera: 1\ncameras:\n  - id: 1\n    source_gamma: 2.2\n"
                    "    reference_gamma: 2.2\n    ccm: !!opencv-matrix\n      rows: 2\n"
                    "      cols: 3\n      dt: d\n      data: [1, 0, 0, 0, 1, 0]\n"),
              HasSubstr("'ccm' is 2x3"));
  EXPECT_THAT(write("reference_camera: 3\ncameras: []\n"), HasSubstr("cam3 has no entry"));
  EXPECT_EQ(ReadColorCorrection(dir.Sub("missing.yaml")).status().code(), StatusCode::kNotFound);
}

TEST(ColorCalibOptions, RefuseNonsense) {
  ColorCalibOptions options;
  EXPECT_TRUE(options.Validate().ok());
  options.frame_step = 0;
  EXPECT_THAT(options.Validate().message(), HasSubstr("frame_step"));
  options = {};
  options.max_frames = -1;
  EXPECT_THAT(options.Validate().message(), HasSubstr("max_frames"));
  options = {};
  options.detection.max_obliquity_deg = 95;
  EXPECT_THAT(options.Validate().message(), HasSubstr("max_obliquity_deg"));
  options = {};
  options.fit.saturated_dn = 20;
  EXPECT_THAT(options.Validate().message(), HasSubstr("saturated_dn"));
  EXPECT_FALSE(DetectChart(Image(8, 8, PixelFormat::kMono8), {}).ok());
}

// ---- Rendered takes -----------------------------------------------------------------------

// A colorchart take from the first `frames` frames on a ring of `cameras`.
void RenderChartTake(const std::string& dir, int cameras, int frames, std::uint32_t seed) {
  sim::SimOptions options = sim::ColorChartTakeOptions(cameras, seed);
  options.frames = frames;
  const auto rendered = sim::RenderTakes(options, dir, nullptr);
  ASSERT_TRUE(rendered.ok()) << rendered.status().ToString();
}

// Eight cameras and the chart's first 30 frames (its normal turns through 108° of azimuth): the
// cameras on that side of the ring see it, the far side does not. One render for every check
// (the render and the calibration take most of this suite's time).
//
// The start: the sim's per-camera responses (gains ±40/20/40 %, gamma 2.2 ± 0.5, crosstalk up
// to 15 %) differ from one reference camera by an amount that depends on the draw; seed 3 starts
// from 15.3 ΔE00. bench/calib/color_bench runs the whole turn on 16 cameras over many seeds.
TEST(ColorCalibTake, CorrectsEveryCameraThatSawTheChartToWithinTwoDeltaE00) {
  const TempDir dir("ensemble-color-test");
  const std::string take = dir.Sub("chart");
  ASSERT_NO_FATAL_FAILURE(RenderChartTake(take, 8, 30, 3));
  std::vector<std::string> progress;
  const auto calibrated =
      CalibrateColorFromTake(take, {}, [&](const std::string& line) { progress.push_back(line); });
  ASSERT_TRUE(calibrated.ok()) << calibrated.status().ToString();
  const ColorCalibResult& r = *calibrated;
  const CameraColorReport* ref = r.Find(CameraId(0));
  ASSERT_NE(ref, nullptr);
  EXPECT_FALSE(progress.empty());

  {
    SCOPED_TRACE("the acceptance: before >= 8, after <= 2 ΔE00 for every camera that saw it");
    EXPECT_EQ(r.corrections.reference, CameraId(0));  // the first camera by default
    ASSERT_EQ(r.cameras.size(), 8u);
    int corrected = 0;
    for (const CameraColorReport& c : r.cameras) {
      if (!c.status.ok()) {
        EXPECT_THAT(c.status.message(), HasSubstr(ToString(c.camera) + " never saw"));
        EXPECT_EQ(r.corrections.Find(c.camera), nullptr);
        continue;
      }
      ++corrected;
      EXPECT_EQ(c.patches_measured, kChartPatchCount);
      EXPECT_GE(c.patches_fitted, 15);
      EXPECT_GT(c.measurement.frames_used.size(), 0u);
      EXPECT_LE(c.after.mean_de00, 2.0) << ToString(c.camera);
      EXPECT_LE(c.after.mean_de00, c.before.mean_de00) << ToString(c.camera);
      EXPECT_NE(r.corrections.Find(c.camera), nullptr);
    }
    EXPECT_GE(corrected, 4) << r.ToJson().dump(1);  // the reference and at least three others
    std::printf("mean ΔE00 before %.2f, after %.2f\n", r.MeanBefore(), r.MeanAfter());
    EXPECT_GE(r.MeanBefore(), 8.0);
    EXPECT_LE(r.MeanAfter(), 2.0);
    EXPECT_TRUE(r.corrections.Find(CameraId(0))->IsIdentity());
    EXPECT_EQ(ref->after.mean_de00, 0.0);
    EXPECT_FALSE(r.Find(CameraId(4))->status.ok());  // the far side of the ring

    const nlohmann::json j = r.ToJson();
    EXPECT_EQ(j["reference_camera"], 0);
    EXPECT_EQ(j["cameras"].size(), 8u);
    EXPECT_NEAR(j["delta_e00_mean_after"].get<double>(), r.MeanAfter(), 1e-12);
  }

  {
    SCOPED_TRACE("the fitted gammas are the simulator's true responses");
    const auto truth =
        nlohmann::json::parse(std::ifstream(fs::path(take) / "truth/color_response.json"));
    const double reference_gamma = truth[0]["gamma"].get<double>();
    for (const CameraColorCorrection& c : r.corrections.cameras) {
      EXPECT_NEAR(c.source_gamma, truth[c.camera.value()]["gamma"].get<double>(), 0.03)
          << ToString(c.camera);
      EXPECT_NEAR(c.reference_gamma, reference_gamma, 0.03) << ToString(c.camera);
    }
  }

  SCOPED_TRACE("the correction applied to images gives what the report says");
  const auto reader = TakeReader::Open(take).value();
  int checked = 0;
  for (const CameraColorReport& c : r.cameras) {
    if (!c.status.ok() || c.camera == r.corrections.reference) continue;
    const CameraColorCorrection& k = *r.corrections.Find(c.camera);
    // The measured patches, through the correction: exactly the report's "after".
    PatchColors corrected;
    for (int p = 0; p < kChartPatchCount; ++p) corrected[p] = k.Apply(c.measurement.rgb[p]);
    EXPECT_NEAR(CompareCharts(corrected, ref->measurement.rgb).mean_de00, c.after.mean_de00, 1e-9);

    // The same patches as an 8-bit image through ApplyColorCorrection: the same, up to rounding.
    Image patches(kChartPatchCount, 1, PixelFormat::kRGB8);
    for (int p = 0; p < kChartPatchCount; ++p) {
      for (int ch = 0; ch < 3; ++ch)
        patches.data()[3 * p + ch] =
            static_cast<std::uint8_t>(std::lround(c.measurement.rgb[p][ch]));
    }
    const Image out = ApplyColorCorrection(patches, k).value();
    PatchColors from_image;
    for (int p = 0; p < kChartPatchCount; ++p) {
      for (int ch = 0; ch < 3; ++ch) from_image[p][ch] = out.data()[3 * p + ch];
    }
    EXPECT_NEAR(CompareCharts(from_image, ref->measurement.rgb).mean_de00, c.after.mean_de00, 0.3)
        << ToString(c.camera);

    // A whole recorded frame, corrected, then measured again: its chart now matches the
    // reference camera's to within the frame-to-frame spread the medians remove.
    const FrameIndex frame = c.measurement.frames_used[c.measurement.frames_used.size() / 2];
    const Image rgb = ToRgb8(reader->Read(c.camera, frame).value().image).value();
    const ChartDetection seen = DetectChart(ApplyColorCorrection(rgb, k).value(), {}).value();
    ASSERT_TRUE(seen.usable()) << ToString(c.camera) << " " << ToString(frame) << ": "
                               << seen.rejected;
    EXPECT_LE(CompareCharts(seen.view.rgb, ref->measurement.rgb).mean_de00, c.after.mean_de00 + 1.0)
        << ToString(c.camera) << " " << ToString(frame);
    ++checked;
  }
  EXPECT_GE(checked, 3);
}

// Three cameras and two frames: the chart faces cam0; cam1 and cam2 (120° and 240° round the
// ring) never see it.
TEST(ColorCalibTake, ErrorsNameTheCameraAndSayWhatToDo) {
  const TempDir dir("ensemble-color-errors");
  const std::string take = dir.Sub("chart");
  ASSERT_NO_FATAL_FAILURE(RenderChartTake(take, 3, 2, 3));

  const auto lenient = CalibrateColorFromTake(take, {});
  ASSERT_TRUE(lenient.ok()) << lenient.status().ToString();
  EXPECT_TRUE(lenient->Find(CameraId(0))->status.ok());
  EXPECT_EQ(lenient->Find(CameraId(1))->status.code(), StatusCode::kNotFound);
  EXPECT_THAT(lenient->Find(CameraId(2))->status.message(),
              HasSubstr("cam2 never saw a usable chart in the 2 frames"));
  EXPECT_EQ(lenient->corrections.cameras.size(), 1u);

  ColorCalibOptions options;
  options.reference = CameraId(9);
  auto r = CalibrateColorFromTake(take, options);
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("cam9 is not in take"));

  options.reference = CameraId(1);
  r = CalibrateColorFromTake(take, options);
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(r.status().message(), HasSubstr("reference camera cam1 never saw"));
  EXPECT_THAT(r.status().message(), HasSubstr("saw it the reference: cam0"));

  options.reference.reset();
  options.require_every_camera = true;
  r = CalibrateColorFromTake(take, options);
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(r.status().message(), HasSubstr("2 of 3 cameras have no colour correction"));
  EXPECT_THAT(r.status().message(), HasSubstr("cam1 never saw"));
  EXPECT_THAT(r.status().message(), HasSubstr("cam2 never saw"));

  EXPECT_EQ(CalibrateColorFromTake(dir.Sub("nowhere"), {}).status().code(), StatusCode::kNotFound);
}

TEST(ColorCalibTake, ATakeWithoutTheChartSaysSo) {
  const TempDir dir("ensemble-color-empty");
  sim::SimOptions options;
  options.scenario = "empty";
  options.frames = 2;
  options.rig.camera_count = 2;
  options.rig.width_px = 400;
  options.rig.height_px = 300;
  options.write_silhouettes = options.write_occupancy = options.write_meshes = false;
  ASSERT_TRUE(sim::RenderTakes(options, dir.Sub("empty"), nullptr).ok());
  const auto r = CalibrateColorFromTake(dir.Sub("empty"), {});
  EXPECT_EQ(r.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(r.status().message(), HasSubstr("no usable 24-patch colour chart"));
  EXPECT_THAT(r.status().message(), HasSubstr("2 frames read from each of 2 cameras"));
}

}  // namespace
}  // namespace ensemble::calib
