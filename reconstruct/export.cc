#include "reconstruct/export.h"

#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>
#include <tiny_gltf.h>

#include "reconstruct/mesh.h"

namespace ensemble::reconstruct {

namespace {

constexpr const char* kDracoExtension = "KHR_draco_mesh_compression";

template <typename T>
void AppendBytes(std::vector<unsigned char>* buffer, const T* data, std::size_t count) {
  const auto* bytes = reinterpret_cast<const unsigned char*>(data);
  buffer->insert(buffer->end(), bytes, bytes + count * sizeof(T));
  while (buffer->size() % 4 != 0) buffer->push_back(0);  // glTF aligns views to 4 bytes
}

// An accessor over `count` elements; with view < 0 its data lives in the Draco stream.
int AddAccessor(tinygltf::Model* model, int view, int component, int type, std::size_t count,
                bool normalized = false) {
  tinygltf::Accessor a;
  a.bufferView = view;
  a.componentType = component;
  a.type = type;
  a.count = count;
  a.normalized = normalized;
  model->accessors.push_back(a);
  return static_cast<int>(model->accessors.size()) - 1;
}

int AddView(tinygltf::Model* model, std::size_t offset, std::size_t length, int target) {
  tinygltf::BufferView v;
  v.buffer = 0;
  v.byteOffset = offset;
  v.byteLength = length;
  v.target = target;
  model->bufferViews.push_back(v);
  return static_cast<int>(model->bufferViews.size()) - 1;
}

Result<std::vector<unsigned char>> EncodeDraco(const TriangleMesh& mesh,
                                               const std::vector<Eigen::Vector3f>& normals,
                                               const GltfOptions& options,
                                               std::map<std::string, int>* unique_ids) {
  draco::Mesh dm;
  const std::size_t n = mesh.vertices_in_world.size();
  dm.set_num_points(static_cast<std::uint32_t>(n));
  auto add = [&](draco::GeometryAttribute::Type type, draco::DataType data_type, int components,
                 bool normalized, const void* values, std::size_t value_bytes) {
    draco::GeometryAttribute attribute;
    attribute.Init(type, nullptr, static_cast<std::int8_t>(components), data_type, normalized,
                   static_cast<std::int64_t>(value_bytes), 0);
    const int id = dm.AddAttribute(attribute, true, static_cast<std::uint32_t>(n));
    const auto* bytes = static_cast<const unsigned char*>(values);
    for (std::size_t i = 0; i < n; ++i) {
      dm.attribute(id)->SetAttributeValue(draco::AttributeValueIndex(static_cast<std::uint32_t>(i)),
                                          bytes + i * value_bytes);
    }
    return static_cast<int>(dm.attribute(id)->unique_id());
  };
  (*unique_ids)["POSITION"] = add(draco::GeometryAttribute::POSITION, draco::DT_FLOAT32, 3, false,
                                  mesh.vertices_in_world.data(), sizeof(Eigen::Vector3f));
  (*unique_ids)["NORMAL"] = add(draco::GeometryAttribute::NORMAL, draco::DT_FLOAT32, 3, false,
                                normals.data(), sizeof(Eigen::Vector3f));
  if (!mesh.vertex_colors.empty()) {
    (*unique_ids)["COLOR_0"] = add(draco::GeometryAttribute::COLOR, draco::DT_UINT8, 3, true,
                                   mesh.vertex_colors.data(), 3);
  }
  dm.SetNumFaces(mesh.faces.size());
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    draco::Mesh::Face face;
    for (int k = 0; k < 3; ++k) face[k] = draco::PointIndex(mesh.faces[f][k]);
    dm.SetFace(draco::FaceIndex(static_cast<std::uint32_t>(f)), face);
  }
  draco::Encoder encoder;
  encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, options.draco_position_bits);
  encoder.SetAttributeQuantization(draco::GeometryAttribute::NORMAL, options.draco_normal_bits);
  encoder.SetAttributeQuantization(draco::GeometryAttribute::COLOR, options.draco_color_bits);
  encoder.SetSpeedOptions(options.draco_speed, options.draco_speed);
  draco::EncoderBuffer buffer;
  const draco::Status status = encoder.EncodeMeshToBuffer(dm, &buffer);
  if (!status.ok())
    return Internal(std::string("Draco could not encode the mesh: ") + status.error_msg());
  return std::vector<unsigned char>(buffer.data(), buffer.data() + buffer.size());
}

}  // namespace

Status GltfOptions::Validate() const {
  if (draco_position_bits < 1 || draco_position_bits > 30 || draco_normal_bits < 1 ||
      draco_normal_bits > 30 || draco_color_bits < 1 || draco_color_bits > 30) {
    return InvalidArgument("Draco quantization bits must lie in 1..30");
  }
  if (draco_speed < 0 || draco_speed > 10) {
    return InvalidArgument("the Draco speed must lie in 0..10");
  }
  return Status::Ok();
}

Result<std::vector<std::uint8_t>> EncodeGlb(const TriangleMesh& mesh, const GltfOptions& options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  ENSEMBLE_RETURN_IF_ERROR(mesh.Validate());
  if (mesh.faces.empty()) return InvalidArgument("the mesh has no faces: nothing to write");
  const std::vector<Eigen::Vector3f> normals = VertexNormals(mesh);
  const std::size_t n = mesh.vertices_in_world.size();

  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "Ensemble";
  model.buffers.emplace_back();
  std::vector<unsigned char>& data = model.buffers[0].data;
  tinygltf::Primitive primitive;
  primitive.mode = TINYGLTF_MODE_TRIANGLES;

  if (options.draco) {
    std::map<std::string, int> ids;
    ENSEMBLE_ASSIGN_OR_RETURN(const std::vector<unsigned char> encoded,
                              EncodeDraco(mesh, normals, options, &ids));
    AppendBytes(&data, encoded.data(), encoded.size());
    const int view = AddView(&model, 0, encoded.size(), 0);
    model.bufferViews[view].target = 0;
    primitive.attributes["POSITION"] =
        AddAccessor(&model, -1, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n);
    primitive.attributes["NORMAL"] =
        AddAccessor(&model, -1, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n);
    if (!mesh.vertex_colors.empty()) {
      primitive.attributes["COLOR_0"] = AddAccessor(
          &model, -1, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_TYPE_VEC3, n, true);
    }
    primitive.indices = AddAccessor(&model, -1, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT,
                                    TINYGLTF_TYPE_SCALAR, 3 * mesh.faces.size());
    tinygltf::Value::Object attributes;
    for (const auto& [name, id] : ids) attributes[name] = tinygltf::Value(id);
    tinygltf::Value::Object extension;
    extension["bufferView"] = tinygltf::Value(view);
    extension["attributes"] = tinygltf::Value(attributes);
    primitive.extensions[kDracoExtension] = tinygltf::Value(extension);
    model.extensionsUsed.push_back(kDracoExtension);
    model.extensionsRequired.push_back(kDracoExtension);
  } else {
    auto view_of = [&](const void* values, std::size_t bytes, int target) {
      const std::size_t offset = data.size();
      AppendBytes(&data, static_cast<const unsigned char*>(values), bytes);
      return AddView(&model, offset, bytes, target);
    };
    primitive.attributes["POSITION"] =
        AddAccessor(&model,
                    view_of(mesh.vertices_in_world.data(), n * sizeof(Eigen::Vector3f),
                            TINYGLTF_TARGET_ARRAY_BUFFER),
                    TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n);
    primitive.attributes["NORMAL"] = AddAccessor(
        &model, view_of(normals.data(), n * sizeof(Eigen::Vector3f), TINYGLTF_TARGET_ARRAY_BUFFER),
        TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n);
    if (!mesh.vertex_colors.empty()) {
      primitive.attributes["COLOR_0"] = AddAccessor(
          &model, view_of(mesh.vertex_colors.data(), 3 * n, TINYGLTF_TARGET_ARRAY_BUFFER),
          TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_TYPE_VEC3, n, true);
    }
    primitive.indices = AddAccessor(
        &model,
        view_of(mesh.faces.data(), mesh.faces.size() * 3 * sizeof(std::uint32_t),
                TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER),
        TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, 3 * mesh.faces.size());
  }
  // glTF requires the positions' bounds.
  tinygltf::Accessor& positions = model.accessors[primitive.attributes["POSITION"]];
  positions.minValues.assign(3, std::numeric_limits<double>::infinity());
  positions.maxValues.assign(3, -std::numeric_limits<double>::infinity());
  for (const Eigen::Vector3f& v : mesh.vertices_in_world) {
    for (int a = 0; a < 3; ++a) {
      positions.minValues[a] = std::min(positions.minValues[a], double{v[a]});
      positions.maxValues[a] = std::max(positions.maxValues[a], double{v[a]});
    }
  }

  tinygltf::Mesh gltf_mesh;
  gltf_mesh.primitives.push_back(primitive);
  model.meshes.push_back(gltf_mesh);
  tinygltf::Node node;
  node.mesh = 0;
  node.name = "studio";
  node.rotation = {-0.7071067811865476, 0.0, 0.0, 0.7071067811865476};  // Z up → glTF's Y up
  model.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  model.scenes.push_back(scene);
  model.defaultScene = 0;

  tinygltf::TinyGLTF writer;
  std::ostringstream stream;
  if (!writer.WriteGltfSceneToStream(&model, stream, /*prettyPrint=*/false, /*writeBinary=*/true)) {
    return Internal("tinygltf could not serialize the mesh");
  }
  const std::string bytes = stream.str();
  return std::vector<std::uint8_t>(bytes.begin(), bytes.end());
}

Status WriteGltf(const TriangleMesh& mesh, const std::string& path, const GltfOptions& options) {
  ENSEMBLE_ASSIGN_OR_RETURN(const std::vector<std::uint8_t> bytes, EncodeGlb(mesh, options));
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary);
    out.write(reinterpret_cast<const char*>(bytes.data()),
              static_cast<std::streamsize>(bytes.size()));
    if (!out) {
      std::remove(tmp.c_str());
      return IoError("cannot write " + path);
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) return IoError("cannot write " + path);
  return Status::Ok();
}

}  // namespace ensemble::reconstruct
