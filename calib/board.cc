#include "calib/board.h"

#include <cmath>
#include <fstream>
#include <sstream>

#include <opencv2/aruco/dictionary.hpp>

#include "core/yaml_reader.h"

namespace ensemble::calib {

namespace {

struct NamedDictionary {
  const char* name;
  int id;
};

// OpenCV 4.6's predefined dictionaries (cv::aruco::PREDEFINED_DICTIONARY_NAME).
constexpr NamedDictionary kDictionaries[] = {
    {"DICT_4X4_50", cv::aruco::DICT_4X4_50},
    {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
    {"DICT_4X4_250", cv::aruco::DICT_4X4_250},
    {"DICT_4X4_1000", cv::aruco::DICT_4X4_1000},
    {"DICT_5X5_50", cv::aruco::DICT_5X5_50},
    {"DICT_5X5_100", cv::aruco::DICT_5X5_100},
    {"DICT_5X5_250", cv::aruco::DICT_5X5_250},
    {"DICT_5X5_1000", cv::aruco::DICT_5X5_1000},
    {"DICT_6X6_50", cv::aruco::DICT_6X6_50},
    {"DICT_6X6_100", cv::aruco::DICT_6X6_100},
    {"DICT_6X6_250", cv::aruco::DICT_6X6_250},
    {"DICT_6X6_1000", cv::aruco::DICT_6X6_1000},
    {"DICT_7X7_50", cv::aruco::DICT_7X7_50},
    {"DICT_7X7_100", cv::aruco::DICT_7X7_100},
    {"DICT_7X7_250", cv::aruco::DICT_7X7_250},
    {"DICT_7X7_1000", cv::aruco::DICT_7X7_1000},
    {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL},
    {"DICT_APRILTAG_16h5", cv::aruco::DICT_APRILTAG_16h5},
    {"DICT_APRILTAG_25h9", cv::aruco::DICT_APRILTAG_25h9},
    {"DICT_APRILTAG_36h10", cv::aruco::DICT_APRILTAG_36h10},
    {"DICT_APRILTAG_36h11", cv::aruco::DICT_APRILTAG_36h11},
};

std::string DictionaryNames() {
  std::string out;
  for (const auto& d : kDictionaries) out += (out.empty() ? "" : ", ") + std::string(d.name);
  return out;
}

}  // namespace

std::string BoardTypeName(BoardType type) {
  return type == BoardType::kCharuco ? "charuco" : "chessboard";
}

Status BoardSpec::Validate() const {
  if (rows < 3 || cols < 3 || rows > 100 || cols > 100) {
    return InvalidArgument("rows and cols count squares and must be 3..100 (got " +
                           std::to_string(rows) + " x " + std::to_string(cols) + ")");
  }
  if (!(square_m > 0 && square_m < 10)) {
    return InvalidArgument("square_m is the side of a square in metres and must be in (0, 10)");
  }
  if (!(thickness_m >= 0 && thickness_m < 0.5)) {
    return InvalidArgument("thickness_m must be in [0, 0.5) m");
  }
  if (type == BoardType::kChessboard && (rows + cols) % 2 == 0) {
    return InvalidArgument(
        "a chessboard of " + std::to_string(rows) + " x " + std::to_string(cols) +
        " squares looks the same turned round, so its corners could be "
        "numbered from either end: use one odd and one even count (e.g. 7 x 10)");
  }
  if (type == BoardType::kCharuco) {
    if (rows % 2 == 0) {
      return InvalidArgument("rows is " + std::to_string(rows) +
                             ": OpenCV 4.6's ChArUco layout needs an odd number of rows "
                             "(print a board with one row more or less)");
    }
    if (!(marker_m > 0 && marker_m < square_m)) {
      return InvalidArgument("marker_m must be in (0, square_m): the marker sits inside a square");
    }
    if (!DictionaryId().ok()) {
      return InvalidArgument("dictionary '" + dictionary + "' is not one of " + DictionaryNames());
    }
    const int markers = rows * cols / 2;
    const auto dict = cv::aruco::getPredefinedDictionary(DictionaryId().value());
    if (markers > dict->bytesList.rows) {
      return InvalidArgument("the board needs " + std::to_string(markers) + " markers but " +
                             dictionary + " has only " + std::to_string(dict->bytesList.rows));
    }
  }
  return Status::Ok();
}

std::vector<Eigen::Vector3d> BoardSpec::CornersInBoard() const {
  std::vector<Eigen::Vector3d> corners;
  corners.reserve(corner_count());
  for (int r = 1; r < rows; ++r) {
    for (int c = 1; c < cols; ++c) corners.emplace_back(c * square_m, r * square_m, 0.0);
  }
  return corners;
}

Result<int> BoardSpec::DictionaryId() const {
  for (const auto& d : kDictionaries) {
    if (dictionary == d.name) return d.id;
  }
  return InvalidArgument("unknown dictionary '" + dictionary + "'");
}

std::string BoardSpec::Fingerprint() const {
  std::ostringstream out;
  out.precision(9);
  out << BoardTypeName(type) << " " << rows << "x" << cols << " " << square_m;
  if (type == BoardType::kCharuco) out << " " << marker_m << " " << dictionary;
  out << " detector-v2";  // v2: ChArUco corners refined inside the markers' margin
  return out.str();
}

Result<BoardSpec> ParseBoardYaml(const std::string& yaml_text, const std::string& source_name) {
  yaml::Document doc(yaml_text, source_name);
  BoardSpec spec;
  if (!doc.parsed()) return doc.ToStatus();
  yaml::MapReader map(doc, doc.root(), "");
  std::string type;
  if (map.Required("type", &type, "charuco or chessboard")) {
    if (type == "charuco") {
      spec.type = BoardType::kCharuco;
    } else if (type == "chessboard") {
      spec.type = BoardType::kChessboard;
    } else {
      doc.AddErrorAt("type", "'type' must be charuco or chessboard, got '" + type + "'");
    }
  }
  map.Required("rows", &spec.rows, "an integer (squares down the board)");
  map.Required("cols", &spec.cols, "an integer (squares across the board)");
  map.Required("square_m", &spec.square_m, "a number (metres)");
  if (spec.type == BoardType::kCharuco) {
    map.Required("marker_m", &spec.marker_m, "a number (metres)");
    map.Required("dictionary", &spec.dictionary, "an OpenCV dictionary name such as DICT_4X4_50");
  }
  map.Optional("thickness_m", &spec.thickness_m, "a number (metres)");
  map.Finish();
  if (!doc.ok()) return doc.ToStatus();
  if (Status s = spec.Validate(); !s.ok()) {
    return InvalidArgument(source_name + ": " + s.message());
  }
  return spec;
}

Result<BoardSpec> LoadBoardFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return NotFound("cannot read board file '" + path + "'");
  std::stringstream text;
  text << in.rdbuf();
  return ParseBoardYaml(text.str(), path);
}

std::string BoardToYaml(const BoardSpec& spec) {
  std::ostringstream out;
  out.precision(9);
  out << "type: " << BoardTypeName(spec.type) << "\nrows: " << spec.rows << "\ncols: " << spec.cols
      << "\nsquare_m: " << spec.square_m << "\n";
  if (spec.type == BoardType::kCharuco) {
    out << "marker_m: " << spec.marker_m << "\ndictionary: " << spec.dictionary << "\n";
  }
  if (spec.thickness_m > 0) out << "thickness_m: " << spec.thickness_m << "\n";
  return out.str();
}

}  // namespace ensemble::calib
