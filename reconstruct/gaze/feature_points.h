// 3D feature points on the face area (the paper's Section 3.1.3): sparse but reliable 2D-to-2D
// correspondences between neighbouring views, triangulated.
//
//   views that see the face frontally enough ──pairs with a small baseline angle──► (A, B)
//   corners (Shi–Tomasi) inside M_f's projection in A
//     ──along A's ray, depths within the mesh ± a margin (the epipolar curve in B, lens
//     included)──►
//       ZNCC of A's patch against B's patch warped by the mesh's tangent plane (Furukawa's
//       wide-baseline matching: the plane at each depth maps A's pixels into B)
//     ──bi-directional uniqueness: the best peak clearly beats the second, and the same search
//       from B's match returns to A's corner──► a 2D sub-pixel refinement in B
//     ──midpoint of the two rays──► FacePoint3d (kept when near the mesh and consistent)
//
// Triangulation uses the rays of the calibrated (distorted) cameras, never raw P matrices.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera_model.h"
#include "core/mesh.h"
#include "core/status.h"
#include "reconstruct/gaze/face_area.h"

namespace ensemble::gaze {

struct FacePointOptions {
  // A view takes part when the face area's direction points within this angle of the camera.
  double max_view_obliquity_deg = 60;
  // Views are paired when the angle between them, seen from the face centre, lies in this range
  // (the ring's neighbours are 22.5°–35° apart).
  double min_pair_angle_deg = 8;
  double max_pair_angle_deg = 50;
  // Corners (Shi–Tomasi) in the reference view, inside M_f's projection.
  int max_corners_per_view = 300;
  double corner_quality = 0.005;
  double corner_min_distance_px = 2.5;
  int corner_block_size = 3;
  // The matching window: (2 h + 1)² pixels of the reference view.
  int patch_half_size_px = 4;
  // A window whose grey values vary less than this (standard deviation, 0–255) is not matched.
  double min_patch_stddev = 3;
  // Depths searched along the reference ray: the mesh's depth ± this margin, at steps that move
  // the match in the other view by `search_step_px`.
  double depth_margin_m = 0.03;
  double search_step_px = 0.5;
  // Acceptance: the best ZNCC at least `min_zncc`; the second-best peak farther than
  // `uniqueness_exclusion_px` from it at most `max_second_ratio` × best; the reverse search
  // lands within `max_back_error_px` of the corner; the rays miss each other by at most
  // `max_reprojection_error_px` (mean over both views); the point within `max_mesh_distance_m`
  // of the mesh (along the ray).
  double min_zncc = 0.8;
  double max_second_ratio = 0.9;
  double uniqueness_exclusion_px = 2;
  double max_back_error_px = 1.5;
  double max_reprojection_error_px = 1.0;
  double max_mesh_distance_m = 0.02;
  // Points from different pairs closer than this are one point (the best-scoring one is kept).
  double merge_distance_m = 0.002;

  Status Validate() const;
};

// One triangulated feature point.
struct FacePoint3d {
  Eigen::Vector3d position_in_world = Eigen::Vector3d::Zero();
  int view_a = 0;  // the reference view (index into the views), where the corner was found
  int view_b = 0;  // the matched view
  Eigen::Vector2d pixel_a = Eigen::Vector2d::Zero();
  Eigen::Vector2d pixel_b = Eigen::Vector2d::Zero();
  double zncc = 0;                   // of the plane-warped windows at the match
  double reprojection_error_px = 0;  // mean over both views
};

// Points of M_f seen by at least two of `views` (sorted by decreasing ZNCC). A face seen by
// fewer than two suitable views gives no points (an empty result, not an error); a face area
// without vertices, a mesh that does not hold them, or a view without pixels is an error.
Result<std::vector<FacePoint3d>> TriangulateFacePoints(const TriangleMesh& mesh,
                                                       const FaceArea& face,
                                                       const std::vector<GazeView>& views,
                                                       const FacePointOptions& options);

// The face area's triangles (those whose three vertices are in M_f) as a surface to cast rays at
// and to measure distances to; shared by the gaze steps that need M_f as a shape proxy.
class FaceSurface {
 public:
  FaceSurface(const TriangleMesh& mesh, const FaceArea& face);

  // The first hit of the ray (distance along the unit direction) and the surface's interpolated
  // normal there; nullopt when the ray misses the face area.
  struct Hit {
    double t = 0;
    Eigen::Vector3d normal_in_world = Eigen::Vector3d::UnitX();
  };
  std::optional<Hit> Intersect(const Ray3d& ray) const;

  // Intersect's t for every pixel centre of `roi` in `camera`'s image at once (CV_32F, NaN where
  // the ray misses): the triangles z-buffered, which costs pixels + triangles where a ray per
  // pixel costs pixels × triangles (4 s a face on a reconstructed hull's thousands of triangles).
  cv::Mat DistanceImage(const Camera& camera, const cv::Rect& roi) const;

  // The distance from `p_in_world` to the nearest triangle, and that triangle's normal.
  double Distance(const Eigen::Vector3d& p_in_world, Eigen::Vector3d* normal = nullptr) const;

  bool empty() const { return triangles_.empty(); }
  std::size_t size() const { return triangles_.size(); }

 private:
  struct Triangle {
    Eigen::Vector3d a, b, c;
    Eigen::Vector3d na, nb, nc;  // vertex normals
    Eigen::Vector3d normal;      // face normal
  };
  std::vector<Triangle> triangles_;
  Eigen::Vector3d box_min_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d box_max_ = Eigen::Vector3d::Zero();
};

// A view's image as grey floats (0–255) with bilinear sampling at pixel-centred coordinates.
class GreySampler {
 public:
  GreySampler() = default;
  explicit GreySampler(const cv::Mat& image);  // CV_8UC3 RGB or CV_8UC1
  // Only the pixels of `roi` (clipped to the image), for steps that look at one face of a UXGA
  // view: converting the whole image per face and step cost more than the step's own work.
  GreySampler(const cv::Mat& image, const cv::Rect& roi);
  // Bilinear, in the full image's pixels; NaN outside the image (or the ROI).
  float At(double x, double y) const;
  const cv::Mat& grey() const { return grey_; }  // the ROI's pixels
  cv::Point offset() const { return offset_; }   // the ROI's top left in the image

 private:
  cv::Mat grey_;  // CV_32F
  cv::Point offset_{0, 0};
};

// The bounding box of `vertices` of `mesh` in `camera`'s image, `margin_px` wider on each side,
// clipped to an image of `size`; empty when none projects.
cv::Rect ProjectedBox(const Camera& camera, const TriangleMesh& mesh,
                      const std::vector<std::uint32_t>& vertices, int margin_px, cv::Size size);

}  // namespace ensemble::gaze
