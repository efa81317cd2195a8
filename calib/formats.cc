#include "calib/formats.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <optional>
#include <set>
#include <sstream>
#include <string_view>
#include <system_error>

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

namespace ensemble::calib {

namespace {

namespace fs = std::filesystem;

// Largest distance |R - nearest rotation| (Frobenius) re-orthonormalized on import; more means a
// corrupt file. dinoSparseRing's matrices are 9.8e-7 off (all 16 of them), templeSparseRing's
// 1e-15.
constexpr double kRotationTolerance = 1e-6;
// Below-diagonal entries and skew of K, relative to K's largest entry, that count as zero.
constexpr double kZeroRelativeToK = 1e-12;

constexpr std::array<const char*, 21> kMiddleburyFieldNames = {
    "k11", "k12", "k13", "k21", "k22", "k23", "k31", "k32", "k33", "r11", "r12",
    "r13", "r21", "r22", "r23", "r31", "r32", "r33", "t1",  "t2",  "t3"};

// The shortest text that reads back to exactly `value` (std::to_chars' round-trip guarantee).
std::string FormatDouble(double value) {
  std::array<char, 32> buffer{};
  const auto [end, ec] = std::to_chars(buffer.data(), buffer.data() + buffer.size(), value);
  ENSEMBLE_CHECK(ec == std::errc(), "to_chars failed for a double");
  return std::string(buffer.data(), end);
}

std::vector<std::string_view> SplitWhitespace(std::string_view line) {
  std::vector<std::string_view> tokens;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    const std::size_t start = i;
    while (i < line.size() && !std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    if (i > start) tokens.push_back(line.substr(start, i - start));
  }
  return tokens;
}

// A finite double that is the whole token, or nullopt.
std::optional<double> ParseDouble(std::string_view token) {
  if (!token.empty() && token.front() == '+') token.remove_prefix(1);
  double value = 0;
  const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
  if (ec != std::errc() || end != token.data() + token.size() || !std::isfinite(value)) {
    return std::nullopt;
  }
  return value;
}

std::string Where(const std::string& path, int line) {
  return path + ":" + std::to_string(line);
}

// Reads width and height from a PNG's IHDR chunk, which the PNG standard puts first: sizing a
// calibration needs no pixel decoding.
std::optional<std::pair<int, int>> PngSize(const fs::path& image_path) {
  std::ifstream in(image_path, std::ios::binary);
  std::array<unsigned char, 24> header{};
  if (!in.read(reinterpret_cast<char*>(header.data()), header.size())) return std::nullopt;
  constexpr std::array<unsigned char, 8> kSignature = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (!std::equal(kSignature.begin(), kSignature.end(), header.begin())) return std::nullopt;
  if (std::string_view(reinterpret_cast<const char*>(header.data()) + 12, 4) != "IHDR") {
    return std::nullopt;
  }
  const auto big_endian = [&](int offset) {
    return (std::uint32_t{header[offset]} << 24) | (std::uint32_t{header[offset + 1]} << 16) |
           (std::uint32_t{header[offset + 2]} << 8) | std::uint32_t{header[offset + 3]};
  };
  const std::uint32_t width = big_endian(16), height = big_endian(20);
  // The standard caps both at 2^31 - 1; zero is invalid.
  if (width == 0 || height == 0 || width > 0x7fffffffu || height > 0x7fffffffu) {
    return std::nullopt;
  }
  return std::pair<int, int>(static_cast<int>(width), static_cast<int>(height));
}

// The size of the image at `image_path`: from the PNG header, else by decoding it.
Result<std::pair<int, int>> ImageSize(const fs::path& image_path, const std::string& where) {
  const std::string advice =
      "; the par format holds no image size: pass it (ensemble calib import --width W --height H)";
  std::error_code ec;
  if (!fs::is_regular_file(image_path, ec)) {
    return NotFound(where + ": image '" + image_path.string() +
                    "' not found, so its size is unknown" + advice);
  }
  if (auto size = PngSize(image_path)) return *size;
  cv::Mat image;
  try {
    image = cv::imread(image_path.string(), cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    return InvalidArgument(where + ": cannot read image '" + image_path.string() +
                           "': " + e.what() + advice);
  }
  if (image.empty()) {
    return InvalidArgument(where + ": '" + image_path.string() + "' is not an image OpenCV reads" +
                           advice);
  }
  return std::pair<int, int>(image.cols, image.rows);
}

// One image line as the file gives it: name, K, R, t.
struct ParLine {
  std::string name;
  Eigen::Matrix3d k;
  Eigen::Matrix3d rotation;
  Eigen::Vector3d translation;
};

Result<ParLine> ParseParLine(const std::vector<std::string_view>& tokens,
                             const std::string& where) {
  if (tokens.size() != 1 + kMiddleburyFieldNames.size()) {
    return InvalidArgument(where + ": expected an image name and 21 numbers (k11..k33 r11..r33 " +
                           "t1 t2 t3), found " + std::to_string(tokens.size()) + " fields");
  }
  ParLine line;
  line.name = std::string(tokens[0]);
  std::array<double, 21> v{};
  for (std::size_t i = 0; i < v.size(); ++i) {
    const auto value = ParseDouble(tokens[i + 1]);
    if (!value) {
      return InvalidArgument(where + ": field " + std::to_string(i + 2) + " (" +
                             kMiddleburyFieldNames[i] + ") is not a finite number: '" +
                             std::string(tokens[i + 1]) + "'");
    }
    v[i] = *value;
  }
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      line.k(r, c) = v[3 * r + c];
      line.rotation(r, c) = v[9 + 3 * r + c];
    }
  }
  line.translation = Eigen::Vector3d(v[18], v[19], v[20]);
  return line;
}

// K as Ensemble's intrinsics (no skew, k33 normalized to 1).
Status ToIntrinsics(const Eigen::Matrix3d& k, const std::string& where, Intrinsics* intrinsics) {
  const double scale = k.cwiseAbs().maxCoeff();
  const double zero = kZeroRelativeToK * scale;
  if (std::abs(k(1, 0)) > zero || std::abs(k(2, 0)) > zero || std::abs(k(2, 1)) > zero) {
    return InvalidArgument(where + ": K is not upper-triangular (k21=" + FormatDouble(k(1, 0)) +
                           ", k31=" + FormatDouble(k(2, 0)) + ", k32=" + FormatDouble(k(2, 1)) +
                           " must be 0)");
  }
  if (!(k(2, 2) > 0)) {
    return InvalidArgument(where + ": k33 is " + FormatDouble(k(2, 2)) +
                           "; it must be positive (Middlebury writes 1)");
  }
  const Eigen::Matrix3d normalized = k / k(2, 2);
  if (!(normalized(0, 0) > 0 && normalized(1, 1) > 0)) {
    return InvalidArgument(where + ": focal lengths k11=" + FormatDouble(k(0, 0)) +
                           " and k22=" + FormatDouble(k(1, 1)) + " must be positive");
  }
  if (std::abs(k(0, 1)) > zero) {
    return InvalidArgument(where + ": K has skew k12=" + FormatDouble(k(0, 1)) +
                           ", which Ensemble's camera model cannot represent");
  }
  intrinsics->fx = normalized(0, 0);
  intrinsics->fy = normalized(1, 1);
  intrinsics->cx = normalized(0, 2);
  intrinsics->cy = normalized(1, 2);
  return Status::Ok();
}

// The rotation nearest to `r` (Frobenius), when `r` is within kRotationTolerance of it.
Result<Eigen::Matrix3d> ToRotation(const Eigen::Matrix3d& r, const std::string& where) {
  // The nearest orthogonal matrix is U V^T (the polar factor of r).
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d nearest = svd.matrixU() * svd.matrixV().transpose();
  if (!(nearest.determinant() > 0)) {
    return InvalidArgument(
        where + ": R (r11..r33) is a reflection (det R = " + FormatDouble(r.determinant()) +
        "), not a rotation: the file's camera frame is left-handed");
  }
  const double distance = (r - nearest).norm();
  if (!(distance <= kRotationTolerance)) {
    std::ostringstream out;
    out << where << ": R (r11..r33) is not a rotation: it is " << distance
        << " from the nearest rotation (Frobenius norm; at most " << kRotationTolerance
        << " is accepted and re-orthonormalized); the file is corrupt or not a Middlebury par file";
    return InvalidArgument(out.str());
  }
  return nearest;
}

// Whether a name can stand as one whitespace-separated field.
bool IsOneField(const std::string& name) {
  if (name.empty()) return false;
  for (char c : name) {
    if (std::isspace(static_cast<unsigned char>(c))) return false;
  }
  return true;
}

// The image names to write: the given ones (checked), or "cam<id>.png".
Result<std::vector<std::string>> ImageNamesFor(const StudioCalibration& calibration,
                                               const std::vector<std::string>& image_names,
                                               bool must_be_unique) {
  if (image_names.empty()) {
    std::vector<std::string> names;
    for (const Camera& camera : calibration.cameras) names.push_back(ToString(camera.id) + ".png");
    return names;
  }
  if (image_names.size() != calibration.cameras.size()) {
    return InvalidArgument(std::to_string(image_names.size()) + " image names for " +
                           std::to_string(calibration.cameras.size()) +
                           " cameras: give one name per camera, or none for cam<id>.png");
  }
  std::set<std::string> seen;
  for (std::size_t i = 0; i < image_names.size(); ++i) {
    const std::string& name = image_names[i];
    if (!IsOneField(name)) {
      return InvalidArgument("image name '" + name + "' of " + ToString(calibration.cameras[i].id) +
                             " is empty or contains whitespace, which the file format cannot hold");
    }
    if (must_be_unique && !seen.insert(name).second) {
      return InvalidArgument("image name '" + name + "' is given twice; COLMAP needs unique names");
    }
  }
  return image_names;
}

Status CheckCameras(const StudioCalibration& calibration) {
  if (calibration.cameras.empty()) return InvalidArgument("the calibration has no cameras");
  std::set<CameraId> seen;
  for (const Camera& camera : calibration.cameras) {
    if (!seen.insert(camera.id).second) {
      return InvalidArgument(ToString(camera.id) + " appears twice; camera ids must be unique");
    }
    if (Status s = camera.intrinsics.Validate(); !s.ok()) return s.WithContext(ToString(camera.id));
    if (!camera.cam_from_world.translation.allFinite() ||
        !camera.cam_from_world.rotation.coeffs().allFinite()) {
      return InvalidArgument(ToString(camera.id) + ": its pose is not finite");
    }
  }
  return Status::Ok();
}

// Writes `text` to `path` through a temporary file, so a failed write leaves no partial file.
Status WriteTextFile(const fs::path& path, const std::string& text) {
  const fs::path temporary = fs::path(path).concat(".tmp");
  {
    std::ofstream out(temporary, std::ios::binary | std::ios::trunc);
    if (!out) {
      return IoError("cannot write '" + path.string() +
                     "': check that its directory exists and is writable");
    }
    out << text;
    out.close();
    if (!out) {
      std::error_code ignored;
      fs::remove(temporary, ignored);
      return IoError("writing '" + path.string() + "' failed (disk full?)");
    }
  }
  std::error_code ec;
  fs::rename(temporary, path, ec);
  if (ec) {
    std::error_code ignored;
    fs::remove(temporary, ignored);
    return IoError("cannot replace '" + path.string() + "': " + ec.message());
  }
  return Status::Ok();
}

}  // namespace

Result<ImportedCalibration> ReadMiddleburyPar(const std::string& path, int width_px,
                                              int height_px) {
  if (width_px < 0 || height_px < 0 || (width_px == 0) != (height_px == 0)) {
    return InvalidArgument("image size " + std::to_string(width_px) + "x" +
                           std::to_string(height_px) +
                           ": give both width and height (positive), or neither to read them "
                           "from the images next to '" +
                           path + "'");
  }
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    return NotFound("Middlebury par file '" + path + "' does not exist");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return IoError("cannot open '" + path + "' for reading");

  ImportedCalibration imported;
  const fs::path image_dir = fs::path(path).parent_path();
  std::optional<long long> declared_count;
  int count_line = 0;
  int line_number = 0;
  std::string text;
  while (std::getline(in, text)) {
    ++line_number;
    const std::vector<std::string_view> tokens = SplitWhitespace(text);
    if (tokens.empty()) continue;  // blank lines (and a trailing newline) carry nothing
    const std::string where = Where(path, line_number);
    if (!declared_count) {
      long long n = 0;
      const auto [end, parse_ec] =
          std::from_chars(tokens[0].data(), tokens[0].data() + tokens[0].size(), n);
      if (tokens.size() != 1 || parse_ec != std::errc() ||
          end != tokens[0].data() + tokens[0].size() || n < 1 || n > 65536) {
        return InvalidArgument(where + ": expected the image count (one integer, 1..65536) " +
                               "on the first line, found '" + text + "'");
      }
      declared_count = n;
      count_line = line_number;
      continue;
    }
    if (static_cast<long long>(imported.image_names.size()) == *declared_count) {
      return InvalidArgument(where + ": more image lines than the " +
                             std::to_string(*declared_count) + " declared on line " +
                             std::to_string(count_line));
    }
    ENSEMBLE_ASSIGN_OR_RETURN(const ParLine line, ParseParLine(tokens, where));
    Camera camera;
    camera.id = CameraId(static_cast<std::uint16_t>(imported.calibration.cameras.size()));
    ENSEMBLE_RETURN_IF_ERROR(ToIntrinsics(line.k, where, &camera.intrinsics));
    ENSEMBLE_ASSIGN_OR_RETURN(const Eigen::Matrix3d rotation, ToRotation(line.rotation, where));
    camera.cam_from_world = Rigid3d(Eigen::Quaterniond(rotation), line.translation);
    // Five zeros, OpenCV's usual distortion vector, so that OpenCV tools read a 1x5 matrix.
    camera.intrinsics.distortion = Distortion::FromVector({0, 0, 0, 0, 0}).value();
    if (width_px > 0) {
      camera.intrinsics.width_px = width_px;
      camera.intrinsics.height_px = height_px;
    } else {
      ENSEMBLE_ASSIGN_OR_RETURN(const auto size, ImageSize(image_dir / line.name, where));
      camera.intrinsics.width_px = size.first;
      camera.intrinsics.height_px = size.second;
    }
    imported.calibration.cameras.push_back(camera);
    imported.image_names.push_back(line.name);
  }
  if (in.bad()) return IoError("reading '" + path + "' failed");
  if (!declared_count) {
    return InvalidArgument(path +
                           ": the file is empty; a Middlebury par file starts with the "
                           "image count");
  }
  if (static_cast<long long>(imported.image_names.size()) != *declared_count) {
    return InvalidArgument(Where(path, count_line) + ": declares " +
                           std::to_string(*declared_count) + " images but the file has " +
                           std::to_string(imported.image_names.size()) +
                           " image lines (truncated?)");
  }
  return imported;
}

Status WriteMiddleburyPar(const StudioCalibration& calibration,
                          const std::vector<std::string>& image_names, const std::string& path,
                          bool drop_distortion) {
  ENSEMBLE_RETURN_IF_ERROR(CheckCameras(calibration).WithContext("cannot write '" + path + "'"));
  ENSEMBLE_ASSIGN_OR_RETURN(const std::vector<std::string> names,
                            ImageNamesFor(calibration, image_names, /*must_be_unique=*/false));
  if (!drop_distortion) {
    for (const Camera& camera : calibration.cameras) {
      if (!camera.intrinsics.distortion.IsZero()) {
        return FailedPrecondition(
            "cannot write '" + path + "': " + ToString(camera.id) +
            " has lens distortion, which Middlebury's par format cannot hold; undistort the "
            "images and calibration first, or drop the distortion (--drop-distortion) to write "
            "the pinhole part only (then right only for undistorted images)");
      }
    }
  }
  std::string text = std::to_string(calibration.cameras.size()) + "\n";
  for (std::size_t i = 0; i < calibration.cameras.size(); ++i) {
    const Camera& camera = calibration.cameras[i];
    text += names[i];
    const Eigen::Matrix3d k = camera.intrinsics.K();
    const Eigen::Matrix3d r = camera.cam_from_world.RotationMatrix();
    for (int row = 0; row < 3; ++row) {
      for (int col = 0; col < 3; ++col) text += " " + FormatDouble(k(row, col));
    }
    for (int row = 0; row < 3; ++row) {
      for (int col = 0; col < 3; ++col) text += " " + FormatDouble(r(row, col));
    }
    for (int j = 0; j < 3; ++j) text += " " + FormatDouble(camera.cam_from_world.translation(j));
    text += "\n";
  }
  return WriteTextFile(path, text);
}

Status WriteColmapText(const StudioCalibration& calibration,
                       const std::vector<std::string>& image_names, const std::string& dir) {
  ENSEMBLE_RETURN_IF_ERROR(
      CheckCameras(calibration).WithContext("cannot write COLMAP model '" + dir + "'"));
  ENSEMBLE_ASSIGN_OR_RETURN(const std::vector<std::string> names,
                            ImageNamesFor(calibration, image_names, /*must_be_unique=*/true));
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir)) {
    return IoError("cannot create the COLMAP model directory '" + dir +
                   "': " + (ec ? ec.message() : "a file of that name exists"));
  }
  const std::size_t n = calibration.cameras.size();
  std::string cameras =
      "# Camera list with one line of data per camera:\n"
      "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
      "# Number of cameras: " +
      std::to_string(n) + "\n";
  std::string images =
      "# Image list with two lines of data per image:\n"
      "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
      "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
      "# Number of images: " +
      std::to_string(n) + ", mean observations per image: 0\n";
  const std::string points =
      "# 3D point list with one line of data per point:\n"
      "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
      "# Number of points: 0, mean track length: 0\n";
  for (std::size_t i = 0; i < n; ++i) {
    const Camera& camera = calibration.cameras[i];
    const Intrinsics& in = camera.intrinsics;
    const std::string colmap_id = std::to_string(camera.id.value() + 1);
    const auto& d = in.distortion.coeffs;  // k1 k2 p1 p2 k3 k4 k5 k6, zero past `count`
    const bool rational_or_k3 = d[4] != 0 || d[5] != 0 || d[6] != 0 || d[7] != 0;
    // COLMAP puts the centre of the top-left pixel at (0.5, 0.5) (colmap doc/database.rst).
    std::vector<double> params = {in.fx, in.fy, in.cx + 0.5, in.cy + 0.5, d[0], d[1], d[2], d[3]};
    if (rational_or_k3) params.insert(params.end(), d.begin() + 4, d.end());
    cameras += colmap_id + (rational_or_k3 ? " FULL_OPENCV " : " OPENCV ") +
               std::to_string(in.width_px) + " " + std::to_string(in.height_px);
    for (double p : params) cameras += " " + FormatDouble(p);
    cameras += "\n";

    // q and -q are the same rotation; w >= 0 is the usual canonical sign.
    Eigen::Quaterniond q = camera.cam_from_world.rotation.normalized();
    if (q.w() < 0) q.coeffs() = -q.coeffs();
    const Eigen::Vector3d& t = camera.cam_from_world.translation;
    images += colmap_id;
    for (double v : {q.w(), q.x(), q.y(), q.z(), t.x(), t.y(), t.z()}) {
      images += " " + FormatDouble(v);
    }
    images += " " + colmap_id + " " + names[i] + "\n\n";  // no 2D points: an empty line
  }
  const fs::path base(dir);
  ENSEMBLE_RETURN_IF_ERROR(WriteTextFile(base / "cameras.txt", cameras));
  ENSEMBLE_RETURN_IF_ERROR(WriteTextFile(base / "images.txt", images));
  return WriteTextFile(base / "points3D.txt", points);
}

}  // namespace ensemble::calib
