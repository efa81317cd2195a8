#include "calib/formats.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <Eigen/Geometry>

namespace ensemble::calib {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

// Middlebury's dinoSparseRing and templeSparseRing calibrations, copied from the data sets (16
// views each, 640x480). dino's rotation matrices are 9.8e-7 from orthonormal, temple's 1e-15.
const std::string kDinoPar = std::string(ENSEMBLE_TEST_DATA_DIR) + "/dinoSR_par.txt";
const std::string kTemplePar = std::string(ENSEMBLE_TEST_DATA_DIR) + "/templeSR_par.txt";

// A fresh directory per test, removed at the end.
class FormatsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("ensemble-formats-" + std::string(info->name()) + "-" +
            std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  std::string WriteFile(const std::string& name, const std::string& text) const {
    std::ofstream(dir_ / name, std::ios::binary) << text;
    return Path(name);
  }

  fs::path dir_;
};

// One line of a par file as the README defines it, parsed independently of the code under test.
struct ParEntry {
  std::string name;
  Eigen::Matrix<double, 3, 4> p;  // K [R | t]
  Eigen::Matrix3d k;
  Eigen::Matrix3d r;
  Eigen::Vector3d t;
};

std::vector<ParEntry> ParseParForTest(const std::string& path) {
  std::ifstream in(path);
  int n = 0;
  in >> n;
  std::vector<ParEntry> entries(n);
  for (ParEntry& e : entries) {
    in >> e.name;
    for (int i = 0; i < 9; ++i) in >> e.k(i / 3, i % 3);
    for (int i = 0; i < 9; ++i) in >> e.r(i / 3, i % 3);
    for (int i = 0; i < 3; ++i) in >> e.t(i);
    Eigen::Matrix<double, 3, 4> rt;
    rt << e.r, e.t;
    e.p = e.k * rt;
  }
  EXPECT_TRUE(in) << "test parser failed on " << path;
  return entries;
}

std::vector<std::string> ReadLines(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

std::vector<double> Numbers(std::istringstream& in) {
  std::vector<double> v;
  for (double x; in >> x;) v.push_back(x);
  return v;
}

// Points in and around a bounding box (the data set's README gives the object's), and one far off.
std::vector<Eigen::Vector3d> TestPoints(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 27; ++i) {
    const Eigen::Vector3d f(0.5 * (i % 3), 0.5 * ((i / 3) % 3), 0.5 * (i / 9));
    points.push_back(lo + (hi - lo).cwiseProduct(f) * 1.5 - 0.25 * (hi - lo));
  }
  points.push_back(0.5 * (lo + hi) + Eigen::Vector3d(0.3, -0.2, 0.1));
  return points;
}

struct ProjectionError {
  double max_relative = 0;  // |pixel - P x| / |P x|, over cameras and points
  double max_px = 0;
};

// Checks the imported cameras against the file's P = K [R | t] and returns the largest error.
ProjectionError CompareWithFile(const ImportedCalibration& imported, const std::string& par,
                                const std::vector<Eigen::Vector3d>& points) {
  const std::vector<ParEntry> entries = ParseParForTest(par);
  EXPECT_EQ(imported.calibration.cameras.size(), entries.size());
  ProjectionError error;
  for (std::size_t i = 0; i < entries.size() && i < imported.calibration.cameras.size(); ++i) {
    const Camera& camera = imported.calibration.cameras[i];
    for (const Eigen::Vector3d& x : points) {
      const Eigen::Vector3d h = entries[i].p * x.homogeneous();
      EXPECT_GT(h.z(), 0) << "test point behind " << entries[i].name;
      const Eigen::Vector2d expected = h.hnormalized();
      const auto pixel = camera.PixelFromWorld(x);
      EXPECT_TRUE(pixel.has_value()) << entries[i].name;
      if (!pixel) continue;
      error.max_px = std::max(error.max_px, (*pixel - expected).norm());
      error.max_relative =
          std::max(error.max_relative, (*pixel - expected).norm() / expected.norm());
    }
  }
  return error;
}

Camera DistortedCamera(int id, std::vector<double> distortion) {
  Camera camera;
  camera.id = CameraId(static_cast<std::uint16_t>(id));
  camera.intrinsics.fx = 1500.25;
  camera.intrinsics.fy = 1498.75;
  camera.intrinsics.cx = 801.125;
  camera.intrinsics.cy = 597.5;
  camera.intrinsics.width_px = 1600;
  camera.intrinsics.height_px = 1200;
  camera.intrinsics.distortion = Distortion::FromVector(distortion).value();
  camera.cam_from_world =
      CamFromWorldLookAt({3.0 * std::cos(id), 3.0 * std::sin(id), 1.6}, {0.1, -0.2, 1.0});
  return camera;
}

TEST_F(FormatsTest, ImportedDinoCamerasMatchTheFile) {
  const auto imported = ReadMiddleburyPar(kDinoPar, 640, 480);
  ASSERT_TRUE(imported.ok()) << imported.status().ToString();
  const std::vector<ParEntry> entries = ParseParForTest(kDinoPar);
  ASSERT_EQ(entries.size(), 16u);
  ASSERT_EQ(imported->calibration.cameras.size(), 16u);
  ASSERT_EQ(imported->image_names.size(), 16u);
  EXPECT_EQ(imported->image_names.front(), "dinoSR0001.png");
  EXPECT_EQ(imported->image_names.back(), "dinoSR0016.png");
  for (std::size_t i = 0; i < entries.size(); ++i) {
    const Camera& camera = imported->calibration.cameras[i];
    EXPECT_EQ(camera.id, CameraId(static_cast<std::uint16_t>(i)));
    EXPECT_EQ(imported->image_names[i], entries[i].name);
    EXPECT_EQ(camera.intrinsics.width_px, 640);
    EXPECT_EQ(camera.intrinsics.height_px, 480);
    EXPECT_TRUE(camera.intrinsics.distortion.IsZero());
    // K and t are the file's; R is the nearest rotation to the file's, which is 9.8e-7 off.
    EXPECT_LE((camera.intrinsics.K() - entries[i].k).norm(), 1e-12 * entries[i].k.norm());
    EXPECT_LE((camera.cam_from_world.translation - entries[i].t).norm(), 1e-15);
    const Eigen::Matrix3d r = camera.cam_from_world.RotationMatrix();
    EXPECT_LE((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_NEAR((r - entries[i].r).norm(), 9.79e-7, 0.01e-7) << entries[i].name;
  }
  // Re-orthonormalizing moves dino's projections by up to 1.3e-3 px (4e-7 rad at f = 3310 px).
  const ProjectionError error = CompareWithFile(
      *imported, kDinoPar,
      TestPoints({-0.061897, -0.018874, -0.057845}, {0.010897, 0.068227, 0.015495}));
  EXPECT_LE(error.max_px, 2e-3);
}

TEST_F(FormatsTest, ImportedTempleCamerasReproduceTheFilesProjections) {
  // temple's R are orthonormal to 1e-15: the imported cameras are the file's P exactly.
  const auto imported = ReadMiddleburyPar(kTemplePar, 640, 480);
  ASSERT_TRUE(imported.ok()) << imported.status().ToString();
  ASSERT_EQ(imported->calibration.cameras.size(), 16u);
  EXPECT_EQ(imported->image_names.front(), "templeSR0001.png");
  const std::vector<ParEntry> entries = ParseParForTest(kTemplePar);
  for (std::size_t i = 0; i < entries.size(); ++i) {
    const Eigen::Matrix<double, 3, 4> p = imported->calibration.cameras[i].ProjectionMatrix();
    EXPECT_LE((p - entries[i].p).norm(), 1e-9 * entries[i].p.norm()) << entries[i].name;
  }
  const ProjectionError error =
      CompareWithFile(*imported, kTemplePar,
                      TestPoints({-0.073568, 0.021728, -0.012445}, {0.028855, 0.181892, 0.062736}));
  EXPECT_LE(error.max_relative, 1e-9);
}

TEST_F(FormatsTest, MiddleburyRoundTripIsExact) {
  for (const std::string& par : {kDinoPar, kTemplePar}) {
    SCOPED_TRACE(par);
    const auto first = ReadMiddleburyPar(par, 640, 480);
    ASSERT_TRUE(first.ok()) << first.status().ToString();
    const std::string written = Path("round_par.txt");
    ASSERT_TRUE(WriteMiddleburyPar(first->calibration, first->image_names, written,
                                   /*drop_distortion=*/false)
                    .ok());
    const auto second = ReadMiddleburyPar(written, 640, 480);
    ASSERT_TRUE(second.ok()) << second.status().ToString();
    EXPECT_EQ(second->image_names, first->image_names);
    ASSERT_EQ(second->calibration.cameras.size(), first->calibration.cameras.size());
    const std::vector<ParEntry> original = ParseParForTest(par);
    const std::vector<ParEntry> rewritten = ParseParForTest(written);
    ASSERT_EQ(rewritten.size(), original.size());
    for (std::size_t i = 0; i < original.size(); ++i) {
      const Camera& a = first->calibration.cameras[i];
      const Camera& b = second->calibration.cameras[i];
      EXPECT_EQ(a.id, b.id);
      EXPECT_EQ(a.intrinsics.width_px, b.intrinsics.width_px);
      EXPECT_LE((a.intrinsics.K() - b.intrinsics.K()).norm(), 1e-9 * a.intrinsics.K().norm());
      EXPECT_LE((a.cam_from_world.RotationMatrix() - b.cam_from_world.RotationMatrix()).norm(),
                1e-9);
      EXPECT_LE((a.cam_from_world.translation - b.cam_from_world.translation).norm(), 1e-9);
      // The written numbers are the file's (R re-orthonormalized: within 1e-6 of the file's).
      EXPECT_EQ(rewritten[i].name, original[i].name);
      EXPECT_LE((rewritten[i].k - original[i].k).norm(), 1e-12 * original[i].k.norm());
      EXPECT_LE((rewritten[i].r - original[i].r).norm(), 1e-6);
      EXPECT_LE((rewritten[i].t - original[i].t).norm(), 1e-15);
    }
  }
}

TEST_F(FormatsTest, ImageSizeComesFromTheImagesNextToTheParFile) {
  const std::vector<std::string> lines = ReadLines(kDinoPar);
  WriteFile("dino_par.txt", "2\n" + lines[1] + "\n" + lines[2] + "\n");
  // A PNG's signature and IHDR chunk are all the importer reads; sizes differ per image.
  const auto png_header = [](std::uint32_t width, std::uint32_t height) {
    std::string h = "\x89PNG\r\n\x1a\n";
    h += std::string("\0\0\0\x0d", 4) + "IHDR";
    for (std::uint32_t v : {width, height}) {
      for (int shift = 24; shift >= 0; shift -= 8) h += static_cast<char>((v >> shift) & 0xff);
    }
    return h + std::string("\x08\x02\0\0\0\0\0\0\0", 9);
  };
  WriteFile("dinoSR0001.png", png_header(640, 480));
  WriteFile("dinoSR0002.png", png_header(320, 240));
  const auto imported = ReadMiddleburyPar(Path("dino_par.txt"));
  ASSERT_TRUE(imported.ok()) << imported.status().ToString();
  ASSERT_EQ(imported->calibration.cameras.size(), 2u);
  EXPECT_EQ(imported->calibration.cameras[0].intrinsics.width_px, 640);
  EXPECT_EQ(imported->calibration.cameras[0].intrinsics.height_px, 480);
  EXPECT_EQ(imported->calibration.cameras[1].intrinsics.width_px, 320);
  EXPECT_EQ(imported->calibration.cameras[1].intrinsics.height_px, 240);

  fs::remove(dir_ / "dinoSR0002.png");
  const auto missing = ReadMiddleburyPar(Path("dino_par.txt"));
  ASSERT_FALSE(missing.ok());
  EXPECT_THAT(missing.status().message(), HasSubstr("dino_par.txt:3:"));
  EXPECT_THAT(missing.status().message(), HasSubstr("dinoSR0002.png"));
  EXPECT_THAT(missing.status().message(), HasSubstr("--width W --height H"));
  // With the size given, no image is needed.
  EXPECT_TRUE(ReadMiddleburyPar(Path("dino_par.txt"), 640, 480).ok());
  EXPECT_FALSE(ReadMiddleburyPar(Path("dino_par.txt"), 640, 0).ok());
}

// Replaces field `index` (0 = the name) of a par line.
std::string WithField(const std::string& line, int index, const std::string& value) {
  std::istringstream in(line);
  std::vector<std::string> fields;
  for (std::string f; in >> f;) fields.push_back(f);
  fields[index] = value;
  std::string out;
  for (const auto& f : fields) out += (out.empty() ? "" : " ") + f;
  return out;
}

TEST_F(FormatsTest, MalformedLinesAreRefusedWithTheirLineNumber) {
  const std::vector<std::string> lines = ReadLines(kDinoPar);
  const std::string good = lines[2];
  struct Case {
    std::string what;
    std::string bad_line;  // placed on line 3
    std::string expected;
  };
  const std::vector<Case> cases = {
      {"a missing field", good.substr(0, good.rfind(' ')), "found 21 fields"},
      {"a word for a number", WithField(good, 5, "3325.5x"), "(k22) is not a finite number"},
      {"a NaN", WithField(good, 19, "nan"), "(t1) is not a finite number"},
      {"K below the diagonal", WithField(good, 8, "0.5"), "not upper-triangular"},
      {"a negative focal length", WithField(good, 1, "-3310.4"), "must be positive"},
      {"skew", WithField(good, 2, "1.5"), "skew"},
      {"R scaled by 1.01",
       [&] {
         std::string s = good;
         for (int f = 10; f <= 18; ++f) {
           std::istringstream in(good);
           std::vector<std::string> fields;
           for (std::string x; in >> x;) fields.push_back(x);
           s = WithField(s, f, std::to_string(1.01 * std::stod(fields[f])));
         }
         return s;
       }(),
       "is not a rotation"},
  };
  for (const Case& c : cases) {
    const std::string path =
        WriteFile("bad_par.txt", "3\n" + lines[1] + "\n" + c.bad_line + "\n" + lines[3] + "\n");
    const auto result = ReadMiddleburyPar(path, 640, 480);
    ASSERT_FALSE(result.ok()) << c.what;
    EXPECT_EQ(result.status().code(), StatusCode::kInvalidArgument) << c.what;
    EXPECT_THAT(result.status().message(), HasSubstr(path + ":3: ")) << c.what;
    EXPECT_THAT(result.status().message(), HasSubstr(c.expected)) << c.what;
  }

  const auto too_few = ReadMiddleburyPar(WriteFile("few_par.txt", "3\n" + lines[1] + "\n"), 1, 1);
  ASSERT_FALSE(too_few.ok());
  EXPECT_THAT(too_few.status().message(), HasSubstr("few_par.txt:1: declares 3 images"));
  const auto too_many =
      ReadMiddleburyPar(WriteFile("many_par.txt", "1\n" + lines[1] + "\n" + good + "\n"), 1, 1);
  ASSERT_FALSE(too_many.ok());
  EXPECT_THAT(too_many.status().message(), HasSubstr("many_par.txt:3: more image lines"));
  const auto no_count = ReadMiddleburyPar(WriteFile("count_par.txt", good + "\n"), 1, 1);
  ASSERT_FALSE(no_count.ok());
  EXPECT_THAT(no_count.status().message(), HasSubstr("count_par.txt:1: expected the image count"));
}

TEST_F(FormatsTest, TinyRotationErrorsAreReorthonormalized) {
  const std::vector<std::string> lines = ReadLines(kTemplePar);
  const ParEntry original = ParseParForTest(kTemplePar)[0];
  // R (I + epsilon S) with S symmetric has polar factor R: it is |epsilon S| = epsilon 2^0.5 from
  // the nearest rotation.
  const auto perturbed = [&](double epsilon) {
    Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
    s(0, 1) = s(1, 0) = 1;
    const Eigen::Matrix3d r = original.r * (Eigen::Matrix3d::Identity() + epsilon * s);
    std::string line = lines[1];
    for (int f = 10; f <= 18; ++f) {
      std::ostringstream v;
      v.precision(17);
      v << r((f - 10) / 3, (f - 10) % 3);
      line = WithField(line, f, v.str());
    }
    return line;
  };
  const auto imported =
      ReadMiddleburyPar(WriteFile("tiny_par.txt", "1\n" + perturbed(5e-7) + "\n"), 640, 480);
  ASSERT_TRUE(imported.ok()) << imported.status().ToString();
  const Eigen::Matrix3d r = imported->calibration.cameras[0].cam_from_world.RotationMatrix();
  EXPECT_LE((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_LE((r - original.r).norm(), 1e-6);

  const auto refused =
      ReadMiddleburyPar(WriteFile("tiny_par.txt", "1\n" + perturbed(2e-6) + "\n"), 640, 480);
  ASSERT_FALSE(refused.ok());
  EXPECT_THAT(refused.status().message(),
              HasSubstr("tiny_par.txt:2: R (r11..r33) is not a rotation"));
}

TEST_F(FormatsTest, MiddleburyExportRefusesDistortionUnlessDropped) {
  StudioCalibration calibration;
  calibration.cameras = {DistortedCamera(0, {}), DistortedCamera(3, {-0.1, 0.02, 1e-4, 0, 0})};
  const std::string path = Path("out_par.txt");
  const Status refused = WriteMiddleburyPar(calibration, {}, path, /*drop_distortion=*/false);
  ASSERT_FALSE(refused.ok());
  EXPECT_THAT(refused.message(), HasSubstr("cam3 has lens distortion"));
  EXPECT_THAT(refused.message(), HasSubstr("--drop-distortion"));
  EXPECT_FALSE(fs::exists(path)) << "a refused export must write nothing";

  ASSERT_TRUE(WriteMiddleburyPar(calibration, {}, path, /*drop_distortion=*/true).ok());
  const auto back = ReadMiddleburyPar(path, 1600, 1200);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->image_names, (std::vector<std::string>{"cam0.png", "cam3.png"}));
  for (std::size_t i = 0; i < 2; ++i) {
    const Camera& a = calibration.cameras[i];
    const Camera& b = back->calibration.cameras[i];
    EXPECT_LE((a.ProjectionMatrix() - b.ProjectionMatrix()).norm(),
              1e-9 * a.ProjectionMatrix().norm());
    EXPECT_TRUE(b.intrinsics.distortion.IsZero());
  }
  EXPECT_FALSE(WriteMiddleburyPar(calibration, {"only-one.png"}, path, true).ok());
  EXPECT_FALSE(WriteMiddleburyPar(calibration, {"a.png", "b c.png"}, path, true).ok());
}

struct ColmapCamera {
  int id = 0;
  std::string model;
  int width = 0, height = 0;
  std::vector<double> params;
};
struct ColmapImage {
  int id = 0, camera_id = 0;
  Eigen::Quaterniond q;
  Eigen::Vector3d t;
  std::string name;
};

TEST_F(FormatsTest, ColmapExportReadsBackAsTheSameCameras) {
  StudioCalibration calibration;
  calibration.cameras = {DistortedCamera(0, {-0.12, 0.03, 2e-4, -1e-4}),
                         DistortedCamera(1, {-0.1, 0.02, 1e-4, 3e-4, -0.004}),
                         DistortedCamera(7, {-0.1, 0.02, 1e-4, 3e-4, 0.001, 0.01, -0.002, 0.003}),
                         DistortedCamera(9, {}), DistortedCamera(12, {-0.1, 0.02, 1e-4, 3e-4, 0})};
  const std::string model = Path("sparse/0");
  ASSERT_TRUE(WriteColmapText(calibration, {}, model).ok());

  const std::vector<std::string> camera_lines = ReadLines(model + "/cameras.txt");
  ASSERT_GE(camera_lines.size(), 3u);
  EXPECT_EQ(camera_lines[0], "# Camera list with one line of data per camera:");
  EXPECT_EQ(camera_lines[1], "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]");
  EXPECT_EQ(camera_lines[2], "# Number of cameras: 5");
  std::vector<ColmapCamera> cameras;
  for (const std::string& line : camera_lines) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream in(line);
    ColmapCamera c;
    in >> c.id >> c.model >> c.width >> c.height;
    c.params = Numbers(in);
    cameras.push_back(c);
  }
  ASSERT_EQ(cameras.size(), 5u);

  const std::vector<std::string> image_lines = ReadLines(model + "/images.txt");
  ASSERT_GE(image_lines.size(), 4u);
  EXPECT_EQ(image_lines[1], "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME");
  EXPECT_EQ(image_lines[2], "#   POINTS2D[] as (X, Y, POINT3D_ID)");
  std::vector<ColmapImage> images;
  for (std::size_t i = 0; i < image_lines.size(); ++i) {
    if (image_lines[i].empty() || image_lines[i][0] == '#') continue;
    std::istringstream in(image_lines[i]);
    ColmapImage image;
    double qw, qx, qy, qz;
    in >> image.id >> qw >> qx >> qy >> qz >> image.t.x() >> image.t.y() >> image.t.z() >>
        image.camera_id >> image.name;
    image.q = Eigen::Quaterniond(qw, qx, qy, qz);
    images.push_back(image);
    // Every image line is followed by its (empty) 2D-points line.
    ASSERT_LT(i + 1, image_lines.size());
    EXPECT_EQ(image_lines[i + 1], "") << image.name;
    ++i;
  }
  ASSERT_EQ(images.size(), 5u);

  const std::vector<std::string> points = ReadLines(model + "/points3D.txt");
  ASSERT_EQ(points.size(), 3u);
  for (const std::string& line : points) EXPECT_EQ(line[0], '#');

  // OPENCV holds k1 k2 p1 p2; FULL_OPENCV is needed once k3..k6 are not all zero.
  const std::vector<std::string> expected_models = {"OPENCV", "FULL_OPENCV", "FULL_OPENCV",
                                                    "OPENCV", "OPENCV"};
  for (std::size_t i = 0; i < expected_models.size(); ++i) {
    const Camera& cam = calibration.cameras[i];
    const Intrinsics& in = cam.intrinsics;
    const ColmapCamera& c = cameras[i];
    SCOPED_TRACE(ToString(cam.id));
    EXPECT_EQ(c.id, cam.id.value() + 1);
    EXPECT_EQ(c.model, expected_models[i]);
    EXPECT_EQ(c.width, 1600);
    EXPECT_EQ(c.height, 1200);
    ASSERT_EQ(c.params.size(), c.model == "OPENCV" ? 8u : 12u);
    EXPECT_DOUBLE_EQ(c.params[0], in.fx);
    EXPECT_DOUBLE_EQ(c.params[1], in.fy);
    // COLMAP's top-left pixel centre is (0.5, 0.5), Ensemble's (0, 0).
    EXPECT_DOUBLE_EQ(c.params[2], in.cx + 0.5);
    EXPECT_DOUBLE_EQ(c.params[3], in.cy + 0.5);
    for (std::size_t j = 4; j < c.params.size(); ++j) {
      EXPECT_DOUBLE_EQ(c.params[j], in.distortion.coeffs[j - 4]) << "distortion " << j - 4;
    }
    for (std::size_t j = c.params.size() - 4; j < 8; ++j) {
      EXPECT_EQ(in.distortion.coeffs[j], 0.0) << "OPENCV would drop coefficient " << j;
    }

    const ColmapImage& image = images[i];
    EXPECT_EQ(image.id, cam.id.value() + 1);
    EXPECT_EQ(image.camera_id, c.id);
    EXPECT_EQ(image.name, ToString(cam.id) + ".png");
    EXPECT_NEAR(image.q.norm(), 1.0, 1e-12);
    EXPECT_GE(image.q.w(), 0.0);
    EXPECT_LE(
        (image.q.normalized().toRotationMatrix() - cam.cam_from_world.RotationMatrix()).norm(),
        1e-12);
    EXPECT_LE((image.t - cam.cam_from_world.translation).norm(), 1e-12);
    // The camera centre COLMAP's docs give, -R^T t, is Ensemble's.
    EXPECT_LE(
        (-(image.q.normalized().toRotationMatrix().transpose() * image.t) - cam.CentreInWorld())
            .norm(),
        1e-12);
  }

  EXPECT_FALSE(
      WriteColmapText(calibration, {"a.png", "a.png", "b.png", "c.png", "d.png"}, model).ok());
  ASSERT_TRUE(
      WriteColmapText(calibration, {"a.png", "b.png", "c.png", "d.png", "e.png"}, model).ok());
  EXPECT_THAT(ReadLines(model + "/images.txt")[4], ::testing::EndsWith(" 1 a.png"));
}

}  // namespace
}  // namespace ensemble::calib
