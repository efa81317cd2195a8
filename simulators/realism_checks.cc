#include "simulators/realism_checks.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numbers>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

#include "calib/detection.h"
#include "simulators/studio_sim.h"

namespace ensemble::sim {

namespace {

struct Studio {
  StudioCalibration calibration;
  std::unique_ptr<Renderer> renderer;
};

Result<Studio> MakeStudio(int camera_count) {
  RingRigOptions rig;
  rig.camera_count = camera_count;
  Studio studio;
  ENSEMBLE_ASSIGN_OR_RETURN(studio.calibration, MakeRingRig(rig));
  ENSEMBLE_ASSIGN_OR_RETURN(auto textures, LoadTextures());
  studio.renderer = std::make_unique<Renderer>(studio.calibration, std::vector<ColorResponse>(),
                                               LookOptions(), textures);
  return studio;
}

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180.0 /
         std::numbers::pi;
}

// A square region around a projected sphere, with even corners (Bayer phase).
Renderer::PixelRect RegionAround(const Camera& cam, const Eigen::Vector3d& centre,
                                 double radius_m) {
  const Eigen::Vector2d px = cam.PixelFromWorld(centre).value_or(Eigen::Vector2d(-1e6, -1e6));
  const double depth = std::max(0.1, (cam.cam_from_world * centre).z());
  const int r = static_cast<int>(std::ceil(cam.intrinsics.fx * radius_m / depth));
  auto even = [](int v) { return v & ~1; };
  return {even(static_cast<int>(px.x()) - r), even(static_cast<int>(px.y()) - r),
          even(static_cast<int>(px.x()) + r + 2), even(static_cast<int>(px.y()) + r + 2)};
}

cv::Rect Clip(const Renderer::PixelRect& r, int w, int h) {
  const int x0 = std::clamp(r.x0, 0, w), y0 = std::clamp(r.y0, 0, h);
  return cv::Rect(x0, y0, std::clamp(r.x1, 0, w) - x0, std::clamp(r.y1, 0, h) - y0);
}

cv::Mat GrayOfRegion(const Image& bayer, const cv::Rect& rect) {
  cv::Mat rgb;
  // The region starts on even coordinates, so its Bayer phase is the image's.
  const Image region = [&] {
    Image out(rect.width, rect.height, bayer.format());
    bayer.AsMat()(rect).copyTo(out.AsMat());
    return out;
  }();
  const Image color = ToRgb8(region).value();
  cv::Mat gray;
  cv::cvtColor(color.AsMat(), gray, cv::COLOR_RGB2GRAY);
  return gray;
}

}  // namespace

Result<FaceDetectionResult> EvaluateFaceDetection(const std::string& scenario_name, int frame_step,
                                                  double max_angle_deg, int upsample,
                                                  const std::string& dump_dir) {
  const Scenario* scenario = FindScenario(scenario_name);
  if (scenario == nullptr || scenario->kind != SceneKind::kInteraction) {
    return InvalidArgument("'" + scenario_name + "' is not an interaction scenario");
  }
  const std::string cascade_path =
      "/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml";
  cv::CascadeClassifier cascade;
  if (!cascade.load(cascade_path)) {
    return NotFound("cannot load '" + cascade_path + "' (Debian package opencv-data)");
  }
  ENSEMBLE_ASSIGN_OR_RETURN(Studio studio, MakeStudio(16));
  TakePlan plan;
  plan.actors = {0, 1};
  plan.frame_count = scenario->frame_count;
  FaceDetectionResult result;
  Image image;
  std::vector<std::uint8_t> labels;
  for (int f = 0; f < plan.frame_count; f += frame_step) {
    const SceneFrame scene = SampleScene(*scenario, plan, f);
    for (std::size_t a = 0; a < scene.actors.size(); ++a) {
      const PosedActor& actor = scene.actors[a];
      for (int c = 0; c < studio.renderer->camera_count(); ++c) {
        const Camera& cam = studio.calibration.cameras[c];
        if (AngleDeg(actor.head_forward_in_world,
                     cam.CentreInWorld() - actor.head_centre_in_world) > max_angle_deg)
          continue;
        const Renderer::PixelRect region = RegionAround(cam, actor.head_centre_in_world, 0.2);
        studio.renderer->Render(c, scene.primitives, f, PixelFormat::kBayerGR8, &image, &labels,
                                &region);
        // Count the view only when the face is in the image and not hidden (by the other actor,
        // a hand or a sword): 80 of 81 points spread over the face must show the actor's head.
        const Eigen::Vector3d eyes =
            0.5 * (actor.eye_centre_in_world[0] + actor.eye_centre_in_world[1]);
        const auto eyes_px = cam.PixelFromWorld(eyes);
        if (!eyes_px || !cam.intrinsics.Contains(*eyes_px)) continue;
        const int ex = static_cast<int>(std::lround(eyes_px->x())),
                  ey = static_cast<int>(std::lround(eyes_px->y()));
        const Eigen::Vector3d up = actor.head_forward_in_world.cross(actor.head_left_in_world);
        int visible = 0;
        for (int iy = 0; iy < 9; ++iy) {
          for (int iz = 0; iz < 9; ++iz) {
            const double y = -0.045 + 0.09 * iy / 8, z = -0.07 + 0.12 * iz / 8;
            const double x =
                0.10 * std::sqrt(std::max(0.0, 1 - std::pow(y / 0.08, 2) - std::pow(z / 0.115, 2)));
            const Eigen::Vector3d p = actor.head_centre_in_world + x * actor.head_forward_in_world +
                                      y * actor.head_left_in_world + z * up;
            const auto px = cam.PixelFromWorld(p);
            if (!px || !cam.intrinsics.Contains(*px)) continue;
            const std::uint8_t label =
                labels[static_cast<std::size_t>(std::lround(px->y())) * image.width_px() +
                       static_cast<std::size_t>(std::lround(px->x()))];
            const int part = label % 32;
            visible += label / 32 == static_cast<int>(a) &&
                       (part == static_cast<int>(BodyPart::kHead) ||
                        part == static_cast<int>(BodyPart::kLeftEye) ||
                        part == static_cast<int>(BodyPart::kRightEye));
          }
        }
        if (visible < 80) continue;
        const cv::Rect rect = Clip(region, image.width_px(), image.height_px());
        if (rect.width < 24 || rect.height < 24) continue;
        ++result.views;
        const cv::Mat gray = GrayOfRegion(image, rect);
        std::vector<cv::Rect> faces;
        cv::Mat searched = gray;
        if (upsample > 1)
          cv::resize(gray, searched, cv::Size(), upsample, upsample, cv::INTER_LINEAR);
        cascade.detectMultiScale(searched, faces, 1.1, 3, 0, cv::Size(20, 20));
        for (cv::Rect& r : faces) {
          r = cv::Rect(r.x / upsample, r.y / upsample, r.width / upsample, r.height / upsample);
        }
        const cv::Point eyes_in_region(ex - rect.x, ey - rect.y);
        const bool found = std::any_of(faces.begin(), faces.end(), [&](const cv::Rect& r) {
          return r.contains(eyes_in_region);
        });
        result.detected += found;
        if (!dump_dir.empty()) {
          std::filesystem::create_directories(dump_dir);
          cv::Mat shown;
          cv::cvtColor(gray, shown, cv::COLOR_GRAY2BGR);
          for (const auto& r : faces)
            cv::rectangle(shown, r, found ? cv::Scalar(0, 255, 0) : cv::Scalar(0, 0, 255));
          cv::imwrite(dump_dir + "/f" + std::to_string(f) + "_a" + std::to_string(a) + "_c" +
                          std::to_string(c) + (found ? "_hit" : "_miss") + ".png",
                      shown);
        }
      }
    }
  }
  return result;
}

Result<CharucoDetectionResult> EvaluateCharucoDetection(int frame_step, double max_angle_deg,
                                                        int camera_count, bool refine) {
  const Scenario* scenario = FindScenario("charuco");
  ENSEMBLE_ASSIGN_OR_RETURN(Studio studio, MakeStudio(camera_count));
  const CharucoSpec spec;
  const auto dictionary = cv::aruco::getPredefinedDictionary(spec.dictionary);
  const auto board = cv::aruco::CharucoBoard::create(spec.squares_x, spec.squares_y,
                                                     static_cast<float>(spec.square_m),
                                                     static_cast<float>(spec.marker_m), dictionary);
  const std::vector<Eigen::Vector3d> corners_in_board = CharucoCornersInBoard(spec);
  const calib::BoardSpec board_spec = SimCharucoBoard();
  auto params = cv::aruco::DetectorParameters::create();
  params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_SUBPIX;
  TakePlan plan;
  plan.frame_count = scenario->frame_count;
  CharucoDetectionResult result;
  std::vector<double> errors;
  Image image;
  for (int f = 0; f < plan.frame_count; f += frame_step) {
    const SceneFrame scene = SampleScene(*scenario, plan, f);
    const Rigid3d& world_from_board = scene.board->world_from_board;
    const Eigen::Vector3d normal =
        world_from_board.rotation * -Eigen::Vector3d::UnitZ();  // towards viewers
    const Eigen::Vector3d centre =
        world_from_board * Eigen::Vector3d(spec.width_m() / 2, spec.height_m() / 2, 0);
    for (int c = 0; c < studio.renderer->camera_count(); ++c) {
      const Camera& cam = studio.calibration.cameras[c];
      if (AngleDeg(normal, cam.CentreInWorld() - centre) > max_angle_deg) continue;
      // Only views that show the whole board.
      std::vector<Eigen::Vector2d> truth(corners_in_board.size());
      bool inside = true;
      for (std::size_t k = 0; k < corners_in_board.size() && inside; ++k) {
        const auto px = cam.PixelFromWorld(world_from_board * corners_in_board[k]);
        inside = px && cam.intrinsics.Contains(*px) && px->x() > 10 && px->y() > 10 &&
                 px->x() < cam.intrinsics.width_px - 10 && px->y() < cam.intrinsics.height_px - 10;
        if (inside) truth[k] = *px;
      }
      if (!inside) continue;
      const Renderer::PixelRect region = RegionAround(cam, centre, 0.55);
      studio.renderer->Render(c, scene.primitives, f, PixelFormat::kBayerGR8, &image, nullptr,
                              &region);
      const cv::Rect rect = Clip(region, image.width_px(), image.height_px());
      const cv::Mat gray = GrayOfRegion(image, rect);
      ++result.views;
      result.corners_expected += static_cast<int>(truth.size());
      std::vector<cv::Point2f> charuco_corners;
      std::vector<int> charuco_ids;
      if (refine) {
        // The calibration's own detector: OpenCV's, with every corner re-refined.
        ENSEMBLE_ASSIGN_OR_RETURN(const calib::BoardDetection d,
                                  calib::DetectBoard(gray, board_spec));
        charuco_ids = d.ids;
        for (const auto& p : d.pixels)
          charuco_corners.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()));
      } else {
        std::vector<int> marker_ids;
        std::vector<std::vector<cv::Point2f>> marker_corners;
        cv::aruco::detectMarkers(gray, dictionary, marker_corners, marker_ids, params);
        if (marker_ids.empty()) continue;
        cv::aruco::interpolateCornersCharuco(marker_corners, marker_ids, gray, board,
                                             charuco_corners, charuco_ids);
      }
      if (charuco_corners.empty()) continue;
      for (std::size_t k = 0; k < charuco_ids.size(); ++k) {
        const int id = charuco_ids[k];
        if (id < 0 || id >= static_cast<int>(truth.size())) continue;
        const Eigen::Vector2d detected(charuco_corners[k].x + rect.x,
                                       charuco_corners[k].y + rect.y);
        const double error = (detected - truth[id]).norm();
        if (error > 3.0) {
          ++result.wrong_ids;
          continue;
        }
        ++result.corners_found;
        errors.push_back(error);
        result.mean_offset_px += detected - truth[id];
      }
    }
  }
  if (!errors.empty()) {
    result.mean_offset_px /= static_cast<double>(errors.size());
    std::sort(errors.begin(), errors.end());
    result.median_error_px = errors[errors.size() / 2];
    result.p90_error_px = errors[errors.size() * 9 / 10];
  }
  return result;
}

calib::BoardSpec SimCharucoBoard() {
  const CharucoSpec spec;
  calib::BoardSpec b;
  b.type = calib::BoardType::kCharuco;
  b.rows = spec.squares_y;
  b.cols = spec.squares_x;
  b.square_m = spec.square_m;
  b.marker_m = spec.marker_m;
  b.dictionary = "DICT_4X4_50";  // spec.dictionary
  b.thickness_m = kBoardThicknessM;
  return b;
}

Result<RenderedBoardViews> ObserveRenderedCharuco(const StudioCalibration& rig, std::uint32_t seed,
                                                  int frame_step) {
  if (frame_step < 1) return InvalidArgument("frame_step must be at least 1");
  const Scenario& scenario = *FindScenario("charuco");
  TakePlan plan;
  plan.frame_count = scenario.frame_count;
  LookOptions look;
  look.seed = seed;
  ENSEMBLE_ASSIGN_OR_RETURN(auto textures, LoadTextures());
  const Renderer renderer(
      rig, DrawColorResponses(static_cast<int>(rig.cameras.size()), seed, false), look, textures);
  const CharucoSpec spec;
  const calib::BoardSpec board = SimCharucoBoard();
  RenderedBoardViews out;
  for (const Camera& cam : rig.cameras) {
    calib::CameraObservations obs;
    obs.id = cam.id;
    obs.name = ToString(cam.id);
    obs.width_px = cam.intrinsics.width_px;
    obs.height_px = cam.intrinsics.height_px;
    out.observations.push_back(std::move(obs));
  }
  std::vector<Status> failures(rig.cameras.size());
  for (int f = 0; f < plan.frame_count; f += frame_step) {
    if (scenario.floor_first_frame >= 0 && f >= scenario.floor_first_frame)
      out.floor_views.push_back(std::to_string(f));
    const SceneFrame scene = SampleScene(scenario, plan, f);
    const Rigid3d& world_from_board = scene.board->world_from_board;
    ParallelFor(static_cast<int>(rig.cameras.size()), 0, [&](int c) {
      const Camera& cam = rig.cameras[c];
      const Eigen::Vector3d towards_viewer = world_from_board.rotation * -Eigen::Vector3d::UnitZ();
      const Eigen::Vector3d centre =
          world_from_board * Eigen::Vector3d(spec.width_m() / 2, spec.height_m() / 2, 0);
      if (towards_viewer.dot(cam.CentreInWorld() - centre) <= 0) return;
      double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
      for (double u : {0.0, spec.width_m()}) {
        for (double v : {0.0, spec.height_m()}) {
          const auto px = cam.PixelFromWorld(world_from_board * Eigen::Vector3d(u, v, 0));
          if (!px) return;
          x0 = std::min(x0, px->x()), x1 = std::max(x1, px->x());
          y0 = std::min(y0, px->y()), y1 = std::max(y1, px->y());
        }
      }
      auto even = [](double v, int hi) { return std::clamp(static_cast<int>(v) & ~1, 0, hi); };
      const int w = cam.intrinsics.width_px, h = cam.intrinsics.height_px;
      const Renderer::PixelRect region{even(x0 - 16, w), even(y0 - 16, h), even(x1 + 18, w),
                                       even(y1 + 18, h)};
      if (region.x1 - region.x0 < 32 || region.y1 - region.y0 < 32) return;
      Image image;
      renderer.Render(c, scene.primitives, f, PixelFormat::kBayerGR8, &image, nullptr, &region);
      const cv::Mat gray = GrayOfRegion(image, Clip(region, w, h));
      auto d = calib::DetectBoard(gray, board);
      if (!d.ok()) {
        failures[c] = d.status();
        return;
      }
      if (d->empty()) return;
      for (auto& p : d->pixels) p += Eigen::Vector2d(region.x0, region.y0);
      out.observations[c].views[std::to_string(f)] = *std::move(d);
    });
  }
  for (const Status& s : failures) ENSEMBLE_RETURN_IF_ERROR(s);
  return out;
}

Result<HullCheckResult> CheckHullContainsOccupancy(const std::string& scenario_name, int frame,
                                                   double voxel_m, int camera_count) {
  const Scenario* scenario = FindScenario(scenario_name);
  if (scenario == nullptr || scenario->kind != SceneKind::kInteraction) {
    return InvalidArgument("'" + scenario_name + "' is not an interaction scenario");
  }
  ENSEMBLE_ASSIGN_OR_RETURN(Studio studio, MakeStudio(camera_count));
  TakePlan plan;
  plan.actors = {0, 1};
  plan.frame_count = scenario->frame_count;
  const SceneFrame scene = SampleScene(*scenario, plan, frame);
  const VoxelGridSpec grid = StudioGrid(voxel_m);
  std::vector<OccupancyGrid> truth;
  for (std::uint8_t owner : {0, 1})
    truth.push_back(ComputeOccupancy(scene.primitives, owner, grid));
  HullCheckResult result;
  std::vector<bool> carved[2], carved_margin[2];
  for (int a = 0; a < 2; ++a) {
    result.true_voxels += static_cast<long long>(truth[a].occupied.size());
    carved[a].assign(truth[a].occupied.size(), false);
    carved_margin[a].assign(truth[a].occupied.size(), false);
  }
  Image image;
  std::vector<std::uint8_t> labels;
  for (int c = 0; c < studio.renderer->camera_count(); ++c) {
    studio.renderer->Render(c, scene.primitives, frame, PixelFormat::kMono8, &image, &labels);
    const Camera& cam = studio.calibration.cameras[c];
    const int w = image.width_px(), h = image.height_px();
    auto foreground = [&](int x, int y) {
      return x >= 0 && y >= 0 && x < w && y < h && labels[y * w + x] != 0;
    };
    for (int a = 0; a < 2; ++a) {
      for (std::size_t v = 0; v < truth[a].occupied.size(); ++v) {
        const auto ijk = grid.Unlinear(truth[a].occupied[v]);
        const auto px = cam.PixelFromWorld(grid.Centre(ijk[0], ijk[1], ijk[2]));
        if (!px || !cam.intrinsics.Contains(*px)) continue;  // outside the view: no evidence
        const int x = static_cast<int>(std::lround(px->x())),
                  y = static_cast<int>(std::lround(px->y()));
        if (!foreground(x, y)) {
          carved[a][v] = true;
          bool near = false;
          for (int dy = -1; dy <= 1 && !near; ++dy)
            for (int dx = -1; dx <= 1 && !near; ++dx) near = foreground(x + dx, y + dy);
          if (!near) carved_margin[a][v] = true;
        }
      }
    }
  }
  for (int a = 0; a < 2; ++a) {
    result.carved_true_voxels += std::count(carved[a].begin(), carved[a].end(), true);
    result.carved_with_one_pixel_margin +=
        std::count(carved_margin[a].begin(), carved_margin[a].end(), true);
  }
  return result;
}

}  // namespace ensemble::sim
