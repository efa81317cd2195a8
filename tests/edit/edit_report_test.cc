// The mesh renderer (edit/render.h) and the HTML report (edit/report.h).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "edit/metrics.h"
#include "edit/render.h"
#include "edit/report.h"

namespace ensemble::edit {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;
constexpr double kPi = std::numbers::pi;

// An axis-aligned cube of side `side` centred at `centre`, faces counter-clockwise from outside.
TriangleMesh Cube(const Eigen::Vector3f& centre, float side) {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i) {
    m.vertices_in_world.push_back(
        centre + 0.5f * side * Eigen::Vector3f(i & 1 ? 1 : -1, i & 2 ? 1 : -1, i & 4 ? 1 : -1));
  }
  m.faces = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
             {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  return m;
}

// A UV sphere of 2 · slices · stacks triangles (poles included as degenerate-free fans' quads).
TriangleMesh Sphere(const Eigen::Vector3f& centre, float radius, int slices, int stacks) {
  TriangleMesh m;
  for (int j = 0; j <= stacks; ++j) {
    const double polar = kPi * j / stacks;
    for (int i = 0; i < slices; ++i) {
      const double az = 2 * kPi * i / slices;
      m.vertices_in_world.push_back(centre +
                                    radius * Eigen::Vector3f(float(std::sin(polar) * std::cos(az)),
                                                             float(std::sin(polar) * std::sin(az)),
                                                             float(std::cos(polar))));
    }
  }
  auto at = [slices](int i, int j) { return std::uint32_t(j * slices + (i % slices)); };
  for (int j = 0; j < stacks; ++j) {
    for (int i = 0; i < slices; ++i) {
      m.faces.push_back({at(i, j), at(i, j + 1), at(i + 1, j + 1)});
      m.faces.push_back({at(i, j), at(i + 1, j + 1), at(i + 1, j)});
    }
  }
  return m;
}

// Looking along +y from (0, 0, 1.5), level.
RenderView FrontView() {
  RenderView v;
  v.eye_in_world = {0, 0, 1.5};
  v.target_in_world = {0, 3, 1.5};
  return v;
}

double FocalPx(const RenderView& v) {
  return 0.5 * v.height_px / std::tan(0.5 * v.vertical_fov_deg * kPi / 180);
}

bool IsRed(const cv::Vec3b& p) {
  return p[0] == 0 && p[1] == 0 && p[2] > 60;
}
bool IsGreen(const cv::Vec3b& p) {
  return p[0] == 0 && p[2] == 0 && p[1] > 60;
}
bool IsGrey(const cv::Vec3b& p) {
  return p[0] == p[1] && p[1] == p[2];
}

TEST(RenderMeshes, ACubeInFrontCoversItsProjectionAndNothingElse) {
  const TriangleMesh cube = Cube({0, 3, 1.5f}, 1);
  const RenderView view = FrontView();
  const cv::Mat3b image = RenderMeshes({{&cube, {0, 0, 255}}}, view);
  ASSERT_EQ(image.rows, 480);
  ASSERT_EQ(image.cols, 640);
  for (int y : {239, 240}) {
    for (int x : {319, 320}) EXPECT_TRUE(IsRed(image(y, x))) << image(y, x);
  }
  // Above the horizon: background; below, outside the cube: the floor (grey).
  EXPECT_EQ(image(10, 10), kRenderBackgroundBgr);
  EXPECT_EQ(image(10, 630), kRenderBackgroundBgr);
  EXPECT_TRUE(IsGrey(image(470, 20))) << image(470, 20);
  EXPECT_NE(image(470, 20), kRenderBackgroundBgr);
  // The front face (2.5 m away, 1 m square) spans ±f / 5 pixels about the centre.
  const double half = FocalPx(view) * 0.5 / 2.5;
  EXPECT_TRUE(IsRed(image(240, int(319.5 + half - 3))));
  EXPECT_FALSE(IsRed(image(240, int(319.5 + half + 3))));
  EXPECT_FALSE(IsRed(image(int(239.5 - half - 3), 320)));
}

TEST(RenderMeshes, TheCoveredAreaIsTheFacesProjectedArea) {
  const TriangleMesh cube = Cube({0, 3, 1.5f}, 1);
  const RenderView view = FrontView();
  const cv::Mat3b image = RenderMeshes({{&cube, {0, 0, 255}}}, view);
  int covered = 0;
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) covered += IsRed(image(y, x));
  }
  const double side_px = FocalPx(view) * 1.0 / 2.5;  // only the front face is visible
  EXPECT_NEAR(covered, side_px * side_px, 0.02 * side_px * side_px);
}

TEST(RenderMeshes, TheNearerOfTwoOverlappingCubesWinsInEitherOrder) {
  const TriangleMesh near_cube = Cube({-0.3f, 2.5f, 1.5f}, 0.6f);
  const TriangleMesh far_cube = Cube({0.2f, 4, 1.5f}, 1.2f);
  const RenderView view = FrontView();
  for (bool near_first : {true, false}) {
    const std::vector<ColoredMesh> meshes =
        near_first ? std::vector<ColoredMesh>{{&near_cube, {0, 255, 0}}, {&far_cube, {0, 0, 255}}}
                   : std::vector<ColoredMesh>{{&far_cube, {0, 0, 255}}, {&near_cube, {0, 255, 0}}};
    const cv::Mat3b image = RenderMeshes(meshes, view);
    // Both cover the ray through x = −0.1 at the height of the eye; the near one wins.
    const int x = int(std::lround(319.5 + FocalPx(view) * -0.1 / 2.2));
    EXPECT_TRUE(IsGreen(image(240, x))) << near_first << " " << image(240, x);
    // Only the far one is on the ray through x = +0.5.
    const int x_far = int(std::lround(319.5 + FocalPx(view) * 0.5 / 3.4));
    EXPECT_TRUE(IsRed(image(240, x_far))) << near_first << " " << image(240, x_far);
  }
}

TEST(RenderMeshes, TrianglesBehindTheCameraAreClipped) {
  // A cube behind the eye is not seen; a horizontal plane at z = 0.5 reaching behind the eye
  // covers the lower half of the image (in front of the floor) without artefacts.
  const TriangleMesh behind = Cube({0, -3, 1.5f}, 1);
  TriangleMesh plane;
  plane.vertices_in_world = {{-20, -20, 0.5f}, {20, -20, 0.5f}, {0, 30, 0.5f}};
  plane.faces = {{0, 1, 2}};
  const cv::Mat3b image =
      RenderMeshes({{&behind, {0, 0, 255}}, {&plane, {0, 255, 0}}}, FrontView());
  int red = 0;
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) red += IsRed(image(y, x));
  }
  EXPECT_EQ(red, 0);
  for (int y : {300, 400, 479}) {
    for (int x : {0, 320, 639}) EXPECT_TRUE(IsGreen(image(y, x))) << y << "," << x;
  }
  EXPECT_EQ(image(100, 320), kRenderBackgroundBgr);
}

TEST(RenderMeshes, SkipsBadFacesAndNonFiniteVertices) {
  TriangleMesh cube = Cube({0, 3, 1.5f}, 1);
  cube.faces.push_back({0, 1, 99});
  cube.vertices_in_world.push_back({NAN, 0, 0});
  cube.faces.push_back({0, 1, 8});
  const cv::Mat3b image = RenderMeshes({{&cube, {0, 0, 255}}}, FrontView());
  EXPECT_TRUE(IsRed(image(240, 320)));
}

TEST(RenderMeshes, ViewOfFramesTheScene) {
  const TriangleMesh a = Cube({1, 2, 0.9f}, 0.5f), b = Cube({2.5f, 2.5f, 0.9f}, 0.5f);
  const std::vector<ColoredMesh> meshes{{&a, {0, 0, 255}}, {&b, {0, 0, 255}}};
  const Eigen::AlignedBox3d box = BoundsOf(meshes);
  EXPECT_TRUE(box.min().isApprox(Eigen::Vector3d(0.75, 1.75, 0.65), 1e-6));
  const RenderView view = ViewOf(box, 320, 240);
  ASSERT_TRUE(view.Validate().ok());
  EXPECT_GT(view.eye_in_world.z(), box.max().z());
  const cv::Mat3b image = RenderMeshes(meshes, view);
  int red = 0, red_on_border = 0;
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) {
      const bool r = IsRed(image(y, x));
      red += r;
      red_on_border += r && (x == 0 || y == 0 || x == image.cols - 1 || y == image.rows - 1);
    }
  }
  EXPECT_GT(red, 1000);
  EXPECT_EQ(red_on_border, 0);
  EXPECT_TRUE(ViewOf(Eigen::AlignedBox3d()).Validate().ok());  // empty box: a default view
}

TEST(RenderMeshes, RendersSixtyThousandTrianglesQuickly) {
  const TriangleMesh sphere = Sphere({0, 0, 1}, 0.9f, 200, 150);
  ASSERT_EQ(sphere.faces.size(), 60000u);
  const std::vector<ColoredMesh> meshes{{&sphere, {60, 120, 230}}};
  const RenderView view = ViewOf(BoundsOf(meshes));
  cv::Mat3b image = RenderMeshes(meshes, view);  // warm up
  const auto start = std::chrono::steady_clock::now();
  constexpr int kRuns = 5;
  for (int i = 0; i < kRuns; ++i) image = RenderMeshes(meshes, view);
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count() /
      kRuns;
  std::printf("[ timing ] 60k triangles at 640x480: %.1f ms per frame\n", ms);
  EXPECT_LT(ms, 1000);  // ~10 ms in a release build; generous for sanitizers
  const cv::Vec3b centre = image(240, 320);
  EXPECT_FALSE(IsGrey(centre)) << centre;
}

TEST(RenderView, ValidateRejectsBadViews) {
  RenderView v = FrontView();
  EXPECT_TRUE(v.Validate().ok());
  v.target_in_world = v.eye_in_world;
  EXPECT_FALSE(v.Validate().ok());
  v = FrontView();
  v.up_in_world = {0, 1, 0};  // along the line of sight
  EXPECT_FALSE(v.Validate().ok());
  v = FrontView();
  v.vertical_fov_deg = 180;
  EXPECT_FALSE(v.Validate().ok());
  v = FrontView();
  v.width_px = 0;
  EXPECT_FALSE(v.Validate().ok());
  v = FrontView();
  v.eye_in_world.x() = NAN;
  EXPECT_FALSE(v.Validate().ok());
}

class TempDir : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("ensemble_report_test_" +
            std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

using WritePngTest = TempDir;

TEST_F(WritePngTest, WritesAPngAndNamesAMissingDirectory) {
  const TriangleMesh cube = Cube({0, 3, 1.5f}, 1);
  const std::string path = (dir_ / "frame.png").string();
  ASSERT_TRUE(WritePng(RenderMeshes({{&cube, {0, 0, 255}}}, FrontView()), path).ok());
  std::ifstream file(path, std::ios::binary);
  std::string signature(8, '\0');
  file.read(signature.data(), 8);
  EXPECT_EQ(signature, "\x89PNG\r\n\x1a\n");
  const std::string missing = (dir_ / "no-such-dir" / "frame.png").string();
  const Status s = WritePng(cv::Mat3b(4, 4, cv::Vec3b(0, 0, 0)), missing);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.message(), HasSubstr(missing));
  EXPECT_FALSE(WritePng(cv::Mat(), path).ok());
}

// A walk of `frames` frames from `start` along `direction` at `mm_per_frame`.
std::vector<FloorPose> Walk(int frames, Eigen::Vector2d start, Eigen::Vector2d direction,
                            double mm_per_frame, double facing_rad) {
  std::vector<FloorPose> t;
  for (int i = 0; i < frames; ++i) {
    t.push_back(
        {start + direction.normalized() * (i * mm_per_frame / 1000), facing_rad + 0.01 * i});
  }
  return t;
}

int Count(const std::string& text, const std::string& what) {
  int n = 0;
  for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

std::string ReadAll(const fs::path& path) {
  std::ifstream file(path);
  std::stringstream s;
  s << file.rdbuf();
  return s.str();
}

ReportInputs TwoActors() {
  ReportInputs in;
  in.title = "Sword fight <edit> & test";
  ReportTrack a{"A", Walk(120, {0, 0}, {1, 0}, 15, 0), Walk(120, {0.5, 0.8}, {1, 0.1}, 17, 0.3)};
  ReportTrack b{"B", Walk(120, {3, 0}, {-1, 0}, 16, kPi), Walk(120, {2, 1.2}, {-1, 0.2}, 16, 3)};
  in.tracks = {a, b};
  in.key_segments = {{"first clash", "+&+", 20, 45, true, 128, 4096, ""},
                     {"<b>&", "-&0", 60, 80, false, 0, 2048, "Eq. 24: A's cone misses B at 3"}};
  in.metrics = {{"A", CompareDynamics(a.baseline, a.edited).value()},
                {"B", CompareDynamics(b.baseline, b.edited).value()}};
  in.frame_images = {{0, "frames/000000.png"}, {50, "frames/000050.png"}};
  return in;
}

using WriteReportTest = TempDir;

TEST_F(WriteReportTest, WritesTrajectoriesSegmentsMetricsAndFrames) {
  const ReportInputs in = TwoActors();
  const fs::path path = dir_ / "report.html";
  const Status s = WriteReport(in, path.string());
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_FALSE(fs::exists(path.string() + ".tmp"));
  const std::string html = ReadAll(path);
  EXPECT_THAT(html, HasSubstr("<!DOCTYPE html>"));
  EXPECT_THAT(html, HasSubstr("<title>Sword fight &lt;edit&gt; &amp; test</title>"));

  // The floor plot: one SVG, four trajectories, marks at frames 0, 50, 100 on each.
  EXPECT_EQ(Count(html, "<svg"), 1);
  EXPECT_EQ(Count(html, "<polyline"), 4);
  EXPECT_EQ(Count(html, "stroke-dasharray=\"1.5 3.5\" stroke-linecap"), 2);  // the baselines
  EXPECT_EQ(Count(html, "<rect class=\"mark\""), 12);
  EXPECT_EQ(Count(html, ": frame 100</title>"), 4);
  EXPECT_EQ(Count(html, ": frame 150</title>"), 0);
  EXPECT_THAT(html, HasSubstr("<title>A before editing: frame 50</title>"));
  EXPECT_THAT(html, HasSubstr("<title>B after editing: frame 0</title>"));
  EXPECT_THAT(html, HasSubstr(">x (m)</text>"));
  EXPECT_THAT(html, HasSubstr(">y (m)</text>"));
  EXPECT_THAT(html, HasSubstr(">A before editing</text>"));  // the legend
  EXPECT_THAT(html, HasSubstr(">B after editing</text>"));

  // The key segments, names escaped.
  EXPECT_EQ(Count(html, "<tr class=\"segment\">"), 2);
  EXPECT_THAT(html, HasSubstr("<td>first clash</td><td>+&amp;+</td><td>20–45</td>"));
  EXPECT_THAT(html, HasSubstr("<td>&lt;b&gt;&amp;</td>"));
  EXPECT_THAT(html, Not(HasSubstr("<b>&")));
  EXPECT_THAT(html, HasSubstr(">yes</td><td>128</td><td>4096</td>"));
  EXPECT_THAT(html, HasSubstr(">no</td><td>0</td><td>2048</td><td>Eq. 24: A&#39;s cone misses"));

  // Table 4's metrics with units.
  EXPECT_EQ(Count(html, "<tr class=\"metric\">"), 2);
  const DynamicsMetrics& ma = in.metrics[0].second;
  char tv[64];
  std::snprintf(tv, sizeof tv, "%.2f / %.2f", ma.avg_tv_baseline, ma.avg_tv_edited);
  EXPECT_THAT(html, HasSubstr(tv));
  EXPECT_THAT(html, HasSubstr("15.00 / 17.00"));
  char dop[32];
  std::snprintf(dop, sizeof dop, "<td>%.2f</td>", ma.avg_dop_mm);
  EXPECT_THAT(html, HasSubstr(dop));
  EXPECT_THAT(html, HasSubstr("Avg. DOTV<br>(mm/frame)"));
  EXPECT_THAT(html, HasSubstr("(deg/frame)"));

  // The frames, and nothing fetched from elsewhere.
  EXPECT_EQ(Count(html, "<img "), 2);
  EXPECT_THAT(html, HasSubstr("<img src=\"frames/000050.png\" alt=\"frame 50\">"));
  EXPECT_THAT(html, HasSubstr("<figcaption>frame 50</figcaption>"));
  EXPECT_THAT(html, Not(HasSubstr("<script")));
  EXPECT_THAT(html, Not(HasSubstr("<link")));
  EXPECT_THAT(html, Not(HasSubstr("https:")));
  EXPECT_EQ(Count(html, "http:"), 1);  // the SVG namespace only
}

TEST_F(WriteReportTest, EmptyInputsStillMakeAPage) {
  const fs::path path = dir_ / "empty.html";
  ASSERT_TRUE(WriteReport({}, path.string()).ok());
  const std::string html = ReadAll(path);
  EXPECT_EQ(Count(html, "<polyline"), 0);
  EXPECT_THAT(html, HasSubstr("No key segments."));
  EXPECT_THAT(html, HasSubstr("<title>Ensemble edit report</title>"));
}

TEST_F(WriteReportTest, FailsOnAMissingDirectoryOrANonFiniteTrack) {
  const std::string missing = (dir_ / "not-there" / "report.html").string();
  const Status s = WriteReport(TwoActors(), missing);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kNotFound);
  EXPECT_THAT(s.message(), HasSubstr(missing));
  EXPECT_THAT(s.message(), HasSubstr((dir_ / "not-there").string()));

  ReportInputs bad = TwoActors();
  bad.tracks[1].edited[7].root_m.x() = NAN;
  const Status n = WriteReport(bad, (dir_ / "report.html").string());
  ASSERT_FALSE(n.ok());
  EXPECT_THAT(n.message(), HasSubstr("actor 'B'"));
  EXPECT_THAT(n.message(), HasSubstr("frame 7"));
}

TEST(HtmlEscape, EscapesTheFiveCharacters) {
  EXPECT_EQ(HtmlEscape("a<b>&\"c'"), "a&lt;b&gt;&amp;&quot;c&#39;");
  EXPECT_EQ(HtmlEscape("plain"), "plain");
}

}  // namespace
}  // namespace ensemble::edit
