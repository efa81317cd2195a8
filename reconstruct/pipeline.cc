#include "reconstruct/pipeline.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <mutex>

#include <opencv2/imgcodecs.hpp>

#include "core/log.h"
#include "core/parallel.h"
#include "core/take.h"
#include "reconstruct/export.h"

namespace ensemble::reconstruct {

namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

std::string CameraName(CameraId id) {
  return "cam" + std::to_string(id.value());
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

std::string FrameStem(std::int64_t frame) {
  char name[32];
  std::snprintf(name, sizeof name, "%05lld", static_cast<long long>(frame));
  return name;
}

}  // namespace

Status ReconstructOptions::Validate() const {
  ENSEMBLE_RETURN_IF_ERROR(silhouettes.Validate());
  ENSEMBLE_RETURN_IF_ERROR(hull.Validate());
  ENSEMBLE_RETURN_IF_ERROR(mesh.Validate());
  if (color_vertices) ENSEMBLE_RETURN_IF_ERROR(color.Validate());
  if (silhouette_margin_px < 0 || silhouette_margin_px > 16) {
    return InvalidArgument("the silhouette margin must lie in 0..16 pixels");
  }
  return Status::Ok();
}

Result<FrameSetReconstructor> FrameSetReconstructor::Create(
    StudioCalibration calibration, std::vector<BackgroundModel> backgrounds,
    const ReconstructOptions& options, std::optional<calib::StudioColorCorrection> colors) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  if (calibration.cameras.empty()) return InvalidArgument("the calibration has no cameras");
  if (!backgrounds.empty() && backgrounds.size() != calibration.cameras.size()) {
    return InvalidArgument("got " + std::to_string(backgrounds.size()) + " background models for " +
                           std::to_string(calibration.cameras.size()) + " calibrated cameras");
  }
  for (std::size_t c = 0; c < backgrounds.size(); ++c) {
    const Intrinsics& in = calibration.cameras[c].intrinsics;
    if (backgrounds[c].width_px() != in.width_px || backgrounds[c].height_px() != in.height_px) {
      return InvalidArgument(CameraName(calibration.cameras[c].id) + ": its background is " +
                             std::to_string(backgrounds[c].width_px()) + "x" +
                             std::to_string(backgrounds[c].height_px()) +
                             " but its calibration is " + std::to_string(in.width_px) + "x" +
                             std::to_string(in.height_px) +
                             "; learn the background with this studio's cameras");
    }
  }
  ENSEMBLE_ASSIGN_OR_RETURN(VisualHull hull, VisualHull::Create(calibration.cameras, options.hull));
  FrameSetReconstructor r;
  r.calibration_ = std::move(calibration);
  r.backgrounds_ = std::move(backgrounds);
  r.options_ = options;
  r.colors_ = std::move(colors);
  r.hull_ = std::make_shared<const VisualHull>(std::move(hull));
  for (const Camera& camera : r.calibration_.cameras) r.camera_pointers_.push_back(&camera);
  return r;
}

Result<FrameSetResult> FrameSetReconstructor::Reconstruct(const std::vector<Frame>& frames) const {
  const Clock::time_point start = Clock::now();
  if (backgrounds_.empty()) {
    return FailedPrecondition(
        "this reconstructor has no background models: it only takes "
        "silhouettes (ReconstructSilhouettes)");
  }
  const std::size_t n = calibration_.cameras.size();
  std::vector<const Frame*> by_camera(n, nullptr);
  for (const Frame& frame : frames) {
    for (std::size_t c = 0; c < n; ++c) {
      if (calibration_.cameras[c].id == frame.meta.camera_id) by_camera[c] = &frame;
    }
  }
  for (std::size_t c = 0; c < n; ++c) {
    if (by_camera[c] == nullptr) {
      return InvalidArgument("the frame set has no frame of " +
                             CameraName(calibration_.cameras[c].id) +
                             ", which the calibration has; every calibrated camera is needed");
    }
  }
  std::vector<SilhouetteMask> silhouettes(n);
  std::vector<Image> rgb(options_.color_vertices ? n : 0);
  std::vector<Status> errors(n);
  ParallelFor(static_cast<int>(n), options_.hull.threads, [&](int c) {
    const Image& image = by_camera[c]->image;
    Result<SilhouetteMask> mask = backgrounds_[c].Extract(image);
    if (!mask.ok()) {
      errors[c] =
          InvalidArgument(CameraName(calibration_.cameras[c].id) + ": " + mask.status().message());
      return;
    }
    silhouettes[c] = std::move(*mask);
    if (options_.color_vertices) {
      Result<Image> color = ToRgb8(image);
      if (!color.ok()) {
        errors[c] = color.status();
        return;
      }
      rgb[c] = std::move(*color);
    }
  });
  for (const Status& s : errors) ENSEMBLE_RETURN_IF_ERROR(s);
  const double silhouettes_s = SecondsSince(start);
  std::vector<const Image*> rgb_pointers;
  for (const Image& image : rgb) rgb_pointers.push_back(&image);
  const TriggerIndex trigger = frames.empty() ? TriggerIndex() : frames.front().meta.trigger_index;
  ENSEMBLE_ASSIGN_OR_RETURN(FrameSetResult result,
                            ReconstructSilhouettes(std::move(silhouettes), rgb_pointers, trigger));
  result.silhouettes_s = silhouettes_s;
  result.total_s = SecondsSince(start);
  return result;
}

Result<FrameSetResult> FrameSetReconstructor::ReconstructSilhouettes(
    std::vector<SilhouetteMask> silhouettes, const std::vector<const Image*>& rgb8_images,
    TriggerIndex trigger_index) const {
  const Clock::time_point start = Clock::now();
  FrameSetResult result;
  result.trigger_index = trigger_index;
  result.silhouettes = std::move(silhouettes);
  bool any_foreground = false;
  for (const SilhouetteMask& m : result.silhouettes) {
    any_foreground = any_foreground || (!m.empty() && m.CountForeground() > 0);
  }
  if (!any_foreground) {
    return FailedPrecondition(
        "every silhouette is empty: nothing stands in front of the background. Check that the "
        "background clip is of this studio and that the actors are in view");
  }
  Clock::time_point t = Clock::now();
  std::vector<SilhouetteMask> grown;
  std::vector<const SilhouetteMask*> masks;
  if (options_.silhouette_margin_px > 0) {
    grown.resize(result.silhouettes.size());
    ParallelFor(static_cast<int>(grown.size()), options_.hull.threads, [&](int c) {
      if (!result.silhouettes[c].empty()) {
        grown[c] = result.silhouettes[c].Dilated(options_.silhouette_margin_px);
      }
    });
    for (const SilhouetteMask& m : grown) masks.push_back(&m);
  } else {
    for (const SilhouetteMask& m : result.silhouettes) masks.push_back(&m);
  }
  ENSEMBLE_ASSIGN_OR_RETURN(result.occupancy, hull_->Carve(masks, &result.hull));
  result.hull_s = SecondsSince(t);
  if (result.occupancy.occupied.empty()) {
    return FailedPrecondition(
        "the silhouettes share no voxel of the volume: the calibration does not match the take, "
        "or the volume (--volume) misses the actors");
  }
  t = Clock::now();
  ENSEMBLE_ASSIGN_OR_RETURN(result.mesh,
                            MeshFromOccupancy(result.occupancy, options_.mesh, &result.meshing));
  result.mesh_s = SecondsSince(t);
  if (options_.color_vertices && !rgb8_images.empty()) {
    t = Clock::now();
    ENSEMBLE_ASSIGN_OR_RETURN(
        result.coloring, ColorVertices(camera_pointers_, rgb8_images, colors_ ? &*colors_ : nullptr,
                                       options_.color, &result.mesh));
    result.color_s = SecondsSince(t);
  }
  result.total_s = SecondsSince(start);
  return result;
}

Result<std::vector<BackgroundModel>> LearnBackgrounds(const std::string& empty_take_dir,
                                                      const StudioCalibration& calibration,
                                                      const SilhouetteOptions& options,
                                                      int frames) {
  ENSEMBLE_ASSIGN_OR_RETURN(auto take, TakeReader::Open(empty_take_dir));
  const std::size_t n = calibration.cameras.size();
  std::vector<BackgroundModel> models(n);
  std::vector<Status> errors(n);
  ParallelFor(static_cast<int>(n), 0, [&](int c) {
    const CameraId id = calibration.cameras[c].id;
    std::vector<Image> images;
    for (std::int64_t f = 0;
         f < take->manifest().frame_count && static_cast<int>(images.size()) < frames; ++f) {
      if (!take->Has(id, FrameIndex(f))) continue;
      Result<Frame> frame = take->Read(id, FrameIndex(f));
      if (!frame.ok()) {
        errors[c] = frame.status();
        return;
      }
      images.push_back(std::move(frame->image));
    }
    if (images.empty()) {
      errors[c] = NotFound("the background take " + empty_take_dir + " has no frame of " +
                           CameraName(id) + "; record the empty studio with every camera");
      return;
    }
    Result<BackgroundModel> model = BackgroundModel::Learn(images, options);
    if (!model.ok()) {
      errors[c] = InvalidArgument(CameraName(id) + " (background take " + empty_take_dir +
                                  "): " + model.status().message());
      return;
    }
    models[c] = std::move(*model);
  });
  for (const Status& s : errors) ENSEMBLE_RETURN_IF_ERROR(s);
  return models;
}

JobFunction MakeReconstructionJobFunction(
    std::shared_ptr<const FrameSetReconstructor> reconstructor) {
  return [reconstructor](const FrameSetJob& job) -> Result<JobResult> {
    ENSEMBLE_ASSIGN_OR_RETURN(const FrameSetResult r, reconstructor->Reconstruct(job.frames));
    JobResult out;
    out.kind = "mesh/glb";
    ENSEMBLE_ASSIGN_OR_RETURN(out.bytes, EncodeGlb(r.mesh));
    out.stats = {{"trigger_index", job.meta.trigger_index.value()},
                 {"voxels", r.occupancy.occupied.size()},
                 {"triangles", r.mesh.faces.size()},
                 {"silhouettes_ms", 1e3 * r.silhouettes_s},
                 {"hull_ms", 1e3 * r.hull_s},
                 {"mesh_ms", 1e3 * r.mesh_s},
                 {"color_ms", 1e3 * r.color_s}};
    return out;
  };
}

Status TakeReconstructOptions::Validate() const {
  ENSEMBLE_RETURN_IF_ERROR(reconstruct.Validate());
  if (background_frames < 3) {
    return InvalidArgument("background_frames must be 3 or more (10 give a good noise estimate)");
  }
  if (frame_step < 1) return InvalidArgument("the frame step must be 1 or more");
  if (first_frame < 0) return InvalidArgument("the first frame must be 0 or more");
  if (last_frame >= 0 && last_frame < first_frame) {
    return InvalidArgument("the last frame comes before the first");
  }
  if (workers < 0) return InvalidArgument("workers must be 0 (one per core) or more");
  if (draco && !write_glb) return InvalidArgument("Draco compression needs the glTF output");
  return Status::Ok();
}

namespace {

// The calibration must name exactly the take's cameras, at the take's image sizes.
Status CheckCalibrationMatchesTake(const StudioCalibration& calibration,
                                   const TakeManifest& manifest, const std::string& take_dir) {
  for (const Camera& camera : calibration.cameras) {
    const TakeCamera* in_take = manifest.Find(camera.id);
    if (in_take == nullptr) {
      return InvalidArgument("the calibration has " + CameraName(camera.id) + " but the take " +
                             take_dir + " does not: use the calibration of this studio (--calib)");
    }
    if (in_take->width_px != camera.intrinsics.width_px ||
        in_take->height_px != camera.intrinsics.height_px) {
      return InvalidArgument(CameraName(camera.id) + " records " +
                             std::to_string(in_take->width_px) + "x" +
                             std::to_string(in_take->height_px) + " in " + take_dir +
                             " but is calibrated at " + std::to_string(camera.intrinsics.width_px) +
                             "x" + std::to_string(camera.intrinsics.height_px) +
                             ": the calibration does not match the take (--calib)");
    }
  }
  for (const TakeCamera& camera : manifest.cameras) {
    if (calibration.Find(camera.id) == nullptr) {
      return InvalidArgument("the take records " + CameraName(camera.id) +
                             " but the calibration does not have it: use the calibration of "
                             "this studio (--calib)");
    }
  }
  return Status::Ok();
}

nlohmann::json FrameJson(std::int64_t frame, const FrameSetResult& r) {
  return {{"frame", frame},
          {"voxels", r.occupancy.occupied.size()},
          {"vertices", r.mesh.vertices_in_world.size()},
          {"triangles", r.mesh.faces.size()},
          {"unseen_vertices", r.coloring.unseen_vertices},
          {"silhouettes_ms", 1e3 * r.silhouettes_s},
          {"hull_ms", 1e3 * r.hull_s},
          {"mesh_ms", 1e3 * r.mesh_s},
          {"color_ms", 1e3 * r.color_s},
          {"total_ms", 1e3 * r.total_s}};
}

Status WriteResultFiles(const FrameSetResult& r, std::int64_t frame, const fs::path& out,
                        const StudioCalibration& calibration,
                        const TakeReconstructOptions& options) {
  const std::string stem = FrameStem(frame);
  if (options.write_ply) {
    ENSEMBLE_RETURN_IF_ERROR(WritePly(r.mesh, (out / "meshes" / (stem + ".ply")).string()));
  }
  if (options.write_glb) {
    GltfOptions gltf;
    gltf.draco = options.draco;
    ENSEMBLE_RETURN_IF_ERROR(WriteGltf(r.mesh, (out / "meshes" / (stem + ".glb")).string(), gltf));
  }
  if (options.write_occupancy) {
    ENSEMBLE_RETURN_IF_ERROR(
        WriteOccupancy(r.occupancy, (out / "occupancy" / (stem + ".occ")).string()));
  }
  if (options.write_silhouettes) {
    for (std::size_t c = 0; c < r.silhouettes.size(); ++c) {
      const fs::path dir = out / "silhouettes" / CameraName(calibration.cameras[c].id);
      std::error_code ec;
      fs::create_directories(dir, ec);
      if (!cv::imwrite((dir / (stem + ".png")).string(), r.silhouettes[c].ToMat())) {
        return IoError("cannot write " + (dir / (stem + ".png")).string());
      }
    }
  }
  return Status::Ok();
}

}  // namespace

Result<TakeReconstructSummary> ReconstructTake(
    const std::string& take_dir, const std::string& out_dir, const TakeReconstructOptions& options,
    const std::function<void(std::int64_t, std::int64_t)>& progress) {
  const Clock::time_point start = Clock::now();
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  ENSEMBLE_ASSIGN_OR_RETURN(auto take, TakeReader::Open(take_dir));
  const TakeManifest& manifest = take->manifest();

  StudioCalibration calibration;
  if (!options.calibration_path.empty()) {
    ENSEMBLE_ASSIGN_OR_RETURN(calibration, ReadCalibration(options.calibration_path));
  } else {
    Result<StudioCalibration> stored = take->ReadCalibration();
    if (!stored.ok()) {
      return FailedPrecondition("the take " + take_dir +
                                " has no calibration.yaml: give one with --calib (" +
                                stored.status().message() + ")");
    }
    calibration = std::move(*stored);
  }
  ENSEMBLE_RETURN_IF_ERROR(CheckCalibrationMatchesTake(calibration, manifest, take_dir));

  std::string background = options.background_take;
  if (background.empty() && manifest.extra.contains("background_take")) {
    background = (fs::path(take_dir) / manifest.extra["background_take"].get<std::string>())
                     .lexically_normal()
                     .string();
  }
  if (background.empty()) {
    return FailedPrecondition(
        "no background for " + take_dir +
        ": record a few seconds of the empty studio (the simulator: `ensemble sim render "
        "--scenario empty`) and pass it with --background");
  }
  const ReconstructOptions& ro = options.reconstruct;
  ENSEMBLE_ASSIGN_OR_RETURN(
      std::vector<BackgroundModel> backgrounds,
      LearnBackgrounds(background, calibration, ro.silhouettes, options.background_frames));

  std::optional<calib::StudioColorCorrection> colors;
  if (!options.color_path.empty()) {
    ENSEMBLE_ASSIGN_OR_RETURN(colors, calib::ReadColorCorrection(options.color_path));
  }

  const fs::path out = out_dir.empty() ? fs::path(take_dir) / "results" : fs::path(out_dir);
  std::error_code ec;
  for (const char* sub : {"meshes", "occupancy"}) {
    fs::create_directories(out / sub, ec);
    if (ec) return IoError("cannot create " + (out / sub).string() + ": " + ec.message());
  }
  for (std::size_t c = 0; options.write_backgrounds && c < backgrounds.size(); ++c) {
    fs::create_directories(out / "background", ec);
    ENSEMBLE_RETURN_IF_ERROR(backgrounds[c].Write(
        (out / "background" / (CameraName(calibration.cameras[c].id) + ".bgm")).string()));
  }

  // Frame sets run `workers` at a time, each with the rest of the cores for its own stages.
  const int cores = ThreadsOrCores(0);
  const int workers = options.workers > 0 ? options.workers : cores;
  ReconstructOptions per_frame = ro;
  per_frame.hull.threads = std::max(1, cores / workers);
  per_frame.mesh.threads = per_frame.hull.threads;
  per_frame.color.threads = per_frame.hull.threads;
  ENSEMBLE_ASSIGN_OR_RETURN(FrameSetReconstructor reconstructor,
                            FrameSetReconstructor::Create(calibration, std::move(backgrounds),
                                                          per_frame, std::move(colors)));

  const std::int64_t last = options.last_frame >= 0
                                ? std::min(options.last_frame, manifest.frame_count - 1)
                                : manifest.frame_count - 1;
  std::vector<std::int64_t> frames;
  for (std::int64_t f = options.first_frame; f <= last; f += options.frame_step)
    frames.push_back(f);
  if (frames.empty()) {
    return InvalidArgument("no frame of " + take_dir +
                           " lies in the range asked for (the take has " +
                           std::to_string(manifest.frame_count) + " frames)");
  }

  std::mutex mutex;
  TakeReconstructSummary summary;
  summary.out_dir = out.string();
  std::vector<nlohmann::json> per_frame_json(frames.size());
  std::vector<double> frame_s, hull_mesh_s;
  std::atomic<std::int64_t> done{0};
  ParallelFor(static_cast<int>(frames.size()), workers, [&](int index) {
    const std::int64_t f = frames[index];
    auto fail = [&](const std::string& why) {
      std::lock_guard lock(mutex);
      summary.failures.push_back("frame " + std::to_string(f) + ": " + why);
    };
    std::vector<Frame> set;
    for (const Camera& camera : calibration.cameras) {
      if (!take->Has(camera.id, FrameIndex(f))) {
        fail(CameraName(camera.id) + " has no frame here (the take lists it as missing)");
        return;
      }
      Result<Frame> frame = take->Read(camera.id, FrameIndex(f));
      if (!frame.ok()) {
        fail(frame.status().message());
        return;
      }
      set.push_back(std::move(*frame));
    }
    Result<FrameSetResult> result = reconstructor.Reconstruct(set);
    if (!result.ok()) {
      fail(result.status().message());
    } else if (Status s = WriteResultFiles(*result, f, out, calibration, options); !s.ok()) {
      fail(s.message());
    } else {
      std::lock_guard lock(mutex);
      per_frame_json[index] = FrameJson(f, *result);
      frame_s.push_back(result->total_s);
      hull_mesh_s.push_back(result->hull_s + result->mesh_s);
      ++summary.frames_done;
    }
    const std::int64_t n_done = ++done;
    if (progress) progress(n_done, static_cast<std::int64_t>(frames.size()));
  });
  std::sort(summary.failures.begin(), summary.failures.end());
  summary.seconds = SecondsSince(start);
  summary.median_frame_s = Median(frame_s);
  summary.median_hull_mesh_s = Median(hull_mesh_s);

  nlohmann::json report = {
      {"take", take_dir},
      {"background_take", background},
      {"calibration", options.calibration_path.empty() ? take_dir + "/calibration.yaml"
                                                       : options.calibration_path},
      {"color_correction", options.color_path},
      {"silhouette_method", SilhouetteMethodName(ro.silhouettes.method)},
      {"voxel_m", ro.hull.grid.voxel_m},
      {"volume_min",
       {ro.hull.grid.origin_in_world.x(), ro.hull.grid.origin_in_world.y(),
        ro.hull.grid.origin_in_world.z()}},
      {"volume_dims", ro.hull.grid.dims},
      {"frames_done", summary.frames_done},
      {"failures", summary.failures},
      {"seconds", summary.seconds},
      {"median_frame_ms", 1e3 * summary.median_frame_s},
      {"median_hull_mesh_ms", 1e3 * summary.median_hull_mesh_s},
      {"frames", nlohmann::json::array()}};
  for (nlohmann::json& j : per_frame_json) {
    if (!j.is_null()) report["frames"].push_back(std::move(j));
  }
  std::ofstream file(out / "reconstruction.json");
  file << report.dump(2) << "\n";
  if (!file) return IoError("cannot write " + (out / "reconstruction.json").string());
  return summary;
}

}  // namespace ensemble::reconstruct
