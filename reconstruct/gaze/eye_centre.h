// The iris centre in an eye region of the virtual frontal face image (the paper's Section 3.3,
// "2D iris centre qc"), found without any learned model.
//
// The paper detects the iris with Kawaguchi et al.'s Hough transform and separability filter and
// the eye corners with an AAM; both need trained data. This locator needs none. It looks for the
// dark disc of the iris (and, inside it, the darker pupil) in three steps:
//
//   1. Seeds: Timm and Barth's means of gradients ("Accurate eye centre localisation by means of
//      gradients", VISAPP 2011). At each candidate centre c, the objective is the mean over the
//      strong image gradients g_i (at x_i) of max(0, d_i · ĝ_i)², d_i the unit vector from c to
//      x_i, weighted by the darkness of the smoothed image at c (its inversion): the centre of a
//      dark disc is where the most edge normals point away from. Only gradients at a distance of
//      [0.5 · min_radius_px, 1.5 · max_radius_px] from c vote, so far edges (brows, hair) do not.
//      It runs on a copy scaled so that max_radius_px is at most 16 px; its three best separated
//      local maxima are the seeds.
//   2. Radius: at a seed, the mean radial derivative of the smoothed image over the rays as a
//      function of the radius (a ring-shaped edge detector, the radial profile of Fukui's
//      circular separability filter). Its four strongest peaks are the candidate dark-to-bright
//      boundaries (the limbus, the pupil's edge, a highlight's, a lid's); each is fitted as in
//      step 3 and kept if credible (see Confidence); the iris is the largest credible disc among
//      concentric ones, else the best supported.
//   3. Sub-pixel circle: along each ray, the strongest dark-to-bright edge near that radius, to a
//      fraction of a pixel by a parabola through the derivative samples (Starburst-like: Li,
//      Winfield and Parkhurst, CVPR workshops 2005); a RANSAC circle through those edge points,
//      refined by geometric least squares on its inliers, rays cast again from the refined
//      centre, twice. Rays that cross an occluding eyelid or the skin around the eyeball opening
//      find edges off the circle: RANSAC leaves them out, so an iris whose outline is mostly
//      visible keeps an unbiased centre (but see Weakness).
//
// Then the pupil: the same fit, from the iris centre, for a dark disc of 0.25–0.7 iris radii,
// on a copy whose bright spots smaller than a quarter of the iris radius (corneal highlights)
// are removed by a grey opening; it must be concentric, have 60 % edge support and half the
// iris's contrast floor. The centre returned is the pupil's fitted centre when the pupil is
// resolved (radius at least min_pupil_radius_px), else the limbus circle's. Why:
// the pupil is concentric with the iris, its edge is sharper (black against the iris), it is the
// part of the iris least covered by lids, and — in the simulated studio, where the iris is a cap
// of a 12 mm eyeball at a polar angle of 0.5 rad, the pupil one of 0.2 rad — the pupil's outline
// sits 0.24 mm behind the eyeball's surface point on the gaze ray, the limbus 1.47 mm behind it:
// seen from a frontal camera with the eye turned by α, the limbus ellipse's centre is 1.47 ·
// sin α mm off the gaze point (eyeball centre + 12 mm · gaze), the pupil's only 0.24 · sin α mm.
// The eyeball model of Eq. 19 wants that gaze point.
//
// Why this and not another no-model method. Measured (tests/gaze/eye_centre_test.cc, 400
// regions drawn the way the simulator shades an eye, iris radius 4–12 px, partly behind lids,
// with highlights, blur and noise): Timm and Barth alone is only about pixel-accurate (median
// 0.74 px, p95 2.9 px: the argmax of a grid, pulled by occluded arcs and highlights); the
// robust circle fit to sub-pixel edges gives median 0.17 px, p95 0.70 px. Argued, not
// measured: a dark blob's centroid or a separability maximum uses the whole visible area, so
// it is pulled towards the visible part of a disc that the lids or the opening cut, and the
// simulator's eyeball opening cuts the iris in most gaze directions. On eyes rendered by
// the simulator (tests/gaze/eye_centre_render_test.cc), against the gaze point: median 0.17 px,
// p95 1.3 px at 1.4 px/mm; median 0.28 px, p95 0.36 px at 3 px/mm.
//
// Weakness: the simulator's eyeball opening lies about 4 mm towards the outer corner of the eye,
// so an eye turned medially by more than about 0.1 rad has its limbus and then its pupil cut by
// the skin. The visible dark region is then a lens (iris ∩ opening), and the locator fits a
// circle to it with high confidence but 2–5 px (at 1.4 px/mm) off the gaze point. Lids cutting
// the iris from above and below are handled (RANSAC drops their edges); a cut through the pupil
// is not. A fit that modelled the occluding contour (or an ellipse for the foreshortened limbus)
// would be the next step.
//
// Confidence in [0, 1]: the geometric mean of three terms, each 0 at its floor and 1 well above
// it: the fraction of rays whose edge lies on the fitted circle (floor min_edge_support), the
// disc's darkness against the ring just outside it on those rays (floor min_contrast, and
// min_contrast_noise_sigmas of the noise), and Fukui's separability of disc and ring (floor
// min_separability); and the disc must be dark throughout (80 % of it nearer its own mean than
// the ring's). Below min_confidence it is 0: it is 0 — and then `found()` is false, the centre is
// NaN and the radii 0 — whenever there is no credible dark disc: a uniform region, noise, a closed
// eye, a region too small for a disc of min_radius_px. It never makes up an answer.
#pragma once

#include <limits>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "core/status.h"

namespace ensemble::gaze {

struct IrisLocatorOptions {
  // The iris radius to look for, in pixels of the eye region. The defaults come from the
  // simulated studio: the iris radius is 12 mm · sin 0.5 = 5.75 mm (a human one is 5.3–6.5 mm);
  // the UXGA ring at 3 m sees 0.35 px/mm, and the virtual frontal face image renders the face
  // 2–4× finer (super-resolution), 0.7–1.4 px/mm, so the iris is 4–8 px; [3, 16] px leaves a
  // factor of 2 either way. At another scale use ForScale().
  double min_radius_px = 3.0;
  double max_radius_px = 16.0;
  // The pupil is used for the centre only when its radius is at least this (a smaller one is a
  // blur); 0 < value.
  double min_pupil_radius_px = 2.0;
  bool use_pupil = true;
  // How much darker (8-bit grey levels; a float image is read as 0..255) the disc must be than
  // the ring just outside it. The simulated iris (albedo about 0.16 against 0.72 for the sclera
  // and 0.5–0.7 for the photographed skin) is 80–120 levels darker than the sclera and 50–90
  // darker than the skin; skin texture makes blobs 10–25 levels dark.
  double min_contrast = 30.0;
  // Fukui's separability of the disc from the ring just outside it (between-class over total
  // variance of the grey levels, the two weighted equally), in [0, 1): the simulator's iris,
  // whose albedo varies by ±40 % and holds the black pupil, gives 0.5–0.8 against the sclera or
  // the skin; a lash line under skin 0.5–0.7, blurred noise 0.3–0.6.
  double min_separability = 0.4;
  // The contrast must also exceed this many σ of the region's noise (estimated from the
  // differences of neighbouring pixels), as seen through the edge-measuring blur.
  double min_contrast_noise_sigmas = 5.0;
  // The fraction of rays whose edge lies on the fitted circle, in (0, 1). An open eye shows
  // more than half its limbus (0.7–1 in the tests); a closed eye's lid line gives 0.4–0.5.
  double min_edge_support = 0.5;
  // Each criterion above is a floor; their combination, the confidence (see the file comment),
  // must reach this too, in [0, 1): a disc that only just passes every floor is not credible.
  // Open eyes in the tests score 0.8–1; a skin blob above a lash line about 0.35.
  double min_confidence = 0.5;
  // Rays cast from a centre; at least 16.
  int ray_count = 72;

  // Options for an image at `px_per_mm`, for an iris of `iris_radius_mm`: radii from 0.6× to
  // 1.4× the expected radius (foreshortening, lids and people's spread), the pupil at least
  // 2 px. E.g. ForScale(10) looks for radii of 35–80 px.
  static IrisLocatorOptions ForScale(double px_per_mm, double iris_radius_mm = 5.75);

  // What is wrong and how to fix it; Ok when every option is in range.
  Status Validate() const;
};

struct IrisEstimate {
  // The iris centre in pixels of the region (pixel centres at integers, x right, y down); NaN
  // when nothing was found.
  Eigen::Vector2d centre_px = Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
  double radius_px = 0;        // the limbus circle's radius; 0 when nothing was found
  double pupil_radius_px = 0;  // the pupil's when it was resolved, else 0
  double confidence = 0;       // in [0, 1]; 0: no credible dark disc (see the file comment)
  // What the confidence was made of, for a reader: the fraction of rays on the circle, the
  // disc's contrast (grey levels) and its separability.
  double edge_support = 0;
  double contrast = 0;
  double separability = 0;

  bool found() const { return confidence > 0; }
};

// Finds the iris in `eye_region`: CV_8UC1, CV_8UC3 (BGR) or CV_32FC1 (0..255), any size. An empty
// image, another type or invalid options are an InvalidArgument error; a region where no dark
// disc of the options' radii can be found (too small, uniform, noise, a closed eye) is a result
// with confidence 0. Cost on one core of the development machine: about 8 ms for a 64×48
// region at the default options, 50 ms for 300×220 at ForScale(10).
Result<IrisEstimate> LocateIrisCentre(const cv::Mat& eye_region,
                                      const IrisLocatorOptions& options = {});

}  // namespace ensemble::gaze
