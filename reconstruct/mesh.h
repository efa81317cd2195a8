// Meshing the visual hull: a closed, manifold triangle mesh from a sparse occupancy grid, and the
// measures that check one (topology, volume, Chamfer distance).
//
// Method: constrained elastic surface nets (Gibson 1998) with manifold vertex splitting.
//   1. The voxel surface (cuberille): every face between an occupied voxel and an empty one is a
//      quad whose corners are voxel corners (lattice points). Voxels outside the grid are empty.
//   2. Manifold by construction. Where two occupied voxels share only an edge (the four voxels
//      round a lattice edge alternate occupied / empty) four quads meet at that edge; they are
//      paired by `MeshOptions::diagonal_contact`, and each pair gets its own vertex at the edge's
//      midpoint (those quads become polygons fanned round a vertex at their centre). At a lattice
//      point, the quads that touch it form one or more cycles (linked through the paired edges);
//      each cycle gets its own vertex, so voxels that share only a corner get separate vertices.
//      Every edge then lies in exactly two faces of opposite orientation and every vertex's faces
//      form one fan: the mesh is a closed, oriented 2-manifold, one component per connected
//      piece of the occupancy (two actors give two or more closed components).
//   3. Smoothing (constrained elastic surface nets): each vertex starts at the mean of the centres
//      of its cycle's faces (naive surface nets), then `smoothing_iterations` rounds of Taubin's
//      λ|μ smoothing (a shrinking Laplacian step, then an inflating one, so the surface does not
//      shrink) move it towards its neighbours, every step clamped to the box of half-width
//      `max_offset_voxels` round its place on the voxel surface. With the default half a voxel
//      that box is the surface cell between the centres of the occupied and empty voxels round
//      the vertex: the true surface passes through it, and no vertex strays farther than half a
//      voxel (per axis) from the voxel surface. Pieces a voxel thin shrink towards their voxel
//      centres (an isolated voxel becomes a small cube).
//   4. Each quad is split along its shorter diagonal.
// The work is proportional to the surface, not the grid: the occupancy is swept slice by slice
// (two slices of bit rows at a time), visiting only lattice points on the voxel surface. Threads
// sweep parts of the slices, numbering their vertices on their own, and the parts are joined
// where they meet: the mesh is the same, bit for bit, for any number of threads.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/mesh.h"
#include "core/occupancy.h"
#include "core/status.h"

namespace ensemble::reconstruct {

// How the surface treats two occupied voxels that share an edge but neither face (the four
// voxels round the edge alternate occupied / empty). Voxels sharing only a corner are always
// kept apart (each gets its own vertex there).
enum class DiagonalContact {
  kJoin,      // one surface wraps both: thin diagonal structures (a sword, a finger) stay whole
  kSeparate,  // the surfaces pinch apart at the edge: only face-connected voxels form one piece
};

struct MeshOptions {
  // Rounds of λ|μ smoothing (two sweeps over the vertices each) after the surface-nets start;
  // 0 leaves the voxel surface itself (whose volume is exactly the voxels'). 0..1000.
  int smoothing_iterations = 2;
  // How far (per axis, in voxels) a vertex may move from its place on the voxel surface: 0.5 keeps
  // every vertex inside the surface cell between occupied and empty voxel centres. (0, 1].
  double max_offset_voxels = 0.5;
  DiagonalContact diagonal_contact = DiagonalContact::kJoin;
  // Copy the occupancy's part labels (when it has them) onto the faces: each face takes the
  // label of the occupied voxel it bounds.
  bool face_labels = true;
  // Threads for the sweep, the smoothing and the triangles (0: one per core); the mesh is the
  // same for any number.
  int threads = 0;

  Status Validate() const;
};

// What one meshing did.
struct MeshStats {
  std::int64_t occupied_voxels = 0;
  std::int64_t boundary_quads = 0;  // voxel faces between occupied and empty voxels
  std::int64_t split_vertices = 0;  // extra vertices at lattice points with several cycles
  std::int64_t diagonal_edges = 0;  // lattice edges where four quads meet
  std::int64_t vertices = 0;
  std::int64_t triangles = 0;
  int sweep_parts = 0;   // parts of the slices swept on their own threads
  double extract_s = 0;  // the sweep: surface quads, vertices and their neighbours
  double smooth_s = 0;
  double total_s = 0;
};

// The closed, manifold mesh of the occupied voxels, vertices in world metres, faces
// counter-clockwise seen from outside. An empty occupancy gives an empty mesh. Fails when the
// grid spec is invalid or the occupancy is not sorted and unique (call OccupancyGrid::Normalize)
// or holds indices outside the grid.
Result<TriangleMesh> MeshFromOccupancy(const OccupancyGrid& occupancy, const MeshOptions& options,
                                       MeshStats* stats = nullptr);

// ---- Checking a mesh ------------------------------------------------------------------------

struct MeshTopology {
  std::int64_t vertices = 0;  // referenced by at least one face
  std::int64_t unreferenced_vertices = 0;
  std::int64_t edges = 0;  // distinct undirected edges
  std::int64_t faces = 0;
  std::int64_t degenerate_faces = 0;       // a vertex index repeated within a face
  std::int64_t boundary_edges = 0;         // in exactly one face
  std::int64_t non_manifold_edges = 0;     // in three or more faces
  std::int64_t misoriented_edges = 0;      // in two faces that traverse it the same way
  std::int64_t non_manifold_vertices = 0;  // faces round the vertex form more than one fan
  int components = 0;                      // connected through shared vertices
  std::int64_t euler_characteristic = 0;   // V − E + F over referenced vertices
  double volume_m3 = 0;                    // signed, by the divergence theorem
  // Components enclosing a negative volume: the walls of empty pockets inside another
  // component, or components turned inside out.
  int negative_volume_components = 0;

  // Every edge in exactly two faces, traversed once each way (a closed, consistently oriented
  // surface).
  bool watertight() const {
    return faces > 0 && boundary_edges == 0 && non_manifold_edges == 0 && misoriented_edges == 0;
  }
  // No edge in more than two faces, no vertex where two fans meet, no degenerate face.
  bool manifold() const {
    return non_manifold_edges == 0 && non_manifold_vertices == 0 && degenerate_faces == 0;
  }
  // Watertight, manifold and facing outwards as a whole (a positive enclosed volume).
  bool closed_outward_manifold() const { return watertight() && manifold() && volume_m3 > 0; }
  // The total genus of a closed orientable surface: (2 × components − χ) / 2.
  std::int64_t genus() const { return (2 * std::int64_t{components} - euler_characteristic) / 2; }
};

// The topology of a mesh, in O(F log F).
MeshTopology CheckMeshTopology(const TriangleMesh& mesh);

// The signed volume enclosed (m³): positive for a closed mesh whose faces are counter-clockwise
// seen from outside.
double MeshVolume(const TriangleMesh& mesh);

// The total area of the faces (m²).
double MeshArea(const TriangleMesh& mesh);

// Unit vertex normals: the area-weighted mean of the normals of the faces round each vertex
// (zero for a vertex in no face of positive area).
std::vector<Eigen::Vector3f> VertexNormals(const TriangleMesh& mesh);

// ---- Comparing two meshes -------------------------------------------------------------------

struct ChamferOptions {
  // Points sampled uniformly by area on each mesh.
  int samples_per_mesh = 200000;
  std::uint64_t seed = 1;
  int threads = 1;  // nearest-point queries in parallel; 0: one per core

  Status Validate() const;
};

// Distances (metres) from the samples on one mesh to the nearest point of the other's surface.
struct SurfaceDistances {
  double mean_m = 0;
  double rms_m = 0;
  double p95_m = 0;
  double max_m = 0;
};

struct ChamferReport {
  SurfaceDistances a_to_b;
  SurfaceDistances b_to_a;
  // Both sample sets together: mean is the symmetric Chamfer distance (the mean of the two
  // directions), max the Hausdorff distance.
  SurfaceDistances symmetric;
};

// The symmetric point-to-surface distance between two meshes: samples on each, exact nearest
// points on the other's triangles (found through a uniform grid). Fails when either mesh has no
// face of positive area.
Result<ChamferReport> ChamferDistance(const TriangleMesh& a, const TriangleMesh& b,
                                      const ChamferOptions& options = ChamferOptions());

// Nearest-point queries against one mesh's triangles, through a uniform grid of buckets.
class TriangleLocator {
 public:
  // Fails when the mesh is invalid or has no face.
  static Result<TriangleLocator> Create(const TriangleMesh& mesh);

  // The distance from `p_in_world` to the nearest point of the surface (exact), and that point.
  double Distance(const Eigen::Vector3f& p_in_world, Eigen::Vector3f* nearest = nullptr) const;

 private:
  TriangleLocator() = default;
  std::vector<Eigen::Vector3f> corners_;  // three per triangle
  Eigen::Vector3f origin_ = Eigen::Vector3f::Zero();
  float cell_m_ = 1;
  int dims_[3] = {1, 1, 1};
  std::vector<std::uint32_t> cell_start_;  // CSR: cell → triangles
  std::vector<std::uint32_t> cell_triangles_;
};

}  // namespace ensemble::reconstruct
