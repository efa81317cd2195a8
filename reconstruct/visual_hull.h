// The visual hull: the voxels whose centres every camera sees inside its silhouette.
//
// Definition (the same for the fast carver and the dense reference): voxel v is occupied when, for
// every camera, the centre of v projects (through the full lens model) onto a pixel whose
// silhouette bit is set. Pixel (x, y) covers [x − 0.5, x + 0.5) × [y − 0.5, y + 0.5). A centre
// behind a camera, or outside its image, or beyond the radius where its lens model stops being
// one-to-one, is decided by `HullOptions::outside`.
//
// The fast carver (`VisualHull::Carve`) decides whole octree cells at once. Per camera and frame
// it builds summed-area tables of 8 × 8-pixel blocks that are partly or wholly foreground; a cell
// is carved when one camera's conservative image footprint of the cell holds no foreground,
// proven inside for a camera when the footprint is wholly foreground (that camera is skipped for
// every sub-cell), and split otherwise. Only voxels of cells still undecided at the finest level
// are tested one by one, by the same rule as the dense carver, so both give identical grids (the
// footprint bound is conservative: docs/decisions.md).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/camera_model.h"
#include "core/occupancy.h"
#include "core/status.h"
#include "reconstruct/silhouette_mask.h"

namespace ensemble::reconstruct {

// What a camera says about a voxel centre it cannot see (behind it or outside its image).
enum class OutsideImage {
  kCarve,  // the voxel is carved: the hull is what every camera sees (the classic definition)
  kKeep,   // the camera has no say: a volume larger than every camera's view still works
};

struct HullOptions {
  // The volume carved. Default: 2 × 2 × 2 m above the studio floor's origin at 5 mm.
  VoxelGridSpec grid = DefaultGrid(0.005);
  // kKeep by default: a studio's cameras rarely all see the whole volume, and an actor near
  // the ring would lose what the nearest cameras cannot see.
  OutsideImage outside = OutsideImage::kKeep;
  int threads = 0;  // 0: one per core

  // x, y ∈ [−1, 1] m, z ∈ [0, 2] m at `voxel_m`.
  static VoxelGridSpec DefaultGrid(double voxel_m);
  Status Validate() const;
};

// A volume given as text, "xmin,ymin,zmin,xmax,ymax,zmax" in metres (world frame), at `voxel_m`;
// empty text gives HullOptions::DefaultGrid. For command lines and configs.
Result<VoxelGridSpec> VolumeFromText(const std::string& text, double voxel_m);

// What one carve cost.
struct HullStats {
  double tables_s = 0;   // the summed-area tables of every camera
  double carve_s = 0;    // the octree descent and the finest-level tests
  double extract_s = 0;  // the occupied voxels into the sorted sparse grid
  std::int64_t cells_visited = 0;
  std::int64_t footprint_tests = 0;  // cell × camera footprints looked up in the tables
  std::int64_t voxel_tests = 0;      // voxel × camera centre projections at the finest level
  std::int64_t occupied = 0;
};

class VisualHull {
 public:
  // Prepares the carver for these cameras (projection constants, lens bounds) and options.
  // Fails on invalid options, no cameras, or a camera whose intrinsics are invalid.
  static Result<VisualHull> Create(const std::vector<Camera>& cameras, const HullOptions& options);

  // The hull of one frame set: `silhouettes[i]` belongs to `cameras[i]` of Create() and must
  // have that camera's image size. Safe to call from several threads at once.
  Result<OccupancyGrid> Carve(const std::vector<const SilhouetteMask*>& silhouettes,
                              HullStats* stats = nullptr) const;

  // The reference: every voxel tested against every camera, by the same rule. Slow (for tests
  // and the benchmark's baseline).
  Result<OccupancyGrid> CarveDense(const std::vector<const SilhouetteMask*>& silhouettes,
                                   HullStats* stats = nullptr) const;

  const HullOptions& options() const { return options_; }
  int camera_count() const;

  struct CameraConstants;  // per-camera projection constants (visual_hull.cc)
  struct ScratchPool;      // per-carve buffers, reused between frame sets
  VisualHull(VisualHull&&) noexcept;
  VisualHull& operator=(VisualHull&&) noexcept;
  ~VisualHull();

 private:
  VisualHull() = default;
  Status CheckSilhouettes(const std::vector<const SilhouetteMask*>& silhouettes) const;

  HullOptions options_;
  std::vector<CameraConstants> cameras_;
  std::unique_ptr<ScratchPool> scratch_;
};

}  // namespace ensemble::reconstruct
