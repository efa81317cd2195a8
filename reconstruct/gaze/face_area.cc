#include "reconstruct/gaze/face_area.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <numeric>

#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

namespace ensemble::gaze {
namespace {

std::string CascadePath(const std::string& name) {
  if (!name.empty() && name.front() == '/') return name;
  return std::string(ENSEMBLE_OPENCV_CASCADE_DIR) + "/" + name;
}

// Union-find over vertex indices, for clusters and connected face areas.
struct DisjointSets {
  explicit DisjointSets(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  std::uint32_t Find(std::uint32_t i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  }
  void Join(std::uint32_t a, std::uint32_t b) { parent[Find(a)] = Find(b); }
  std::vector<std::uint32_t> parent;
};

cv::Mat Grey(const cv::Mat& image) {
  if (image.channels() == 1) return image;
  cv::Mat grey;
  cv::cvtColor(image, grey, cv::COLOR_RGB2GRAY);
  return grey;
}

}  // namespace

Status FaceAreaOptions::Validate() const {
  if (cascades.empty()) {
    return InvalidArgument("face area: no cascade files given; name at least one of opencv-data's");
  }
  if (!(cascade_scale_step > 1.0 && cascade_scale_step < 2.0)) {
    return InvalidArgument("face area: cascade_scale_step must be in (1, 2), e.g. 1.08");
  }
  if (cascade_min_neighbours < 0) {
    return InvalidArgument("face area: cascade_min_neighbours must be >= 0");
  }
  if (!(face_width_m > 0.05 && face_width_m < 0.5) || !(detect_face_px >= 20) ||
      !(max_magnification >= 1)) {
    return InvalidArgument(
        "face area: face_width_m must be in (0.05, 0.5) m, detect_face_px >= 20 (a cascade's "
        "window) and max_magnification >= 1");
  }
  if (!(min_box_scale > 0 && max_box_scale > min_box_scale)) {
    return InvalidArgument(
        "face area: the box scales must satisfy 0 < min_box_scale < max_box_scale");
  }
  if (!(upper_band_m > 0.1) || !(cluster_cell_m > 0.01)) {
    return InvalidArgument("face area: upper_band_m must exceed 0.1 m and cluster_cell_m 0.01 m");
  }
  if (min_votes < 1 || !(min_vote_fraction >= 0 && min_vote_fraction <= 1)) {
    return InvalidArgument("face area: min_votes must be >= 1 and min_vote_fraction in [0, 1]");
  }
  if (!(max_view_obliquity_deg > 0 && max_view_obliquity_deg < 90)) {
    return InvalidArgument("face area: max_view_obliquity_deg must be in (0, 90)");
  }
  if (!(min_face_area_m2 >= 0)) return InvalidArgument("face area: min_face_area_m2 must be >= 0");
  if (!(hint_radius_m >= 0.1 && hint_radius_m <= 1) ||
      !(hint_max_view_deg >= max_view_obliquity_deg && hint_max_view_deg <= 180)) {
    return InvalidArgument(
        "face area: hint_radius_m must be in [0.1, 1] m (a head's size and more) and "
        "hint_max_view_deg in [max_view_obliquity_deg, 180]");
  }
  return Status::Ok();
}

std::vector<Eigen::Vector3f> VertexNormals(const TriangleMesh& mesh) {
  std::vector<Eigen::Vector3f> normals(mesh.vertices_in_world.size(), Eigen::Vector3f::Zero());
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3f& a = mesh.vertices_in_world[f[0]];
    const Eigen::Vector3f area_normal =
        (mesh.vertices_in_world[f[1]] - a).cross(mesh.vertices_in_world[f[2]] - a);
    for (std::uint32_t v : f) normals[v] += area_normal;
  }
  for (auto& n : normals) {
    const float norm = n.norm();
    if (norm > 0) n /= norm;
  }
  return normals;
}

std::vector<std::vector<std::uint32_t>> UpperBodyRegions(const TriangleMesh& mesh,
                                                         double upper_band_m,
                                                         double cluster_cell_m) {
  const auto& vertices = mesh.vertices_in_world;
  if (vertices.empty()) return {};
  // Vertices in the same or neighbouring floor cells belong to one cluster.
  std::map<std::pair<long, long>, std::uint32_t> cell_first_vertex;
  DisjointSets sets(vertices.size());
  std::vector<std::pair<long, long>> cell_of(vertices.size());
  for (std::uint32_t v = 0; v < vertices.size(); ++v) {
    const std::pair<long, long> cell{std::lround(std::floor(vertices[v].x() / cluster_cell_m)),
                                     std::lround(std::floor(vertices[v].y() / cluster_cell_m))};
    cell_of[v] = cell;
    auto [it, inserted] = cell_first_vertex.emplace(cell, v);
    if (!inserted) sets.Join(v, it->second);
  }
  for (const auto& [cell, v] : cell_first_vertex) {
    for (long dx = -1; dx <= 1; ++dx) {
      for (long dy = -1; dy <= 1; ++dy) {
        auto it = cell_first_vertex.find({cell.first + dx, cell.second + dy});
        if (it != cell_first_vertex.end()) sets.Join(v, it->second);
      }
    }
  }
  std::map<std::uint32_t, float> top_of_cluster;
  for (std::uint32_t v = 0; v < vertices.size(); ++v) {
    auto [it, inserted] = top_of_cluster.emplace(sets.Find(v), vertices[v].z());
    if (!inserted) it->second = std::max(it->second, vertices[v].z());
  }
  std::map<std::uint32_t, std::vector<std::uint32_t>> regions;
  for (std::uint32_t v = 0; v < vertices.size(); ++v) {
    const std::uint32_t root = sets.Find(v);
    if (vertices[v].z() >= top_of_cluster[root] - upper_band_m) regions[root].push_back(v);
  }
  std::vector<std::vector<std::uint32_t>> out;
  for (auto& [root, region] : regions) out.push_back(std::move(region));
  return out;
}

std::vector<FaceHint> HintsFrom(const std::vector<FaceArea>& faces) {
  std::vector<FaceHint> hints;
  for (const FaceArea& face : faces)
    hints.push_back({face.centre_in_world, face.direction_in_world, {0, 0, 0}, {0, 0, 0}});
  return hints;
}

Result<FaceAreaFinder> FaceAreaFinder::Create(const FaceAreaOptions& options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  FaceAreaFinder finder;
  finder.options_ = options;
  for (const FaceAreaOptions::Cascade& spec : options.cascades) {
    auto cascade = std::make_shared<cv::CascadeClassifier>();
    const std::string path = CascadePath(spec.file);
    if (!cascade->load(path)) {
      return NotFound("face area: cannot load the cascade " + path +
                      "; install Debian's opencv-data (scripts/install-deps does)");
    }
    finder.cascades_.push_back(std::move(cascade));
  }
  return finder;
}

Result<FaceAreaResult> FaceAreaFinder::Find(const TriangleMesh& mesh,
                                            const std::vector<GazeView>& views,
                                            const std::vector<FaceHint>& hints) {
  if (mesh.faces.empty()) return InvalidArgument("face area: the mesh has no faces");
  for (std::size_t i = 0; i < views.size(); ++i) {
    if (views[i].image.empty() || views[i].image.depth() != CV_8U) {
      return InvalidArgument("face area: view " + std::to_string(i) +
                             " has no 8-bit image; give every view its frame");
    }
  }
  const auto& vertices = mesh.vertices_in_world;
  const std::vector<Eigen::Vector3f> normals = VertexNormals(mesh);
  const auto regions = UpperBodyRegions(mesh, options_.upper_band_m, options_.cluster_cell_m);

  // What each view searches: per region, its vertices near each hint inside it, or all of them.
  struct Search {
    std::vector<std::uint32_t> vertices;
    const FaceHint* hint = nullptr;
  };
  std::vector<Search> searches;
  const double hint_r2 = options_.hint_radius_m * options_.hint_radius_m;
  for (const auto& region : regions) {
    bool hinted = false;
    for (const FaceHint& hint : hints) {
      Search near{{}, &hint};
      for (std::uint32_t v : region) {
        if ((vertices[v].cast<double>() - hint.centre_in_world).squaredNorm() <= hint_r2) {
          near.vertices.push_back(v);
        }
      }
      if (near.vertices.empty()) continue;
      hinted = true;
      searches.push_back(std::move(near));
    }
    if (!hinted) searches.push_back({region, nullptr});
  }

  const double cos_max_obliquity =
      std::cos(options_.max_view_obliquity_deg * std::numbers::pi / 180);
  const double cos_hint_view = std::cos(options_.hint_max_view_deg * std::numbers::pi / 180);
  FaceAreaResult result;
  std::vector<int> votes(vertices.size(), 0);
  std::vector<int> seen(vertices.size(), 0);
  // Per vertex, the detections (indices into result.detections) that voted for it.
  std::vector<std::vector<int>> voters(vertices.size());

  for (std::size_t view_index = 0; view_index < views.size(); ++view_index) {
    const GazeView& view = views[view_index];
    const Camera& camera = view.camera;
    const Eigen::Vector3d centre = camera.CentreInWorld();
    const cv::Rect image_rect(0, 0, view.image.cols, view.image.rows);
    cv::Mat grey;
    bool searched = false;
    for (const Search& search : searches) {
      if (search.hint != nullptr &&
          search.hint->direction_in_world.dot(
              (centre - search.hint->centre_in_world).normalized()) < cos_hint_view) {
        continue;
      }
      // The searched vertices' box in this image, and how far they are.
      double min_x = 1e30, min_y = 1e30, max_x = -1e30, max_y = -1e30, depth_sum = 0;
      int projected = 0;
      for (std::uint32_t v : search.vertices) {
        const Eigen::Vector3d p = vertices[v].cast<double>();
        const auto pixel = camera.PixelFromWorld(p);
        if (!pixel) continue;
        min_x = std::min(min_x, pixel->x());
        max_x = std::max(max_x, pixel->x());
        min_y = std::min(min_y, pixel->y());
        max_y = std::max(max_y, pixel->y());
        depth_sum += (camera.cam_from_world * p).z();
        ++projected;
      }
      if (projected == 0) continue;
      const double pad = 0.1 * std::max(max_x - min_x, max_y - min_y) + 4;
      const cv::Rect box = cv::Rect(cv::Point(static_cast<int>(std::floor(min_x - pad)),
                                              static_cast<int>(std::floor(min_y - pad))),
                                    cv::Point(static_cast<int>(std::ceil(max_x + pad)),
                                              static_cast<int>(std::ceil(max_y + pad)))) &
                           image_rect;
      if (box.area() == 0) continue;
      searched = true;
      if (grey.empty()) grey = Grey(view.image);
      const double depth_m = depth_sum / projected;
      const double face_px = camera.intrinsics.fx * options_.face_width_m / depth_m;
      const double magnification =
          std::clamp(options_.detect_face_px / face_px, 0.25, options_.max_magnification);
      cv::Mat crop;
      cv::resize(grey(box), crop, cv::Size(), magnification, magnification,
                 magnification < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
      cv::equalizeHist(crop, crop);
      const double expected_px = face_px * magnification;
      const int min_px = static_cast<int>(options_.min_box_scale * expected_px);
      const int max_px = static_cast<int>(std::ceil(options_.max_box_scale * expected_px));
      const cv::Size min_size(min_px, min_px), max_size(max_px, max_px);
      cv::Mat mirrored;
      for (std::size_t c = 0; c < cascades_.size(); ++c) {
        std::vector<cv::Rect> found;
        cascades_[c]->detectMultiScale(crop, found, options_.cascade_scale_step,
                                       options_.cascade_min_neighbours, 0, min_size, max_size);
        if (options_.cascades[c].mirrored_too) {
          if (mirrored.empty()) cv::flip(crop, mirrored, 1);
          std::vector<cv::Rect> found_mirrored;
          cascades_[c]->detectMultiScale(mirrored, found_mirrored, options_.cascade_scale_step,
                                         options_.cascade_min_neighbours, 0, min_size, max_size);
          for (cv::Rect r : found_mirrored) {
            r.x = crop.cols - r.x - r.width;
            found.push_back(r);
          }
        }
        for (const cv::Rect& r : found) {
          FaceDetection2d detection;
          detection.view = static_cast<int>(view_index);
          detection.box_px = cv::Rect2d(box.x + r.x / magnification, box.y + r.y / magnification,
                                        r.width / magnification, r.height / magnification);
          result.detections.push_back(detection);
        }
      }
    }
    if (searched) ++result.views_searched;
    // Votes: a vertex whose front side this camera sees is "seen" (searched there or not: the
    // hints leave out views the cascades would find nothing in); inside a detection, voted.
    std::vector<int> detections_here;
    for (int d = 0; d < static_cast<int>(result.detections.size()); ++d) {
      if (result.detections[d].view == static_cast<int>(view_index)) detections_here.push_back(d);
    }
    for (const auto& region : regions) {
      for (std::uint32_t v : region) {
        const Eigen::Vector3d p = vertices[v].cast<double>();
        const Eigen::Vector3d to_camera = centre - p;
        if (normals[v].cast<double>().dot(to_camera) <= cos_max_obliquity * to_camera.norm()) {
          continue;
        }
        const auto pixel = camera.PixelFromWorld(p);
        if (!pixel || !camera.intrinsics.Contains(*pixel)) continue;
        ++seen[v];
        bool voted = false;
        for (int d : detections_here) {
          if (result.detections[d].box_px.contains(cv::Point2d(pixel->x(), pixel->y()))) {
            voters[v].push_back(d);
            voted = true;
          }
        }
        votes[v] += voted;
      }
    }
  }

  // M_f: the vertices enough cameras agree on, split into connected patches.
  std::vector<char> in_face(vertices.size(), 0);
  for (std::size_t v = 0; v < vertices.size(); ++v) {
    in_face[v] = votes[v] >= options_.min_votes &&
                 votes[v] >= options_.min_vote_fraction * std::max(seen[v], 1);
  }
  DisjointSets sets(vertices.size());
  std::vector<double> vertex_area(vertices.size(), 0);
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3f& a = vertices[f[0]];
    const double area = 0.5 * (vertices[f[1]] - a).cross(vertices[f[2]] - a).norm();
    for (int k = 0; k < 3; ++k) {
      vertex_area[f[k]] += area / 3;
      if (in_face[f[k]] && in_face[f[(k + 1) % 3]]) sets.Join(f[k], f[(k + 1) % 3]);
    }
  }
  std::map<std::uint32_t, FaceArea> patches;
  for (std::uint32_t v = 0; v < vertices.size(); ++v) {
    if (!in_face[v]) continue;
    FaceArea& face = patches[sets.Find(v)];
    face.vertices.push_back(v);
    face.area_m2 += vertex_area[v];
  }
  for (auto& [root, face] : patches) {
    if (face.area_m2 < options_.min_face_area_m2) continue;
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    Eigen::Vector3d direction = Eigen::Vector3d::Zero();
    std::vector<char> view_supports(views.size(), 0);
    for (std::uint32_t v : face.vertices) {
      centre += vertex_area[v] * vertices[v].cast<double>();
      direction += vertex_area[v] * normals[v].cast<double>();
      for (int d : voters[v]) {
        result.detections[d].supported = true;
        view_supports[result.detections[d].view] = 1;
      }
    }
    face.centre_in_world = centre / face.area_m2;
    face.direction_in_world = direction.normalized();
    face.supporting_views = std::accumulate(view_supports.begin(), view_supports.end(), 0);
    result.faces.push_back(std::move(face));
  }
  std::sort(result.faces.begin(), result.faces.end(),
            [](const FaceArea& a, const FaceArea& b) { return a.area_m2 > b.area_m2; });
  if (hints.empty()) return result;
  for (const FaceHint& hint : hints) {
    const bool found =
        std::any_of(result.faces.begin(), result.faces.end(), [&](const FaceArea& f) {
          return (f.centre_in_world - hint.centre_in_world).squaredNorm() <= hint_r2;
        });
    if (!found) return Find(mesh, views);
  }
  result.hinted = true;
  return result;
}

}  // namespace ensemble::gaze
