#include "core/studio_config.h"

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "core/yaml_reader.h"

namespace ensemble {

namespace {

template <typename Enum, std::size_t N>
struct EnumNames {
  std::pair<Enum, std::string_view> entries[N];

  std::string_view Name(Enum value) const {
    for (const auto& [e, name] : entries) {
      if (e == value) return name;
    }
    return "?";
  }
  std::optional<Enum> Parse(std::string_view name) const {
    for (const auto& [e, n] : entries) {
      if (n == name) return e;
    }
    return std::nullopt;
  }
  std::string List() const {
    std::string out;
    for (const auto& [e, name] : entries) {
      if (!out.empty()) out += ", ";
      out += name;
    }
    return out;
  }
};

constexpr EnumNames<TriggerMode, 3> kTriggerNames{{{TriggerMode::kSoftware, "software"},
                                                   {TriggerMode::kFreeRun, "free-run"},
                                                   {TriggerMode::kHardware, "hardware"}}};
constexpr EnumNames<CameraBackend, 3> kBackendNames{{{CameraBackend::kAravis, "aravis"},
                                                     {CameraBackend::kV4l2, "v4l2"},
                                                     {CameraBackend::kSim, "sim"}}};

template <typename Enum, std::size_t N>
void ReadEnum(yaml::MapReader& reader, yaml::Document& doc, std::string_view key,
              const EnumNames<Enum, N>& names, Enum* out, bool required) {
  std::string text;
  const std::string expected = "one of: " + names.List();
  const bool present =
      required ? reader.Required(key, &text, expected) : reader.Optional(key, &text, expected);
  if (!present) return;
  if (auto value = names.Parse(text)) {
    *out = *value;
  } else {
    doc.AddErrorAt(reader.PathOf(key),
                   "'" + reader.PathOf(key) + "' is '" + text + "'; expected " + expected);
  }
}

void ReadPixelFormat(yaml::MapReader& reader, yaml::Document& doc, PixelFormat* out) {
  std::string text;
  const std::string expected = "a pixel format: " + SupportedPixelFormatNames();
  if (!reader.Optional("pixel_format", &text, expected)) return;
  if (auto format = PixelFormatFromName(text)) {
    *out = *format;
  } else {
    doc.AddErrorAt(reader.PathOf("pixel_format"), "'" + reader.PathOf("pixel_format") + "' is '" +
                                                      text + "'; expected " + expected);
  }
}

CameraConfig ReadCamera(yaml::Document& doc, const YAML::Node& node, const std::string& path) {
  CameraConfig camera;
  yaml::MapReader reader(doc, node, path);
  if (!reader.valid()) {
    if (node.IsNull())
      doc.AddError(node, "'" + path + "' is empty; a camera needs at least an id and a backend");
    return camera;
  }
  int id = -1;
  if (reader.Required("id", &id, "an integer camera id in 0..65535")) {
    if (id < 0 || id > 65535) {
      doc.AddErrorAt(path + ".id", "'" + path + ".id' is " + std::to_string(id) +
                                       "; camera ids are integers in 0..65535");
    } else {
      camera.id = CameraId(static_cast<std::uint16_t>(id));
    }
  }
  ReadEnum(reader, doc, "backend", kBackendNames, &camera.backend, /*required=*/true);
  reader.Optional("address", &camera.address, "a string (device id, IP address or /dev path)");
  reader.Optional("width", &camera.width_px, "an integer width in pixels");
  reader.Optional("height", &camera.height_px, "an integer height in pixels");
  ReadPixelFormat(reader, doc, &camera.pixel_format);
  reader.Optional("exposure_us", &camera.exposure_us, "an integer exposure in microseconds");
  reader.Optional("gain_db", &camera.gain_db, "a number (gain in dB)");
  reader.Optional("packet_size", &camera.packet_size_bytes,
                  "an integer GigE Vision packet size in bytes (0: negotiate)");
  reader.Optional("packet_delay_ns", &camera.packet_delay_ns,
                  "an integer inter-packet delay in nanoseconds");
  reader.Finish();
  return camera;
}

bool IsEndpoint(const std::string& endpoint) {
  for (const char* scheme : {"inproc://", "ipc://", "tcp://"}) {
    const std::string s(scheme);
    if (endpoint.size() > s.size() && endpoint.compare(0, s.size(), s) == 0) return true;
  }
  return false;
}

std::string Number(double v) {
  std::ostringstream out;
  out << v;
  return out.str();
}

}  // namespace

std::string_view TriggerModeName(TriggerMode mode) {
  return kTriggerNames.Name(mode);
}
std::string_view CameraBackendName(CameraBackend backend) {
  return kBackendNames.Name(backend);
}

std::vector<ConfigProblem> StudioConfig::Problems() const {
  std::vector<ConfigProblem> problems;
  auto add = [&](std::string path, std::string message) {
    problems.push_back({std::move(path), std::move(message)});
  };
  if (studio.name.empty()) add("studio.name", "'studio.name' must not be empty");
  if (!(std::isfinite(studio.fps) && studio.fps > 0 && studio.fps <= 1000)) {
    add("studio.fps",
        "'studio.fps' is " + Number(studio.fps) + "; expected a rate in (0, 1000] Hz");
  }
  if (studio.assembly_deadline_ms < 1 || studio.assembly_deadline_ms > 10000) {
    add("studio.assembly_deadline_ms", "'studio.assembly_deadline_ms' is " +
                                           std::to_string(studio.assembly_deadline_ms) +
                                           "; expected 1..10000 ms");
  }
  if (studio.trigger_box.empty())
    add("studio.trigger_box", "'studio.trigger_box' must be a serial port path or 'sim'");
  if (cameras.empty()) add("cameras", "'cameras' is empty; a studio needs at least one camera");
  const double period_us = std::isfinite(studio.fps) && studio.fps > 0 ? 1e6 / studio.fps : 0;
  std::set<CameraId> ids;
  std::set<std::string> addresses;
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    const CameraConfig& c = cameras[i];
    const std::string path = "cameras[" + std::to_string(i) + "]";
    if (!ids.insert(c.id).second) {
      add(path + ".id", "'" + path + ".id' " + std::to_string(c.id.value()) +
                            " is used by another camera; ids must be unique");
    }
    if (c.backend != CameraBackend::kSim && c.address.empty()) {
      add(path + ".address", "'" + path + "' uses backend '" +
                                 std::string(CameraBackendName(c.backend)) +
                                 "' and needs an 'address' (device id, IP address or /dev path)");
    }
    if (!c.address.empty() && !addresses.insert(c.address).second) {
      add(path + ".address",
          "'" + path + ".address' '" + c.address + "' is used by another camera");
    }
    if (c.width_px < 1 || c.width_px > 16384 || c.height_px < 1 || c.height_px > 16384) {
      add(path + ".width", "'" + path + "' has size " + std::to_string(c.width_px) + "x" +
                               std::to_string(c.height_px) + "; expected 1..16384 per side");
    } else if (IsBayer(c.pixel_format) && (c.width_px % 2 != 0 || c.height_px % 2 != 0)) {
      add(path + ".width", "'" + path + "' is Bayer with an odd size " +
                               std::to_string(c.width_px) + "x" + std::to_string(c.height_px) +
                               "; Bayer images need even width and height");
    }
    if (c.exposure_us < 1 || (period_us > 0 && c.exposure_us > period_us)) {
      add(path + ".exposure_us",
          "'" + path + ".exposure_us' is " + std::to_string(c.exposure_us) + "; expected 1.." +
              std::to_string(static_cast<int>(period_us)) + " us (at most one frame period at " +
              Number(studio.fps) + " Hz)");
    }
    if (c.packet_size_bytes != 0 && (c.packet_size_bytes < 576 || c.packet_size_bytes > 16384)) {
      add(path + ".packet_size", "'" + path + ".packet_size' is " +
                                     std::to_string(c.packet_size_bytes) +
                                     "; expected 0 (negotiate) or 576..16384 bytes");
    }
    if (c.packet_delay_ns < 0 || c.packet_delay_ns > 10'000'000) {
      add(path + ".packet_delay_ns", "'" + path + ".packet_delay_ns' is " +
                                         std::to_string(c.packet_delay_ns) +
                                         "; expected 0..10000000 ns");
    }
    if (!(std::isfinite(c.gain_db) && c.gain_db >= 0 && c.gain_db <= 48)) {
      add(path + ".gain_db",
          "'" + path + ".gain_db' is " + Number(c.gain_db) + "; expected 0..48 dB");
    }
  }
  if (!IsEndpoint(transport.frames_endpoint)) {
    add("transport.frames",
        "'transport.frames' is '" + transport.frames_endpoint +
            "'; expected a ZeroMQ endpoint (inproc://NAME, ipc://PATH or tcp://HOST:PORT)");
  }
  if (!IsEndpoint(transport.health_endpoint)) {
    add("transport.health",
        "'transport.health' is '" + transport.health_endpoint +
            "'; expected a ZeroMQ endpoint (inproc://NAME, ipc://PATH or tcp://HOST:PORT)");
  }
  if (transport.frames_endpoint == transport.health_endpoint) {
    add("transport.health", "'transport.health' must differ from 'transport.frames'");
  }
  if (recording.dir.empty()) add("recording.dir", "'recording.dir' must not be empty");
  return problems;
}

Status StudioConfig::Validate() const {
  const auto problems = Problems();
  if (problems.empty()) return Status::Ok();
  std::string message;
  for (const auto& p : problems) {
    if (!message.empty()) message += "\n";
    message += p.message;
  }
  return InvalidArgument(message);
}

const CameraConfig* StudioConfig::FindCamera(CameraId id) const {
  for (const auto& c : cameras) {
    if (c.id == id) return &c;
  }
  return nullptr;
}

Result<StudioConfig> ParseStudioConfig(std::string_view yaml_text, std::string_view source_name) {
  yaml::Document doc(yaml_text, std::string(source_name));
  if (!doc.parsed()) return doc.ToStatus();
  StudioConfig config;
  const YAML::Node& root = doc.root();
  if (!root.IsDefined() || root.IsNull()) {
    return InvalidArgument(std::string(source_name) +
                           ": the config is empty; it needs at least a 'cameras' list (see "
                           "`ensemble config default` for a complete example)");
  }
  yaml::MapReader top(doc, root, "");
  if (!top.valid()) return doc.ToStatus();

  if (auto node = top.Child("studio")) {
    yaml::MapReader studio(doc, *node, "studio");
    studio.Optional("name", &config.studio.name, "a string");
    studio.Optional("fps", &config.studio.fps, "a number (frames per second)");
    ReadEnum(studio, doc, "trigger", kTriggerNames, &config.studio.trigger, /*required=*/false);
    studio.Optional("trigger_box", &config.studio.trigger_box,
                    "a serial port path (/dev/ttyACM0) or 'sim'");
    studio.Optional("assembly_deadline_ms", &config.studio.assembly_deadline_ms,
                    "an integer number of milliseconds");
    studio.Finish();
  }
  if (auto node = top.Child("cameras")) {
    if (!node->IsSequence()) {
      doc.AddError(*node, "'cameras' must be a list of cameras (each '- id: N\\n  backend: ...')");
    } else {
      for (std::size_t i = 0; i < node->size(); ++i) {
        const std::string path = "cameras[" + std::to_string(i) + "]";
        const YAML::Node item = (*node)[i];
        doc.Remember(path, item);
        config.cameras.push_back(ReadCamera(doc, item, path));
      }
    }
  } else {
    doc.AddError(root, "missing required key 'cameras' (a list of cameras)");
  }
  if (auto node = top.Child("transport")) {
    yaml::MapReader transport(doc, *node, "transport");
    transport.Optional("frames", &config.transport.frames_endpoint, "a ZeroMQ endpoint");
    transport.Optional("health", &config.transport.health_endpoint, "a ZeroMQ endpoint");
    transport.Finish();
  }
  if (auto node = top.Child("recording")) {
    yaml::MapReader recording(doc, *node, "recording");
    recording.Optional("dir", &config.recording.dir, "a directory path");
    recording.Finish();
  }
  top.Finish();
  // Value checks only make sense on a config whose structure was read without errors.
  if (doc.ok()) {
    for (const auto& problem : config.Problems()) doc.AddErrorAt(problem.key_path, problem.message);
  }
  ENSEMBLE_RETURN_IF_ERROR(doc.ToStatus());
  return config;
}

Result<StudioConfig> LoadStudioConfig(const std::string& path) {
  std::ifstream in(path);
  if (!in) {
    return NotFound("cannot open studio config '" + path +
                    "'; check the path, or write one with `ensemble config default > studio.yaml`");
  }
  std::ostringstream text;
  text << in.rdbuf();
  return ParseStudioConfig(text.str(), path);
}

std::string StudioConfigToYaml(const StudioConfig& config) {
  YAML::Emitter out;
  out << YAML::BeginMap;
  out << YAML::Key << "studio" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "name" << YAML::Value << config.studio.name;
  out << YAML::Key << "fps" << YAML::Value << config.studio.fps;
  out << YAML::Key << "trigger" << YAML::Value
      << std::string(TriggerModeName(config.studio.trigger));
  out << YAML::Key << "trigger_box" << YAML::Value << config.studio.trigger_box;
  out << YAML::Key << "assembly_deadline_ms" << YAML::Value << config.studio.assembly_deadline_ms;
  out << YAML::EndMap;
  out << YAML::Key << "cameras" << YAML::Value << YAML::BeginSeq;
  for (const auto& c : config.cameras) {
    out << YAML::Flow << YAML::BeginMap;
    out << YAML::Key << "id" << YAML::Value << static_cast<int>(c.id.value());
    out << YAML::Key << "backend" << YAML::Value << std::string(CameraBackendName(c.backend));
    out << YAML::Key << "address" << YAML::Value << c.address;
    out << YAML::Key << "width" << YAML::Value << c.width_px;
    out << YAML::Key << "height" << YAML::Value << c.height_px;
    out << YAML::Key << "pixel_format" << YAML::Value
        << std::string(PixelFormatName(c.pixel_format));
    out << YAML::Key << "exposure_us" << YAML::Value << c.exposure_us;
    out << YAML::Key << "gain_db" << YAML::Value << c.gain_db;
    if (c.packet_size_bytes != 0)
      out << YAML::Key << "packet_size" << YAML::Value << c.packet_size_bytes;
    if (c.packet_delay_ns != 0)
      out << YAML::Key << "packet_delay_ns" << YAML::Value << c.packet_delay_ns;
    out << YAML::EndMap;
  }
  out << YAML::EndSeq;
  out << YAML::Key << "transport" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "frames" << YAML::Value << config.transport.frames_endpoint;
  out << YAML::Key << "health" << YAML::Value << config.transport.health_endpoint;
  out << YAML::EndMap;
  out << YAML::Key << "recording" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "dir" << YAML::Value << config.recording.dir;
  out << YAML::EndMap;
  out << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

StudioConfig DefaultSimStudioConfig(int camera_count) {
  ENSEMBLE_CHECK(camera_count > 0 && camera_count <= 65536, "camera count ", camera_count);
  StudioConfig config;
  for (int i = 0; i < camera_count; ++i) {
    CameraConfig c;
    c.id = CameraId(static_cast<std::uint16_t>(i));
    c.backend = CameraBackend::kSim;
    c.address = "sim-" + std::to_string(i);
    config.cameras.push_back(c);
  }
  return config;
}

}  // namespace ensemble
