#include "reconstruct/middlebury.h"

#include <filesystem>
#include <fstream>
#include <regex>
#include <set>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/formats.h"

namespace ensemble::reconstruct {

namespace fs = std::filesystem;

namespace {

// "The (tight) bounding box ... is\n(x y z)\n(x y z)" in the set's README.
std::optional<std::pair<Eigen::Vector3d, Eigen::Vector3d>> ReadBoundingBox(const fs::path& readme) {
  std::ifstream in(readme);
  if (!in) return std::nullopt;
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string number = R"(\s*([-+0-9.eE]+))";
  const std::regex box("bounding box[^\\(]*\\(" + number + number + number + R"(\s*\)\s*\()" +
                       number + number + number + R"(\s*\))");
  std::smatch m;
  if (!std::regex_search(text, m, box)) return std::nullopt;
  Eigen::Vector3d lo, hi;
  for (int a = 0; a < 3; ++a) {
    lo[a] = std::stod(m[1 + a].str());
    hi[a] = std::stod(m[4 + a].str());
  }
  return std::make_pair(lo.cwiseMin(hi), lo.cwiseMax(hi));
}

}  // namespace

Result<MiddleburySet> ReadMiddleburySet(const std::string& dir) {
  std::vector<fs::path> pars;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.size() > 8 && name.ends_with("_par.txt")) pars.push_back(entry.path());
  }
  if (ec) return NotFound("cannot read the folder " + dir + ": " + ec.message());
  if (pars.size() != 1) {
    return InvalidArgument(dir + " holds " + std::to_string(pars.size()) +
                           " *_par.txt files; a Middlebury set has exactly one");
  }
  ENSEMBLE_ASSIGN_OR_RETURN(calib::ImportedCalibration imported,
                            calib::ReadMiddleburyPar(pars.front().string()));
  MiddleburySet set;
  const std::string par_name = pars.front().filename().string();
  set.name = par_name.substr(0, par_name.size() - std::string("_par.txt").size());
  set.calibration = std::move(imported.calibration);
  set.image_names = std::move(imported.image_names);

  std::set<std::string> good;
  const fs::path good_list = fs::path(dir) / (set.name + "_good_silhouette_images.txt");
  if (std::ifstream in(good_list); in) {
    for (std::string line; std::getline(in, line);) {
      while (!line.empty() && std::isspace(static_cast<unsigned char>(line.back())))
        line.pop_back();
      if (!line.empty()) good.insert(line);
    }
  }
  for (std::size_t i = 0; i < set.image_names.size(); ++i) {
    const fs::path path = fs::path(dir) / set.image_names[i];
    const cv::Mat bgr = cv::imread(path.string(), cv::IMREAD_COLOR);
    if (bgr.empty()) return IoError("cannot read the image " + path.string());
    const Intrinsics& in = set.calibration.cameras[i].intrinsics;
    if (bgr.cols != in.width_px || bgr.rows != in.height_px) {
      return InvalidArgument(path.string() + " is " + std::to_string(bgr.cols) + "x" +
                             std::to_string(bgr.rows) + " but its camera is " +
                             std::to_string(in.width_px) + "x" + std::to_string(in.height_px));
    }
    Image rgb(bgr.cols, bgr.rows, PixelFormat::kRGB8);
    cv::Mat view = rgb.AsMat();
    cv::cvtColor(bgr, view, cv::COLOR_BGR2RGB);
    set.images.push_back(std::move(rgb));
    set.good_silhouette.push_back(good.empty() || good.count(set.image_names[i]) > 0);
  }
  set.bounding_box = ReadBoundingBox(fs::path(dir) / "README.txt");
  return set;
}

Status ThresholdSilhouetteOptions::Validate() const {
  if (!(threshold > 0 && threshold < 1)) {
    return InvalidArgument("the silhouette threshold must lie in (0, 1) of full scale");
  }
  if (!(unsaturated_threshold >= threshold && unsaturated_threshold <= 1)) {
    return InvalidArgument("the unsaturated threshold must lie between the threshold and 1");
  }
  if (!(min_saturation >= 0 && min_saturation <= 1)) {
    return InvalidArgument("the minimum saturation must lie in [0, 1]");
  }
  if (dilate_px < 0 || erode_px < 0) {
    return InvalidArgument("dilation and erosion radii must be 0 or more pixels");
  }
  return Status::Ok();
}

Result<SilhouetteMask> ThresholdSilhouette(const Image& rgb8,
                                           const ThresholdSilhouetteOptions& options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  if (rgb8.format() != PixelFormat::kRGB8 || rgb8.empty()) {
    return InvalidArgument("thresholded silhouettes need an RGB8 image");
  }
  std::vector<cv::Mat> channels;
  cv::split(rgb8.AsMat(), channels);
  const cv::Mat brightest = cv::max(cv::max(channels[0], channels[1]), channels[2]);
  cv::Mat mask = brightest > options.threshold * 255.0;
  if (options.unsaturated_threshold > options.threshold) {
    const cv::Mat darkest = cv::min(cv::min(channels[0], channels[1]), channels[2]);
    cv::Mat spread, saturated;
    cv::subtract(brightest, darkest, spread, cv::noArray(), CV_32F);
    cv::Mat brightest_f;
    brightest.convertTo(brightest_f, CV_32F);
    saturated = spread >= options.min_saturation * brightest_f;
    mask &= saturated | (brightest > options.unsaturated_threshold * 255.0);
  }
  auto disc = [](int r) {
    return cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * r + 1, 2 * r + 1));
  };
  if (options.dilate_px > 0) cv::dilate(mask, mask, disc(options.dilate_px));
  if (options.erode_px > 0) cv::erode(mask, mask, disc(options.erode_px));
  return SilhouetteMask::FromMat(mask);
}

}  // namespace ensemble::reconstruct
