#include "simulators/scene_spec.h"

#include <cmath>
#include <fstream>
#include <numbers>
#include <sstream>

#include "core/yaml_reader.h"

namespace ensemble::sim {

namespace {

// A sequence of exactly `n` numbers.
bool ReadVector(yaml::MapReader& reader, yaml::Document& doc, std::string_view key, int n,
                double* out) {
  const auto node = reader.Child(key);
  if (!node) return false;
  const std::string what =
      "'" + reader.PathOf(key) + "' must be a list of " + std::to_string(n) + " numbers";
  if (!node->IsSequence() || static_cast<int>(node->size()) != n) {
    doc.AddError(*node, what);
    return false;
  }
  try {
    for (int i = 0; i < n; ++i) out[i] = (*node)[i].as<double>();
  } catch (const YAML::Exception&) {
    doc.AddError(*node, what);
    return false;
  }
  return true;
}

void ReadLight(yaml::Document& doc, const YAML::Node& node, const std::string& path, Light* light) {
  yaml::MapReader reader(doc, node, path);
  double dir[3];
  if (ReadVector(reader, doc, "direction", 3, dir)) {
    const Eigen::Vector3d d(dir[0], dir[1], dir[2]);
    if (d.norm() < 1e-9) {
      doc.AddErrorAt(path + ".direction", "'" + path + ".direction' must not be zero");
    } else {
      light->direction_to_light = d.normalized();
    }
  }
  reader.Optional("intensity", &light->intensity, "a number");
  reader.Finish();
}

void ReadOffset(yaml::Document& doc, const YAML::Node& node, const std::string& path,
                std::optional<CaptureOffset>* out) {
  yaml::MapReader reader(doc, node, path);
  CaptureOffset o;
  double t[2] = {0, 0};
  if (ReadVector(reader, doc, "translation_m", 2, t)) o.translation_m = Eigen::Vector2d(t[0], t[1]);
  double rotation_deg = 0;
  reader.Optional("rotation_deg", &rotation_deg, "a number (degrees about the vertical)");
  o.rotation_rad = rotation_deg * std::numbers::pi / 180.0;
  reader.Optional("time_offset_s", &o.offset_s, "a number of seconds in [-1, 1]");
  reader.Optional("speed", &o.speed, "a number (scenario seconds per take second)");
  o.lead_s = 1.0 + o.offset_s;
  reader.Finish();
  *out = o;
}

}  // namespace

Status ApplySceneSpec(std::string_view yaml_text, std::string_view source_name,
                      SimOptions* options) {
  yaml::Document doc(yaml_text, std::string(source_name));
  if (!doc.parsed()) return doc.ToStatus();
  if (!doc.root().IsDefined() || doc.root().IsNull())
    return Status::Ok();  // an empty spec: defaults
  SimOptions o = *options;
  yaml::MapReader top(doc, doc.root(), "");
  if (auto node = top.Child("rig")) {
    yaml::MapReader rig(doc, *node, "rig");
    rig.Optional("cameras", &o.rig.camera_count, "an integer");
    rig.Optional("radius_m", &o.rig.radius_m, "a number of metres");
    if (auto heights = rig.Child("heights_m")) {
      try {
        o.rig.heights_m = heights->as<std::vector<double>>();
      } catch (const YAML::Exception&) {
        doc.AddError(*heights, "'rig.heights_m' must be a list of numbers (metres)");
      }
    }
    double look_at[3];
    if (ReadVector(rig, doc, "look_at", 3, look_at))
      o.rig.look_at_in_world = Eigen::Vector3d(look_at[0], look_at[1], look_at[2]);
    rig.Optional("width", &o.rig.width_px, "an integer number of pixels");
    rig.Optional("height", &o.rig.height_px, "an integer number of pixels");
    rig.Optional("vertical_fov_deg", &o.rig.vertical_fov_deg, "a number of degrees");
    rig.Optional("k1", &o.rig.nominal_k1, "a number (radial distortion)");
    rig.Optional("seed", &o.rig.seed, "an integer");
    rig.Finish();
  }
  if (auto node = top.Child("image")) {
    yaml::MapReader image(doc, *node, "image");
    std::string format;
    if (image.Optional("pixel_format", &format, "a pixel format")) {
      if (auto f = PixelFormatFromName(format)) {
        o.pixel_format = *f;
      } else {
        doc.AddErrorAt("image.pixel_format", "'image.pixel_format' is '" + format +
                                                 "'; expected one of " +
                                                 SupportedPixelFormatNames());
      }
    }
    image.Optional("exposure", &o.look.exposure, "a number");
    image.Optional("read_noise_dn", &o.look.read_noise_dn, "a number of digital numbers");
    image.Optional("shot_noise", &o.look.shot_noise, "a number (fraction of the signal)");
    image.Optional("color_variation", &o.color_variation, "true or false");
    image.Finish();
  }
  if (auto node = top.Child("studio")) {
    yaml::MapReader studio(doc, *node, "studio");
    std::string backdrop;
    if (studio.Optional("backdrop", &backdrop, "uniform or green")) {
      if (backdrop == "uniform" || backdrop == "green") {
        o.look.backdrop = backdrop == "green" ? Backdrop::kChromaGreen : Backdrop::kUniform;
      } else {
        doc.AddErrorAt("studio.backdrop",
                       "'studio.backdrop' is '" + backdrop + "'; expected uniform or green");
      }
    }
    studio.Optional("backdrop_radius_m", &o.look.backdrop_radius_m, "a number of metres");
    studio.Optional("backdrop_height_m", &o.look.backdrop_height_m, "a number of metres");
    studio.Finish();
  }
  if (auto node = top.Child("lights")) {
    yaml::MapReader lights(doc, *node, "lights");
    lights.Optional("ambient", &o.look.ambient, "a number");
    if (auto key = lights.Child("key")) ReadLight(doc, *key, "lights.key", &o.look.key);
    if (auto fill = lights.Child("fill")) ReadLight(doc, *fill, "lights.fill", &o.look.fill);
    lights.Finish();
  }
  if (auto node = top.Child("separate")) {
    yaml::MapReader separate(doc, *node, "separate");
    if (auto a = separate.Child("A")) ReadOffset(doc, *a, "separate.A", &o.given_offsets[0]);
    if (auto b = separate.Child("B")) ReadOffset(doc, *b, "separate.B", &o.given_offsets[1]);
    separate.Finish();
  }
  top.Finish();
  ENSEMBLE_RETURN_IF_ERROR(doc.ToStatus());
  if (!(o.look.ambient >= 0 && o.look.key.intensity >= 0 && o.look.fill.intensity >= 0 &&
        o.look.exposure > 0 && o.look.read_noise_dn >= 0 && o.look.shot_noise >= 0 &&
        o.look.backdrop_radius_m > o.rig.radius_m && o.look.backdrop_height_m > 0)) {
    return InvalidArgument(
        std::string(source_name) +
        ": lights, exposure and noise must be non-negative, and the backdrop must lie "
        "outside the camera ring");
  }
  if (Status s = o.rig.Validate(); !s.ok())
    return s.WithContext(std::string(source_name) + ": rig");
  *options = o;
  return Status::Ok();
}

Status LoadSceneSpec(const std::string& path, SimOptions* options) {
  std::ifstream in(path);
  if (!in) return NotFound("cannot open scene spec '" + path + "'");
  std::ostringstream text;
  text << in.rdbuf();
  return ApplySceneSpec(text.str(), path, options);
}

}  // namespace ensemble::sim
