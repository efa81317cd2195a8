// The analytic solids actors and props are built of: ray intersection for the renderer, inside
// tests for the truth occupancy, tessellation for the truth meshes. One definition serves all
// three, so image, silhouette, occupancy and mesh agree by construction.
#pragma once

#include <cstdint>
#include <optional>

#include <Eigen/Core>

#include "core/geometry.h"
#include "core/mesh.h"

namespace ensemble::sim {

enum class Shape : std::uint8_t {
  kEllipsoid,  // centred at the local origin, semi-axes `size`
  kCapsule,    // segment from the local origin to (0, 0, size.z()), radius size.x()
  kBox,        // centred at the local origin, half extents `size`
};

// How a surface is coloured (simulators/shading.cc).
enum class MaterialKind : std::uint8_t {
  kCloth,  // albedo with a 3D value-noise weave, fixed to the part
  kSkin,
  kFace,   // the photographic face texture on the front of the head, hair behind
  kEye,    // sclera, iris and pupil around the eye's gaze direction
  kMetal,  // the sword
  kBoard,  // a textured plane (ChArUco board, colour chart): texture in `texture_id`
};

struct Material {
  MaterialKind kind = MaterialKind::kCloth;
  Eigen::Vector3f albedo = Eigen::Vector3f(0.5f, 0.5f, 0.5f);  // linear RGB, 0..1
  std::uint32_t pattern_seed = 0;
  int texture_id = -1;
};

struct Primitive {
  Shape shape = Shape::kEllipsoid;
  Rigid3d world_from_local;
  Eigen::Vector3d size = Eigen::Vector3d::Constant(0.1);
  std::uint8_t part = 0;   // a BodyPart label, or a prop label
  std::uint8_t owner = 0;  // which actor (0 = A, 1 = B) or prop
  Material material;
  // For kEye: the gaze direction in the primitive's local frame.
  Eigen::Vector3d eye_gaze_in_local = Eigen::Vector3d::UnitX();
};

struct Hit {
  double t = 0;  // distance along the unit ray
  Eigen::Vector3d normal_in_world;
  Eigen::Vector3d point_in_local;  // for texturing
};

// The nearest intersection in front of the origin (t > 0) of a unit-direction ray.
std::optional<Hit> Intersect(const Primitive& primitive, const Eigen::Vector3d& origin_in_world,
                             const Eigen::Vector3d& direction_in_world);

bool Contains(const Primitive& primitive, const Eigen::Vector3d& p_in_world);

// Axis-aligned bounds in the world frame (tight for boxes and ellipsoids).
void WorldBounds(const Primitive& primitive, Eigen::Vector3d* min_in_world,
                 Eigen::Vector3d* max_in_world);

// A closed triangle mesh of the surface; `segments` around the circumference.
TriangleMesh Tessellate(const Primitive& primitive, int segments = 16);

// A frame whose z axis is `z_axis` (any unit vector), for placing capsules and hands.
Eigen::Quaterniond RotationWithZAxis(const Eigen::Vector3d& z_axis);

}  // namespace ensemble::sim
