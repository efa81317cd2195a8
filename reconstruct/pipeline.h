// One frame set through the whole reconstruction: silhouettes → visual hull → mesh → colours,
// and a recorded take through it frame by frame (`ensemble reconstruct`).
//
//   frames of one trigger ──BackgroundModel::Extract──► SilhouetteMask per camera
//        ──VisualHull::Carve──► OccupancyGrid D(x, y, z, s) ──MeshFromOccupancy──► TriangleMesh
//        ──ColorVertices (calibration's colour model when given)──► coloured mesh
//
// A take's results (`ReconstructTake`, OUT defaults to TAKE/results):
//   OUT/meshes/FFFFF.ply       binary PLY, per-vertex colour
//   OUT/meshes/FFFFF.glb       binary glTF 2.0 (Draco-compressed with `draco`)
//   OUT/occupancy/FFFFF.occ    the hull (core/occupancy.h): what the editor builds AHVs from
//   OUT/silhouettes/camN/FFFFF.png   with `write_silhouettes`
//   OUT/background/camN.bgm    with `write_backgrounds`: the models learned for the take
//   OUT/reconstruction.json    options, per-frame figures (voxels, faces, milliseconds per stage),
//                              failures
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "calib/color.h"
#include "core/calibration_io.h"
#include "core/frame.h"
#include "core/mesh.h"
#include "core/occupancy.h"
#include "core/status.h"
#include "reconstruct/dispatch.h"
#include "reconstruct/mesh.h"
#include "reconstruct/silhouette.h"
#include "reconstruct/texture.h"
#include "reconstruct/visual_hull.h"

namespace ensemble::reconstruct {

struct ReconstructOptions {
  SilhouetteOptions silhouettes;
  HullOptions hull;
  MeshOptions mesh;
  VertexColorOptions color;
  bool color_vertices = true;
  // The hull carves with every silhouette grown by this many pixels, so that voxel centres
  // within a pixel of a silhouette's edge stay in. 0 by default: on the simulated studio at
  // 1 cm a pixel of margin keeps 96 % of the true voxels instead of 95 % but adds a layer
  // (hull IoU 0.83 instead of 0.90).
  int silhouette_margin_px = 0;

  Status Validate() const;
};

struct FrameSetResult {
  TriggerIndex trigger_index;
  std::vector<SilhouetteMask> silhouettes;  // per camera, in the calibration's order
  OccupancyGrid occupancy;
  TriangleMesh mesh;
  HullStats hull;
  MeshStats meshing;
  VertexColorStats coloring;
  double silhouettes_s = 0;
  double hull_s = 0;
  double mesh_s = 0;
  double color_s = 0;
  double total_s = 0;
};

// Reconstructs frame sets of one studio. Thread-safe: frame sets may be reconstructed in
// parallel on one reconstructor.
class FrameSetReconstructor {
 public:
  // `backgrounds[i]` is the background of `calibration.cameras[i]` (none at all: the
  // reconstructor only takes silhouettes, ReconstructSilhouettes); `colors`, when given, the
  // calibration's colour model (calib/color.h). Fails on invalid options, a background of
  // another size than its camera's image, or a camera count the hull cannot carve with.
  static Result<FrameSetReconstructor> Create(StudioCalibration calibration,
                                              std::vector<BackgroundModel> backgrounds,
                                              const ReconstructOptions& options,
                                              std::optional<calib::StudioColorCorrection> colors);

  // One frame per calibrated camera (any order, matched by camera id; extra cameras are
  // ignored). Fails, saying which, when a camera's frame is missing or of another size than its
  // calibration; when every silhouette is empty (nothing in front of the background); or when
  // the silhouettes share no voxel of the volume (the calibration does not match the take, or
  // the volume misses the actors).
  Result<FrameSetResult> Reconstruct(const std::vector<Frame>& frames) const;

  // From silhouettes already extracted (or true ones), `silhouettes[i]` of camera i; colours
  // from `rgb8_images` when given (one per camera), else the mesh stays uncoloured.
  Result<FrameSetResult> ReconstructSilhouettes(std::vector<SilhouetteMask> silhouettes,
                                                const std::vector<const Image*>& rgb8_images,
                                                TriggerIndex trigger_index) const;

  const StudioCalibration& calibration() const { return calibration_; }
  const ReconstructOptions& options() const { return options_; }

 private:
  FrameSetReconstructor() = default;
  StudioCalibration calibration_;
  std::vector<BackgroundModel> backgrounds_;
  ReconstructOptions options_;
  std::optional<calib::StudioColorCorrection> colors_;
  std::shared_ptr<const VisualHull> hull_;
  std::vector<const Camera*> camera_pointers_;
};

// Background models for every camera of `calibration` from a take of the empty studio: its
// first `frames` frames (fewer if it has fewer). Fails naming the camera the take lacks.
Result<std::vector<BackgroundModel>> LearnBackgrounds(const std::string& empty_take_dir,
                                                      const StudioCalibration& calibration,
                                                      const SilhouetteOptions& options,
                                                      int frames = 10);

// The live worker's job (reconstruct/dispatch.h): a frame set in; its coloured mesh out as
// binary glTF (kind "mesh/glb"), with the frame set's figures as stats.
JobFunction MakeReconstructionJobFunction(
    std::shared_ptr<const FrameSetReconstructor> reconstructor);

struct TakeReconstructOptions {
  ReconstructOptions reconstruct;
  std::string calibration_path;  // empty: the take's calibration.yaml
  std::string background_take;   // an empty-studio take; empty: take.json's extra.background_take
  int background_frames = 10;
  std::string color_path;  // calib color's YAML; empty: no colour correction
  std::int64_t first_frame = 0;
  std::int64_t last_frame = -1;  // inclusive; -1: the take's last
  int frame_step = 1;
  int workers = 0;  // frame sets reconstructed at once; 0: one per core
  bool write_ply = true;
  bool write_glb = true;
  bool draco = false;
  bool write_occupancy = true;
  bool write_silhouettes = false;
  bool write_backgrounds = false;  // the models: about 29 MB per UXGA camera

  Status Validate() const;
};

struct TakeReconstructSummary {
  std::string out_dir;
  std::int64_t frames_done = 0;
  std::vector<std::string> failures;  // one line per frame set that failed, with the reason
  double seconds = 0;
  double median_frame_s = 0;      // one frame set's reconstruction (without file writing)
  double median_hull_mesh_s = 0;  // the hull and the mesh of it
};

// Reconstructs the frame sets of a recorded take into `out_dir` (empty: TAKE/results). Frame
// sets that fail are listed and the others go on; the call fails only when nothing can run
// (no calibration, no background, a calibration that does not match the take's cameras).
// `progress(done, total)` is called after each frame set.
Result<TakeReconstructSummary> ReconstructTake(
    const std::string& take_dir, const std::string& out_dir, const TakeReconstructOptions& options,
    const std::function<void(std::int64_t, std::int64_t)>& progress);

}  // namespace ensemble::reconstruct
