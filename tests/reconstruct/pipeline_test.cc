// The whole reconstruction on a simulated 16-camera take, against the simulator's truth:
// extracted silhouettes, the hull of them, the mesh, and the offline take path with its files.
#include "reconstruct/pipeline.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "core/take.h"
#include "reconstruct/truth_comparison.h"
#include "simulators/studio_sim.h"

namespace ensemble::reconstruct {
namespace {

namespace fs = std::filesystem;

class TempDir {
 public:
  explicit TempDir(const std::string& name)
      : path_(fs::temp_directory_path() / (name + "-" + std::to_string(getpid()))) {
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

std::string Stem(int frame) {
  char s[16];
  std::snprintf(s, sizeof s, "%05d", frame);
  return s;
}

// One studio for every case: an empty-studio take (the background) and the handshake, both
// actors, at the start of the scenario; rendered once per test process.
class SimulatedStudio : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir("ensemble-reconstruct-pipeline");
    sim::SimOptions empty;
    empty.scenario = "empty";
    empty.frames = 10;
    empty.write_meshes = empty.write_occupancy = empty.write_silhouettes = false;
    ASSERT_TRUE(sim::RenderTakes(empty, (dir_->path() / "empty").string(), nullptr).ok());
    sim::SimOptions take;
    take.scenario = "handshake";
    take.frames = 3;
    take.voxel_m = 0.01;
    ASSERT_TRUE(sim::RenderTakes(take, (dir_->path() / "take").string(), nullptr).ok());
  }
  static void TearDownTestSuite() { delete dir_; }
  static fs::path Take() { return dir_->path() / "take"; }
  static fs::path Empty() { return dir_->path() / "empty"; }

  static TempDir* dir_;
};
TempDir* SimulatedStudio::dir_ = nullptr;

TEST_F(SimulatedStudio, ReconstructsTheTakeCloseToTheTruth) {
  TakeReconstructOptions options;
  options.background_take = Empty().string();
  options.reconstruct.hull.grid = sim::StudioGrid(0.01);  // the truth's grid
  options.write_silhouettes = true;
  options.write_backgrounds = true;
  const fs::path out = dir_->path() / "results";
  std::int64_t last_done = 0;
  const TakeReconstructSummary summary =
      ReconstructTake(Take().string(), out.string(), options,
                      [&](std::int64_t done, std::int64_t total) {
                        EXPECT_EQ(total, 3);
                        last_done = std::max(last_done, done);
                      })
          .value();
  EXPECT_EQ(summary.frames_done, 3);
  EXPECT_TRUE(summary.failures.empty()) << summary.failures.front();
  EXPECT_EQ(last_done, 3);

  const TruthComparison truth =
      CompareReconstructionWithTruth(Take().string(), out.string(), 50000).value();
  ASSERT_EQ(truth.frames.size(), 3u);
  ASSERT_EQ(truth.median_silhouette_iou.size(), 16u);
  for (const FrameTruthComparison& f : truth.frames) {
    std::printf(
        "frame %lld: silhouettes miss %.4f, add %.4f of the true pixels; worst IoU %.4f; hull IoU "
        "vs truth %.4f (true voxels kept "
        "%.4f); Chamfer %.1f mm (from the truth %.1f mm), Hausdorff %.1f mm\n",
        static_cast<long long>(f.frame), f.silhouette_missed, f.silhouette_extra,
        *std::min_element(f.silhouette_iou.begin(), f.silhouette_iou.end()), f.hull_iou,
        f.true_voxels_kept, 1e3 * f.chamfer_m, 1e3 * f.truth_to_mesh_m, 1e3 * f.hausdorff_m);
    // These frames (both actors standing, arms down, at 1 cm) measure 0.909 with 98.3 % of the
    // true voxels kept (0.911 / 99.3 % from the true silhouettes of frame 150,
    // tests/reconstruct/visual_hull_test.cc).
    EXPECT_GE(f.hull_iou, 0.9) << "frame " << f.frame;
    EXPECT_GE(f.true_voxels_kept, 0.97) << "frame " << f.frame;
    EXPECT_TRUE(f.mesh_watertight && f.mesh_manifold) << "frame " << f.frame;
    // From the mesh to the true surface: the hull's excess (concavities no silhouette reveals).
    // The other direction is reported, not bounded: the true meshes are the body parts' closed
    // surfaces, merged, so they run inside the body where parts overlap, far from any hull.
    EXPECT_LT(f.chamfer_m - f.truth_to_mesh_m / 2, 0.01);
    EXPECT_TRUE(fs::exists(out / "meshes" / (Stem(static_cast<int>(f.frame)) + ".glb")));
    const TriangleMesh mesh =
        ReadPly((out / "meshes" / (Stem(static_cast<int>(f.frame)) + ".ply")).string()).value();
    EXPECT_EQ(mesh.vertex_colors.size(), mesh.vertices_in_world.size());
  }
  EXPECT_GE(truth.worst_median_silhouette_iou, 0.98);
  std::ifstream report(out / "reconstruction.json");
  const nlohmann::json json = nlohmann::json::parse(report);
  EXPECT_EQ(json["frames_done"], 3);
  EXPECT_EQ(json["frames"].size(), 3u);
  for (int c = 0; c < 16; ++c) {
    EXPECT_TRUE(fs::exists(out / "background" / ("cam" + std::to_string(c) + ".bgm")));
  }
}

TEST_F(SimulatedStudio, BadInputGivesClearErrors) {
  TakeReconstructOptions options;
  options.background_take = Empty().string();
  options.write_glb = false;
  const fs::path out = dir_->path() / "bad";

  // No background anywhere.
  TakeReconstructOptions no_background = options;
  no_background.background_take.clear();
  const Status none =
      ReconstructTake(Take().string(), out.string(), no_background, nullptr).status();
  EXPECT_NE(none.message().find("--background"), std::string::npos) << none.message();

  // A calibration of other cameras (a smaller studio) does not match the take.
  sim::RingRigOptions small;
  small.camera_count = 4;
  small.width_px = 800;
  small.height_px = 600;
  ASSERT_TRUE(
      WriteCalibration(sim::MakeRingRig(small).value(), (dir_->path() / "small.yaml").string())
          .ok());
  TakeReconstructOptions mismatched = options;
  mismatched.calibration_path = (dir_->path() / "small.yaml").string();
  const Status mismatch =
      ReconstructTake(Take().string(), out.string(), mismatched, nullptr).status();
  EXPECT_NE(mismatch.message().find("does not match the take"), std::string::npos)
      << mismatch.message();

  // A volume where nobody stands: every frame set fails, named, and nothing crashes.
  TakeReconstructOptions elsewhere = options;
  elsewhere.reconstruct.hull.grid =
      VoxelGridSpec::Covering({3.0, 3.0, 2.5}, {3.5, 3.5, 3.0}, 0.02);  // above a camera
  const TakeReconstructSummary missed =
      ReconstructTake(Take().string(), out.string(), elsewhere, nullptr).value();
  EXPECT_EQ(missed.frames_done, 0);
  ASSERT_EQ(missed.failures.size(), 3u);
  EXPECT_NE(missed.failures[0].find("share no voxel"), std::string::npos) << missed.failures[0];

  // The empty studio reconstructed against its own background: zero silhouettes, named.
  const TakeReconstructSummary nothing =
      ReconstructTake(Empty().string(), out.string(), options, nullptr).value();
  ASSERT_FALSE(nothing.failures.empty());
  EXPECT_NE(nothing.failures[0].find("every silhouette is empty"), std::string::npos)
      << nothing.failures[0];

  // An empty volume is refused before anything runs.
  TakeReconstructOptions no_volume = options;
  no_volume.reconstruct.hull.grid.dims = {0, 0, 0};
  EXPECT_FALSE(ReconstructTake(Take().string(), out.string(), no_volume, nullptr).ok());
}

}  // namespace
}  // namespace ensemble::reconstruct
