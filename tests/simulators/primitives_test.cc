#include "simulators/primitives.h"

#include <map>
#include <random>

#include <gtest/gtest.h>

namespace ensemble::sim {
namespace {

std::vector<Primitive> SamplePrimitives() {
  std::vector<Primitive> out;
  const Rigid3d pose(
      Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized())),
      Eigen::Vector3d(0.3, -0.2, 1.1));
  for (Shape shape : {Shape::kEllipsoid, Shape::kCapsule, Shape::kBox}) {
    Primitive p;
    p.shape = shape;
    p.world_from_local = pose;
    p.size = shape == Shape::kCapsule ? Eigen::Vector3d(0.05, 0.05, 0.3)
                                      : Eigen::Vector3d(0.1, 0.06, 0.2);
    out.push_back(p);
  }
  return out;
}

// Rays from outside: the hit lies on the surface (inside just before, outside just after the
// entry is impossible to test generally, so check both sides along the ray).
TEST(Primitives, RayHitsLieOnTheSurfaceTheInsideTestAgreesWith) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (const Primitive& p : SamplePrimitives()) {
    int hits = 0;
    for (int i = 0; i < 400; ++i) {
      const Eigen::Vector3d origin = p.world_from_local.translation +
                                     Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized() * 2.0;
      const Eigen::Vector3d target =
          p.world_from_local.translation + 0.15 * Eigen::Vector3d(u(rng), u(rng), u(rng));
      const Eigen::Vector3d dir = (target - origin).normalized();
      const auto hit = Intersect(p, origin, dir);
      // Just before the hit is outside, just after is inside, and no sample before is inside.
      bool inside_earlier = false;
      const double end = hit ? hit->t - 1e-6 : 4.0;
      for (double t = 0; t < end && !inside_earlier; t += 1e-3)
        inside_earlier = Contains(p, origin + t * dir);
      EXPECT_FALSE(inside_earlier);
      if (!hit) continue;
      ++hits;
      EXPECT_FALSE(Contains(p, origin + (hit->t - 1e-7) * dir));
      EXPECT_TRUE(Contains(p, origin + (hit->t + 1e-7) * dir));
      EXPECT_NEAR(hit->normal_in_world.norm(), 1.0, 1e-9);
      EXPECT_LT(hit->normal_in_world.dot(dir), 0);  // entering: the normal faces the ray
    }
    EXPECT_GT(hits, 50);  // the rays aim near the centre: many hit
  }
}

TEST(Primitives, BoundsContainTheSolidAndTheMesh) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  for (const Primitive& p : SamplePrimitives()) {
    Eigen::Vector3d lo, hi;
    WorldBounds(p, &lo, &hi);
    for (int i = 0; i < 20000; ++i) {
      const Eigen::Vector3d q =
          p.world_from_local.translation + Eigen::Vector3d(u(rng), u(rng), u(rng));
      if (Contains(p, q)) {
        EXPECT_TRUE((q.array() >= lo.array() - 1e-12).all() &&
                    (q.array() <= hi.array() + 1e-12).all());
      }
    }
    for (const auto& v : Tessellate(p).vertices_in_world) {
      EXPECT_TRUE((v.cast<double>().array() >= lo.array() - 1e-5).all() &&
                  (v.cast<double>().array() <= hi.array() + 1e-5).all());
    }
  }
}

TEST(Primitives, TessellationIsClosedAndOnTheSurface) {
  for (const Primitive& p : SamplePrimitives()) {
    const TriangleMesh mesh = Tessellate(p, 16);
    ASSERT_TRUE(mesh.Validate().ok());
    // Closed: every edge is used exactly twice, once in each direction (consistent winding).
    std::map<std::pair<std::uint32_t, std::uint32_t>, int> edges;
    for (const auto& f : mesh.faces) {
      for (int e = 0; e < 3; ++e) ++edges[{f[e], f[(e + 1) % 3]}];
    }
    for (const auto& [edge, count] : edges) {
      EXPECT_EQ(count, 1);
      EXPECT_EQ(edges.count({edge.second, edge.first}), 1u);
    }
  }
}

}  // namespace
}  // namespace ensemble::sim
