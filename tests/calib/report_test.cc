#include "calib/report.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/geometry.h"

namespace ensemble::calib {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;

constexpr int kWidthPx = 800;
constexpr int kHeightPx = 600;

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

int CountOccurrences(const std::string& text, const std::string& needle) {
  int n = 0;
  for (std::size_t at = text.find(needle); at != std::string::npos;
       at = text.find(needle, at + needle.size())) {
    ++n;
  }
  return n;
}

// A camera on a ring of radius 3 m, 2 m up, looking at the stage centre.
Camera RingCamera(int index, int count) {
  const double angle = 2 * M_PI * index / count;
  Camera cam;
  cam.id = CameraId(static_cast<std::uint16_t>(index));
  cam.intrinsics.fx = cam.intrinsics.fy = 1000;
  cam.intrinsics.cx = 399.5;
  cam.intrinsics.cy = 299.5;
  cam.intrinsics.width_px = kWidthPx;
  cam.intrinsics.height_px = kHeightPx;
  cam.cam_from_world =
      CamFromWorldLookAt({3 * std::cos(angle), 3 * std::sin(angle), 2.0}, {0, 0, 1});
  return cam;
}

// One corner at the centre of each of the first `cells` cells of the 8×6 grid (100 px squares on
// an 800×600 image), row by row, `per_cell` times each.
std::vector<Eigen::Vector2d> CornersInCells(int cells, int per_cell) {
  std::vector<Eigen::Vector2d> corners;
  for (int i = 0; i < cells; ++i) {
    for (int k = 0; k < per_cell; ++k) {
      corners.emplace_back(50.0 + 100.0 * (i % 8), 50.0 + 100.0 * (i / 8));
    }
  }
  return corners;
}

CameraReport MakeCameraReport(int index, double rms_px, int covered_cells) {
  CameraReport c;
  c.id = CameraId(static_cast<std::uint16_t>(index));
  c.name = "cam" + std::to_string(index);
  c.width_px = kWidthPx;
  c.height_px = kHeightPx;
  c.views = 20 + index;
  c.corners_px = CornersInCells(covered_cells, 4);
  c.corners = static_cast<int>(c.corners_px.size());
  // Residuals spread around the RMS; their exact RMS does not matter to the page.
  for (int i = 0; i < c.corners; ++i) c.residuals_px.push_back(rms_px * (0.5 + (i % 5) * 0.25));
  c.rms_px = rms_px;
  const std::array<double, 9> values = {1000.5, 1001.25, 399.5, 299.5, -0.12, 0.03, 1e-4, -2e-4, 0};
  const std::array<double, 9> sigmas = {0.4, 0.4, 0.3, 0.3, 0.002, 0.004, 1e-5, 1e-5, 0};
  for (std::size_t i = 0; i < values.size(); ++i) c.intrinsics[i] = {values[i], sigmas[i]};
  return c;
}

// Three calibrated cameras (cam0 the reference, cam2 with a bad RMS and half its image empty)
// and one camera that shares no view: "cam<9>&", to check that names are escaped.
CalibrationReport MakeReport() {
  CalibrationReport r;
  for (int i = 0; i < 3; ++i) r.calibration.cameras.push_back(RingCamera(i, 3));
  r.cameras.push_back(MakeCameraReport(0, 0.20, 48));
  r.cameras.push_back(MakeCameraReport(1, 0.25, 48));
  r.cameras.push_back(MakeCameraReport(2, 1.50, 12));
  r.cameras[1].centre_covariance_m2 = Eigen::Vector3d(1e-6, 4e-6, 9e-6).asDiagonal();
  // A rotated covariance: principal variances 16e-6 and 1e-6 m² → 12 mm along the largest axis.
  Eigen::Matrix3d rotated = Eigen::Vector3d(16e-6, 1e-6, 0).asDiagonal();
  const Eigen::Matrix3d rotation =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  r.cameras[2].centre_covariance_m2 = rotation * rotated * rotation.transpose();
  r.cameras[2].outliers = 1;
  r.covisibility = {{CameraId(0), CameraId(1), 15, true},
                    {CameraId(1), CameraId(2), 9, true},
                    {CameraId(0), CameraId(2), 3, false}};
  r.outliers = {{CameraId(2), "frame_0042", 17, 7.25}};
  r.unconnected_cameras = {"cam<9>&"};
  r.reference_camera = CameraId(0);
  r.board_poses = 42;
  r.rms_px = 0.61;
  r.residual_sigma_px = 0.43;
  r.world_frame = "floor: 3 board views <flat>";
  r.floor_rms_m = 0.0012;
  r.init_seconds = 0.5;
  r.bundle_adjustment_seconds = 2.25;
  r.covariance_seconds = 0.75;
  r.ceres_total_seconds = 2.2;
  r.ceres_summary =
      "Ceres Solver Report: Iterations: 12, Initial cost: 1.0e+04, Final cost: "
      "2.1e+01, Termination: CONVERGENCE";
  return r;
}

class ReportTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("ensemble-report-" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path dir_;
};

TEST(CentreUncertainty, ThreeSigmaInMillimetresFromACovarianceInSquareMetres) {
  const CentreUncertaintyMm u =
      CentreUncertainty3Sigma(Eigen::Vector3d(1e-6, 4e-6, 9e-6).asDiagonal());
  EXPECT_NEAR(u.per_axis.x(), 3.0, 1e-9);
  EXPECT_NEAR(u.per_axis.y(), 6.0, 1e-9);
  EXPECT_NEAR(u.per_axis.z(), 9.0, 1e-9);
  EXPECT_NEAR(u.largest_axis, 9.0, 1e-9);
  // A rounding-negative eigenvalue counts as zero instead of giving NaN.
  const CentreUncertaintyMm zero =
      CentreUncertainty3Sigma(Eigen::Vector3d(-1e-20, 0, 0).asDiagonal());
  EXPECT_EQ(zero.largest_axis, 0.0);
  EXPECT_EQ(zero.per_axis.x(), 0.0);
}

TEST(Coverage, CountsCornersPerCellAndTheCoveredFraction) {
  CameraReport c = MakeCameraReport(0, 0.2, 12);
  // The image's outer edges (pixel centres at integers) fall in the border cells.
  c.corners_px.emplace_back(-0.5, -0.5);
  c.corners_px.emplace_back(kWidthPx - 0.51, kHeightPx - 0.51);
  const CoverageGrid grid = ComputeCoverage(c);
  ASSERT_EQ(grid.columns, 8);
  ASSERT_EQ(grid.rows, 6);
  EXPECT_EQ(grid.Count(0, 0), 5);
  EXPECT_EQ(grid.Count(7, 0), 4);
  EXPECT_EQ(grid.Count(3, 1), 4);
  EXPECT_EQ(grid.Count(4, 1), 0);
  EXPECT_EQ(grid.Count(7, 5), 1);
  EXPECT_EQ(grid.MaxCount(), 5);
  EXPECT_DOUBLE_EQ(grid.CoveredFraction(), 13.0 / 48.0);

  c.width_px = 0;
  EXPECT_TRUE(ComputeCoverage(c).counts.empty());
  EXPECT_EQ(ComputeCoverage(c).CoveredFraction(), 0.0);
}

TEST(RmsFlag, FlagsOnlyTheCameraFarAboveTheOthers) {
  const CalibrationReport r = MakeReport();
  EXPECT_FALSE(RmsFarAboveOthers(r.cameras, 0));
  EXPECT_FALSE(RmsFarAboveOthers(r.cameras, 1));
  EXPECT_TRUE(RmsFarAboveOthers(r.cameras, 2));
  // Twice as bad, but by a few hundredths of a pixel: not a problem.
  std::vector<CameraReport> tiny = {MakeCameraReport(0, 0.02, 1), MakeCameraReport(1, 0.05, 1)};
  EXPECT_FALSE(RmsFarAboveOthers(tiny, 1));
}

TEST_F(ReportTest, WritesAPageThatShowsEveryCameraAndProblem) {
  const CalibrationReport report = MakeReport();
  ASSERT_TRUE(WriteCalibrationReport(report, dir_.string()).ok());
  ASSERT_TRUE(fs::is_regular_file(dir_ / "index.html"));
  ASSERT_TRUE(fs::is_regular_file(dir_ / "report.json"));
  EXPECT_FALSE(fs::exists(dir_ / "index.html.tmp"));

  const std::string html = ReadFile(dir_ / "index.html");
  for (const CameraReport& c : report.cameras) EXPECT_THAT(html, HasSubstr(">" + c.name));
  EXPECT_THAT(html, HasSubstr("cam&lt;9&gt;&amp;"));
  EXPECT_THAT(html, Not(HasSubstr("cam<9>&")));
  EXPECT_THAT(html, HasSubstr("floor: 3 board views &lt;flat&gt;"));
  EXPECT_THAT(html, HasSubstr("Termination: CONVERGENCE"));

  // One histogram and one coverage map per camera, and the graph.
  EXPECT_EQ(CountOccurrences(html, "<svg class=\"histogram\""), 3);
  EXPECT_EQ(CountOccurrences(html, "<svg class=\"coverage\""), 3);
  EXPECT_EQ(CountOccurrences(html, "<svg class=\"covisibility\""), 1);
  // Three placed cameras and the unconnected one in the row aside; two spanning-tree edges.
  EXPECT_EQ(CountOccurrences(html, "class=\"node"), 4);
  EXPECT_EQ(CountOccurrences(html, "class=\"node unconnected\""), 1);
  EXPECT_EQ(CountOccurrences(html, "class=\"edge tree\""), 2);
  EXPECT_EQ(CountOccurrences(html, "class=\"edge\""), 1);

  // The outlier, and the findings: cam2's RMS and coverage, the unconnected camera.
  EXPECT_THAT(html, HasSubstr("<td>frame_0042</td><td>17</td><td>7.25</td>"));
  EXPECT_THAT(html, HasSubstr("All 1 outlier"));
  EXPECT_THAT(html, HasSubstr("<b>cam2</b>: RMS 1.500 px is far above the other cameras' "
                              "median (0.225 px)"));
  EXPECT_THAT(html, HasSubstr("<b>cam2</b>: corners cover only 25 %"));
  EXPECT_THAT(html, HasSubstr("12 of 48 cells covered (25 %)"));
  EXPECT_THAT(html, HasSubstr("48 of 48 cells covered (100 %)"));
  EXPECT_THAT(html, HasSubstr("1 camera shares no board view"));
  EXPECT_THAT(html, Not(HasSubstr("<b>cam0</b>: RMS")));
  // ±3σ printed to the digits the 3σ supports: fx 1000.5 ± 1.2 (3 × 0.4), k1 -0.120 ± 0.006.
  EXPECT_THAT(html, HasSubstr("1000.5 ± 1.2"));
  EXPECT_THAT(html, HasSubstr("-0.1200 ± 0.0060"));
  EXPECT_THAT(html, HasSubstr("0.00000 (fixed)"));
  // Nothing is fetched from anywhere.
  EXPECT_THAT(html, Not(HasSubstr("<script")));
  EXPECT_THAT(html, Not(HasSubstr("src=")));
  EXPECT_THAT(html, Not(HasSubstr("@import")));
}

TEST_F(ReportTest, JsonCarriesTheSameFigures) {
  const CalibrationReport report = MakeReport();
  ASSERT_TRUE(WriteCalibrationReport(report, dir_.string()).ok());
  const nlohmann::json j =
      nlohmann::json::parse(ReadFile(dir_ / "report.json"), nullptr, /*allow_exceptions=*/false);
  ASSERT_FALSE(j.is_discarded());
  EXPECT_EQ(j["format"], "ensemble-calibration-report");

  const nlohmann::json& summary = j["summary"];
  EXPECT_EQ(summary["cameras_calibrated"], 3);
  EXPECT_EQ(summary["unconnected_cameras"], nlohmann::json::array({"cam<9>&"}));
  EXPECT_EQ(summary["board_poses"], 42);
  EXPECT_DOUBLE_EQ(summary["rms_px"].get<double>(), 0.61);
  EXPECT_DOUBLE_EQ(summary["residual_sigma_px"].get<double>(), 0.43);
  EXPECT_EQ(summary["reference_camera"]["name"], "cam0");
  EXPECT_DOUBLE_EQ(summary["floor_rms_m"].get<double>(), 0.0012);
  EXPECT_DOUBLE_EQ(summary["timings_s"]["bundle_adjustment"].get<double>(), 2.25);

  ASSERT_EQ(j["cameras"].size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    const nlohmann::json& c = j["cameras"][i];
    EXPECT_EQ(c["name"], report.cameras[i].name);
    EXPECT_DOUBLE_EQ(c["rms_px"].get<double>(), report.cameras[i].rms_px);
    EXPECT_EQ(c["corners"], report.cameras[i].corners);
    EXPECT_DOUBLE_EQ(c["intrinsics"]["fx"]["value"].get<double>(), 1000.5);
    EXPECT_DOUBLE_EQ(c["intrinsics"]["fx"]["three_sigma"].get<double>(), 1.2);
    // Every residual is in the histogram, in a bar or past the axis.
    int binned = c["residuals"]["histogram"]["overflow"].get<int>();
    for (const int n : c["residuals"]["histogram"]["counts"]) binned += n;
    EXPECT_EQ(binned, static_cast<int>(report.cameras[i].residuals_px.size()));
  }
  const nlohmann::json& cam1 = j["cameras"][1]["centre_3sigma_mm"];
  EXPECT_NEAR(cam1["x"].get<double>(), 3.0, 1e-9);
  EXPECT_NEAR(cam1["y"].get<double>(), 6.0, 1e-9);
  EXPECT_NEAR(cam1["z"].get<double>(), 9.0, 1e-9);
  EXPECT_NEAR(cam1["largest_axis"].get<double>(), 9.0, 1e-9);
  EXPECT_NEAR(j["cameras"][2]["centre_3sigma_mm"]["largest_axis"].get<double>(), 12.0, 1e-9);

  EXPECT_DOUBLE_EQ(j["cameras"][0]["coverage"]["covered_fraction"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(j["cameras"][2]["coverage"]["covered_fraction"].get<double>(), 0.25);
  EXPECT_EQ(j["cameras"][2]["flags"],
            nlohmann::json::array({"rms_far_above_others", "low_coverage"}));
  EXPECT_EQ(j["cameras"][0]["flags"], nlohmann::json::array());

  // cam0 sits on the ring at (3, 0, 2).
  EXPECT_NEAR(j["cameras"][0]["centre_in_world_m"][0].get<double>(), 3.0, 1e-9);
  EXPECT_NEAR(j["cameras"][0]["centre_in_world_m"][2].get<double>(), 2.0, 1e-9);

  ASSERT_EQ(j["covisibility"].size(), 3u);
  EXPECT_EQ(j["covisibility"][1]["shared_views"], 9);
  EXPECT_EQ(j["covisibility"][2]["in_spanning_tree"], false);
  ASSERT_EQ(j["outliers"].size(), 1u);
  EXPECT_EQ(j["outliers"][0]["camera"], "cam2");
  EXPECT_EQ(j["outliers"][0]["corner_id"], 17);
  EXPECT_DOUBLE_EQ(j["outliers"][0]["residual_px"].get<double>(), 7.25);
}

TEST_F(ReportTest, AResidualPastTheHistogramAxisIsCountedNotDropped) {
  CalibrationReport report = MakeReport();
  for (CameraReport& c : report.cameras) c.residuals_px.assign(1000, 0.45);
  report.cameras[1].residuals_px.push_back(50.0);
  ASSERT_TRUE(WriteCalibrationReport(report, dir_.string()).ok());
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir_ / "report.json"));
  // The axis ends at a round number past the bulk (0.5 px), not at the one wild residual.
  const nlohmann::json& h = j["cameras"][1]["residuals"]["histogram"];
  EXPECT_DOUBLE_EQ(h["bin_width_px"].get<double>(), 0.5 / 25);
  EXPECT_EQ(h["overflow"], 1);
  EXPECT_EQ(h["counts"][22], 1000);  // 0.45 px lies in [0.44, 0.46)
  EXPECT_DOUBLE_EQ(j["cameras"][1]["residuals"]["max_px"].get<double>(), 50.0);
  EXPECT_THAT(ReadFile(dir_ / "index.html"), HasSubstr("1 past the axis"));
}

TEST_F(ReportTest, ListsOnlyTheWorstOutliersOnThePageButAllInTheJson) {
  CalibrationReport report = MakeReport();
  report.outliers.clear();
  for (int i = 0; i < kMaxOutliersListed + 50; ++i) {
    report.outliers.push_back({CameraId(1), "v" + std::to_string(i), i, 1.0 + 0.01 * i});
  }
  ASSERT_TRUE(WriteCalibrationReport(report, dir_.string()).ok());
  const std::string html = ReadFile(dir_ / "index.html");
  EXPECT_THAT(html, HasSubstr("The worst 200 of 250 outliers"));
  EXPECT_THAT(html, HasSubstr("<td>v249</td>"));      // the worst
  EXPECT_THAT(html, HasSubstr("<td>v50</td>"));       // the 200th worst
  EXPECT_THAT(html, Not(HasSubstr("<td>v49</td>")));  // the 201st
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir_ / "report.json"));
  EXPECT_EQ(j["outliers"].size(), 250u);
  EXPECT_EQ(j["outliers"][0]["view"], "v249");
}

TEST_F(ReportTest, SurvivesAnEmptyReport) {
  ASSERT_TRUE(WriteCalibrationReport(CalibrationReport{}, dir_.string()).ok());
  const std::string html = ReadFile(dir_ / "index.html");
  EXPECT_THAT(html, HasSubstr("No camera was calibrated."));
  EXPECT_EQ(CountOccurrences(html, "<svg class=\"histogram\""), 0);
}

TEST_F(ReportTest, ReplacesAnEarlierReport) {
  CalibrationReport report = MakeReport();
  ASSERT_TRUE(WriteCalibrationReport(report, dir_.string()).ok());
  report.board_poses = 7;
  ASSERT_TRUE(WriteCalibrationReport(report, dir_.string()).ok());
  EXPECT_EQ(nlohmann::json::parse(ReadFile(dir_ / "report.json"))["summary"]["board_poses"], 7);
}

TEST_F(ReportTest, AnUnwritableDirectoryIsAnError) {
  // A file where a parent directory must be: fails even for root, unlike a permission bit.
  fs::create_directories(dir_);
  std::ofstream(dir_ / "a-file") << "x";
  const Status status = WriteCalibrationReport(MakeReport(), (dir_ / "a-file" / "report").string());
  EXPECT_EQ(status.code(), StatusCode::kIoError);
  EXPECT_THAT(status.message(), HasSubstr("a-file"));

  const Status in_the_way = WriteCalibrationReport(MakeReport(), (dir_ / "a-file").string());
  EXPECT_EQ(in_the_way.code(), StatusCode::kIoError);
  EXPECT_EQ(WriteCalibrationReport(MakeReport(), "").code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace ensemble::calib
