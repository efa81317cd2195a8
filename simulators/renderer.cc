#include "simulators/renderer.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <thread>

namespace ensemble::sim {

namespace {

constexpr int kTile = 16;
constexpr int kGammaLutSize = 4096;

inline std::uint32_t Pcg(std::uint32_t v) {
  const std::uint32_t state = v * 747796405u + 2891336453u;
  const std::uint32_t word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
  return (word >> 22u) ^ word;
}

// An approximately standard normal value from 32 random bits (sum of four bytes).
inline float Gaussian(std::uint32_t h) {
  const int sum = static_cast<int>(h & 255u) + static_cast<int>((h >> 8) & 255u) +
                  static_cast<int>((h >> 16) & 255u) + static_cast<int>(h >> 24);
  return static_cast<float>(sum - 510) * (1.0f / 147.8f);
}

inline float Hash3(int x, int y, int z, std::uint32_t seed) {
  const std::uint32_t h =
      Pcg(static_cast<std::uint32_t>(x) * 73856093u ^ static_cast<std::uint32_t>(y) * 19349663u ^
          static_cast<std::uint32_t>(z) * 83492791u ^ seed);
  return static_cast<float>(h & 0xffffff) * (1.0f / 16777216.0f);
}

// Trilinear value noise in [0, 1) on the integer lattice.
float ValueNoise(const Eigen::Vector3d& p, std::uint32_t seed) {
  const double fx = std::floor(p.x()), fy = std::floor(p.y()), fz = std::floor(p.z());
  const int x = static_cast<int>(fx), y = static_cast<int>(fy), z = static_cast<int>(fz);
  auto smooth = [](double t) { return static_cast<float>(t * t * (3 - 2 * t)); };
  const float u = smooth(p.x() - fx), v = smooth(p.y() - fy), w = smooth(p.z() - fz);
  float result = 0;
  for (int c = 0; c < 8; ++c) {
    const int dx = c & 1, dy = (c >> 1) & 1, dz = (c >> 2) & 1;
    const float weight = (dx ? u : 1 - u) * (dy ? v : 1 - v) * (dz ? w : 1 - w);
    result += weight * Hash3(x + dx, y + dy, z + dz, seed);
  }
  return result;
}

float Irradiance(const Eigen::Vector3d& n, const LookOptions& look) {
  return look.ambient +
         look.key.intensity *
             static_cast<float>(std::max(0.0, n.dot(look.key.direction_to_light))) +
         look.fill.intensity *
             static_cast<float>(std::max(0.0, n.dot(look.fill.direction_to_light)));
}

Eigen::Vector3f Albedo(const Primitive& prim, const Hit& hit, const Textures& tex) {
  const Material& m = prim.material;
  const Eigen::Vector3d& p = hit.point_in_local;
  switch (m.kind) {
    case MaterialKind::kCloth: {
      const float coarse = ValueNoise(p * 18.0, m.pattern_seed);
      const float fine = ValueNoise(p * 90.0, m.pattern_seed + 7);
      return m.albedo * (0.7f + 0.45f * coarse + 0.2f * fine);
    }
    case MaterialKind::kSkin:
      return m.albedo * (0.92f + 0.16f * ValueNoise(p * 60.0, m.pattern_seed));
    case MaterialKind::kFace: {
      const FaceTextureLayout& f = tex.face_layout;
      const Eigen::Vector3f hair = tex.face.empty() ? Eigen::Vector3f(0.2f, 0.12f, 0.06f)
                                                    : tex.face.Sample(f.hair_u, f.hair_v);
      const Eigen::Vector3f hair_textured =
          hair * (0.75f + 0.5f * ValueNoise(p * 150.0, m.pattern_seed));
      if (tex.face.empty()) return hair_textured;
      // Orthographic projection of the front of the head onto the photograph.
      const float u = f.eye_midpoint_u + static_cast<float>(p.y()) / f.metres_per_px;
      const float v = f.eye_midpoint_v - static_cast<float>(p.z() - 0.03) / f.metres_per_px;
      const double front = std::clamp((p.x() + 0.01) / 0.04, 0.0, 1.0);
      const float w = static_cast<float>(front * front * (3 - 2 * front));
      return w * tex.face.Sample(u, v) + (1 - w) * hair_textured;
    }
    case MaterialKind::kEye: {
      const double c = p.normalized().dot(prim.eye_gaze_in_local);
      const double angle = std::acos(std::clamp(c, -1.0, 1.0));
      // Pupil 2.4 mm, iris 5.75 mm, a dark limbal ring, then the sclera.
      if (angle < 0.2) return {0.02f, 0.02f, 0.02f};
      if (angle < 0.5) {
        const float streak =
            ValueNoise(Eigen::Vector3d(p.x() * 2000, p.y() * 2000, angle * 30), m.pattern_seed);
        return m.albedo * (0.6f + 0.8f * streak);
      }
      if (angle < 0.56) return m.albedo * 0.35f;
      return {0.72f, 0.68f, 0.64f};
    }
    case MaterialKind::kMetal: return m.albedo;
    case MaterialKind::kBoard: {
      if (m.texture_id < 0 || m.texture_id >= static_cast<int>(tex.boards.size()) ||
          p.z() > -prim.size.z() * 0.5) {
        return {0.4f, 0.4f, 0.4f};  // the back and the edges (the printed face is local -z)
      }
      const Texture& t = tex.boards[m.texture_id];
      const float u =
          static_cast<float>((p.x() + prim.size.x()) / (2 * prim.size.x()) * t.width_px - 0.5);
      const float v =
          static_cast<float>((p.y() + prim.size.y()) / (2 * prim.size.y()) * t.height_px - 0.5);
      return t.Sample(u, v);
    }
  }
  return m.albedo;
}

Eigen::Vector3f Shade(const Primitive& prim, const Hit& hit, const Eigen::Vector3d& dir,
                      const Textures& tex, const LookOptions& look) {
  Eigen::Vector3d n = hit.normal_in_world;
  if (n.dot(dir) > 0) n = -n;
  // Boards are lit evenly (a calibration target is lit for detection); bodies are shaded.
  const float irradiance = prim.material.kind == MaterialKind::kBoard ? 1.0f : Irradiance(n, look);
  Eigen::Vector3f color = Albedo(prim, hit, tex) * irradiance;
  if (prim.material.kind == MaterialKind::kMetal) {
    const Eigen::Vector3d reflected = dir - 2 * dir.dot(n) * n;
    color += Eigen::Vector3f::Constant(static_cast<float>(
        0.6 * std::pow(std::max(0.0, reflected.dot(look.key.direction_to_light)), 20)));
  }
  return color;
}

}  // namespace

struct Renderer::CameraData {
  Camera camera;
  ColorResponse response;
  int width = 0, height = 0, tiles_x = 0, tiles_y = 0;
  Eigen::Vector3d centre_in_world;
  std::vector<Eigen::Vector3f> dir_in_world;  // unit ray per pixel
  std::vector<Eigen::Vector3f> bg_radiance;   // linear RGB per pixel
  std::vector<Eigen::Vector4f> tile_bounds;   // normalized-coordinate box: x0, x1, y0, y1
  std::array<float, kGammaLutSize + 1> gamma_lut{};
  float corner_r2 = 1;
};

namespace {

Eigen::Vector3f BackgroundRadiance(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                                   const LookOptions& look) {
  const double radius = look.backdrop_radius_m;
  if (d.z() < 0) {
    const double t = -o.z() / d.z();
    const Eigen::Vector3d p = o + t * d;
    if (p.head<2>().norm() < radius) {
      const float n = ValueNoise(p * 4.0, 991) * 0.5f + ValueNoise(p * 25.0, 992) * 0.5f;
      return Eigen::Vector3f(0.33f, 0.32f, 0.31f) * (0.85f + 0.3f * n) *
             Irradiance(Eigen::Vector3d::UnitZ(), look);
    }
  }
  // The backdrop cylinder around the studio, and the dark grid above it.
  const double a = d.head<2>().squaredNorm();
  const double b = o.head<2>().dot(d.head<2>());
  const double c = o.head<2>().squaredNorm() - radius * radius;
  const double t = a > 1e-12 ? (-b + std::sqrt(std::max(0.0, b * b - a * c))) / a : 1e9;
  const double z = o.z() + t * d.z();
  if (z > look.backdrop_height_m) return {0.04f, 0.04f, 0.045f};
  const Eigen::Vector3f cloth = look.backdrop == Backdrop::kChromaGreen
                                    ? Eigen::Vector3f(0.07f, 0.42f, 0.1f)
                                    : Eigen::Vector3f(0.55f, 0.55f, 0.56f);
  const Eigen::Vector3d p = o + t * d;
  return cloth * (0.95f + 0.1f * ValueNoise(p * 3.0, 993)) * 0.9f;
}

}  // namespace

Renderer::Renderer(const StudioCalibration& calibration, std::vector<ColorResponse> responses,
                   LookOptions look, std::shared_ptr<const Textures> textures)
    : look_(look), textures_(std::move(textures)) {
  const int n = static_cast<int>(calibration.cameras.size());
  ENSEMBLE_CHECK(responses.empty() || static_cast<int>(responses.size()) == n,
                 "one response per camera");
  cameras_.resize(n);
  ParallelFor(n, 0, [&](int i) {
    auto data = std::make_unique<CameraData>();
    data->camera = calibration.cameras[i];
    data->response = responses.empty() ? ColorResponse() : responses[i];
    const Intrinsics& in = data->camera.intrinsics;
    data->width = in.width_px;
    data->height = in.height_px;
    data->tiles_x = (in.width_px + kTile - 1) / kTile;
    data->tiles_y = (in.height_px + kTile - 1) / kTile;
    data->centre_in_world = data->camera.CentreInWorld();
    const Eigen::Matrix3d world_from_cam = data->camera.cam_from_world.RotationMatrix().transpose();
    const std::size_t pixels = static_cast<std::size_t>(in.width_px) * in.height_px;
    data->dir_in_world.resize(pixels);
    data->bg_radiance.resize(pixels);
    data->tile_bounds.assign(static_cast<std::size_t>(data->tiles_x) * data->tiles_y,
                             Eigen::Vector4f(1e9f, -1e9f, 1e9f, -1e9f));
    const Distortion& dist = in.distortion;
    for (int y = 0; y < in.height_px; ++y) {
      // Newton from the previous pixel's solution: one or two steps per pixel.
      Eigen::Vector2d u((0 - in.cx) / in.fx, (y - in.cy) / in.fy);
      for (int x = 0; x < in.width_px; ++x) {
        const Eigen::Vector2d target((x - in.cx) / in.fx, (y - in.cy) / in.fy);
        if (x == 0) u = dist.Undistort(target).value_or(target);
        for (int it = 0; it < 8; ++it) {
          const Eigen::Vector2d r = dist.Distort(u) - target;
          if (r.squaredNorm() < 1e-26) break;
          u -= dist.DistortJacobian(u).inverse() * r;
        }
        const Eigen::Vector3d dir =
            (world_from_cam * Eigen::Vector3d(u.x(), u.y(), 1.0)).normalized();
        const std::size_t idx = static_cast<std::size_t>(y) * in.width_px + x;
        data->dir_in_world[idx] = dir.cast<float>();
        data->bg_radiance[idx] = BackgroundRadiance(data->centre_in_world, dir, look_);
        Eigen::Vector4f& b = data->tile_bounds[(y / kTile) * data->tiles_x + x / kTile];
        b[0] = std::min(b[0], static_cast<float>(u.x()));
        b[1] = std::max(b[1], static_cast<float>(u.x()));
        b[2] = std::min(b[2], static_cast<float>(u.y()));
        b[3] = std::max(b[3], static_cast<float>(u.y()));
      }
    }
    const float inv_gamma = 1.0f / data->response.gamma;
    for (int k = 0; k <= kGammaLutSize; ++k) {
      data->gamma_lut[k] = 255.0f * std::pow(static_cast<float>(k) / kGammaLutSize, inv_gamma);
    }
    data->corner_r2 =
        static_cast<float>(0.25 * (in.width_px * in.width_px + in.height_px * in.height_px));
    cameras_[i] = std::move(data);
  });
}

Renderer::~Renderer() = default;

int Renderer::camera_count() const {
  return static_cast<int>(cameras_.size());
}

void Renderer::Render(int camera_index, const std::vector<Primitive>& primitives,
                      std::int64_t frame_index, PixelFormat format, Image* image,
                      std::vector<std::uint8_t>* labels, const PixelRect* roi) const {
  const CameraData& cam = *cameras_.at(camera_index);
  const Textures& tex = *textures_;
  const int w = cam.width, h = cam.height;
  if (image->width_px() != w || image->height_px() != h || image->format() != format) {
    *image = Image(w, h, format);
  }
  if (labels != nullptr) labels->assign(static_cast<std::size_t>(w) * h, 0);

  // Bin the primitives into tiles by their projected bounds in normalized coordinates (the
  // pinhole projection of a box lies within the hull of its projected corners).
  const int tile_count = cam.tiles_x * cam.tiles_y;
  std::vector<std::vector<std::uint16_t>> bins(tile_count);
  std::vector<bool> tile_has_board(tile_count, false);
  const Eigen::Matrix3d r = cam.camera.cam_from_world.RotationMatrix();
  const Eigen::Vector3d t = cam.camera.cam_from_world.translation;
  for (std::size_t k = 0; k < primitives.size(); ++k) {
    Eigen::Vector3d lo, hi;
    WorldBounds(primitives[k], &lo, &hi);
    float x0 = 1e9f, x1 = -1e9f, y0 = 1e9f, y1 = -1e9f;
    bool everywhere = false;
    for (int c = 0; c < 8; ++c) {
      const Eigen::Vector3d corner((c & 1) ? hi.x() : lo.x(), (c & 2) ? hi.y() : lo.y(),
                                   (c & 4) ? hi.z() : lo.z());
      const Eigen::Vector3d pc = r * corner + t;
      if (pc.z() < 0.05) {
        everywhere = true;
        break;
      }
      x0 = std::min(x0, static_cast<float>(pc.x() / pc.z()));
      x1 = std::max(x1, static_cast<float>(pc.x() / pc.z()));
      y0 = std::min(y0, static_cast<float>(pc.y() / pc.z()));
      y1 = std::max(y1, static_cast<float>(pc.y() / pc.z()));
    }
    const bool board = primitives[k].material.kind == MaterialKind::kBoard;
    for (int i = 0; i < tile_count; ++i) {
      const Eigen::Vector4f& b = cam.tile_bounds[i];
      if (everywhere || (b[1] >= x0 && b[0] <= x1 && b[3] >= y0 && b[2] <= y1)) {
        bins[i].push_back(static_cast<std::uint16_t>(k));
        if (board) tile_has_board[i] = true;
      }
    }
  }

  const ColorResponse& resp = cam.response;
  const Eigen::Matrix3f mix = resp.gain.asDiagonal() * resp.mix;
  const std::uint32_t frame_key = Pcg(static_cast<std::uint32_t>(frame_index) * 2654435761u ^
                                      Pcg(look_.seed * 40503u + camera_index));
  const float exposure = look_.exposure;
  const float cx = 0.5f * (w - 1), cy = 0.5f * (h - 1);
  const int bytes_per_pixel = BytesPerPixel(format);

  auto trace = [&](const std::vector<std::uint16_t>& bin, const Eigen::Vector3d& dir,
                   std::uint8_t* label) -> Eigen::Vector3f {
    double best_t = 1e30;
    int best = -1;
    Hit best_hit;
    for (std::uint16_t k : bin) {
      const auto hit = Intersect(primitives[k], cam.centre_in_world, dir);
      if (hit && hit->t < best_t) {
        best_t = hit->t;
        best = k;
        best_hit = *hit;
      }
    }
    if (best < 0) {
      if (label) *label = 0;
      return Eigen::Vector3f::Constant(-1);  // background: the caller uses its cached radiance
    }
    if (label) *label = LabelOf(primitives[best].owner, primitives[best].part);
    return Shade(primitives[best], best_hit, dir, tex, look_);
  };

  // The sensor: crosstalk and gains, exposure and vignetting, the response curve, noise.
  auto sense = [&](const Eigen::Vector3f& radiance, int x, int y, std::size_t idx,
                   std::uint8_t* out) {
    const float dx = x - cx, dy = y - cy;
    const float rr = (dx * dx + dy * dy) / cam.corner_r2;
    const float vignette = 1.0f - resp.vignetting * rr * rr;
    const Eigen::Vector3f v = (mix * radiance) * (exposure * vignette);
    std::uint32_t hash = Pcg(static_cast<std::uint32_t>(idx) ^ frame_key);
    auto encode = [&](float linear) {
      const float clamped = std::clamp(linear, 0.0f, 1.0f);
      const float dn = cam.gamma_lut[static_cast<int>(clamped * kGammaLutSize + 0.5f)];
      const float sigma = look_.read_noise_dn + look_.shot_noise * dn;
      const float noisy = dn + sigma * Gaussian(hash);
      hash = Pcg(hash);
      return static_cast<std::uint8_t>(std::clamp(noisy + 0.5f, 0.0f, 255.0f));
    };
    switch (format) {
      case PixelFormat::kRGB8:
        out[0] = encode(v.x());
        out[1] = encode(v.y());
        out[2] = encode(v.z());
        return;
      case PixelFormat::kMono8:
        out[0] = encode(0.299f * v.x() + 0.587f * v.y() + 0.114f * v.z());
        return;
      default: {
        // PFNC Bayer layouts: which channel sits at (x, y).
        static constexpr int kRG[4] = {0, 1, 1, 2}, kGR[4] = {1, 0, 2, 1}, kGB[4] = {1, 2, 0, 1},
                             kBG[4] = {2, 1, 1, 0};
        const int cell = (y & 1) * 2 + (x & 1);
        const int channel = format == PixelFormat::kBayerRG8   ? kRG[cell]
                            : format == PixelFormat::kBayerGR8 ? kGR[cell]
                            : format == PixelFormat::kBayerGB8 ? kGB[cell]
                                                               : kBG[cell];
        out[0] = encode(v[channel]);
        return;
      }
    }
  };

  std::uint8_t* pixels = image->data();
  const PixelRect area = roi ? PixelRect{std::max(0, roi->x0), std::max(0, roi->y0),
                                         std::min(w, roi->x1), std::min(h, roi->y1)}
                             : PixelRect{0, 0, w, h};
  if (area.x1 <= area.x0 || area.y1 <= area.y0) return;
  for (int ty = area.y0 / kTile; ty <= (area.y1 - 1) / kTile; ++ty) {
    for (int tx = area.x0 / kTile; tx <= (area.x1 - 1) / kTile; ++tx) {
      const int tile = ty * cam.tiles_x + tx;
      const auto& bin = bins[tile];
      const int x_end = std::min(area.x1, (tx + 1) * kTile),
                y_end = std::min(area.y1, (ty + 1) * kTile);
      for (int y = std::max(area.y0, ty * kTile); y < y_end; ++y) {
        for (int x = std::max(area.x0, tx * kTile); x < x_end; ++x) {
          const std::size_t idx = static_cast<std::size_t>(y) * w + x;
          Eigen::Vector3f radiance = cam.bg_radiance[idx];
          if (!bin.empty()) {
            std::uint8_t* label = labels ? &(*labels)[idx] : nullptr;
            const Eigen::Vector3d dir = cam.dir_in_world[idx].cast<double>();
            if (tile_has_board[tile]) {
              // Adaptive supersampling: 2×2 sub-pixel rays, and 4×4 where they disagree (an edge).
              // Sub-pixel rays are interpolated between neighbouring pixel rays.
              trace(bin, dir, label);
              const int xn = std::min(x + 1, w - 1), yn = std::min(y + 1, h - 1);
              const int xp = std::max(x - 1, 0), yp = std::max(y - 1, 0);
              const Eigen::Vector3d ddx =
                  (cam.dir_in_world[y * w + xn] - cam.dir_in_world[y * w + xp]).cast<double>() /
                  (xn - xp);
              const Eigen::Vector3d ddy =
                  (cam.dir_in_world[yn * w + x] - cam.dir_in_world[yp * w + x]).cast<double>() /
                  (yn - yp);
              auto supersample = [&](int n) {
                Eigen::Vector3f sum = Eigen::Vector3f::Zero(), lo = Eigen::Vector3f::Constant(1e9f),
                                hi = Eigen::Vector3f::Constant(-1e9f);
                for (int sy = 0; sy < n; ++sy) {
                  for (int sx = 0; sx < n; ++sx) {
                    const Eigen::Vector3d sub =
                        (dir + ddx * ((sx + 0.5) / n - 0.5) + ddy * ((sy + 0.5) / n - 0.5))
                            .normalized();
                    Eigen::Vector3f s = trace(bin, sub, nullptr);
                    if (s.x() < 0) s = BackgroundRadiance(cam.centre_in_world, sub, look_);
                    sum += s;
                    lo = lo.cwiseMin(s);
                    hi = hi.cwiseMax(s);
                  }
                }
                return std::pair<Eigen::Vector3f, float>(sum / static_cast<float>(n * n),
                                                         (hi - lo).maxCoeff());
              };
              const auto [coarse, spread] = supersample(2);
              radiance = spread > 0.02f ? supersample(4).first : coarse;
            } else {
              const Eigen::Vector3f s = trace(bin, dir, label);
              if (s.x() >= 0) radiance = s;
            }
          }
          sense(radiance, x, y, idx, pixels + idx * bytes_per_pixel);
        }
      }
    }
  }
}

}  // namespace ensemble::sim
