// Meshes as glTF 2.0 files (binary `.glb`), the format browsers, Blender and game engines read;
// binary PLY is core/mesh.h's.
//
// One mesh, one node, one scene: POSITION (float, metres, the studio's world frame: Z up, as the
// studio uses it; glTF viewers assume Y up, so the node carries the rotation that stands the
// studio upright in them), NORMAL (area-weighted vertex normals), COLOR_0 (normalized uint8 RGB,
// when the mesh is coloured) and uint32 indices. With `draco`, the primitive's attributes and
// indices are compressed by Draco (KHR_draco_mesh_compression, required by the file).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "core/status.h"

namespace ensemble::reconstruct {

struct GltfOptions {
  bool draco = false;
  // Draco quantization bits (more: closer to the original, larger file).
  int draco_position_bits = 14;  // 14 bits over a 4 m studio: 0.25 mm
  int draco_normal_bits = 10;
  int draco_color_bits = 8;
  int draco_speed = 5;  // 0 (smallest file) .. 10 (fastest)

  Status Validate() const;
};

Status WriteGltf(const TriangleMesh& mesh, const std::string& path,
                 const GltfOptions& options = GltfOptions());
// The same file's bytes, in memory (what a live worker sends).
Result<std::vector<std::uint8_t>> EncodeGlb(const TriangleMesh& mesh,
                                            const GltfOptions& options = GltfOptions());

}  // namespace ensemble::reconstruct
