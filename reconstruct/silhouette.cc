#include "reconstruct/silhouette.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/background_segm.hpp>

#include "core/checksum.h"

namespace ensemble::reconstruct {

namespace {

constexpr std::array<std::pair<SilhouetteMethod, std::string_view>, 3> kMethodNames = {{
    {SilhouetteMethod::kStatistical, "statistical"},
    {SilhouetteMethod::kChromaKey, "chroma_key"},
    {SilhouetteMethod::kMog2, "mog2"},
}};

// Fixed-point scales of the per-pixel planes: mean in 1/64 of an 8-bit value, 1/σ in 1/4096.
constexpr float kMeanScale = 64.0f;
constexpr float kInvSigmaScale = 4096.0f;
constexpr float kMeanUnit = 1.0f / kMeanScale;
constexpr float kSigmaUnit = 1.0f / kInvSigmaScale;
// Rows demosaiced and classified at a time: the strip stays in the L2 cache.
constexpr int kStripRows = 32;
// Rows above and below a strip that bilinear demosaicing needs; even, so the strip keeps the
// mosaic's phase.
constexpr int kStripHalo = 2;

constexpr char kMagic[8] = {'E', 'N', 'S', 'B', 'G', 'M', '0', '1'};

// OpenCV names a Bayer pattern by the second and third pixels of its second row, so PFNC's RG
// (R G / G B) is OpenCV's BG (the mapping of core/image.cc's ToRgb8).
int BayerToRgbCode(PixelFormat format) {
  switch (format) {
    case PixelFormat::kBayerRG8: return cv::COLOR_BayerBG2RGB;
    case PixelFormat::kBayerGR8: return cv::COLOR_BayerGB2RGB;
    case PixelFormat::kBayerGB8: return cv::COLOR_BayerGR2RGB;
    case PixelFormat::kBayerBG8: return cv::COLOR_BayerRG2RGB;
    default: ENSEMBLE_CHECK(false, "not a Bayer format"); return 0;
  }
}

// Rows [y0, y1) of `frame` as RGB8 (row y at row y - y0 of the result); Bayer mosaics are
// demosaiced exactly as a whole-image cv::cvtColor would (the halo rows give the neighbours).
// `work` is scratch space owned by the caller; it never refers to the frame's pixels, so it can
// be reused for any later frame.
cv::Mat StripToRgb(const Image& frame, int y0, int y1, cv::Mat& work) {
  const cv::Mat src = frame.AsMat();
  switch (frame.format()) {
    case PixelFormat::kRGB8: return src.rowRange(y0, y1);
    case PixelFormat::kMono8:
      cv::cvtColor(src.rowRange(y0, y1), work, cv::COLOR_GRAY2RGB);
      return work;
    default: {
      const int s0 = std::max(0, y0 - kStripHalo);
      const int s1 = std::min(frame.height_px(), y1 + kStripHalo);
      cv::cvtColor(src.rowRange(s0, s1), work, BayerToRgbCode(frame.format()));
      return work.rowRange(y0 - s0, y1 - s0);
    }
  }
}

// Packs a 0/255 CV_8UC1 mask into `out` (same size).
void PackMask(const cv::Mat& mask, SilhouetteMask& out) {
  const int w = mask.cols;
  for (int y = 0; y < mask.rows; ++y) {
    const std::uint8_t* src = mask.ptr<std::uint8_t>(y);
    std::uint64_t* dst = out.row(y);
    int x = 0;
    for (; x + 8 <= w; x += 8) {
      std::uint64_t v;
      std::memcpy(&v, src + x, 8);
      if (v == 0) continue;  // most of a frame is background
      // The top bit of each byte, gathered into one byte (byte k → bit k).
      const std::uint64_t bits = ((v & 0x8080808080808080ull) * 0x0002040810204081ull) >> 56;
      dst[x >> 6] |= bits << (x & 63);
    }
    for (; x < w; ++x) dst[x >> 6] |= std::uint64_t{src[x] != 0} << (x & 63);
  }
}

cv::Mat Disk(int radius_px) {
  return cv::getStructuringElement(cv::MORPH_ELLIPSE,
                                   cv::Size(2 * radius_px + 1, 2 * radius_px + 1));
}

// foreground: removes the foreground components of `roi` smaller than `area_px`;
// otherwise fills its background components of at most `area_px` that do not reach its border.
void FilterComponents(cv::Mat& roi, bool foreground, int area_px, int connectivity) {
  thread_local cv::Mat inverted, labels;
  if (!foreground) cv::bitwise_not(roi, inverted);
  // Labels without OpenCV's statistics (which cost three times the labelling); the areas and
  // the border contacts are all that is needed.
  const int n = cv::connectedComponents(foreground ? roi : inverted, labels, connectivity, CV_32S);
  if (n <= 1) return;
  std::vector<int> area(n, 0);
  for (int y = 0; y < roi.rows; ++y) {
    const int* l = labels.ptr<int>(y);
    for (int x = 0; x < roi.cols; ++x) ++area[l[x]];
  }
  // A background region that reaches the border of the region of interest is the outside,
  // not a hole.
  std::vector<std::uint8_t> on_border(n, 0);
  if (!foreground) {
    for (int x = 0; x < roi.cols; ++x) {
      on_border[labels.at<int>(0, x)] = on_border[labels.at<int>(roi.rows - 1, x)] = 1;
    }
    for (int y = 0; y < roi.rows; ++y) {
      on_border[labels.at<int>(y, 0)] = on_border[labels.at<int>(y, roi.cols - 1)] = 1;
    }
  }
  std::vector<std::uint8_t> flip(n, 0);
  bool any = false;
  for (int k = 1; k < n; ++k) {
    if (foreground ? area[k] < area_px : (area[k] <= area_px && !on_border[k])) {
      flip[k] = 1;
      any = true;
    }
  }
  if (!any) return;
  const std::uint8_t set_to = foreground ? 0 : 255;
  for (int y = 0; y < roi.rows; ++y) {
    const int* l = labels.ptr<int>(y);
    std::uint8_t* m = roi.ptr<std::uint8_t>(y);
    for (int x = 0; x < roi.cols; ++x) {
      if (flip[l[x]]) m[x] = set_to;
    }
  }
}

nlohmann::json OptionsToJson(const SilhouetteOptions& o) {
  return {
      {"method", SilhouetteMethodName(o.method)},
      {"chroma_threshold_sigma", o.chroma_threshold_sigma},
      {"brightness_threshold_sigma", o.brightness_threshold_sigma},
      {"shadow_min_brightness", o.shadow_min_brightness},
      {"highlight_max_brightness", o.highlight_max_brightness},
      {"min_noise_dn", o.min_noise_dn},
      {"edge_sample_sigma", o.edge_sample_sigma},
      {"coarse_to_fine", o.coarse_to_fine},
      {"noise_smoothing_radius_px", o.noise_smoothing_radius_px},
      {"key_min_greenness_dn", o.key_min_greenness_dn},
      {"key_fraction", o.key_fraction},
      {"mog2_history", o.mog2_history},
      {"mog2_var_threshold", o.mog2_var_threshold},
      {"mog2_detect_shadows", o.mog2_detect_shadows},
      {"mog2_instances", o.mog2_instances},
      {"open_radius_px", o.open_radius_px},
      {"close_radius_px", o.close_radius_px},
      {"min_component_px", o.min_component_px},
      {"max_hole_px", o.max_hole_px},
      {"not_empty_max_fraction", o.not_empty_max_fraction},
      {"not_empty_threshold_dn", o.not_empty_threshold_dn},
  };
}

Result<SilhouetteOptions> OptionsFromJson(const nlohmann::json& j) {
  SilhouetteOptions o;
  try {
    const auto method = SilhouetteMethodFromName(j.at("method").get<std::string>());
    if (!method) return InvalidArgument("unknown silhouette method " + j.at("method").dump());
    o.method = *method;
    o.chroma_threshold_sigma = j.at("chroma_threshold_sigma").get<double>();
    o.brightness_threshold_sigma = j.at("brightness_threshold_sigma").get<double>();
    o.shadow_min_brightness = j.at("shadow_min_brightness").get<double>();
    o.highlight_max_brightness = j.at("highlight_max_brightness").get<double>();
    o.min_noise_dn = j.at("min_noise_dn").get<double>();
    o.edge_sample_sigma = j.at("edge_sample_sigma").get<double>();
    o.coarse_to_fine = j.at("coarse_to_fine").get<bool>();
    o.noise_smoothing_radius_px = j.at("noise_smoothing_radius_px").get<int>();
    o.key_min_greenness_dn = j.at("key_min_greenness_dn").get<double>();
    o.key_fraction = j.at("key_fraction").get<double>();
    o.mog2_history = j.at("mog2_history").get<int>();
    o.mog2_var_threshold = j.at("mog2_var_threshold").get<double>();
    o.mog2_detect_shadows = j.at("mog2_detect_shadows").get<bool>();
    o.mog2_instances = j.at("mog2_instances").get<int>();
    o.open_radius_px = j.at("open_radius_px").get<int>();
    o.close_radius_px = j.at("close_radius_px").get<int>();
    o.min_component_px = j.at("min_component_px").get<int>();
    o.max_hole_px = j.at("max_hole_px").get<int>();
    o.not_empty_max_fraction = j.at("not_empty_max_fraction").get<double>();
    o.not_empty_threshold_dn = j.at("not_empty_threshold_dn").get<double>();
  } catch (const nlohmann::json::exception& e) {
    return InvalidArgument(std::string("silhouette options: ") + e.what());
  }
  ENSEMBLE_RETURN_IF_ERROR(o.Validate());
  return o;
}

// The brightness of each 2×2 cell (mean of its four values; for RGB8 the mean of the cell's
// channels): a demosaicing-free view of a frame for the emptiness check.
cv::Mat CellBrightness(const Image& frame) {
  const int cw = frame.width_px() / 2, ch = frame.height_px() / 2;
  cv::Mat cells(ch, cw, CV_8UC1);
  const int bpp = BytesPerPixel(frame.format());
  for (int cy = 0; cy < ch; ++cy) {
    const std::uint8_t* r0 = frame.row(2 * cy);
    const std::uint8_t* r1 = frame.row(2 * cy + 1);
    std::uint8_t* out = cells.ptr<std::uint8_t>(cy);
    for (int cx = 0; cx < cw; ++cx) {
      int sum = 0;
      for (int k = 0; k < 2 * bpp; ++k) sum += r0[2 * cx * bpp + k] + r1[2 * cx * bpp + k];
      out[cx] = static_cast<std::uint8_t>((sum + bpp * 2) / (bpp * 4));
    }
  }
  return cells;
}

// Frames of the empty clip that differ from the clip's per-cell median brightness at more than
// the allowed fraction of cells: something moved through the studio while they were taken.
Status CheckEmpty(const std::vector<Image>& frames, const SilhouetteOptions& options) {
  const int n = static_cast<int>(frames.size());
  std::vector<cv::Mat> cells(n);
  for (int i = 0; i < n; ++i) cells[i] = CellBrightness(frames[i]);
  const int rows = cells[0].rows, cols = cells[0].cols;
  std::vector<std::int64_t> differing(n, 0);
  std::vector<std::uint8_t> values(n), sorted(n);
  const int threshold = static_cast<int>(std::ceil(options.not_empty_threshold_dn));
  for (int y = 0; y < rows; ++y) {
    for (int x = 0; x < cols; ++x) {
      for (int i = 0; i < n; ++i) values[i] = sorted[i] = cells[i].at<std::uint8_t>(y, x);
      std::nth_element(sorted.begin(), sorted.begin() + n / 2, sorted.end());
      const int median = sorted[n / 2];
      for (int i = 0; i < n; ++i) differing[i] += std::abs(values[i] - median) > threshold;
    }
  }
  std::ostringstream bad;
  int bad_count = 0;
  const double total = static_cast<double>(rows) * cols;
  for (int i = 0; i < n; ++i) {
    const double fraction = differing[i] / total;
    if (fraction > options.not_empty_max_fraction) {
      bad << (bad_count++ ? ", " : "") << i << " (" << std::round(fraction * 1000) / 10 << " %)";
    }
  }
  if (bad_count == 0) return Status::Ok();
  return InvalidArgument(
      "the empty-studio clip is not empty: frame(s) " + bad.str() +
      " of the clip differ from the clip's median over more than " +
      std::to_string(options.not_empty_max_fraction * 100) +
      " % of the image (something moved through the view, or the light changed); record the "
      "empty studio again, or learn from the other frames");
}

}  // namespace

std::string_view SilhouetteMethodName(SilhouetteMethod method) {
  for (const auto& [m, name] : kMethodNames) {
    if (m == method) return name;
  }
  return "?";
}

std::optional<SilhouetteMethod> SilhouetteMethodFromName(std::string_view name) {
  for (const auto& [m, n] : kMethodNames) {
    if (n == name) return m;
  }
  return std::nullopt;
}

std::string SilhouetteMethodNames() {
  std::string out;
  for (const auto& [m, name] : kMethodNames) {
    if (!out.empty()) out += ", ";
    out += name;
  }
  return out;
}

Status SilhouetteOptions::Validate() const {
  auto bad = [](const std::string& what) { return InvalidArgument("silhouette options: " + what); };
  if (!SilhouetteMethodFromName(SilhouetteMethodName(method))) {
    return bad("unknown method; use one of " + SilhouetteMethodNames());
  }
  if (!(chroma_threshold_sigma > 0)) return bad("chroma_threshold_sigma must be positive");
  if (!(brightness_threshold_sigma > 0)) return bad("brightness_threshold_sigma must be positive");
  if (!(shadow_min_brightness > 0 && shadow_min_brightness <= 1)) {
    return bad("shadow_min_brightness must be in (0, 1] (1: no shadow suppression)");
  }
  if (!(highlight_max_brightness >= 1)) {
    return bad("highlight_max_brightness must be at least 1 (1: no highlight suppression)");
  }
  if (!(min_noise_dn >= 0.25 && min_noise_dn <= 64)) {
    return bad("min_noise_dn must be in [0.25, 64] (8-bit values)");
  }
  if (!(edge_sample_sigma >= 0)) return bad("edge_sample_sigma must not be negative (0: off)");
  if (noise_smoothing_radius_px < 0 || noise_smoothing_radius_px > 16) {
    return bad("noise_smoothing_radius_px must be in [0, 16]");
  }
  if (!(key_min_greenness_dn >= 1 && key_min_greenness_dn <= 255)) {
    return bad("key_min_greenness_dn must be in [1, 255]");
  }
  if (!(key_fraction > 0 && key_fraction < 1)) return bad("key_fraction must be in (0, 1)");
  if (mog2_history < 1) return bad("mog2_history must be positive");
  if (!(mog2_var_threshold > 0)) return bad("mog2_var_threshold must be positive");
  if (mog2_instances < 1 || mog2_instances > 64) return bad("mog2_instances must be in [1, 64]");
  if (open_radius_px < 0 || open_radius_px > 32) return bad("open_radius_px must be in [0, 32]");
  if (close_radius_px < 0 || close_radius_px > 32) return bad("close_radius_px must be in [0, 32]");
  if (min_component_px < 0) return bad("min_component_px must not be negative");
  if (max_hole_px < 0) return bad("max_hole_px must not be negative");
  if (!(not_empty_max_fraction > 0 && not_empty_max_fraction < 1)) {
    return bad("not_empty_max_fraction must be in (0, 1)");
  }
  if (!(not_empty_threshold_dn > 0)) return bad("not_empty_threshold_dn must be positive");
  return Status::Ok();
}

// ---- The model -----------------------------------------------------------------------------

// The trained MOG2 instances of a model, lent out to one Extract at a time (OpenCV's MOG2
// writes to its model even with a learning rate of 0).
struct Mog2Pool {
  std::mutex mutex;
  std::condition_variable returned;
  std::vector<cv::Ptr<cv::BackgroundSubtractorMOG2>> idle;
  int created = 0;
};

// Per-site background statistics, planar, row-major: a site is a pixel, or a 2×2 cell of a
// Bayer mosaic (whose channels are R, G1 + G2 and B of its own four samples).
struct Planes {
  int width = 0;
  int height = 0;
  std::array<std::vector<std::uint16_t>, 3> mean;       // background RGB × kMeanScale
  std::array<std::vector<std::uint16_t>, 3> inv_sigma;  // 1 / noise σ × kInvSigmaScale
  // kChromaKey: the least greenness (green − key_scale × max(red, blue)) of a keyed site that
  // is still background; 0 where the site is not keyed.
  std::vector<std::uint16_t> key;
  int key_scale = 1;  // 2 for cells: their green is the sum of two samples

  std::size_t sites() const { return static_cast<std::size_t>(width) * height; }
  bool empty() const { return mean[0].empty(); }
};

struct BackgroundModel::Data {
  SilhouetteOptions options;
  int width = 0;
  int height = 0;
  PixelFormat format = PixelFormat::kMono8;
  int frames_learned = 0;

  Planes pixels;  // every method (kMog2: for the demosaicing rim only)
  Planes cells;   // kStatistical / kChromaKey on Bayer frames, for coarse_to_fine

  // kMog2: the training frames (to train more instances, and to write the model).
  std::vector<Image> training_frames;
  std::shared_ptr<Mog2Pool> mog2;
};

BackgroundModel::BackgroundModel() = default;
BackgroundModel::~BackgroundModel() = default;
BackgroundModel::BackgroundModel(const BackgroundModel&) = default;
BackgroundModel& BackgroundModel::operator=(const BackgroundModel&) = default;
BackgroundModel::BackgroundModel(BackgroundModel&&) noexcept = default;
BackgroundModel& BackgroundModel::operator=(BackgroundModel&&) noexcept = default;
BackgroundModel::BackgroundModel(std::shared_ptr<const Data> data) : data_(std::move(data)) {}

const SilhouetteOptions& BackgroundModel::options() const {
  ENSEMBLE_CHECK(data_ != nullptr, "an empty BackgroundModel");
  return data_->options;
}
int BackgroundModel::width_px() const {
  return data_ ? data_->width : 0;
}
int BackgroundModel::height_px() const {
  return data_ ? data_->height : 0;
}
PixelFormat BackgroundModel::format() const {
  ENSEMBLE_CHECK(data_ != nullptr, "an empty BackgroundModel");
  return data_->format;
}
int BackgroundModel::frames_learned() const {
  return data_ ? data_->frames_learned : 0;
}

namespace {

// Where R, the two G and B sit in a 2×2 Bayer cell, numbered 0 = top left, 1 = top right,
// 2 = bottom left, 3 = bottom right.
struct CellLayout {
  int r, g1, g2, b;
};
CellLayout LayoutOf(PixelFormat format) {
  CellLayout l{};
  int greens = 0;
  for (int k = 0; k < 4; ++k) {
    switch (BayerChannel(format, k & 1, k >> 1)) {
      case 0: l.r = k; break;
      case 1: (greens++ ? l.g2 : l.g1) = k; break;
      default: l.b = k; break;
    }
  }
  return l;
}

// Averages the per-pixel variance over a neighbourhood. In a demosaiced Bayer image a channel's
// noise depends on the pixel's place in the 2×2 cell (its own sample, or the mean of two or four
// neighbours'), so the average is taken over pixels of the same place only.
void SmoothVariance(cv::Mat& var, PixelFormat format, const SilhouetteOptions& o) {
  if (!IsBayer(format)) {
    const int k = 2 * o.noise_smoothing_radius_px + 1;
    cv::boxFilter(var, var, -1, cv::Size(k, k), cv::Point(-1, -1), true, cv::BORDER_REFLECT);
    return;
  }
  const int k = 2 * ((o.noise_smoothing_radius_px + 1) / 2) + 1;  // in cells
  cv::Mat phase(var.rows / 2, var.cols / 2, CV_32FC3);
  for (int py = 0; py < 2; ++py) {
    for (int px = 0; px < 2; ++px) {
      for (int y = 0; y < phase.rows; ++y) {
        const cv::Vec3f* src = var.ptr<cv::Vec3f>(2 * y + py) + px;
        cv::Vec3f* dst = phase.ptr<cv::Vec3f>(y);
        for (int x = 0; x < phase.cols; ++x) dst[x] = src[2 * x];
      }
      cv::boxFilter(phase, phase, -1, cv::Size(k, k), cv::Point(-1, -1), true, cv::BORDER_REFLECT);
      for (int y = 0; y < phase.rows; ++y) {
        const cv::Vec3f* src = phase.ptr<cv::Vec3f>(y);
        cv::Vec3f* dst = var.ptr<cv::Vec3f>(2 * y + py) + px;
        for (int x = 0; x < phase.cols; ++x) dst[2 * x] = src[x];
      }
    }
  }
}

// The planes from per-site sums over the clip (CV_32FC3: sum and sum of squares), with the
// noise σ per channel floored at min_sigma[c].
Planes PlanesFromSums(const cv::Mat& sum, const cv::Mat& sum_sq, int frames,
                      const std::array<float, 3>& min_sigma, int key_scale, bool smooth_by_phase,
                      PixelFormat format, const SilhouetteOptions& o) {
  Planes p;
  p.width = sum.cols;
  p.height = sum.rows;
  p.key_scale = key_scale;
  const std::size_t n = p.sites();
  const double count = frames;
  cv::Mat mean(sum.size(), CV_32FC3), var(sum.size(), CV_32FC3);
  {
    const float* s1 = sum.ptr<float>();
    const float* s2 = sum_sq.ptr<float>();
    float* m = mean.ptr<float>();
    float* v = var.ptr<float>();
    for (std::size_t k = 0; k < 3 * n; ++k) {
      const double mu = s1[k] / count;
      m[k] = static_cast<float>(mu);
      v[k] = static_cast<float>(std::max(0.0, (s2[k] - count * mu * mu) / (count - 1)));
    }
  }
  if (o.noise_smoothing_radius_px > 0) {
    if (smooth_by_phase) {
      SmoothVariance(var, format, o);
    } else {
      const int k = 2 * ((o.noise_smoothing_radius_px + 1) / 2) + 1;
      cv::boxFilter(var, var, -1, cv::Size(k, k), cv::Point(-1, -1), true, cv::BORDER_REFLECT);
    }
  }
  // The frame is compared with the clip's mean, which has noise of its own (variance σ² / N).
  const float mean_noise = static_cast<float>(1.0 + 1.0 / count);
  for (int c = 0; c < 3; ++c) {
    p.mean[c].resize(n);
    p.inv_sigma[c].resize(n);
  }
  const bool key = o.method == SilhouetteMethod::kChromaKey;
  if (key) p.key.assign(n, 0);
  const float* m = mean.ptr<float>();
  const float* v = var.ptr<float>();
  for (std::size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) {
      // A background channel of 0 would leave the brightness direction undefined.
      const float mu = std::max(m[3 * i + c], 0.5f);
      p.mean[c][i] = static_cast<std::uint16_t>(mu * kMeanScale + 0.5f);
      const float sigma = std::max(std::sqrt(v[3 * i + c] * mean_noise), min_sigma[c]);
      p.inv_sigma[c][i] = static_cast<std::uint16_t>(kInvSigmaScale / sigma + 0.5f);
    }
    if (key) {
      const float greenness = m[3 * i + 1] - key_scale * std::max(m[3 * i], m[3 * i + 2]);
      if (greenness >= key_scale * o.key_min_greenness_dn) {
        p.key[i] = static_cast<std::uint16_t>(std::max(1.0, std::ceil(o.key_fraction * greenness)));
      }
    }
  }
  return p;
}

// A freshly trained MOG2 on `frames` (OpenCV's own learning-rate schedule over the clip).
Result<cv::Ptr<cv::BackgroundSubtractorMOG2>> TrainMog2(const std::vector<Image>& frames,
                                                        const SilhouetteOptions& o) {
  try {
    cv::Ptr<cv::BackgroundSubtractorMOG2> mog2 = cv::createBackgroundSubtractorMOG2(
        o.mog2_history, o.mog2_var_threshold, o.mog2_detect_shadows);
    // OpenCV's shadow test is Horprasert's too: darker down to this fraction, same colour.
    mog2->setShadowThreshold(o.shadow_min_brightness);
    cv::Mat fg;
    for (const Image& frame : frames) {
      ENSEMBLE_ASSIGN_OR_RETURN(const Image rgb, ToRgb8(frame));
      mog2->apply(rgb.AsMat(), fg, -1);
    }
    return mog2;
  } catch (const cv::Exception& e) {
    return Internal(std::string("OpenCV's MOG2 failed to learn the empty clip: ") + e.what());
  }
}

}  // namespace

Result<BackgroundModel> BackgroundModel::Learn(const std::vector<Image>& empty_frames,
                                               const SilhouetteOptions& options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  if (empty_frames.size() < 3) {
    return InvalidArgument("a background model needs at least 3 frames of the empty studio (" +
                           std::to_string(empty_frames.size()) +
                           " given); record a clip of the empty studio (10 or more frames)");
  }
  const Image& first = empty_frames.front();
  if (first.empty()) return InvalidArgument("frame 0 of the empty-studio clip has no pixels");
  if (first.width_px() % 2 != 0 || first.height_px() % 2 != 0) {
    return InvalidArgument("background model: frames must have an even width and height (" +
                           std::to_string(first.width_px()) + "×" +
                           std::to_string(first.height_px()) + " given)");
  }
  for (std::size_t i = 1; i < empty_frames.size(); ++i) {
    const Image& f = empty_frames[i];
    if (f.width_px() != first.width_px() || f.height_px() != first.height_px() ||
        f.format() != first.format()) {
      return InvalidArgument("frame " + std::to_string(i) + " of the empty-studio clip is " +
                             std::to_string(f.width_px()) + "×" + std::to_string(f.height_px()) +
                             " " + std::string(PixelFormatName(f.format())) + ", frame 0 is " +
                             std::to_string(first.width_px()) + "×" +
                             std::to_string(first.height_px()) + " " +
                             std::string(PixelFormatName(first.format())) +
                             ": a background model is learned from the frames of one camera");
    }
  }
  ENSEMBLE_RETURN_IF_ERROR(CheckEmpty(empty_frames, options));

  auto d = std::make_shared<Data>();
  d->options = options;
  d->width = first.width_px();
  d->height = first.height_px();
  d->format = first.format();
  d->frames_learned = static_cast<int>(empty_frames.size());
  const int frames = d->frames_learned;

  if (options.method == SilhouetteMethod::kMog2) {
    d->training_frames = empty_frames;
    d->mog2 = std::make_shared<Mog2Pool>();
    ENSEMBLE_ASSIGN_OR_RETURN(auto mog2, TrainMog2(d->training_frames, options));
    d->mog2->idle.push_back(std::move(mog2));
    d->mog2->created = 1;
  }

  // Per pixel and channel: the mean and variance of the demosaiced clip (float sums of 8-bit
  // values are exact up to 258 frames).
  {
    cv::Mat sum = cv::Mat::zeros(d->height, d->width, CV_32FC3);
    cv::Mat sum_sq = cv::Mat::zeros(d->height, d->width, CV_32FC3);
    for (const Image& frame : empty_frames) {
      ENSEMBLE_ASSIGN_OR_RETURN(const Image rgb, ToRgb8(frame));
      cv::accumulate(rgb.AsMat(), sum);
      cv::accumulateSquare(rgb.AsMat(), sum_sq);
    }
    const float floor = static_cast<float>(options.min_noise_dn);
    d->pixels =
        PlanesFromSums(sum, sum_sq, frames, {floor, floor, floor}, 1, true, d->format, options);
  }
  // Per 2×2 cell of a mosaic: R, G1 + G2 and B of its own samples.
  if (IsBayer(d->format) && options.method != SilhouetteMethod::kMog2) {
    const int cw = d->width / 2, ch = d->height / 2;
    const CellLayout l = LayoutOf(d->format);
    cv::Mat sum = cv::Mat::zeros(ch, cw, CV_32FC3), sum_sq = cv::Mat::zeros(ch, cw, CV_32FC3);
    for (const Image& frame : empty_frames) {
      for (int cy = 0; cy < ch; ++cy) {
        const std::uint8_t* rows[2] = {frame.row(2 * cy), frame.row(2 * cy + 1)};
        float* s1 = sum.ptr<float>(cy);
        float* s2 = sum_sq.ptr<float>(cy);
        for (int cx = 0; cx < cw; ++cx) {
          auto at = [&](int k) -> float { return rows[k >> 1][2 * cx + (k & 1)]; };
          const float v[3] = {at(l.r), at(l.g1) + at(l.g2), at(l.b)};
          for (int c = 0; c < 3; ++c) {
            s1[3 * cx + c] += v[c];
            s2[3 * cx + c] += v[c] * v[c];
          }
        }
      }
    }
    const float floor = static_cast<float>(options.min_noise_dn);
    d->cells = PlanesFromSums(sum, sum_sq, frames, {floor, floor * std::sqrt(2.0f), floor}, 2,
                              false, d->format, options);
  }
  return BackgroundModel(std::move(d));
}

cv::Mat BackgroundModel::MeanRgb() const {
  if (!data_) return {};
  const Planes& p = data_->pixels;
  cv::Mat out(p.height, p.width, CV_8UC3);
  std::uint8_t* o = out.ptr<std::uint8_t>();
  for (std::size_t i = 0; i < p.sites(); ++i) {
    for (int c = 0; c < 3; ++c) {
      o[3 * i + c] = static_cast<std::uint8_t>(std::min(255.0f, p.mean[c][i] * kMeanUnit + 0.5f));
    }
  }
  return out;
}

cv::Mat BackgroundModel::NoiseSigma() const {
  if (!data_) return {};
  const Planes& p = data_->pixels;
  cv::Mat out(p.height, p.width, CV_32FC3);
  float* o = out.ptr<float>();
  for (std::size_t i = 0; i < p.sites(); ++i) {
    for (int c = 0; c < 3; ++c) o[3 * i + c] = kInvSigmaScale / p.inv_sigma[c][i];
  }
  return out;
}

namespace {

// The thresholds of the statistical test.
struct Test {
  float chroma2;      // chroma_threshold_sigma²
  float brightness2;  // brightness_threshold_sigma²
  float alpha_min;
  float alpha_max;
};

Test TestOf(const BackgroundModel::Data& d) {
  const SilhouetteOptions& o = d.options;
  Test t;
  t.chroma2 = static_cast<float>(o.chroma_threshold_sigma * o.chroma_threshold_sigma);
  t.brightness2 = static_cast<float>(o.brightness_threshold_sigma * o.brightness_threshold_sigma);
  // Mono8 has no chromaticity: a shadow cannot be told from a dark object.
  const bool mono = d.format == PixelFormat::kMono8;
  t.alpha_min = mono ? 1.0f : static_cast<float>(o.shadow_min_brightness);
  t.alpha_max = mono ? 1.0f : static_cast<float>(o.highlight_max_brightness);
  return t;
}

// The test of one site with colour (r, g, b) against site i of `p`, key included.
bool ForegroundSite(const Planes& p, const Test& t, std::size_t i, int r, int g, int b) {
  const float a0 = p.inv_sigma[0][i] * kSigmaUnit, a1 = p.inv_sigma[1][i] * kSigmaUnit,
              a2 = p.inv_sigma[2][i] * kSigmaUnit;
  // Background and site colour in noise units (E/σ, I/σ per channel).
  const float e0 = p.mean[0][i] * kMeanUnit * a0, e1 = p.mean[1][i] * kMeanUnit * a1,
              e2 = p.mean[2][i] * kMeanUnit * a2;
  const float i0 = r * a0, i1 = g * a1, i2 = b * a2;
  const float den = e0 * e0 + e1 * e1 + e2 * e2;
  const float alpha = (i0 * e0 + i1 * e1 + i2 * e2) / den;  // brightness distortion
  const float d0 = i0 - alpha * e0, d1 = i1 - alpha * e1, d2 = i2 - alpha * e2;
  const float cd2 = d0 * d0 + d1 * d1 + d2 * d2;  // colour distortion², in σ²
  const float db = alpha - 1.0f;
  const bool off_brightness =
      db * db * den > t.brightness2 && (alpha < t.alpha_min || alpha > t.alpha_max);
  if (!p.key.empty() && p.key[i] != 0) return g - p.key_scale * std::max(r, b) < p.key[i];
  return cd2 > t.chroma2 || off_brightness;
}

#if CV_SIMD128
// Four sites' test in float lanes: all-ones where foreground (the key aside).
inline cv::v_uint32x4 ForegroundLanes(const Planes& p, const Test& t, std::size_t i,
                                      const cv::v_uint32x4& r, const cv::v_uint32x4& g,
                                      const cv::v_uint32x4& b) {
  using namespace cv;
  auto f32 = [](const v_uint32x4& v) { return v_cvt_f32(v_reinterpret_as_s32(v)); };
  auto plane = [&](const std::vector<std::uint16_t>& v) { return f32(v_load_expand(&v[i])); };
  const v_float32x4 sigma_unit = v_setall_f32(kSigmaUnit), mean_unit = v_setall_f32(kMeanUnit);
  const v_float32x4 a0 = plane(p.inv_sigma[0]) * sigma_unit,
                    a1 = plane(p.inv_sigma[1]) * sigma_unit,
                    a2 = plane(p.inv_sigma[2]) * sigma_unit;
  const v_float32x4 e0 = plane(p.mean[0]) * mean_unit * a0, e1 = plane(p.mean[1]) * mean_unit * a1,
                    e2 = plane(p.mean[2]) * mean_unit * a2;
  const v_float32x4 i0 = f32(r) * a0, i1 = f32(g) * a1, i2 = f32(b) * a2;
  const v_float32x4 den = e0 * e0 + e1 * e1 + e2 * e2;
  const v_float32x4 alpha = (i0 * e0 + i1 * e1 + i2 * e2) / den;
  const v_float32x4 d0 = i0 - alpha * e0, d1 = i1 - alpha * e1, d2 = i2 - alpha * e2;
  const v_float32x4 cd2 = d0 * d0 + d1 * d1 + d2 * d2;
  const v_float32x4 db = alpha - v_setall_f32(1.0f);
  const v_float32x4 off_brightness =
      (db * db * den > v_setall_f32(t.brightness2)) &
      ((alpha < v_setall_f32(t.alpha_min)) | (alpha > v_setall_f32(t.alpha_max)));
  return v_reinterpret_as_u32((cd2 > v_setall_f32(t.chroma2)) | off_brightness);
}

// Sixteen sites [i, i + 16) with 16-bit channels: 255 where foreground.
inline cv::v_uint8x16 Foreground16(const Planes& p, const Test& t, std::size_t i,
                                   const cv::v_uint16x8 (&r)[2], const cv::v_uint16x8 (&g)[2],
                                   const cv::v_uint16x8 (&b)[2], const cv::v_uint16x8 (&rb)[2]) {
  using namespace cv;
  v_uint32x4 fg[4];
  for (int h = 0; h < 2; ++h) {
    v_uint32x4 r32[2], g32[2], b32[2];
    v_expand(r[h], r32[0], r32[1]);
    v_expand(g[h], g32[0], g32[1]);
    v_expand(b[h], b32[0], b32[1]);
    for (int q = 0; q < 2; ++q) {
      fg[2 * h + q] = ForegroundLanes(p, t, i + 8 * h + 4 * q, r32[q], g32[q], b32[q]);
    }
  }
  v_uint8x16 result = v_pack_b(fg[0], fg[1], fg[2], fg[3]);
  if (!p.key.empty()) {
    // Keyed sites: foreground while green − key_scale × max(red, blue) is below the key.
    v_int16x8 below[2], keyed[2];
    for (int h = 0; h < 2; ++h) {
      const v_int16x8 k = v_reinterpret_as_s16(v_load(&p.key[i + 8 * h]));
      v_int16x8 greenness = v_reinterpret_as_s16(g[h]) - v_reinterpret_as_s16(rb[h]);
      if (p.key_scale == 2) greenness = greenness - v_reinterpret_as_s16(rb[h]);
      below[h] = greenness < k;
      keyed[h] = k != v_setzero_s16();
    }
    const v_uint8x16 key_fg =
        v_pack_b(v_reinterpret_as_u16(below[0]), v_reinterpret_as_u16(below[1]));
    const v_uint8x16 is_keyed =
        v_pack_b(v_reinterpret_as_u16(keyed[0]), v_reinterpret_as_u16(keyed[1]));
    result = v_select(is_keyed, key_fg, result);
  }
  return result;
}
#endif

// Pixels [x0, x1) of a row: `rgb` holds the row's pixels (RGB8), `i0` is the index of its first
// pixel in the planes; `out` gets 255 for foreground, 0 otherwise.
void ClassifyPixels(const Planes& p, const Test& t, const std::uint8_t* rgb, std::size_t i0, int x0,
                    int x1, std::uint8_t* out) {
  int x = x0;
#if CV_SIMD128
  using namespace cv;
  for (; x + 16 <= x1; x += 16) {
    v_uint8x16 r, g, b;
    v_load_deinterleave(rgb + 3 * x, r, g, b);
    v_uint16x8 r16[2], g16[2], b16[2], rb16[2];
    v_expand(r, r16[0], r16[1]);
    v_expand(g, g16[0], g16[1]);
    v_expand(b, b16[0], b16[1]);
    v_expand(v_max(r, b), rb16[0], rb16[1]);
    v_store(out + x, Foreground16(p, t, i0 + x, r16, g16, b16, rb16));
  }
#endif
  for (; x < x1; ++x) {
    const std::uint8_t* c = rgb + 3 * x;
    out[x] = ForegroundSite(p, t, i0 + x, c[0], c[1], c[2]) ? 255 : 0;
  }
}

// One row of 2×2 cells from the mosaic rows `top` and `bottom`.
void ClassifyCells(const Planes& p, const Test& t, const CellLayout& l, const std::uint8_t* top,
                   const std::uint8_t* bottom, std::size_t i0, std::uint8_t* out) {
  int x = 0;
#if CV_SIMD128
  using namespace cv;
  for (; x + 16 <= p.width; x += 16) {
    v_uint8x16 s[4];  // the cells' samples by place: top left, top right, bottom left, right
    v_load_deinterleave(top + 2 * x, s[0], s[1]);
    v_load_deinterleave(bottom + 2 * x, s[2], s[3]);
    v_uint16x8 r16[2], g16[2], b16[2], g2[2], rb16[2];
    v_expand(s[l.r], r16[0], r16[1]);
    v_expand(s[l.g1], g16[0], g16[1]);
    v_expand(s[l.g2], g2[0], g2[1]);
    v_expand(s[l.b], b16[0], b16[1]);
    v_expand(v_max(s[l.r], s[l.b]), rb16[0], rb16[1]);
    g16[0] = g16[0] + g2[0];
    g16[1] = g16[1] + g2[1];
    v_store(out + x, Foreground16(p, t, i0 + x, r16, g16, b16, rb16));
  }
#endif
  for (; x < p.width; ++x) {
    const std::uint8_t* rows[2] = {top + 2 * x, bottom + 2 * x};
    auto at = [&](int k) -> int { return rows[k >> 1][k & 1]; };
    out[x] = ForegroundSite(p, t, i0 + x, at(l.r), at(l.g1) + at(l.g2), at(l.b)) ? 255 : 0;
  }
}

// Demosaicing gives a background pixel next to an actor some of the actor's colour (its missing
// channels are interpolated from neighbours), which puts a one-pixel rim around every raw
// silhouette. The pixel's own sample is free of it: an edge pixel of the raw foreground whose
// own sample is within edge_sample_sigma of the background is background.
void PeelDemosaicRim(const BackgroundModel::Data& d, const Image& frame, cv::Mat& mask) {
  thread_local cv::Mat inner;
  cv::erode(mask, inner, cv::getStructuringElement(cv::MORPH_CROSS, cv::Size(3, 3)));
  const Planes& p = d.pixels;
  const float k = static_cast<float>(d.options.edge_sample_sigma);
  int channel[2][2];  // of the first two pixels of even and odd rows
  for (int y = 0; y < 2; ++y) {
    for (int x = 0; x < 2; ++x) channel[y][x] = BayerChannel(d.format, x, y);
  }
  for (int y = 0; y < d.height; ++y) {
    std::uint8_t* m = mask.ptr<std::uint8_t>(y);
    const std::uint8_t* in = inner.ptr<std::uint8_t>(y);
    const std::uint8_t* raw = frame.row(y);
    const std::size_t i0 = static_cast<std::size_t>(y) * d.width;
    auto peel = [&](int x) {
      if (m[x] == 0 || in[x] != 0) return;
      const int c = channel[y & 1][x & 1];
      const std::size_t i = i0 + x;
      const float diff = std::abs(raw[x] - p.mean[c][i] * kMeanUnit);
      if (diff * p.inv_sigma[c][i] * kSigmaUnit <= k) m[x] = 0;
    };
    int x = 0;
    // Most of a row is background or inside: eight pixels at a time until an edge.
    for (; x + 8 <= d.width; x += 8) {
      std::uint64_t outer, inside;
      std::memcpy(&outer, m + x, 8);
      std::memcpy(&inside, in + x, 8);
      if ((outer & ~inside) == 0) continue;
      for (int j = x; j < x + 8; ++j) peel(j);
    }
    for (; x < d.width; ++x) peel(x);
  }
}

// Clears foreground cells none of whose eight neighbours is foreground: noise, or less than the
// opening keeps.
void RemoveIsolatedCells(cv::Mat& cells) {
  for (int y = 0; y < cells.rows; ++y) {
    std::uint8_t* row = cells.ptr<std::uint8_t>(y);
    const std::uint8_t* above = y > 0 ? cells.ptr<std::uint8_t>(y - 1) : nullptr;
    const std::uint8_t* below = y + 1 < cells.rows ? cells.ptr<std::uint8_t>(y + 1) : nullptr;
    for (int x0 = 0; x0 < cells.cols; x0 += 8) {
      const int x1 = std::min(cells.cols, x0 + 8);
      std::uint64_t word = 0;
      std::memcpy(&word, row + x0, x1 - x0);
      if (word == 0) continue;
      for (int x = x0; x < x1; ++x) {
        if (row[x] == 0) continue;
        bool neighbour = false;
        for (int dx = -1; dx <= 1 && !neighbour; ++dx) {
          const int nx = x + dx;
          if (nx < 0 || nx >= cells.cols) continue;
          neighbour = (dx != 0 && row[nx]) || (above && above[nx]) || (below && below[nx]);
        }
        if (!neighbour) row[x] = 0;
      }
    }
  }
}

// kStatistical / kChromaKey on a Bayer frame, coarse to fine: every 2×2 cell is tested on its
// own four samples (no demosaicing, a quarter of the tests); cells whose 3×3 neighbourhood is
// all foreground are foreground, all background are background, and only the pixels of the
// remaining cells (the silhouette's edge) are tested one by one on the demosaiced image.
void ClassifyCoarseToFine(const BackgroundModel::Data& d, const Image& frame, cv::Mat& mask) {
  const Test t = TestOf(d);
  const Planes& cp = d.cells;
  const CellLayout layout = LayoutOf(d.format);
  thread_local cv::Mat cells, grown, inside, work;
  cells.create(cp.height, cp.width, CV_8UC1);
  for (int cy = 0; cy < cp.height; ++cy) {
    ClassifyCells(cp, t, layout, frame.row(2 * cy), frame.row(2 * cy + 1),
                  static_cast<std::size_t>(cy) * cp.width, cells.ptr<std::uint8_t>(cy));
  }
  RemoveIsolatedCells(cells);
  const cv::Mat square = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(3, 3));
  cv::dilate(cells, grown, square);
  cv::erode(cells, inside, square);
  // Inside cells as 2×2 pixels.
  for (int cy = 0; cy < cp.height; ++cy) {
    const std::uint8_t* in = inside.ptr<std::uint8_t>(cy);
    std::uint8_t* m0 = mask.ptr<std::uint8_t>(2 * cy);
    std::uint8_t* m1 = mask.ptr<std::uint8_t>(2 * cy + 1);
    int cx = 0;
#if CV_SIMD128
    for (; cx + 16 <= cp.width; cx += 16) {
      const cv::v_uint8x16 v = cv::v_load(in + cx);
      cv::v_uint8x16 lo, hi;
      cv::v_zip(v, v, lo, hi);
      cv::v_store(m0 + 2 * cx, lo);
      cv::v_store(m0 + 2 * cx + 16, hi);
    }
#endif
    for (; cx < cp.width; ++cx) m0[2 * cx] = m0[2 * cx + 1] = in[cx];
    std::memcpy(m1, m0, d.width);
  }
  // The edge cells, pixel by pixel, a strip of demosaiced rows at a time.
  constexpr int kStripCells = kStripRows / 2;
  for (int c0 = 0; c0 < cp.height; c0 += kStripCells) {
    const int c1 = std::min(cp.height, c0 + kStripCells);
    bool any = false;
    for (int cy = c0; cy < c1 && !any; ++cy) any = cv::countNonZero(grown.row(cy)) > 0;
    if (!any) continue;
    const cv::Mat strip = StripToRgb(frame, 2 * c0, 2 * c1, work);
    for (int cy = c0; cy < c1; ++cy) {
      const std::uint8_t* g = grown.ptr<std::uint8_t>(cy);
      const std::uint8_t* in = inside.ptr<std::uint8_t>(cy);
      for (int cx = 0; cx < cp.width;) {
        if (cx + 8 <= cp.width) {
          std::uint64_t grown8, inside8;
          std::memcpy(&grown8, g + cx, 8);
          std::memcpy(&inside8, in + cx, 8);
          if ((grown8 & ~inside8) == 0) {  // eight cells all outside or all inside
            cx += 8;
            continue;
          }
        }
        if (g[cx] == 0 || in[cx] != 0) {
          ++cx;
          continue;
        }
        int end = cx + 1;
        while (end < cp.width && g[end] != 0 && in[end] == 0) ++end;
        for (int y = 2 * cy; y < 2 * cy + 2; ++y) {
          ClassifyPixels(d.pixels, t, strip.ptr<std::uint8_t>(y - 2 * c0),
                         static_cast<std::size_t>(y) * d.width, 2 * cx, 2 * end,
                         mask.ptr<std::uint8_t>(y));
        }
        cx = end;
      }
    }
  }
}

// The raw foreground of a kStatistical / kChromaKey model into `mask` (CV_8UC1, 0/255).
void ClassifyStatistical(const BackgroundModel::Data& d, const Image& frame, cv::Mat& mask) {
  if (!d.cells.empty() && d.options.coarse_to_fine) {
    ClassifyCoarseToFine(d, frame, mask);
  } else {
    const Test t = TestOf(d);
    thread_local cv::Mat work;
    for (int y0 = 0; y0 < d.height; y0 += kStripRows) {
      const int y1 = std::min(d.height, y0 + kStripRows);
      const cv::Mat strip = StripToRgb(frame, y0, y1, work);
      for (int y = y0; y < y1; ++y) {
        ClassifyPixels(d.pixels, t, strip.ptr<std::uint8_t>(y - y0),
                       static_cast<std::size_t>(y) * d.width, 0, d.width,
                       mask.ptr<std::uint8_t>(y));
      }
    }
  }
  if (IsBayer(d.format) && d.options.edge_sample_sigma > 0) PeelDemosaicRim(d, frame, mask);
}

Status ClassifyMog2(const BackgroundModel::Data& d, const Image& frame, cv::Mat& mask) {
  Mog2Pool& pool = *d.mog2;
  cv::Ptr<cv::BackgroundSubtractorMOG2> mog2;
  {
    std::unique_lock lock(pool.mutex);
    if (pool.idle.empty() && pool.created < d.options.mog2_instances) {
      ++pool.created;
      lock.unlock();
      auto trained = TrainMog2(d.training_frames, d.options);
      lock.lock();
      if (!trained.ok()) {
        --pool.created;
        return trained.status();
      }
      mog2 = std::move(trained).value();
    } else {
      pool.returned.wait(lock, [&] { return !pool.idle.empty(); });
      mog2 = std::move(pool.idle.back());
      pool.idle.pop_back();
    }
  }
  Status status;
  try {
    // The same conversion as the training frames' (ToRgb8): MOG2 starts over on a new type.
    // `converted` is only ever written by cvtColor, never made to share the frame's pixels.
    thread_local cv::Mat converted;
    cv::Mat rgb;
    if (IsBayer(frame.format())) {
      cv::cvtColor(frame.AsMat(), converted, BayerToRgbCode(frame.format()));
      rgb = converted;
    } else if (frame.format() == PixelFormat::kMono8) {
      cv::cvtColor(frame.AsMat(), converted, cv::COLOR_GRAY2RGB);
      rgb = converted;
    } else {
      rgb = frame.AsMat();
    }
    cv::Mat fg;
    mog2->apply(rgb, fg, 0);
    // 255: foreground; 127: shadow (background); 0: background.
    cv::compare(fg, 200, mask, cv::CMP_GT);
    if (IsBayer(d.format) && d.options.edge_sample_sigma > 0) PeelDemosaicRim(d, frame, mask);
  } catch (const cv::Exception& e) {
    status = Internal(std::string("OpenCV's MOG2 failed: ") + e.what());
  }
  {
    std::lock_guard lock(pool.mutex);
    pool.idle.push_back(std::move(mog2));
  }
  pool.returned.notify_one();
  return status;
}

}  // namespace

void CleanUpSilhouette(const SilhouetteOptions& o, cv::Mat& mask) {
  ENSEMBLE_CHECK(mask.type() == CV_8UC1);
  if (o.open_radius_px > 0) {
    cv::morphologyEx(mask, mask, cv::MORPH_OPEN, Disk(o.open_radius_px));
  }
  // What follows only needs the neighbourhood of the foreground.
  const cv::Rect box = cv::boundingRect(mask);
  if (box.empty()) return;
  const int margin = o.close_radius_px + 2;
  const cv::Rect roi_rect =
      cv::Rect(box.x - margin, box.y - margin, box.width + 2 * margin, box.height + 2 * margin) &
      cv::Rect(0, 0, mask.cols, mask.rows);
  cv::Mat roi = mask(roi_rect);
  if (o.close_radius_px > 0) {
    // OpenCV's default border leaves the image edge alone (neither grown nor eroded).
    cv::morphologyEx(roi, roi, cv::MORPH_CLOSE, Disk(o.close_radius_px));
  }
  if (o.min_component_px > 0) FilterComponents(roi, true, o.min_component_px, 8);
  if (o.max_hole_px > 0) FilterComponents(roi, false, o.max_hole_px, 4);
}

Result<SilhouetteMask> BackgroundModel::Extract(const Image& frame) const {
  if (!data_) return FailedPrecondition("Extract on an empty BackgroundModel: learn or read one");
  const Data& d = *data_;
  if (frame.width_px() != d.width || frame.height_px() != d.height || frame.format() != d.format) {
    return InvalidArgument(
        "silhouette: the frame is " + std::to_string(frame.width_px()) + "×" +
        std::to_string(frame.height_px()) + " " + std::string(PixelFormatName(frame.format())) +
        " but the background model was learned from " + std::to_string(d.width) + "×" +
        std::to_string(d.height) + " " + std::string(PixelFormatName(d.format)) +
        " frames: use the model of this frame's camera, or learn one from its empty clip");
  }
  if (frame.empty()) return InvalidArgument("silhouette: the frame has no pixels");
  thread_local cv::Mat mask;
  mask.create(d.height, d.width, CV_8UC1);
  if (d.options.method == SilhouetteMethod::kMog2) {
    ENSEMBLE_RETURN_IF_ERROR(ClassifyMog2(d, frame, mask));
  } else {
    ClassifyStatistical(d, frame, mask);
  }
  CleanUpSilhouette(d.options, mask);
  SilhouetteMask out(d.width, d.height);
  PackMask(mask, out);
  return out;
}

// ---- Files ---------------------------------------------------------------------------------

namespace {

void Append(std::vector<std::uint8_t>& out, const void* p, std::size_t n) {
  const auto* b = static_cast<const std::uint8_t*>(p);
  out.insert(out.end(), b, b + n);
}
void AppendU32(std::vector<std::uint8_t>& out, std::uint32_t v) {
  std::uint8_t b[4] = {static_cast<std::uint8_t>(v), static_cast<std::uint8_t>(v >> 8),
                       static_cast<std::uint8_t>(v >> 16), static_cast<std::uint8_t>(v >> 24)};
  Append(out, b, 4);
}
std::uint32_t ReadU32(const std::uint8_t* p) {
  return p[0] | (p[1] << 8) | (p[2] << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}

// The planes' bytes: mean ×3, 1/σ ×3, then the key when there is one (u16 each).
void AppendPlanes(std::vector<std::uint8_t>& out, const Planes& p) {
  for (const auto& plane : p.mean) Append(out, plane.data(), p.sites() * 2);
  for (const auto& plane : p.inv_sigma) Append(out, plane.data(), p.sites() * 2);
  if (!p.key.empty()) Append(out, p.key.data(), p.sites() * 2);
}
std::size_t PlanesBytes(std::size_t sites, bool key) {
  return sites * 2 * (key ? 7 : 6);
}

}  // namespace

Status BackgroundModel::Write(const std::string& path) const {
  if (!data_) return FailedPrecondition("Write of an empty BackgroundModel");
  const Data& d = *data_;
  const bool mog2 = d.options.method == SilhouetteMethod::kMog2;
  nlohmann::json header = {
      {"method", SilhouetteMethodName(d.options.method)},
      {"format", PixelFormatName(d.format)},
      {"width_px", d.width},
      {"height_px", d.height},
      {"frames_learned", d.frames_learned},
      {"options", OptionsToJson(d.options)},
      {"contents", mog2 ? "the training frames"
                        : "per pixel, then (Bayer) per 2x2 cell: mean RGB x64, 1/sigma x4096, "
                          "chroma key greenness (u16 planes)"},
  };
  const std::string text = header.dump();
  std::vector<std::uint8_t> out;
  Append(out, kMagic, sizeof kMagic);
  AppendU32(out, static_cast<std::uint32_t>(text.size()));
  Append(out, text.data(), text.size());
  if (mog2) {
    for (const Image& f : d.training_frames) Append(out, f.data(), f.size_bytes());
  } else {
    AppendPlanes(out, d.pixels);
    if (!d.cells.empty()) AppendPlanes(out, d.cells);
  }
  AppendU32(out, Crc32c(out));
  // Written beside and renamed, so a crash never leaves a torn model under the final name.
  const std::string tmp = path + ".tmp";
  {
    std::ofstream file(tmp, std::ios::binary | std::ios::trunc);
    if (!file) return IoError("cannot write the background model to " + tmp);
    file.write(reinterpret_cast<const char*>(out.data()), static_cast<std::streamsize>(out.size()));
    if (!file) return IoError("writing the background model to " + tmp + " failed (disk full?)");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) return IoError("cannot rename " + tmp + " to " + path + ": " + ec.message());
  return Status::Ok();
}

Result<BackgroundModel> BackgroundModel::Read(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) return NotFound("no background model at " + path);
  std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(file)),
                                  std::istreambuf_iterator<char>());
  auto corrupt = [&](const std::string& what) {
    return DataLoss(path + ": not a valid background model (" + what +
                    "); learn the model again from the empty-studio clip");
  };
  if (bytes.size() < sizeof kMagic + 8 || std::memcmp(bytes.data(), kMagic, sizeof kMagic) != 0) {
    return corrupt("no ENSBGM01 signature");
  }
  const std::size_t body = bytes.size() - 4;
  if (Crc32c(std::span(bytes.data(), body)) != ReadU32(bytes.data() + body)) {
    return corrupt("checksum mismatch: the file is truncated or damaged");
  }
  const std::uint32_t header_size = ReadU32(bytes.data() + sizeof kMagic);
  std::size_t pos = sizeof kMagic + 4;
  if (header_size > body - pos) return corrupt("header longer than the file");
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(bytes.begin() + pos, bytes.begin() + pos + header_size);
  } catch (const nlohmann::json::exception& e) {
    return corrupt(std::string("header: ") + e.what());
  }
  pos += header_size;
  auto d = std::make_shared<Data>();
  try {
    auto options = OptionsFromJson(header.at("options"));
    if (!options.ok()) return corrupt(options.status().message());
    d->options = *options;
    const auto format = PixelFormatFromName(header.at("format").get<std::string>());
    if (!format) return corrupt("unknown pixel format");
    d->format = *format;
    d->width = header.at("width_px").get<int>();
    d->height = header.at("height_px").get<int>();
    d->frames_learned = header.at("frames_learned").get<int>();
  } catch (const nlohmann::json::exception& e) {
    return corrupt(std::string("header: ") + e.what());
  }
  if (d->width <= 0 || d->height <= 0 || d->width % 2 != 0 || d->height % 2 != 0 ||
      d->width > 65536 || d->height > 65536 || d->frames_learned < 3) {
    return corrupt("bad image size or frame count");
  }
  const std::size_t n = static_cast<std::size_t>(d->width) * d->height;
  const std::size_t left = body - pos;
  const std::uint8_t* at = bytes.data() + pos;
  if (d->options.method == SilhouetteMethod::kMog2) {
    const std::size_t frame_bytes = n * BytesPerPixel(d->format);
    if (frame_bytes * d->frames_learned != left) return corrupt("wrong size for its frames");
    std::vector<Image> frames;
    for (int i = 0; i < d->frames_learned; ++i, at += frame_bytes) {
      frames.push_back(Image::FromBytes(d->width, d->height, d->format,
                                        std::vector<std::uint8_t>(at, at + frame_bytes))
                           .value());
    }
    // OpenCV's MOG2 cannot be restored: it is learned again from the clip.
    auto learned = Learn(frames, d->options);
    if (!learned.ok()) return learned.status().WithContext("while reading " + path);
    return learned;
  }
  const bool key = d->options.method == SilhouetteMethod::kChromaKey;
  const bool cells = IsBayer(d->format);
  if (PlanesBytes(n, key) + (cells ? PlanesBytes(n / 4, key) : 0) != left) {
    return corrupt("wrong size for its image size");
  }
  auto read_planes = [&](Planes& p, int width, int height, int key_scale) {
    p.width = width;
    p.height = height;
    p.key_scale = key_scale;
    const std::size_t sites = p.sites();
    auto take = [&](std::vector<std::uint16_t>& plane) {
      plane.resize(sites);
      std::memcpy(plane.data(), at, sites * 2);
      at += sites * 2;
    };
    for (auto& plane : p.mean) take(plane);
    for (auto& plane : p.inv_sigma) take(plane);
    if (key) take(p.key);
    for (int c = 0; c < 3; ++c) {
      for (std::size_t i = 0; i < sites; ++i) {
        if (p.inv_sigma[c][i] == 0 || p.mean[c][i] == 0) return false;
      }
    }
    return true;
  };
  if (!read_planes(d->pixels, d->width, d->height, 1)) return corrupt("zero mean or 1/σ");
  if (cells && !read_planes(d->cells, d->width / 2, d->height / 2, 2)) {
    return corrupt("zero mean or 1/σ");
  }
  return BackgroundModel(std::move(d));
}

}  // namespace ensemble::reconstruct
