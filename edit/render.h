// A small z-buffered software rasterizer for the report's frames of the combined scene: flat
// shaded triangle meshes over a floor grid, seen through a pinhole camera.
//
// The camera looks from `eye_in_world` at `target_in_world` with `up_in_world` pointing up in
// the image; square pixels, principal point at the image centre, pixel centres at integer
// coordinates (DESIGN.md §3). Triangles are clipped at a near plane 1 mm in front of the eye,
// drawn from both sides, shaded by Lambert (a light from behind the camera, above it) plus an
// ambient term, in their mesh's one colour (vertex colours are not used). The floor z = 0 is a
// grey tile with lines every metre, spanning the meshes' extent on the floor and 2 m more; it
// takes part in the depth test. Elsewhere the background is dark grey.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "core/mesh.h"
#include "core/status.h"

namespace ensemble::edit {

struct RenderView {
  Eigen::Vector3d eye_in_world{0, -5, 2};
  Eigen::Vector3d target_in_world{0, 0, 1};
  Eigen::Vector3d up_in_world{0, 0, 1};
  double vertical_fov_deg = 40;
  int width_px = 640;
  int height_px = 480;

  // Finite, eye apart from target, up not along the line of sight, fov in (0, 180), size in
  // [1, 16384].
  Status Validate() const;
};

struct ColoredMesh {
  const TriangleMesh* mesh = nullptr;  // not owned; must outlive the call
  cv::Vec3b bgr{200, 200, 200};
};

// The colours the renderer uses where no mesh is.
inline const cv::Vec3b kRenderBackgroundBgr{40, 40, 40};
inline const cv::Vec3b kRenderFloorBgr{62, 62, 62};
inline const cv::Vec3b kRenderGridBgr{125, 125, 125};

// A CV_8UC3 image of `view.height_px` × `view.width_px`. The view must be valid (checked).
// Faces with an out-of-range index or a non-finite vertex are skipped.
cv::Mat RenderMeshes(const std::vector<ColoredMesh>& meshes, const RenderView& view);

// A three-quarter view of `scene_in_world` (e.g. both actors' meshes' bounds): from
// `azimuth_deg` (from +x, counter-clockwise seen from above) and `elevation_deg` above the
// horizontal, at the distance where the box's bounding sphere fits the field of view. An empty
// box frames 2 m around (0, 0, 1).
RenderView ViewOf(const Eigen::AlignedBox3d& scene_in_world, int width_px = 640,
                  int height_px = 480, double azimuth_deg = -60, double elevation_deg = 25);

// The bounds of the meshes' vertices (empty when there are none).
Eigen::AlignedBox3d BoundsOf(const std::vector<ColoredMesh>& meshes);

// Writes an image as PNG (the report's frames). Names the path when it fails.
Status WritePng(const cv::Mat& image, const std::string& path);

}  // namespace ensemble::edit
