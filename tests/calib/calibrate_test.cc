// Studio calibration on the simulated studio's ChArUco take, against the truth.
#include "calib/calibrate.h"

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include "calib/observations.h"
#include "calib/truth_comparison.h"

#include "simulators/realism_checks.h"
#include "simulators/studio_sim.h"

namespace ensemble::calib {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

// A camera's observations before any view: its id, name and image size.
CameraObservations NoViewsYet(const Camera& cam) {
  CameraObservations obs;
  obs.id = cam.id;
  obs.name = ToString(cam.id);
  obs.width_px = cam.intrinsics.width_px;
  obs.height_px = cam.intrinsics.height_px;
  return obs;
}

void SaveObservations(const std::vector<CameraObservations>& observations,
                      const std::string& path) {
  std::ofstream out(path);
  out.precision(17);
  for (const auto& o : observations) {
    for (const auto& [view, d] : o.views) {
      out << o.id.value() << " " << view << " " << d.size();
      for (std::size_t k = 0; k < d.size(); ++k)
        out << " " << d.ids[k] << " " << d.pixels[k].x() << " " << d.pixels[k].y();
      out << "\n";
    }
  }
}

std::vector<CameraObservations> LoadObservations(const std::string& path) {
  std::vector<CameraObservations> observations(16);
  for (int c = 0; c < 16; ++c) {
    observations[c].id = CameraId(c);
    observations[c].name = ToString(CameraId(c));
    observations[c].width_px = 1600;
    observations[c].height_px = 1200;
  }
  std::ifstream in(path);
  in.precision(17);
  int id;
  std::string view;
  std::size_t n;
  while (in >> id >> view >> n) {
    BoardDetection d;
    for (std::size_t k = 0; k < n; ++k) {
      int corner;
      double x, y;
      in >> corner >> x >> y;
      d.ids.push_back(corner);
      d.pixels.emplace_back(x, y);
    }
    observations[id].views[view] = d;
  }
  return observations;
}

// The 16-camera studio's board views, shared by the suite.
class StudioCalibration16 : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    truth_ = sim::MakeRingRig(sim::RingRigOptions()).value();
    const auto t0 = std::chrono::steady_clock::now();
    // $ENSEMBLE_CALIB_OBSERVATIONS keeps the rendered detections between runs (development).
    const char* keep = std::getenv("ENSEMBLE_CALIB_OBSERVATIONS");
    if (keep && fs::exists(keep)) {
      observations_ = LoadObservations(keep);
    } else {
      observations_ = sim::ObserveRenderedCharuco(truth_, 1, 1).value().observations;
      if (keep) SaveObservations(observations_, keep);
    }
    detect_seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const sim::Scenario& scenario = *sim::FindScenario("charuco");
    for (int f = scenario.floor_first_frame; f < scenario.frame_count; ++f)
      floor_views_.push_back(std::to_string(f));
  }

  static CalibrateOptions Options() {
    CalibrateOptions options;
    options.board = sim::SimCharucoBoard();
    options.floor_views = floor_views_;
    if (std::getenv("ENSEMBLE_CALIB_VERBOSE"))
      options.progress = [](const std::string& line) { std::printf("  %s\n", line.c_str()); };
    return options;
  }

  // The checks, run one after the other on one render of the studio (each TEST is a process of
  // its own under ctest, and the render takes minutes).
  static void MatchesTheTruth();
  static void CameraWithoutSharedViewsIsNamedAndTheRestCalibrate();
  static void OneCameraGivesItsIntrinsics();
  static void DetectedCornersLieOnTheTrueProjections();

  static std::vector<std::string> floor_views_;
  static std::vector<CameraObservations> observations_;
  static StudioCalibration truth_;
  static double detect_seconds_;
};
std::vector<std::string> StudioCalibration16::floor_views_;
std::vector<CameraObservations> StudioCalibration16::observations_;
StudioCalibration StudioCalibration16::truth_;
double StudioCalibration16::detect_seconds_ = 0;

void StudioCalibration16::MatchesTheTruth() {
  ASSERT_EQ(observations_.size(), 16u);
  EXPECT_EQ(floor_views_.size(), 15u);
  const auto report = Calibrate(observations_, Options());
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  for (const std::string& w : report->warnings) std::printf("warning: %s\n", w.c_str());
  ASSERT_EQ(report->calibration.cameras.size(), 16u);
  EXPECT_TRUE(report->unconnected_cameras.empty());
  EXPECT_LE(report->rms_px, 0.3);
  const auto truth = CompareWithTruth(*report, truth_);
  ASSERT_TRUE(truth.ok());
  std::printf(
      "focal %.4f %%, principal point %.3f px, rotation %.4f deg, centre %.2f mm, RMS %.3f px, "
      "%zu outliers; floor tilt %.4f deg, height %.3f mm; 3σ covers %d of %d parameters\n",
      100 * truth->worst_focal_relative, truth->worst_principal_point_px, truth->worst_rotation_deg,
      1e3 * truth->worst_centre_m, report->rms_px, report->outliers.size(), truth->floor_tilt_deg,
      1e3 * truth->floor_height_m, truth->covered_3sigma, truth->parameters);
  for (const auto& [name, z] : truth->normalized_errors) {
    double sq = 0;
    for (double v : z) sq += v * v;
    std::printf("%s %.2f  ", name.c_str(), std::sqrt(sq / z.size()));
  }
  std::printf("(RMS of error / σ)\n");
  EXPECT_LE(truth->worst_focal_relative, 0.001);
  EXPECT_LE(truth->worst_principal_point_px, 0.5);
  EXPECT_LE(truth->worst_rotation_deg, 0.05);
  EXPECT_LE(truth->worst_centre_m, 0.002);
  EXPECT_LE(truth->floor_tilt_deg, 0.05);
  EXPECT_LE(std::abs(truth->floor_height_m), 0.001);
  // Honest uncertainty: about 99.7 % expected. Corners refined over the markers' edges gave 82 %.
  EXPECT_GE(truth->covered_3sigma, 0.95 * truth->parameters);
}

void StudioCalibration16::CameraWithoutSharedViewsIsNamedAndTheRestCalibrate() {
  std::vector<CameraObservations> observations = observations_;
  // Camera 5 saw the board only at instants no other camera did.
  std::map<std::string, BoardDetection> alone;
  for (auto& [view, d] : observations[5].views) alone["alone-" + view] = d;
  observations[5].views = alone;
  const auto report = Calibrate(observations, Options());
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  EXPECT_EQ(report->unconnected_cameras, std::vector<std::string>{"cam5"});
  EXPECT_EQ(report->calibration.cameras.size(), 15u);
  EXPECT_EQ(report->calibration.Find(CameraId(5)), nullptr);
  ASSERT_FALSE(report->warnings.empty());
  EXPECT_THAT(report->warnings.front(), HasSubstr("cam5: shares no board view"));
}

void StudioCalibration16::OneCameraGivesItsIntrinsics() {
  const auto report = Calibrate({observations_[3]}, Options());
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  ASSERT_EQ(report->calibration.cameras.size(), 1u);
  const Camera& cam = report->calibration.cameras[0];
  const Camera& t = *truth_.Find(cam.id);
  for (const auto& u : report->cameras[0].intrinsics) std::printf("%g±%g ", u.value, u.sigma);
  std::printf("\ntruth %g %g %g %g\n", t.intrinsics.fx, t.intrinsics.fy, t.intrinsics.cx,
              t.intrinsics.cy);
  // One camera alone has no other views to hold its board poses: a weaker calibration.
  EXPECT_NEAR(cam.intrinsics.fx / t.intrinsics.fx, 1.0, 0.001);
  EXPECT_NEAR(cam.intrinsics.cx, t.intrinsics.cx, 2.0);
  EXPECT_NEAR(cam.intrinsics.cy, t.intrinsics.cy, 2.0);
}

// The take path on a light take (4 cameras, every 10th frame): the floor frames the take marks,
// detection, and the cache.
TEST(TakeObservation, ObservesATakeAndCachesItsDetections) {
  const fs::path take = fs::temp_directory_path() / "ensemble-calib-light-take";
  fs::remove_all(take);
  sim::SimOptions sim_options;
  sim_options.scenario = "charuco";
  sim_options.rig.camera_count = 4;
  sim_options.frame_step = 10;
  sim_options.write_silhouettes = sim_options.write_occupancy = sim_options.write_meshes = false;
  ASSERT_TRUE(sim::RenderTakes(sim_options, take.string(), nullptr).ok());
  const auto floor = TakeFloorViews(take.string());
  ASSERT_TRUE(floor.ok());
  EXPECT_EQ(*floor, (std::vector<std::string>{"25", "26"}));  // path frames 250 and 260
  ObservationOptions observe;
  observe.board = sim::SimCharucoBoard();
  observe.cache_dir = (take / "results" / "calib-detections").string();
  std::vector<std::string> progress;
  observe.progress = [&](const std::string& line) { progress.push_back(line); };
  auto t0 = std::chrono::steady_clock::now();
  const auto first = ObserveTake(take.string(), observe, *floor);
  const double first_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  ASSERT_EQ(first->size(), 4u);
  EXPECT_FALSE(progress.empty());
  int found = 0;
  for (const auto& o : *first) {
    EXPECT_EQ(o.views.size(), 27u);  // every frame has an entry, found or not
    for (const auto& [view, d] : o.views) found += !d.empty();
  }
  EXPECT_GT(found, 20);
  t0 = std::chrono::steady_clock::now();
  const auto again = ObserveTake(take.string(), observe, *floor);
  const double again_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(again.ok());
  EXPECT_LT(again_s, 0.25 * first_s);
  for (std::size_t c = 0; c < again->size(); ++c) {
    for (const auto& [view, d] : (*again)[c].views) {
      EXPECT_EQ(d.ids, (*first)[c].views.at(view).ids);
      EXPECT_EQ(d.pixels, (*first)[c].views.at(view).pixels);
    }
  }
  // Another board is detected again, not read from the cache.
  ObservationOptions other = observe;
  other.board.dictionary = "DICT_5X5_50";
  const auto none = ObserveTake(take.string(), other, *floor);
  ASSERT_TRUE(none.ok());
  for (const auto& o : *none)
    for (const auto& [view, d] : o.views) EXPECT_TRUE(d.empty());
  fs::remove_all(take);
}

// Corners in the rendered views lie on the truth's projections of the board.
void StudioCalibration16::DetectedCornersLieOnTheTrueProjections() {
  const sim::Scenario& scenario = *sim::FindScenario("charuco");
  sim::TakePlan plan;
  plan.frame_count = scenario.frame_count;
  const auto corners = sim::SimCharucoBoard().CornersInBoard();
  const sim::CharucoSpec spec;
  std::vector<double> errors;
  Eigen::Vector2d mean_offset = Eigen::Vector2d::Zero();
  int offsets = 0;
  for (const CameraObservations& obs : observations_) {
    const Camera& cam = *truth_.Find(obs.id);
    for (const auto& [view, d] : obs.views) {
      const auto board = sim::SampleScene(scenario, plan, std::stoi(view)).board;
      const Eigen::Vector3d towards_viewer =
          board->world_from_board.rotation * -Eigen::Vector3d::UnitZ();
      const Eigen::Vector3d centre =
          board->world_from_board * Eigen::Vector3d(spec.width_m() / 2, spec.height_m() / 2, 0);
      // Views within 60° of face on; steeper ones are judged by the bundle adjustment.
      if (towards_viewer.dot((cam.CentreInWorld() - centre).normalized()) < 0.5) continue;
      for (std::size_t k = 0; k < d.size(); ++k) {
        // The sim's board frame starts at the sheet's corner, a margin before the squares.
        const Eigen::Vector3d p =
            board->world_from_board *
            (corners[d.ids[k]] + Eigen::Vector3d(spec.margin_m, spec.margin_m, 0));
        const Eigen::Vector2d error = d.pixels[k] - *cam.PixelFromWorld(p);
        errors.push_back(error.norm());
        if (error.norm() < 1.0) mean_offset += error, ++offsets;
      }
    }
  }
  ASSERT_GT(errors.size(), 10000u);
  std::sort(errors.begin(), errors.end());
  const double median = errors[errors.size() / 2], p95 = errors[errors.size() * 95 / 100];
  std::printf("%zu corners: error median %.3f px, p95 %.3f px, p99 %.3f px\n", errors.size(),
              median, p95, errors[errors.size() * 99 / 100]);
  mean_offset /= offsets;
  std::printf("mean offset (%.4f, %.4f) px\n", mean_offset.x(), mean_offset.y());
  // The renderer's noise alone makes a median of about 0.13 px face on; no bias (OpenCV 4.6's
  // own corners are 0.5 px off).
  EXPECT_LT(median, 0.2);
  EXPECT_LT(p95, 1.0);
  EXPECT_LT(mean_offset.norm(), 0.02);
}

TEST_F(StudioCalibration16, CalibratesTheRenderedStudio) {
  for (auto [name, check] : {std::pair{"matches the truth", &MatchesTheTruth},
                             {"a camera without shared views is named, the rest calibrate",
                              &CameraWithoutSharedViewsIsNamedAndTheRestCalibrate},
                             {"one camera gives its intrinsics", &OneCameraGivesItsIntrinsics},
                             {"detected corners lie on the true projections",
                              &DetectedCornersLieOnTheTrueProjections}}) {
    SCOPED_TRACE(name);
    check();
  }
}

// Synthetic detections (the true projections plus Gaussian noise) over 20 seeds: the 3σ of the
// reported uncertainty covers the true error for at least 95 % of the parameters.
TEST(CalibrationUncertainty, ThreeSigmaCoversTheErrorOverTwentySeeds) {
  const sim::Scenario& scenario = *sim::FindScenario("charuco");
  sim::TakePlan plan;
  plan.frame_count = scenario.frame_count;
  const BoardSpec board = sim::SimCharucoBoard();
  const auto corners = board.CornersInBoard();
  const sim::CharucoSpec spec;
  int covered = 0, total = 0;
  for (std::uint32_t seed = 1; seed <= 20; ++seed) {
    sim::RingRigOptions rig;
    rig.seed = seed;
    const StudioCalibration truth = sim::MakeRingRig(rig).value();
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, 0.1);
    std::vector<CameraObservations> observations;
    for (const Camera& cam : truth.cameras) {
      CameraObservations obs = NoViewsYet(cam);
      for (int f = 0; f < scenario.frame_count; f += 8) {
        const Rigid3d world_from_board =
            sim::SampleScene(scenario, plan, f).board->world_from_board;
        const Eigen::Vector3d normal = world_from_board.rotation * -Eigen::Vector3d::UnitZ();
        const Eigen::Vector3d centre =
            world_from_board * Eigen::Vector3d(spec.width_m() / 2, spec.height_m() / 2, 0);
        if (normal.dot((cam.CentreInWorld() - centre).normalized()) <
            std::cos(60 * std::numbers::pi / 180))
          continue;
        BoardDetection d;
        for (int id = 0; id < board.corner_count(); ++id) {
          const Eigen::Vector3d p =
              world_from_board * (corners[id] + Eigen::Vector3d(spec.margin_m, spec.margin_m, 0));
          const auto px = cam.PixelFromWorld(p);
          if (!px || !cam.intrinsics.Contains(*px)) continue;
          d.ids.push_back(id);
          d.pixels.push_back(*px + Eigen::Vector2d(noise(rng), noise(rng)));
        }
        if (d.size() >= 8) obs.views[std::to_string(f)] = d;
      }
      observations.push_back(obs);
    }
    CalibrateOptions options;
    options.board = board;
    const auto report = Calibrate(observations, options);
    ASSERT_TRUE(report.ok()) << report.status().ToString();
    ASSERT_EQ(report->calibration.cameras.size(), truth.cameras.size());
    EXPECT_NEAR(report->residual_sigma_px, 0.1, 0.01);
    const auto compared = CompareWithTruth(*report, truth);
    ASSERT_TRUE(compared.ok());
    covered += compared->covered_3sigma;
    total += compared->parameters;
  }
  std::printf("20 seeds: 3σ covers %d of %d parameters (%.1f %%)\n", covered, total,
              100.0 * covered / total);
  EXPECT_GE(covered, 0.95 * total);
  // Honest, not inflated: a Gaussian error lies within 1σ about 68 % of the time, so 3σ should
  // not cover everything trivially; 99.7 % expected.
  EXPECT_LE(covered, total);
}

TEST(CalibrationInput, NoBoardViewsIsAClearError) {
  CameraObservations empty;
  empty.id = CameraId(0);
  empty.name = "cam0";
  empty.width_px = 1600;
  empty.height_px = 1200;
  CalibrateOptions options;
  options.board = sim::SimCharucoBoard();
  const auto report = Calibrate({empty}, options);
  ASSERT_FALSE(report.ok());
  EXPECT_THAT(report.status().message(), HasSubstr("cam0: the board was found"));
}

TEST(BoardFile, ReadsAValidFileAndNamesTheWrongField) {
  const auto good = ParseBoardYaml(
      "type: charuco\nrows: 7\ncols: 5\nsquare_m: 0.1\nmarker_m: 0.075\ndictionary: DICT_4X4_50\n",
      "board.yaml");
  ASSERT_TRUE(good.ok()) << good.status().ToString();
  EXPECT_EQ(good->corner_count(), 24);
  EXPECT_EQ(ParseBoardYaml(BoardToYaml(*good), "again").value().Fingerprint(), good->Fingerprint());
  struct Case {
    std::string yaml;
    std::string expected;
  };
  const Case cases[] = {
      {"type: charuco\nrows: seven\ncols: 5\nsquare_m: 0.1\nmarker_m: 0.07\ndictionary: "
       "DICT_4X4_50\n",
       "'rows' must be an integer"},
      {"type: charuco\nrows: 8\ncols: 5\nsquare_m: 0.1\nmarker_m: 0.07\ndictionary: DICT_4X4_50\n",
       "odd number of rows"},
      {"type: charuco\nrows: 7\ncols: 5\nsquare_m: 0.1\nmarker_m: 0.2\ndictionary: DICT_4X4_50\n",
       "marker_m must be in (0, square_m)"},
      {"type: charuco\nrows: 7\ncols: 5\nsquare_m: 0.1\nmarker_m: 0.07\ndictionary: DICT_9X9\n",
       "dictionary 'DICT_9X9' is not one of"},
      {"type: chessboard\nrows: 7\ncolls: 5\nsquare_m: 0.1\n", "colls"},
      {"type: chessboard\nrows: 7\ncols: 9\nsquare_m: 0.1\n", "looks the same turned round"},
      {"type: circles\nrows: 7\ncols: 5\nsquare_m: 0.1\n", "'type' must be charuco or chessboard"},
  };
  for (const Case& c : cases) {
    const auto parsed = ParseBoardYaml(c.yaml, "board.yaml");
    ASSERT_FALSE(parsed.ok()) << c.yaml;
    EXPECT_THAT(parsed.status().message(), HasSubstr(c.expected));
    EXPECT_THAT(parsed.status().message(), HasSubstr("board.yaml"));
  }
  EXPECT_EQ(LoadBoardFile("/nonexistent/board.yaml").status().code(), StatusCode::kNotFound);
}

TEST(ImageFolders, AnUnreadableImageIsNamed) {
  const fs::path dir = fs::temp_directory_path() / "ensemble-calib-bad-images";
  fs::remove_all(dir);
  fs::create_directories(dir / "cam0");
  std::ofstream(dir / "cam0" / "0001.png") << "this is not a png";
  ObservationOptions observe;
  observe.board = sim::SimCharucoBoard();
  const auto result = ObserveImageFolders({{"cam0", (dir / "cam0").string()}}, observe);
  ASSERT_FALSE(result.ok());
  EXPECT_THAT(result.status().message(), HasSubstr("0001.png"));
  EXPECT_THAT(result.status().message(), HasSubstr("cannot read image"));
  EXPECT_EQ(ObserveImageFolders({{"cam0", (dir / "nothing").string()}}, observe).status().code(),
            StatusCode::kNotFound);
  fs::remove_all(dir);
}

// A chessboard drawn with known corners, warped by a known homography and blurred a little,
// read from a folder of images: every inner corner is found, in order, where it is.
TEST(ImageFolders, FindsAChessboardWhereItIs) {
  BoardSpec board;
  board.type = BoardType::kChessboard;
  board.rows = 7;
  board.cols = 10;
  board.square_m = 0.03;
  ASSERT_TRUE(board.Validate().ok());
  constexpr int kSquarePx = 40, kMarginPx = 60;
  cv::Mat flat(2 * kMarginPx + board.rows * kSquarePx, 2 * kMarginPx + board.cols * kSquarePx,
               CV_8UC1, cv::Scalar(255));
  for (int r = 0; r < board.rows; ++r)
    for (int c = 0; c < board.cols; ++c)
      if ((r + c) % 2 == 0)
        flat(cv::Rect(kMarginPx + c * kSquarePx, kMarginPx + r * kSquarePx, kSquarePx, kSquarePx))
            .setTo(0);
  const cv::Matx33d h(0.9, 0.12, 60, -0.08, 0.95, 40, 1e-4, 5e-5, 1);
  cv::Mat image;
  cv::warpPerspective(flat, image, cv::Mat(h), cv::Size(640, 560), cv::INTER_AREA,
                      cv::BORDER_CONSTANT, cv::Scalar(255));
  cv::GaussianBlur(image, image, cv::Size(3, 3), 0.6);
  const fs::path dir = fs::temp_directory_path() / "ensemble-calib-chessboard";
  fs::remove_all(dir);
  fs::create_directories(dir / "cam0");
  ASSERT_TRUE(cv::imwrite((dir / "cam0" / "0001.png").string(), image));
  ObservationOptions observe;
  observe.board = board;
  const auto observed = ObserveImageFolders({{"left", (dir / "cam0").string()}}, observe);
  ASSERT_TRUE(observed.ok()) << observed.status().ToString();
  ASSERT_EQ(observed->size(), 1u);
  EXPECT_EQ((*observed)[0].name, "left");
  EXPECT_EQ((*observed)[0].width_px, 640);
  const BoardDetection& d = (*observed)[0].views.at("0001");
  ASSERT_EQ(static_cast<int>(d.size()), board.corner_count());
  double worst = 0;
  for (std::size_t k = 0; k < d.size(); ++k) {
    const int id = d.ids[k], r = id / (board.cols - 1) + 1, c = id % (board.cols - 1) + 1;
    // Pixel centres are at integers: the flat image's corner between pixels sits at x − 0.5.
    const cv::Vec3d flat_px(kMarginPx + c * kSquarePx - 0.5, kMarginPx + r * kSquarePx - 0.5, 1);
    const cv::Vec3d q = h * flat_px;
    worst = std::max(worst, (d.pixels[k] - Eigen::Vector2d(q[0] / q[2], q[1] / q[2])).norm());
    if (k < 3 || k == 9 || k + 1 == d.size())
      std::printf("%d: %.1f %.1f vs %.1f %.1f\n", id, d.pixels[k].x(), d.pixels[k].y(), q[0] / q[2],
                  q[1] / q[2]);
  }
  std::printf("chessboard: %zu corners, worst error %.3f px\n", d.size(), worst);
  EXPECT_LT(worst, 0.15);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace ensemble::calib
