#include "simulators/primitives.h"

#include <cmath>
#include <numbers>

namespace ensemble::sim {

Eigen::Quaterniond RotationWithZAxis(const Eigen::Vector3d& z_axis) {
  return Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), z_axis.normalized());
}

std::optional<Hit> Intersect(const Primitive& prim, const Eigen::Vector3d& origin_in_world,
                             const Eigen::Vector3d& direction_in_world) {
  const Eigen::Quaterniond local_from_world_rotation = prim.world_from_local.rotation.conjugate();
  const Eigen::Vector3d o =
      local_from_world_rotation * (origin_in_world - prim.world_from_local.translation);
  const Eigen::Vector3d d = local_from_world_rotation * direction_in_world;
  Hit hit;
  Eigen::Vector3d normal_local;
  switch (prim.shape) {
    case Shape::kEllipsoid: {
      const Eigen::Vector3d inv = prim.size.cwiseInverse();
      const Eigen::Vector3d os = o.cwiseProduct(inv), ds = d.cwiseProduct(inv);
      const double a = ds.squaredNorm(), b = os.dot(ds), c = os.squaredNorm() - 1.0;
      const double disc = b * b - a * c;
      if (disc < 0) return std::nullopt;
      const double sq = std::sqrt(disc);
      double t = (-b - sq) / a;
      if (t <= 0) t = (-b + sq) / a;
      if (t <= 0) return std::nullopt;
      hit.t = t;
      hit.point_in_local = o + t * d;
      normal_local = hit.point_in_local.cwiseProduct(inv).cwiseProduct(inv);
      break;
    }
    case Shape::kCapsule: {
      const double r = prim.size.x(), len = prim.size.z();
      // Infinite cylinder around z, clipped to the segment, then the two end spheres.
      double best = -1;
      const double a = d.x() * d.x() + d.y() * d.y();
      if (a > 1e-18) {
        const double b = o.x() * d.x() + o.y() * d.y();
        const double c = o.x() * o.x() + o.y() * o.y() - r * r;
        const double disc = b * b - a * c;
        if (disc >= 0) {
          const double sq = std::sqrt(disc);
          for (double t : {(-b - sq) / a, (-b + sq) / a}) {
            const double z = o.z() + t * d.z();
            if (t > 0 && z >= 0 && z <= len) {
              best = t;
              break;
            }
          }
        }
      }
      for (double zc : {0.0, len}) {
        const Eigen::Vector3d oc = o - Eigen::Vector3d(0, 0, zc);
        const double b = oc.dot(d), c = oc.squaredNorm() - r * r;
        const double disc = b * b - c;
        if (disc < 0) continue;
        const double sq = std::sqrt(disc);
        double t = -b - sq;
        if (t <= 0) t = -b + sq;
        if (t > 0 && (best < 0 || t < best)) best = t;
      }
      if (best < 0) return std::nullopt;
      hit.t = best;
      hit.point_in_local = o + best * d;
      const double zc = std::clamp(hit.point_in_local.z(), 0.0, len);
      normal_local = hit.point_in_local - Eigen::Vector3d(0, 0, zc);
      break;
    }
    case Shape::kBox: {
      double t_near = -1e300, t_far = 1e300;
      int axis_near = 0;
      for (int i = 0; i < 3; ++i) {
        if (std::abs(d[i]) < 1e-15) {
          if (std::abs(o[i]) > prim.size[i]) return std::nullopt;
          continue;
        }
        double t0 = (-prim.size[i] - o[i]) / d[i], t1 = (prim.size[i] - o[i]) / d[i];
        if (t0 > t1) std::swap(t0, t1);
        if (t0 > t_near) {
          t_near = t0;
          axis_near = i;
        }
        t_far = std::min(t_far, t1);
      }
      if (t_near > t_far || t_far <= 0) return std::nullopt;
      hit.t = t_near > 0 ? t_near : t_far;
      hit.point_in_local = o + hit.t * d;
      normal_local = Eigen::Vector3d::Zero();
      normal_local[axis_near] = hit.point_in_local[axis_near] > 0 ? 1 : -1;
      break;
    }
  }
  hit.normal_in_world = (prim.world_from_local.rotation * normal_local).normalized();
  return hit;
}

bool Contains(const Primitive& prim, const Eigen::Vector3d& p_in_world) {
  const Eigen::Vector3d p = prim.world_from_local.Inverse() * p_in_world;
  switch (prim.shape) {
    case Shape::kEllipsoid: return p.cwiseQuotient(prim.size).squaredNorm() <= 1.0;
    case Shape::kCapsule: {
      const double zc = std::clamp(p.z(), 0.0, prim.size.z());
      return (p - Eigen::Vector3d(0, 0, zc)).squaredNorm() <= prim.size.x() * prim.size.x();
    }
    case Shape::kBox: return (p.cwiseAbs() - prim.size).maxCoeff() <= 0;
  }
  return false;
}

void WorldBounds(const Primitive& prim, Eigen::Vector3d* min_in_world,
                 Eigen::Vector3d* max_in_world) {
  const Eigen::Matrix3d r = prim.world_from_local.RotationMatrix();
  const Eigen::Vector3d c = prim.world_from_local.translation;
  Eigen::Vector3d extent;
  switch (prim.shape) {
    case Shape::kEllipsoid:
      // Exact: half-width along world axis i is the norm of row i of R·diag(size).
      for (int i = 0; i < 3; ++i) extent[i] = r.row(i).cwiseProduct(prim.size.transpose()).norm();
      *min_in_world = c - extent;
      *max_in_world = c + extent;
      return;
    case Shape::kBox:
      extent = r.cwiseAbs() * prim.size;
      *min_in_world = c - extent;
      *max_in_world = c + extent;
      return;
    case Shape::kCapsule: {
      const Eigen::Vector3d b = c + r.col(2) * prim.size.z();
      const Eigen::Vector3d rad = Eigen::Vector3d::Constant(prim.size.x());
      *min_in_world = c.cwiseMin(b) - rad;
      *max_in_world = c.cwiseMax(b) + rad;
      return;
    }
  }
}

namespace {
// A closed UV sphere of unit radius (one vertex per pole) mapped through `f(point_on_sphere)`.
template <typename F>
TriangleMesh SphereLike(int segments, F f) {
  TriangleMesh mesh;
  const int rings = std::max(4, segments / 2);
  auto add = [&](const Eigen::Vector3d& u) {
    mesh.vertices_in_world.push_back(f(u).template cast<float>());
  };
  add(Eigen::Vector3d::UnitZ());
  for (int i = 1; i < rings; ++i) {
    const double theta = std::numbers::pi * i / rings;
    for (int j = 0; j < segments; ++j) {
      const double phi = 2 * std::numbers::pi * j / segments;
      add({std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta)});
    }
  }
  add(-Eigen::Vector3d::UnitZ());
  const auto south = static_cast<std::uint32_t>(mesh.vertices_in_world.size() - 1);
  auto ring = [segments](int i, int j) {  // i in 1..rings-1
    return static_cast<std::uint32_t>(1 + (i - 1) * segments + (j % segments));
  };
  for (int j = 0; j < segments; ++j) {
    mesh.faces.push_back({0, ring(1, j), ring(1, j + 1)});
    mesh.faces.push_back({south, ring(rings - 1, j + 1), ring(rings - 1, j)});
    for (int i = 1; i < rings - 1; ++i) {
      mesh.faces.push_back({ring(i, j), ring(i + 1, j), ring(i, j + 1)});
      mesh.faces.push_back({ring(i, j + 1), ring(i + 1, j), ring(i + 1, j + 1)});
    }
  }
  return mesh;
}
}  // namespace

TriangleMesh Tessellate(const Primitive& prim, int segments) {
  const Rigid3d& w = prim.world_from_local;
  TriangleMesh mesh;
  switch (prim.shape) {
    case Shape::kEllipsoid:
      mesh = SphereLike(segments,
                        [&](const Eigen::Vector3d& u) { return w * u.cwiseProduct(prim.size); });
      break;
    case Shape::kCapsule: {
      const double r = prim.size.x(), len = prim.size.z();
      // The upper hemisphere is lifted by the length: a closed, convex capsule surface.
      mesh = SphereLike(segments, [&](const Eigen::Vector3d& u) {
        return w * (r * u + Eigen::Vector3d(0, 0, u.z() >= 0 ? len : 0.0));
      });
      break;
    }
    case Shape::kBox: {
      const Eigen::Vector3d& h = prim.size;
      for (int i = 0; i < 8; ++i) {
        const Eigen::Vector3d corner((i & 1) ? h.x() : -h.x(), (i & 2) ? h.y() : -h.y(),
                                     (i & 4) ? h.z() : -h.z());
        mesh.vertices_in_world.push_back((w * corner).cast<float>());
      }
      const std::uint32_t quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                                         {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
      for (const auto& q : quads) {
        mesh.faces.push_back({q[0], q[1], q[2]});
        mesh.faces.push_back({q[0], q[2], q[3]});
      }
      break;
    }
  }
  mesh.face_labels.assign(mesh.faces.size(), prim.part);
  return mesh;
}

}  // namespace ensemble::sim
