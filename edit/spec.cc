#include "edit/spec.h"

#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <optional>
#include <set>
#include <sstream>

#include "core/yaml_reader.h"

namespace ensemble::edit {

namespace {

namespace fs = std::filesystem;

constexpr double kRadPerDeg = std::numbers::pi / 180.0;

std::string Quoted(std::string_view s) {
  return "'" + std::string(s) + "'";
}

// The shortest text that reads back as `value`.
std::string Number(double value) {
  char buffer[64];
  const auto [end, ec] = std::to_chars(buffer, buffer + sizeof(buffer), value);
  return ec == std::errc() ? std::string(buffer, end) : std::to_string(value);
}

std::string FramesText(const TakeFrames& f) {
  return "[" + std::to_string(f.first) + ", " + std::to_string(f.last) + "]";
}

// `node` as a sequence of exactly `n` numbers (or integers, for T = int); false (with the error
// reported) when it is not.
template <typename T>
bool ListOf(yaml::Document& doc, const YAML::Node& node, const std::string& path, int n, T* out,
            std::string_view what) {
  const std::string message = "'" + path + "' must be " + std::string(what);
  if (!node.IsSequence() || static_cast<int>(node.size()) != n) {
    doc.AddError(node, message);
    return false;
  }
  try {
    for (int i = 0; i < n; ++i) {
      if (!node[i].IsScalar()) {
        doc.AddError(node, message);
        return false;
      }
      out[i] = node[i].as<T>();
    }
  } catch (const YAML::Exception&) {
    doc.AddError(node, message + ", got '" + YAML::Dump(node) + "'");
    return false;
  }
  return true;
}

// The same at `key` of `reader`; false when absent.
template <typename T>
bool ReadList(yaml::MapReader& reader, yaml::Document& doc, std::string_view key, int n, T* out,
              std::string_view what) {
  const auto node = reader.Child(key);
  return node && ListOf(doc, *node, reader.PathOf(key), n, out, what);
}

std::string ResolvePath(const std::string& base_dir, const std::string& path) {
  if (path.empty() || base_dir.empty() || fs::path(path).is_absolute()) return path;
  return (fs::path(base_dir) / path).lexically_normal().string();
}

// A non-empty path (required or not), resolved against the spec's directory.
void ReadPath(yaml::MapReader& reader, yaml::Document& doc, std::string_view key, bool required,
              const std::string& what, const std::string& base_dir, std::string* out) {
  std::string text;
  const bool present =
      required ? reader.Required(key, &text, what) : reader.Optional(key, &text, what);
  if (!present) return;
  if (text.empty()) {
    doc.AddErrorAt(reader.PathOf(key),
                   "'" + reader.PathOf(key) + "' is empty; give " + std::string(what));
    return;
  }
  *out = ResolvePath(base_dir, text);
}

void ReadTake(yaml::Document& doc, const YAML::Node& node, const std::string& path,
              const std::string& base_dir, TakeInputs* take) {
  yaml::MapReader reader(doc, node, path);
  if (!reader.valid()) return;
  const std::string t = take->actor;  // A or B: the take's name, for the examples
  ReadPath(
      reader, doc, "occupancy", true,
      "the directory of the take's per-frame occupancy (e.g. " + t + "/truth/occupancy/" + t + ")",
      base_dir, &take->occupancy_dir);
  ReadPath(reader, doc, "gaze", true,
           "the take's truth.json with per-frame eyes and gaze (e.g. " + t + "/truth/truth.json)",
           base_dir, &take->gaze_path);
  ReadPath(reader, doc, "meshes", false,
           "the directory of the take's per-frame meshes (e.g. " + t + "/truth/meshes/" + t + ")",
           base_dir, &take->meshes_dir);
  std::string actor;
  if (reader.Optional("actor", &actor, "the actor's name in truth.json (A or B)")) {
    if (actor.empty()) {
      doc.AddErrorAt(reader.PathOf("actor"), "'" + reader.PathOf("actor") +
                                                 "' is empty; give the actor's name in truth.json");
    } else {
      take->actor = actor;
    }
  }
  reader.Finish();
}

void ReadTakes(yaml::Document& doc, yaml::MapReader& top, const std::string& base_dir,
               EditSpec* spec) {
  const auto node = top.Child("takes");
  if (!node) {
    doc.AddError(doc.root(),
                 "missing required key 'takes': give takes A and B, each {occupancy: DIR, gaze: "
                 "truth.json, meshes: DIR}");
    return;
  }
  yaml::MapReader takes(doc, *node, "takes");
  if (!takes.valid()) return;
  spec->take_a.actor = "A";
  spec->take_b.actor = "B";
  for (const char* name : {"A", "B"}) {
    TakeInputs* take = name[0] == 'A' ? &spec->take_a : &spec->take_b;
    if (const auto t = takes.Child(name)) {
      if (t->IsMap()) {
        ReadTake(doc, *t, takes.PathOf(name), base_dir, take);
      } else {
        doc.AddError(*t, "'" + takes.PathOf(name) +
                             "' must be a mapping {occupancy: DIR, gaze: truth.json, meshes: DIR}");
      }
    } else {
      doc.AddError(*node, std::string("missing required key 'takes.") + name + "': give take " +
                              name + "'s {occupancy: DIR, gaze: truth.json, meshes: DIR}");
    }
  }
  takes.Finish();
}

void ReadBaseline(yaml::Document& doc, yaml::MapReader& top, FloorTransform* baseline) {
  const auto node = top.Child("baseline");
  if (!node) return;
  yaml::MapReader reader(doc, *node, "baseline");
  double yaw_deg = 0;
  if (reader.Optional("yaw_deg", &yaw_deg, "a number of degrees (counter-clockwise from above)")) {
    if (std::isfinite(yaw_deg)) {
      baseline->yaw_rad = yaw_deg * kRadPerDeg;
    } else {
      doc.AddErrorAt("baseline.yaw_deg", "'baseline.yaw_deg' must be a finite number of degrees");
    }
  }
  double t[2];
  if (ReadList(reader, doc, "translation_m", 2, t, "a list [x, y] of metres on the floor")) {
    baseline->translation_m = Eigen::Vector2d(t[0], t[1]);
  }
  double pivot[2];
  if (ReadList(reader, doc, "pivot_m", 2, pivot,
               "a list [x, y] of metres: the point of B's take the yaw turns about")) {
    baseline->pivot_on_floor = Eigen::Vector2d(pivot[0], pivot[1]);
  }
  if (!baseline->translation_m.allFinite() || !baseline->pivot_on_floor.allFinite()) {
    doc.AddErrorAt("baseline", "'baseline' translation_m and pivot_m must be finite");
  }
  reader.Finish();
}

// The fields of `node` given, over `space` (the defaults).
void ReadSearch(yaml::Document& doc, const YAML::Node& node, const std::string& path,
                PlacementSpace* space) {
  yaml::MapReader reader(doc, node, path);
  double r[3];
  if (ReadList(reader, doc, "distance_m", 3, r,
               "a list [min, max, step] of metres (between the actors' roots)")) {
    space->distance_m = {r[0], r[1], r[2]};
  }
  if (ReadList(reader, doc, "theta_a_deg", 3, r,
               "a list [min, max, step] of degrees (A's facing against the line to B)")) {
    space->theta_a_rad = {r[0] * kRadPerDeg, r[1] * kRadPerDeg, r[2] * kRadPerDeg};
  }
  if (ReadList(reader, doc, "theta_b_deg", 3, r,
               "a list [min, max, step] of degrees (B's facing against the line to A)")) {
    space->theta_b_rad = {r[0] * kRadPerDeg, r[1] * kRadPerDeg, r[2] * kRadPerDeg};
  }
  reader.Optional("levels", &space->levels, "an integer number of coarse-to-fine levels (1..10)");
  reader.Finish();
}

void ReadWeights(yaml::Document& doc, yaml::MapReader& top, EditWeights* w) {
  const auto node = top.Child("weights");
  if (!node) return;
  yaml::MapReader reader(doc, *node, "weights");
  reader.Optional("lambda", &w->lambda, "a number (rotation against translation)");
  reader.Optional("delta", &w->delta, "a number (acceleration against speed)");
  reader.Optional("alpha", &w->alpha, "a number (steepness of the speed weights)");
  reader.Optional("v_k_m_per_frame", &w->v_k_m_per_frame, "a number of metres per frame");
  reader.Optional("r_k_rad_per_frame", &w->r_k_rad_per_frame, "a number of radians per frame");
  reader.Optional("heading_step_deg", &w->heading_step_deg, "a number of degrees");
  reader.Optional("prior", &w->prior, "a number (per square metre)");
  reader.Optional("gaze", &w->gaze, "a number (per square radian)");
  reader.Optional("contact_moment", &w->contact_moment, "a number (per square frame)");
  reader.Optional("grip", &w->grip, "a number (per square metre)");
  reader.Finish();
  if (reader.valid()) {
    if (Status s = w->Validate(); !s.ok()) doc.AddErrorAt("weights", "weights: " + s.message());
  }
}

// A list of part names: a sequence of distinct, non-empty strings.
void ReadNames(yaml::Document& doc, yaml::MapReader& reader, std::string_view key,
               const std::string& segment, std::vector<std::string>* out, bool* given) {
  const auto node = reader.Child(key);
  if (!node) return;
  const std::string path = reader.PathOf(key);
  if (!node->IsSequence()) {
    doc.AddError(*node,
                 segment + ": '" + path + "' must be a list of part names, e.g. [right_hand]");
    return;
  }
  *given = true;
  std::set<std::string> seen;
  for (const YAML::Node& item : *node) {
    if (!item.IsScalar() || item.Scalar().empty()) {
      doc.AddError(item, segment + ": '" + path + "' must list part names (strings)");
      continue;
    }
    if (!seen.insert(item.Scalar()).second) {
      doc.AddError(item, segment + ": '" + path + "' lists '" + item.Scalar() +
                             "' twice; list each part once");
      continue;
    }
    out->push_back(item.Scalar());
  }
  if (node->size() == 0) {
    doc.AddError(*node,
                 segment + ": '" + path + "' is empty" +
                     (key == "parts" ? std::string(": it selects no voxel; name the parts, or omit "
                                                   "the key for the whole body")
                                     : std::string(": it excludes nothing; name the parts to "
                                                   "exclude, or omit the key for the whole body")));
  }
}

void ReadInterest(yaml::Document& doc, const YAML::Node& node, const std::string& path,
                  const std::string& segment, InterestByName* interest) {
  yaml::MapReader reader(doc, node, path);
  if (!reader.valid()) return;
  bool parts = false, except = false;
  ReadNames(doc, reader, "parts", segment, &interest->parts, &parts);
  ReadNames(doc, reader, "parts_except", segment, &interest->parts_except, &except);
  if (parts && except) {
    doc.AddError(node, segment + ": '" + path +
                           "' gives both parts and parts_except; give one (parts: the parts to "
                           "keep, parts_except: every part but these)");
  }
  reader.Finish();
}

void ReadTolerances(yaml::Document& doc, const YAML::Node& node, const std::string& path,
                    const std::string& segment, InteractionTolerances* t) {
  yaml::MapReader reader(doc, node, path);
  reader.Optional("same_time_frames", &t->same_time_frames, "an integer number of frames");
  reader.Optional("contact_voxels", &t->contact_voxels, "an integer number of voxels (0..8)");
  reader.Optional("augmented_no_contact", &t->augmented_no_contact, "true or false");
  std::string pairs;
  if (reader.Optional("pairs", &pairs, "spatial or simultaneous")) {
    if (pairs == "spatial") {
      t->pairs = ContactPairs::kSpatial;
    } else if (pairs == "simultaneous") {
      t->pairs = ContactPairs::kSimultaneous;
    } else {
      doc.AddErrorAt(reader.PathOf("pairs"), segment + ": '" + reader.PathOf("pairs") + "' is '" +
                                                 pairs + "'; expected spatial or simultaneous");
    }
  }
  reader.Finish();
  if (reader.valid()) {
    if (Status s = t->Validate(); !s.ok()) {
      doc.AddErrorAt(path, segment + ": " + path + ": " + s.message());
    }
  }
}

// frames_A / frames_B: [first, last], inclusive; false when missing or invalid.
bool ReadFrames(yaml::Document& doc, yaml::MapReader& reader, const YAML::Node& segment_node,
                std::string_view key, const std::string& segment, TakeFrames* frames) {
  const std::string path = reader.PathOf(key);
  const auto node = reader.Child(key);
  if (!node) {
    doc.AddError(segment_node, segment + ": missing required key '" + path +
                                   "': give [first, last], the take's frames (inclusive)");
    return false;
  }
  int f[2];
  if (!ListOf(doc, *node, path, 2, f,
              "a list [first, last] of the take's frame indices (inclusive)")) {
    return false;
  }
  frames->first = f[0];
  frames->last = f[1];
  bool ok = true;
  if (f[0] < 0 || f[1] < 0) {
    doc.AddErrorAt(path, segment + ": '" + path + "' is " + FramesText(*frames) +
                             "; frame indices start at 0");
    ok = false;
  }
  if (f[0] > f[1]) {
    doc.AddErrorAt(path, segment + ": '" + path + "' is " + FramesText(*frames) +
                             ": the first frame is after the last; give [first, last]");
    ok = false;
  }
  return ok;
}

struct SegmentRead {
  KeySegmentEdit edit;
  std::string path;   // key_segments[i]
  std::string label;  // "key segment 'name'" or "key_segments[i]"
  bool frames_ok[2] = {false, false};
  bool named = false;
};

SegmentRead ReadSegment(yaml::Document& doc, const YAML::Node& node, int index,
                        const PlacementSpace& default_search) {
  SegmentRead s;
  s.path = "key_segments[" + std::to_string(index) + "]";
  s.label = s.path;
  s.edit.name = s.path;
  s.edit.search = default_search;
  yaml::MapReader reader(doc, node, s.path);
  if (!reader.valid()) {
    if (node.IsNull())
      doc.AddError(node, s.path + " is empty; a key segment needs type and frames");
    return s;
  }
  std::string name;
  if (reader.Optional("name", &name, "a name (text)")) {
    if (name.empty()) {
      doc.AddErrorAt(s.path + ".name", s.path + ": 'name' is empty; give a name or omit the key");
    } else {
      s.edit.name = name;
      s.label = "key segment '" + name + "' (" + s.path + ")";
      s.named = true;
    }
  }
  std::string type;
  if (reader.Required("type", &type, "an interaction type (\"0&0b\", contact, punch, ...)")) {
    if (const Result<InteractionRoles> roles = ParseInteraction(type); roles.ok()) {
      s.edit.constraints.type = roles->type;
      s.edit.constraints.b_first = roles->b_first;
    } else {
      doc.AddErrorAt(s.path + ".type", s.label + ": " + roles.status().message());
    }
  }
  s.frames_ok[0] = ReadFrames(doc, reader, node, "frames_A", s.label, &s.edit.frames_a);
  s.frames_ok[1] = ReadFrames(doc, reader, node, "frames_B", s.label, &s.edit.frames_b);
  if (const auto n = reader.Child("interest_A")) {
    ReadInterest(doc, *n, reader.PathOf("interest_A"), s.label, &s.edit.interest_a);
  }
  if (const auto n = reader.Child("interest_B")) {
    ReadInterest(doc, *n, reader.PathOf("interest_B"), s.label, &s.edit.interest_b);
  }
  if (const auto n = reader.Child("never_touch")) {
    const std::string path = reader.PathOf("never_touch");
    if (!n->IsSequence()) {
      doc.AddError(*n, s.label + ": '" + path +
                           "' must be a list of pairs {A: {parts_except: [...]}, B: {...}}");
    } else {
      for (std::size_t i = 0; i < n->size(); ++i) {
        const std::string pair_path = path + "[" + std::to_string(i) + "]";
        yaml::MapReader pair(doc, (*n)[i], pair_path);
        if (!pair.valid()) {
          doc.AddError((*n)[i], s.label + ": '" + pair_path + "' must be a pair {A: ..., B: ...}");
          continue;
        }
        InterestByName a, b;
        for (const char* side : {"A", "B"}) {
          if (const auto v = pair.Child(side)) {
            ReadInterest(doc, *v, pair.PathOf(side), s.label, side[0] == 'A' ? &a : &b);
          } else {
            doc.AddError((*n)[i], s.label + ": missing key '" + pair.PathOf(side) + "': give " +
                                      side + "'s interest volume ({} for the whole body)");
          }
        }
        pair.Finish();
        s.edit.never_touch.emplace_back(std::move(a), std::move(b));
      }
    }
  }
  for (int take = 0; take < 2; ++take) {
    const char* key = take == 0 ? "contact_frame_A" : "contact_frame_B";
    int* frame = take == 0 ? &s.edit.contact_frame_a : &s.edit.contact_frame_b;
    if (!reader.Optional(key, frame, "a frame number of the take")) continue;
    const TakeFrames& range = take == 0 ? s.edit.frames_a : s.edit.frames_b;
    if (s.frames_ok[take] && (*frame < range.first || *frame > range.last)) {
      doc.AddErrorAt(reader.PathOf(key), s.label + ": " + key + " " + std::to_string(*frame) +
                                             " lies outside the segment's frames " +
                                             FramesText(range));
    }
  }
  reader.Optional("mutual_visibility", &s.edit.constraints.mutual_visibility, "true or false");
  for (const char* key : {"visible_A", "visible_B"}) {
    if (const auto n = reader.Child(key)) {
      ReadInterest(doc, *n, reader.PathOf(key), s.label,
                   key[8] == 'A' ? &s.edit.visible_a : &s.edit.visible_b);
    }
  }
  if (const auto n = reader.Child("gaze_cone")) {
    yaml::MapReader cone(doc, *n, reader.PathOf("gaze_cone"));
    KeySegmentSpec& c = s.edit.constraints;
    cone.Optional("aperture_deg", &c.cone_aperture_deg, "a number of degrees (full aperture)");
    cone.Optional("height_m", &c.cone_height_m, "a number of metres");
    cone.Finish();
    if (cone.valid() && !(c.cone_aperture_deg > 0 && c.cone_aperture_deg < 180 &&
                          c.cone_height_m > 0 && std::isfinite(c.cone_height_m))) {
      doc.AddErrorAt(reader.PathOf("gaze_cone"),
                     s.label + ": gaze_cone needs 0 < aperture_deg < 180 and height_m > 0");
    }
  }
  if (const auto n = reader.Child("tolerances")) {
    ReadTolerances(doc, *n, reader.PathOf("tolerances"), s.label, &s.edit.constraints.tolerances);
  }
  if (const auto n = reader.Child("search")) {
    ReadSearch(doc, *n, reader.PathOf("search"), &s.edit.search);
    if (Status st = s.edit.search.Validate(); !st.ok()) {
      doc.AddErrorAt(reader.PathOf("search"),
                     s.label + ": search (over the top-level defaults): " + st.message());
    }
  }
  reader.Finish();
  return s;
}

// Key segments in order in each take, sharing at most a boundary frame.
void CheckOrder(yaml::Document& doc, const std::vector<SegmentRead>& segments) {
  for (int take = 0; take < 2; ++take) {
    const char* key = take == 0 ? "frames_A" : "frames_B";
    const SegmentRead* previous = nullptr;
    for (const SegmentRead& s : segments) {
      if (!s.frames_ok[take]) continue;
      const TakeFrames& f = take == 0 ? s.edit.frames_a : s.edit.frames_b;
      if (previous != nullptr) {
        const TakeFrames& p = take == 0 ? previous->edit.frames_a : previous->edit.frames_b;
        if (f.first < p.first) {
          doc.AddErrorAt(s.path + "." + key,
                         s.label + ": " + key + " " + FramesText(f) + " starts before " +
                             previous->label + " (" + key + " " + FramesText(p) +
                             "): list the key segments in the order of their frames");
        } else if (f.first < p.last) {
          doc.AddErrorAt(s.path + "." + key,
                         s.label + ": " + key + " " + FramesText(f) + " overlaps " +
                             previous->label + " (" + key + " " + FramesText(p) +
                             "): key segments may share only their boundary frame; start at " +
                             std::to_string(p.last) + " or later");
        }
      }
      previous = &s;
    }
  }
}

}  // namespace

Status EditWeights::Validate() const {
  const std::pair<double, const char*> non_negative[] = {
      {lambda, "lambda"}, {delta, "delta"}, {alpha, "alpha"},
      {prior, "prior"},   {gaze, "gaze"},   {contact_moment, "contact_moment"},
      {grip, "grip"}};
  for (const auto& [value, name] : non_negative) {
    if (!(std::isfinite(value) && value >= 0)) {
      return InvalidArgument(std::string(name) + " must be a finite number >= 0, got " +
                             Number(value));
    }
  }
  const std::pair<double, const char*> positive[] = {{v_k_m_per_frame, "v_k_m_per_frame"},
                                                     {r_k_rad_per_frame, "r_k_rad_per_frame"}};
  for (const auto& [value, name] : positive) {
    if (!(std::isfinite(value) && value > 0)) {
      return InvalidArgument(std::string(name) + " must be a finite number > 0, got " +
                             Number(value));
    }
  }
  if (!(heading_step_deg >= 0.01 && heading_step_deg <= 180)) {
    return InvalidArgument("heading_step_deg must be in [0.01, 180] degrees, got " +
                           Number(heading_step_deg));
  }
  return Status::Ok();
}

Result<InterestVolume> ResolveInterestByName(
    const InterestByName& names, const std::map<std::string, std::uint8_t>& part_labels) {
  auto known = [&] {
    std::string out;
    for (const auto& [name, label] : part_labels) out += (out.empty() ? "" : ", ") + name;
    return out;
  };
  InterestVolume volume;
  if (!names.parts.empty() && !names.parts_except.empty()) {
    return InvalidArgument("an interest volume gives both parts and parts_except; give one");
  }
  for (const std::string& name : names.parts.empty() ? names.parts_except : names.parts) {
    const auto it = part_labels.find(name);
    if (it == part_labels.end()) {
      return InvalidArgument("unknown part " + Quoted(name) + "; the take's parts are " + known());
    }
    volume.part_labels.insert(it->second);
  }
  if (!names.parts_except.empty()) {
    std::set<std::uint8_t> keep;
    for (const auto& [name, label] : part_labels) {
      if (!volume.part_labels.contains(label)) keep.insert(label);
    }
    if (keep.empty()) {
      return InvalidArgument("parts_except excludes every part of the take: nothing is left");
    }
    volume.part_labels = std::move(keep);
  }
  return volume;
}

Result<EditSpec> ParseEditSpec(const std::string& yaml_text, const std::string& source_name,
                               const std::string& base_dir) {
  yaml::Document doc(yaml_text, source_name);
  if (!doc.parsed()) return doc.ToStatus();
  if (!doc.root().IsDefined() || doc.root().IsNull()) {
    return InvalidArgument(source_name +
                           ": the edit spec is empty; it needs takes A and B and key_segments");
  }
  EditSpec spec;
  spec.source = source_name;
  yaml::MapReader top(doc, doc.root(), "");
  if (!top.valid()) return doc.ToStatus();
  ReadTakes(doc, top, base_dir, &spec);
  ReadBaseline(doc, top, &spec.baseline_b);
  PlacementSpace default_search;
  if (const auto node = top.Child("search")) {
    ReadSearch(doc, *node, "search", &default_search);
    if (Status s = default_search.Validate(); !s.ok()) {
      doc.AddErrorAt("search", "search: " + s.message());
    }
  }
  ReadWeights(doc, top, &spec.weights);
  std::vector<SegmentRead> segments;
  if (const auto node = top.Child("key_segments")) {
    if (!node->IsSequence() || node->size() == 0) {
      doc.AddError(*node,
                   "'key_segments' must be a non-empty list of key segments {name, type, "
                   "frames_A, frames_B, interest_A, interest_B, ...}");
    } else {
      for (std::size_t i = 0; i < node->size(); ++i) {
        segments.push_back(ReadSegment(doc, (*node)[i], static_cast<int>(i), default_search));
      }
    }
  } else {
    doc.AddError(doc.root(),
                 "missing required key 'key_segments': list the key segments {name, type, "
                 "frames_A, frames_B, ...}");
  }
  top.Finish();
  std::map<std::string, const SegmentRead*> by_name;
  for (const SegmentRead& s : segments) {
    if (!s.named) continue;
    const auto [it, inserted] = by_name.try_emplace(s.edit.name, &s);
    if (!inserted) {
      doc.AddErrorAt(s.path + ".name", s.path + ": the name " + Quoted(s.edit.name) +
                                           " is already used by " + it->second->path +
                                           "; give each key segment its own name");
    }
  }
  CheckOrder(doc, segments);
  ENSEMBLE_RETURN_IF_ERROR(doc.ToStatus());
  for (SegmentRead& s : segments) spec.key_segments.push_back(std::move(s.edit));
  return spec;
}

Result<EditSpec> ReadEditSpec(const std::string& path) {
  std::ifstream in(path);
  if (!in) return NotFound("cannot open edit spec '" + path + "'");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return IoError("cannot read edit spec '" + path + "'");
  return ParseEditSpec(text.str(), path, fs::path(path).parent_path().string());
}

}  // namespace ensemble::edit
