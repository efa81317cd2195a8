#include "core/mesh.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

namespace ensemble {

void TriangleMesh::Append(const TriangleMesh& other) {
  const auto offset = static_cast<std::uint32_t>(vertices_in_world.size());
  const bool colors =
      !vertex_colors.empty() || (vertices_in_world.empty() && !other.vertex_colors.empty());
  const bool labels = !face_labels.empty() || (faces.empty() && !other.face_labels.empty());
  vertices_in_world.insert(vertices_in_world.end(), other.vertices_in_world.begin(),
                           other.vertices_in_world.end());
  for (const auto& f : other.faces) faces.push_back({f[0] + offset, f[1] + offset, f[2] + offset});
  if (colors) {
    vertex_colors.resize(offset, {200, 200, 200});
    if (other.vertex_colors.empty()) {
      vertex_colors.resize(vertices_in_world.size(), {200, 200, 200});
    } else {
      vertex_colors.insert(vertex_colors.end(), other.vertex_colors.begin(),
                           other.vertex_colors.end());
    }
  }
  if (labels) {
    face_labels.resize(faces.size() - other.faces.size(), 0);
    if (other.face_labels.empty()) {
      face_labels.resize(faces.size(), 0);
    } else {
      face_labels.insert(face_labels.end(), other.face_labels.begin(), other.face_labels.end());
    }
  }
}

Status TriangleMesh::Validate() const {
  if (!vertex_colors.empty() && vertex_colors.size() != vertices_in_world.size()) {
    return InvalidArgument("mesh has " + std::to_string(vertex_colors.size()) + " colors for " +
                           std::to_string(vertices_in_world.size()) + " vertices");
  }
  if (!face_labels.empty() && face_labels.size() != faces.size()) {
    return InvalidArgument("mesh has " + std::to_string(face_labels.size()) + " labels for " +
                           std::to_string(faces.size()) + " faces");
  }
  for (const auto& v : vertices_in_world) {
    if (!v.allFinite()) return InvalidArgument("mesh has a non-finite vertex");
  }
  for (const auto& f : faces) {
    for (auto i : f) {
      if (i >= vertices_in_world.size()) return InvalidArgument("mesh face index out of range");
    }
  }
  return Status::Ok();
}

Status WritePly(const TriangleMesh& mesh, const std::string& path) {
  ENSEMBLE_RETURN_IF_ERROR(mesh.Validate());
  std::ofstream out(path, std::ios::binary);
  if (!out) return IoError("cannot write '" + path + "'");
  const bool colors = !mesh.vertex_colors.empty();
  const bool labels = !mesh.face_labels.empty();
  out << "ply\nformat binary_little_endian 1.0\ncomment ensemble mesh, metres, world frame Z up\n"
      << "element vertex " << mesh.vertices_in_world.size() << "\n"
      << "property float x\nproperty float y\nproperty float z\n";
  if (colors) out << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  out << "element face " << mesh.faces.size() << "\nproperty list uchar uint vertex_indices\n";
  if (labels) out << "property uchar label\n";
  out << "end_header\n";
  std::vector<char> buffer;
  buffer.reserve(mesh.vertices_in_world.size() * 15 + mesh.faces.size() * 14);
  auto put = [&buffer](const void* p, std::size_t n) {
    buffer.insert(buffer.end(), static_cast<const char*>(p), static_cast<const char*>(p) + n);
  };
  for (std::size_t i = 0; i < mesh.vertices_in_world.size(); ++i) {
    put(mesh.vertices_in_world[i].data(), 12);
    if (colors) put(mesh.vertex_colors[i].data(), 3);
  }
  for (std::size_t i = 0; i < mesh.faces.size(); ++i) {
    const std::uint8_t three = 3;
    put(&three, 1);
    put(mesh.faces[i].data(), 12);
    if (labels) put(&mesh.face_labels[i], 1);
  }
  out.write(buffer.data(), static_cast<std::streamsize>(buffer.size()));
  if (!out) return IoError("cannot write '" + path + "' (disk full?)");
  return Status::Ok();
}

Result<TriangleMesh> ReadPly(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound("cannot open mesh '" + path + "'");
  std::string line;
  std::getline(in, line);
  if (line != "ply") return InvalidArgument("'" + path + "' is not a PLY file");
  std::size_t vertex_count = 0, face_count = 0;
  bool colors = false, labels = false, binary = false;
  std::string element;
  std::vector<std::string> vertex_props;
  while (std::getline(in, line) && line != "end_header") {
    std::istringstream words(line);
    std::string word;
    words >> word;
    if (word == "format") {
      std::string format;
      words >> format;
      binary = format == "binary_little_endian";
    } else if (word == "element") {
      words >> element;
      if (element == "vertex") words >> vertex_count;
      if (element == "face") words >> face_count;
    } else if (word == "property") {
      std::string type, name;
      words >> type >> name;
      if (element == "vertex") vertex_props.push_back(type + " " + name);
      if (element == "vertex" && name == "red") colors = true;
      if (element == "face" && name == "label") labels = true;
    }
  }
  const std::vector<std::string> xyz = {"float x", "float y", "float z"};
  const std::vector<std::string> xyzrgb = {"float x",   "float y",     "float z",
                                           "uchar red", "uchar green", "uchar blue"};
  if (!binary || (vertex_props != xyz && vertex_props != xyzrgb)) {
    return InvalidArgument("'" + path +
                           "': only binary little-endian PLY with float x y z "
                           "[uchar red green blue] vertices is supported");
  }
  if (vertex_count > (1u << 28) || face_count > (1u << 28))
    return InvalidArgument("'" + path + "': too large");
  TriangleMesh mesh;
  mesh.vertices_in_world.resize(vertex_count);
  if (colors) mesh.vertex_colors.resize(vertex_count);
  for (std::size_t i = 0; i < vertex_count; ++i) {
    in.read(reinterpret_cast<char*>(mesh.vertices_in_world[i].data()), 12);
    if (colors) in.read(reinterpret_cast<char*>(mesh.vertex_colors[i].data()), 3);
  }
  mesh.faces.resize(face_count);
  if (labels) mesh.face_labels.resize(face_count);
  for (std::size_t i = 0; i < face_count; ++i) {
    std::uint8_t n = 0;
    in.read(reinterpret_cast<char*>(&n), 1);
    if (n != 3) return InvalidArgument("'" + path + "': only triangle faces are supported");
    in.read(reinterpret_cast<char*>(mesh.faces[i].data()), 12);
    if (labels) in.read(reinterpret_cast<char*>(&mesh.face_labels[i]), 1);
  }
  if (!in) return DataLoss("'" + path + "' is truncated");
  ENSEMBLE_RETURN_IF_ERROR(mesh.Validate().WithContext(path));
  return mesh;
}

}  // namespace ensemble
