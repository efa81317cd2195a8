// The face's symmetry plane π (the paper's Section 3.1.4, Eq. 12–13): RANSAC over planes that
// make two 3D feature points each other's mirror image, scored by how alike the texture around
// every other feature point is to the texture around its mirror image.
//
//   random pairs (p_i, p_j) of the feature points ──plane through their midpoint, normal along
//   p_i − p_j; kept when the normal is roughly across the face, the pair a face's width apart, the
//   plane near the face centre, and the pair's own textures alike──► hypothesis π_ij
//   (and a sweep of planes about the face area's own, for faces the pairs miss)
//   ──for every other p_k: an L×L grid on the surface's tangent plane at p_k and its mirror image
//     across π_ij, each grid point coloured by its best-observing camera (the most frontal one
//     that sees it, M_f as the shape proxy for visibility); d_pk = SAD of the two grids' grey
//     values, each grid normalized to zero mean and unit spread (the cameras' colour responses
//     and the shading differ); a grid point off the face area costs a fixed value──► d_ij (Eq. 13)
//   ──the best hypotheses, refined by Nelder–Mead on the plane's three parameters──► π
//
// Mirroring each 3D grid point across π mirrors the grid left-right by construction, so the grid
// at p_k may have any orientation in its tangent plane.
//
// Convention: the normal points to the actor's left (the +y axis of FaceFrame), told from the
// face direction and world up (a standing actor's head is never upside down).
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/mesh.h"
#include "core/status.h"
#include "reconstruct/gaze/face_area.h"
#include "reconstruct/gaze/face_frame.h"
#include "reconstruct/gaze/feature_points.h"

namespace ensemble::gaze {

struct SymmetryPlaneOptions {
  // RANSAC: at most `hypotheses` scored planes (all pairs when there are fewer), drawn with
  // `seed` (the same seed and input give the same plane).
  int hypotheses = 600;
  std::uint32_t seed = 1;
  // Hypothesis constraints: the pair this far apart; the normal within `max_normal_tilt_deg` of
  // the face's plane (perpendicular to the face direction) and within `max_roll_deg` of the
  // horizontal; the plane within `max_centre_offset_m` of the face area's centre.
  double min_pair_distance_m = 0.01;
  double max_pair_distance_m = 0.16;
  double max_normal_tilt_deg = 35;
  double max_roll_deg = 40;
  double max_centre_offset_m = 0.04;
  // A pair whose own textures differ by more than this (d of the pair, as below) makes no plane.
  double max_pair_dissimilarity = 0.8;
  // Besides the pairs' planes, a sweep: normals turned about world up by up to `sweep_yaw_deg`
  // (in steps of `sweep_yaw_step_deg`) from up × the face direction, planes shifted by up to
  // max_centre_offset_m (steps of `sweep_offset_step_m`) from the face area's centre;
  // admissible ones only. Where a face is seen from one side its area leans that way (its
  // direction up to 32° off, its centre 32 mm), and 600 random pairs held no near-mirror one:
  // the plane found was 20-32° off on 5 of 11 frames of an actor while the truth plane scored far
  // better (0.87 against 1.3). A step of 0 turns the sweep off.
  double sweep_yaw_deg = 44;
  double sweep_yaw_step_deg = 2;
  double sweep_offset_step_m = 0.002;
  // The texture grids: L × L points `grid_spacing_m` apart (about one pixel at the ring's 3 m).
  int grid_size = 7;
  double grid_spacing_m = 0.0025;
  // The shape proxy for visibility and for "on the face": M_f and the mesh within this distance
  // of its centre (0: M_f alone, as the paper).
  double proxy_radius_m = 0.12;
  // Cameras seeing a point more obliquely than this are not asked for its colour.
  double max_view_obliquity_deg = 75;
  // A grid point farther than this from M_f (along its camera's ray), or seen by no camera, is
  // outside the face area and costs `outside_cost` (per grid point, normalized grey units; two
  // unrelated normalized grids differ by about 1.1 on average).
  double outside_distance_m = 0.012;
  double outside_cost = 1.2;
  // Shape symmetry, added to each d_pk: `shape_weight` × min(|r(p̆_k) − r(p_k)| /
  // `shape_scale_m`, 1), r = how far a point lies behind the mesh along its camera's ray (the
  // mesh is symmetric where the face is). 0 leaves the paper's texture-only measure, which on
  // the simulator's face photograph (its head tilted by about 3° in the picture) lands 2–3.5° off
  // the head's geometric plane; with the shape term the plane is the one both agree on.
  double shape_weight = 2.0;
  double shape_scale_m = 0.004;
  // A point whose grid dissimilarity under the final plane is below this is an inlier.
  double inlier_dissimilarity = 0.6;
  // Refinement of the `refine_candidates` best hypotheses (0: none), `refine_evaluations`
  // evaluations each, starting from a simplex of `refine_step_deg` and `refine_step_m`.
  int refine_candidates = 4;
  int refine_evaluations = 160;
  double refine_step_deg = 3;
  double refine_step_m = 0.003;
  // With a prior (the same face's plane on a recent frame; a head turns a few degrees between
  // frames): `tracked_hypotheses` pairs, the sweep turned about the prior's normal by up to
  // `tracked_sweep_yaw_deg` and shifted by up to `tracked_sweep_offset_m` from it (the same
  // steps), the prior itself a hypothesis, and `tracked_refine_candidates` refined. A third of
  // the untracked search's work; the pairs still find a plane the prior is far from.
  int tracked_hypotheses = 150;
  double tracked_sweep_yaw_deg = 12;
  double tracked_sweep_offset_m = 0.01;
  int tracked_refine_candidates = 2;

  Status Validate() const;
};

struct SymmetryPlane {
  Eigen::Vector3d normal_in_world = Eigen::Vector3d::UnitY();  // unit, to the actor's left
  Eigen::Vector3d point_in_world = Eigen::Vector3d::Zero();    // a point on the plane
  double score = 0;             // mean d_pk over the compared points (lower is more symmetric)
  double hypothesis_score = 0;  // the same for the best RANSAC hypothesis, before refinement
  int inliers = 0;              // points whose d_pk is below inlier_dissimilarity
  int points = 0;               // points compared
  int hypotheses = 0;           // hypotheses scored

  double SignedDistance(const Eigen::Vector3d& p_in_world) const {
    return normal_in_world.dot(p_in_world - point_in_world);
  }
  Eigen::Vector3d Mirror(const Eigen::Vector3d& p_in_world) const {
    return p_in_world - 2 * SignedDistance(p_in_world) * normal_in_world;
  }
};

// The symmetry plane of the face area from its feature points (TriangulateFacePoints), searched
// near `prior` when one is given and meets the hypotheses' constraints (else as without). Fewer
// than four points, or no hypothesis that meets the constraints, is an error (FailedPrecondition)
// that says so; bad options, an empty face area or a view without pixels are InvalidArgument.
Result<SymmetryPlane> EstimateSymmetryPlane(const TriangleMesh& mesh, const FaceArea& face,
                                            const std::vector<GazeView>& views,
                                            const std::vector<FacePoint3d>& points,
                                            const SymmetryPlaneOptions& options,
                                            const SymmetryPlane* prior = nullptr);

// Eq. 13 for one plane: the mean grid dissimilarity of the points against their mirror images
// (and, if asked, each point's d_pk). For diagnostics and tests; EstimateSymmetryPlane uses the
// same measure.
Result<double> SymmetryDissimilarity(const TriangleMesh& mesh, const FaceArea& face,
                                     const std::vector<GazeView>& views,
                                     const std::vector<FacePoint3d>& points,
                                     const SymmetryPlane& plane,
                                     const SymmetryPlaneOptions& options,
                                     std::vector<double>* per_point = nullptr);

// The face frame of the plane: x the face direction made orthogonal to the normal, y the normal,
// z = x × y, origin the face area's centre projected onto the plane.
FaceFrame FaceFrameFromSymmetryPlane(const SymmetryPlane& plane, const FaceArea& face);

}  // namespace ensemble::gaze
