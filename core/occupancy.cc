#include "core/occupancy.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>

namespace ensemble {

Status VoxelGridSpec::Validate() const {
  if (!(voxel_m > 1e-4 && voxel_m < 10)) {
    return InvalidArgument("voxel size must be in (0.0001, 10) m, got " + std::to_string(voxel_m));
  }
  for (int d : dims) {
    if (d < 1 || d > 65535) return InvalidArgument("voxel grid dimensions must be in 1..65535");
  }
  if (!origin_in_world.allFinite()) return InvalidArgument("voxel grid origin is not finite");
  return Status::Ok();
}

std::array<int, 3> VoxelGridSpec::Unlinear(std::int64_t index) const {
  const int i = static_cast<int>(index % dims[0]);
  index /= dims[0];
  const int j = static_cast<int>(index % dims[1]);
  return {i, j, static_cast<int>(index / dims[1])};
}

VoxelGridSpec VoxelGridSpec::Covering(const Eigen::Vector3d& min_in_world,
                                      const Eigen::Vector3d& max_in_world, double voxel_m) {
  VoxelGridSpec spec;
  spec.voxel_m = voxel_m;
  spec.origin_in_world = min_in_world;
  for (int a = 0; a < 3; ++a) {
    spec.dims[a] = std::max(
        1, static_cast<int>(std::ceil((max_in_world[a] - min_in_world[a]) / voxel_m - 1e-9)));
  }
  return spec;
}

void OccupancyGrid::Normalize() {
  if (labels.empty()) {
    std::sort(occupied.begin(), occupied.end());
    occupied.erase(std::unique(occupied.begin(), occupied.end()), occupied.end());
    return;
  }
  ENSEMBLE_CHECK(labels.size() == occupied.size(), "one label per voxel");
  std::vector<std::size_t> order(occupied.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return occupied[a] < occupied[b]; });
  std::vector<std::int64_t> sorted;
  std::vector<std::uint8_t> sorted_labels;
  for (std::size_t i : order) {
    if (!sorted.empty() && sorted.back() == occupied[i]) continue;
    sorted.push_back(occupied[i]);
    sorted_labels.push_back(labels[i]);
  }
  occupied = std::move(sorted);
  labels = std::move(sorted_labels);
}

bool OccupancyGrid::Contains(std::int64_t linear) const {
  return std::binary_search(occupied.begin(), occupied.end(), linear);
}

std::int64_t OccupancyGrid::IntersectionCount(const OccupancyGrid& other) const {
  std::int64_t count = 0;
  auto a = occupied.begin(), b = other.occupied.begin();
  while (a != occupied.end() && b != other.occupied.end()) {
    if (*a < *b)
      ++a;
    else if (*b < *a)
      ++b;
    else {
      ++count;
      ++a;
      ++b;
    }
  }
  return count;
}

double OccupancyGrid::IoU(const OccupancyGrid& other) const {
  const std::int64_t inter = IntersectionCount(other);
  const std::int64_t uni =
      static_cast<std::int64_t>(occupied.size() + other.occupied.size()) - inter;
  return uni == 0 ? 1.0 : static_cast<double>(inter) / static_cast<double>(uni);
}

namespace {
constexpr char kMagic[4] = {'E', 'N', 'S', 'O'};
constexpr std::uint32_t kVersion = 1;
}  // namespace

Status WriteOccupancy(const OccupancyGrid& occ, const std::string& path) {
  ENSEMBLE_RETURN_IF_ERROR(occ.grid.Validate());
  std::ofstream out(path, std::ios::binary);
  if (!out) return IoError("cannot write '" + path + "'");
  out.write(kMagic, 4);
  out.write(reinterpret_cast<const char*>(&kVersion), 4);
  out.write(reinterpret_cast<const char*>(occ.grid.origin_in_world.data()), 24);
  out.write(reinterpret_cast<const char*>(&occ.grid.voxel_m), 8);
  for (int d : occ.grid.dims) {
    const auto d32 = static_cast<std::int32_t>(d);
    out.write(reinterpret_cast<const char*>(&d32), 4);
  }
  if (!occ.labels.empty() && occ.labels.size() != occ.occupied.size()) {
    return InvalidArgument("occupancy has " + std::to_string(occ.labels.size()) + " labels for " +
                           std::to_string(occ.occupied.size()) + " voxels");
  }
  const auto count = static_cast<std::uint64_t>(occ.occupied.size());
  const std::uint8_t has_labels = occ.labels.empty() ? 0 : 1;
  out.write(reinterpret_cast<const char*>(&count), 8);
  out.write(reinterpret_cast<const char*>(&has_labels), 1);
  out.write(reinterpret_cast<const char*>(occ.occupied.data()),
            static_cast<std::streamsize>(count * sizeof(std::int64_t)));
  if (has_labels)
    out.write(reinterpret_cast<const char*>(occ.labels.data()),
              static_cast<std::streamsize>(count));
  if (!out) return IoError("cannot write '" + path + "' (disk full?)");
  return Status::Ok();
}

Result<OccupancyGrid> ReadOccupancy(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound("cannot open occupancy file '" + path + "'");
  char magic[4];
  std::uint32_t version = 0;
  in.read(magic, 4);
  in.read(reinterpret_cast<char*>(&version), 4);
  if (!in || std::memcmp(magic, kMagic, 4) != 0 || version != kVersion) {
    return InvalidArgument("'" + path + "' is not an Ensemble occupancy file (version 1)");
  }
  OccupancyGrid occ;
  in.read(reinterpret_cast<char*>(occ.grid.origin_in_world.data()), 24);
  in.read(reinterpret_cast<char*>(&occ.grid.voxel_m), 8);
  for (int& d : occ.grid.dims) {
    std::int32_t d32 = 0;
    in.read(reinterpret_cast<char*>(&d32), 4);
    d = d32;
  }
  std::uint64_t count = 0;
  std::uint8_t has_labels = 0;
  in.read(reinterpret_cast<char*>(&count), 8);
  in.read(reinterpret_cast<char*>(&has_labels), 1);
  if (!in || has_labels > 1) return DataLoss("'" + path + "' is truncated");
  ENSEMBLE_RETURN_IF_ERROR(occ.grid.Validate().WithContext(path));
  if (count > static_cast<std::uint64_t>(occ.grid.VoxelCount()))
    return DataLoss("'" + path + "': bad count");
  occ.occupied.resize(count);
  in.read(reinterpret_cast<char*>(occ.occupied.data()), static_cast<std::streamsize>(count * 8));
  if (has_labels) {
    occ.labels.resize(count);
    in.read(reinterpret_cast<char*>(occ.labels.data()), static_cast<std::streamsize>(count));
  }
  if (!in) return DataLoss("'" + path + "' is truncated");
  for (std::size_t i = 0; i < count; ++i) {
    if (occ.occupied[i] < 0 || occ.occupied[i] >= occ.grid.VoxelCount() ||
        (i > 0 && occ.occupied[i] <= occ.occupied[i - 1])) {
      return DataLoss("'" + path + "': voxel indices are not sorted and in range");
    }
  }
  return occ;
}

}  // namespace ensemble
