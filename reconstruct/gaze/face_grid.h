// The face surface M_c with the symmetry prior (the paper's Section 3.1.5, Eq. 14–18): a regular
// grid on the face frame's y–z plane whose nodes each take a depth along the face frame's x axis,
// chosen by belief propagation for photo-consistency, smoothness and mirror symmetry.
//
//   input mesh M (world) ──rasterized along −x of the face frame──► per node: the input depth
//       x0(v) and normal (nodes the mesh misses, or sees too edge-on, are left out; with the
//       prior a node and its mirror are kept or left out together)
//   x0 symmetrized across y = 0 (with the prior) and smoothed ──► the reference depth r(v)
//   labels i = −K … K: node v at face-frame x = r(v) + α·i (Eq. 15, relative to r)
//   visibility per node from M ("state-based", M the shape proxy): front-facing views whose
//       z-buffer of M shows the node's input point
//   ρ(v, i): ZNCC of a small patch on the input's tangent plane, moved to the label's depth,
//       between every pair of views that see v: (1 − mean ZNCC) / 2
//   unary(v, i) = ρ(v, i) + ρ(v̆, i) with the prior (Eq. 17), 2 ρ(v, i) without
//   4-neighbours: κ·α·min(|i_u − i_v|, T) (Eq. 18; truncated linear)
//   mirror pairs (v, v̆): Potts edges (the symmetry prior, Eq. 14)
//   ──MinimizeByBeliefPropagation──► depths ──two triangles per cell──► M_c (world)
//
// Why labels are offsets from r(v) rather than absolute depths: the BP solver's edge costs are
// functions of the label difference, so a label step must mean the same depth change at both
// ends of an edge; with absolute depths, Eq. 18 would charge the face's own relief (the cheeks
// slope by several millimetres per node) and flatten it. Offsets from a smooth reference charge
// only the departure from the reference's shape, and mirror nodes share r (it is symmetrized),
// so equal labels still mean equal depths, as Eq. 14 wants.
//
// Grid conventions: column c has face-frame y = (c − (cols − 1)/2)·spacing (symmetric about
// y = 0, so column c mirrors column cols − 1 − c); row j has z = centre_z + (j − (rows − 1)/2)·
// spacing (rows grow upwards). Node index = j·cols + c.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/camera_model.h"
#include "core/mesh.h"
#include "core/status.h"
#include "reconstruct/gaze/belief_propagation.h"
#include "reconstruct/gaze/face_area.h"
#include "reconstruct/gaze/face_frame.h"

namespace ensemble::gaze {

struct FaceGridOptions {
  // The grid: node spacing (a UXGA ring camera at 3 m sees about 2.9 mm per pixel, so 2.5 mm is
  // already at the views' resolution) over a window of the face frame's y–z plane, centred on
  // y = 0 (the symmetry plane) and z = centre_z_m. The defaults match frontal_image's window.
  double spacing_m = 0.0025;
  double width_m = 0.14;
  double height_m = 0.16;
  double centre_z_m = 0;
  // Only the input surface with face-frame x in [−slab_behind_m, +slab_front_m] is the face
  // (as in FrontalImageOptions): a hand in front of it is not.
  double slab_front_m = 0.08;
  double slab_behind_m = 0.12;
  // A node whose input surface turns away from the face's x axis by more than this is left out:
  // there the depth along x is ill-conditioned (the head's sides).
  double max_surface_tilt_deg = 70;

  // The labels: depth offsets α·i, i = −half_labels … half_labels, from the reference depth.
  double depth_step_m = 0.001;  // α
  int half_labels = 10;         // K; the search range is ±K·α
  // The reference depth is the input depth smoothed by this many 3 × 3 box passes over the grid
  // (high-frequency noise of the input is not worth keeping where the images say nothing).
  int reference_smoothing_passes = 3;

  // Photo-consistency: a (2h + 1)² patch, `patch_spacing_m` apart, on the input's tangent plane.
  int patch_half_size = 3;
  double patch_spacing_m = 0.0015;
  // Views seeing a node within this angle of its input normal take part.
  double max_view_obliquity_deg = 65;
  // A node is visible to a view when its input point lies at most this far behind the view's
  // z-buffer of the input mesh.
  double visibility_tolerance_m = 0.006;
  // A view's patch whose grey values vary less than this (standard deviation, 0–255) carries no
  // texture to match and is left out of the node's ZNCC.
  double min_patch_stddev = 2;

  // Smoothness (Eq. 18): κ (cost per metre of depth difference between 4-neighbours; a perfect
  // match costs 0 and no match about 1 per view pair) and the truncation in label steps.
  double smoothness_per_m = 40;
  int smoothness_truncation_labels = 4;
  // The symmetry prior: Potts edges between mirror nodes with this weight, and each node's
  // unary adds its mirror's photo-consistency (Eq. 17). false: the ablation without the prior
  // (the reference depth is then the input's own, unsymmetrized).
  bool symmetry_prior = true;
  double symmetry_weight = 1.0;

  BeliefPropagationOptions belief_propagation = {60, 0.5F, 1e-4};
  int threads = 0;  // 0: one per core

  // What is wrong and how to fix it; Ok when every option is in range.
  Status Validate() const;
};

struct FaceGridStats {
  int cols = 0;
  int rows = 0;
  int valid_nodes = 0;        // nodes on the face (the MRF's nodes)
  int photo_nodes = 0;        // valid nodes that at least two textured views see
  int mirror_edges = 0;       // symmetry-prior edges
  double mean_views = 0;      // views per valid node
  double initial_energy = 0;  // BP energy of the labels of least unary cost
  double energy = 0;          // BP energy of the result
  int iterations = 0;         // BP sweeps
  bool converged = false;
  double seconds_data = 0;  // visibility and photo-consistency
  double seconds_bp = 0;    // belief propagation
  double seconds_total = 0;

  // "3584 nodes (2961 on the face, 2480 photo), 1480 mirror edges, energy 812 (from 1320) after
  // 60 sweeps; 0.41 s data + 0.22 s BP".
  std::string Summary() const;
};

struct FaceGridSurface {
  FaceFrame face;
  int cols = 0;
  int rows = 0;
  double spacing_m = 0;
  double centre_z_m = 0;
  // Per node (index j·cols + c), face-frame x in metres; NaN where not valid.
  std::vector<float> depth_m;        // the result
  std::vector<float> input_depth_m;  // x0(v): where the input mesh is
  std::vector<float> reference_m;    // r(v): what label 0 means
  std::vector<std::uint8_t> valid;   // 1 where the node is on the face
  std::vector<std::int16_t> label;   // i ∈ [−K, K]; 0 where not valid
  TriangleMesh mesh;                 // M_c in the world frame, counter-clockwise from outside
  FaceGridStats stats;

  int Index(int col, int row) const { return row * cols + col; }
  int MirrorCol(int col) const { return cols - 1 - col; }
  double YOfCol(int col) const { return (col - (cols - 1) / 2.0) * spacing_m; }
  double ZOfRow(int row) const { return centre_z_m + (row - (rows - 1) / 2.0) * spacing_m; }
  // The node's point in the face frame at face-frame depth x_m.
  Eigen::Vector3d PointInFace(int col, int row, double x_m) const {
    return {x_m, YOfCol(col), ZOfRow(row)};
  }
};

// Reconstructs M_c for the face in `face` (its frame, from FaceFrameFromSymmetryPlane) from the
// input mesh `mesh` (world frame, counter-clockwise outward faces: the whole frame's mesh, which
// also decides visibility) and the calibrated `views` (CV_8UC3 RGB or CV_8UC1 grey).
// Errors: invalid options, an empty or malformed mesh, no views, a view without pixels
// (InvalidArgument); no input surface in the window (NotFound: the face frame or the window is
// wrong); fewer than 10 % of the face's nodes seen by two views (FailedPrecondition: the views do
// not see the face, so no surface is made up).
Result<FaceGridSurface> ReconstructFaceSurface(const TriangleMesh& mesh, const FaceFrame& face,
                                               const std::vector<GazeView>& views,
                                               const FaceGridOptions& options = {});

// A z-buffer of `mesh` in `camera` over the pixel rectangle [x0, x1) × [y0, y1): camera-frame z
// (m) of the nearest surface at each pixel centre, +inf where there is none; row-major, (x1 − x0)
// wide. For visibility tests (here and in tests that render a surface into a camera).
std::vector<float> MeshZBuffer(const TriangleMesh& mesh, const Camera& camera, int x0, int y0,
                               int x1, int y1);

}  // namespace ensemble::gaze
