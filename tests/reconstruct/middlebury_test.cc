// Real data: the Middlebury dino and temple sparse rings (16 views each, ../shared/data). There
// is no true shape; a hull is judged by how well it reprojects onto each view's silhouette.
#include "reconstruct/middlebury.h"

#include <filesystem>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "reconstruct/mesh.h"
#include "reconstruct/visual_hull.h"

namespace ensemble::reconstruct {
namespace {

namespace fs = std::filesystem;

fs::path DataDir(const std::string& set) {
  return fs::path(ENSEMBLE_SHARED_DATA_DIR) / "middlebury" / set;
}

// The mesh drawn into camera's image: the hull's silhouette in that view.
SilhouetteMask Reproject(const TriangleMesh& mesh, const Camera& camera) {
  cv::Mat mask = cv::Mat::zeros(camera.intrinsics.height_px, camera.intrinsics.width_px, CV_8UC1);
  std::vector<cv::Point> pixels(mesh.vertices_in_world.size());
  constexpr int kShift = 4;  // sub-pixel vertices for fillConvexPoly
  for (std::size_t v = 0; v < mesh.vertices_in_world.size(); ++v) {
    const auto px = camera.PixelFromWorld(mesh.vertices_in_world[v].cast<double>());
    pixels[v] = px ? cv::Point(static_cast<int>(std::lround(px->x() * (1 << kShift))),
                               static_cast<int>(std::lround(px->y() * (1 << kShift))))
                   : cv::Point(-1 << 20, -1 << 20);
  }
  for (const auto& f : mesh.faces) {
    const cv::Point triangle[3] = {pixels[f[0]], pixels[f[1]], pixels[f[2]]};
    cv::fillConvexPoly(mask, triangle, 3, 255, cv::LINE_8, kShift);
  }
  return SilhouetteMask::FromMat(mask);
}

struct SetResult {
  double worst_iou = 1;
  double mean_iou = 0;
  int views = 0;
  std::int64_t voxels = 0;
};

SetResult HullOfSet(const std::string& set_name, const ThresholdSilhouetteOptions& recipe) {
  const MiddleburySet set = ReadMiddleburySet(DataDir(set_name).string()).value();
  EXPECT_EQ(set.images.size(), 16u);
  EXPECT_TRUE(set.bounding_box.has_value());
  std::vector<Camera> cameras;
  std::vector<SilhouetteMask> silhouettes;
  for (std::size_t i = 0; i < set.images.size(); ++i) {
    if (!set.good_silhouette[i]) continue;
    cameras.push_back(set.calibration.cameras[i]);
    silhouettes.push_back(ThresholdSilhouette(set.images[i], recipe).value());
  }
  // The README's tight box with 5 mm to spare, at 0.25 mm (about a pixel at the object).
  HullOptions options;
  const Eigen::Vector3d margin = Eigen::Vector3d::Constant(0.005);
  options.grid = VoxelGridSpec::Covering(set.bounding_box->first - margin,
                                         set.bounding_box->second + margin, 0.00025);
  // Parts of the dino leave some images: those views have no say there.
  options.outside = OutsideImage::kKeep;
  const VisualHull hull = VisualHull::Create(cameras, options).value();
  std::vector<const SilhouetteMask*> masks;
  for (const SilhouetteMask& m : silhouettes) masks.push_back(&m);
  const OccupancyGrid occupancy = hull.Carve(masks).value();
  const TriangleMesh mesh = MeshFromOccupancy(occupancy, MeshOptions()).value();

  SetResult result;
  result.voxels = static_cast<std::int64_t>(occupancy.occupied.size());
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    const SilhouetteMask reprojected = Reproject(mesh, cameras[c]);
    const double iou = SilhouetteIoU(reprojected, silhouettes[c]);
    if (std::getenv("ENSEMBLE_MIDDLEBURY_DUMP")) {
      std::printf("  view %zu: IoU %.4f\n", c, iou);
      cv::imwrite("/tmp/mb_" + set_name + std::to_string(c) + ".png",
                  reprojected.ToMat() / 2 + silhouettes[c].ToMat() / 2);
    }
    result.worst_iou = std::min(result.worst_iou, iou);
    result.mean_iou += iou;
    ++result.views;
  }
  result.mean_iou /= result.views;
  std::printf("%s: %d views, %lld voxels, reprojection IoU mean %.4f, worst %.4f\n",
              set_name.c_str(), result.views, static_cast<long long>(result.voxels),
              result.mean_iou, result.worst_iou);
  return result;
}

TEST(Middlebury, ReadsTheDinoSetWithItsGoodSilhouetteListAndBoundingBox) {
  const MiddleburySet set = ReadMiddleburySet(DataDir("dinoSparseRing").string()).value();
  EXPECT_EQ(set.name, "dinoSR");
  ASSERT_EQ(set.images.size(), 16u);
  EXPECT_EQ(set.images[0].width_px(), 640);
  EXPECT_EQ(set.images[0].format(), PixelFormat::kRGB8);
  EXPECT_FALSE(set.good_silhouette[5]);  // dinoSR0006.png is not on the list
  EXPECT_EQ(std::count(set.good_silhouette.begin(), set.good_silhouette.end(), true), 15);
  ASSERT_TRUE(set.bounding_box.has_value());
  EXPECT_NEAR(set.bounding_box->first.x(), -0.061897, 1e-9);
  EXPECT_NEAR(set.bounding_box->second.z(), 0.015495, 1e-9);
  // The object's box projects into the middle of the first view.
  const Eigen::Vector3d centre = 0.5 * (set.bounding_box->first + set.bounding_box->second);
  const auto px = set.calibration.cameras[0].PixelFromWorld(centre);
  ASSERT_TRUE(px.has_value());
  EXPECT_TRUE(set.calibration.cameras[0].intrinsics.Contains(*px));
}

TEST(Middlebury, DinoHullReprojectsOntoEverySilhouette) {
  // The README's recipe as it stands.
  const SetResult r = HullOfSet("dinoSparseRing", ThresholdSilhouetteOptions());
  EXPECT_EQ(r.views, 15);
  EXPECT_GE(r.worst_iou, 0.9);
}

TEST(Middlebury, TempleHullReprojectsOntoEverySilhouette) {
  // The temple lies on a black cloth whose sheen reaches 0.3 of full scale, but stays below 0.4
  // saturation, where the temple's shadowed parts are above it (histograms of templeSR0002).
  ThresholdSilhouetteOptions recipe;
  recipe.unsaturated_threshold = 0.3;
  recipe.min_saturation = 0.4;
  const SetResult r = HullOfSet("templeSparseRing", recipe);
  EXPECT_EQ(r.views, 16);
  EXPECT_GE(r.worst_iou, 0.9);
}

TEST(Middlebury, BadInputIsNamed) {
  const Status missing = ReadMiddleburySet("/nonexistent-middlebury").status();
  EXPECT_NE(missing.message().find("/nonexistent-middlebury"), std::string::npos);
  const fs::path empty = fs::temp_directory_path() / "ensemble-middlebury-empty";
  fs::create_directories(empty);
  const Status none = ReadMiddleburySet(empty.string()).status();
  EXPECT_NE(none.message().find("holds 0 *_par.txt files"), std::string::npos) << none.message();
  fs::remove_all(empty);
  Image mono(8, 8, PixelFormat::kMono8);
  EXPECT_FALSE(ThresholdSilhouette(mono).ok());
  ThresholdSilhouetteOptions bad;
  bad.threshold = 1.5;
  EXPECT_FALSE(ThresholdSilhouette(Image(8, 8, PixelFormat::kRGB8), bad).ok());
}

}  // namespace
}  // namespace ensemble::reconstruct
