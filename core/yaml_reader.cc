#include "core/yaml_reader.h"

#include <algorithm>
#include <set>
#include <utility>

namespace ensemble::yaml {

namespace {
Location LocationOf(const YAML::Node& node) {
  const YAML::Mark mark = node.Mark();
  if (mark.is_null()) return {};
  return {mark.line + 1, mark.column + 1};
}
}  // namespace

Document::Document(std::string_view text, std::string source_name)
    : source_name_(std::move(source_name)) {
  try {
    root_ = YAML::Load(std::string(text));
    parsed_ = true;
  } catch (const YAML::ParserException& e) {
    AddError(Location{e.mark.line + 1, e.mark.column + 1}, "YAML syntax error: " + e.msg);
  } catch (const YAML::Exception& e) {
    AddError(Location{}, std::string("cannot read YAML: ") + e.what());
  }
}

void Document::AddError(const YAML::Node& at, const std::string& message) {
  AddError(LocationOf(at), message);
}

void Document::AddError(Location at, const std::string& message) {
  std::string prefix = source_name_;
  if (at.line > 0) prefix += ":" + std::to_string(at.line) + ":" + std::to_string(at.column);
  errors_.push_back(prefix + ": " + message);
}

void Document::Remember(const std::string& key_path, const YAML::Node& value) {
  locations_[key_path] = LocationOf(value);
}

Location Document::Find(const std::string& key_path) const {
  // The closest remembered ancestor: "cameras[2].width" falls back to "cameras[2]".
  std::string path = key_path;
  while (!path.empty()) {
    if (auto it = locations_.find(path); it != locations_.end()) return it->second;
    const auto cut = path.find_last_of(".[");
    if (cut == std::string::npos) break;
    path.resize(cut);
  }
  return {};
}

void Document::AddErrorAt(const std::string& key_path, const std::string& message) {
  AddError(Find(key_path), message);
}

Status Document::ToStatus() const {
  if (errors_.empty()) return Status::Ok();
  std::string message;
  for (const auto& e : errors_) {
    if (!message.empty()) message += "\n";
    message += e;
  }
  return InvalidArgument(message);
}

MapReader::MapReader(Document& doc, const YAML::Node& node, std::string path)
    : doc_(doc), node_(node), path_(std::move(path)) {
  if (!node.IsDefined() || node.IsNull()) {
    valid_ = false;
    return;
  }
  if (!node.IsMap()) {
    doc_.AddError(node, "'" + (path_.empty() ? std::string("the document") : path_) +
                            "' must be a mapping of keys to values");
    return;
  }
  valid_ = true;
  doc_.Remember(path_, node);
  std::set<std::string> seen;
  for (const auto& kv : node) {
    const std::string key = kv.first.Scalar();
    if (!seen.insert(key).second) doc_.AddError(kv.first, "duplicate key '" + PathOf(key) + "'");
  }
}

bool MapReader::Has(std::string_view key) const {
  return valid_ && std::as_const(node_)[std::string(key)].IsDefined();
}

std::optional<YAML::Node> MapReader::Child(std::string_view key) {
  read_keys_.emplace_back(key);
  if (!valid_) return std::nullopt;
  YAML::Node value = std::as_const(node_)[std::string(key)];
  if (!value.IsDefined() || value.IsNull()) return std::nullopt;
  doc_.Remember(PathOf(key), value);
  return value;
}

std::string MapReader::PathOf(std::string_view key) const {
  return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
}

void MapReader::Finish() {
  if (!valid_) return;
  for (const auto& kv : node_) {
    const std::string key = kv.first.Scalar();
    if (std::find(read_keys_.begin(), read_keys_.end(), key) != read_keys_.end()) continue;
    std::string message = "unknown key '" + PathOf(key) + "'";
    std::string best;
    int best_distance = 3;
    std::string expected;
    for (const auto& k : read_keys_) {
      if (!expected.empty()) expected += ", ";
      expected += k;
      // A near miss, or a known key missing its unit suffix ("exposure" for "exposure_us").
      const bool prefix = key.size() >= 3 && k.rfind(key, 0) == 0;
      const int d = prefix ? 1 : EditDistance(key, k);
      if (d < best_distance) {
        best_distance = d;
        best = k;
      }
    }
    if (!best.empty()) message += " (did you mean '" + best + "'?)";
    message += "; expected one of: " + expected;
    doc_.AddError(kv.first, message);
  }
}

int EditDistance(std::string_view a, std::string_view b) {
  std::vector<int> prev(b.size() + 1), cur(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) prev[j] = static_cast<int>(j);
  for (std::size_t i = 1; i <= a.size(); ++i) {
    cur[0] = static_cast<int>(i);
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const int substitution = prev[j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1);
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, substitution});
    }
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

}  // namespace ensemble::yaml
