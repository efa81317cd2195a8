#include "reconstruct/export.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>

#include <unistd.h>

#include <draco/compression/decode.h>
#include <draco/mesh/mesh.h>
#include <gtest/gtest.h>
#include <tiny_gltf.h>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "reconstruct/mesh.h"

namespace ensemble::reconstruct {
namespace {

namespace fs = std::filesystem;

// A closed, coloured mesh: an ellipsoid from MeshFromOccupancy, coloured by position.
TriangleMesh ColouredBlob() {
  OccupancyGrid occupancy;
  occupancy.grid = VoxelGridSpec::Covering(Eigen::Vector3d(-0.3, -0.2, 0.7),
                                           Eigen::Vector3d(0.3, 0.2, 1.3), 0.01);
  for (int k = 0; k < occupancy.grid.dims[2]; ++k) {
    for (int j = 0; j < occupancy.grid.dims[1]; ++j) {
      for (int i = 0; i < occupancy.grid.dims[0]; ++i) {
        const Eigen::Vector3d p = occupancy.grid.Centre(i, j, k) - Eigen::Vector3d(0, 0, 1);
        if (p.cwiseQuotient(Eigen::Vector3d(0.25, 0.15, 0.25)).norm() < 1) {
          occupancy.occupied.push_back(occupancy.grid.Linear(i, j, k));
        }
      }
    }
  }
  TriangleMesh mesh = MeshFromOccupancy(occupancy, MeshOptions()).value();
  for (const Eigen::Vector3f& v : mesh.vertices_in_world) {
    mesh.vertex_colors.push_back({static_cast<std::uint8_t>(128 + 400 * v.x()),
                                  static_cast<std::uint8_t>(128 + 600 * v.y()),
                                  static_cast<std::uint8_t>(128 + 400 * (v.z() - 1))});
  }
  return mesh;
}

fs::path TempDir() {
  const fs::path dir =
      fs::temp_directory_path() / ("ensemble_export_test_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return dir;
}

tinygltf::Model Load(const fs::path& path) {
  tinygltf::TinyGLTF loader;
  tinygltf::Model model;
  std::string error, warning;
  const bool ok = loader.LoadBinaryFromFile(&model, &error, &warning, path.string());
  EXPECT_TRUE(ok) << error << warning;
  return model;
}

// The bytes of accessor `index` (tightly packed or strided), element by element.
template <typename T>
std::vector<T> Read(const tinygltf::Model& model, int index, int components) {
  const tinygltf::Accessor& a = model.accessors.at(index);
  const tinygltf::BufferView& view = model.bufferViews.at(a.bufferView);
  const tinygltf::Buffer& buffer = model.buffers.at(view.buffer);
  const std::size_t element = sizeof(T) * components;
  const std::size_t stride = view.byteStride != 0 ? view.byteStride : element;
  std::vector<T> out(a.count * components);
  for (std::size_t i = 0; i < a.count; ++i) {
    std::memcpy(&out[i * components],
                buffer.data.data() + view.byteOffset + a.byteOffset + i * stride, element);
  }
  return out;
}

TEST(Gltf, GlbRoundTripKeepsEveryVertexColourAndFace) {
  const TriangleMesh mesh = ColouredBlob();
  const fs::path path = TempDir() / "blob.glb";
  ASSERT_TRUE(WriteGltf(mesh, path.string()).ok());
  const tinygltf::Model model = Load(path);
  EXPECT_EQ(model.asset.version, "2.0");
  ASSERT_EQ(model.meshes.size(), 1u);
  ASSERT_EQ(model.meshes[0].primitives.size(), 1u);
  const tinygltf::Primitive& primitive = model.meshes[0].primitives[0];
  EXPECT_EQ(primitive.mode, TINYGLTF_MODE_TRIANGLES);
  ASSERT_TRUE(primitive.attributes.count("POSITION"));
  ASSERT_TRUE(primitive.attributes.count("NORMAL"));
  ASSERT_TRUE(primitive.attributes.count("COLOR_0"));
  ASSERT_GE(primitive.indices, 0);

  const tinygltf::Accessor& position = model.accessors[primitive.attributes.at("POSITION")];
  EXPECT_EQ(position.count, mesh.vertices_in_world.size());
  EXPECT_EQ(position.componentType, TINYGLTF_COMPONENT_TYPE_FLOAT);
  EXPECT_EQ(position.type, TINYGLTF_TYPE_VEC3);
  ASSERT_EQ(position.minValues.size(), 3u);  // required by the glTF spec for POSITION
  const std::vector<float> xyz = Read<float>(model, primitive.attributes.at("POSITION"), 3);
  for (std::size_t v = 0; v < mesh.vertices_in_world.size(); ++v) {
    for (int a = 0; a < 3; ++a) {
      ASSERT_EQ(xyz[3 * v + a], mesh.vertices_in_world[v][a]) << "vertex " << v;
      EXPECT_GE(xyz[3 * v + a], position.minValues[a]);
      EXPECT_LE(xyz[3 * v + a], position.maxValues[a]);
    }
  }

  const std::vector<float> normals = Read<float>(model, primitive.attributes.at("NORMAL"), 3);
  const std::vector<Eigen::Vector3f> expected_normals = VertexNormals(mesh);
  for (std::size_t v = 0; v < mesh.vertices_in_world.size(); ++v) {
    const Eigen::Vector3f n(normals[3 * v], normals[3 * v + 1], normals[3 * v + 2]);
    ASSERT_NEAR(n.norm(), 1.0f, 1e-4f);  // glTF requires unit normals
    ASSERT_GT(n.dot(expected_normals[v]), 0.9999f);
  }

  const tinygltf::Accessor& color = model.accessors[primitive.attributes.at("COLOR_0")];
  EXPECT_EQ(color.componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE);
  EXPECT_TRUE(color.normalized);
  ASSERT_EQ(color.type, TINYGLTF_TYPE_VEC3);
  const std::vector<std::uint8_t> rgb =
      Read<std::uint8_t>(model, primitive.attributes.at("COLOR_0"), 3);
  for (std::size_t v = 0; v < mesh.vertices_in_world.size(); ++v) {
    for (int c = 0; c < 3; ++c) ASSERT_EQ(rgb[3 * v + c], mesh.vertex_colors[v][c]);
  }

  const tinygltf::Accessor& indices = model.accessors[primitive.indices];
  EXPECT_EQ(indices.count, 3 * mesh.faces.size());
  ASSERT_EQ(indices.componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT);
  const std::vector<std::uint32_t> ids = Read<std::uint32_t>(model, primitive.indices, 1);
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) ASSERT_EQ(ids[3 * f + k], mesh.faces[f][k]);
  }

  // The scene stands the studio's Z-up frame upright in glTF's Y-up: a rotation taking +Z to +Y.
  ASSERT_EQ(model.nodes.size(), 1u);
  ASSERT_EQ(model.nodes[0].rotation.size(), 4u);
  const Eigen::Quaterniond q(model.nodes[0].rotation[3], model.nodes[0].rotation[0],
                             model.nodes[0].rotation[1], model.nodes[0].rotation[2]);
  EXPECT_LT((q * Eigen::Vector3d::UnitZ() - Eigen::Vector3d::UnitY()).norm(), 1e-9);

  // The bytes in memory are the file's.
  const std::vector<std::uint8_t> bytes = EncodeGlb(mesh).value();
  EXPECT_EQ(bytes.size(), fs::file_size(path));
  fs::remove_all(path.parent_path());
}

TEST(Gltf, DracoRoundTripDecodesWithinQuantization) {
  const TriangleMesh mesh = ColouredBlob();
  const fs::path dir = TempDir();
  GltfOptions options;
  options.draco = true;
  ASSERT_TRUE(WriteGltf(mesh, (dir / "plain.glb").string()).ok());
  ASSERT_TRUE(WriteGltf(mesh, (dir / "draco.glb").string(), options).ok());
  const auto plain_bytes = fs::file_size(dir / "plain.glb");
  const auto draco_bytes = fs::file_size(dir / "draco.glb");
  std::printf("%zu vertices, %zu faces: glb %zu bytes, Draco glb %zu bytes (%.1f×)\n",
              mesh.vertices_in_world.size(), mesh.faces.size(),
              static_cast<std::size_t>(plain_bytes), static_cast<std::size_t>(draco_bytes),
              double(plain_bytes) / double(draco_bytes));
  EXPECT_LT(draco_bytes * 4, plain_bytes);

  // The Debian build of tinygltf (2.7, without Draco) refuses index accessors that have no
  // bufferView, which is how KHR_draco_mesh_compression leaves them: read the GLB container
  // (header, JSON chunk, BIN chunk) directly.
  std::ifstream in(dir / "draco.glb", std::ios::binary);
  const std::vector<char> glb((std::istreambuf_iterator<char>(in)),
                              std::istreambuf_iterator<char>());
  ASSERT_GE(glb.size(), 28u);
  const auto u32 = [&](std::size_t at) {
    std::uint32_t v;
    std::memcpy(&v, glb.data() + at, 4);
    return v;
  };
  ASSERT_EQ(u32(0), 0x46546C67u);  // "glTF"
  ASSERT_EQ(u32(4), 2u);
  ASSERT_EQ(u32(8), glb.size());
  const std::uint32_t json_length = u32(12);
  ASSERT_EQ(u32(16), 0x4E4F534Au);  // "JSON"
  const nlohmann::json gltf =
      nlohmann::json::parse(glb.begin() + 20, glb.begin() + 20 + json_length);
  const std::size_t bin_at = 20 + json_length;
  ASSERT_EQ(u32(bin_at + 4), 0x004E4942u);  // "BIN"
  const char* bin = glb.data() + bin_at + 8;

  const auto used = [&](const char* list) {
    for (const auto& name : gltf.value(list, nlohmann::json::array())) {
      if (name == "KHR_draco_mesh_compression") return true;
    }
    return false;
  };
  EXPECT_TRUE(used("extensionsUsed"));
  EXPECT_TRUE(used("extensionsRequired"));
  ASSERT_EQ(gltf["meshes"].size(), 1u);
  const nlohmann::json& primitive = gltf["meshes"][0]["primitives"][0];
  ASSERT_TRUE(primitive["extensions"].contains("KHR_draco_mesh_compression"));
  const nlohmann::json& extension = primitive["extensions"]["KHR_draco_mesh_compression"];
  const nlohmann::json& view = gltf["bufferViews"][extension["bufferView"].get<int>()];

  draco::DecoderBuffer encoded;
  encoded.Init(bin + view.value("byteOffset", 0), view["byteLength"].get<std::size_t>());
  draco::Decoder decoder;
  auto decoded_or = decoder.DecodeMeshFromBuffer(&encoded);
  ASSERT_TRUE(decoded_or.ok()) << decoded_or.status().error_msg();
  const std::unique_ptr<draco::Mesh> decoded = std::move(decoded_or).value();

  // The accessors describe what the decoder gives.
  EXPECT_EQ(decoded->num_faces(), mesh.faces.size());
  EXPECT_EQ(gltf["accessors"][primitive["indices"].get<int>()]["count"].get<std::size_t>(),
            3 * decoded->num_faces());
  const nlohmann::json& position_accessor =
      gltf["accessors"][primitive["attributes"]["POSITION"].get<int>()];
  EXPECT_EQ(position_accessor["count"].get<std::size_t>(), decoded->num_points());
  EXPECT_EQ(position_accessor["min"].size(), 3u);
  EXPECT_EQ(decoded->num_points(), mesh.vertices_in_world.size());

  // Attributes by the unique ids the extension names.
  const auto attribute = [&](const char* name) {
    const int id = extension["attributes"][name].get<int>();
    return decoded->GetAttributeByUniqueId(static_cast<std::uint32_t>(id));
  };
  const draco::PointAttribute* positions = attribute("POSITION");
  const draco::PointAttribute* colors = attribute("COLOR_0");
  ASSERT_NE(positions, nullptr);
  ASSERT_NE(colors, nullptr);

  // Quantization: 14 bits over the mesh's largest extent.
  Eigen::Vector3f lo = mesh.vertices_in_world[0], hi = lo;
  for (const Eigen::Vector3f& v : mesh.vertices_in_world) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  const float step = (hi - lo).maxCoeff() / ((1 << options.draco_position_bits) - 1);
  // Draco may renumber the points: match each decoded point to the original vertices nearest it
  // (buckets of four steps); its colour must be one of theirs.
  const float bucket = 4 * step;
  const auto key = [&](const Eigen::Vector3f& v, int dx, int dy, int dz) {
    const Eigen::Vector3i c = ((v - lo) / bucket).array().floor().cast<int>();
    return (std::int64_t{c.x() + dx} * 4096 + (c.y() + dy)) * 4096 + (c.z() + dz);
  };
  std::map<std::int64_t, std::vector<std::uint32_t>> buckets;
  for (std::uint32_t v = 0; v < mesh.vertices_in_world.size(); ++v) {
    buckets[key(mesh.vertices_in_world[v], 0, 0, 0)].push_back(v);
  }
  TriangleMesh back;
  back.vertices_in_world.resize(decoded->num_points());
  double worst = 0;
  std::int64_t colour_mismatches = 0;
  for (draco::PointIndex p(0); p < decoded->num_points(); ++p) {
    float xyz[3];
    positions->GetMappedValue(p, xyz);
    const Eigen::Vector3f at(xyz[0], xyz[1], xyz[2]);
    back.vertices_in_world[p.value()] = at;
    std::array<std::uint8_t, 3> rgb;
    colors->GetMappedValue(p, rgb.data());
    double nearest = 1e9;
    bool colour_found = false;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const auto it = buckets.find(key(at, dx, dy, dz));
          if (it == buckets.end()) continue;
          for (const std::uint32_t v : it->second) {
            const double d = (mesh.vertices_in_world[v] - at).norm();
            nearest = std::min(nearest, d);
            if (d <= step && mesh.vertex_colors[v] == rgb) colour_found = true;
          }
        }
    worst = std::max(worst, nearest);
    if (!colour_found) ++colour_mismatches;
  }
  std::printf("Draco: worst decoded point %.3f mm from its vertex (quantization step %.3f mm)\n",
              1e3 * worst, 1e3 * step);
  EXPECT_LE(worst, step);  // each coordinate within half a step
  EXPECT_EQ(colour_mismatches, 0);
  for (draco::FaceIndex f(0); f < decoded->num_faces(); ++f) {
    const draco::Mesh::Face& face = decoded->face(f);
    back.faces.push_back({face[0].value(), face[1].value(), face[2].value()});
  }
  // Same surface, same orientation: closed, manifold, the same volume.
  const MeshTopology t = CheckMeshTopology(back);
  EXPECT_TRUE(t.watertight());
  EXPECT_EQ(t.non_manifold_edges, 0);
  EXPECT_NEAR(t.volume_m3, MeshVolume(mesh), 0.001 * MeshVolume(mesh));
  fs::remove_all(dir);
}

TEST(Gltf, RejectsWhatItCannotWrite) {
  const TriangleMesh mesh = ColouredBlob();
  EXPECT_FALSE(WriteGltf(TriangleMesh(), (TempDir() / "empty.glb").string()).ok());
  const Status status = WriteGltf(mesh, "/nonexistent-directory/mesh.glb");
  EXPECT_EQ(status.code(), StatusCode::kIoError);
  GltfOptions bad;
  bad.draco_position_bits = 0;
  EXPECT_FALSE(bad.Validate().ok());
  TriangleMesh broken = mesh;
  broken.faces.push_back({0, 1, static_cast<std::uint32_t>(mesh.vertices_in_world.size())});
  EXPECT_FALSE(EncodeGlb(broken).ok());
  fs::remove_all(TempDir());
}

}  // namespace
}  // namespace ensemble::reconstruct
