#include "reconstruct/truth_comparison.h"

#include <algorithm>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/mesh.h"
#include "core/occupancy.h"
#include "core/take.h"
#include "reconstruct/mesh.h"
#include "reconstruct/silhouette_mask.h"

namespace ensemble::reconstruct {

namespace fs = std::filesystem;

namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

std::string Stem(std::int64_t frame) {
  char s[32];
  std::snprintf(s, sizeof s, "%05lld", static_cast<long long>(frame));
  return s;
}

Result<SilhouetteMask> ReadMask(const fs::path& path) {
  const cv::Mat mat = cv::imread(path.string(), cv::IMREAD_GRAYSCALE);
  if (mat.empty()) return NotFound("cannot read " + path.string());
  return SilhouetteMask::FromMat(mat);
}

}  // namespace

Result<TruthComparison> CompareReconstructionWithTruth(const std::string& take_dir,
                                                       const std::string& results_dir,
                                                       int chamfer_samples) {
  const fs::path take(take_dir), results(results_dir), truth = fs::path(take_dir) / "truth";
  std::ifstream truth_file(truth / "truth.json");
  if (!truth_file) return NotFound(take_dir + " has no truth/truth.json: not a simulated take");
  const nlohmann::json truth_json = nlohmann::json::parse(truth_file, nullptr, false);
  if (truth_json.is_discarded() || !truth_json.contains("actors")) {
    return DataLoss((truth / "truth.json").string() + " is not a truth file");
  }
  std::vector<std::string> actors;
  for (const auto& a : truth_json["actors"]) actors.push_back(a["actor"].get<std::string>());
  ENSEMBLE_ASSIGN_OR_RETURN(const TakeManifest manifest, ReadTakeManifest(take_dir));

  std::vector<std::int64_t> frames;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(results / "occupancy", ec)) {
    if (entry.path().extension() == ".occ") frames.push_back(std::stoll(entry.path().stem()));
  }
  if (ec || frames.empty()) return NotFound(results_dir + " holds no reconstructed occupancy");
  std::sort(frames.begin(), frames.end());

  TruthComparison out;
  out.all_meshes_watertight_and_manifold = true;
  out.worst_hull_iou = 1;
  std::vector<std::vector<double>> per_camera(manifest.cameras.size());
  std::vector<double> chamfers;
  for (std::int64_t f : frames) {
    FrameTruthComparison c;
    c.frame = f;
    std::int64_t truth_pixels = 0, missed = 0, extra = 0;
    for (std::size_t i = 0; i < manifest.cameras.size(); ++i) {
      const std::string cam = "cam" + std::to_string(manifest.cameras[i].id.value());
      const fs::path ours = results / "silhouettes" / cam / (Stem(f) + ".png");
      if (!fs::exists(ours)) continue;
      ENSEMBLE_ASSIGN_OR_RETURN(const SilhouetteMask mine, ReadMask(ours));
      ENSEMBLE_ASSIGN_OR_RETURN(const SilhouetteMask theirs,
                                ReadMask(truth / "silhouettes" / cam / (Stem(f) + ".png")));
      if (mine.width_px() != theirs.width_px() || mine.height_px() != theirs.height_px()) {
        return InvalidArgument(ours.string() + " is not the size of the true silhouette");
      }
      c.silhouette_iou.push_back(SilhouetteIoU(mine, theirs));
      const std::int64_t both = SilhouetteIntersection(mine, theirs);
      truth_pixels += theirs.CountForeground();
      missed += theirs.CountForeground() - both;
      extra += mine.CountForeground() - both;
      per_camera[i].push_back(c.silhouette_iou.back());
    }

    if (truth_pixels > 0) {
      c.silhouette_missed = static_cast<double>(missed) / static_cast<double>(truth_pixels);
      c.silhouette_extra = static_cast<double>(extra) / static_cast<double>(truth_pixels);
    }
    ENSEMBLE_ASSIGN_OR_RETURN(const OccupancyGrid hull,
                              ReadOccupancy((results / "occupancy" / (Stem(f) + ".occ")).string()));
    OccupancyGrid occupied;
    TriangleMesh true_mesh;
    for (const std::string& actor : actors) {
      ENSEMBLE_ASSIGN_OR_RETURN(
          const OccupancyGrid one,
          ReadOccupancy((truth / "occupancy" / actor / (Stem(f) + ".occ")).string()));
      occupied.grid = one.grid;
      occupied.occupied.insert(occupied.occupied.end(), one.occupied.begin(), one.occupied.end());
      if (chamfer_samples > 0) {
        ENSEMBLE_ASSIGN_OR_RETURN(
            const TriangleMesh mesh,
            ReadPly((truth / "meshes" / actor / (Stem(f) + ".ply")).string()));
        true_mesh.Append(mesh);
      }
    }
    occupied.Normalize();
    if (hull.grid.dims != occupied.grid.dims ||
        (hull.grid.origin_in_world - occupied.grid.origin_in_world).norm() > 1e-9 ||
        std::abs(hull.grid.voxel_m - occupied.grid.voxel_m) > 1e-12) {
      return InvalidArgument("frame " + std::to_string(f) +
                             ": the hull's grid is not the truth's; reconstruct on the truth's "
                             "grid (truth.json voxel_grid) to compare");
    }
    c.hull_iou = hull.IoU(occupied);
    c.true_voxels_kept = occupied.occupied.empty()
                             ? 1.0
                             : static_cast<double>(hull.IntersectionCount(occupied)) /
                                   static_cast<double>(occupied.occupied.size());
    out.worst_hull_iou = std::min(out.worst_hull_iou, c.hull_iou);

    const fs::path mesh_path = results / "meshes" / (Stem(f) + ".ply");
    if (fs::exists(mesh_path)) {
      ENSEMBLE_ASSIGN_OR_RETURN(const TriangleMesh mesh, ReadPly(mesh_path.string()));
      const MeshTopology topology = CheckMeshTopology(mesh);
      c.mesh_watertight = topology.watertight();
      c.mesh_manifold = topology.manifold();
      if (chamfer_samples > 0) {
        ChamferOptions options;
        options.samples_per_mesh = chamfer_samples;
        options.threads = 0;
        ENSEMBLE_ASSIGN_OR_RETURN(const ChamferReport chamfer,
                                  ChamferDistance(mesh, true_mesh, options));
        c.chamfer_m = chamfer.symmetric.mean_m;
        c.truth_to_mesh_m = chamfer.b_to_a.mean_m;
        c.hausdorff_m = chamfer.symmetric.max_m;
        chamfers.push_back(c.chamfer_m);
      }
    }
    out.all_meshes_watertight_and_manifold =
        out.all_meshes_watertight_and_manifold && c.mesh_watertight && c.mesh_manifold;
    out.frames.push_back(std::move(c));
  }
  out.worst_median_silhouette_iou = 1;
  for (const auto& values : per_camera) {
    if (values.empty()) continue;
    out.median_silhouette_iou.push_back(Median(values));
    out.worst_median_silhouette_iou =
        std::min(out.worst_median_silhouette_iou, out.median_silhouette_iou.back());
  }
  if (!chamfers.empty()) out.median_chamfer_m = Median(chamfers);
  return out;
}

}  // namespace ensemble::reconstruct
