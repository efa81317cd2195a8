#include "calib/observations.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <thread>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/take.h"

namespace ensemble::calib {

namespace fs = std::filesystem;

namespace {

// One image to detect the board in.
struct ImageJob {
  std::size_t camera = 0;  // index into the observations
  std::string view;
  std::string identity;                        // cache key
  std::function<Result<cv::Mat>()> load_gray;  // 8-bit grey
};

std::string CachePath(const std::string& dir, const std::string& camera_name) {
  return (fs::path(dir) / (camera_name + ".detections.json")).string();
}

nlohmann::json LoadCache(const std::string& path, const std::string& fingerprint) {
  std::ifstream in(path);
  if (!in) return nlohmann::json::object();
  const nlohmann::json j = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
  // A damaged cache or one of another board is simply detected again.
  if (!j.is_object() || j.value("board", "") != fingerprint || !j.contains("entries") ||
      !j["entries"].is_object()) {
    return nlohmann::json::object();
  }
  return j["entries"];
}

Status SaveCache(const std::string& path, const std::string& fingerprint,
                 const nlohmann::json& entries) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    out << nlohmann::json{{"board", fingerprint}, {"entries", entries}}.dump() << "\n";
    if (!out) return Unavailable("cannot write the detection cache '" + tmp + "'");
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) return Unavailable("cannot write the detection cache '" + path + "': " + ec.message());
  return Status::Ok();
}

nlohmann::json DetectionJson(const BoardDetection& d, int width_px, int height_px) {
  std::vector<double> px;
  for (const auto& p : d.pixels) {
    px.push_back(p.x());
    px.push_back(p.y());
  }
  return {{"ids", d.ids}, {"px", px}, {"w", width_px}, {"h", height_px}};
}

std::optional<BoardDetection> DetectionFromJson(const nlohmann::json& j, int* width_px,
                                                int* height_px) {
  if (!j.is_object() || !j.contains("ids") || !j.contains("px")) return std::nullopt;
  BoardDetection d;
  try {
    d.ids = j["ids"].get<std::vector<int>>();
    const auto px = j["px"].get<std::vector<double>>();
    if (px.size() != 2 * d.ids.size()) return std::nullopt;
    for (std::size_t k = 0; k < d.ids.size(); ++k) d.pixels.emplace_back(px[2 * k], px[2 * k + 1]);
    *width_px = j.value("w", 0);
    *height_px = j.value("h", 0);
  } catch (const nlohmann::json::exception&) {
    return std::nullopt;
  }
  return d;
}

// Detects the board in every job not already in the cache, on `threads` threads, and fills the
// observations; the caches are rewritten with every result.
Status RunJobs(std::vector<ImageJob> jobs, const ObservationOptions& options,
               std::vector<CameraObservations>* observations) {
  const std::string fingerprint = options.board.Fingerprint();
  std::vector<nlohmann::json> caches(observations->size(), nlohmann::json::object());
  if (!options.cache_dir.empty()) {
    std::error_code ec;
    fs::create_directories(options.cache_dir, ec);
    if (ec) {
      return Unavailable("cannot create the detection cache directory '" + options.cache_dir +
                         "': " + ec.message() + " (pass another --cache or --no-cache)");
    }
    for (std::size_t c = 0; c < observations->size(); ++c) {
      caches[c] = LoadCache(CachePath(options.cache_dir, (*observations)[c].name), fingerprint);
    }
  }
  // Cached entries first; what is left is detected.
  std::vector<ImageJob> todo;
  for (ImageJob& job : jobs) {
    CameraObservations& obs = (*observations)[job.camera];
    const nlohmann::json& cache = caches[job.camera];
    int w = 0, h = 0;
    if (auto it = cache.find(job.identity); it != cache.end()) {
      if (auto d = DetectionFromJson(*it, &w, &h)) {
        obs.views[job.view] = std::move(*d);
        if (obs.width_px == 0) obs.width_px = w, obs.height_px = h;
        continue;
      }
    }
    todo.push_back(std::move(job));
  }
  const std::size_t cached = jobs.size() - todo.size();
  if (options.progress && cached > 0) {
    options.progress("board detections of " + std::to_string(cached) + " images from the cache");
  }
  std::mutex mutex;
  Status failure = Status::Ok();
  std::atomic<std::size_t> next{0}, done{0};
  const auto start = std::chrono::steady_clock::now();
  auto last_report = start;
  auto worker = [&] {
    for (std::size_t i = next++; i < todo.size(); i = next++) {
      const ImageJob& job = todo[i];
      Result<cv::Mat> gray = job.load_gray();
      Result<BoardDetection> detection =
          gray.ok() ? DetectBoard(*gray, options.board) : Result<BoardDetection>(gray.status());
      std::lock_guard<std::mutex> lock(mutex);
      if (!detection.ok()) {
        if (failure.ok()) failure = detection.status();
        next = todo.size();  // stop the others
        return;
      }
      CameraObservations& obs = (*observations)[job.camera];
      if (obs.width_px == 0) {
        obs.width_px = gray->cols;
        obs.height_px = gray->rows;
      } else if (obs.width_px != gray->cols || obs.height_px != gray->rows) {
        if (failure.ok())
          failure = InvalidArgument(
              obs.name + ": image '" + job.view + "' is " + std::to_string(gray->cols) + "x" +
              std::to_string(gray->rows) + " but the camera's other images are " +
              std::to_string(obs.width_px) + "x" + std::to_string(obs.height_px));
        next = todo.size();
        return;
      }
      caches[job.camera][job.identity] = DetectionJson(*detection, gray->cols, gray->rows);
      obs.views[job.view] = std::move(*detection);
      ++done;
      const auto now = std::chrono::steady_clock::now();
      if (options.progress &&
          (now - last_report > std::chrono::seconds(2) || done == todo.size())) {
        last_report = now;
        const double s = std::chrono::duration<double>(now - start).count();
        char line[160];
        std::snprintf(line, sizeof line, "detected the board in %zu/%zu images, %.0f s, ETA %.0f s",
                      done.load(), todo.size(), s,
                      s / static_cast<double>(done) * static_cast<double>(todo.size() - done));
        options.progress(line);
      }
    }
  };
  const int threads = options.threads > 0
                          ? options.threads
                          : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  // What was detected is kept even when a later image failed: nothing to redo next time.
  if (!options.cache_dir.empty() && !todo.empty()) {
    for (std::size_t c = 0; c < observations->size(); ++c) {
      ENSEMBLE_RETURN_IF_ERROR(
          SaveCache(CachePath(options.cache_dir, (*observations)[c].name), fingerprint, caches[c]));
    }
  }
  return failure;
}

cv::Mat GrayOf(const cv::Mat& image) {
  if (image.channels() == 1) return image;
  cv::Mat gray;
  cv::cvtColor(image, gray, image.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
  return gray;
}

bool IsImageFile(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char ch) { return std::tolower(ch); });
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".bmp" || ext == ".tif" ||
         ext == ".tiff";
}

}  // namespace

Status ObservationOptions::Validate() const {
  ENSEMBLE_RETURN_IF_ERROR(board.Validate());
  if (frame_step < 1) return InvalidArgument("frame_step must be at least 1");
  if (threads < 0) return InvalidArgument("threads must be >= 0 (0: one per core)");
  return Status::Ok();
}

Result<std::vector<std::string>> TakeFloorViews(const std::string& take_dir) {
  ENSEMBLE_ASSIGN_OR_RETURN(const TakeManifest manifest, ReadTakeManifest(take_dir));
  std::vector<std::string> views;
  const auto it = manifest.extra.find("floor_frames");
  if (it == manifest.extra.end()) return views;
  if (!it->is_array() || it->size() != 2 || !(*it)[0].is_number_integer() ||
      !(*it)[1].is_number_integer()) {
    return InvalidArgument(take_dir + "/take.json: floor_frames must be [first, last]");
  }
  for (std::int64_t f = (*it)[0].get<std::int64_t>(); f <= (*it)[1].get<std::int64_t>(); ++f) {
    views.push_back(std::to_string(f));
  }
  return views;
}

Result<std::vector<CameraObservations>> ObserveTake(const std::string& take_dir,
                                                    const ObservationOptions& options,
                                                    const std::vector<std::string>& always_views) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  ENSEMBLE_ASSIGN_OR_RETURN(auto opened, TakeReader::Open(take_dir));
  std::shared_ptr<const TakeReader> reader(std::move(opened));
  std::vector<CameraObservations> observations;
  std::vector<ImageJob> jobs;
  for (const TakeCamera& camera : reader->manifest().cameras) {
    CameraObservations obs;
    obs.id = camera.id;
    obs.name = "cam" + std::to_string(camera.id.value());
    obs.width_px = camera.width_px;
    obs.height_px = camera.height_px;
    const std::size_t index = observations.size();
    observations.push_back(obs);
    for (std::int64_t f = 0; f < reader->manifest().frame_count; ++f) {
      const std::string view = std::to_string(f);
      const bool always =
          std::find(always_views.begin(), always_views.end(), view) != always_views.end();
      if (f % options.frame_step != 0 && !always) continue;
      if (!reader->Has(camera.id, FrameIndex(f))) continue;
      const CameraId id = camera.id;
      jobs.push_back({index, view, "frame " + view, [reader, id, f]() -> Result<cv::Mat> {
                        ENSEMBLE_ASSIGN_OR_RETURN(const Frame frame,
                                                  reader->Read(id, FrameIndex(f)));
                        ENSEMBLE_ASSIGN_OR_RETURN(const Image rgb, ToRgb8(frame.image));
                        cv::Mat gray;
                        cv::cvtColor(rgb.AsMat(), gray, cv::COLOR_RGB2GRAY);
                        return gray;
                      }});
    }
  }
  if (jobs.empty()) return InvalidArgument(take_dir + ": the take has no frames");
  ENSEMBLE_RETURN_IF_ERROR(RunJobs(std::move(jobs), options, &observations));
  return observations;
}

Result<std::vector<CameraObservations>> ObserveImageFolders(
    const std::vector<std::pair<std::string, std::string>>& camera_folders,
    const ObservationOptions& options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  std::vector<CameraObservations> observations;
  std::vector<ImageJob> jobs;
  for (std::size_t c = 0; c < camera_folders.size(); ++c) {
    const auto& [name, folder] = camera_folders[c];
    std::error_code ec;
    if (!fs::is_directory(folder, ec)) {
      return NotFound("camera " + name + ": '" + folder + "' is not a directory of images");
    }
    std::vector<fs::path> files;
    for (const auto& entry : fs::directory_iterator(folder, ec)) {
      if (entry.is_regular_file() && IsImageFile(entry.path())) files.push_back(entry.path());
    }
    std::sort(files.begin(), files.end());
    if (files.empty()) {
      return NotFound("camera " + name + ": no .png/.jpg/.bmp/.tif images in '" + folder + "'");
    }
    CameraObservations obs;
    obs.id = CameraId(static_cast<std::uint16_t>(c));
    obs.name = name;
    observations.push_back(obs);
    for (const fs::path& file : files) {
      const auto size = fs::file_size(file, ec);
      const auto mtime = fs::last_write_time(file, ec).time_since_epoch().count();
      const std::string path = file.string();
      jobs.push_back(
          {c, file.stem().string(),
           file.filename().string() + " " + std::to_string(size) + " " + std::to_string(mtime),
           [path]() -> Result<cv::Mat> {
             const cv::Mat image = cv::imread(path, cv::IMREAD_UNCHANGED);
             if (image.empty()) {
               return InvalidArgument("cannot read image '" + path +
                                      "': not an image OpenCV can decode, or damaged");
             }
             if (image.depth() != CV_8U) {
               return InvalidArgument("image '" + path +
                                      "' is not 8 bits per channel; convert it first");
             }
             return GrayOf(image);
           }});
    }
  }
  ENSEMBLE_RETURN_IF_ERROR(RunJobs(std::move(jobs), options, &observations));
  return observations;
}

}  // namespace ensemble::calib
