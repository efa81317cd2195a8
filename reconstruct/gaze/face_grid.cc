#include "reconstruct/gaze/face_grid.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <span>

#include "core/parallel.h"
#include "reconstruct/gaze/feature_points.h"
#include "reconstruct/gaze/rasterize.h"

namespace ensemble::gaze {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180;
constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
// Below this share of the face's nodes seen by two textured views the views do not see the face.
constexpr double kMinPhotoShare = 0.1;

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// The grid's layout and per-node state while it is being built.
struct Grid {
  int cols = 0, rows = 0;
  double spacing_m = 0, centre_z_m = 0;
  std::vector<float> input_x;          // x0(v), NaN off the face
  std::vector<float> reference_x;      // r(v)
  std::vector<Eigen::Vector2d> slope;  // ∂r/∂y, ∂r/∂z
  std::vector<std::uint8_t> valid;

  int size() const { return cols * rows; }
  int Index(int c, int j) const { return j * cols + c; }
  double Y(int c) const { return (c - (cols - 1) / 2.0) * spacing_m; }
  double Z(int j) const { return centre_z_m + (j - (rows - 1) / 2.0) * spacing_m; }
  // Continuous grid coordinates (c, j) of a face-frame (y, z).
  Eigen::Vector2d GridFromFace(double y, double z) const {
    return {y / spacing_m + (cols - 1) / 2.0, (z - centre_z_m) / spacing_m + (rows - 1) / 2.0};
  }
};

Grid MakeGrid(const FaceGridOptions& o) {
  Grid g;
  g.spacing_m = o.spacing_m;
  g.centre_z_m = o.centre_z_m;
  // An odd column count puts a column on the symmetry plane and every other one opposite its
  // mirror.
  g.cols = 2 * static_cast<int>(std::floor(o.width_m / 2 / o.spacing_m + 1e-9)) + 1;
  g.rows = static_cast<int>(std::floor(o.height_m / o.spacing_m + 1e-9)) + 1;
  g.input_x.assign(g.size(), kNaN);
  g.reference_x.assign(g.size(), kNaN);
  g.slope.assign(g.size(), Eigen::Vector2d::Zero());
  g.valid.assign(g.size(), 0);
  return g;
}

// x0(v): the input mesh along −x of the face frame, the nearest front-facing surface in the slab;
// a node is valid where that surface turns from x by at most max_surface_tilt_deg.
void RasterizeInput(const TriangleMesh& mesh, const FaceFrame& face, const FaceGridOptions& o,
                    Grid* g) {
  const Rigid3d face_from_world = face.world_from_face.Inverse();
  std::vector<Eigen::Vector3d> in_face(mesh.vertices_in_world.size());
  for (std::size_t i = 0; i < in_face.size(); ++i) {
    in_face[i] = face_from_world * mesh.vertices_in_world[i].cast<double>();
  }
  std::vector<float> cos_tilt(g->size(), 0);
  const double min_cos = std::cos(o.max_surface_tilt_deg * kDegToRad);
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3d& a = in_face[f[0]];
    const Eigen::Vector3d& b = in_face[f[1]];
    const Eigen::Vector3d& c = in_face[f[2]];
    const Eigen::Vector3d n = (b - a).cross(c - a);
    if (!(n.x() > 0)) continue;  // faces away from the front
    if (std::max({a.x(), b.x(), c.x()}) < -o.slab_behind_m ||
        std::min({a.x(), b.x(), c.x()}) > o.slab_front_m) {
      continue;
    }
    const float cos_n = static_cast<float>(n.x() / n.norm());
    RasterizeTriangle(g->GridFromFace(a.y(), a.z()), g->GridFromFace(b.y(), b.z()),
                      g->GridFromFace(c.y(), c.z()), 0, 0, g->cols, g->rows,
                      [&](int col, int row, double w0, double w1, double w2) {
                        const double x = w0 * a.x() + w1 * b.x() + w2 * c.x();
                        if (x < -o.slab_behind_m || x > o.slab_front_m) return;
                        const int i = g->Index(col, row);
                        if (std::isnan(g->input_x[i]) || x > g->input_x[i]) {
                          g->input_x[i] = static_cast<float>(x);
                          cos_tilt[i] = cos_n;
                        }
                      });
  }
  // With the prior a node and its mirror are valid together (both hit, at least one within the
  // tilt limit): otherwise a noisy input's ragged edges (the head's sides, the eyeballs' rims)
  // would make the reference, and with it the result, asymmetric.
  for (int j = 0; j < g->rows; ++j) {
    for (int c = 0; c < g->cols; ++c) {
      const int i = g->Index(c, j), m = g->Index(g->cols - 1 - c, j);
      const bool own = !std::isnan(g->input_x[i]) && cos_tilt[i] >= min_cos;
      const bool mirror = !std::isnan(g->input_x[m]) && cos_tilt[m] >= min_cos;
      g->valid[i] = o.symmetry_prior ? (own || mirror) && !std::isnan(g->input_x[i]) &&
                                           !std::isnan(g->input_x[m])
                                     : own;
    }
  }
  for (int i = 0; i < g->size(); ++i) {
    if (!g->valid[i]) g->input_x[i] = kNaN;
  }
}

// r(v): x0 averaged with its mirror's (with the prior: mirror nodes then share label 0's depth),
// then smoothed over valid nodes; and its slope, for the patches' tangent planes.
void MakeReference(const FaceGridOptions& o, Grid* g) {
  for (int j = 0; j < g->rows; ++j) {
    for (int c = 0; c < g->cols; ++c) {
      const int i = g->Index(c, j), m = g->Index(g->cols - 1 - c, j);
      if (!g->valid[i]) continue;
      g->reference_x[i] =
          o.symmetry_prior && g->valid[m] ? 0.5F * (g->input_x[i] + g->input_x[m]) : g->input_x[i];
    }
  }
  for (int pass = 0; pass < o.reference_smoothing_passes; ++pass) {
    std::vector<float> next = g->reference_x;
    for (int j = 0; j < g->rows; ++j) {
      for (int c = 0; c < g->cols; ++c) {
        if (!g->valid[g->Index(c, j)]) continue;
        double sum = 0;
        int n = 0;
        for (int dj = -1; dj <= 1; ++dj) {
          for (int dc = -1; dc <= 1; ++dc) {
            const int cc = c + dc, jj = j + dj;
            if (cc < 0 || jj < 0 || cc >= g->cols || jj >= g->rows) continue;
            if (!g->valid[g->Index(cc, jj)]) continue;
            sum += g->reference_x[g->Index(cc, jj)];
            ++n;
          }
        }
        next[g->Index(c, j)] = static_cast<float>(sum / n);
      }
    }
    g->reference_x = std::move(next);
  }
  // Central differences where both neighbours are valid, one-sided where one is.
  const auto derivative = [&](int c, int j, int dc, int dj) {
    const int i = g->Index(c, j);
    const auto at = [&](int cc, int jj) -> float {
      if (cc < 0 || jj < 0 || cc >= g->cols || jj >= g->rows) return kNaN;
      return g->valid[g->Index(cc, jj)] ? g->reference_x[g->Index(cc, jj)] : kNaN;
    };
    const float plus = at(c + dc, j + dj), minus = at(c - dc, j - dj);
    if (!std::isnan(plus) && !std::isnan(minus)) return (plus - minus) / (2 * g->spacing_m);
    if (!std::isnan(plus)) return (plus - g->reference_x[i]) / g->spacing_m;
    if (!std::isnan(minus)) return (g->reference_x[i] - minus) / g->spacing_m;
    return 0.0;
  };
  for (int j = 0; j < g->rows; ++j) {
    for (int c = 0; c < g->cols; ++c) {
      if (!g->valid[g->Index(c, j)]) continue;
      g->slope[g->Index(c, j)] = {derivative(c, j, 1, 0), derivative(c, j, 0, 1)};
    }
  }
}

// One view prepared for the data term: its grey image and its z-buffer of the input mesh over
// the region where the face's nodes appear.
struct PreparedView {
  const Camera* camera = nullptr;
  Eigen::Vector3d centre_in_world = Eigen::Vector3d::Zero();
  GreySampler grey;
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  std::vector<float> zbuffer;

  float ZAt(const Eigen::Vector2d& pixel) const {
    const int x = static_cast<int>(std::lround(pixel.x()));
    const int y = static_cast<int>(std::lround(pixel.y()));
    if (x < x0 || y < y0 || x >= x1 || y >= y1) return kInf;
    return zbuffer[static_cast<std::size_t>(y - y0) * (x1 - x0) + (x - x0)];
  }
};

std::vector<PreparedView> PrepareViews(const TriangleMesh& mesh, const FaceFrame& face,
                                       const std::vector<GazeView>& views, const Grid& g,
                                       int margin_px, int threads) {
  std::vector<PreparedView> prepared(views.size());
  ParallelFor(static_cast<int>(views.size()), threads, [&](int k) {
    PreparedView& p = prepared[k];
    const Camera& camera = views[k].camera;
    p.camera = &camera;
    p.centre_in_world = camera.CentreInWorld();
    double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
    for (int j = 0; j < g.rows; ++j) {
      for (int c = 0; c < g.cols; ++c) {
        const int i = g.Index(c, j);
        if (!g.valid[i]) continue;
        const auto pixel = camera.PixelFromWorld(face.world_from_face *
                                                 Eigen::Vector3d(g.input_x[i], g.Y(c), g.Z(j)));
        if (!pixel) continue;
        x0 = std::min(x0, pixel->x());
        y0 = std::min(y0, pixel->y());
        x1 = std::max(x1, pixel->x());
        y1 = std::max(y1, pixel->y());
      }
    }
    p.x0 = std::max(0, static_cast<int>(std::floor(x0)) - margin_px);
    p.y0 = std::max(0, static_cast<int>(std::floor(y0)) - margin_px);
    p.x1 = std::min(views[k].image.cols, static_cast<int>(std::ceil(x1)) + margin_px + 1);
    p.y1 = std::min(views[k].image.rows, static_cast<int>(std::ceil(y1)) + margin_px + 1);
    if (p.x1 <= p.x0 || p.y1 <= p.y0) {
      p.camera = nullptr;  // the face is not on this view's image
      return;
    }
    p.zbuffer = MeshZBuffer(mesh, camera, p.x0, p.y0, p.x1, p.y1);
    p.grey = GreySampler(views[k].image);
  });
  return prepared;
}

// Normalizes a patch to zero mean and unit norm; false when its spread is below min_stddev
// (grey levels) or a sample is off the image.
bool Normalize(std::vector<float>* patch, double min_stddev) {
  double sum = 0, sum2 = 0;
  for (float v : *patch) {
    if (std::isnan(v)) return false;
    sum += v;
    sum2 += static_cast<double>(v) * v;
  }
  const double n = static_cast<double>(patch->size());
  const double mean = sum / n, var = std::max(0.0, sum2 / n - mean * mean);
  if (std::sqrt(var) < std::max(min_stddev, 1e-3)) return false;
  const double inv = 1 / std::sqrt(var * n);
  for (float& v : *patch) v = static_cast<float>((v - mean) * inv);
  return true;
}

// ρ(v, i) for every label of one node, and how many views saw it: views within the obliquity
// limit of the reference normal whose z-buffer of M shows the input point (the state-based
// visibility, decided once per node), and whose patch at label 0 has texture. Fewer than two such
// views give a flat row of zeros: the images say nothing here, smoothness and symmetry decide.
int NodePhotoCost(const Grid& g, int c, int j, const FaceFrame& face,
                  const std::vector<PreparedView>& views, const FaceGridOptions& o,
                  std::span<float> cost) {
  std::fill(cost.begin(), cost.end(), 0.0F);
  const int i = g.Index(c, j);
  const Eigen::Vector2d s = g.slope[i];
  const Eigen::Matrix3d rotation = face.world_from_face.RotationMatrix();
  const Eigen::Vector3d normal_in_world =
      rotation * Eigen::Vector3d(1, -s.x(), -s.y()).normalized();
  const Eigen::Vector3d input_in_world =
      face.world_from_face * Eigen::Vector3d(g.input_x[i], g.Y(c), g.Z(j));
  const Eigen::Vector3d reference_in_face(g.reference_x[i], g.Y(c), g.Z(j));
  const double min_cos = std::cos(o.max_view_obliquity_deg * kDegToRad);
  const int h = o.patch_half_size, side = 2 * h + 1, labels = 2 * o.half_labels + 1;
  // Patch offsets on the reference's tangent plane, in the face frame.
  std::vector<Eigen::Vector3d> offsets;
  for (int b = -h; b <= h; ++b) {
    for (int a = -h; a <= h; ++a) {
      const double dy = a * o.patch_spacing_m, dz = b * o.patch_spacing_m;
      offsets.emplace_back(s.x() * dy + s.y() * dz, dy, dz);
    }
  }
  // patches[view][label] of normalized grey values; empty where unusable.
  std::vector<std::vector<std::vector<float>>> patches;
  for (const PreparedView& view : views) {
    if (view.camera == nullptr) continue;
    const Eigen::Vector3d to_camera = (view.centre_in_world - input_in_world).normalized();
    if (normal_in_world.dot(to_camera) < min_cos) continue;
    const Eigen::Vector3d p_in_cam = view.camera->cam_from_world * input_in_world;
    const auto pixel = view.camera->intrinsics.PixelFromCam(p_in_cam);
    if (!pixel || p_in_cam.z() > view.ZAt(*pixel) + o.visibility_tolerance_m) continue;
    std::vector<std::vector<float>> per_label(labels);
    std::vector<float> patch(side * side);
    bool textured = false;
    // The patch's pixels relative to its centre's, at label 0: a depth change of millimetres
    // 3 m away moves the patch's image but hardly changes its shape, so each label projects
    // only the centre.
    const auto centre0 = view.camera->PixelFromWorld(face.world_from_face * reference_in_face);
    if (!centre0) continue;
    std::vector<Eigen::Vector2d> relative(offsets.size(), Eigen::Vector2d(1e9, 1e9));
    for (std::size_t q = 0; q < offsets.size(); ++q) {
      const auto px =
          view.camera->PixelFromWorld(face.world_from_face * (reference_in_face + offsets[q]));
      if (px) relative[q] = *px - *centre0;
    }
    for (int l = 0; l < labels; ++l) {
      const Eigen::Vector3d centre =
          reference_in_face + Eigen::Vector3d((l - o.half_labels) * o.depth_step_m, 0, 0);
      const auto px = view.camera->PixelFromWorld(face.world_from_face * centre);
      for (std::size_t q = 0; q < offsets.size(); ++q) {
        const Eigen::Vector2d at = px ? Eigen::Vector2d(*px + relative[q]) : relative[q];
        patch[q] = px ? view.grey.At(at.x(), at.y()) : kNaN;
      }
      const bool ok = Normalize(&patch, l == o.half_labels ? o.min_patch_stddev : 0);
      if (l == o.half_labels) textured = ok;
      if (ok) per_label[l] = patch;
    }
    if (textured) patches.push_back(std::move(per_label));
  }
  const int n = static_cast<int>(patches.size());
  if (n < 2) return n;
  for (int l = 0; l < labels; ++l) {
    double sum = 0;
    int pairs = 0;
    for (int a = 0; a < n; ++a) {
      for (int b = a + 1; b < n; ++b) {
        const std::vector<float>& pa = patches[a][l];
        const std::vector<float>& pb = patches[b][l];
        double zncc = 0;  // a patch off the image or flat at this depth matches nothing
        if (!pa.empty() && !pb.empty()) {
          for (std::size_t q = 0; q < pa.size(); ++q) zncc += pa[q] * pb[q];
        }
        sum += (1 - zncc) / 2;
        ++pairs;
      }
    }
    cost[l] = static_cast<float>(sum / pairs);
  }
  return n;
}

// M_c: a vertex per valid node, two triangles per cell of valid nodes (one where three are),
// counter-clockwise seen from +x; a triangle across a depth step steeper than the tilt limit
// (a discontinuity, not surface) is left out.
TriangleMesh MakeMesh(const FaceGridSurface& s, double max_step_m) {
  TriangleMesh mesh;
  std::vector<std::uint32_t> vertex(s.depth_m.size(), 0);
  for (int j = 0; j < s.rows; ++j) {
    for (int c = 0; c < s.cols; ++c) {
      const int i = s.Index(c, j);
      if (!s.valid[i]) continue;
      vertex[i] = static_cast<std::uint32_t>(mesh.vertices_in_world.size());
      mesh.vertices_in_world.push_back(
          (s.face.world_from_face * s.PointInFace(c, j, s.depth_m[i])).cast<float>());
    }
  }
  const auto add = [&](int a, int b, int c) {
    if (!s.valid[a] || !s.valid[b] || !s.valid[c]) return;
    const float lo = std::min({s.depth_m[a], s.depth_m[b], s.depth_m[c]});
    const float hi = std::max({s.depth_m[a], s.depth_m[b], s.depth_m[c]});
    if (hi - lo > max_step_m) return;
    mesh.faces.push_back({vertex[a], vertex[b], vertex[c]});
  };
  for (int j = 0; j + 1 < s.rows; ++j) {
    for (int c = 0; c + 1 < s.cols; ++c) {
      const int v00 = s.Index(c, j), v10 = s.Index(c + 1, j);
      const int v01 = s.Index(c, j + 1), v11 = s.Index(c + 1, j + 1);
      // Split along the diagonal whose ends are both valid, so that a cell with three valid
      // nodes still gets its triangle.
      if (s.valid[v00] && s.valid[v11]) {
        add(v00, v10, v11);
        add(v00, v11, v01);
      } else {
        add(v00, v10, v01);
        add(v10, v11, v01);
      }
    }
  }
  return mesh;
}

}  // namespace

Status FaceGridOptions::Validate() const {
  if (!(spacing_m >= 0.0005 && spacing_m <= 0.02)) {
    return InvalidArgument("face grid: spacing_m must be in [0.0005, 0.02] m, e.g. 0.0025");
  }
  if (!(width_m >= 4 * spacing_m && height_m >= 4 * spacing_m && width_m <= 0.5 &&
        height_m <= 0.5)) {
    return InvalidArgument(
        "face grid: width_m and height_m must span at least 4 nodes and at most 0.5 m, e.g. "
        "0.14 × 0.16");
  }
  if (width_m * height_m / (spacing_m * spacing_m) > 4e6) {
    return InvalidArgument("face grid: more than 4 million nodes; raise spacing_m");
  }
  if (!std::isfinite(centre_z_m) || std::abs(centre_z_m) > 0.5) {
    return InvalidArgument("face grid: centre_z_m must be finite and within ±0.5 m");
  }
  if (!(slab_front_m > 0 && slab_behind_m > 0 && slab_front_m <= 1 && slab_behind_m <= 1)) {
    return InvalidArgument("face grid: slab_front_m and slab_behind_m must be in (0, 1] m");
  }
  if (!(max_surface_tilt_deg > 0 && max_surface_tilt_deg < 90)) {
    return InvalidArgument("face grid: max_surface_tilt_deg must be in (0, 90), e.g. 70");
  }
  if (!(depth_step_m >= 1e-5 && depth_step_m <= 0.01)) {
    return InvalidArgument("face grid: depth_step_m (α) must be in [1e-5, 0.01] m, e.g. 0.001");
  }
  if (half_labels < 1 || half_labels > 200) {
    return InvalidArgument("face grid: half_labels must be in [1, 200], e.g. 10");
  }
  if (reference_smoothing_passes < 0 || reference_smoothing_passes > 50) {
    return InvalidArgument("face grid: reference_smoothing_passes must be in [0, 50], e.g. 3");
  }
  if (patch_half_size < 1 || patch_half_size > 10) {
    return InvalidArgument("face grid: patch_half_size must be in [1, 10], e.g. 3");
  }
  if (!(patch_spacing_m > 0 && patch_spacing_m <= 0.01)) {
    return InvalidArgument("face grid: patch_spacing_m must be in (0, 0.01] m, e.g. 0.0015");
  }
  if (!(max_view_obliquity_deg > 0 && max_view_obliquity_deg < 90)) {
    return InvalidArgument("face grid: max_view_obliquity_deg must be in (0, 90), e.g. 65");
  }
  if (!(visibility_tolerance_m >= 0 && visibility_tolerance_m <= 0.1)) {
    return InvalidArgument("face grid: visibility_tolerance_m must be in [0, 0.1] m");
  }
  if (!(min_patch_stddev >= 0 && min_patch_stddev <= 100)) {
    return InvalidArgument("face grid: min_patch_stddev must be in [0, 100] grey levels");
  }
  if (!(smoothness_per_m >= 0 && std::isfinite(smoothness_per_m))) {
    return InvalidArgument("face grid: smoothness_per_m (κ) must be finite and >= 0, e.g. 40");
  }
  if (smoothness_truncation_labels < 1) {
    return InvalidArgument("face grid: smoothness_truncation_labels must be >= 1, e.g. 4");
  }
  if (!(symmetry_weight >= 0 && std::isfinite(symmetry_weight))) {
    return InvalidArgument("face grid: symmetry_weight must be finite and >= 0, e.g. 1");
  }
  if (threads < 0) return InvalidArgument("face grid: threads must be >= 0 (0: one per core)");
  const Status bp = belief_propagation.Validate();
  if (!bp.ok()) return InvalidArgument("face grid: belief_propagation: " + bp.ToString());
  return Status::Ok();
}

std::string FaceGridStats::Summary() const {
  char text[256];
  std::snprintf(text, sizeof(text),
                "%d nodes (%d on the face, %d photo), %d mirror edges, energy %.1f (from %.1f) "
                "after %d sweeps%s; %.2f s data + %.2f s BP",
                cols * rows, valid_nodes, photo_nodes, mirror_edges, energy, initial_energy,
                iterations, converged ? ", converged" : "", seconds_data, seconds_bp);
  return text;
}

std::vector<float> MeshZBuffer(const TriangleMesh& mesh, const Camera& camera, int x0, int y0,
                               int x1, int y1) {
  const int width = std::max(0, x1 - x0), height = std::max(0, y1 - y0);
  std::vector<float> zbuffer(static_cast<std::size_t>(width) * height, kInf);
  if (width == 0 || height == 0) return zbuffer;
  std::vector<Eigen::Vector3d> projected(mesh.vertices_in_world.size());
  for (std::size_t i = 0; i < projected.size(); ++i) {
    const Eigen::Vector3d p_in_cam =
        camera.cam_from_world * mesh.vertices_in_world[i].cast<double>();
    const auto pixel = camera.intrinsics.PixelFromCam(p_in_cam);
    projected[i] =
        pixel ? Eigen::Vector3d(pixel->x(), pixel->y(), p_in_cam.z()) : Eigen::Vector3d(0, 0, -1);
  }
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3d& a = projected[f[0]];
    const Eigen::Vector3d& b = projected[f[1]];
    const Eigen::Vector3d& c = projected[f[2]];
    // A triangle reaching behind the camera is left out: nothing stands that close to one.
    if (a.z() <= 0.01 || b.z() <= 0.01 || c.z() <= 0.01) continue;
    if (std::max({a.x(), b.x(), c.x()}) < x0 - 1 || std::min({a.x(), b.x(), c.x()}) > x1 ||
        std::max({a.y(), b.y(), c.y()}) < y0 - 1 || std::min({a.y(), b.y(), c.y()}) > y1) {
      continue;
    }
    RasterizeTriangle(a.head<2>(), b.head<2>(), c.head<2>(), x0, y0, x1, y1,
                      [&](int x, int y, double w0, double w1, double w2) {
                        const float z = static_cast<float>(w0 * a.z() + w1 * b.z() + w2 * c.z());
                        float& slot = zbuffer[static_cast<std::size_t>(y - y0) * width + (x - x0)];
                        slot = std::min(slot, z);
                      });
  }
  return zbuffer;
}

Result<FaceGridSurface> ReconstructFaceSurface(const TriangleMesh& mesh, const FaceFrame& face,
                                               const std::vector<GazeView>& views,
                                               const FaceGridOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  if (mesh.faces.empty()) {
    return InvalidArgument("face grid: the input mesh has no faces; pass the frame's mesh");
  }
  const Status mesh_ok = mesh.Validate();
  if (!mesh_ok.ok()) return InvalidArgument("face grid: input mesh: " + mesh_ok.ToString());
  if (views.empty()) return InvalidArgument("face grid: no views; pass the frame set's views");
  for (std::size_t k = 0; k < views.size(); ++k) {
    if (views[k].image.empty() ||
        (views[k].image.type() != CV_8UC3 && views[k].image.type() != CV_8UC1)) {
      return InvalidArgument("face grid: view " + std::to_string(k) +
                             " has no CV_8UC3 / CV_8UC1 pixels");
    }
  }

  Grid g = MakeGrid(options);
  RasterizeInput(mesh, face, options, &g);
  const int valid_nodes = static_cast<int>(std::count(g.valid.begin(), g.valid.end(), 1));
  if (valid_nodes == 0) {
    return NotFound(
        "face grid: the input mesh has no front-facing surface in the window; check the face "
        "frame (x out of the face) and the window's size and centre");
  }
  MakeReference(options, &g);

  // The data term.
  const int labels = 2 * options.half_labels + 1;
  const int margin_px = 8;
  const std::vector<PreparedView> prepared =
      PrepareViews(mesh, face, views, g, margin_px, options.threads);
  std::vector<float> photo(static_cast<std::size_t>(g.size()) * labels, 0.0F);
  std::vector<int> view_count(g.size(), 0);
  ParallelFor(g.rows, options.threads, [&](int j) {
    for (int c = 0; c < g.cols; ++c) {
      const int i = g.Index(c, j);
      if (!g.valid[i]) continue;
      view_count[i] = NodePhotoCost(
          g, c, j, face, prepared, options,
          std::span<float>(photo.data() + static_cast<std::size_t>(i) * labels, labels));
    }
  });
  int photo_nodes = 0;
  double views_sum = 0;
  for (int i = 0; i < g.size(); ++i) {
    if (!g.valid[i]) continue;
    views_sum += view_count[i];
    if (view_count[i] >= 2) ++photo_nodes;
  }
  if (photo_nodes < kMinPhotoShare * valid_nodes) {
    return FailedPrecondition(
        "face grid: only " + std::to_string(photo_nodes) + " of " + std::to_string(valid_nodes) +
        " face nodes are seen by two views with texture; the views do not see the face (check "
        "the calibration, the face frame and that the views are of this frame)");
  }
  const double seconds_data = SecondsSince(start);

  // The field: valid nodes only.
  std::vector<int> node_of(g.size(), -1);
  std::vector<int> grid_of;
  for (int i = 0; i < g.size(); ++i) {
    if (!g.valid[i]) continue;
    node_of[i] = static_cast<int>(grid_of.size());
    grid_of.push_back(i);
  }
  PairwiseMrf field;
  field.node_count = static_cast<int>(grid_of.size());
  field.label_count = labels;
  field.unary.resize(static_cast<std::size_t>(field.node_count) * labels);
  int mirror_edges = 0;
  for (int n = 0; n < field.node_count; ++n) {
    const int i = grid_of[n];
    const int c = i % g.cols, j = i / g.cols;
    const int m = g.Index(g.cols - 1 - c, j);
    // Eq. 17: the node's and its mirror's photo-consistency at the same depth; without the
    // prior (or without a mirror) the node's own, twice, to keep the weights comparable.
    const bool with_mirror = options.symmetry_prior && g.valid[m];
    for (int l = 0; l < labels; ++l) {
      const float own = photo[static_cast<std::size_t>(i) * labels + l];
      const float mirror = with_mirror ? photo[static_cast<std::size_t>(m) * labels + l] : own;
      field.unary[static_cast<std::size_t>(n) * labels + l] = own + mirror;
    }
    const auto link = [&](int other) {
      if (other < 0 || !g.valid[other]) return;
      field.edges.push_back({n, node_of[other],
                             static_cast<float>(options.smoothness_per_m * options.depth_step_m),
                             PairwiseKind::kTruncatedLinear,
                             static_cast<float>(options.smoothness_truncation_labels)});
    };
    if (c + 1 < g.cols) link(g.Index(c + 1, j));
    if (j + 1 < g.rows) link(g.Index(c, j + 1));
    if (with_mirror && c < g.cols - 1 - c && options.symmetry_weight > 0) {
      field.edges.push_back(
          {n, node_of[m], static_cast<float>(options.symmetry_weight), PairwiseKind::kPotts, 1.0F});
      ++mirror_edges;
    }
  }
  const auto bp_start = std::chrono::steady_clock::now();
  ENSEMBLE_ASSIGN_OR_RETURN(BeliefPropagationResult bp,
                            MinimizeByBeliefPropagation(field, options.belief_propagation));
  const double seconds_bp = SecondsSince(bp_start);

  FaceGridSurface out;
  out.face = face;
  out.cols = g.cols;
  out.rows = g.rows;
  out.spacing_m = g.spacing_m;
  out.centre_z_m = g.centre_z_m;
  out.input_depth_m = g.input_x;
  out.reference_m = g.reference_x;
  out.valid = g.valid;
  out.depth_m.assign(g.size(), kNaN);
  out.label.assign(g.size(), 0);
  for (int n = 0; n < field.node_count; ++n) {
    const int i = grid_of[n];
    out.label[i] = static_cast<std::int16_t>(bp.labels[n] - options.half_labels);
    out.depth_m[i] = static_cast<float>(g.reference_x[i] + out.label[i] * options.depth_step_m);
  }
  const double max_step_m =
      1.5 * g.spacing_m * std::tan(options.max_surface_tilt_deg * kDegToRad) * std::sqrt(2.0);
  out.mesh = MakeMesh(out, max_step_m);

  FaceGridStats& st = out.stats;
  st.cols = g.cols;
  st.rows = g.rows;
  st.valid_nodes = valid_nodes;
  st.photo_nodes = photo_nodes;
  st.mirror_edges = mirror_edges;
  st.mean_views = views_sum / valid_nodes;
  st.initial_energy = bp.initial_energy;
  st.energy = bp.energy;
  st.iterations = bp.iterations;
  st.converged = bp.converged;
  st.seconds_data = seconds_data;
  st.seconds_bp = seconds_bp;
  st.seconds_total = SecondsSince(start);
  return out;
}

}  // namespace ensemble::gaze
