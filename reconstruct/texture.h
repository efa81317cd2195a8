// Colouring a mesh: per-vertex colour blended from the cameras that see each vertex.
//
// For each camera:
//   1. visibility: the mesh is rasterized into a depth buffer (camera-frame z, metres) at
//      1/`depth_downsample` of the image's resolution, through the camera's full lens model
//      (vertices are projected exactly; the tiny triangles of a voxel mesh are filled as straight
//      edged in the image). Back faces are culled: the mesh is closed, so the nearest surface
//      along a line of sight always faces the camera. A vertex is seen when it projects into the
//      image, the mesh covers its depth sample, and no depth sample of the 2 × 2 round its
//      projection lies more than `depth_tolerance_m` in front of it (plus what the surface's own
//      slope explains: sample size × tan of the view angle). An occluder whose edge passes close
//      by therefore hides the vertex, and its colour does not bleed onto what it hides;
//   2. silhouettes: a view in which the vertex lies within `silhouette_margin_m` of a silhouette
//      of the mesh (a depth jump of more than `silhouette_gap_m`, or the mesh's outline) may show
//      what lies behind in its pixels (the image's true outline differs from the mesh's by the
//      mesh's error). Such views are used only for vertices that no camera sees clearly;
//   3. weight: (n · v)^`weight_power`, n the vertex normal and v the unit direction to the
//      camera, for cameras with n · v ≥ `min_view_cos` (grazing views are blurred and bleed);
//   4. colour: the RGB8 image sampled bilinearly at the vertex's exact projection.
// The colours of the cameras that see a vertex are blended by weight. With a colour correction
// (calib/color.h) each sample is first corrected to the reference camera, by the same formula
// as calib::ApplyColorCorrection (the correction runs on the samples a mesh needs, not on every
// pixel), and blended in the reference camera's linear response. Vertices no camera sees get
// `unseen_color` and are counted.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "calib/color.h"
#include "core/camera_model.h"
#include "core/image.h"
#include "core/mesh.h"
#include "core/status.h"

namespace ensemble::reconstruct {

struct VertexColorOptions {
  // Depth buffers at 1/n of each image's width and height (1: full resolution). 1..8.
  int depth_downsample = 2;
  // How far behind the mesh's nearest surface (along the line of sight) a vertex may lie and
  // still count as seen: the mesh's own surface within a depth sample, and smoothing. Metres.
  double depth_tolerance_m = 0.01;
  // Silhouettes of the mesh in a view: where the depth jumps by more than `silhouette_gap_m`
  // (or to no mesh). A view in which a vertex projects within `silhouette_margin_m` (at the
  // depth of the mesh's nearest vertex) of one may show, in its pixels, what lies behind (the
  // image's true silhouette differs from the mesh's by the mesh's own error): such views are
  // used only for vertices no camera sees clearly. Metres.
  double silhouette_gap_m = 0.04;
  double silhouette_margin_m = 0.005;
  // Cameras that see the surface more obliquely than this (cosine between the vertex normal and
  // the direction to the camera) are not used. [0, 1).
  double min_view_cos = 0.2;
  // Weight of a camera: cos^weight_power. > 0.
  double weight_power = 2.0;
  std::array<std::uint8_t, 3> unseen_color = {128, 128, 128};
  // Cameras processed in parallel; 0: one per core.
  int threads = 1;

  Status Validate() const;
};

// How the cameras saw a vertex.
enum class VertexSight : std::uint8_t {
  kUnseen,          // no camera: `unseen_color`
  kSilhouetteOnly,  // only along silhouettes: blended from those views (may bleed)
  kClear,           // at least one clear view: blended from the clear views
};

struct VertexColorStats {
  std::int64_t vertices = 0;
  std::int64_t unseen_vertices = 0;           // no camera saw them: `unseen_color`
  std::int64_t silhouette_only_vertices = 0;  // seen only along silhouettes
  std::vector<VertexSight> sight;             // per vertex
  double mean_cameras_per_seen_vertex = 0;
  std::vector<std::int64_t> vertices_per_camera;  // vertices each camera contributed to
  double depth_s = 0;   // rasterizing the depth buffers (summed over cameras)
  double sample_s = 0;  // visibility tests and colour samples (summed over cameras)
  double total_s = 0;   // wall time
};

// Sets `mesh->vertex_colors` from `rgb8_images[i]`, taken by `cameras[i]` (RGB8, the camera's
// image size: calib ToRgb8 of the Bayer frames). With `corrections`, each camera's samples are
// corrected to the reference camera (a camera without an entry is taken as already matching it).
// The mesh must be closed with faces counter-clockwise from outside (MeshFromOccupancy's).
// Fails on invalid options, mismatched cameras and images, an image that is not RGB8 or not its
// camera's size, or invalid intrinsics.
Result<VertexColorStats> ColorVertices(const std::vector<const Camera*>& cameras,
                                       const std::vector<const Image*>& rgb8_images,
                                       const calib::StudioColorCorrection* corrections,
                                       const VertexColorOptions& options, TriangleMesh* mesh);

// A depth buffer: camera-frame z (metres) of the nearest front-facing surface at each sample,
// +infinity where there is none. Sample (x, y) sits at image pixel
// ((x + 0.5) · downsample − 0.5, (y + 0.5) · downsample − 0.5).
struct DepthMap {
  int width = 0;
  int height = 0;
  int downsample = 1;
  std::vector<float> depth_m;

  float at(int x, int y) const { return depth_m[static_cast<std::size_t>(y) * width + x]; }
};

// Rasterizes the front faces of `mesh` seen by `camera`. Fails on invalid intrinsics or a
// downsample outside 1..8.
Result<DepthMap> RenderDepth(const TriangleMesh& mesh, const Camera& camera, int downsample);

}  // namespace ensemble::reconstruct
