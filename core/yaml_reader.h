// Strict reading of YAML documents into options structs: unknown keys, wrong types, missing
// required keys and duplicates are collected with their file:line:column, so that a user sees
// every mistake at once. Used by every config and spec loader.
#pragma once

#include <initializer_list>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <yaml-cpp/yaml.h>

#include "core/status.h"

namespace ensemble::yaml {

// Where a key or value sits in the source text.
struct Location {
  int line = 0;    // 1-based; 0 when unknown
  int column = 0;  // 1-based
};

// Collects errors for one document.
class Document {
 public:
  // Parses `text`; a syntax error becomes the first error.
  Document(std::string_view text, std::string source_name);

  const YAML::Node& root() const { return root_; }
  bool parsed() const { return parsed_; }

  void AddError(const YAML::Node& at, const std::string& message);
  void AddError(Location at, const std::string& message);
  // Remembers where `key_path` was defined, for semantic errors found after parsing.
  void Remember(const std::string& key_path, const YAML::Node& value);
  Location Find(const std::string& key_path) const;
  // An error at the location of `key_path` (or without a line when it was never read).
  void AddErrorAt(const std::string& key_path, const std::string& message);

  bool ok() const { return errors_.empty(); }
  // InvalidArgument with every error, one per line, or OK.
  Status ToStatus() const;
  const std::string& source_name() const { return source_name_; }

 private:
  std::string source_name_;
  YAML::Node root_;
  bool parsed_ = false;
  std::vector<std::string> errors_;
  std::map<std::string, Location> locations_;
};

// Reads the keys of one mapping node. Construct it, read each key, then call Finish(), which
// reports the keys that were present but never read, with a suggestion for near misses.
class MapReader {
 public:
  MapReader(Document& doc, const YAML::Node& node, std::string path);

  bool valid() const { return valid_; }
  bool Has(std::string_view key) const;

  // Reads a scalar into `out` when present; `out` keeps its default when absent.
  // `expected` describes the type for the error message ("an integer", "a number").
  template <typename T>
  bool Optional(std::string_view key, T* out, std::string_view expected);
  template <typename T>
  bool Required(std::string_view key, T* out, std::string_view expected);

  // A child node (map or sequence) when present; marks the key as read.
  std::optional<YAML::Node> Child(std::string_view key);
  // The key path of a child ("cameras[2]" + ".width").
  std::string PathOf(std::string_view key) const;

  void Finish();

 private:
  template <typename T>
  bool Read(std::string_view key, T* out, std::string_view expected, bool required);

  Document& doc_;
  YAML::Node node_;
  std::string path_;
  bool valid_ = false;
  std::vector<std::string> read_keys_;
};

template <typename T>
bool MapReader::Optional(std::string_view key, T* out, std::string_view expected) {
  return Read(key, out, expected, /*required=*/false);
}
template <typename T>
bool MapReader::Required(std::string_view key, T* out, std::string_view expected) {
  return Read(key, out, expected, /*required=*/true);
}

template <typename T>
bool MapReader::Read(std::string_view key, T* out, std::string_view expected, bool required) {
  read_keys_.emplace_back(key);
  if (!valid_) return false;
  const YAML::Node value = std::as_const(node_)[std::string(key)];
  if (!value.IsDefined() || value.IsNull()) {
    if (required)
      doc_.AddError(node_,
                    "missing required key '" + PathOf(key) + "' (" + std::string(expected) + ")");
    return false;
  }
  doc_.Remember(PathOf(key), value);
  if (!value.IsScalar()) {
    doc_.AddError(value, "'" + PathOf(key) + "' must be " + std::string(expected));
    return false;
  }
  try {
    *out = value.as<T>();
  } catch (const YAML::Exception&) {
    doc_.AddError(value, "'" + PathOf(key) + "' must be " + std::string(expected) + ", got '" +
                             value.Scalar() + "'");
    return false;
  }
  return true;
}

// Edit distance, for "did you mean" suggestions.
int EditDistance(std::string_view a, std::string_view b);

}  // namespace ensemble::yaml
