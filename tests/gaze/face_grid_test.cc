// The face surface with the symmetry prior (3.1.5) against the simulator's truth: a simulated
// head whose mesh is perturbed by a few millimetres of smooth noise (a reconstruction's stand-in)
// is pulled back towards the truth head; the paper's Table 2 leave-one-camera-out rendering
// prefers the new surface to the perturbed one; no surface is made up from views that do not see
// the face, and bad options are refused.
#include "reconstruct/gaze/face_grid.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "reconstruct/gaze/frontal_image.h"
#include "simulators/primitives.h"
#include "tests/gaze/sim_views.h"

namespace ensemble::gaze {
namespace {

using testing::AllCameras;
using testing::RenderedScene;

constexpr double kDeg = std::numbers::pi / 180;

// The truth face frame: origin 80 mm in front of the head centre (where the face area's centre
// lies), x the head's forward, y its left (as frontal_image_test.cc).
FaceFrame TruthFace(const sim::PosedActor& actor) {
  const Eigen::Vector3d up = actor.head_forward_in_world.cross(actor.head_left_in_world);
  return FaceFrameFrom(actor.head_centre_in_world + 0.08 * actor.head_forward_in_world,
                       actor.head_forward_in_world, up);
}

sim::ActorPose Pose(const Eigen::Vector2d& root, double facing_deg) {
  sim::ActorPose pose = sim::NeutralPose(root, facing_deg * kDeg);
  const double a = facing_deg * kDeg;
  pose.gaze_target_in_world = Eigen::Vector3d(root.x(), root.y(), 1.72) +
                              2.0 * Eigen::Vector3d(std::cos(a), std::sin(a), 0);
  return pose;
}

bool IsFacePart(const sim::Primitive& p) {
  const auto part = static_cast<sim::BodyPart>(p.part);
  return part == sim::BodyPart::kHead || part == sim::BodyPart::kLeftEye ||
         part == sim::BodyPart::kRightEye;
}

// A smooth random displacement field: a sum of plane waves of 25–70 mm wavelength, scaled to
// `rms_m`; a function of position, so that vertices a tessellation duplicates along its seams
// move together.
class SmoothNoise {
 public:
  SmoothNoise(std::uint32_t seed, double rms_m) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> normal;
    std::uniform_real_distribution<double> uniform(0, 1);
    for (int k = 0; k < 12; ++k) {
      const Eigen::Vector3d dir =
          Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
      const double wavelength = 0.025 + 0.045 * uniform(rng);
      waves_.push_back(
          {dir * (2 * std::numbers::pi / wavelength), 2 * std::numbers::pi * uniform(rng)});
    }
    // Each sine has an rms of 1/√2; the waves are independent.
    scale_ = rms_m * std::sqrt(2.0 / static_cast<double>(waves_.size()));
  }
  double At(const Eigen::Vector3d& p) const {
    double sum = 0;
    for (const auto& [k, phase] : waves_) sum += std::sin(k.dot(p) + phase);
    return scale_ * sum;
  }

 private:
  std::vector<std::pair<Eigen::Vector3d, double>> waves_;
  double scale_ = 0;
};

// The stand-in for a reconstruction: the actor's mesh with the head and eyes tessellated finely
// (so that the truth, not its facets, is what gets perturbed) and moved along the head's radial
// direction by the noise field.
TriangleMesh PerturbedActorMesh(const sim::PosedActor& actor, std::uint32_t seed, double rms_m) {
  const SmoothNoise noise(seed, rms_m);
  TriangleMesh mesh;
  for (const sim::Primitive& p : actor.parts) {
    if (!IsFacePart(p)) {
      mesh.Append(sim::Tessellate(p, 20));
      continue;
    }
    TriangleMesh part = sim::Tessellate(p, 64);
    for (Eigen::Vector3f& v : part.vertices_in_world) {
      const Eigen::Vector3d x = v.cast<double>();
      const Eigen::Vector3d radial = (x - actor.head_centre_in_world).normalized();
      v = (x + noise.At(x) * radial).cast<float>();
    }
    mesh.Append(part);
  }
  return mesh;
}

// The truth head's face-frame depth at (y, z): the nearest hit of the head and eyes along −x.
double TruthDepth(const sim::PosedActor& actor, const FaceFrame& face, double y, double z) {
  const Eigen::Vector3d origin = face.world_from_face * Eigen::Vector3d(0.3, y, z);
  const Eigen::Vector3d direction = -face.ForwardInWorld();
  double best = std::numeric_limits<double>::infinity();
  for (const sim::Primitive& p : actor.parts) {
    if (!IsFacePart(p)) continue;
    const auto hit = sim::Intersect(p, origin, direction);
    if (hit) best = std::min(best, hit->t);
  }
  return std::isfinite(best) ? 0.3 - best : std::numeric_limits<double>::quiet_NaN();
}

struct DepthErrors {
  double median_m = 0;
  double mean_m = 0;
  int nodes = 0;
};

// Face-frame depth errors against the truth over the nodes valid in `s`, of `depth` (one of its
// per-node arrays), within `radius_m` of the face's centre on the y–z plane.
DepthErrors ErrorsOf(const FaceGridSurface& s, const std::vector<float>& depth,
                     const std::vector<double>& truth, double radius_m) {
  std::vector<double> errors;
  for (int j = 0; j < s.rows; ++j) {
    for (int c = 0; c < s.cols; ++c) {
      const int i = s.Index(c, j);
      if (!s.valid[i] || std::isnan(truth[i]) || std::isnan(depth[i])) continue;
      if (std::hypot(s.YOfCol(c), s.ZOfRow(j)) > radius_m) continue;
      errors.push_back(std::abs(depth[i] - truth[i]));
    }
  }
  DepthErrors e;
  e.nodes = static_cast<int>(errors.size());
  if (errors.empty()) return e;
  std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
  e.median_m = errors[errors.size() / 2];
  for (double v : errors) e.mean_m += v / errors.size();
  return e;
}

std::vector<double> TruthDepths(const sim::PosedActor& actor, const FaceGridSurface& s) {
  std::vector<double> truth(s.depth_m.size());
  for (int j = 0; j < s.rows; ++j) {
    for (int c = 0; c < s.cols; ++c) {
      truth[s.Index(c, j)] = TruthDepth(actor, s.face, s.YOfCol(c), s.ZOfRow(j));
    }
  }
  return truth;
}

TEST(FaceGrid, PullsAPerturbedHeadTowardsTheTruth) {
  // The last case's face frame is off as an estimated symmetry plane may be: turned 2° about
  // the up axis and 2 mm to the side; the prior then asks a slightly asymmetric face of the
  // frame to be symmetric.
  struct Case {
    double facing_deg;
    std::uint32_t seed;
    double frame_yaw_deg = 0;
    double frame_shift_m = 0;
  };
  for (const Case& c : {Case{20, 1}, Case{-65, 2}, Case{20, 3, 2, 0.002}}) {
    const RenderedScene scene =
        testing::RenderPoses({Pose({0.3, -0.2}, c.facing_deg)}, AllCameras());
    const sim::PosedActor& actor = scene.actors[0];
    const FaceFrame truth_face = TruthFace(actor);
    const Eigen::AngleAxisd yaw(c.frame_yaw_deg * kDeg, truth_face.UpInWorld());
    const FaceFrame face =
        FaceFrameFrom(truth_face.OriginInWorld() + c.frame_shift_m * truth_face.LeftInWorld(),
                      yaw * truth_face.ForwardInWorld(), truth_face.UpInWorld());
    const TriangleMesh input = PerturbedActorMesh(actor, c.seed, 0.003);

    FaceGridOptions options;
    const auto with = ReconstructFaceSurface(input, face, scene.views, options);
    ASSERT_TRUE(with.ok()) << with.status().ToString();
    options.symmetry_prior = false;
    const auto without = ReconstructFaceSurface(input, face, scene.views, options);
    ASSERT_TRUE(without.ok()) << without.status().ToString();

    const std::vector<double> truth = TruthDepths(actor, *with);
    // The central face (eyes, nose, mouth, cheeks) and the whole grid.
    for (const double radius_m : {0.05, 1.0}) {
      const DepthErrors in = ErrorsOf(*with, with->input_depth_m, truth, radius_m);
      const DepthErrors ref = ErrorsOf(*with, with->reference_m, truth, radius_m);
      const DepthErrors sym = ErrorsOf(*with, with->depth_m, truth, radius_m);
      const DepthErrors asym = ErrorsOf(*without, without->depth_m, truth, radius_m);
      std::printf(
          "facing %+4.0f°, frame off by %.0f° and %.0f mm, r<%.2f m (%d nodes): |depth − truth| "
          "median / mean: input %.2f / %.2f mm, reference (label 0) %.2f / %.2f mm, no prior "
          "%.2f / %.2f mm, symmetry prior %.2f / %.2f mm\n",
          c.facing_deg, c.frame_yaw_deg, c.frame_shift_m * 1e3, radius_m, sym.nodes,
          in.median_m * 1e3, in.mean_m * 1e3, ref.median_m * 1e3, ref.mean_m * 1e3,
          asym.median_m * 1e3, asym.mean_m * 1e3, sym.median_m * 1e3, sym.mean_m * 1e3);
      ASSERT_GT(sym.nodes, 1000);
      // The input is 2–3 mm off; the images pull the surface to within a millimetre, far
      // better than the symmetrized, smoothed input alone (label 0).
      EXPECT_LT(sym.median_m, 0.4 * in.median_m);
      EXPECT_LT(sym.mean_m, 0.5 * in.mean_m);
      EXPECT_LT(sym.median_m, 0.5 * ref.median_m);
      EXPECT_LT(sym.median_m, 0.001);
      EXPECT_LE(sym.median_m, 1.1 * asym.median_m);  // the prior does not hurt
    }
    // The prior makes mirror nodes take the same depth; without it they mostly differ.
    const auto mirror_agreement = [](const FaceGridSurface& s) {
      int pairs = 0, equal = 0;
      for (int j = 0; j < s.rows; ++j) {
        for (int col = 0; col < s.MirrorCol(col); ++col) {
          const int a = s.Index(col, j), b = s.Index(s.MirrorCol(col), j);
          if (!s.valid[a] || !s.valid[b]) continue;
          ++pairs;
          if (std::abs(s.depth_m[a] - s.depth_m[b]) < 1e-6) ++equal;
        }
      }
      return pairs > 0 ? static_cast<double>(equal) / pairs : 0.0;
    };
    const double agree_with = mirror_agreement(*with), agree_without = mirror_agreement(*without);
    std::printf("  mirror pairs at equal depth: with prior %.3f, without %.3f\n", agree_with,
                agree_without);
    EXPECT_GT(agree_with, 0.95);
    EXPECT_LT(agree_without, 0.6);
    std::printf("  with prior: %s (%.2f s)\n  without: %s (%.2f s)\n",
                with->stats.Summary().c_str(), with->stats.seconds_total,
                without->stats.Summary().c_str(), without->stats.seconds_total);

    // M_c is a surface the frontal image can be rendered from.
    const auto frontal = RenderFrontalImage(with->mesh, face, scene.views, FrontalImageOptions());
    ASSERT_TRUE(frontal.ok()) << frontal.status().ToString();
    std::printf("  frontal image from M_c: coverage %.2f, %d views\n", frontal->stats.coverage,
                frontal->stats.views_used);
    EXPECT_GT(frontal->stats.coverage, 0.9);
  }
}

// ---- Leave-one-camera-out rendering (Eq. 20, Table 2) ----

// One view's z-buffer of a surface over a region, with the camera, to test a point's visibility.
struct DepthView {
  const GazeView* view = nullptr;
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  std::vector<float> z;

  float ZAt(int x, int y) const {
    if (x < x0 || y < y0 || x >= x1 || y >= y1) return std::numeric_limits<float>::infinity();
    return z[static_cast<std::size_t>(y - y0) * (x1 - x0) + (x - x0)];
  }
};

// The view's z-buffer of `surface` over the image box of `region` (world points) and a margin.
DepthView MakeDepthView(const GazeView& view, const TriangleMesh& surface,
                        const std::vector<Eigen::Vector3f>& region) {
  DepthView d;
  d.view = &view;
  double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
  for (const Eigen::Vector3f& p : region) {
    const auto px = view.camera.PixelFromWorld(p.cast<double>());
    if (!px) continue;
    x0 = std::min(x0, px->x());
    y0 = std::min(y0, px->y());
    x1 = std::max(x1, px->x());
    y1 = std::max(y1, px->y());
  }
  d.x0 = std::max(0, static_cast<int>(x0) - 4);
  d.y0 = std::max(0, static_cast<int>(y0) - 4);
  d.x1 = std::min(view.image.cols, static_cast<int>(x1) + 5);
  d.y1 = std::min(view.image.rows, static_cast<int>(y1) + 5);
  if (d.x1 <= d.x0 || d.y1 <= d.y0) return {};
  d.z = MeshZBuffer(surface, view.camera, d.x0, d.y0, d.x1, d.y1);
  return d;
}

// The held-out view rendered from the others with `surface` as the shape: each held-out pixel's
// ray meets the surface; the point's colour is the blend of the other views that see it (their
// z-buffers of the surface), weighted by cos⁸ of the angle between their ray and the held-out
// one (view-dependent: the nearest views dominate, as the paper's renderer). CV_32FC3, with NaN
// where the surface is not hit or no view sees the point.
cv::Mat RenderHeldOut(const GazeView& held_out, const std::vector<GazeView>& others,
                      const TriangleMesh& surface, const std::vector<Eigen::Vector3f>& region) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  cv::Mat out(held_out.image.rows, held_out.image.cols, CV_32FC3, cv::Scalar::all(nan));
  const DepthView target = MakeDepthView(held_out, surface, region);
  if (target.z.empty()) return out;
  std::vector<DepthView> sources;
  for (const GazeView& v : others) {
    DepthView d = MakeDepthView(v, surface, region);
    if (!d.z.empty()) sources.push_back(std::move(d));
  }
  const Eigen::Matrix3d cam_rotation = held_out.camera.cam_from_world.RotationMatrix();
  const Eigen::Vector3d held_centre = held_out.camera.CentreInWorld();
  for (int y = target.y0; y < target.y1; ++y) {
    for (int x = target.x0; x < target.x1; ++x) {
      const float z = target.ZAt(x, y);
      if (!std::isfinite(z)) continue;
      const auto ray = held_out.camera.WorldRayFromPixel(Eigen::Vector2d(x, y));
      if (!ray.ok()) continue;
      const double t = z / (cam_rotation * ray->direction_in_world).z();
      const Eigen::Vector3d p = ray->At(t);
      const Eigen::Vector3d to_held = (held_centre - p).normalized();
      Eigen::Vector3d colour = Eigen::Vector3d::Zero();
      double weight = 0;
      for (const DepthView& s : sources) {
        const Eigen::Vector3d p_in_cam = s.view->camera.cam_from_world * p;
        const auto px = s.view->camera.intrinsics.PixelFromCam(p_in_cam);
        if (!px || px->x() < 1 || px->y() < 1 || px->x() > s.view->image.cols - 2 ||
            px->y() > s.view->image.rows - 2) {
          continue;
        }
        const int u = static_cast<int>(std::lround(px->x()));
        const int v = static_cast<int>(std::lround(px->y()));
        if (p_in_cam.z() > s.ZAt(u, v) + 0.005) continue;  // hidden by the surface
        const double cosine = to_held.dot((s.view->camera.CentreInWorld() - p).normalized());
        if (cosine <= 0.5) continue;
        const double w = std::pow(cosine, 8);
        // Bilinear.
        const int x0 = static_cast<int>(px->x()), y0 = static_cast<int>(px->y());
        const double fx = px->x() - x0, fy = px->y() - y0;
        const cv::Mat& im = s.view->image;
        for (int ch = 0; ch < 3; ++ch) {
          const double value = (1 - fy) * ((1 - fx) * im.at<cv::Vec3b>(y0, x0)[ch] +
                                           fx * im.at<cv::Vec3b>(y0, x0 + 1)[ch]) +
                               fy * ((1 - fx) * im.at<cv::Vec3b>(y0 + 1, x0)[ch] +
                                     fx * im.at<cv::Vec3b>(y0 + 1, x0 + 1)[ch]);
          colour[ch] += w * value;
        }
        weight += w;
      }
      if (weight <= 0) continue;
      colour /= weight;
      out.at<cv::Vec3f>(y, x) = cv::Vec3f(colour.x(), colour.y(), colour.z());
    }
  }
  return out;
}

// Eq. 20 over the pixels both renderings cover: the mean over pixels and channels of the squared
// difference to the held-out camera's real image.
void HeldOutMse(const cv::Mat& image, const cv::Mat& a, const cv::Mat& b, double* mse_a,
                double* mse_b, int* pixels) {
  double sa = 0, sb = 0;
  int n = 0;
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) {
      const cv::Vec3f va = a.at<cv::Vec3f>(y, x), vb = b.at<cv::Vec3f>(y, x);
      if (std::isnan(va[0]) || std::isnan(vb[0])) continue;
      const cv::Vec3b truth = image.at<cv::Vec3b>(y, x);
      for (int ch = 0; ch < 3; ++ch) {
        sa += (va[ch] - truth[ch]) * (va[ch] - truth[ch]);
        sb += (vb[ch] - truth[ch]) * (vb[ch] - truth[ch]);
      }
      ++n;
    }
  }
  *pixels = n;
  *mse_a = n > 0 ? sa / (3.0 * n) : 0;
  *mse_b = n > 0 ? sb / (3.0 * n) : 0;
}

TEST(FaceGrid, LeaveOneCameraOutRenderingPrefersTheSymmetricSurface) {
  struct Case {
    double facing_deg;
    std::uint32_t seed;
  };
  int cases = 0, wins = 0;
  for (const Case& c : {Case{10, 11}, Case{-100, 12}}) {
    const RenderedScene scene =
        testing::RenderPoses({Pose({0.3, -0.2}, c.facing_deg)}, AllCameras());
    const sim::PosedActor& actor = scene.actors[0];
    const FaceFrame face = TruthFace(actor);
    const TriangleMesh input = PerturbedActorMesh(actor, c.seed, 0.003);
    const TriangleMesh truth_mesh = PerturbedActorMesh(actor, c.seed, 0);
    // The held-out cameras: the three that see the face most frontally.
    std::vector<std::pair<double, int>> frontal;
    for (std::size_t k = 0; k < scene.views.size(); ++k) {
      const Eigen::Vector3d to_camera =
          (scene.views[k].camera.CentreInWorld() - face.OriginInWorld()).normalized();
      frontal.emplace_back(-to_camera.dot(face.ForwardInWorld()), static_cast<int>(k));
    }
    std::sort(frontal.begin(), frontal.end());
    for (int h = 0; h < 3; ++h) {
      const int held = frontal[h].second;
      std::vector<GazeView> others;
      for (std::size_t k = 0; k < scene.views.size(); ++k) {
        if (static_cast<int>(k) != held) others.push_back(scene.views[k]);
      }
      const auto surface = ReconstructFaceSurface(input, face, others);
      ASSERT_TRUE(surface.ok()) << surface.status().ToString();
      const cv::Mat with_grid =
          RenderHeldOut(scene.views[held], others, surface->mesh, surface->mesh.vertices_in_world);
      const cv::Mat with_input =
          RenderHeldOut(scene.views[held], others, input, surface->mesh.vertices_in_world);
      // A control: the unperturbed truth mesh, to show that the measure sees shape errors.
      const cv::Mat with_truth =
          RenderHeldOut(scene.views[held], others, truth_mesh, surface->mesh.vertices_in_world);
      double mse_grid = 0, mse_input = 0, mse_truth = 0, unused = 0;
      int pixels = 0, truth_pixels = 0;
      HeldOutMse(scene.views[held].image, with_grid, with_input, &mse_grid, &mse_input, &pixels);
      HeldOutMse(scene.views[held].image, with_truth, with_grid, &mse_truth, &unused,
                 &truth_pixels);
      std::printf(
          "facing %+4.0f°, held-out camera %2d (%.0f° off the face axis): MSE original %.1f, "
          "symmetry prior %.1f over %d pixels; truth mesh %.1f (%.2f s)\n",
          c.facing_deg, held, std::acos(-frontal[h].first) / kDeg, mse_input, mse_grid, pixels,
          mse_truth, surface->stats.seconds_total);
      ASSERT_GT(pixels, 1000);
      EXPECT_LT(mse_truth, mse_input);
      ++cases;
      if (mse_grid < mse_input) ++wins;
    }
  }
  std::printf("the symmetric surface wins %d of %d cases\n", wins, cases);
  EXPECT_GE(wins, 0.8 * cases);
}

// ---- Bad input ----

TEST(FaceGrid, RefusesViewsThatDoNotSeeTheFace) {
  // The face frame of an actor facing +x, and only the cameras behind the head, with blank
  // images of the right size: their rays meet the back of the head, no node is seen.
  const sim::PosedActor actor = sim::PoseActor(Pose({0.3, -0.2}, 0), sim::ActorAppearance(), 0);
  const FaceFrame face = TruthFace(actor);
  const TriangleMesh mesh = sim::ActorMesh(actor);
  std::vector<GazeView> behind;
  for (const Camera& camera : testing::Ring().cameras) {
    const Eigen::Vector3d to_camera = (camera.CentreInWorld() - face.OriginInWorld()).normalized();
    if (to_camera.dot(face.ForwardInWorld()) > -0.3) continue;
    behind.push_back({camera, cv::Mat(camera.intrinsics.height_px, camera.intrinsics.width_px,
                                      CV_8UC3, cv::Scalar(90, 80, 70))});
  }
  ASSERT_GE(behind.size(), 3U);
  const auto result = ReconstructFaceSurface(mesh, face, behind);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kFailedPrecondition) << result.status().ToString();
  EXPECT_NE(result.status().message().find("do not see the face"), std::string::npos)
      << result.status().ToString();

  // No views, an empty mesh, a face frame facing away from any surface in the window.
  EXPECT_EQ(ReconstructFaceSurface(mesh, face, {}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ReconstructFaceSurface(TriangleMesh(), face, behind).status().code(),
            StatusCode::kInvalidArgument);
  FaceFrame far_away = face;
  far_away.world_from_face.translation += Eigen::Vector3d(0, 0, 3.0);
  EXPECT_EQ(ReconstructFaceSurface(mesh, far_away, behind).status().code(), StatusCode::kNotFound);
}

TEST(FaceGrid, RefusesOptionsOutOfRange) {
  EXPECT_TRUE(FaceGridOptions().Validate().ok());
  const auto bad = [](auto&& change) {
    FaceGridOptions o;
    change(o);
    return o.Validate();
  };
  const std::vector<Status> statuses = {
      bad([](FaceGridOptions& o) { o.spacing_m = 0; }),
      bad([](FaceGridOptions& o) { o.width_m = -1; }),
      bad([](FaceGridOptions& o) { o.depth_step_m = std::nan(""); }),
      bad([](FaceGridOptions& o) { o.half_labels = 0; }),
      bad([](FaceGridOptions& o) { o.patch_half_size = 0; }),
      bad([](FaceGridOptions& o) { o.max_view_obliquity_deg = 95; }),
      bad([](FaceGridOptions& o) { o.smoothness_per_m = -1; }),
      bad([](FaceGridOptions& o) { o.symmetry_weight = INFINITY; }),
      bad([](FaceGridOptions& o) { o.belief_propagation.damping = 1; }),
      bad([](FaceGridOptions& o) { o.threads = -2; }),
  };
  for (const Status& s : statuses) {
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << s.ToString();
    EXPECT_NE(s.message().find("face grid"), std::string::npos) << s.ToString();
  }
  // ReconstructFaceSurface checks them first.
  FaceGridOptions o;
  o.spacing_m = 0;
  EXPECT_EQ(ReconstructFaceSurface(TriangleMesh(), FaceFrame(), {}, o).status().code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace ensemble::gaze
