// Triangle meshes (the simulator's truth, the reconstruction's output) and binary PLY files.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/status.h"

namespace ensemble {

struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices_in_world;
  std::vector<std::array<std::uint32_t, 3>> faces;         // counter-clockwise seen from outside
  std::vector<std::array<std::uint8_t, 3>> vertex_colors;  // empty, or one RGB per vertex
  std::vector<std::uint8_t> face_labels;                   // empty, or one label per face

  // Appends `other`, shifting its vertex indices.
  void Append(const TriangleMesh& other);
  // Checks indices, sizes of the optional arrays and finiteness of vertices.
  Status Validate() const;
};

// Binary little-endian PLY: vertex x y z (float) [red green blue (uchar)], face vertex_indices
// (uchar count, uint indices) [label (uchar)].
Status WritePly(const TriangleMesh& mesh, const std::string& path);
Result<TriangleMesh> ReadPly(const std::string& path);

}  // namespace ensemble
