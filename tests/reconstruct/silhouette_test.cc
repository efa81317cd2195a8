// Silhouette extraction on the simulated 16-camera studio, against the renderer's true
// silhouettes (its label images), and the background model's checks and errors.
#include "reconstruct/silhouette.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <thread>
#include <tuple>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "simulators/studio_sim.h"

namespace ensemble::reconstruct {
namespace {

using ::testing::HasSubstr;

constexpr int kEmptyFrames = 6;
// Take frames of `handshake` with both actors in every view: walking up, shaking hands,
// stepping back.
constexpr int kActionFrames[] = {60, 120, 180};

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// One camera's frames of the simulated studio: the empty clip, and the action frames with
// their true silhouettes.
struct CameraFrames {
  std::vector<Image> empty;
  Image held_out;  // one more frame of the empty studio, not learned from
  std::vector<Image> action;
  std::vector<SilhouetteMask> truth;
};

// The simulated studio (1600×1200 BayerGR8, the default ring rig, cameras `cameras` of its 16)
// with one backdrop, rendered in memory once per process. The empty clip's frames have other
// frame indices than the action's, so every frame has its own sensor noise.
const std::vector<CameraFrames>& Studio(sim::Backdrop backdrop, const std::vector<int>& cameras,
                                        PixelFormat format = PixelFormat::kBayerGR8) {
  static std::map<std::tuple<sim::Backdrop, std::vector<int>, PixelFormat>,
                  std::unique_ptr<std::vector<CameraFrames>>>
      cache;
  auto& slot = cache[{backdrop, cameras, format}];
  if (slot) return *slot;
  const auto t0 = std::chrono::steady_clock::now();
  StudioCalibration rig = sim::MakeRingRig(sim::RingRigOptions()).value();
  std::vector<Camera> chosen;
  for (int c : cameras) chosen.push_back(rig.cameras.at(c));
  rig.cameras = chosen;
  const int n = static_cast<int>(cameras.size());
  sim::LookOptions look;
  look.backdrop = backdrop;
  const std::vector<sim::ColorResponse> every = sim::DrawColorResponses(16, 1, false);
  std::vector<sim::ColorResponse> responses;
  for (int c : cameras) responses.push_back(every.at(c));
  const sim::Renderer renderer(rig, responses, look, sim::LoadTextures().value());
  const sim::Scenario& handshake = *sim::FindScenario("handshake");
  sim::TakePlan plan;
  plan.actors = {0, 1};
  plan.frame_count = handshake.frame_count;
  const sim::Scenario& empty = *sim::FindScenario("empty");
  sim::TakePlan empty_plan;
  empty_plan.frame_count = kEmptyFrames;
  const std::vector<sim::Primitive> nothing = sim::SampleScene(empty, empty_plan, 0).primitives;
  std::vector<sim::SceneFrame> scenes;
  for (int f : kActionFrames) scenes.push_back(sim::SampleScene(handshake, plan, f));

  slot = std::make_unique<std::vector<CameraFrames>>(n);
  sim::ParallelFor(n, 0, [&](int c) {
    CameraFrames& out = (*slot)[c];
    for (int f = 0; f < kEmptyFrames; ++f) {
      Image image;
      // Frame indices past the action's: noise of its own.
      renderer.Render(c, nothing, 1000 + f, format, &image, nullptr);
      out.empty.push_back(std::move(image));
    }
    renderer.Render(c, nothing, 2000, format, &out.held_out, nullptr);
    for (std::size_t k = 0; k < scenes.size(); ++k) {
      Image image;
      std::vector<std::uint8_t> labels;
      renderer.Render(c, scenes[k].primitives, kActionFrames[k], format, &image, &labels);
      const cv::Mat label_mat(image.height_px(), image.width_px(), CV_8UC1, labels.data());
      out.truth.push_back(SilhouetteMask::FromMat(label_mat));
      out.action.push_back(std::move(image));
    }
  });
  std::printf("rendered %d cameras of the %s studio: %.1f s\n", n,
              backdrop == sim::Backdrop::kUniform ? "grey" : "chroma-green",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return *slot;
}

std::vector<int> AllCameras() {
  std::vector<int> all(16);
  for (int c = 0; c < 16; ++c) all[c] = c;
  return all;
}

// Two cameras (one high, one low) for the tests that need real frames but not the whole rig.
const std::vector<CameraFrames>& SmallStudio(sim::Backdrop backdrop = sim::Backdrop::kUniform) {
  return Studio(backdrop, {2, 9});
}

struct IoUSummary {
  std::vector<double> per_camera;  // median over the action frames
  double worst = 1;
  double median = 1;
  std::int64_t held_out_foreground_px = 0;  // over every camera's held-out empty frame
};

// Every camera's model learned from its empty clip; its silhouettes against the truth.
IoUSummary MeasureIoU(const std::vector<CameraFrames>& studio, const SilhouetteOptions& options,
                      const char* what) {
  IoUSummary s;
  s.per_camera.assign(studio.size(), 0);
  std::vector<std::int64_t> held_out(studio.size(), 0);
  sim::ParallelFor(static_cast<int>(studio.size()), 0, [&](int c) {
    const BackgroundModel model = BackgroundModel::Learn(studio[c].empty, options).value();
    std::vector<double> ious;
    for (std::size_t k = 0; k < studio[c].action.size(); ++k) {
      const SilhouetteMask mask = model.Extract(studio[c].action[k]).value();
      ious.push_back(SilhouetteIoU(mask, studio[c].truth[k]));
    }
    s.per_camera[c] = Median(ious);
    held_out[c] = model.Extract(studio[c].held_out).value().CountForeground();
  });
  s.worst = *std::min_element(s.per_camera.begin(), s.per_camera.end());
  s.median = Median(s.per_camera);
  for (std::int64_t n : held_out) s.held_out_foreground_px += n;
  std::printf("%s: IoU per camera (median over frames): median %.4f, worst %.4f;", what, s.median,
              s.worst);
  for (double iou : s.per_camera) std::printf(" %.4f", iou);
  std::printf("; foreground on empty frames: %lld px\n",
              static_cast<long long>(s.held_out_foreground_px));
  return s;
}

// The acceptance: IoU ≥ 0.98 per camera (median over frames) on the 16-camera studio.
void ExpectEveryCameraAtLeast(const IoUSummary& s, double min_iou) {
  for (std::size_t c = 0; c < s.per_camera.size(); ++c) {
    EXPECT_GE(s.per_camera[c], min_iou) << "camera " << c;
  }
}

TEST(Silhouette, GreyBackdropSilhouettesMatchTheTruth) {
  const auto& studio = Studio(sim::Backdrop::kUniform, AllCameras());
  SilhouetteOptions options;  // the defaults: statistical, with shadow suppression
  IoUSummary s = MeasureIoU(studio, options, "statistical, grey");
  ExpectEveryCameraAtLeast(s, 0.98);
  // Noise alone never survives the clean-up.
  EXPECT_EQ(s.held_out_foreground_px, 0);

  // OpenCV's MOG2, with the default options; what it reaches here (see the report).
  options = {};
  options.method = SilhouetteMethod::kMog2;
  s = MeasureIoU(studio, options, "mog2, grey");
  ExpectEveryCameraAtLeast(s, 0.98);
  EXPECT_EQ(s.held_out_foreground_px, 0);
}

TEST(Silhouette, GreenBackdropSilhouettesMatchTheTruth) {
  const auto& studio = Studio(sim::Backdrop::kChromaGreen, AllCameras());
  SilhouetteOptions options;
  options.method = SilhouetteMethod::kChromaKey;
  IoUSummary s = MeasureIoU(studio, options, "chroma key, green");
  ExpectEveryCameraAtLeast(s, 0.98);
  EXPECT_EQ(s.held_out_foreground_px, 0);

  options.method = SilhouetteMethod::kStatistical;
  s = MeasureIoU(studio, options, "statistical, green");
  ExpectEveryCameraAtLeast(s, 0.98);
  EXPECT_EQ(s.held_out_foreground_px, 0);
}

// The chroma key ignores brightness on the screen: a shadow of any depth on the green backdrop
// is background, where the statistical model (rightly, for a grey floor) calls a deep shadow
// an object.
TEST(Silhouette, ChromaKeyIgnoresShadowsOnTheScreen) {
  const CameraFrames& cam = SmallStudio(sim::Backdrop::kChromaGreen)[1];
  SilhouetteOptions key_options;
  key_options.method = SilhouetteMethod::kChromaKey;
  const BackgroundModel key = BackgroundModel::Learn(cam.empty, key_options).value();
  const BackgroundModel statistical = BackgroundModel::Learn(cam.empty, {}).value();
  // Camera 9 (2.3 m high) sees the green backdrop above its image centre.
  const cv::Mat mean = key.MeanRgb();
  const cv::Rect patch(700, 150, 200, 100);
  for (int y = patch.y; y < patch.y + patch.height; y += 10) {
    for (int x = patch.x; x < patch.x + patch.width; x += 10) {
      const cv::Vec3b m = mean.at<cv::Vec3b>(y, x);
      ASSERT_GT(m[1], std::max(m[0], m[2]) + 40) << "not the green backdrop at " << x << "," << y;
    }
  }
  Image shadowed = cam.held_out;
  shadowed.AsMat()(patch) *= 0.7;  // a shadow that takes half the light (gamma 2.2)
  EXPECT_EQ(key.Extract(shadowed).value().CountForeground(), 0);
  EXPECT_GE(statistical.Extract(shadowed).value().CountForeground(), patch.area() * 99 / 100);
}

// The learned noise is the renderer's: 1 DN read noise plus 1.5 % of the signal per sample
// (demosaicing averages two or four samples for the interpolated channels).
TEST(Silhouette, LearnedMeanAndNoiseMatchTheSensor) {
  const auto& studio = SmallStudio();
  const BackgroundModel model = BackgroundModel::Learn(studio[0].empty, {}).value();
  EXPECT_EQ(model.width_px(), 1600);
  EXPECT_EQ(model.height_px(), 1200);
  EXPECT_EQ(model.format(), PixelFormat::kBayerGR8);
  EXPECT_EQ(model.frames_learned(), kEmptyFrames);
  const cv::Mat mean = model.MeanRgb();
  const cv::Mat sigma = model.NoiseSigma();
  // A pixel of the grey backdrop at the image centre, against the noise model: σ of a single
  // sample (1 + 0.015 × value) is the largest a channel can have, σ / 2 the smallest.
  const cv::Vec3b m = mean.at<cv::Vec3b>(600, 800);
  const cv::Vec3f s = sigma.at<cv::Vec3f>(600, 800);
  for (int c = 0; c < 3; ++c) {
    const double single = 1.0 + 0.015 * m[c];
    EXPECT_LE(s[c], 1.15 * single) << "channel " << c;
    EXPECT_GE(s[c], 0.4 * single) << "channel " << c;
  }
}

// Shadows and highlights (the simulator casts none: its background radiance does not depend
// on the actors) on a real empty frame, made by hand: the same chromaticity at another
// brightness is background within the bounds, foreground outside them; another colour at the
// same brightness is foreground.
TEST(Silhouette, ShadowsAndHighlightsAreBackgroundOtherColoursAreNot) {
  const auto& studio = SmallStudio();
  std::vector<Image> clip;
  for (const Image& f : studio[0].empty) clip.push_back(ToRgb8(f).value());
  const Image base = ToRgb8(studio[0].held_out).value();
  SilhouetteOptions options;
  const BackgroundModel model = BackgroundModel::Learn(clip, options).value();
  const cv::Rect patch(600, 500, 200, 150);  // the grey backdrop of camera 2
  auto with_patch = [&](const std::function<cv::Vec3b(cv::Vec3b)>& change) {
    Image frame = base;
    cv::Mat m = frame.AsMat();
    for (int y = patch.y; y < patch.y + patch.height; ++y) {
      for (int x = patch.x; x < patch.x + patch.width; ++x) {
        m.at<cv::Vec3b>(y, x) = change(m.at<cv::Vec3b>(y, x));
      }
    }
    return model.Extract(frame).value().CountForeground();
  };
  auto scale = [](double k) {
    return [k](cv::Vec3b p) {
      return cv::Vec3b(cv::saturate_cast<std::uint8_t>(p[0] * k),
                       cv::saturate_cast<std::uint8_t>(p[1] * k),
                       cv::saturate_cast<std::uint8_t>(p[2] * k));
    };
  };
  const std::int64_t area = patch.area();
  EXPECT_EQ(with_patch(scale(0.93)), 0);               // a soft shadow
  EXPECT_EQ(with_patch(scale(1.1)), 0);                // a highlight
  EXPECT_GE(with_patch(scale(0.6)), area * 99 / 100);  // too dark for a shadow: an object
  EXPECT_GE(with_patch(scale(1.3)), area * 99 / 100);  // too bright for a highlight
  // Bluer at the same brightness: a grey-blue object in front of the grey floor.
  EXPECT_GE(with_patch([](cv::Vec3b p) {
              return cv::Vec3b(cv::saturate_cast<std::uint8_t>(p[0] - 12), p[1],
                               cv::saturate_cast<std::uint8_t>(p[2] + 12));
            }),
            area * 99 / 100);

  // Without suppression the shadow is foreground.
  options.shadow_min_brightness = 1;
  options.highlight_max_brightness = 1;
  const BackgroundModel plain = BackgroundModel::Learn(clip, options).value();
  Image shadowed = base;
  shadowed.AsMat()(patch) *= 0.93;
  EXPECT_GE(plain.Extract(shadowed).value().CountForeground(), area * 99 / 100);
}

// The strip-wise demosaicing inside Extract is the whole-image one: a model of the Bayer clip
// and a model of the same clip demosaiced beforehand give the same silhouettes (without the
// Bayer-only steps: the cell pass, the edge correction and the noise smoothing by cell place).
TEST(Silhouette, BayerFramesGiveTheSilhouettesOfTheirDemosaicedImages) {
  const auto& cam = SmallStudio()[1];
  std::vector<Image> rgb_clip;
  for (const Image& f : cam.empty) rgb_clip.push_back(ToRgb8(f).value());
  SilhouetteOptions options;
  options.coarse_to_fine = false;
  options.edge_sample_sigma = 0;
  options.noise_smoothing_radius_px = 0;
  const BackgroundModel bayer = BackgroundModel::Learn(cam.empty, options).value();
  const BackgroundModel rgb = BackgroundModel::Learn(rgb_clip, options).value();
  for (const Image& frame : cam.action) {
    const SilhouetteMask a = bayer.Extract(frame).value();
    const SilhouetteMask b = rgb.Extract(ToRgb8(frame).value()).value();
    EXPECT_GT(a.CountForeground(), 10000);
    EXPECT_EQ(SilhouetteIoU(a, b), 1.0);
  }
}

// Demosaicing puts a one-pixel rim of the actors' colour around them; the edge correction
// removes it (the rim is most of the error without it).
TEST(Silhouette, EdgeCorrectionRemovesTheDemosaicingRim) {
  const auto& cam = SmallStudio()[1];
  SilhouetteOptions options;
  const BackgroundModel corrected = BackgroundModel::Learn(cam.empty, options).value();
  options.edge_sample_sigma = 0;
  const BackgroundModel plain = BackgroundModel::Learn(cam.empty, options).value();
  for (std::size_t k = 0; k < cam.action.size(); ++k) {
    const SilhouetteMask a = corrected.Extract(cam.action[k]).value();
    const SilhouetteMask b = plain.Extract(cam.action[k]).value();
    const double with = SilhouetteIoU(a, cam.truth[k]), without = SilhouetteIoU(b, cam.truth[k]);
    std::printf("frame %d: IoU %.4f with the edge correction, %.4f without\n", kActionFrames[k],
                with, without);
    EXPECT_GT(with, without + 0.01);
    // Without it, the silhouette is larger than the truth by about its outline.
    EXPECT_GT(b.CountForeground(), cam.truth[k].CountForeground() * 102 / 100);
  }
}

// Cells first, pixels at the edge only: the silhouettes of testing every pixel, but for a few
// pixels (specks and pinholes), for the statistical model and the key.
TEST(Silhouette, CoarseToFineGivesThePixelByPixelSilhouettes) {
  for (sim::Backdrop backdrop : {sim::Backdrop::kUniform, sim::Backdrop::kChromaGreen}) {
    const auto& studio = SmallStudio(backdrop);
    SilhouetteOptions options;
    if (backdrop == sim::Backdrop::kChromaGreen) options.method = SilhouetteMethod::kChromaKey;
    for (const CameraFrames& cam : studio) {
      options.coarse_to_fine = true;
      const BackgroundModel fast = BackgroundModel::Learn(cam.empty, options).value();
      options.coarse_to_fine = false;
      const BackgroundModel every_pixel = BackgroundModel::Learn(cam.empty, options).value();
      for (std::size_t k = 0; k < cam.action.size(); ++k) {
        const SilhouetteMask a = fast.Extract(cam.action[k]).value();
        const SilhouetteMask b = every_pixel.Extract(cam.action[k]).value();
        EXPECT_GE(SilhouetteIoU(a, b), 0.999);
        EXPECT_NEAR(SilhouetteIoU(a, cam.truth[k]), SilhouetteIoU(b, cam.truth[k]), 0.001);
      }
    }
  }
}

// The other three Bayer layouts, cut out of the BayerGR8 frames one pixel off (a column less on
// each side turns GR into RG, a row less GR into BG, both GR into GB): each cell's samples are
// found where its layout puts them, cell by cell and pixel by pixel.
TEST(Silhouette, EveryBayerLayout) {
  const CameraFrames& cam = SmallStudio()[0];
  auto cut = [](const Image& image, int dx, int dy, PixelFormat format) {
    const int w = image.width_px() - 2 * dx, h = image.height_px() - 2 * dy;
    Image out(w, h, format);
    image.AsMat()(cv::Rect(dx, dy, w, h)).copyTo(out.AsMat());
    return out;
  };
  for (const auto& [dx, dy, format] :
       {std::tuple{1, 0, PixelFormat::kBayerRG8}, std::tuple{0, 1, PixelFormat::kBayerBG8},
        std::tuple{1, 1, PixelFormat::kBayerGB8}}) {
    std::vector<Image> clip;
    for (const Image& f : cam.empty) clip.push_back(cut(f, dx, dy, format));
    SilhouetteOptions options;
    const BackgroundModel fast = BackgroundModel::Learn(clip, options).value();
    options.coarse_to_fine = false;
    const BackgroundModel every_pixel = BackgroundModel::Learn(clip, options).value();
    for (std::size_t k = 0; k < cam.action.size(); ++k) {
      const Image frame = cut(cam.action[k], dx, dy, format);
      const cv::Mat truth =
          cam.truth[k].ToMat()(cv::Rect(dx, dy, frame.width_px(), frame.height_px()));
      const SilhouetteMask a = fast.Extract(frame).value();
      EXPECT_GE(SilhouetteIoU(a, SilhouetteMask::FromMat(truth.clone())), 0.98)
          << PixelFormatName(format);
      EXPECT_GE(SilhouetteIoU(a, every_pixel.Extract(frame).value()), 0.999)
          << PixelFormatName(format);
    }
  }
}

// RGB8 and Mono8 cameras: RGB8 has every pixel's colour (no demosaicing rim); Mono8 has no
// chromaticity, so the test falls back to brightness and misses what is as bright as the
// background behind it. Models of different formats used in turn on one thread do not disturb
// each other (their scratch buffers are reused).
TEST(Silhouette, OtherPixelFormats) {
  const CameraFrames& rgb = Studio(sim::Backdrop::kUniform, {9}, PixelFormat::kRGB8)[0];
  const CameraFrames& mono = Studio(sim::Backdrop::kUniform, {9}, PixelFormat::kMono8)[0];
  const CameraFrames& bayer = SmallStudio()[1];  // the same camera
  const BackgroundModel rgb_model = BackgroundModel::Learn(rgb.empty, {}).value();
  const BackgroundModel mono_model = BackgroundModel::Learn(mono.empty, {}).value();
  const BackgroundModel bayer_model = BackgroundModel::Learn(bayer.empty, {}).value();
  std::vector<double> rgb_iou, mono_iou;
  for (std::size_t k = 0; k < rgb.action.size(); ++k) {
    const SilhouetteMask a = rgb_model.Extract(rgb.action[k]).value();
    const SilhouetteMask b = mono_model.Extract(mono.action[k]).value();
    const SilhouetteMask c = bayer_model.Extract(bayer.action[k]).value();
    rgb_iou.push_back(SilhouetteIoU(a, rgb.truth[k]));
    mono_iou.push_back(SilhouetteIoU(b, mono.truth[k]));
    // In turn on one thread, as each alone.
    EXPECT_EQ(SilhouetteIoU(rgb_model.Extract(rgb.action[k]).value(), a), 1.0);
    EXPECT_EQ(SilhouetteIoU(c, bayer_model.Extract(bayer.action[k]).value()), 1.0);
  }
  std::printf("camera 9: IoU RGB8 median %.4f, Mono8 median %.4f\n", Median(rgb_iou),
              Median(mono_iou));
  EXPECT_GE(Median(rgb_iou), 0.99);
  EXPECT_GE(Median(mono_iou), 0.93);
  EXPECT_EQ(rgb_model.Extract(rgb.held_out).value().CountForeground(), 0);
  EXPECT_EQ(mono_model.Extract(mono.held_out).value().CountForeground(), 0);
}

TEST(Silhouette, ConcurrentExtractionGivesTheSequentialResult) {
  const auto& cam = SmallStudio()[0];
  for (SilhouetteMethod method : {SilhouetteMethod::kStatistical, SilhouetteMethod::kMog2}) {
    SilhouetteOptions options;
    options.method = method;
    const BackgroundModel model = BackgroundModel::Learn(cam.empty, options).value();
    std::vector<SilhouetteMask> sequential;
    for (const Image& f : cam.action) sequential.push_back(model.Extract(f).value());
    std::vector<SilhouetteMask> parallel(2 * cam.action.size());
    std::vector<std::thread> threads;
    for (int t = 0; t < 3; ++t) {
      threads.emplace_back([&, t] {
        for (std::size_t k = t; k < parallel.size(); k += 3) {
          parallel[k] = model.Extract(cam.action[k % cam.action.size()]).value();
        }
      });
    }
    for (auto& th : threads) th.join();
    for (std::size_t k = 0; k < parallel.size(); ++k) {
      EXPECT_EQ(SilhouetteIoU(parallel[k], sequential[k % cam.action.size()]), 1.0)
          << SilhouetteMethodName(method) << " " << k;
    }
  }
}

TEST(Silhouette, ModelFilesRoundTrip) {
  const auto& cam = SmallStudio(sim::Backdrop::kChromaGreen)[1];
  const std::string dir = ::testing::TempDir() + "/silhouette_test_models";
  std::filesystem::create_directories(dir);
  for (SilhouetteMethod method :
       {SilhouetteMethod::kStatistical, SilhouetteMethod::kChromaKey, SilhouetteMethod::kMog2}) {
    SilhouetteOptions options;
    options.method = method;
    options.min_component_px = 321;  // not a default: the options travel with the model
    const BackgroundModel model = BackgroundModel::Learn(cam.empty, options).value();
    const std::string path = dir + "/" + std::string(SilhouetteMethodName(method)) + ".bgm";
    ASSERT_TRUE(model.Write(path).ok());
    const BackgroundModel read = BackgroundModel::Read(path).value();
    EXPECT_EQ(read.options().method, method);
    EXPECT_EQ(read.options().min_component_px, 321);
    EXPECT_EQ(read.frames_learned(), model.frames_learned());
    const SilhouetteMask a = model.Extract(cam.action[0]).value();
    EXPECT_GT(a.CountForeground(), 10000);
    EXPECT_EQ(SilhouetteIoU(a, read.Extract(cam.action[0]).value()), 1.0)
        << SilhouetteMethodName(method);
  }
  // A damaged file is refused.
  const std::string path = dir + "/statistical.bgm";
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(5000);
    f.put('\x5a');
  }
  const auto damaged = BackgroundModel::Read(path);
  ASSERT_FALSE(damaged.ok());
  EXPECT_EQ(damaged.status().code(), StatusCode::kDataLoss);
  EXPECT_THAT(damaged.status().message(), HasSubstr("checksum"));
  std::filesystem::resize_file(path, 100);
  EXPECT_EQ(BackgroundModel::Read(path).status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(BackgroundModel::Read(dir + "/none.bgm").status().code(), StatusCode::kNotFound);
  std::filesystem::remove_all(dir);
}

TEST(Silhouette, BadInputGivesClearErrors) {
  const auto& cam = SmallStudio()[0];
  // Too few frames.
  auto r = BackgroundModel::Learn({}, {});
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("at least 3 frames"));
  r = BackgroundModel::Learn({cam.empty[0], cam.empty[1]}, {});
  EXPECT_THAT(r.status().message(), HasSubstr("at least 3 frames"));
  // Frames of different cameras' formats or sizes.
  std::vector<Image> mixed(cam.empty.begin(), cam.empty.begin() + 3);
  mixed.push_back(ToRgb8(cam.empty[3]).value());
  r = BackgroundModel::Learn(mixed, {});
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(),
              HasSubstr("frame 3 of the empty-studio clip is 1600×1200 RGB8"));
  mixed.back() = Image(800, 600, PixelFormat::kBayerGR8);
  EXPECT_THAT(BackgroundModel::Learn(mixed, {}).status().message(), HasSubstr("800×600"));
  // An "empty" clip with the actors in two of its frames: named, with what to do.
  std::vector<Image> busy = cam.empty;
  busy[2] = cam.action[0];
  busy[5] = cam.action[2];
  r = BackgroundModel::Learn(busy, {});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("not empty: frame(s) 2 ("));
  EXPECT_THAT(r.status().message(), HasSubstr(", 5 ("));
  EXPECT_THAT(r.status().message(), HasSubstr("record the empty studio again"));
  // Bad options.
  SilhouetteOptions bad;
  bad.shadow_min_brightness = 1.5;
  r = BackgroundModel::Learn(cam.empty, bad);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("shadow_min_brightness"));
  bad = {};
  bad.open_radius_px = -1;
  EXPECT_FALSE(bad.Validate().ok());
  bad = {};
  bad.key_fraction = 1.0;
  EXPECT_FALSE(bad.Validate().ok());
  EXPECT_TRUE(SilhouetteOptions().Validate().ok());

  // A frame of another size or format than the model's.
  const BackgroundModel model = BackgroundModel::Learn(cam.empty, {}).value();
  auto m = model.Extract(Image(800, 600, PixelFormat::kBayerGR8));
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(m.status().message(), HasSubstr("800×600 BayerGR8"));
  EXPECT_THAT(m.status().message(), HasSubstr("learned from 1600×1200 BayerGR8"));
  m = model.Extract(Image(1600, 1200, PixelFormat::kBayerRG8));
  ASSERT_FALSE(m.ok());
  EXPECT_THAT(m.status().message(), HasSubstr("1600×1200 BayerRG8"));
  // An empty model.
  EXPECT_EQ(BackgroundModel().Extract(cam.action[0]).status().code(),
            StatusCode::kFailedPrecondition);
}

TEST(Silhouette, MethodNamesRoundTrip) {
  for (SilhouetteMethod m :
       {SilhouetteMethod::kStatistical, SilhouetteMethod::kChromaKey, SilhouetteMethod::kMog2}) {
    EXPECT_EQ(SilhouetteMethodFromName(SilhouetteMethodName(m)), m);
  }
  EXPECT_EQ(SilhouetteMethodFromName("chroma"), std::nullopt);
  EXPECT_EQ(SilhouetteMethodNames(), "statistical, chroma_key, mog2");
}

// The clean-up on its own: specks go, small holes are filled, larger holes and a large blob
// stay; the image border is not a hole's rim.
TEST(Silhouette, CleanUpRemovesSpecksAndFillsSmallHoles) {
  SilhouetteOptions o;
  cv::Mat mask = cv::Mat::zeros(200, 300, CV_8UC1);
  cv::rectangle(mask, cv::Rect(50, 50, 100, 100), 255, cv::FILLED);
  cv::rectangle(mask, cv::Rect(70, 70, 8, 8), 0, cv::FILLED);       // 64 px hole: filled
  cv::rectangle(mask, cv::Rect(100, 100, 30, 30), 0, cv::FILLED);   // 900 px hole: kept
  cv::rectangle(mask, cv::Rect(200, 50, 10, 10), 255, cv::FILLED);  // 100 px blob: removed
  mask.at<std::uint8_t>(20, 20) = 255;                              // noise: removed
  cv::rectangle(mask, cv::Rect(250, 0, 50, 200), 255, cv::FILLED);  // touches the border
  cv::rectangle(mask, cv::Rect(280, 90, 20, 5), 0, cv::FILLED);     // notch at the border: kept
  CleanUpSilhouette(o, mask);
  EXPECT_EQ(mask.at<std::uint8_t>(73, 73), 255);
  EXPECT_EQ(mask.at<std::uint8_t>(115, 115), 0);
  EXPECT_EQ(mask.at<std::uint8_t>(55, 205), 0);
  EXPECT_EQ(mask.at<std::uint8_t>(20, 20), 0);
  EXPECT_EQ(mask.at<std::uint8_t>(92, 295), 0);
  // The rest as drawn, but for a few corner pixels that the opening rounds off.
  EXPECT_NEAR(cv::countNonZero(mask), 100 * 100 - 900 + 50 * 200 - 100, 24);
}

}  // namespace
}  // namespace ensemble::reconstruct
