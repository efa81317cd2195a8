#include "reconstruct/texture.h"

#include <cmath>
#include <cstdio>
#include <optional>

#include <gtest/gtest.h>
#include <Eigen/LU>

#include "reconstruct/mesh.h"
#include "simulators/renderer.h"
#include "simulators/studio_rig.h"

namespace ensemble::reconstruct {
namespace {

// Two spheres in front of a grey backdrop: a big one whose colour varies smoothly over its
// surface (little red in it) and a small red one that hides part of it from some cameras.
struct Sphere {
  Eigen::Vector3d centre;
  double radius;
};
const Sphere kBig{{0.0, 0.0, 1.0}, 0.3};
const Sphere kOccluder{{0.48, 0.05, 1.05}, 0.1};  // 8 cm clear of the big one
const std::array<double, 3> kRed = {230, 30, 30};
const std::array<double, 3> kBackdrop = {128, 128, 128};

// The big sphere's colour at the point of its surface with outward normal n.
std::array<double, 3> BigColor(const Eigen::Vector3d& n) {
  return {50 + 25 * n.x(), 130 + 70 * n.y(), 130 + 70 * n.z()};
}

std::optional<double> Hit(const Sphere& s, const Ray3d& ray) {
  const Eigen::Vector3d oc = ray.origin_in_world - s.centre;
  const double b = oc.dot(ray.direction_in_world);
  const double c = oc.squaredNorm() - s.radius * s.radius;
  const double disc = b * b - c;
  if (disc < 0) return std::nullopt;
  const double t = -b - std::sqrt(disc);
  if (t <= 0) return std::nullopt;
  return t;
}

// The true colour seen along `ray` (ray cast through the exact lens model).
std::array<double, 3> TrueColor(const Ray3d& ray) {
  const std::optional<double> big = Hit(kBig, ray), small = Hit(kOccluder, ray);
  if (small && (!big || *small < *big)) return kRed;
  if (big) return BigColor((ray.At(*big) - kBig.centre).normalized());
  return kBackdrop;
}

// A camera's response that calib's colour model undoes: linear = (dn / 255)^source_gamma,
// reference linear = linear · ccm, reference dn = 255 · linear^(1 / 2.2).
calib::CameraColorCorrection SkewedResponse(CameraId camera, int k) {
  calib::CameraColorCorrection c;
  c.camera = camera;
  c.source_gamma = 1.9 + 0.05 * (k % 7);
  c.reference_gamma = 2.2;
  c.ccm = (cv::Mat_<double>(3, 3) << 0.92 + 0.02 * (k % 5), 0.04, 0.0,  //
           0.03, 1.08 - 0.02 * (k % 4), 0.02,                           //
           0.0, 0.05, 0.88 + 0.03 * (k % 3));
  return c;
}

// The DN a camera with correction `c` records for a reference DN (the correction's inverse;
// `inverse_ccm` is c.ccm's inverse).
std::array<double, 3> Skew(const calib::CameraColorCorrection& c,
                           const Eigen::Matrix3d& inverse_ccm, const std::array<double, 3>& rgb) {
  Eigen::RowVector3d reference;
  for (int ch = 0; ch < 3; ++ch) reference[ch] = std::pow(rgb[ch] / 255.0, 2.2);
  const Eigen::RowVector3d linear = reference * inverse_ccm;
  std::array<double, 3> out;
  for (int ch = 0; ch < 3; ++ch) {
    out[ch] = 255.0 * std::pow(std::clamp(linear[ch], 0.0, 1.0), 1.0 / c.source_gamma);
  }
  return out;
}

struct Studio {
  StudioCalibration rig;
  std::vector<Image> images;         // true colours
  std::vector<Image> skewed_images;  // through each camera's skewed response
  calib::StudioColorCorrection corrections;
  OccupancyGrid occupancy;
  TriangleMesh mesh;
};

const Studio& TheStudio() {
  static const Studio* studio = [] {
    auto* s = new Studio;
    sim::RingRigOptions rig;
    rig.width_px = 960;
    rig.height_px = 720;
    s->rig = sim::MakeRingRig(rig).value();
    const int n = static_cast<int>(s->rig.cameras.size());
    s->corrections.reference = s->rig.cameras[0].id;
    for (int k = 0; k < n; ++k) {
      s->corrections.cameras.push_back(
          k == 0 ? calib::CameraColorCorrection::Identity(s->rig.cameras[0].id)
                 : SkewedResponse(s->rig.cameras[k].id, k));
      if (k == 0) s->corrections.cameras[0].source_gamma = 2.2;
      if (k == 0) s->corrections.cameras[0].reference_gamma = 2.2;
    }
    s->images.resize(n);
    s->skewed_images.resize(n);
    sim::ParallelFor(n, 0, [&](int k) {
      const Camera& camera = s->rig.cameras[k];
      Image image(camera.intrinsics.width_px, camera.intrinsics.height_px, PixelFormat::kRGB8);
      Image skewed(camera.intrinsics.width_px, camera.intrinsics.height_px, PixelFormat::kRGB8);
      const calib::CameraColorCorrection& correction = s->corrections.cameras[k];
      Eigen::Matrix3d ccm;
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) ccm(r, c) = correction.ccm.at<double>(r, c);
      }
      const Eigen::Matrix3d inverse_ccm = ccm.inverse();
      // Rays through the exact lens model on a grid every 8 pixels, interpolated between (the
      // lens is smooth: a ten-thousandth of a pixel off), and the flat colours skewed once.
      constexpr int kStep = 8;
      const int gw = image.width_px() / kStep + 2, gh = image.height_px() / kStep + 2;
      std::vector<Eigen::Vector3d> grid_rays(static_cast<std::size_t>(gw) * gh);
      for (int gy = 0; gy < gh; ++gy) {
        for (int gx = 0; gx < gw; ++gx) {
          grid_rays[gy * gw + gx] =
              camera.WorldRayFromPixel(Eigen::Vector2d(gx * kStep, gy * kStep))
                  .value()
                  .direction_in_world;
        }
      }
      const Eigen::Vector3d origin = camera.CentreInWorld();
      const std::array<double, 3> skewed_backdrop = Skew(correction, inverse_ccm, kBackdrop);
      const std::array<double, 3> skewed_red = Skew(correction, inverse_ccm, kRed);
      for (int y = 0; y < image.height_px(); ++y) {
        for (int x = 0; x < image.width_px(); ++x) {
          const int gx = x / kStep, gy = y / kStep;
          const double fx = double(x % kStep) / kStep, fy = double(y % kStep) / kStep;
          const Eigen::Vector3d direction =
              ((1 - fy) * ((1 - fx) * grid_rays[gy * gw + gx] + fx * grid_rays[gy * gw + gx + 1]) +
               fy * ((1 - fx) * grid_rays[(gy + 1) * gw + gx] +
                     fx * grid_rays[(gy + 1) * gw + gx + 1]))
                  .normalized();
          const std::array<double, 3> rgb = TrueColor(Ray3d{origin, direction});
          const std::array<double, 3> cam = rgb == kBackdrop ? skewed_backdrop
                                            : rgb == kRed    ? skewed_red
                                                             : Skew(correction, inverse_ccm, rgb);
          for (int ch = 0; ch < 3; ++ch) {
            image.row(y)[3 * x + ch] = static_cast<std::uint8_t>(std::lround(rgb[ch]));
            skewed.row(y)[3 * x + ch] = static_cast<std::uint8_t>(std::lround(cam[ch]));
          }
        }
      }
      s->images[k] = std::move(image);
      s->skewed_images[k] = std::move(skewed);
    });
    const VoxelGridSpec grid = VoxelGridSpec::Covering(Eigen::Vector3d(-0.4, -0.4, 0.6),
                                                       Eigen::Vector3d(0.7, 0.4, 1.4), 0.01);
    s->occupancy.grid = grid;
    for (int k = 0; k < grid.dims[2]; ++k) {
      for (int j = 0; j < grid.dims[1]; ++j) {
        for (int i = 0; i < grid.dims[0]; ++i) {
          const Eigen::Vector3d p = grid.Centre(i, j, k);
          if ((p - kBig.centre).norm() < kBig.radius ||
              (p - kOccluder.centre).norm() < kOccluder.radius) {
            s->occupancy.occupied.push_back(grid.Linear(i, j, k));
          }
        }
      }
    }
    s->mesh = MeshFromOccupancy(s->occupancy, MeshOptions()).value();
    return s;
  }();
  return *studio;
}

std::vector<const Camera*> Cameras(const Studio& s) {
  std::vector<const Camera*> out;
  for (const Camera& c : s.rig.cameras) out.push_back(&c);
  return out;
}

std::vector<const Image*> Pointers(const std::vector<Image>& images) {
  std::vector<const Image*> out;
  for (const Image& i : images) out.push_back(&i);
  return out;
}

struct ColorErrors {
  double mean_abs = 0;          // over the big sphere's seen vertices and channels
  double p99_max = 0;           // 99th percentile of the largest channel error per vertex
  std::int64_t red_on_big = 0;  // big-sphere vertices coloured like the occluder
  std::int64_t seen_big = 0;
  std::int64_t occluder_wrong = 0;      // occluder vertices not red
  double silhouette_only_mean_abs = 0;  // big-sphere vertices seen only along silhouettes
};

// Errors over the vertices seen clearly (VertexSight::kClear).
ColorErrors Compare(const TriangleMesh& mesh, const VertexColorStats& stats) {
  ColorErrors e;
  std::vector<double> worst;
  double sum = 0, silhouette_sum = 0;
  std::int64_t silhouette_count = 0;
  for (std::size_t v = 0; v < mesh.vertices_in_world.size(); ++v) {
    const Eigen::Vector3d p = mesh.vertices_in_world[v].cast<double>();
    const auto& rgb = mesh.vertex_colors[v];
    const bool clear = stats.sight[v] == VertexSight::kClear;
    if ((p - kOccluder.centre).norm() < kOccluder.radius + 0.02) {
      if (clear && (std::abs(rgb[0] - kRed[0]) > 25 || std::abs(rgb[1] - kRed[1]) > 25 ||
                    std::abs(rgb[2] - kRed[2]) > 25)) {
        ++e.occluder_wrong;
      }
      continue;
    }
    if (stats.sight[v] == VertexSight::kSilhouetteOnly) {
      const std::array<double, 3> truth = BigColor((p - kBig.centre).normalized());
      for (int ch = 0; ch < 3; ++ch) silhouette_sum += std::abs(rgb[ch] - truth[ch]);
      ++silhouette_count;
    }
    if (!clear) continue;
    ++e.seen_big;
    const std::array<double, 3> truth = BigColor((p - kBig.centre).normalized());
    double max_error = 0;
    for (int ch = 0; ch < 3; ++ch) {
      const double error = std::abs(rgb[ch] - truth[ch]);
      sum += error;
      max_error = std::max(max_error, error);
    }
    worst.push_back(max_error);
    if (std::abs(rgb[0] - kRed[0]) < 60 && std::abs(rgb[1] - kRed[1]) < 60 &&
        std::abs(rgb[2] - kRed[2]) < 60) {
      ++e.red_on_big;
    }
  }
  e.mean_abs = sum / (3.0 * std::max<std::int64_t>(e.seen_big, 1));
  e.silhouette_only_mean_abs = silhouette_sum / (3.0 * std::max<std::int64_t>(silhouette_count, 1));
  std::sort(worst.begin(), worst.end());
  if (!worst.empty()) e.p99_max = worst[static_cast<std::size_t>(0.99 * (worst.size() - 1))];
  return e;
}

void Print(const char* what, const ColorErrors& e, const VertexColorStats& stats) {
  std::printf(
      "%s: clear views: mean |error| %.2f DN, p99 of the worst channel %.1f DN, %lld of %lld big "
      "sphere vertices red, %lld occluder vertices not red; %lld seen only along silhouettes "
      "(big sphere: mean |error| %.1f DN); %lld unseen; %.1f cameras per vertex; %.1f ms\n",
      what, e.mean_abs, e.p99_max, static_cast<long long>(e.red_on_big),
      static_cast<long long>(e.seen_big), static_cast<long long>(e.occluder_wrong),
      static_cast<long long>(stats.silhouette_only_vertices), e.silhouette_only_mean_abs,
      static_cast<long long>(stats.unseen_vertices), stats.mean_cameras_per_seen_vertex,
      1e3 * stats.total_s);
}

TEST(ColorVertices, TrueColoursAndNoOccluderColourOnWhatItHides) {
  const Studio& s = TheStudio();
  for (const int downsample : {1, 2}) {
    TriangleMesh mesh = s.mesh;
    VertexColorOptions options;
    options.unseen_color = {255, 0, 255};
    options.depth_downsample = downsample;
    options.threads = 2;
    const VertexColorStats stats =
        ColorVertices(Cameras(s), Pointers(s.images), nullptr, options, &mesh).value();
    ASSERT_EQ(mesh.vertex_colors.size(), mesh.vertices_in_world.size());
    const ColorErrors e = Compare(mesh, stats);
    Print(downsample == 1 ? "full-resolution depth" : "half-resolution depth", e, stats);
    EXPECT_LT(e.mean_abs, 3.0);
    EXPECT_LT(e.p99_max, 15.0);
    EXPECT_EQ(e.red_on_big, 0);
    EXPECT_EQ(e.occluder_wrong, 0);
    EXPECT_GT(e.seen_big, static_cast<std::int64_t>(0.8 * mesh.vertices_in_world.size()));
    EXPECT_GT(stats.mean_cameras_per_seen_vertex, 3.0);
    EXPECT_EQ(stats.vertices, static_cast<std::int64_t>(mesh.vertices_in_world.size()));
    // Every camera sees part of the big sphere.
    for (const std::int64_t used : stats.vertices_per_camera) EXPECT_GT(used, 100);

    // Few vertices are seen only along silhouettes (the spheres' undersides, at grazing views),
    // and those take little of what lies behind.
    EXPECT_LT(stats.silhouette_only_vertices,
              static_cast<std::int64_t>(0.06 * mesh.vertices_in_world.size()));
    EXPECT_LT(e.silhouette_only_mean_abs, 8.0);
    // What no camera sees has the neutral colour: the undersides, below every camera's line of
    // sight, and the sides the spheres turn to each other.
    EXPECT_GT(stats.unseen_vertices, 0);
    const std::vector<Eigen::Vector3f> normals = VertexNormals(mesh);
    std::int64_t unseen = 0;
    const Eigen::Vector3d towards_occluder = (kOccluder.centre - kBig.centre).normalized();
    for (std::size_t v = 0; v < mesh.vertices_in_world.size(); ++v) {
      if (stats.sight[v] != VertexSight::kUnseen) continue;
      ++unseen;
      EXPECT_EQ(mesh.vertex_colors[v], options.unseen_color);
      const Eigen::Vector3d p = mesh.vertices_in_world[v].cast<double>();
      const bool on_occluder = (p - kOccluder.centre).norm() < kOccluder.radius + 0.02;
      const Eigen::Vector3d n = normals[v].cast<double>();
      const double facing_other = n.dot(on_occluder ? -towards_occluder : towards_occluder);
      EXPECT_TRUE(n.z() < -0.3 || facing_other > 0.5)
          << "unseen vertex at " << p.transpose() << ", normal " << n.transpose();
    }
    EXPECT_EQ(unseen, stats.unseen_vertices);
  }
}

TEST(ColorVertices, WithoutVisibilityTheOccluderWouldBleed) {
  // The check above is meaningful: with a depth tolerance so large that the occluder hides
  // nothing, big-sphere vertices behind it take its red.
  const Studio& s = TheStudio();
  TriangleMesh mesh = s.mesh;
  VertexColorOptions options;
  options.depth_tolerance_m = 0.9;
  const VertexColorStats stats =
      ColorVertices(Cameras(s), Pointers(s.images), nullptr, options, &mesh).value();
  const ColorErrors e = Compare(mesh, stats);
  Print("no occlusion test", e, stats);
  EXPECT_GT(e.p99_max, 20.0);
}

TEST(ColorVertices, ColourCorrectionBringsSkewedCamerasBack) {
  const Studio& s = TheStudio();
  VertexColorOptions options;
  options.threads = 2;
  TriangleMesh raw = s.mesh, corrected = s.mesh;
  const VertexColorStats raw_stats =
      ColorVertices(Cameras(s), Pointers(s.skewed_images), nullptr, options, &raw).value();
  const VertexColorStats corrected_stats =
      ColorVertices(Cameras(s), Pointers(s.skewed_images), &s.corrections, options, &corrected)
          .value();
  const ColorErrors raw_errors = Compare(raw, raw_stats);
  const ColorErrors corrected_errors = Compare(corrected, corrected_stats);
  Print("skewed cameras, uncorrected", raw_errors, raw_stats);
  Print("skewed cameras, corrected", corrected_errors, corrected_stats);
  EXPECT_GT(raw_errors.mean_abs, 6.0);
  EXPECT_LT(corrected_errors.mean_abs, 3.5);
  EXPECT_LT(corrected_errors.p99_max, 16.0);
  EXPECT_EQ(corrected_errors.red_on_big, 0);
  // A camera the corrections do not name is taken as matching the reference.
  calib::StudioColorCorrection partial = s.corrections;
  partial.cameras.pop_back();
  TriangleMesh partly = s.mesh;
  EXPECT_TRUE(ColorVertices(Cameras(s), Pointers(s.images), &partial, options, &partly).ok());
}

TEST(RenderDepth, SeesTheNearSideOfTheSphere) {
  const Studio& s = TheStudio();
  const Camera& camera = s.rig.cameras[3];
  const DepthMap map = RenderDepth(s.mesh, camera, 2).value();
  EXPECT_EQ(map.width, 480);
  EXPECT_EQ(map.height, 360);
  const Eigen::Vector3d centre_in_cam = camera.cam_from_world * kBig.centre;
  const Eigen::Vector2d pixel = camera.PixelFromWorld(kBig.centre).value();
  const int x = static_cast<int>(std::lround((pixel.x() + 0.5) / 2 - 0.5));
  const int y = static_cast<int>(std::lround((pixel.y() + 0.5) / 2 - 0.5));
  // Along the line of sight through the centre, the near side is one radius closer.
  EXPECT_NEAR(map.at(x, y), centre_in_cam.norm() - kBig.radius, 0.01);
  EXPECT_TRUE(std::isinf(map.at(0, 0)));  // the corner sees no mesh
  EXPECT_FALSE(RenderDepth(s.mesh, camera, 0).ok());
}

TEST(ColorVertices, RejectsInputItCannotUse) {
  const Studio& s = TheStudio();
  TriangleMesh mesh = s.mesh;
  std::vector<const Camera*> cameras = Cameras(s);
  std::vector<const Image*> images = Pointers(s.images);
  images.pop_back();
  Status status = ColorVertices(cameras, images, nullptr, VertexColorOptions(), &mesh).status();
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("one RGB8 image per camera"), std::string::npos);

  const Image mono(960, 720, PixelFormat::kMono8);
  images = Pointers(s.images);
  images[2] = &mono;
  status = ColorVertices(cameras, images, nullptr, VertexColorOptions(), &mesh).status();
  EXPECT_NE(status.message().find("ToRgb8"), std::string::npos) << status.message();

  const Image small(320, 240, PixelFormat::kRGB8);
  images[2] = &small;
  status = ColorVertices(cameras, images, nullptr, VertexColorOptions(), &mesh).status();
  EXPECT_NE(status.message().find("calibration"), std::string::npos) << status.message();

  VertexColorOptions bad;
  bad.min_view_cos = 1.5;
  EXPECT_FALSE(bad.Validate().ok());
  bad = VertexColorOptions();
  bad.depth_downsample = 9;
  EXPECT_FALSE(ColorVertices(Cameras(s), Pointers(s.images), nullptr, bad, &mesh).ok());

  // No cameras: every vertex unseen, not an error.
  const VertexColorStats none = ColorVertices({}, {}, nullptr, VertexColorOptions(), &mesh).value();
  EXPECT_EQ(none.unseen_vertices, static_cast<std::int64_t>(mesh.vertices_in_world.size()));
}

}  // namespace
}  // namespace ensemble::reconstruct
