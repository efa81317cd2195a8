#include "reconstruct/visual_hull.h"

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <mutex>
#include <numbers>
#include <sstream>
#include <stdexcept>

#include <Eigen/Eigenvalues>

#include "core/parallel.h"

namespace ensemble::reconstruct {

namespace {

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

constexpr int kBlockPx = 8;         // the tables' block size: one byte of a mask row
constexpr int kTopCellVoxels = 64;  // one 64-bit word of a grid row: threads never share a word
// Added to a footprint's reach: far more than the rounding of the double arithmetic (the
// Jacobian's sampling has its own margin, MakeConstants).
constexpr double kFootprintMarginPx = 0.05;
// Footprints up to this many pixels are also checked bit by bit (tighter than the blocks).
constexpr int kExactFootprintPx = 48 * 48;

enum class Footprint { kBackground, kForeground, kMixed };

}  // namespace

struct VisualHull::CameraConstants {
  double r[9];  // cam_from_world rotation, row-major
  double t[3];
  double fx, fy, cx, cy;
  std::array<double, 8> k{};
  bool distorted = false;
  bool rational = false;  // k4..k6 present
  int width_px = 0, height_px = 0;
  double r2_valid = 0;  // squared undistorted radius up to which the lens model is one-to-one
  double r_valid = 0;
  double jacobian_bound = 1;  // the largest spectral norm of the distortion Jacobian within it
  // Bounds on |∂u/∂x|, |∂u/∂y| and |∂v/∂x|, |∂v/∂y| (pixels per normalized unit) within it: the
  // focal lengths times the largest magnitude of each entry of the distortion Jacobian.
  double du_dx = 1, du_dy = 0, dv_dx = 0, dv_dy = 1;

  Eigen::Vector3d ToCam(const Eigen::Vector3d& p) const {
    return {r[0] * p.x() + r[1] * p.y() + r[2] * p.z() + t[0],
            r[3] * p.x() + r[4] * p.y() + r[5] * p.z() + t[1],
            r[6] * p.x() + r[7] * p.y() + r[8] * p.z() + t[2]};
  }
  // The distorted pixel of undistorted normalized (x, y).
  void Pixel(double x, double y, double* u, double* v) const {
    if (distorted) {
      const double r2 = x * x + y * y;
      const double r4 = r2 * r2, r6 = r4 * r2;
      double radial = 1.0 + k[0] * r2 + k[1] * r4 + k[4] * r6;
      if (rational) radial /= 1.0 + k[5] * r2 + k[6] * r4 + k[7] * r6;
      const double xd = x * radial + 2.0 * k[2] * x * y + k[3] * (r2 + 2.0 * x * x);
      const double yd = y * radial + k[2] * (r2 + 2.0 * y * y) + 2.0 * k[3] * x * y;
      x = xd;
      y = yd;
    }
    *u = fx * x + cx;
    *v = fy * y + cy;
  }
  // The rule of the header: the pixel deciding the voxel centre p, or false.
  bool CentrePixel(const Eigen::Vector3d& p_in_world, int* ix, int* iy) const {
    const Eigen::Vector3d p = ToCam(p_in_world);
    if (!(p.z() > 0)) return false;
    const double x = p.x() / p.z(), y = p.y() / p.z();
    if (x * x + y * y > r2_valid) return false;
    double u, v;
    Pixel(x, y, &u, &v);
    // floor(u + 0.5) ∈ [0, width) exactly when u + 0.5 ∈ [0, width), where it truncates.
    const double hu = u + 0.5, hv = v + 0.5;
    if (!(hu >= 0 && hv >= 0 && hu < width_px && hv < height_px)) return false;
    *ix = static_cast<int>(hu);
    *iy = static_cast<int>(hv);
    return true;
  }
};

namespace {

using CameraConstants = VisualHull::CameraConstants;

Result<CameraConstants> MakeConstants(const Camera& camera) {
  const Intrinsics& in = camera.intrinsics;
  if (Status s = in.Validate(); !s.ok()) {
    return InvalidArgument("camera " + std::to_string(camera.id.value()) + ": " + s.message());
  }
  CameraConstants c;
  const Eigen::Matrix3d rot = camera.cam_from_world.RotationMatrix();
  for (int i = 0; i < 9; ++i) c.r[i] = rot(i / 3, i % 3);
  for (int i = 0; i < 3; ++i) c.t[i] = camera.cam_from_world.translation[i];
  c.fx = in.fx;
  c.fy = in.fy;
  c.cx = in.cx;
  c.cy = in.cy;
  c.k = in.distortion.coeffs;
  c.distorted = !in.distortion.IsZero();
  c.rational = c.k[5] != 0 || c.k[6] != 0 || c.k[7] != 0;
  c.width_px = in.width_px;
  c.height_px = in.height_px;

  // The undistorted radius that reaches the image's farthest border pixel, with 10 % to spare.
  double r_image = 0;
  const int w = in.width_px, h = in.height_px;
  for (int i = 0; i <= 64; ++i) {
    const double s = i / 64.0;
    for (const Eigen::Vector2d& px :
         {Eigen::Vector2d(s * w - 0.5, -0.5), Eigen::Vector2d(s * w - 0.5, h - 0.5),
          Eigen::Vector2d(-0.5, s * h - 0.5), Eigen::Vector2d(w - 0.5, s * h - 0.5)}) {
      const Eigen::Vector2d distorted((px.x() - in.cx) / in.fx, (px.y() - in.cy) / in.fy);
      Result<Eigen::Vector2d> u = in.distortion.Undistort(distorted);
      if (!u.ok()) {
        return InvalidArgument("camera " + std::to_string(camera.id.value()) +
                               ": its lens model cannot be inverted at the image border (pixel " +
                               std::to_string(px.x()) + ", " + std::to_string(px.y()) +
                               "); check the calibration's distortion coefficients");
      }
      r_image = std::max(r_image, u->norm());
    }
  }
  c.r_valid = 1.1 * r_image;
  // Where the radial mapping stops growing, the lens folds over: stop short of it.
  if (c.distorted) {
    constexpr int kSteps = 512;
    double previous = 0;
    for (int i = 1; i <= kSteps; ++i) {
      const double rr = c.r_valid * i / kSteps;
      double u, v;
      c.Pixel(rr, 0, &u, &v);
      double u2, v2;
      c.Pixel(0, rr, &u2, &v2);
      const double reach = std::min((u - c.cx) / c.fx, (v2 - c.cy) / c.fy);
      if (reach <= previous) {
        c.r_valid = c.r_valid * (i - 1) / kSteps;
        break;
      }
      previous = reach;
    }
    if (c.r_valid < r_image) {
      return InvalidArgument("camera " + std::to_string(camera.id.value()) +
                             ": its lens model folds over inside the image; check the "
                             "calibration's distortion coefficients");
    }
    // The Jacobian's norm and its entries' magnitudes over a polar grid of the valid disc, with
    // margin for between samples (5 % of the norm, also added to each entry).
    double bound = 0;
    Eigen::Matrix2d entries = Eigen::Matrix2d::Zero();
    for (int i = 0; i <= 48; ++i) {
      const double rr = c.r_valid * i / 48.0;
      for (int a = 0; a < 32; ++a) {
        const double phi = 2.0 * std::numbers::pi * a / 32.0;
        const Eigen::Matrix2d j =
            in.distortion.DistortJacobian(Eigen::Vector2d(rr * std::cos(phi), rr * std::sin(phi)));
        bound = std::max(bound, j.operatorNorm());
        entries = entries.cwiseMax(j.cwiseAbs());
      }
    }
    c.jacobian_bound = 1.05 * bound;
    // An entry never exceeds the norm.
    entries = (entries.array() + 0.05 * bound).min(c.jacobian_bound).matrix();
    c.du_dx = in.fx * entries(0, 0);
    c.du_dy = in.fx * entries(0, 1);
    c.dv_dx = in.fy * entries(1, 0);
    c.dv_dy = in.fy * entries(1, 1);
  } else {
    c.du_dx = in.fx;
    c.dv_dy = in.fy;
  }
  c.r2_valid = c.r_valid * c.r_valid;
  return c;
}

// Per camera and frame: summed-area tables over 8 × 8-pixel blocks of "any pixel foreground"
// and "every pixel foreground" (blocks past the image's edge are never "every"), packed in one
// word per block: `any` in the low 16 bits, `all` in the high (a UXGA image has 30000 blocks, so
// neither overflows, and sums of packed words are exact in unsigned arithmetic).
struct BlockTables {
  int blocks_x = 0, blocks_y = 0;
  std::vector<std::uint32_t> sums;  // (blocks_y + 1) × (blocks_x + 1), inclusive prefix sums

  void Build(const SilhouetteMask& mask) {
    blocks_x = (mask.width_px() + kBlockPx - 1) / kBlockPx;
    blocks_y = (mask.height_px() + kBlockPx - 1) / kBlockPx;
    ENSEMBLE_CHECK(std::int64_t{blocks_x} * blocks_y < 65536, "image too large for the tables");
    const int stride = blocks_x + 1;
    sums.assign(static_cast<std::size_t>(stride) * (blocks_y + 1), 0);
    const int words = mask.words_per_row();
    const int full_rows_blocks = mask.height_px() / kBlockPx;
    const int full_cols_blocks = mask.width_px() / kBlockPx;
    std::vector<std::uint64_t> row_or(words), row_and(words);
    for (int by = 0; by < blocks_y; ++by) {
      const int y0 = by * kBlockPx;
      const int y1 = std::min(y0 + kBlockPx, mask.height_px());
      for (int w = 0; w < words; ++w) {
        row_or[w] = 0;
        row_and[w] = ~std::uint64_t{0};
      }
      for (int y = y0; y < y1; ++y) {
        const std::uint64_t* bits = mask.row(y);
        for (int w = 0; w < words; ++w) {
          row_or[w] |= bits[w];
          row_and[w] &= bits[w];
        }
      }
      const bool rows_complete = by < full_rows_blocks;
      std::uint32_t run = 0;
      std::uint32_t* row = sums.data() + static_cast<std::size_t>(by + 1) * stride;
      const std::uint32_t* above = row - stride;
      for (int w = 0; w < words; ++w) {
        const int first_block = w * (64 / kBlockPx);
        const int n = std::min(64 / kBlockPx, blocks_x - first_block);
        for (int b = 0; b < n; ++b) {
          const int bx = first_block + b;
          const unsigned o = static_cast<unsigned>(row_or[w] >> (b * kBlockPx)) & 0xFFu;
          const unsigned a = static_cast<unsigned>(row_and[w] >> (b * kBlockPx)) & 0xFFu;
          run += (o != 0) +
                 (static_cast<std::uint32_t>(rows_complete && bx < full_cols_blocks && a == 0xFFu)
                  << 16);
          row[bx + 1] = above[bx + 1] + run;
        }
      }
    }
  }
  // Blocks of [bx0, bx1] × [by0, by1] with any foreground (low half) and all (high half).
  std::uint32_t Sum(int bx0, int by0, int bx1, int by1) const {
    const int stride = blocks_x + 1;
    const std::uint32_t* lo = sums.data() + static_cast<std::size_t>(by0) * stride;
    const std::uint32_t* hi = sums.data() + static_cast<std::size_t>(by1 + 1) * stride;
    return hi[bx1 + 1] - hi[bx0] - lo[bx1 + 1] + lo[bx0];
  }
};

// The grid's occupancy while carving: one bit per voxel, rows (j, k) padded to whole words.
class GridBits {
 public:
  explicit GridBits(const VoxelGridSpec& grid)
      : dims_(grid.dims),
        words_per_row_((grid.dims[0] + 63) / 64),
        bits_(static_cast<std::size_t>(words_per_row_) * grid.dims[1] * grid.dims[2], 0) {}

  void Set(int i, int j, int k) { Row(j, k)[i >> 6] |= std::uint64_t{1} << (i & 63); }
  // Sets voxels [i0, i1) of row (j, k); the range lies within one word (top cells are aligned).
  void SetRun(int i0, int i1, int j, int k) {
    const int lo = i0 & 63;
    const int n = i1 - i0;
    const std::uint64_t run = n == 64 ? ~std::uint64_t{0} : ((std::uint64_t{1} << n) - 1) << lo;
    Row(j, k)[i0 >> 6] |= run;
  }
  std::uint64_t* Row(int j, int k) { return bits_.data() + RowOffset(j, k); }
  // The set voxels as sorted linear indices; leaves every bit clear for the next carve.
  void ExtractAndClear(std::vector<std::int64_t>* occupied) {
    std::size_t count = 0;
    for (std::uint64_t word : bits_) count += std::popcount(word);
    occupied->resize(count);
    std::int64_t* out = occupied->data();
    for (int k = 0; k < dims_[2]; ++k) {
      for (int j = 0; j < dims_[1]; ++j) {
        std::uint64_t* row = bits_.data() + RowOffset(j, k);
        const std::int64_t base = (std::int64_t{k} * dims_[1] + j) * dims_[0];
        for (int w = 0; w < words_per_row_; ++w) {
          for (std::uint64_t word = row[w]; word != 0; word &= word - 1) {
            *out++ = base + w * 64 + std::countr_zero(word);
          }
          row[w] = 0;
        }
      }
    }
  }

 private:
  std::size_t RowOffset(int j, int k) const {
    return (static_cast<std::size_t>(k) * dims_[1] + j) * words_per_row_;
  }

  std::array<int, 3> dims_;
  int words_per_row_;
  std::vector<std::uint64_t> bits_;
};

struct CarveContext {
  const VoxelGridSpec* grid;
  const std::vector<CameraConstants>* cameras;
  const std::vector<const SilhouetteMask*>* masks;
  const std::vector<BlockTables>* tables;
  bool keep_outside;
  GridBits* bits;
  std::int64_t cells = 0, footprints = 0, voxel_tests = 0;
  int last_carver = 0;
  // The hierarchical carve's top cell: the voxels it set, and which of its rows (j, k) hold any
  // (bit j mod 64 of word k mod 64), so that reading the grid out skips the rest.
  std::int64_t set_bits = 0;
  std::array<std::uint64_t, kTopCellVoxels> touched{};

  void SetRun(int i0, int i1, int j, int k) {
    bits->SetRun(i0, i1, j, k);
    set_bits += i1 - i0;
    touched[k % kTopCellVoxels] |= std::uint64_t{1} << (j % kTopCellVoxels);
  }
};

enum class Content { kNone, kSome, kAll };

// Whether pixels [x0, x1] × [y0, y1] of the mask are all background, all foreground or mixed.
Content RectangleContent(const SilhouetteMask& mask, int x0, int y0, int x1, int y1) {
  const int w0 = x0 >> 6, w1 = x1 >> 6;
  const std::uint64_t first = ~std::uint64_t{0} << (x0 & 63);
  const std::uint64_t last = ~std::uint64_t{0} >> (63 - (x1 & 63));
  bool any = false, all = true;
  for (int y = y0; y <= y1; ++y) {
    const std::uint64_t* row = mask.row(y);
    for (int w = w0; w <= w1; ++w) {
      std::uint64_t want = ~std::uint64_t{0};
      if (w == w0) want &= first;
      if (w == w1) want &= last;
      const std::uint64_t bits = row[w] & want;
      any = any || bits != 0;
      all = all && bits == want;
    }
    if (any && !all) return Content::kSome;
  }
  return any ? Content::kAll : Content::kNone;
}

// Whether camera c sees voxel centre p inside its silhouette (the header's rule).
bool CentreInside(const CarveContext& ctx, int c, const Eigen::Vector3d& p) {
  int x, y;
  if (!(*ctx.cameras)[c].CentrePixel(p, &x, &y)) return ctx.keep_outside;
  return (*ctx.masks)[c]->At(x, y);
}

// The conservative verdict of camera c on every voxel centre within `half` (per world axis) of
// `centre`.
Footprint Classify(const CarveContext& ctx, int c, const Eigen::Vector3d& centre,
                   const Eigen::Vector3d& half) {
  const CameraConstants& cam = (*ctx.cameras)[c];
  const Footprint outside = ctx.keep_outside ? Footprint::kForeground : Footprint::kBackground;
  const Eigen::Vector3d p = cam.ToCam(centre);
  const double* r = cam.r;
  // q = p + R δ with |δ_i| ≤ half_i: |(R δ)_z| ≤ dz.
  const double dz =
      half.x() * std::abs(r[6]) + half.y() * std::abs(r[7]) + half.z() * std::abs(r[8]);
  if (!(p.z() - dz > 1e-6)) {
    return p.z() + dz < -1e-6 ? outside : Footprint::kMixed;  // wholly behind, or about
  }
  // q_x / q_z − p_x / p_z = ((R δ)_x − x (R δ)_z) / (p_z + (R δ)_z), x = p_x / p_z: at most
  // Σ_i half_i |r_0i − x r_2i| / (p_z − dz); the same for y.
  const double inv_z = 1.0 / p.z();
  const double x = p.x() * inv_z, y = p.y() * inv_z;
  const double inv_near = 1.0 / (p.z() - dz);
  const double ex = (half.x() * std::abs(r[0] - x * r[6]) + half.y() * std::abs(r[1] - x * r[7]) +
                     half.z() * std::abs(r[2] - x * r[8])) *
                    inv_near;
  const double ey = (half.x() * std::abs(r[3] - y * r[6]) + half.y() * std::abs(r[4] - y * r[7]) +
                     half.z() * std::abs(r[5] - y * r[8])) *
                    inv_near;
  // The rectangle [|x| ± ex] × [|y| ± ey] against the disc where the lens model holds.
  const double ax = std::abs(x), ay = std::abs(y);
  const double far = (ax + ex) * (ax + ex) + (ay + ey) * (ay + ey);
  if (!(far < cam.r2_valid * (1 - 1e-9))) {
    const double nx = std::max(ax - ex, 0.0), ny = std::max(ay - ey, 0.0);
    return nx * nx + ny * ny > cam.r2_valid * (1 + 1e-9) ? outside : Footprint::kMixed;
  }
  double u, v;
  cam.Pixel(x, y, &u, &v);
  const double reach_u = cam.du_dx * ex + cam.du_dy * ey + kFootprintMarginPx;
  const double reach_v = cam.dv_dx * ex + cam.dv_dy * ey + kFootprintMarginPx;
  // The pixels floor(u ± reach + 0.5) (likewise v), clipped to the image.
  const double lo_u = u - reach_u + 0.5, hi_u = u + reach_u + 0.5;
  const double lo_v = v - reach_v + 0.5, hi_v = v + reach_v + 0.5;
  if (hi_u < 0 || hi_v < 0 || lo_u >= cam.width_px || lo_v >= cam.height_px) return outside;
  const bool partial = lo_u < 0 || lo_v < 0 || hi_u >= cam.width_px || hi_v >= cam.height_px;
  const int x0 = lo_u < 0 ? 0 : static_cast<int>(lo_u);
  const int y0 = lo_v < 0 ? 0 : static_cast<int>(lo_v);
  const int x1 = hi_u >= cam.width_px ? cam.width_px - 1 : static_cast<int>(hi_u);
  const int y1 = hi_v >= cam.height_px ? cam.height_px - 1 : static_cast<int>(hi_v);
  const Footprint none = partial && ctx.keep_outside ? Footprint::kMixed : Footprint::kBackground;
  const Footprint all = partial && !ctx.keep_outside ? Footprint::kMixed : Footprint::kForeground;
  const int bx0 = x0 / kBlockPx, bx1 = x1 / kBlockPx, by0 = y0 / kBlockPx, by1 = y1 / kBlockPx;
  const std::uint32_t sum = (*ctx.tables)[c].Sum(bx0, by0, bx1, by1);
  // No foreground on the image; off the image, the policy decides.
  if ((sum & 0xFFFFu) == 0) return none;
  if (static_cast<int>(sum >> 16) == (bx1 - bx0 + 1) * (by1 - by0 + 1)) return all;
  if ((x1 - x0 + 1) * (y1 - y0 + 1) > kExactFootprintPx) return Footprint::kMixed;
  switch (RectangleContent(*(*ctx.masks)[c], x0, y0, x1, y1)) {
    case Content::kNone: return none;
    case Content::kAll: return all;
    case Content::kSome: break;
  }
  return Footprint::kMixed;
}

// The voxel (i, j, k) by the header's rule, for the cameras still undecided. The camera that
// carved last is asked first: neighbouring voxels are mostly carved by the same camera.
void CarveVoxel(CarveContext& ctx, int i, int j, int k, std::uint64_t undecided) {
  const Eigen::Vector3d p = ctx.grid->Centre(i, j, k);
  const int first = ctx.last_carver;
  if ((undecided >> first) & 1u) {
    ++ctx.voxel_tests;
    if (!CentreInside(ctx, first, p)) return;
    undecided &= ~(std::uint64_t{1} << first);
  }
  for (std::uint64_t m = undecided; m != 0; m &= m - 1) {
    const int c = std::countr_zero(m);
    ++ctx.voxel_tests;
    if (!CentreInside(ctx, c, p)) {
      ctx.last_carver = c;
      return;
    }
  }
  ctx.SetRun(i, i + 1, j, k);
}

// Camera c's verdict on a cell; false when it carves the cell (then c is asked first next time).
bool AskCamera(CarveContext& ctx, int c, const Eigen::Vector3d& centre, const Eigen::Vector3d& half,
               std::uint64_t* undecided) {
  ++ctx.footprints;
  switch (Classify(ctx, c, centre, half)) {
    case Footprint::kBackground: ctx.last_carver = c; return false;
    case Footprint::kForeground: *undecided &= ~(std::uint64_t{1} << c); return true;
    case Footprint::kMixed: return true;
  }
  return true;
}

void Descend(CarveContext& ctx, int i0, int j0, int k0, int size, std::uint64_t undecided) {
  const VoxelGridSpec& g = *ctx.grid;
  const int ni = std::min(size, g.dims[0] - i0);
  const int nj = std::min(size, g.dims[1] - j0);
  const int nk = std::min(size, g.dims[2] - k0);
  if (ni <= 0 || nj <= 0 || nk <= 0) return;
  ++ctx.cells;
  // The box of the cell's voxel centres: its centre and half extents.
  const Eigen::Vector3d centre =
      g.origin_in_world + g.voxel_m * Eigen::Vector3d(i0 + 0.5 * ni, j0 + 0.5 * nj, k0 + 0.5 * nk);
  const Eigen::Vector3d half = 0.5 * g.voxel_m * Eigen::Vector3d(ni - 1, nj - 1, nk - 1);
  const int first = ctx.last_carver;
  if ((undecided >> first) & 1u) {
    if (!AskCamera(ctx, first, centre, half, &undecided)) return;
  }
  for (std::uint64_t m = undecided & ~(std::uint64_t{1} << first); m != 0; m &= m - 1) {
    if (!AskCamera(ctx, std::countr_zero(m), centre, half, &undecided)) return;
  }
  if (undecided == 0) {
    for (int k = k0; k < k0 + nk; ++k) {
      for (int j = j0; j < j0 + nj; ++j) ctx.SetRun(i0, i0 + ni, j, k);
    }
    return;
  }
  if (size == 2) {
    for (int k = k0; k < k0 + nk; ++k) {
      for (int j = j0; j < j0 + nj; ++j) {
        for (int i = i0; i < i0 + ni; ++i) CarveVoxel(ctx, i, j, k, undecided);
      }
    }
    return;
  }
  const int child = size / 2;
  for (int dk = 0; dk < 2; ++dk) {
    for (int dj = 0; dj < 2; ++dj) {
      for (int di = 0; di < 2; ++di) {
        Descend(ctx, i0 + di * child, j0 + dj * child, k0 + dk * child, child, undecided);
      }
    }
  }
}

}  // namespace

// Buffers of one carve at a time: the tables (15 MB for 16 UXGA cameras) and the grid's bits.
struct VisualHull::ScratchPool {
  struct Scratch {
    std::vector<BlockTables> tables;
    std::unique_ptr<GridBits> bits;
  };
  std::mutex mutex;
  std::vector<std::unique_ptr<Scratch>> free;

  std::unique_ptr<Scratch> Borrow(const VoxelGridSpec& grid, int cameras) {
    {
      std::lock_guard lock(mutex);
      if (!free.empty()) {
        std::unique_ptr<Scratch> s = std::move(free.back());
        free.pop_back();
        return s;
      }
    }
    auto s = std::make_unique<Scratch>();
    s->tables.resize(cameras);
    s->bits = std::make_unique<GridBits>(grid);
    return s;
  }
  void Return(std::unique_ptr<Scratch> s) {
    std::lock_guard lock(mutex);
    free.push_back(std::move(s));
  }
};

VisualHull::VisualHull(VisualHull&&) noexcept = default;
VisualHull& VisualHull::operator=(VisualHull&&) noexcept = default;
VisualHull::~VisualHull() = default;
int VisualHull::camera_count() const {
  return static_cast<int>(cameras_.size());
}

VoxelGridSpec HullOptions::DefaultGrid(double voxel_m) {
  return VoxelGridSpec::Covering(Eigen::Vector3d(-1, -1, 0), Eigen::Vector3d(1, 1, 2), voxel_m);
}

Result<VoxelGridSpec> VolumeFromText(const std::string& text, double voxel_m) {
  if (!(voxel_m > 0)) return InvalidArgument("the voxel size must be positive (metres)");
  if (text.empty()) return HullOptions::DefaultGrid(voxel_m);
  std::vector<double> v;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    try {
      std::size_t used = 0;
      v.push_back(std::stod(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      v.clear();
      break;
    }
  }
  if (v.size() != 6 || !(v[3] > v[0]) || !(v[4] > v[1]) || !(v[5] > v[2])) {
    return InvalidArgument("volume '" + text +
                           "': expected xmin,ymin,zmin,xmax,ymax,zmax in metres (world frame, "
                           "Z up), each max above its min, e.g. -1,-1,0,1,1,2");
  }
  const VoxelGridSpec grid =
      VoxelGridSpec::Covering({v[0], v[1], v[2]}, {v[3], v[4], v[5]}, voxel_m);
  if (grid.VoxelCount() > (std::int64_t{4} << 30)) {
    return InvalidArgument("volume '" + text + "' holds " + std::to_string(grid.VoxelCount()) +
                           " voxels at " + std::to_string(voxel_m) +
                           " m; use a larger voxel or a smaller volume");
  }
  return grid;
}

Status HullOptions::Validate() const {
  if (Status s = grid.Validate(); !s.ok()) return InvalidArgument("hull volume: " + s.message());
  if (threads < 0) return InvalidArgument("hull threads must be 0 (one per core) or more");
  return Status::Ok();
}

Result<VisualHull> VisualHull::Create(const std::vector<Camera>& cameras,
                                      const HullOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  if (cameras.empty()) return InvalidArgument("a visual hull needs at least one camera");
  if (cameras.size() > 64) {
    return InvalidArgument("the visual hull carves with at most 64 cameras; " +
                           std::to_string(cameras.size()) + " were given");
  }
  VisualHull hull;
  hull.options_ = options;
  hull.scratch_ = std::make_unique<ScratchPool>();
  for (const Camera& camera : cameras) {
    Result<CameraConstants> c = MakeConstants(camera);
    if (!c.ok()) return c.status();
    hull.cameras_.push_back(*c);
  }
  return hull;
}

Status VisualHull::CheckSilhouettes(const std::vector<const SilhouetteMask*>& silhouettes) const {
  if (silhouettes.size() != cameras_.size()) {
    return InvalidArgument("the hull was set up for " + std::to_string(cameras_.size()) +
                           " cameras but got " + std::to_string(silhouettes.size()) +
                           " silhouettes");
  }
  for (std::size_t c = 0; c < cameras_.size(); ++c) {
    const SilhouetteMask* m = silhouettes[c];
    if (m == nullptr || m->width_px() != cameras_[c].width_px ||
        m->height_px() != cameras_[c].height_px) {
      return InvalidArgument(
          "silhouette " + std::to_string(c) + " is " +
          (m ? std::to_string(m->width_px()) + "x" + std::to_string(m->height_px())
             : std::string("missing")) +
          " but its camera's calibration is " + std::to_string(cameras_[c].width_px) + "x" +
          std::to_string(cameras_[c].height_px) + "; the calibration does not match these images");
    }
  }
  return Status::Ok();
}

Result<OccupancyGrid> VisualHull::Carve(const std::vector<const SilhouetteMask*>& silhouettes,
                                        HullStats* stats) const {
  if (Status s = CheckSilhouettes(silhouettes); !s.ok()) return s;
  const int n_cams = camera_count();
  HullStats local;
  Clock::time_point start = Clock::now();
  std::unique_ptr<ScratchPool::Scratch> scratch = scratch_->Borrow(options_.grid, n_cams);
  std::vector<BlockTables>& tables = scratch->tables;
  ParallelFor(n_cams, options_.threads, [&](int c) { tables[c].Build(*silhouettes[c]); });
  local.tables_s = SecondsSince(start);

  start = Clock::now();
  const VoxelGridSpec& g = options_.grid;
  GridBits& bits = *scratch->bits;
  std::array<int, 3> tops;
  for (int a = 0; a < 3; ++a) tops[a] = (g.dims[a] + kTopCellVoxels - 1) / kTopCellVoxels;
  const int top_count = tops[0] * tops[1] * tops[2];
  const std::uint64_t all_cameras =
      n_cams == 64 ? ~std::uint64_t{0} : (std::uint64_t{1} << n_cams) - 1;
  std::vector<CarveContext> contexts(top_count);
  ParallelFor(top_count, options_.threads, [&](int t) {
    CarveContext& ctx = contexts[t];
    ctx = CarveContext{
        &g, &cameras_, &silhouettes, &tables, options_.outside == OutsideImage::kKeep, &bits};
    const int ti = t % tops[0], tj = (t / tops[0]) % tops[1], tk = t / (tops[0] * tops[1]);
    Descend(ctx, ti * kTopCellVoxels, tj * kTopCellVoxels, tk * kTopCellVoxels, kTopCellVoxels,
            all_cameras);
  });
  local.carve_s = SecondsSince(start);
  for (const CarveContext& ctx : contexts) {
    local.cells_visited += ctx.cells;
    local.footprint_tests += ctx.footprints;
    local.voxel_tests += ctx.voxel_tests;
  }

  start = Clock::now();
  OccupancyGrid out;
  out.grid = g;
  // The set voxels in linear order (k, j, i), from the rows the top cells touched; their words
  // are cleared for the next carve (the others are clear).
  std::int64_t count = 0;
  for (const CarveContext& ctx : contexts) count += ctx.set_bits;
  out.occupied.resize(count);
  std::int64_t* occupied = out.occupied.data();
  for (int k = 0; k < g.dims[2]; ++k) {
    const int tk = k / kTopCellVoxels, kk = k % kTopCellVoxels;
    for (int tj = 0; tj < tops[1]; ++tj) {
      const CarveContext* row_of_tops =
          contexts.data() + (static_cast<std::size_t>(tk) * tops[1] + tj) * tops[0];
      std::uint64_t rows = 0;
      for (int ti = 0; ti < tops[0]; ++ti) rows |= row_of_tops[ti].touched[kk];
      for (; rows != 0; rows &= rows - 1) {
        const int jj = std::countr_zero(rows);
        const int j = tj * kTopCellVoxels + jj;
        std::uint64_t* words = bits.Row(j, k);
        const std::int64_t base = (std::int64_t{k} * g.dims[1] + j) * g.dims[0];
        for (int ti = 0; ti < tops[0]; ++ti) {
          if (!((row_of_tops[ti].touched[kk] >> jj) & 1u)) continue;
          for (std::uint64_t word = words[ti]; word != 0; word &= word - 1) {
            *occupied++ = base + ti * kTopCellVoxels + std::countr_zero(word);
          }
          words[ti] = 0;
        }
      }
    }
  }
  ENSEMBLE_CHECK(occupied == out.occupied.data() + count,
                 "the hull's voxel count does not match its bits");
  scratch_->Return(std::move(scratch));
  local.extract_s = SecondsSince(start);
  local.occupied = static_cast<std::int64_t>(out.occupied.size());
  if (stats) *stats = local;
  return out;
}

Result<OccupancyGrid> VisualHull::CarveDense(const std::vector<const SilhouetteMask*>& silhouettes,
                                             HullStats* stats) const {
  if (Status s = CheckSilhouettes(silhouettes); !s.ok()) return s;
  const Clock::time_point start = Clock::now();
  const VoxelGridSpec& g = options_.grid;
  GridBits bits(g);
  std::vector<CarveContext> contexts(g.dims[2]);
  ParallelFor(g.dims[2], options_.threads, [&](int k) {
    CarveContext& ctx = contexts[k];
    ctx = CarveContext{
        &g, &cameras_, &silhouettes, nullptr, options_.outside == OutsideImage::kKeep, &bits};
    for (int j = 0; j < g.dims[1]; ++j) {
      for (int i = 0; i < g.dims[0]; ++i) {
        const Eigen::Vector3d p = g.Centre(i, j, k);
        bool inside = true;
        for (int c = 0; c < camera_count() && inside; ++c) {
          ++ctx.voxel_tests;
          inside = CentreInside(ctx, c, p);
        }
        if (inside) bits.Set(i, j, k);
      }
    }
  });
  HullStats local;
  local.carve_s = SecondsSince(start);
  for (const CarveContext& ctx : contexts) local.voxel_tests += ctx.voxel_tests;
  OccupancyGrid out;
  out.grid = g;
  bits.ExtractAndClear(&out.occupied);
  local.occupied = static_cast<std::int64_t>(out.occupied.size());
  if (stats) *stats = local;
  return out;
}

}  // namespace ensemble::reconstruct
