// Silhouette extraction: a per-camera background model learned from a clip of the empty studio,
// and the foreground of every later frame of that camera as a SilhouetteMask.
//
// Three ways to tell an actor from the background (SilhouetteMethod):
//   kStatistical  per pixel and channel, the background's mean colour and noise σ, learned from
//                 the empty clip; a frame's pixel is compared with them by brightness and
//                 colour distortion (Horprasert, Harwood and Davis, "A statistical approach for
//                 real-time robust background subtraction and shadow detection", ICCV FRAME-RATE
//                 workshop 1999): α, the brightness of the pixel relative to the background
//                 along the background's colour direction, and CD, its distance from that
//                 direction, both in units of the pixel's noise. A pixel that is only darker
//                 (a shadow) or brighter (a highlight) than the background, with the same
//                 chromaticity, is background; one whose colour differs beyond the noise, or
//                 whose brightness falls outside [shadow_min_brightness, highlight_max_brightness]
//                 of the background's, is foreground.
//   kChromaKey    for a green backdrop: pixels whose learned background is clearly green (green
//                 above both red and blue by key_min_greenness_dn) are keyed, i.e. background
//                 while the frame keeps at least key_fraction of the background's greenness,
//                 whatever the brightness (shadows and light changes on the screen do not
//                 matter); every other pixel (the floor, the lighting grid) is tested as in
//                 kStatistical. The simulated studio's floor stays grey under a green backdrop.
//   kMog2         OpenCV's adaptive Gaussian mixture (cv::BackgroundSubtractorMOG2, Zivkovic
//                 2004), trained on the empty clip and then applied without learning, its shadow
//                 label counted as background.
// Each method's raw foreground is then cleaned up: a morphological opening (removes isolated
// noise pixels), a closing (bridges cracks), removal of small foreground components and filling
// of small holes. The cleaned mask is the silhouette.
//
// Input frames may be in any PixelFormat of core/image.h; RGB8 is used as it is. Bayer mosaics
// are demosaiced (OpenCV's bilinear demosaicing, in cache-sized strips fused with the test),
// with two refinements:
//   - coarse to fine (kStatistical, kChromaKey): each 2×2 cell is first tested on its own four
//     samples, without demosaicing; only the pixels of cells at the edge of the cells'
//     silhouette are demosaiced and tested one by one;
//   - the demosaicing rim: interpolation gives the background pixels next to an actor some of
//     the actor's colour, a one-pixel rim around every silhouette (IoU 0.97 instead of 0.99 on
//     the simulated studio); an edge pixel whose own sample matches the background is
//     background (edge_sample_sigma; every method).
// Mono8 has no chromaticity, so kStatistical and kChromaKey fall back to a brightness test
// (foreground where the brightness leaves the noise band) and cannot suppress shadows.
//
// Cost, 1600×1200 BayerGR8 on one core of the 2-core development machine: about 6 ms per frame
// for kStatistical and kChromaKey, 50 ms for kMog2 (bench/reconstruct/silhouette_bench.cc).
// Memory per camera: 15 bytes per pixel for kStatistical (17 for kChromaKey); kMog2 keeps its
// training frames and OpenCV's mixture (about 100 bytes per pixel and instance).
//
// Model file (Write / Read), little-endian binary, checked by CRC-32C:
//   "ENSBGM01"  u32 header bytes  header (JSON: method, format, size, options, frames learned)
//   the model (kStatistical / kChromaKey: u16 planes per pixel and, for Bayer, per cell, see
//   silhouette.cc; kMog2: the training frames, since OpenCV's MOG2 exposes no way to save its
//   mixture: Read learns it again)
//   u32 CRC-32C of everything before it.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/image.h"
#include "core/status.h"
#include "reconstruct/silhouette_mask.h"

namespace ensemble::reconstruct {

enum class SilhouetteMethod { kStatistical, kChromaKey, kMog2 };

// "statistical", "chroma_key", "mog2": for the command line and config files.
std::string_view SilhouetteMethodName(SilhouetteMethod method);
std::optional<SilhouetteMethod> SilhouetteMethodFromName(std::string_view name);
std::string SilhouetteMethodNames();  // "statistical, chroma_key, mog2"

struct SilhouetteOptions {
  SilhouetteMethod method = SilhouetteMethod::kStatistical;

  // ---- kStatistical (and kChromaKey's pixels that are not keyed) ----
  // A pixel whose colour distortion CD exceeds this many noise σ is foreground. With pure
  // noise CD² follows a χ² with 2 degrees of freedom: at 3.5 σ, 2 pixels in 1000 exceed it
  // (the opening removes those, they are isolated).
  double chroma_threshold_sigma = 3.5;
  // A brightness change α − 1 within this many noise σ is noise, whatever its size relative to
  // the shadow and highlight bounds.
  double brightness_threshold_sigma = 4.0;
  // Shadow and highlight suppression: with the background's chromaticity, a pixel with a
  // brightness from shadow_min_brightness to highlight_max_brightness times the background's
  // (in the camera's 8-bit values) is a shadow or highlight, i.e. background. Darker or brighter
  // pixels are foreground. 1 and 1 turn the suppression off. The default accepts the soft
  // shadows of a diffusely lit studio (down to 90 % of the background's value, about 80 % of its
  // light for a gamma 2.2 sensor) and keeps skin and light-grey clothing in front of a grey
  // backdrop in the foreground: at 0.8 they pass as shadows, and the holes they leave cost the
  // simulated studio's hull 1 % IoU (0.899 instead of 0.909). A studio with harder floor
  // shadows lowers it; the hull then keeps such a shadow as a layer on the floor.
  double shadow_min_brightness = 0.9;
  double highlight_max_brightness = 1.15;
  // Floor of the learned per-pixel noise σ, in 8-bit values (a pixel that never changed in the
  // clip still has quantization noise).
  double min_noise_dn = 0.75;
  // The per-pixel noise variance is averaged over a (2r+1)² neighbourhood: a clip of a few
  // frames gives a poor per-pixel estimate, and sensor noise varies slowly across the image.
  int noise_smoothing_radius_px = 2;
  // Bayer frames: demosaicing spreads an actor's colour one pixel out into the background. An
  // edge pixel of the raw foreground whose own sample (the one channel it measured) is within
  // this many σ of the background's is background. 0: off.
  double edge_sample_sigma = 3.0;
  // Bayer frames: test each 2×2 cell on its own four samples first, and single pixels only in
  // the cells at the edge of the cells' silhouette (about a quarter of the work; the result
  // differs from testing every pixel only by specks and pinholes the clean-up removes anyway).
  bool coarse_to_fine = true;

  // ---- kChromaKey ----
  // Background pixels whose green exceeds both red and blue by at least this (8-bit values)
  // are keyed.
  double key_min_greenness_dn = 30.0;
  // A keyed pixel stays background while its greenness (green − max(red, blue)) is at least
  // this fraction of the background's.
  double key_fraction = 0.5;

  // ---- kMog2 (OpenCV's parameters) ----
  int mog2_history = 500;
  double mog2_var_threshold = 16.0;  // squared Mahalanobis distance to a background mode
  // OpenCV's shadow label (its test is Horprasert's too, down to shadow_min_brightness).
  bool mog2_detect_shadows = true;
  // OpenCV's MOG2 cannot be used from two threads at once: the model keeps this many trained
  // copies, and concurrent Extract calls beyond it wait for a free one.
  int mog2_instances = 2;

  // ---- Clean-up (every method) ----
  int open_radius_px = 1;      // 0: no opening
  int close_radius_px = 1;     // 0: no closing
  int min_component_px = 150;  // smaller foreground components (8-connected) are removed
  int max_hole_px = 150;       // background holes (4-connected) up to this size are filled

  // ---- Learning ----
  // An empty-clip frame is rejected as not empty when more than this fraction of its 2×2 cells
  // differ from the clip's per-cell median brightness by more than not_empty_threshold_dn.
  double not_empty_max_fraction = 0.002;
  double not_empty_threshold_dn = 25.0;

  Status Validate() const;
};

// One camera's background. Copies are cheap and share the learned data (read-only; a kMog2
// model's trained instances are shared too and lent out one call at a time).
class BackgroundModel {
 public:
  BackgroundModel();
  ~BackgroundModel();
  BackgroundModel(const BackgroundModel&);
  BackgroundModel& operator=(const BackgroundModel&);
  BackgroundModel(BackgroundModel&&) noexcept;
  BackgroundModel& operator=(BackgroundModel&&) noexcept;

  // Learns from frames of the empty studio seen by one camera (at least 3, all of one size and
  // format; 10 or more give a good noise estimate). Fails, naming the frames, when some of them
  // are not empty (something moved through the studio) or are of different sizes or formats.
  // A person who stood still through the whole clip cannot be told from the background.
  static Result<BackgroundModel> Learn(const std::vector<Image>& empty_frames,
                                       const SilhouetteOptions& options);

  // The silhouette of `frame`, which must have the model's size and format. Thread-safe:
  // concurrent calls on one model (or its copies) are allowed.
  Result<SilhouetteMask> Extract(const Image& frame) const;

  Status Write(const std::string& path) const;
  static Result<BackgroundModel> Read(const std::string& path);

  const SilhouetteOptions& options() const;
  int width_px() const;
  int height_px() const;
  PixelFormat format() const;
  int frames_learned() const;
  bool empty() const { return data_ == nullptr; }

  // For the kStatistical / kChromaKey models: the learned mean colour (RGB8) and noise σ per
  // channel (8-bit values, CV_32FC3), for inspection and tests. Empty for kMog2.
  cv::Mat MeanRgb() const;
  cv::Mat NoiseSigma() const;

  struct Data;  // the learned model, defined in silhouette.cc

 private:
  explicit BackgroundModel(std::shared_ptr<const Data> data);
  std::shared_ptr<const Data> data_;
};

// The clean-up every method applies, on its own: `mask` (CV_8UC1, non-zero foreground) is
// opened, closed, rid of small components and small holes, in place.
void CleanUpSilhouette(const SilhouetteOptions& options, cv::Mat& mask);

}  // namespace ensemble::reconstruct
