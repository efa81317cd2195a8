// The simulated studio's renderer: a ray caster over the analytic parts, through each camera's
// exact lens model, followed by the sensor (colour response, vignetting, noise, Bayer mosaic).
//
// Every pixel is decided by the one ray through its centre, so the label image (which part of
// which actor, or background) is exactly the foreground of the rendered image; only planar
// boards are supersampled (4×4), for sub-pixel accurate corners. Noise is a hash of (seed,
// camera, frame, pixel): the same inputs give bit-identical images on any number of threads.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "core/calibration_io.h"
#include "core/image.h"
#include "core/parallel.h"
#include "simulators/primitives.h"
#include "simulators/textures.h"

namespace ensemble::sim {

enum class Backdrop { kUniform, kChromaGreen };

// How one camera's sensor and optics respond, against an ideal camera.
struct ColorResponse {
  Eigen::Vector3f gain = Eigen::Vector3f::Ones();     // per channel, linear
  Eigen::Matrix3f mix = Eigen::Matrix3f::Identity();  // channel crosstalk, applied first
  float gamma = 2.2f;                                 // output = linear^(1/gamma)
  float vignetting = 0.0f;  // relative light loss at the image corner (0..0.8), cos⁴-like
};

struct Light {
  Eigen::Vector3d direction_to_light = Eigen::Vector3d(0.2, 0.1, 1.0).normalized();
  float intensity = 0.45f;
};

struct LookOptions {
  // Lambertian lighting: ambient plus directional lights (the studio's light grid).
  float ambient = 0.5f;
  Light key;
  Light fill{Eigen::Vector3d(-0.3, -0.6, 0.4).normalized(), 0.2f};
  Backdrop backdrop = Backdrop::kUniform;
  double backdrop_radius_m = 4.5;
  double backdrop_height_m = 3.5;
  float exposure = 1.0f;       // linear radiance scale before the sensor curve
  float read_noise_dn = 1.0f;  // σ of the additive noise, in 8-bit digital numbers
  float shot_noise = 0.015f;   // σ grows by this fraction of the signal
  std::uint32_t seed = 1;
};

// The label of a pixel: 0 for background, else owner * 32 + part (A's parts 1..31, B's 33..63,
// props 64+).
constexpr std::uint8_t LabelOf(std::uint8_t owner, std::uint8_t part) {
  return static_cast<std::uint8_t>(owner * 32 + part);
}

struct Textures {
  Texture face;
  FaceTextureLayout face_layout;
  std::vector<Texture> boards;  // indexed by Material::texture_id
};

class Renderer {
 public:
  // Precomputes every camera's per-pixel rays and the static background.
  Renderer(const StudioCalibration& calibration, std::vector<ColorResponse> responses,
           LookOptions look, std::shared_ptr<const Textures> textures);
  ~Renderer();

  int camera_count() const;

  // Renders camera `camera_index` at frame `frame_index` (for the noise) into `image` (in
  // `format`) and, when given, `labels` (one byte per pixel). With `roi`, only the pixels in
  // [x0, x1) × [y0, y1) are rendered (the rest stay zero): for tests that look at one part.
  struct PixelRect {
    int x0, y0, x1, y1;
  };
  void Render(int camera_index, const std::vector<Primitive>& primitives, std::int64_t frame_index,
              PixelFormat format, Image* image, std::vector<std::uint8_t>* labels,
              const PixelRect* roi = nullptr) const;

 private:
  struct CameraData;
  std::vector<std::unique_ptr<CameraData>> cameras_;
  LookOptions look_;
  std::shared_ptr<const Textures> textures_;
};

using ensemble::ParallelFor;  // core/parallel.h

}  // namespace ensemble::sim
