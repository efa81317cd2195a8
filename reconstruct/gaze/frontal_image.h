// The virtual frontal face image (the paper's Section 3.2): the face seen by an orthographic
// camera straight in front of it, at a chosen super-resolution, painted with the pixels of every
// studio view that sees each surface point.
//
//   surface M_c (world) ──rasterized along −x of the face frame──► per output pixel: the nearest
//       surface point in front (face-frame x, normal), inside a slab around the face
//   every view ──z-buffer of surface + occluders over the face's image region──► visibility
//   per output pixel, per view: front-facing within max_obliquity, not occluded (depth test with a
//       slope-aware tolerance), inside the image ──bilinear sample, weight (f/d)·cos^p θ──► blend
//   pixels no view paints ──push-pull fill, within max_fill_distance_mm of painted ones──► holes
//
// Output conventions (a photo of the face taken from in front of it):
//   - the window is the rectangle [centre_y ± width/2] × [centre_z ± height/2] of the face frame's
//     y–z plane (face frame: x out of the face, y to the actor's left, z up; face_frame.h);
//   - u (columns) grows with face y: towards the actor's LEFT, which is the viewer's right, as in
//     a photo of a person facing the camera; v (rows) grows downwards (−z);
//   - pixel centres at integers: pixel (u, v) covers [u − 0.5, u + 0.5] × [v − 0.5, v + 0.5], and
//     its centre is the face-frame point y = left + (u + 0.5)/s, z = top − (v + 0.5)/s, with s the
//     pixels per metre, left = centre_y − width/2, top = centre_z + height/2.
// Such an image is what a pinhole camera far away on the face's +x axis, looking back along −x
// with its image up along +z, would see (tests/gaze/frontal_image_test.cc renders exactly that).
//
// In the simulated studio (simulators/actor.cc) the eyeball centres sit 78.9 mm in front of the
// head centre, ±31 mm to the sides and 30 mm above it; the face area's centre (the face frame's
// origin) is about 80 mm in front of the head centre, at its height. So the eyes are near
// (y, z) = (±31, +30) mm, and the default 140 × 160 mm window centred on the origin holds both
// eyes, the brows and the mouth.
//
// Cost: about 19 ms at 2 px/mm (75 ms at 4) for the default window and 16 UXGA views on this
// 2-core machine, most of it the per-pixel, per-view loop; it runs on `threads` threads.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/mesh.h"
#include "core/status.h"
#include "reconstruct/gaze/face_area.h"
#include "reconstruct/gaze/face_frame.h"

namespace ensemble::gaze {

struct FrontalImageOptions {
  // The super-resolution: output pixels per millimetre on the face's y–z plane. The UXGA ring
  // at 3 m sees about 0.35 px/mm, so 2 px/mm is a 5.7× magnification; the iris locator wants
  // the iris (5.75 mm radius) at 3–16 px. 4 px/mm gave the same gaze over the handshake at four
  // times the cost (reconstruct/gaze/README.md).
  double pixels_per_mm = 2;
  // The window on the face frame's y–z plane, in millimetres: its size and its centre.
  double width_mm = 140;
  double height_mm = 160;
  double centre_y_mm = 0;
  double centre_z_mm = 0;
  // Only surface points with face-frame x in [−slab_behind_mm, +slab_front_mm] are imaged: a
  // hand or another actor in front of the face (but part of `surface`) is not the face.
  double slab_front_mm = 80;
  double slab_behind_mm = 120;

  // A view paints a surface point when its ray meets the surface within this angle of the
  // normal, the point is not hidden from it, and it lands on its image.
  double max_obliquity_deg = 70;
  // A pixel is painted when at least this many views see its point, else it is a hole.
  int min_views = 1;
  // The weight of a view: (f / distance) · cos^p(obliquity): resolution on the surface, and a
  // preference for frontal views (their projection error is least magnified).
  double obliquity_power = 2;
  // Visibility: a point is hidden from a view when the view's z-buffer (of surface and
  // occluders) holds something nearer than the point by more than this plus the depth the
  // surface's slope spans over 1.5 of the view's pixels. Set test_occlusion false to skip it
  // (for a test that shows what occlusion would do).
  double occlusion_tolerance_mm = 5;
  bool test_occlusion = true;

  // Holes (surface no view paints, and the window outside the surface) are filled by push-pull
  // interpolation of the painted pixels when within max_fill_distance_mm of one; the rest stay
  // black (state kEmpty).
  bool fill_holes = true;
  double max_fill_distance_mm = 15;

  // Fewer than this fraction of the window's surface pixels painted is an error (no frontal
  // image is made up from too few views), in [0, 1].
  double min_coverage = 0.2;

  int threads = 0;  // 0: one per core

  // What is wrong and how to fix it; Ok when every option is in range.
  Status Validate() const;
};

// Where an output pixel's colour comes from.
enum class FrontalPixelState : std::uint8_t {
  kEmpty = 0,    // no colour (black): no surface and no painted pixel near, or filling is off
  kFilled = 1,   // interpolated from painted pixels near it (a hole)
  kPainted = 2,  // blended from the views that see its surface point
};

struct FrontalImageStats {
  int surface_pixels = 0;  // pixels whose ray meets the surface (in the slab)
  int painted_pixels = 0;  // surface pixels at least min_views views see
  int filled_pixels = 0;   // holes filled (on or off the surface)
  double coverage = 0;     // painted_pixels / surface_pixels
  double mean_views = 0;   // views blended per painted pixel
  // Per input view: the painted pixels it contributed to (0 for a view that sees nothing of the
  // face: behind it, too oblique, occluded or off its image).
  std::vector<int> pixels_per_view;
  int views_used = 0;  // views with at least one pixel
};

struct FrontalImage {
  cv::Mat image;        // CV_8UC3 RGB, rows × cols = height_px × width_px
  cv::Mat x_in_face_m;  // CV_32FC1: face-frame x of the surface point; NaN where there is none
  cv::Mat state;        // CV_8UC1: FrontalPixelState
  cv::Mat view_count;   // CV_8UC1: the views blended into each painted pixel
  FrontalImageStats stats;

  FaceFrame face;
  double pixels_per_m = 4000;
  double left_m = -0.07;  // face-frame y of the window's left edge (u = −0.5)
  double top_m = 0.08;    // face-frame z of the window's top edge (v = −0.5)

  int width_px() const { return image.cols; }
  int height_px() const { return image.rows; }
  // The pixel (u, v) at which the face-frame point (y, z) appears (any x: orthographic).
  Eigen::Vector2d PixelFromFace(double y_m, double z_m) const {
    return {(y_m - left_m) * pixels_per_m - 0.5, (top_m - z_m) * pixels_per_m - 0.5};
  }
  Eigen::Vector2d PixelFromFace(const Eigen::Vector3d& p_in_face) const {
    return PixelFromFace(p_in_face.y(), p_in_face.z());
  }
  Eigen::Vector2d PixelFromWorld(const Eigen::Vector3d& p_in_world) const {
    return PixelFromFace(face.world_from_face.Inverse() * p_in_world);
  }
  // The face-frame (y, z) of pixel (u, v) (fractional pixels allowed).
  Eigen::Vector2d FaceFromPixel(double u, double v) const {
    return {left_m + (u + 0.5) / pixels_per_m, top_m - (v + 0.5) / pixels_per_m};
  }
  // The surface point (face frame, metres) imaged at the nearest pixel; nullopt off the image
  // or where no surface was hit.
  std::optional<Eigen::Vector3d> SurfacePointInFace(double u, double v) const;
  std::optional<Eigen::Vector3d> SurfacePointInWorld(double u, double v) const;
};

// Renders the frontal face image of `surface` (the face surface M_c, or any mesh that contains
// the face, world frame, counter-clockwise outward faces) in the face frame `face`, from the
// calibrated `views` (CV_8UC3 RGB or CV_8UC1 grey). `occluders` (optional, e.g. the frame's whole
// mesh) also hide the face from views; the surface always does.
// Errors: invalid options, no views, a view without pixels, a surface with no faces
// (InvalidArgument); no surface in the window (NotFound: the face frame or window is wrong);
// less than min_coverage of the surface painted (FailedPrecondition: no view sees the face).
Result<FrontalImage> RenderFrontalImage(const TriangleMesh& surface, const FaceFrame& face,
                                        const std::vector<GazeView>& views,
                                        const FrontalImageOptions& options,
                                        const TriangleMesh* occluders = nullptr);

}  // namespace ensemble::gaze
