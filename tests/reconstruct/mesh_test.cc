#include "reconstruct/mesh.h"

#include <cmath>
#include <cstdio>
#include <functional>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "simulators/primitives.h"
#include "simulators/scenario.h"
#include "simulators/studio_sim.h"

namespace ensemble::reconstruct {
namespace {

// The voxels of `grid` whose centres satisfy `inside`.
OccupancyGrid Voxelize(const VoxelGridSpec& grid,
                       const std::function<bool(const Eigen::Vector3d&)>& inside) {
  OccupancyGrid occupancy;
  occupancy.grid = grid;
  for (int k = 0; k < grid.dims[2]; ++k) {
    for (int j = 0; j < grid.dims[1]; ++j) {
      for (int i = 0; i < grid.dims[0]; ++i) {
        if (inside(grid.Centre(i, j, k))) occupancy.occupied.push_back(grid.Linear(i, j, k));
      }
    }
  }
  return occupancy;
}

// A small grid of unit voxels at the origin, with the given voxels occupied.
OccupancyGrid Voxels(std::array<int, 3> dims, const std::vector<std::array<int, 3>>& voxels) {
  OccupancyGrid occupancy;
  occupancy.grid.origin_in_world = Eigen::Vector3d::Zero();
  occupancy.grid.voxel_m = 1.0;
  occupancy.grid.dims = dims;
  for (const auto& v : voxels)
    occupancy.occupied.push_back(occupancy.grid.Linear(v[0], v[1], v[2]));
  occupancy.Normalize();
  return occupancy;
}

// A parametric surface tessellated on an nu × nv grid (u, v in [0, 1]); faces are
// counter-clockwise seen from outside when ∂f/∂u × ∂f/∂v points outwards.
TriangleMesh Parametric(int nu, int nv,
                        const std::function<Eigen::Vector3d(double, double)>& surface) {
  TriangleMesh mesh;
  for (int j = 0; j <= nv; ++j) {
    for (int i = 0; i <= nu; ++i) {
      mesh.vertices_in_world.push_back(surface(double(i) / nu, double(j) / nv).cast<float>());
    }
  }
  const auto id = [nu](int i, int j) { return static_cast<std::uint32_t>(j * (nu + 1) + i); };
  for (int j = 0; j < nv; ++j) {
    for (int i = 0; i < nu; ++i) {
      mesh.faces.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      mesh.faces.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  }
  return mesh;
}

TriangleMesh SphereSurface(const Eigen::Vector3d& centre, double radius) {
  return Parametric(200, 100, [&](double u, double v) {
    const double lon = 2 * std::numbers::pi * u, lat = std::numbers::pi * (v - 0.5);
    return Eigen::Vector3d(centre + radius * Eigen::Vector3d(std::cos(lat) * std::cos(lon),
                                                             std::cos(lat) * std::sin(lon),
                                                             std::sin(lat)));
  });
}

TriangleMesh TorusSurface(const Eigen::Vector3d& centre, double major, double minor) {
  return Parametric(240, 100, [&](double u, double v) {
    const double a = 2 * std::numbers::pi * u, b = 2 * std::numbers::pi * v;
    return Eigen::Vector3d(centre + Eigen::Vector3d((major + minor * std::cos(b)) * std::cos(a),
                                                    (major + minor * std::cos(b)) * std::sin(a),
                                                    minor * std::sin(b)));
  });
}

TriangleMesh BoxSurface(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  TriangleMesh mesh;
  for (int axis = 0; axis < 3; ++axis) {
    for (int side = 0; side < 2; ++side) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      mesh.Append(Parametric(40, 40, [&](double s, double t) {
        Eigen::Vector3d p;
        p[axis] = side ? hi[axis] : lo[axis];
        // Swap the parameters on the − side so every face points outwards.
        const double a = side ? s : t, b = side ? t : s;
        p[u] = lo[u] + a * (hi[u] - lo[u]);
        p[v] = lo[v] + b * (hi[v] - lo[v]);
        return p;
      }));
    }
  }
  return mesh;
}

// Every vertex lies within `reach` voxels (per axis) of the voxel surface: the box of that
// half-width round it meets both an occupied and an empty voxel.
void ExpectVerticesNearVoxelSurface(const TriangleMesh& mesh, const OccupancyGrid& occupancy,
                                    double reach) {
  const VoxelGridSpec& grid = occupancy.grid;
  std::int64_t far = 0;
  for (const Eigen::Vector3f& v : mesh.vertices_in_world) {
    const Eigen::Vector3d q = (v.cast<double>() - grid.origin_in_world) / grid.voxel_m;
    std::array<int, 3> lo, hi;
    for (int a = 0; a < 3; ++a) {
      lo[a] = static_cast<int>(std::floor(q[a] - reach - 1e-4));
      hi[a] = static_cast<int>(std::floor(q[a] + reach + 1e-4));
    }
    bool any_occupied = false, any_empty = false;
    for (int k = lo[2]; k <= hi[2]; ++k) {
      for (int j = lo[1]; j <= hi[1]; ++j) {
        for (int i = lo[0]; i <= hi[0]; ++i) {
          const bool inside_grid = i >= 0 && j >= 0 && k >= 0 && i < grid.dims[0] &&
                                   j < grid.dims[1] && k < grid.dims[2];
          if (inside_grid && occupancy.Contains(grid.Linear(i, j, k))) {
            any_occupied = true;
          } else {
            any_empty = true;
          }
        }
      }
    }
    if (!(any_occupied && any_empty)) ++far;
  }
  EXPECT_EQ(far, 0) << "vertices farther than " << reach << " voxels from the voxel surface";
}

// `cavities`: components expected to enclose a negative volume (the walls of empty pockets
// inside the occupancy); −1: any number.
void ExpectClosedManifold(const MeshTopology& t, int cavities = 0) {
  EXPECT_TRUE(t.watertight()) << "boundary " << t.boundary_edges << ", non-manifold "
                              << t.non_manifold_edges << ", misoriented " << t.misoriented_edges;
  EXPECT_TRUE(t.manifold()) << "non-manifold vertices " << t.non_manifold_vertices
                            << ", degenerate faces " << t.degenerate_faces;
  if (cavities >= 0) {
    EXPECT_EQ(t.negative_volume_components, cavities);
  }
  EXPECT_GT(t.volume_m3, 0);
  EXPECT_EQ(t.unreferenced_vertices, 0);
}

// Under the sanitizers (about 20× slower) the Chamfer distances take fewer samples and the
// simulated actor is meshed at 1 cm only.
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kSanitized = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kSanitized = true;
#else
constexpr bool kSanitized = false;
#endif
#else
constexpr bool kSanitized = false;
#endif

// 100 000 samples per mesh (20 000 under the sanitizers) on both cores: the means to a fraction
// of a percent.
ChamferOptions QuickChamfer() {
  ChamferOptions options;
  options.samples_per_mesh = kSanitized ? 20000 : 100000;
  options.threads = 2;
  return options;
}

void PrintChamfer(const char* what, const ChamferReport& r, double voxel_m) {
  std::printf(
      "%s: mesh→truth mean %.2f p95 %.2f max %.2f mm; truth→mesh mean %.2f p95 %.2f max "
      "%.2f mm; symmetric mean %.3f voxel, Hausdorff %.2f voxel\n",
      what, 1e3 * r.a_to_b.mean_m, 1e3 * r.a_to_b.p95_m, 1e3 * r.a_to_b.max_m,
      1e3 * r.b_to_a.mean_m, 1e3 * r.b_to_a.p95_m, 1e3 * r.b_to_a.max_m,
      r.symmetric.mean_m / voxel_m, r.symmetric.max_m / voxel_m);
}

// ---- Analytic solids --------------------------------------------------------------------------

TEST(MeshFromOccupancy, SphereIsClosedGenusZeroNearTheSurfaceAndTheVoxelSurface) {
  const double voxel = 0.01, radius = 0.2;
  const Eigen::Vector3d centre(0.0123, -0.0071, 1.0049);
  const VoxelGridSpec grid =
      VoxelGridSpec::Covering(centre.array() - 0.3, centre.array() + 0.3, voxel);
  const OccupancyGrid occupancy =
      Voxelize(grid, [&](const Eigen::Vector3d& p) { return (p - centre).norm() < radius; });
  MeshStats stats;
  const TriangleMesh mesh = MeshFromOccupancy(occupancy, MeshOptions(), &stats).value();
  ASSERT_TRUE(mesh.Validate().ok());
  const MeshTopology t = CheckMeshTopology(mesh);
  ExpectClosedManifold(t);
  EXPECT_EQ(t.components, 1);
  EXPECT_EQ(t.euler_characteristic, 2);
  EXPECT_EQ(t.genus(), 0);
  ExpectVerticesNearVoxelSurface(mesh, occupancy, MeshOptions().max_offset_voxels);

  const double sphere_volume = 4.0 / 3.0 * std::numbers::pi * std::pow(radius, 3);
  const double voxel_volume = occupancy.occupied.size() * std::pow(voxel, 3);
  EXPECT_NEAR(t.volume_m3, MeshVolume(mesh), 1e-12);
  // Within a quarter voxel's shell of the sphere's volume (the voxels alone are within 1 %).
  const double shell = 4 * std::numbers::pi * radius * radius * 0.25 * voxel;
  EXPECT_NEAR(t.volume_m3, sphere_volume, shell);
  EXPECT_NEAR(voxel_volume, sphere_volume, 0.01 * sphere_volume);

  const ChamferReport chamfer =
      ChamferDistance(mesh, SphereSurface(centre, radius), QuickChamfer()).value();
  PrintChamfer("sphere r 0.2 m at 1 cm", chamfer, voxel);
  {
    const std::vector<Eigen::Vector3f> normals = VertexNormals(mesh);
    double sum = 0, worst = 0;
    for (std::size_t v = 0; v < normals.size(); ++v) {
      const Eigen::Vector3d truth =
          (mesh.vertices_in_world[v].cast<double>() - centre).normalized();
      const double angle = std::acos(std::clamp(truth.dot(normals[v].cast<double>()), -1.0, 1.0));
      sum += angle;
      worst = std::max(worst, angle);
    }
    const double mean_deg = sum / normals.size() * 180 / std::numbers::pi;
    std::printf("sphere normals: mean %.2f°, max %.2f° from the sphere's\n", mean_deg,
                worst * 180 / std::numbers::pi);
    EXPECT_LT(mean_deg, 8.0);  // the voxel faces' normals are 0° or 90° off: mean ≈ 40°
  }
  std::printf("sphere: %lld quads, %lld vertices, %lld triangles, %.2f ms\n",
              static_cast<long long>(stats.boundary_quads), static_cast<long long>(stats.vertices),
              static_cast<long long>(stats.triangles), 1e3 * stats.total_s);
  EXPECT_LT(chamfer.symmetric.mean_m, 0.2 * voxel);
  EXPECT_LT(chamfer.symmetric.p95_m, 0.5 * voxel);
  EXPECT_LT(chamfer.symmetric.max_m, 0.87 * voxel);
}

TEST(MeshFromOccupancy, SmoothingBringsTheSurfaceCloserThanTheVoxelFaces) {
  const double voxel = 0.01, radius = 0.15;
  const Eigen::Vector3d centre(0.003, 0.001, 0.5);
  const VoxelGridSpec grid =
      VoxelGridSpec::Covering(centre.array() - 0.2, centre.array() + 0.2, voxel);
  const OccupancyGrid occupancy =
      Voxelize(grid, [&](const Eigen::Vector3d& p) { return (p - centre).norm() < radius; });
  const TriangleMesh truth = SphereSurface(centre, radius);
  MeshOptions raw;
  raw.smoothing_iterations = 0;
  const TriangleMesh cuberille = MeshFromOccupancy(occupancy, raw).value();
  const TriangleMesh smooth = MeshFromOccupancy(occupancy, MeshOptions()).value();
  // Unsmoothed, the mesh is the voxel surface: its volume is the voxels' exactly.
  EXPECT_NEAR(MeshVolume(cuberille), occupancy.occupied.size() * std::pow(voxel, 3), 1e-9);
  const double before = ChamferDistance(cuberille, truth, QuickChamfer()).value().symmetric.mean_m;
  const double after = ChamferDistance(smooth, truth, QuickChamfer()).value().symmetric.mean_m;
  std::printf("sphere r 0.15 m at 1 cm: Chamfer %.2f mm as voxel faces, %.2f mm smoothed\n",
              1e3 * before, 1e3 * after);
  EXPECT_LT(after, 0.5 * before);
}

TEST(MeshFromOccupancy, TorusHasGenusOne) {
  const double voxel = 0.01, major = 0.2, minor = 0.07;
  const Eigen::Vector3d centre(0.004, -0.002, 1.0);
  const VoxelGridSpec grid = VoxelGridSpec::Covering(
      centre - Eigen::Vector3d(0.3, 0.3, 0.1), centre + Eigen::Vector3d(0.3, 0.3, 0.1), voxel);
  const OccupancyGrid occupancy = Voxelize(grid, [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d d = p - centre;
    const double ring = std::hypot(d.x(), d.y()) - major;
    return ring * ring + d.z() * d.z() < minor * minor;
  });
  const TriangleMesh mesh = MeshFromOccupancy(occupancy, MeshOptions()).value();
  const MeshTopology t = CheckMeshTopology(mesh);
  ExpectClosedManifold(t);
  EXPECT_EQ(t.components, 1);
  EXPECT_EQ(t.euler_characteristic, 0);
  EXPECT_EQ(t.genus(), 1);
  ExpectVerticesNearVoxelSurface(mesh, occupancy, MeshOptions().max_offset_voxels);
  const double torus_volume = 2 * std::numbers::pi * std::numbers::pi * major * minor * minor;
  const double torus_area = 4 * std::numbers::pi * std::numbers::pi * major * minor;
  EXPECT_NEAR(t.volume_m3, torus_volume, torus_area * 0.25 * voxel);
  const ChamferReport chamfer =
      ChamferDistance(mesh, TorusSurface(centre, major, minor), QuickChamfer()).value();
  PrintChamfer("torus at 1 cm", chamfer, voxel);
  EXPECT_LT(chamfer.symmetric.mean_m, 0.2 * voxel);
  EXPECT_LT(chamfer.symmetric.p95_m, 0.5 * voxel);
}

TEST(MeshFromOccupancy, BoxKeepsItsFacesAndVolume) {
  const double voxel = 0.01;
  // Faces between voxel centres, off the lattice: the voxel surface sits within half a voxel.
  const Eigen::Vector3d lo(-0.1037, -0.0712, 0.2021), hi(0.1288, 0.0655, 0.3533);
  const VoxelGridSpec grid = VoxelGridSpec::Covering(lo.array() - 0.05, hi.array() + 0.05, voxel);
  const OccupancyGrid occupancy = Voxelize(grid, [&](const Eigen::Vector3d& p) {
    return (p.array() > lo.array()).all() && (p.array() < hi.array()).all();
  });
  const TriangleMesh mesh = MeshFromOccupancy(occupancy, MeshOptions()).value();
  const MeshTopology t = CheckMeshTopology(mesh);
  ExpectClosedManifold(t);
  EXPECT_EQ(t.components, 1);
  EXPECT_EQ(t.euler_characteristic, 2);
  ExpectVerticesNearVoxelSurface(mesh, occupancy, MeshOptions().max_offset_voxels);
  const Eigen::Vector3d size = hi - lo;
  const double area = 2 * (size.x() * size.y() + size.y() * size.z() + size.z() * size.x());
  EXPECT_NEAR(t.volume_m3, size.prod(), area * 0.5 * voxel);
  const ChamferReport chamfer = ChamferDistance(mesh, BoxSurface(lo, hi), QuickChamfer()).value();
  PrintChamfer("box at 1 cm", chamfer, voxel);
  // Corners and edges are rounded by the smoothing, the faces stay within half a voxel.
  EXPECT_LT(chamfer.symmetric.mean_m, 0.3 * voxel);
  EXPECT_LT(chamfer.a_to_b.max_m, 0.87 * voxel);
}

TEST(MeshFromOccupancy, TwoBlobsGiveTwoClosedComponents) {
  const double voxel = 0.01;
  const Eigen::Vector3d a(-0.2, 0.0, 1.0), b(0.15, 0.05, 1.1);
  const VoxelGridSpec grid = VoxelGridSpec::Covering(Eigen::Vector3d(-0.4, -0.2, 0.8),
                                                     Eigen::Vector3d(0.3, 0.25, 1.3), voxel);
  const OccupancyGrid occupancy = Voxelize(grid, [&](const Eigen::Vector3d& p) {
    return (p - a).norm() < 0.15 ||
           (p - b).cwiseQuotient(Eigen::Vector3d(0.1, 0.07, 0.12)).norm() < 1;
  });
  const TriangleMesh mesh = MeshFromOccupancy(occupancy, MeshOptions()).value();
  const MeshTopology t = CheckMeshTopology(mesh);
  ExpectClosedManifold(t);
  EXPECT_EQ(t.components, 2);
  EXPECT_EQ(t.euler_characteristic, 4);
  ExpectVerticesNearVoxelSurface(mesh, occupancy, MeshOptions().max_offset_voxels);
}

TEST(MeshFromOccupancy, VoxelsOnTheGridBorderAreClosedOff) {
  // A full 5 × 4 × 3 grid: every outer face lies on the grid's border.
  std::vector<std::array<int, 3>> all;
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 5; ++i) all.push_back({i, j, k});
  const OccupancyGrid occupancy = Voxels({5, 4, 3}, all);
  MeshOptions raw;
  raw.smoothing_iterations = 0;
  const TriangleMesh mesh = MeshFromOccupancy(occupancy, raw).value();
  const MeshTopology t = CheckMeshTopology(mesh);
  ExpectClosedManifold(t);
  EXPECT_EQ(t.euler_characteristic, 2);
  EXPECT_NEAR(t.volume_m3, 60.0, 1e-9);
  EXPECT_EQ(mesh.faces.size(), 2u * 2 * (5 * 4 + 4 * 3 + 3 * 5));
}

// ---- Adversarial voxel configurations ---------------------------------------------------------

struct Expected {
  int components;
  std::int64_t euler;
  int cavities = 0;
};

// The topology with the voxel surface itself, default smoothing and heavy smoothing (under which
// pieces a voxel thin shrink towards their voxel centres and may turn inside out: only the
// combinatorial topology is checked there).
void ExpectTopology(const OccupancyGrid& occupancy, DiagonalContact rule, Expected expected) {
  for (const int iterations : {0, MeshOptions().smoothing_iterations, 8}) {
    MeshOptions options;
    options.diagonal_contact = rule;
    options.smoothing_iterations = iterations;
    const TriangleMesh mesh = MeshFromOccupancy(occupancy, options).value();
    const MeshTopology t = CheckMeshTopology(mesh);
    SCOPED_TRACE(::testing::Message() << (rule == DiagonalContact::kJoin ? "join" : "separate")
                                      << ", " << iterations << " iterations");
    ExpectClosedManifold(t,
                         iterations <= MeshOptions().smoothing_iterations ? expected.cavities : -1);
    EXPECT_EQ(t.components, expected.components);
    EXPECT_EQ(t.euler_characteristic, expected.euler);
    ExpectVerticesNearVoxelSurface(mesh, occupancy, options.max_offset_voxels);
    if (iterations == 0) {
      EXPECT_NEAR(t.volume_m3, static_cast<double>(occupancy.occupied.size()), 1e-6);
    }
  }
}

TEST(MeshFromOccupancy, VoxelsSharingOnlyAnEdge) {
  const OccupancyGrid occupancy = Voxels({4, 4, 4}, {{1, 1, 1}, {2, 2, 1}});
  ExpectTopology(occupancy, DiagonalContact::kJoin, {1, 2});      // one surface round both
  ExpectTopology(occupancy, DiagonalContact::kSeparate, {2, 4});  // two cubes
}

TEST(MeshFromOccupancy, VoxelsSharingOnlyACorner) {
  const OccupancyGrid occupancy = Voxels({4, 4, 4}, {{1, 1, 1}, {2, 2, 2}});
  ExpectTopology(occupancy, DiagonalContact::kJoin, {2, 4});
  ExpectTopology(occupancy, DiagonalContact::kSeparate, {2, 4});
}

TEST(MeshFromOccupancy, EmptyVoxelsSharingOnlyAnEdgeOrACorner) {
  // A 4 × 4 × 4 block with two inner voxels removed that touch at an edge, then at a corner.
  std::vector<std::array<int, 3>> edge, corner;
  for (int k = 0; k < 4; ++k)
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 4; ++i) {
        const std::array<int, 3> v = {i, j, k};
        if (v != std::array<int, 3>{1, 1, 1} && v != std::array<int, 3>{2, 2, 1}) edge.push_back(v);
        if (v != std::array<int, 3>{1, 1, 1} && v != std::array<int, 3>{2, 2, 2}) {
          corner.push_back(v);
        }
      }
  // Join (occupied joined across the edge): the two cavities are separate spheres inside.
  ExpectTopology(Voxels({4, 4, 4}, edge), DiagonalContact::kJoin, {3, 6, 2});
  // Separate: the cavities meet across the edge: one cavity.
  ExpectTopology(Voxels({4, 4, 4}, edge), DiagonalContact::kSeparate, {2, 4, 1});
  // Cavities touching at a corner are always kept apart.
  ExpectTopology(Voxels({4, 4, 4}, corner), DiagonalContact::kJoin, {3, 6, 2});
  ExpectTopology(Voxels({4, 4, 4}, corner), DiagonalContact::kSeparate, {3, 6, 2});
}

TEST(MeshFromOccupancy, FourVoxelsRoundOneEdgeAndTheChain) {
  // Voxels (0,0) and (1,1) of an edge, plus a face-connected path round it: the configuration
  // where a lattice point's cycle passes the same diagonal edge twice.
  const OccupancyGrid ring =
      Voxels({5, 5, 5}, {{1, 1, 1}, {2, 2, 1}, {1, 1, 2}, {1, 2, 2}, {2, 2, 2}});
  for (const DiagonalContact rule : {DiagonalContact::kJoin, DiagonalContact::kSeparate}) {
    for (const int iterations : {0, MeshOptions().smoothing_iterations, 8}) {
      MeshOptions options;
      options.diagonal_contact = rule;
      options.smoothing_iterations = iterations;
      const MeshTopology t = CheckMeshTopology(MeshFromOccupancy(ring, options).value());
      ExpectClosedManifold(t, iterations > MeshOptions().smoothing_iterations ? -1 : 0);
      EXPECT_EQ(t.components, 1);
      EXPECT_EQ(t.euler_characteristic % 2, 0);
    }
  }
}

TEST(MeshFromOccupancy, CheckerboardsAndRandomSoupsStayManifold) {
  std::vector<std::array<int, 3>> checker;
  for (int k = 0; k < 6; ++k)
    for (int j = 0; j < 6; ++j)
      for (int i = 0; i < 6; ++i)
        if ((i + j + k) % 2 == 0) checker.push_back({i + 1, j + 1, k + 1});
  const OccupancyGrid board = Voxels({8, 8, 8}, checker);
  // Separate: every voxel its own cube.
  ExpectTopology(board, DiagonalContact::kSeparate,
                 {static_cast<int>(checker.size()), 2 * static_cast<std::int64_t>(checker.size())});
  // Join: one surface through every edge contact, and the 32 empty voxels whose six faces all
  // touch occupied ones are cavities.
  for (const int iterations : {0, MeshOptions().smoothing_iterations}) {
    MeshOptions options;
    options.diagonal_contact = DiagonalContact::kJoin;
    options.smoothing_iterations = iterations;
    const MeshTopology t = CheckMeshTopology(MeshFromOccupancy(board, options).value());
    ExpectClosedManifold(t, 32);
    EXPECT_EQ(t.components, 33);
  }

  std::mt19937 random(7);
  for (const double density : {0.2, 0.5, 0.8}) {
    for (int trial = 0; trial < 4; ++trial) {
      std::bernoulli_distribution coin(density);
      std::vector<std::array<int, 3>> soup;
      for (int k = 0; k < 12; ++k)
        for (int j = 0; j < 12; ++j)
          for (int i = 0; i < 12; ++i)
            if (coin(random)) soup.push_back({i, j, k});
      const OccupancyGrid occupancy = Voxels({12, 12, 12}, soup);
      for (const DiagonalContact rule : {DiagonalContact::kJoin, DiagonalContact::kSeparate}) {
        for (const int iterations : {0, MeshOptions().smoothing_iterations, 8}) {
          MeshOptions options;
          options.diagonal_contact = rule;
          options.smoothing_iterations = iterations;
          MeshStats stats;
          const TriangleMesh mesh = MeshFromOccupancy(occupancy, options, &stats).value();
          const MeshTopology t = CheckMeshTopology(mesh);
          SCOPED_TRACE(::testing::Message() << "density " << density << " trial " << trial);
          ExpectClosedManifold(t, /*cavities=*/-1);
          EXPECT_EQ(t.euler_characteristic % 2, 0);
          EXPECT_GT(stats.diagonal_edges + stats.split_vertices, 0);
          ExpectVerticesNearVoxelSurface(mesh, occupancy, options.max_offset_voxels);
          if (iterations == 0) {
            EXPECT_NEAR(t.volume_m3, static_cast<double>(soup.size()), 1e-6);
          }
        }
      }
    }
  }
}

// The sweep's parts meet in a solid block sprinkled with random voxels (split vertices, diagonal
// edges and vertices with more than six neighbours on every seam): the mesh must not depend on
// the threads at all.
TEST(MeshFromOccupancy, AnyNumberOfThreadsGivesTheSameMesh) {
  std::mt19937 random(11);
  std::bernoulli_distribution coin(0.15);
  std::uniform_int_distribution<int> part(1, 3);
  std::vector<std::array<int, 3>> soup;
  for (int k = 0; k < 72; ++k)
    for (int j = 0; j < 72; ++j)
      for (int i = 0; i < 72; ++i) {
        const bool in_block = i >= 6 && i < 66 && j >= 6 && j < 66 && k >= 4 && k < 68;
        if (in_block || coin(random)) soup.push_back({i, j, k});
      }
  OccupancyGrid occupancy = Voxels({72, 72, 72}, soup);
  ASSERT_GE(occupancy.occupied.size(), std::size_t{3} << 16);  // enough for three parts
  for (std::size_t v = 0; v < occupancy.occupied.size(); ++v) {
    occupancy.labels.push_back(static_cast<std::uint8_t>(part(random)));
  }
  for (const DiagonalContact rule : {DiagonalContact::kJoin, DiagonalContact::kSeparate}) {
    for (const int iterations : {0, MeshOptions().smoothing_iterations}) {
      SCOPED_TRACE(::testing::Message()
                   << "rule " << static_cast<int>(rule) << ", iterations " << iterations);
      MeshOptions options;
      options.diagonal_contact = rule;
      options.smoothing_iterations = iterations;
      options.threads = 1;
      MeshStats one_stats;
      const TriangleMesh one = MeshFromOccupancy(occupancy, options, &one_stats).value();
      EXPECT_EQ(one_stats.sweep_parts, 1);
      EXPECT_GT(one_stats.diagonal_edges, 1000);
      ExpectClosedManifold(CheckMeshTopology(one), /*cavities=*/-1);
      for (const int threads : {2, 3}) {
        options.threads = threads;
        MeshStats stats;
        const TriangleMesh many = MeshFromOccupancy(occupancy, options, &stats).value();
        EXPECT_EQ(stats.sweep_parts, threads);
        EXPECT_EQ(stats.split_vertices, one_stats.split_vertices);
        EXPECT_EQ(stats.diagonal_edges, one_stats.diagonal_edges);
        ASSERT_EQ(many.vertices_in_world.size(), one.vertices_in_world.size()) << threads;
        ASSERT_EQ(many.faces.size(), one.faces.size()) << threads;
        std::size_t moved = 0;
        for (std::size_t v = 0; v < one.vertices_in_world.size(); ++v) {
          moved += many.vertices_in_world[v] != one.vertices_in_world[v];
        }
        EXPECT_EQ(moved, 0u) << threads << " threads";
        EXPECT_TRUE(many.faces == one.faces) << threads << " threads";
        EXPECT_TRUE(many.face_labels == one.face_labels) << threads << " threads";
      }
    }
  }
}

TEST(MeshFromOccupancy, RejectsBadInputWithAMessage) {
  OccupancyGrid unsorted = Voxels({4, 4, 4}, {{1, 1, 1}, {2, 2, 2}});
  std::swap(unsorted.occupied[0], unsorted.occupied[1]);
  const Status status = MeshFromOccupancy(unsorted, MeshOptions()).status();
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("Normalize"), std::string::npos) << status.message();

  OccupancyGrid outside = Voxels({4, 4, 4}, {{1, 1, 1}});
  outside.occupied.push_back(64);
  EXPECT_EQ(MeshFromOccupancy(outside, MeshOptions()).status().code(), StatusCode::kOutOfRange);

  MeshOptions bad;
  bad.max_offset_voxels = 0;
  EXPECT_FALSE(MeshFromOccupancy(Voxels({4, 4, 4}, {{1, 1, 1}}), bad).ok());
  bad = MeshOptions();
  bad.smoothing_iterations = -1;
  EXPECT_FALSE(bad.Validate().ok());

  // Nothing occupied: an empty mesh, not an error.
  const TriangleMesh empty = MeshFromOccupancy(Voxels({4, 4, 4}, {}), MeshOptions()).value();
  EXPECT_TRUE(empty.faces.empty());
  EXPECT_FALSE(ChamferDistance(empty, empty).ok());
}

// ---- Checking meshes --------------------------------------------------------------------------

TEST(CheckMeshTopology, FindsHolesFlipsAndPinches) {
  // A tetrahedron, outward.
  TriangleMesh tetra;
  tetra.vertices_in_world = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  tetra.faces = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  MeshTopology t = CheckMeshTopology(tetra);
  EXPECT_TRUE(t.closed_outward_manifold());
  EXPECT_EQ(t.euler_characteristic, 2);
  EXPECT_NEAR(t.volume_m3, 1.0 / 6.0, 1e-9);

  TriangleMesh open = tetra;
  open.faces.pop_back();
  t = CheckMeshTopology(open);
  EXPECT_FALSE(t.watertight());
  EXPECT_EQ(t.boundary_edges, 3);

  TriangleMesh flipped = tetra;
  std::swap(flipped.faces[0][1], flipped.faces[0][2]);
  t = CheckMeshTopology(flipped);
  EXPECT_EQ(t.misoriented_edges, 3);

  TriangleMesh inside_out = tetra;
  for (auto& f : inside_out.faces) std::swap(f[1], f[2]);
  t = CheckMeshTopology(inside_out);
  EXPECT_TRUE(t.watertight());
  EXPECT_EQ(t.negative_volume_components, 1);
  EXPECT_FALSE(t.closed_outward_manifold());

  // Two tetrahedra sharing one vertex: watertight, but that vertex has two fans.
  TriangleMesh pinched = tetra;
  TriangleMesh other = tetra;
  for (auto& v : other.vertices_in_world) v = -v;
  other.faces = {{0, 1, 2}, {0, 3, 1}, {0, 2, 3}, {1, 3, 2}};  // mirrored: flip to stay outward
  pinched.Append(other);
  for (auto& f : pinched.faces)
    for (auto& id : f)
      if (id == 4) id = 0;  // glue the other's apex onto vertex 0
  t = CheckMeshTopology(pinched);
  EXPECT_TRUE(t.watertight());
  EXPECT_EQ(t.non_manifold_vertices, 1);
  EXPECT_EQ(t.unreferenced_vertices, 1);
  EXPECT_EQ(t.negative_volume_components, 0);
}

TEST(ChamferDistance, OfAShiftedMeshIsTheShift) {
  const TriangleMesh a = BoxSurface(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1));
  TriangleMesh b = a;
  for (auto& v : b.vertices_in_world) v.x() += 0.01f;
  ChamferOptions options;
  options.samples_per_mesh = 20000;
  options.threads = 2;
  const ChamferReport r = ChamferDistance(a, b, options).value();
  // Points on the ±x faces are 1 cm away, on the other faces (after the shift) mostly 0.
  EXPECT_NEAR(r.symmetric.max_m, 0.01, 1e-4);
  EXPECT_GT(r.symmetric.mean_m, 0.0025);
  EXPECT_LT(r.symmetric.mean_m, 0.0045);
  const ChamferReport same = ChamferDistance(a, a, options).value();
  EXPECT_LT(same.symmetric.max_m, 1e-5);
}

// ---- The simulated actor ----------------------------------------------------------------------

class SimActor : public ::testing::TestWithParam<double> {};

TEST_P(SimActor, TruthOccupancyMeshesClosedAndNearTheTruthMesh) {
  const double voxel = GetParam();
  if (kSanitized && voxel < 0.0075) GTEST_SKIP() << "5 mm is measured without the sanitizers";
  const sim::Scenario& scenario = *sim::FindScenario("handshake");
  sim::TakePlan plan;
  plan.actors = {0, 1};
  plan.frame_count = scenario.frame_count;
  const sim::SceneFrame scene = sim::SampleScene(scenario, plan, 150);
  const OccupancyGrid occupancy =
      sim::ComputeOccupancy(scene.primitives, 0, sim::StudioGrid(voxel));
  MeshStats stats;
  TriangleMesh mesh = MeshFromOccupancy(occupancy, MeshOptions(), &stats).value();
  for (int repeat = 0; repeat < (kSanitized ? 0 : 4); ++repeat) {
    MeshStats again;
    (void)MeshFromOccupancy(occupancy, MeshOptions(), &again).value();
    if (again.total_s < stats.total_s) stats = again;
  }
  std::printf(
      "actor A at %.1f mm: %zu voxels, %lld quads, %lld vertices (%lld split, %lld "
      "diagonal edges), %lld triangles; best of 5: %.2f ms (extract %.2f, smooth %.2f)\n",
      1e3 * voxel, occupancy.occupied.size(), static_cast<long long>(stats.boundary_quads),
      static_cast<long long>(stats.vertices), static_cast<long long>(stats.split_vertices),
      static_cast<long long>(stats.diagonal_edges), static_cast<long long>(stats.triangles),
      1e3 * stats.total_s, 1e3 * stats.extract_s, 1e3 * stats.smooth_s);
  const MeshTopology t = CheckMeshTopology(mesh);
  ExpectClosedManifold(t);
  std::printf("actor A at %.1f mm: %d components, genus %lld, volume %.4f m³ (voxels %.4f m³)\n",
              1e3 * voxel, t.components, static_cast<long long>(t.genus()), t.volume_m3,
              occupancy.occupied.size() * std::pow(voxel, 3));
  ExpectVerticesNearVoxelSurface(mesh, occupancy, MeshOptions().max_offset_voxels);
  ASSERT_EQ(mesh.face_labels.size(), mesh.faces.size());  // the truth's part labels carried over

  // The truth mesh is the union of the parts' closed meshes, which overlap inside the body:
  // mesh → truth against all of it; truth → mesh only from points on the body's outer surface.
  // The simulator's truth mesh (truth/meshes: 20 segments per part) is within about a millimetre
  // of the parts; a finer tessellation of the same parts measures the mesh itself.
  const TriangleMesh truth = sim::ActorMesh(scene.actors[0]);
  TriangleMesh fine;
  for (const sim::Primitive& part : scene.actors[0].parts) fine.Append(sim::Tessellate(part, 64));
  const ChamferOptions options = QuickChamfer();
  const ChamferReport chamfer = ChamferDistance(mesh, fine, options).value();
  const ChamferReport against_truth_file = ChamferDistance(mesh, truth, options).value();
  const TriangleLocator locator = TriangleLocator::Create(mesh).value();
  std::vector<double> outer;
  for (const Eigen::Vector3f& v : fine.vertices_in_world) {
    bool buried = false;
    for (const sim::Primitive& part : scene.actors[0].parts) {
      // Inside another part by more than a hair: not on the outer surface.
      const Eigen::Vector3d p = v.cast<double>();
      if (sim::Contains(part, p) && sim::Contains(part, p + 1e-3 * Eigen::Vector3d::UnitX()) &&
          sim::Contains(part, p - 1e-3 * Eigen::Vector3d::UnitX()) &&
          sim::Contains(part, p + 1e-3 * Eigen::Vector3d::UnitY()) &&
          sim::Contains(part, p - 1e-3 * Eigen::Vector3d::UnitY()) &&
          sim::Contains(part, p + 1e-3 * Eigen::Vector3d::UnitZ()) &&
          sim::Contains(part, p - 1e-3 * Eigen::Vector3d::UnitZ())) {
        buried = true;
        break;
      }
    }
    if (!buried) outer.push_back(locator.Distance(v));
  }
  std::sort(outer.begin(), outer.end());
  double outer_mean = 0;
  for (const double d : outer) outer_mean += d / outer.size();
  const double outer_p95 = outer[static_cast<std::size_t>(0.95 * (outer.size() - 1))];
  char what[64];
  std::snprintf(what, sizeof what, "actor A at %.1f mm vs its parts", 1e3 * voxel);
  PrintChamfer(what, chamfer, voxel);
  std::snprintf(what, sizeof what, "actor A at %.1f mm vs truth/meshes", 1e3 * voxel);
  PrintChamfer(what, against_truth_file, voxel);
  std::printf(
      "actor A at %.1f mm: truth outer-surface vertices → mesh: mean %.2f p95 %.2f max "
      "%.2f mm (%zu vertices)\n",
      1e3 * voxel, 1e3 * outer_mean, 1e3 * outer_p95, 1e3 * outer.back(), outer.size());
  // The mesh lies on the body: within a fifth of a voxel on average, half a voxel nearly
  // everywhere (the parts' surfaces overlap inside the body, so truth → mesh is measured from the
  // outer surface only, below).
  EXPECT_LT(chamfer.a_to_b.mean_m, 0.2 * voxel);
  EXPECT_LT(chamfer.a_to_b.p95_m, 0.5 * voxel);
  // The body's outer surface is covered, except parts thinner than a voxel.
  EXPECT_LT(outer_mean, 0.25 * voxel);
  EXPECT_LT(outer_p95, 0.6 * voxel);
}

INSTANTIATE_TEST_SUITE_P(Voxels, SimActor, ::testing::Values(0.01, 0.005),
                         [](const auto& param_info) {
                           return param_info.param > 0.0075 ? "1cm" : "5mm";
                         });

}  // namespace
}  // namespace ensemble::reconstruct
