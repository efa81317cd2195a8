// The virtual frontal face image (3.2) against the simulator's truth: the studio's 16 views of
// an actor, painted onto the truth mesh, against the simulator's own rendering of the face from a
// camera straight in front of it; the eyes where the truth puts them; occluded views left out;
// no image made up when no view sees the face.
#include "reconstruct/gaze/frontal_image.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <numbers>
#include <string>

#include <gtest/gtest.h>

#include "reconstruct/gaze/eye_centre.h"
#include "tests/gaze/sim_views.h"

namespace ensemble::gaze {
namespace {

using testing::AllCameras;
using testing::RenderedScene;

constexpr double kDeg = std::numbers::pi / 180;

// The truth face frame: origin 80 mm in front of the head centre (where the face area's centre
// lies, face_area_test.cc), x the head's forward, y its left.
FaceFrame TruthFace(const sim::PosedActor& actor) {
  const Eigen::Vector3d up = actor.head_forward_in_world.cross(actor.head_left_in_world);
  return FaceFrameFrom(actor.head_centre_in_world + 0.08 * actor.head_forward_in_world,
                       actor.head_forward_in_world, up);
}

// The actor's mesh with the head and the eyeballs tessellated finely (ActorMesh's 20 and 10
// segments put the eyeball's facets up to 1.2 mm inside the sphere: the iris then lands
// 0.5–1 mm off in oblique views, which blurs the blended iris by as much).
TriangleMesh FineActorMesh(const sim::PosedActor& actor) {
  TriangleMesh mesh;
  for (const sim::Primitive& p : actor.parts) {
    const auto part = static_cast<sim::BodyPart>(p.part);
    const bool face_part = part == sim::BodyPart::kHead || part == sim::BodyPart::kLeftEye ||
                           part == sim::BodyPart::kRightEye;
    mesh.Append(sim::Tessellate(p, face_part ? 64 : (p.size.maxCoeff() < 0.03 ? 10 : 20)));
  }
  return mesh;
}

// An actor at `root` facing `facing_deg`, looking at a point 2 m away, `gaze_yaw_deg` to its
// left of straight ahead and `gaze_up_m` above eye height.
sim::ActorPose Pose(const Eigen::Vector2d& root, double facing_deg, double gaze_yaw_deg = 0,
                    double gaze_up_m = 0) {
  sim::ActorPose pose = sim::NeutralPose(root, facing_deg * kDeg);
  const double a = (facing_deg + gaze_yaw_deg) * kDeg;
  pose.gaze_target_in_world = Eigen::Vector3d(root.x(), root.y(), 1.72 + gaze_up_m) +
                              2.0 * Eigen::Vector3d(std::cos(a), std::sin(a), 0);
  return pose;
}

cv::Mat Grey(const cv::Mat& rgb) {
  cv::Mat grey(rgb.rows, rgb.cols, CV_32FC1);
  for (int y = 0; y < rgb.rows; ++y) {
    for (int x = 0; x < rgb.cols; ++x) {
      const cv::Vec3b c = rgb.at<cv::Vec3b>(y, x);
      grey.at<float>(y, x) = 0.299f * c[0] + 0.587f * c[1] + 0.114f * c[2];
    }
  }
  return grey;
}

// Writes an RGB image as a binary PPM when FRONTAL_IMAGE_DUMP names a directory (for a person
// who wants to look).
void Dump(const cv::Mat& rgb, const std::string& name) {
  const char* dir = std::getenv("FRONTAL_IMAGE_DUMP");
  if (dir == nullptr) return;
  std::ofstream file(std::string(dir) + "/" + name + ".ppm", std::ios::binary);
  file << "P6\n" << rgb.cols << " " << rgb.rows << "\n255\n";
  for (int y = 0; y < rgb.rows; ++y) {
    file.write(reinterpret_cast<const char*>(rgb.ptr(y)),
               static_cast<std::streamsize>(rgb.cols) * 3);
  }
}

// The simulator's rendering of the face by a pinhole camera on the face frame's +x axis,
// `distance_m` in front of the plane x = `plane_x_m`, whose image coincides with the frontal
// image's pixel grid on that plane (3 m away the perspective differs from the orthographic
// image by 0.1 mm at the eyes). `labels` gets the renderer's labels.
cv::Mat RenderReference(const std::vector<sim::PosedActor>& actors, const FrontalImage& frontal,
                        double plane_x_m, double distance_m, std::vector<std::uint8_t>* labels) {
  Camera camera;
  camera.intrinsics.width_px = frontal.width_px();
  camera.intrinsics.height_px = frontal.height_px();
  camera.intrinsics.fx = camera.intrinsics.fy = frontal.pixels_per_m * distance_m;
  // Camera x = face y, camera y = −face z: the optical axis through face (y, z) = (0, 0).
  camera.intrinsics.cx = -frontal.left_m * frontal.pixels_per_m - 0.5;
  camera.intrinsics.cy = frontal.top_m * frontal.pixels_per_m - 0.5;
  const FaceFrame& face = frontal.face;
  const Eigen::Vector3d on_plane = face.world_from_face * Eigen::Vector3d(plane_x_m, 0, 0);
  camera.cam_from_world =
      CamFromWorldLookAt(on_plane + distance_m * face.ForwardInWorld(), on_plane, face.UpInWorld());
  StudioCalibration calibration;
  calibration.cameras.push_back(camera);
  const sim::Renderer renderer(calibration, sim::DrawColorResponses(1, 1, false),
                               sim::LookOptions(), sim::LoadTextures().value());
  std::vector<sim::Primitive> primitives;
  for (const sim::PosedActor& actor : actors) {
    primitives.insert(primitives.end(), actor.parts.begin(), actor.parts.end());
  }
  Image image;
  renderer.Render(0, primitives, 0, PixelFormat::kRGB8, &image, labels);
  return image.AsMat().clone();
}

struct Comparison {
  double correlation = 0;  // Pearson's, of grey levels, over the pixels compared
  double rms = 0;          // grey levels
  double mean_abs = 0;     // grey levels
  int pixels = 0;
};

// Compares two grey images over `mask` (CV_8UC1, nonzero where compared).
Comparison Compare(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0, sd2 = 0, sad = 0;
  int n = 0;
  for (int y = 0; y < a.rows; ++y) {
    for (int x = 0; x < a.cols; ++x) {
      if (mask.at<std::uint8_t>(y, x) == 0) continue;
      const double va = a.at<float>(y, x), vb = b.at<float>(y, x);
      sa += va;
      sb += vb;
      saa += va * va;
      sbb += vb * vb;
      sab += va * vb;
      sd2 += (va - vb) * (va - vb);
      sad += std::abs(va - vb);
      ++n;
    }
  }
  Comparison c;
  c.pixels = n;
  if (n == 0) return c;
  const double cov = sab / n - sa / n * sb / n;
  const double va = saa / n - sa / n * sa / n, vb = sbb / n - sb / n * sb / n;
  c.correlation = cov / std::sqrt(va * vb);
  c.rms = std::sqrt(sd2 / n);
  c.mean_abs = sad / n;
  return c;
}

// Pixels painted in `frontal` whose reference pixel shows `actor`'s head (or eyes), at least
// `margin_px` from the head's outline in the reference.
cv::Mat HeadMask(const FrontalImage& frontal, const std::vector<std::uint8_t>& labels,
                 std::uint8_t owner, int margin_px) {
  cv::Mat head(frontal.height_px(), frontal.width_px(), CV_8UC1, cv::Scalar::all(0));
  for (int y = 0; y < head.rows; ++y) {
    for (int x = 0; x < head.cols; ++x) {
      const std::uint8_t label = labels[static_cast<std::size_t>(y) * head.cols + x];
      const bool is_head =
          label == sim::LabelOf(owner, static_cast<std::uint8_t>(sim::BodyPart::kHead)) ||
          label == sim::LabelOf(owner, static_cast<std::uint8_t>(sim::BodyPart::kLeftEye)) ||
          label == sim::LabelOf(owner, static_cast<std::uint8_t>(sim::BodyPart::kRightEye));
      head.at<std::uint8_t>(y, x) = is_head ? 255 : 0;
    }
  }
  cv::Mat inner(head.size(), CV_8UC1, cv::Scalar::all(0));
  for (int y = margin_px; y < head.rows - margin_px; ++y) {
    for (int x = margin_px; x < head.cols - margin_px; ++x) {
      bool all = true;
      for (int dy = -margin_px; dy <= margin_px && all; dy += margin_px) {
        for (int dx = -margin_px; dx <= margin_px && all; dx += margin_px) {
          all = head.at<std::uint8_t>(y + dy, x + dx) != 0;
        }
      }
      const bool painted = frontal.state.at<std::uint8_t>(y, x) ==
                           static_cast<std::uint8_t>(FrontalPixelState::kPainted);
      inner.at<std::uint8_t>(y, x) = all && painted ? 255 : 0;
    }
  }
  return inner;
}

// A Gaussian blur by a separable kernel (the test links no opencv_imgproc of its own).
cv::Mat Blur(const cv::Mat& grey, double sigma_px) {
  const int r = static_cast<int>(std::ceil(3 * sigma_px));
  std::vector<float> k(2 * r + 1);
  float sum = 0;
  for (int i = -r; i <= r; ++i) sum += k[i + r] = std::exp(-0.5f * i * i / (sigma_px * sigma_px));
  for (float& v : k) v /= sum;
  cv::Mat tmp(grey.size(), CV_32FC1), out(grey.size(), CV_32FC1);
  for (int pass = 0; pass < 2; ++pass) {
    const cv::Mat& src = pass == 0 ? grey : tmp;
    cv::Mat& dst = pass == 0 ? tmp : out;
    for (int y = 0; y < src.rows; ++y) {
      for (int x = 0; x < src.cols; ++x) {
        float acc = 0;
        for (int i = -r; i <= r; ++i) {
          const int xx = pass == 0 ? std::clamp(x + i, 0, src.cols - 1) : x;
          const int yy = pass == 1 ? std::clamp(y + i, 0, src.rows - 1) : y;
          acc += k[i + r] * src.at<float>(yy, xx);
        }
        dst.at<float>(y, x) = acc;
      }
    }
  }
  return out;
}

// The truth iris point of eye `side`: the eyeball's surface point on the gaze ray.
Eigen::Vector2d TruthIrisPx(const FrontalImage& frontal, const sim::PosedActor& actor, int side) {
  return frontal.PixelFromWorld(actor.eye_centre_in_world[side] +
                                sim::body::kEyeRadius * actor.gaze_in_world[side]);
}

// The iris by the iris locator (eye_centre.h) on a 30 × 22 mm region of `frontal` around
// `around_px`; NaN when it finds none.
IrisEstimate LocateIris(const FrontalImage& frontal, const Eigen::Vector2d& around_px) {
  const cv::Mat grey = Grey(frontal.image);
  const double s = frontal.pixels_per_m / 1000;  // px per mm
  const int half_w = static_cast<int>(15 * s), half_h = static_cast<int>(11 * s);
  const int x0 = std::max(0, static_cast<int>(around_px.x()) - half_w);
  const int y0 = std::max(0, static_cast<int>(around_px.y()) - half_h);
  const int x1 = std::min(grey.cols, static_cast<int>(around_px.x()) + half_w);
  const int y1 = std::min(grey.rows, static_cast<int>(around_px.y()) + half_h);
  const cv::Mat region = grey(cv::Rect(x0, y0, x1 - x0, y1 - y0)).clone();
  IrisEstimate iris = LocateIrisCentre(region, IrisLocatorOptions::ForScale(s)).value();
  iris.centre_px += Eigen::Vector2d(x0, y0);
  return iris;
}

// The darkest point of `blurred` within `radius_mm` of `around_px`.
Eigen::Vector2d Darkest(const cv::Mat& blurred, double px_per_mm, const Eigen::Vector2d& around_px,
                        double radius_mm) {
  const int r = static_cast<int>(radius_mm * px_per_mm);
  float best = 1e9f;
  Eigen::Vector2d at = Eigen::Vector2d::Constant(std::nan(""));
  for (int y = std::max(0, static_cast<int>(around_px.y()) - r);
       y < std::min(blurred.rows, static_cast<int>(around_px.y()) + r); ++y) {
    for (int x = std::max(0, static_cast<int>(around_px.x()) - r);
         x < std::min(blurred.cols, static_cast<int>(around_px.x()) + r); ++x) {
      if ((Eigen::Vector2d(x, y) - around_px).norm() > r) continue;
      if (blurred.at<float>(y, x) < best) {
        best = blurred.at<float>(y, x);
        at = Eigen::Vector2d(x, y);
      }
    }
  }
  return at;
}

cv::Mat Flip(const cv::Mat& grey) {
  cv::Mat out(grey.size(), grey.type());
  for (int y = 0; y < grey.rows; ++y) {
    for (int x = 0; x < grey.cols; ++x) out.at<float>(y, x) = grey.at<float>(y, grey.cols - 1 - x);
  }
  return out;
}

// (1) and (2): the frontal image from the 16 views against the simulator's frontal rendering,
// and the irises where the truth puts them, for faces turned towards and between cameras.
TEST(FrontalImage, MatchesTheSimulatorsFrontalViewAndPutsTheIrisesOnTheTruth) {
  struct Case {
    Eigen::Vector2d root;
    double facing_deg, gaze_yaw_deg, gaze_up_m;
  };
  const Case cases[] = {{{0, 0}, 0, 0, 0},
                        {{0.3, -0.2}, 11.25, 30, 0.3},  // between two cameras, looking left, up
                        {{-0.2, 0.3}, 100, -35, -0.4},  // looking right and down
                        {{0.4, 0.1}, 215, 20, 0}};
  FrontalImageOptions options;
  options.pixels_per_mm = 4;  // the sizes and pixel counts below are at 4 px/mm
  double darkest_sum_mm = 0, darkest_vs_reference_sum_mm = 0;
  int eyes = 0;
  for (const Case& c : cases) {
    const RenderedScene scene = testing::RenderPoses(
        {Pose(c.root, c.facing_deg, c.gaze_yaw_deg, c.gaze_up_m)}, AllCameras());
    const sim::PosedActor& actor = scene.actors.front();
    const FaceFrame face = TruthFace(actor);
    const TriangleMesh mesh = FineActorMesh(actor);
    const auto start = std::chrono::steady_clock::now();
    const Result<FrontalImage> result = RenderFrontalImage(mesh, face, scene.views, options);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    ASSERT_TRUE(result.ok()) << result.status().ToString();
    const FrontalImage& frontal = *result;
    EXPECT_EQ(frontal.width_px(), 560);
    EXPECT_EQ(frontal.height_px(), 640);

    std::vector<std::uint8_t> labels;
    const cv::Mat reference = RenderReference(scene.actors, frontal, 0.011, 3.0, &labels);
    const cv::Mat grey = Grey(frontal.image), ref_grey = Grey(reference);
    // The views see the face at about 0.35 px/mm: the reference, rendered at 4 px/mm, is
    // compared both as it is and blurred to about the views' resolution.
    const double s = frontal.pixels_per_m / 1000;
    const cv::Mat ref_blurred = Blur(ref_grey, 1.2 * s);
    const cv::Mat mask = HeadMask(frontal, labels, 0, static_cast<int>(3 * s));
    const Comparison sharp = Compare(grey, ref_grey, mask);
    const Comparison blurred = Compare(grey, ref_blurred, mask);
    const Comparison mirrored = Compare(grey, Flip(ref_blurred), mask);
    const Comparison mask_only_head = Compare(Blur(grey, 1.2 * s), ref_blurred, mask);
    std::printf(
        "facing %6.2f°: %.1f ms, coverage %.3f (%d of %d surface px), %.1f views/px, %d views "
        "used, %d filled; vs reference (%d px): r %.3f rms %.1f | blurred r %.3f rms %.1f mean "
        "|d| %.1f | both blurred r %.3f | mirrored r %.3f\n",
        c.facing_deg, ms, frontal.stats.coverage, frontal.stats.painted_pixels,
        frontal.stats.surface_pixels, frontal.stats.mean_views, frontal.stats.views_used,
        frontal.stats.filled_pixels, sharp.pixels, sharp.correlation, sharp.rms,
        blurred.correlation, blurred.rms, blurred.mean_abs, mask_only_head.correlation,
        mirrored.correlation);
    Dump(frontal.image, "frontal_" + std::to_string(static_cast<int>(c.facing_deg)));
    Dump(reference, "reference_" + std::to_string(static_cast<int>(c.facing_deg)));
    EXPECT_GT(frontal.stats.coverage, 0.95);
    EXPECT_GT(sharp.pixels, 150000);
    // Measured: r 0.996, rms 3.4–3.5 grey levels blurred; 0.986 and 6.3–7.1 sharp; 0.29–0.40
    // against the mirrored reference.
    EXPECT_GT(blurred.correlation, 0.98);
    EXPECT_LT(blurred.rms, 7);
    EXPECT_GT(sharp.correlation, 0.95);
    EXPECT_LT(mirrored.correlation, blurred.correlation - 0.3);

    // (2) The irises: the truth gaze points, projected, lie on the dark iris. The darkest point
    // of the image blurred by 1.5 mm (the iris's size) within 6 mm, in the frontal image and in
    // the reference; and the iris locator on a frontal image at the resolution it is made for.
    FrontalImageOptions coarse = options;
    coarse.pixels_per_mm = 1.5;
    const FrontalImage low = RenderFrontalImage(mesh, face, scene.views, coarse).value();
    const FrontalImage coarse_mesh =
        RenderFrontalImage(scene.mesh, face, scene.views, options).value();  // ActorMesh's
    const cv::Mat grey_blurred = Blur(grey, 1.5 * s), ref_grey_blurred = Blur(ref_grey, 1.5 * s);
    const double face_mean = cv::mean(grey, mask)[0];
    for (int side : {sim::kLeft, sim::kRight}) {
      const Eigen::Vector2d truth = TruthIrisPx(frontal, actor, side);
      const Eigen::Vector2d darkest = Darkest(grey_blurred, s, truth, 6);
      const Eigen::Vector2d ref_darkest = Darkest(ref_grey_blurred, s, truth, 6);
      const Eigen::Vector2d coarse_darkest =
          Darkest(Blur(Grey(coarse_mesh.image), 1.5 * s), s, truth, 6);
      const IrisEstimate iris = LocateIris(low, TruthIrisPx(low, actor, side));
      const double darkest_mm = (darkest - truth).norm() / s;
      const double ref_darkest_mm = (ref_darkest - truth).norm() / s;
      const double locator_mm = (iris.centre_px - TruthIrisPx(low, actor, side)).norm() / 1.5;
      const float at_truth = grey_blurred.at<float>(static_cast<int>(std::lround(truth.y())),
                                                    static_cast<int>(std::lround(truth.x())));
      std::printf(
          "  %s eye: truth (%.1f, %.1f) px; darkest %.2f mm off (reference's %.2f mm, the two "
          "%.2f mm apart); locator at 1.5 px/mm %.2f mm off (confidence %.2f); grey at truth "
          "%.0f (face mean %.0f); on ActorMesh's coarser eyes the darkest is %.2f mm off\n",
          side == sim::kLeft ? "left " : "right", truth.x(), truth.y(), darkest_mm, ref_darkest_mm,
          (darkest - ref_darkest).norm() / s, locator_mm, iris.confidence, at_truth, face_mean,
          (coarse_darkest - truth).norm() / s);
      // The actor's left eye is on the viewer's right: u beyond the centre.
      if (side == sim::kLeft) {
        EXPECT_GT(truth.x(), frontal.width_px() / 2.0);
      } else {
        EXPECT_LT(truth.x(), frontal.width_px() / 2.0);
      }
      // Measured 0.07–0.73 mm, and 2.15 mm for an iris half hidden at the edge of its opening
      // (facing 215°, the right eye): the 4 px iris of the views, blended, is a blur.
      EXPECT_LT(darkest_mm, 3.0);
      EXPECT_LT((darkest - ref_darkest).norm() / s, 3.0);
      EXPECT_LT(at_truth, 0.6 * face_mean);
      darkest_sum_mm += darkest_mm;
      darkest_vs_reference_sum_mm += (darkest - ref_darkest).norm() / s;
      ++eyes;
    }
  }
  std::printf("darkest point vs truth: mean %.2f mm; vs the reference's: mean %.2f mm\n",
              darkest_sum_mm / eyes, darkest_vs_reference_sum_mm / eyes);
  EXPECT_LT(darkest_sum_mm / eyes, 1.0);
  EXPECT_LT(darkest_vs_reference_sum_mm / eyes, 1.0);
}

// (3) A view whose line of sight to the face another actor blocks does not paint it.
TEST(FrontalImage, OccludedViewsDoNotPaintTheFace) {
  // A faces camera 0 (on the +x axis, 1 m high); B stands between them, facing A.
  const sim::ActorPose a = Pose({0, 0}, 0);
  const sim::ActorPose b = Pose({1.3, 0}, 180);
  const RenderedScene alone = testing::RenderPoses({a}, AllCameras());
  const RenderedScene both = testing::RenderPoses({a, b}, AllCameras());
  const sim::PosedActor& actor = both.actors.front();
  const TriangleMesh a_mesh = sim::ActorMesh(actor);
  const FaceFrame face = TruthFace(actor);
  FrontalImageOptions options;
  options.pixels_per_mm = 4;  // the pixel counts below are at 4 px/mm
  const FrontalImage reference = RenderFrontalImage(a_mesh, face, alone.views, options).value();
  const FrontalImage occluded =
      RenderFrontalImage(a_mesh, face, both.views, options, &both.mesh).value();
  options.test_occlusion = false;
  const FrontalImage naive = RenderFrontalImage(a_mesh, face, both.views, options).value();

  const cv::Mat ref_grey = Grey(reference.image);
  cv::Mat mask(ref_grey.size(), CV_8UC1, cv::Scalar::all(0));
  for (int y = 0; y < mask.rows; ++y) {
    for (int x = 0; x < mask.cols; ++x) {
      const auto painted = static_cast<std::uint8_t>(FrontalPixelState::kPainted);
      mask.at<std::uint8_t>(y, x) = reference.state.at<std::uint8_t>(y, x) == painted &&
                                            occluded.state.at<std::uint8_t>(y, x) == painted
                                        ? 255
                                        : 0;
    }
  }
  const Comparison with_test = Compare(Grey(occluded.image), ref_grey, mask);
  const Comparison without_test = Compare(Grey(naive.image), ref_grey, mask);
  std::printf("views' pixels (alone / with B, occlusion tested / with B, not tested):\n");
  for (std::size_t i = 0; i < alone.views.size(); ++i) {
    if (reference.stats.pixels_per_view[i] + naive.stats.pixels_per_view[i] == 0) continue;
    std::printf("  camera %2zu: %6d %6d %6d\n", i, reference.stats.pixels_per_view[i],
                occluded.stats.pixels_per_view[i], naive.stats.pixels_per_view[i]);
  }
  std::printf(
      "coverage alone %.3f, with B %.3f; vs alone: occlusion tested rms %.2f mean |d| %.2f r "
      "%.3f; not tested rms %.2f mean |d| %.2f r %.3f\n",
      reference.stats.coverage, occluded.stats.coverage, with_test.rms, with_test.mean_abs,
      with_test.correlation, without_test.rms, without_test.mean_abs, without_test.correlation);
  Dump(occluded.image, "occluded_tested");
  Dump(naive.image, "occluded_naive");
  // Camera 0 sees A's face alone, and B's back with B there.
  EXPECT_GT(reference.stats.pixels_per_view[0], 100000);
  EXPECT_EQ(occluded.stats.pixels_per_view[0], 0);
  EXPECT_GT(naive.stats.pixels_per_view[0], 100000);
  EXPECT_GT(occluded.stats.coverage, 0.95);
  // Measured: rms 1.1 grey levels with the test (the other views' noise), 6.0 without.
  EXPECT_LT(with_test.rms, 2);
  EXPECT_GT(without_test.rms, 3 * with_test.rms);
}

// (4) No view sees the face: an error, not a made-up image; and bad input is rejected.
TEST(FrontalImage, RefusesWhenNoViewSeesTheFace) {
  // The actor faces +x; cameras 6–10 sit at 135°–225°, behind its head.
  const RenderedScene scene = testing::RenderPoses({Pose({0, 0}, 0)}, {6, 7, 8, 9, 10});
  const FaceFrame face = TruthFace(scene.actors.front());
  FrontalImageOptions options;
  const Result<FrontalImage> behind = RenderFrontalImage(scene.mesh, face, scene.views, options);
  ASSERT_FALSE(behind.ok());
  EXPECT_EQ(behind.status().code(), StatusCode::kFailedPrecondition);
  std::printf("%s\n", behind.status().ToString().c_str());
  // Cameras 6 and 10 see the cheeks' edge (5 % of the window's surface): not enough. Camera 8
  // alone sees nothing of the face: even a min_coverage of 0 makes no image.
  options.min_coverage = 0;
  const std::vector<GazeView> only_8 = {scene.views[2]};
  const Result<FrontalImage> anyway = RenderFrontalImage(scene.mesh, face, only_8, options);
  ASSERT_FALSE(anyway.ok());
  EXPECT_EQ(anyway.status().code(), StatusCode::kFailedPrecondition);

  // A face frame that points away from the mesh finds no surface.
  const FaceFrame elsewhere =
      FaceFrameFrom(face.OriginInWorld() + Eigen::Vector3d(0, 0, 1.5), face.ForwardInWorld());
  const Result<FrontalImage> no_surface =
      RenderFrontalImage(scene.mesh, elsewhere, scene.views, FrontalImageOptions());
  ASSERT_FALSE(no_surface.ok());
  EXPECT_EQ(no_surface.status().code(), StatusCode::kNotFound);

  EXPECT_EQ(RenderFrontalImage(scene.mesh, face, {}, FrontalImageOptions()).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(
      RenderFrontalImage(TriangleMesh(), face, scene.views, FrontalImageOptions()).status().code(),
      StatusCode::kInvalidArgument);
  std::vector<GazeView> empty_view = scene.views;
  empty_view[1].image = cv::Mat();
  const Status empty_status =
      RenderFrontalImage(scene.mesh, face, empty_view, FrontalImageOptions()).status();
  EXPECT_EQ(empty_status.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(empty_status.message().find("view 1"), std::string::npos) << empty_status.ToString();

  struct Bad {
    void (*edit)(FrontalImageOptions*);
    const char* mentions;
  };
  const Bad bad[] = {
      {[](FrontalImageOptions* o) { o->pixels_per_mm = 0; }, "pixels_per_mm"},
      {[](FrontalImageOptions* o) { o->pixels_per_mm = std::nan(""); }, "pixels_per_mm"},
      {[](FrontalImageOptions* o) { o->width_mm = -140; }, "width_mm"},
      {[](FrontalImageOptions* o) { o->pixels_per_mm = 40, o->width_mm = o->height_mm = 1000; },
       "pixels"},
      {[](FrontalImageOptions* o) { o->max_obliquity_deg = 90; }, "max_obliquity_deg"},
      {[](FrontalImageOptions* o) { o->min_views = 0; }, "min_views"},
      {[](FrontalImageOptions* o) { o->min_coverage = 1.5; }, "min_coverage"},
      {[](FrontalImageOptions* o) { o->slab_front_mm = 0; }, "slab_front_mm"},
      {[](FrontalImageOptions* o) { o->occlusion_tolerance_mm = -1; }, "occlusion_tolerance_mm"},
      {[](FrontalImageOptions* o) { o->max_fill_distance_mm = -1; }, "max_fill_distance_mm"},
      {[](FrontalImageOptions* o) { o->threads = -1; }, "threads"},
  };
  EXPECT_TRUE(FrontalImageOptions().Validate().ok());
  for (const Bad& b : bad) {
    FrontalImageOptions o;
    b.edit(&o);
    const Status status = o.Validate();
    EXPECT_EQ(status.code(), StatusCode::kInvalidArgument) << b.mentions;
    EXPECT_NE(status.message().find(b.mentions), std::string::npos) << status.ToString();
    EXPECT_EQ(RenderFrontalImage(scene.mesh, face, scene.views, o).status().code(),
              StatusCode::kInvalidArgument);
  }
}

// The pixel ↔ face-frame mapping: inverse of each other, photo-like orientation.
TEST(FrontalImage, PixelMappingIsAPhotoOfTheFace) {
  FrontalImage f;
  f.pixels_per_m = 4000;
  f.left_m = -0.07;
  f.top_m = 0.08;
  const Eigen::Vector2d centre = f.PixelFromFace(0, 0);
  EXPECT_NEAR(centre.x(), 279.5, 1e-9);  // 560 px wide: the centre is between 279 and 280
  EXPECT_NEAR(centre.y(), 319.5, 1e-9);
  const Eigen::Vector2d left_eye = f.PixelFromFace(0.031, 0.03);  // actor's left, up
  EXPECT_GT(left_eye.x(), centre.x());
  EXPECT_LT(left_eye.y(), centre.y());
  const Eigen::Vector2d back = f.FaceFromPixel(left_eye.x(), left_eye.y());
  EXPECT_NEAR(back.x(), 0.031, 1e-12);
  EXPECT_NEAR(back.y(), 0.03, 1e-12);
  EXPECT_NEAR(f.FaceFromPixel(-0.5, -0.5).x(), -0.07, 1e-12);
  EXPECT_NEAR(f.FaceFromPixel(-0.5, -0.5).y(), 0.08, 1e-12);
}

// The cost at the default window (140 × 160 mm at 2 px/mm) with 16 views.
TEST(FrontalImage, Timing) {
  const RenderedScene scene = testing::RenderPoses({Pose({0.2, 0.1}, 30, 10)}, AllCameras());
  const FaceFrame face = TruthFace(scene.actors.front());
  double best_ms = 1e9;
  for (int i = 0; i < 5; ++i) {
    const auto start = std::chrono::steady_clock::now();
    const auto result =
        RenderFrontalImage(scene.mesh, face, scene.views, FrontalImageOptions(), &scene.mesh);
    ASSERT_TRUE(result.ok()) << result.status().ToString();
    best_ms = std::min(
        best_ms, std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                     .count());
  }
  FrontalImageOptions one_thread;
  one_thread.threads = 1;
  const auto start = std::chrono::steady_clock::now();
  const std::clock_t cpu_start = std::clock();
  ASSERT_TRUE(RenderFrontalImage(scene.mesh, face, scene.views, one_thread, &scene.mesh).ok());
  const double cpu_ms = 1000.0 * (std::clock() - cpu_start) / CLOCKS_PER_SEC;
  const double single_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  std::printf(
      "the default window, 16 views, %zu triangles: %.1f ms (best of 5, all cores), %.1f ms on "
      "one thread (%.1f ms of CPU)\n",
      scene.mesh.faces.size(), best_ms, single_ms, cpu_ms);
  EXPECT_LT(best_ms, 2000);  // generous: sanitizer and debug builds
}

}  // namespace
}  // namespace ensemble::gaze
