#include "reconstruct/mesh.h"

#include <algorithm>
#include <array>
#include <barrier>
#include <bit>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <string>
#include <thread>
#include <utility>

#include <Eigen/Geometry>

#include "core/parallel.h"

namespace ensemble::reconstruct {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// Part t of `parts` about equal parts of [0, n).
std::pair<std::size_t, std::size_t> PartOf(std::size_t n, int parts, int t) {
  return {n * static_cast<std::size_t>(t) / parts, n * static_cast<std::size_t>(t + 1) / parts};
}

// Less work than this per thread is done on one: a thread's start costs more.
constexpr std::size_t kVoxelsPerPart = std::size_t{1} << 16;
constexpr std::size_t kVerticesPerThread = std::size_t{1} << 14;

// ---- The lattice-point table ------------------------------------------------------------------
//
// A lattice point p is the common corner of a 2 × 2 × 2 block of voxels; voxel b (0..7) of the
// block is p − (1, 1, 1) + (b & 1, (b >> 1) & 1, (b >> 2) & 1), and bit b of the point's
// configuration says whether it is occupied. The twelve faces inside the block all touch p; face
// slot s = a * 4 + du + 2 dv lies across axis a between voxel `lower` = (du << u) | (dv << v) and
// `lower | (1 << a)`, where (u, v) = ((a + 1) % 3, (a + 2) % 3). The six half-edges from p run
// along ±axis; direction d = axis * 2 + (1 if positive).

constexpr int U(int a) {
  return (a + 1) % 3;
}
constexpr int V(int a) {
  return (a + 2) % 3;
}

constexpr int SlotOf(int lower, int axis) {
  return axis * 4 + ((lower >> U(axis)) & 1) + 2 * ((lower >> V(axis)) & 1);
}

struct LatticeTable {
  std::array<std::uint8_t, 256> fan_count{};
  std::array<std::array<std::uint8_t, 12>, 256> fan_of{};  // 0xff where the slot is no face
  std::array<std::uint8_t, 256> diagonal_dirs{};           // bit d: four faces meet on d
  // Where each cycle's vertex starts, relative to the lattice point: the mean of the centres of
  // its faces (where the lines between the voxel centres cross the voxel surface).
  std::array<std::array<Eigen::Array4f, 8>, 256> start_offset{};
};

LatticeTable BuildTable(DiagonalContact rule) {
  LatticeTable table;
  for (int config = 0; config < 256; ++config) {
    const auto occupied = [config](int voxel) { return ((config >> voxel) & 1) != 0; };
    std::array<int, 12> parent;
    std::iota(parent.begin(), parent.end(), 0);
    const auto find = [&parent](int x) {
      while (parent[x] != x) x = parent[x] = parent[parent[x]];
      return x;
    };
    std::array<int, 12> pairings{};
    const auto pair = [&](int s0, int s1) {
      ++pairings[s0];
      ++pairings[s1];
      parent[find(s0)] = find(s1);
    };
    std::array<bool, 12> is_face{};
    for (int a = 0; a < 3; ++a) {
      for (int lower = 0; lower < 8; ++lower) {
        if ((lower >> a) & 1) continue;
        is_face[SlotOf(lower, a)] = occupied(lower) != occupied(lower | (1 << a));
      }
    }
    for (int axis = 0; axis < 3; ++axis) {
      for (int positive = 0; positive < 2; ++positive) {
        const int u = U(axis), v = V(axis);
        const int side = positive << axis;
        // The four voxels round the half-edge, in cyclic order, and the faces between them.
        const std::array<int, 4> ring = {side, side | (1 << u), side | (1 << u) | (1 << v),
                                         side | (1 << v)};
        std::array<int, 4> faces;
        std::array<bool, 4> boundary;
        for (int i = 0; i < 4; ++i) {
          const int x = ring[i], y = ring[(i + 1) % 4];
          faces[i] = SlotOf(std::min(x, y), std::countr_zero(static_cast<unsigned>(x ^ y)));
          boundary[i] = occupied(x) != occupied(y);
        }
        const int count = static_cast<int>(std::count(boundary.begin(), boundary.end(), true));
        if (count == 2) {
          int first = -1;
          for (int i = 0; i < 4; ++i) {
            if (!boundary[i]) continue;
            if (first < 0) {
              first = faces[i];
            } else {
              pair(first, faces[i]);
            }
          }
        } else if (count == 4) {
          table.diagonal_dirs[config] |= static_cast<std::uint8_t>(1 << (axis * 2 + positive));
          // Voxel ring[i] is bounded by faces[i − 1] and faces[i]; pair round the occupied
          // voxels (separate) or round the empty ones (join).
          const bool ring0_occupied = occupied(ring[0]);
          const bool pair_round_ring0 = (rule == DiagonalContact::kSeparate) == ring0_occupied;
          if (pair_round_ring0) {  // round ring[0] and ring[2]
            pair(faces[3], faces[0]);
            pair(faces[1], faces[2]);
          } else {  // round ring[1] and ring[3]
            pair(faces[0], faces[1]);
            pair(faces[2], faces[3]);
          }
        }
      }
    }
    std::array<int, 12> fan_of_root;
    fan_of_root.fill(-1);
    int fans = 0;
    for (int s = 0; s < 12; ++s) {
      table.fan_of[config][s] = 0xff;
      if (!is_face[s]) continue;
      ENSEMBLE_CHECK(pairings[s] == 2, "lattice table: face slot ", s, " of configuration ", config,
                     " paired ", pairings[s], " times");
      const int root = find(s);
      if (fan_of_root[root] < 0) fan_of_root[root] = fans++;
      table.fan_of[config][s] = static_cast<std::uint8_t>(fan_of_root[root]);
    }
    ENSEMBLE_CHECK(fans <= 8, "lattice table: ", fans, " cycles at one point");
    table.fan_count[config] = static_cast<std::uint8_t>(fans);
    std::array<int, 8> faces_in_fan{};
    for (auto& offset : table.start_offset[config]) offset.setZero();
    for (int s = 0; s < 12; ++s) {
      if (!is_face[s]) continue;
      const int fan = table.fan_of[config][s], a = s / 4;
      Eigen::Array4f centre = Eigen::Array4f::Zero();  // the face's centre, relative to p
      centre[U(a)] = static_cast<float>(s & 1) - 0.5f;
      centre[V(a)] = static_cast<float>((s >> 1) & 1) - 0.5f;
      table.start_offset[config][fan] += centre;
      ++faces_in_fan[fan];
    }
    for (int f = 0; f < fans; ++f)
      table.start_offset[config][f] /= static_cast<float>(faces_in_fan[f]);
  }
  return table;
}

const LatticeTable& TableFor(DiagonalContact rule) {
  static const LatticeTable join = BuildTable(DiagonalContact::kJoin);
  static const LatticeTable separate = BuildTable(DiagonalContact::kSeparate);
  return rule == DiagonalContact::kJoin ? join : separate;
}

// Bits x and x + 1 of a bit row (bit x of word x / 64).
inline unsigned TwoBits(const std::uint64_t* row, int x) {
  const int w = x >> 6, s = x & 63;
  std::uint64_t bits = row[w] >> s;
  if (s == 63) bits |= row[w + 1] << 1;
  return static_cast<unsigned>(bits & 3u);
}

// Sets bits [from, from + count) of a bit row.
inline void SetBits(std::uint64_t* row, int from, int count) {
  const int last = from + count - 1;
  const int w0 = from >> 6, w1 = last >> 6;
  const std::uint64_t head = ~std::uint64_t{0} << (from & 63);
  const std::uint64_t tail = ~std::uint64_t{0} >> (63 - (last & 63));
  if (w0 == w1) {
    row[w0] |= head & tail;
    return;
  }
  row[w0] |= head;
  for (int w = w0 + 1; w < w1; ++w) row[w] = ~std::uint64_t{0};
  row[w1] |= tail;
}

// Consecutive occupied voxels along one grid row: voxels (i .. i + length − 1, j, k), the first
// of them at position `first` of the occupancy's list.
struct VoxelRun {
  std::int32_t i, j, k, length;
  std::uint32_t first;
};

// A quad whose edges include a diagonal edge: it becomes a polygon (corners and edge midpoints)
// fanned round a vertex at its centre.
struct SpecialQuad {
  std::array<std::uint32_t, 4> corner;  // CCW round +axis: c(1,1), c(0,1), c(0,0), c(1,0)
  std::array<std::uint32_t, 4> midpoint = {0, 0, 0, 0};
  std::array<int, 3> p;  // the lattice point whose block holds the quad (relative)
  std::uint8_t axis = 0;
  std::uint8_t diagonal_edges = 0;  // bit i: edge i (corner i → corner i + 1) is diagonal
  bool outward_positive = true;     // the occupied voxel is on the − side of the quad
  std::uint8_t label = 0;
};

struct EdgeKey {
  std::int64_t key;
  std::uint32_t special;
  std::uint8_t edge;
  bool operator<(const EdgeKey& other) const { return key < other.key; }
};

// The corners of a quad, counter-clockwise round +axis: c(du, dv) = p − du e_u − dv e_v.
constexpr std::array<std::array<int, 2>, 4> kCorners = {{{1, 1}, {0, 1}, {0, 0}, {1, 0}}};

// Neighbours, in six slots per vertex (a vertex of a voxel surface rarely has more; the rest go
// to an overflow list), so that the smoothing runs without branches.
constexpr int kSlots = 6;
constexpr std::uint32_t kNoNeighbour = std::numeric_limits<std::uint32_t>::max();
using Slots = std::array<std::uint32_t, kSlots>;
constexpr Slots kEmptySlots = {kNoNeighbour, kNoNeighbour, kNoNeighbour,
                               kNoNeighbour, kNoNeighbour, kNoNeighbour};

// The surface as a sweep builds it. Vertices are in lattice coordinates relative to the box,
// padded to four floats (the smoothing reads each neighbour with one vector load); each vertex's
// anchor is the centre of the box it stays in, on the voxel surface. Each polygon adds, for each
// of its directed rim edges a → b, b to a's neighbours; the polygon on the other side of the
// edge adds a to b's.
struct SurfaceParts {
  std::vector<Eigen::Array4f> positions;
  std::vector<Eigen::Array4f> anchors;
  std::vector<Slots> slots;
  std::vector<std::uint8_t> degree;
  std::vector<std::array<std::uint32_t, 2>> overflow;  // (vertex, neighbour) past six
  std::vector<std::array<std::uint32_t, 4>> quads;
  std::vector<std::uint8_t> quad_labels;
  std::vector<SpecialQuad> specials;
  // The vertex arrays are grown in steps (their new entries already hold empty slots and no
  // neighbours) and cut to `vertex_count` at the end.
  std::size_t vertex_count = 0;
  std::int64_t split_vertices = 0;

  void MakeRoom(std::size_t more) {
    if (vertex_count + more <= positions.size()) return;
    const std::size_t size = std::max(2 * positions.size(), vertex_count + more);
    positions.resize(size);
    anchors.resize(size);
    slots.resize(size, kEmptySlots);
    degree.resize(size, 0);
  }
  void AddVertex(const Eigen::Array4f& at, const Eigen::Array4f& anchor) {
    MakeRoom(1);
    positions[vertex_count] = at;
    anchors[vertex_count] = anchor;
    ++vertex_count;
  }
  void AddNeighbour(std::uint32_t a, std::uint32_t b) {
    std::uint8_t& d = degree[a];
    if (d < kSlots) {
      slots[a][d] = b;
    } else {
      ENSEMBLE_CHECK(d < 255, "meshing: a vertex with 255 neighbours");
      overflow.push_back({a, b});
    }
    ++d;
  }
};

// What every part of the sweep reads: the occupancy as runs, and its bounding box.
struct SweepInput {
  const std::vector<VoxelRun>& runs;
  const std::vector<std::uint8_t>* labels;  // per occupied voxel, or null
  const LatticeTable& table;
  int i0, j0, k0;  // the box's first voxel
  int nx, ny, nz;  // voxels in the box
  std::size_t occupied;
  bool smooth;  // vertices start at their faces' centres (else on the lattice point)
};

// The first run in voxel slice k or above (runs are sorted by slice).
std::size_t FirstRunFrom(const std::vector<VoxelRun>& runs, int k) {
  return static_cast<std::size_t>(
      std::partition_point(runs.begin(), runs.end(), [k](const VoxelRun& r) { return r.k < k; }) -
      runs.begin());
}

// A part of the sweep: lattice slices [z_begin, z_end) (relative to the box; the last is nz).
struct SweptSlices {
  SurfaceParts parts;
  // With z_begin > 0, vertices 0 .. ghost_vertices − 1 are those of lattice slice z_begin − 1,
  // which the part before emits: the quads of slice z_begin reach back to them.
  std::size_t ghost_vertices = 0;
  std::size_t last_slice_first_vertex = 0;  // the first vertex of slice z_end − 1
};

// The surface sweep: the occupancy is swept slice by slice (two slices of bit rows at a time),
// visiting only lattice points on the voxel surface.
SweptSlices SweepSlices(const SweepInput& in, int z_begin, int z_end) {
  SweptSlices out;
  SurfaceParts& parts = out.parts;
  const int nx = in.nx, ny = in.ny, nz = in.nz;
  const int lx = nx + 1, ly = ny + 1;  // lattice points per row, column
  const bool with_labels = in.labels != nullptr;
  // Voxel bit rows: voxel (x, y) of a slice (relative to the box) is bit x + 1 of row y + 1; the
  // rows and bits outside the box are zero, and every row has a zero word past its end.
  const int words = (nx + 2 + 63) / 64 + 1;
  const int rows = ny + 2;
  std::array<std::vector<std::uint64_t>, 2> bits = {
      std::vector<std::uint64_t>(static_cast<std::size_t>(rows) * words, 0),
      std::vector<std::uint64_t>(static_cast<std::size_t>(rows) * words, 0)};
  std::array<int, 2> row_min = {rows, rows}, row_max = {-1, -1};  // rows holding voxels
  std::array<std::vector<std::uint8_t>, 2> labels;
  if (with_labels) {
    for (auto& l : labels) l.resize(static_cast<std::size_t>(nx) * ny);
  }
  // Per lattice point of the current and previous lattice slices: its first vertex and its
  // configuration (valid only at points on the surface).
  std::array<std::vector<std::uint32_t>, 2> first_vertex = {
      std::vector<std::uint32_t>(static_cast<std::size_t>(lx) * ly),
      std::vector<std::uint32_t>(static_cast<std::size_t>(lx) * ly)};
  std::array<std::vector<std::uint8_t>, 2> configs = {
      std::vector<std::uint8_t>(static_cast<std::size_t>(lx) * ly),
      std::vector<std::uint8_t>(static_cast<std::size_t>(lx) * ly)};
  const auto voxels_before = [&](int k) {
    const std::size_t run = FirstRunFrom(in.runs, k);
    return run < in.runs.size() ? std::size_t{in.runs[run].first} : in.occupied;
  };
  // Room for this part and those after it, which are appended to it.
  const std::size_t voxels = in.occupied - voxels_before(in.k0 + z_begin - 1);
  parts.MakeRoom(voxels / 4 + 1024);
  parts.quads.reserve(voxels / 4 + 1024);
  if (with_labels) parts.quad_labels.reserve(parts.quads.capacity());

  // A part after the first starts one slice early: its ghost slice.
  const int z_start = z_begin > 0 ? z_begin - 1 : z_begin;
  std::size_t run_cursor = FirstRunFrom(in.runs, in.k0 + z_start - 1);  // next run to load
  // Loads voxel slice z (relative; may be −1 or nz: empty) into buffer z & 1.
  const auto load_slice = [&](int z) {
    const int b = z & 1;
    std::vector<std::uint64_t>& slice = bits[b];
    if (row_min[b] <= row_max[b]) {
      std::fill(slice.begin() + static_cast<std::ptrdiff_t>(row_min[b]) * words,
                slice.begin() + static_cast<std::ptrdiff_t>(row_max[b] + 1) * words, 0);
    }
    row_min[b] = rows;
    row_max[b] = -1;
    if (z < 0 || z >= nz) return;
    while (run_cursor < in.runs.size() && in.runs[run_cursor].k == in.k0 + z) {
      const VoxelRun& run = in.runs[run_cursor++];
      const int x = run.i - in.i0, y = run.j - in.j0, row = y + 1;
      SetBits(slice.data() + static_cast<std::size_t>(row) * words, x + 1, run.length);
      row_min[b] = std::min(row_min[b], row);
      row_max[b] = std::max(row_max[b], row);
      if (with_labels) {
        std::copy_n(in.labels->begin() + run.first, run.length,
                    labels[b].begin() + static_cast<std::ptrdiff_t>(y) * nx + x);
      }
    }
  };

  // For the quad across axis a at the lattice point p, corner c (counter-clockwise round +a:
  // c(1,1), c(0,1), c(0,0), c(1,0), where c(du, dv) = p − du e_u − dv e_v): how far back it is
  // in the slice buffers (rows, columns), whether it is in the previous slice, and its slot.
  struct CornerStep {
    int dy, dx;
    bool previous;
    int slot;
  };
  static constexpr std::array<std::array<CornerStep, 4>, 3> kSteps = [] {
    std::array<std::array<CornerStep, 4>, 3> steps{};
    for (int a = 0; a < 3; ++a) {
      for (int c = 0; c < 4; ++c) {
        const int du = kCorners[c][0], dv = kCorners[c][1];
        CornerStep& step = steps[a][c];
        step.slot = a * 4 + du + 2 * dv;
        if (a == 0) {  // u = y, v = z
          step = {du, 0, dv != 0, step.slot};
        } else if (a == 1) {  // u = z, v = x
          step = {0, dv, du != 0, step.slot};
        } else {  // u = x, v = y
          step = {dv, du, false, step.slot};
        }
      }
    }
    return steps;
  }();

  const LatticeTable& table = in.table;
  load_slice(z_start - 1);
  for (int z = z_start; z < z_end; ++z) {
    // Lattice slice z touches voxel slices z − 1 (lo) and z (hi).
    load_slice(z);
    const bool ghost = z < z_begin;
    if (z == z_begin) out.ghost_vertices = parts.vertex_count;
    if (z == z_end - 1) out.last_slice_first_vertex = parts.vertex_count;
    const int lo = (z - 1) & 1, hi = z & 1;
    const std::uint64_t* lo_bits = bits[lo].data();
    const std::uint64_t* hi_bits = bits[hi].data();
    const std::uint8_t* lo_labels = with_labels ? labels[lo].data() : nullptr;
    const std::uint8_t* hi_labels = with_labels ? labels[hi].data() : nullptr;
    std::array<std::uint32_t*, 2> first = {first_vertex[z & 1].data(),
                                           first_vertex[(z - 1) & 1].data()};
    std::array<std::uint8_t*, 2> config_of = {configs[z & 1].data(), configs[(z - 1) & 1].data()};
    const int r_min = std::min(row_min[lo], row_min[hi]);
    const int r_max = std::max(row_max[lo], row_max[hi]);
    if (r_min <= r_max) {
      // Lattice row y touches voxel rows y − 1 and y: bit rows y and y + 1.
      const int y_begin = std::max(0, r_min - 1), y_end = std::min(ny, r_max);
      for (int y = y_begin; y <= y_end; ++y) {
        const std::uint64_t* r00 = lo_bits + static_cast<std::size_t>(y) * words;  // dy 0, dz 0
        const std::uint64_t* r10 = r00 + words;                                    // dy 1, dz 0
        const std::uint64_t* r01 = hi_bits + static_cast<std::size_t>(y) * words;  // dy 0, dz 1
        const std::uint64_t* r11 = r01 + words;                                    // dy 1, dz 1
        for (int w = 0; w + 1 < words; ++w) {
          const std::uint64_t any = r00[w] | r10[w] | r01[w] | r11[w];
          const std::uint64_t all = r00[w] & r10[w] & r01[w] & r11[w];
          const std::uint64_t any_next = r00[w + 1] | r10[w + 1] | r01[w + 1] | r11[w + 1];
          const std::uint64_t all_next = r00[w + 1] & r10[w + 1] & r01[w + 1] & r11[w + 1];
          // Lattice point x touches voxel bits x and x + 1.
          const std::uint64_t any2 = any | (any >> 1) | (any_next << 63);
          const std::uint64_t all2 = all & ((all >> 1) | (all_next << 63));
          std::uint64_t active = any2 & ~all2;
          while (active != 0) {
            const int x = w * 64 + std::countr_zero(active);
            active &= active - 1;
            const unsigned config = TwoBits(r00, x) | (TwoBits(r10, x) << 2) |
                                    (TwoBits(r01, x) << 4) | (TwoBits(r11, x) << 6);
            const std::size_t here = static_cast<std::size_t>(y) * lx + x;
            parts.MakeRoom(8);  // at most eight cycles at a point (checked in BuildTable)
            first[0][here] = static_cast<std::uint32_t>(parts.vertex_count);
            config_of[0][here] = static_cast<std::uint8_t>(config);
            const int fans = table.fan_count[config];
            if (ghost) {  // numbered only: the part before places them
              parts.vertex_count += fans;
              continue;
            }
            parts.split_vertices += fans - 1;
            // Written a float at a time: a vector built on the stack and reloaded whole stalls
            // the store forwarding.
            const float at[3] = {static_cast<float>(x), static_cast<float>(y),
                                 static_cast<float>(z)};
            for (int f = 0; f < fans; ++f) {
              const float* offset = table.start_offset[config][f].data();
              float* position = parts.positions[parts.vertex_count].data();
              float* anchor = parts.anchors[parts.vertex_count].data();
              for (int c = 0; c < 3; ++c) {
                position[c] = in.smooth ? at[c] + offset[c] : at[c];
                anchor[c] = at[c];
              }
              position[3] = anchor[3] = 0.0f;
              ++parts.vertex_count;
            }
            // The quads whose largest corner is this point: between voxel 0 of the block and
            // voxels 1, 2, 4.
            const bool occupied0 = (config & 1u) != 0;
            for (int a = 0; a < 3; ++a) {
              if (occupied0 == (((config >> (1 << a)) & 1u) != 0)) continue;
              // (Named values, not an array: an array on the stack, written a value at a time
              // and copied whole, stalls the store forwarding.)
              const auto corner = [&](int c, std::uint8_t* cfg) {
                const CornerStep& step = kSteps[a][c];
                const std::size_t at_index =
                    here - static_cast<std::size_t>(step.dy) * lx - step.dx;
                *cfg = config_of[step.previous][at_index];
                return first[step.previous][at_index] + table.fan_of[*cfg][step.slot];
              };
              std::uint8_t config0, config1, config2, config3;
              std::uint32_t id0 = corner(0, &config0), id1 = corner(1, &config1);
              const std::uint32_t id2 = corner(2, &config2);
              std::uint32_t id3 = corner(3, &config3);
              const std::uint8_t corner_config[4] = {config0, config1, config2, config3};
              std::uint8_t label = 0;
              if (with_labels) {
                // Voxel 0 of the block is (x − 1, y − 1, z − 1); voxel 1 << a is one step along a.
                const std::ptrdiff_t v0 = static_cast<std::ptrdiff_t>(y - 1) * nx + (x - 1);
                if (occupied0) {
                  label = lo_labels[v0];
                } else if (a == 0) {
                  label = lo_labels[v0 + 1];
                } else if (a == 1) {
                  label = lo_labels[v0 + nx];
                } else {
                  label = hi_labels[v0];
                }
              }
              // Edge 0: c(1,1) → c(0,1) (+u from c(1,1)); 1: c(0,1) → c(0,0) (+v from c(0,1));
              // 2: c(0,0) → c(1,0) (+u from c(1,0)); 3: c(1,0) → c(1,1) (+v from c(1,1)).
              const int u_bit = U(a) * 2 + 1, v_bit = V(a) * 2 + 1;
              const unsigned diagonal =
                  ((table.diagonal_dirs[corner_config[0]] >> u_bit) & 1u) |
                  (((table.diagonal_dirs[corner_config[1]] >> v_bit) & 1u) << 1) |
                  (((table.diagonal_dirs[corner_config[3]] >> u_bit) & 1u) << 2) |
                  (((table.diagonal_dirs[corner_config[0]] >> v_bit) & 1u) << 3);
              if (diagonal == 0) {
                if (!occupied0) std::swap(id1, id3);  // reverse the orientation
                parts.quads.push_back({id0, id1, id2, id3});
                parts.AddNeighbour(id0, id1);
                parts.AddNeighbour(id1, id2);
                parts.AddNeighbour(id2, id3);
                parts.AddNeighbour(id3, id0);
                if (with_labels) parts.quad_labels.push_back(label);
              } else {
                SpecialQuad special;
                special.corner = {id0, id1, id2, id3};
                special.p = {x, y, z};
                special.axis = static_cast<std::uint8_t>(a);
                special.diagonal_edges = static_cast<std::uint8_t>(diagonal);
                special.outward_positive = occupied0;
                special.label = label;
                parts.specials.push_back(special);
              }
            }
          }
        }
      }
    }
  }
  ENSEMBLE_CHECK(run_cursor == FirstRunFrom(in.runs, in.k0 + z_end), "meshing slices ", z_begin,
                 "..", z_end, " loaded up to run ", run_cursor, " of ", in.runs.size());
  return out;
}

// Appends the part swept after `head` to it: the same vertices, neighbours (in the same order)
// and polygons as one sweep over both.
void AppendPart(SweptSlices& head, SweptSlices&& tail) {
  SurfaceParts& h = head.parts;
  SurfaceParts& t = tail.parts;
  const std::size_t ghosts = tail.ghost_vertices;
  const std::size_t shared_first = head.last_slice_first_vertex;
  ENSEMBLE_CHECK(h.vertex_count - shared_first == ghosts, "meshing: the parts disagree on ",
                 "the shared slice (", h.vertex_count - shared_first, " vs ", ghosts, " vertices)");
  const std::size_t head_count = h.vertex_count;
  const auto remap = [&](std::uint32_t id) -> std::uint32_t {
    if (id == kNoNeighbour) return id;
    return static_cast<std::uint32_t>(id < ghosts ? shared_first + id : head_count + id - ghosts);
  };
  const std::size_t added = t.vertex_count - ghosts;
  h.MakeRoom(added);
  for (std::size_t id = ghosts; id < t.vertex_count; ++id) {
    const std::size_t to = head_count + id - ghosts;
    h.positions[to] = t.positions[id];
    h.anchors[to] = t.anchors[id];
    for (int s = 0; s < kSlots; ++s) h.slots[to][s] = remap(t.slots[id][s]);
    h.degree[to] = t.degree[id];
  }
  h.vertex_count += added;
  // The shared slice's neighbours from the tail's quads come after those from the head's, as in
  // one sweep: the slots first, then the overflow, which keeps its order per vertex.
  for (std::size_t g = 0; g < ghosts; ++g) {
    const int in_slots = std::min<int>(t.degree[g], kSlots);
    for (int s = 0; s < in_slots; ++s) {
      h.AddNeighbour(static_cast<std::uint32_t>(shared_first + g), remap(t.slots[g][s]));
    }
  }
  for (const auto& [vertex, neighbour] : t.overflow) {
    if (vertex < ghosts) {
      h.AddNeighbour(remap(vertex), remap(neighbour));
    } else {
      h.overflow.push_back({remap(vertex), remap(neighbour)});
    }
  }
  h.quads.reserve(h.quads.size() + t.quads.size());
  for (const auto& q : t.quads)
    h.quads.push_back({remap(q[0]), remap(q[1]), remap(q[2]), remap(q[3])});
  h.quad_labels.insert(h.quad_labels.end(), t.quad_labels.begin(), t.quad_labels.end());
  for (SpecialQuad q : t.specials) {
    for (std::uint32_t& id : q.corner) id = remap(id);
    h.specials.push_back(q);
  }
  h.split_vertices += t.split_vertices;
  head.last_slice_first_vertex = remap(static_cast<std::uint32_t>(tail.last_slice_first_vertex));
}

}  // namespace

Status MeshOptions::Validate() const {
  if (smoothing_iterations < 0 || smoothing_iterations > 1000) {
    return InvalidArgument("mesh smoothing_iterations is " + std::to_string(smoothing_iterations) +
                           "; use 0 (no smoothing) to 1000");
  }
  if (!(max_offset_voxels > 0.0 && max_offset_voxels <= 1.0)) {
    return InvalidArgument("mesh max_offset_voxels is " + std::to_string(max_offset_voxels) +
                           "; it must lie in (0, 1] (0.5 keeps vertices in their surface cell)");
  }
  if (threads < 0) {
    return InvalidArgument("mesh threads is " + std::to_string(threads) +
                           "; use 0 (one per core) or more");
  }
  return Status::Ok();
}

Result<TriangleMesh> MeshFromOccupancy(const OccupancyGrid& occupancy, const MeshOptions& options,
                                       MeshStats* stats) {
  const Clock::time_point mesh_start = Clock::now();
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  ENSEMBLE_RETURN_IF_ERROR(occupancy.grid.Validate().WithContext("meshing an occupancy grid"));
  const std::vector<std::int64_t>& occupied = occupancy.occupied;
  const bool with_labels = options.face_labels && !occupancy.labels.empty();
  if (!occupancy.labels.empty() && occupancy.labels.size() != occupied.size()) {
    return InvalidArgument("occupancy has " + std::to_string(occupancy.labels.size()) +
                           " labels for " + std::to_string(occupied.size()) +
                           " voxels; it needs one per voxel or none");
  }
  MeshStats local_stats;
  MeshStats& st = stats != nullptr ? *stats : local_stats;
  st = MeshStats();
  st.occupied_voxels = static_cast<std::int64_t>(occupied.size());
  TriangleMesh mesh;
  if (occupied.empty()) {
    st.total_s = SecondsSince(mesh_start);
    return mesh;
  }
  if (occupied.size() >= (std::size_t{1} << 31)) {
    return OutOfRange("occupancy holds " + std::to_string(occupied.size()) +
                      " voxels; meshing takes at most 2^31 (use a coarser grid)");
  }
  if (occupied.front() < 0 || occupied.back() >= occupancy.grid.VoxelCount()) {
    return OutOfRange("occupancy holds voxel index " +
                      std::to_string(occupied.front() < 0 ? occupied.front() : occupied.back()) +
                      " outside its grid of " + std::to_string(occupancy.grid.VoxelCount()) +
                      " voxels");
  }

  // ---- Runs of consecutive voxels along grid rows, and their bounding box. ----
  const Clock::time_point extract_start = Clock::now();
  const std::int64_t gx = occupancy.grid.dims[0], gy = occupancy.grid.dims[1];
  const std::int64_t gxy = gx * gy;
  int i0 = std::numeric_limits<int>::max(), i1 = -1, j0 = i0, j1 = -1;
  const int k0 = static_cast<int>(occupied.front() / gxy);
  const int k1 = static_cast<int>(occupied.back() / gxy);
  std::vector<VoxelRun> runs;
  runs.reserve(occupied.size() / 8 + 16);
  {
    std::int64_t k = k0, k_base = k * gxy, j = 0, j_base = k_base;
    const std::size_t count = occupied.size();
    for (std::size_t n = 0; n < count;) {
      const std::int64_t index = occupied[n];
      if (n > 0 && index <= occupied[n - 1]) {
        return InvalidArgument("occupancy indices are not sorted and unique (at position " +
                               std::to_string(n) +
                               "); call OccupancyGrid::Normalize() before meshing");
      }
      while (index >= k_base + gxy) {
        ++k;
        k_base += gxy;
        j = 0;
        j_base = k_base;
      }
      while (index >= j_base + gx) {
        ++j;
        j_base += gx;
      }
      const std::int64_t i = index - j_base;
      const std::size_t limit = std::min<std::size_t>(count, n + static_cast<std::size_t>(gx - i));
      std::size_t m = n + 1;
      while (m < limit && occupied[m] == occupied[m - 1] + 1) ++m;
      runs.push_back({static_cast<std::int32_t>(i), static_cast<std::int32_t>(j),
                      static_cast<std::int32_t>(k), static_cast<std::int32_t>(m - n),
                      static_cast<std::uint32_t>(n)});
      i0 = std::min(i0, static_cast<int>(i));
      i1 = std::max(i1, static_cast<int>(i + (m - n) - 1));
      j0 = std::min(j0, static_cast<int>(j));
      j1 = std::max(j1, static_cast<int>(j));
      n = m;
    }
  }
  const int nx = i1 - i0 + 1, ny = j1 - j0 + 1, nz = k1 - k0 + 1;  // voxels in the box

  // The sweep in parts of about equal runs (so about equal surface), one per thread, each
  // numbering its own vertices; appended in order they are exactly what one sweep gives.
  const SweepInput input{runs,
                         with_labels ? &occupancy.labels : nullptr,
                         TableFor(options.diagonal_contact),
                         i0,
                         j0,
                         k0,
                         nx,
                         ny,
                         nz,
                         occupied.size(),
                         options.smoothing_iterations > 0};
  std::vector<int> z_bounds = {0};  // lattice slices of each part
  const int threads = ThreadsOrCores(options.threads);
  if (occupied.size() >= kVoxelsPerPart) {
    const int part_count = static_cast<int>(
        std::min<std::size_t>(static_cast<std::size_t>(threads), occupied.size() / kVoxelsPerPart));
    for (int p = 1; p < part_count; ++p) {
      const int z = runs[runs.size() * static_cast<std::size_t>(p) / part_count].k - k0;
      if (z > z_bounds.back()) z_bounds.push_back(z);
    }
  }
  z_bounds.push_back(nz + 1);
  std::vector<SweptSlices> swept(z_bounds.size() - 1);
  ParallelFor(static_cast<int>(swept.size()), threads,
              [&](int p) { swept[p] = SweepSlices(input, z_bounds[p], z_bounds[p + 1]); });
  for (std::size_t p = 1; p < swept.size(); ++p) AppendPart(swept[0], std::move(swept[p]));
  SurfaceParts& parts = swept[0].parts;
  std::vector<Eigen::Array4f>& positions = parts.positions;
  std::vector<Eigen::Array4f>& anchors = parts.anchors;
  std::vector<Slots>& slots = parts.slots;
  std::vector<std::uint8_t>& degree = parts.degree;
  std::vector<std::array<std::uint32_t, 2>>& overflow = parts.overflow;
  const std::vector<std::array<std::uint32_t, 4>>& quads = parts.quads;
  const std::vector<std::uint8_t>& quad_labels = parts.quad_labels;
  std::vector<SpecialQuad>& specials = parts.specials;
  std::size_t& vertex_count = parts.vertex_count;

  // ---- Diagonal edges: one midpoint vertex per pair of quads, shared by the pair. ----
  std::int64_t diagonal_edges = 0;
  if (!specials.empty()) {
    std::vector<EdgeKey> keys;
    for (std::uint32_t s = 0; s < specials.size(); ++s) {
      const SpecialQuad& q = specials[s];
      const int a = q.axis, u = U(a), v = V(a);
      // The pair is keyed by the voxel both of its quads bound (occupied: separate; empty: join)
      // and that voxel's edge.
      std::array<int, 3> voxel = {q.p[0] - 1, q.p[1] - 1, q.p[2] - 1};
      const bool lower_is_key =
          q.outward_positive == (options.diagonal_contact == DiagonalContact::kSeparate);
      if (!lower_is_key) ++voxel[a];
      for (int e = 0; e < 4; ++e) {
        if (((q.diagonal_edges >> e) & 1) == 0) continue;
        // The edge's lower end (a lattice point) and its axis.
        std::array<int, 3> from = q.p;
        int along;
        if (e == 0 || e == 3) {  // from c(1,1)
          from[u] -= 1;
          from[v] -= 1;
          along = e == 0 ? u : v;
        } else if (e == 1) {  // from c(0,1), along +v
          from[v] -= 1;
          along = v;
        } else {  // from c(1,0), along +u
          from[u] -= 1;
          along = u;
        }
        const int au = U(along), av = V(along);
        const int ou = from[au] - voxel[au], ov = from[av] - voxel[av];
        ENSEMBLE_CHECK(ou >= 0 && ou <= 1 && ov >= 0 && ov <= 1 && from[along] == voxel[along],
                       "meshing: diagonal edge not on its key voxel");
        const std::int64_t voxel_index = (std::int64_t{voxel[2]} * ny + voxel[1]) * nx + voxel[0];
        keys.push_back(
            {voxel_index * 12 + along * 4 + ou + 2 * ov, s, static_cast<std::uint8_t>(e)});
      }
    }
    std::sort(keys.begin(), keys.end());
    for (std::size_t n = 0; n < keys.size(); n += 2) {
      ENSEMBLE_CHECK(n + 1 < keys.size() && keys[n].key == keys[n + 1].key &&
                         (n + 2 >= keys.size() || keys[n + 2].key != keys[n].key),
                     "meshing: a diagonal edge is not shared by exactly two quads");
      const auto id = static_cast<std::uint32_t>(vertex_count);
      const SpecialQuad& q = specials[keys[n].special];
      const int e = keys[n].edge;
      // The midpoint of corner e and corner e + 1 (both lattice points of this quad).
      const int u = U(q.axis), v = V(q.axis);
      Eigen::Array4f mid(static_cast<float>(q.p[0]), static_cast<float>(q.p[1]),
                         static_cast<float>(q.p[2]), 0.0f);
      mid[u] -= 0.5f * static_cast<float>(kCorners[e][0] + kCorners[(e + 1) % 4][0]);
      mid[v] -= 0.5f * static_cast<float>(kCorners[e][1] + kCorners[(e + 1) % 4][1]);
      parts.AddVertex(mid, mid);
      specials[keys[n].special].midpoint[keys[n].edge] = id;
      specials[keys[n + 1].special].midpoint[keys[n + 1].edge] = id;
      ++diagonal_edges;
    }
    diagonal_edges /= 2;  // each diagonal lattice edge has two pairs
  }

  // ---- Polygons of the special quads: rim (CCW from outside) fanned round a centre vertex. ----
  std::vector<std::uint32_t> special_rim;        // concatenated rims
  std::vector<std::uint32_t> special_rim_start;  // per special, then the end
  std::vector<std::uint32_t> special_centre;
  special_rim_start.reserve(specials.size() + 1);
  for (const SpecialQuad& q : specials) {
    const auto begin = static_cast<std::uint32_t>(special_rim.size());
    special_rim_start.push_back(begin);
    std::array<std::uint32_t, 8> rim;
    int n = 0;
    for (int e = 0; e < 4; ++e) {
      rim[n++] = q.corner[e];
      if ((q.diagonal_edges >> e) & 1) rim[n++] = q.midpoint[e];
    }
    if (!q.outward_positive) std::reverse(rim.begin(), rim.begin() + n);
    special_rim.insert(special_rim.end(), rim.begin(), rim.begin() + n);
    const int u = U(q.axis), v = V(q.axis);
    Eigen::Array4f centre(static_cast<float>(q.p[0]), static_cast<float>(q.p[1]),
                          static_cast<float>(q.p[2]), 0.0f);
    centre[u] -= 0.5f;
    centre[v] -= 0.5f;
    const auto centre_id = static_cast<std::uint32_t>(vertex_count);
    special_centre.push_back(centre_id);
    parts.AddVertex(centre, centre);
    for (int r = 0; r < n; ++r) {
      parts.AddNeighbour(rim[r], rim[(r + 1) % n]);
      parts.AddNeighbour(rim[r], centre_id);
      parts.AddNeighbour(centre_id, rim[r]);
    }
  }
  special_rim_start.push_back(static_cast<std::uint32_t>(special_rim.size()));
  st.extract_s = SecondsSince(extract_start);

  // ---- Constrained smoothing. ----
  const Clock::time_point smooth_start = Clock::now();
  positions.resize(vertex_count);
  anchors.resize(vertex_count);
  slots.resize(vertex_count);
  degree.resize(vertex_count);
  // Each thread smooths and converts a range of the vertices (and triangulates one of the
  // quads); the few vertices with more than six neighbours are finished on one thread between
  // the smoothing steps.
  const int vertex_threads = static_cast<int>(std::clamp<std::size_t>(
      vertex_count / kVerticesPerThread, 1, static_cast<std::size_t>(threads)));
  if (options.smoothing_iterations > 0) {
    // Empty slots point at a dummy vertex at the origin.
    const auto dummy = static_cast<std::uint32_t>(vertex_count);
    std::sort(overflow.begin(), overflow.end());
    std::vector<float> inverse_degree(vertex_count);
    // Taubin's λ|μ smoothing (a shrinking step, then an inflating one: a low-pass filter that
    // keeps the volume), each step clamped to the vertex's box round its anchor.
    constexpr float kLambda = 0.63f, kMu = -0.67f;
    const float reach = static_cast<float>(options.max_offset_voxels);
    positions.push_back(Eigen::Array4f::Zero());  // the dummy
    std::vector<Eigen::Array4f> next(positions.size());
    next.back() = Eigen::Array4f::Zero();
    Eigen::Array4f* from = positions.data();
    Eigen::Array4f* to = next.data();
    float step = kLambda;
    const auto move = [&](std::size_t id, const Eigen::Array4f& sum) {
      const Eigen::Array4f moved = from[id] * (1 - step) + sum * (step * inverse_degree[id]);
      to[id] = moved.max(anchors[id] - reach).min(anchors[id] + reach);
    };
    int iteration = 0;
    bool slots_ready = false;
    const auto between_steps = [&]() noexcept {
      if (!std::exchange(slots_ready, true)) return;   // the first phase readied the slots
      for (std::size_t n = 0; n < overflow.size();) {  // the few vertices with more neighbours
        const std::uint32_t id = overflow[n][0];
        Eigen::Array4f sum = Eigen::Array4f::Zero();
        for (const std::uint32_t neighbour : slots[id]) sum += from[neighbour];
        for (; n < overflow.size() && overflow[n][0] == id; ++n) sum += from[overflow[n][1]];
        move(id, sum);
      }
      std::swap(from, to);
      ++iteration;
      step = iteration % 2 == 0 ? kLambda : kMu;
    };
    std::barrier<decltype(between_steps)> step_done(vertex_threads, between_steps);
    RunTogether(vertex_threads, [&](int t) {
      const auto [begin, end] = PartOf(vertex_count, vertex_threads, t);
      for (std::size_t id = begin; id < end; ++id) {
        for (std::uint32_t& slot : slots[id]) slot = slot == kNoNeighbour ? dummy : slot;
        inverse_degree[id] = 1.0f / static_cast<float>(degree[id]);
      }
      step_done.arrive_and_wait();
      for (int k = 0; k < 2 * options.smoothing_iterations; ++k) {
        const std::uint32_t* slot = slots[begin].data();
        for (std::size_t id = begin; id < end; ++id, slot += kSlots) {
          move(id, (from[slot[0]] + from[slot[1]]) + (from[slot[2]] + from[slot[3]]) +
                       (from[slot[4]] + from[slot[5]]));
        }
        step_done.arrive_and_wait();
      }
    });
    if (from != positions.data()) positions.swap(next);
    positions.pop_back();
  }
  st.smooth_s = SecondsSince(smooth_start);

  // ---- Triangles and world coordinates. ----
  mesh.vertices_in_world.resize(vertex_count);
  mesh.faces.resize(2 * quads.size() + special_rim.size());
  if (with_labels) mesh.face_labels.resize(mesh.faces.size());
  const Eigen::Array3f offset =
      (occupancy.grid.origin_in_world + occupancy.grid.voxel_m * Eigen::Vector3d(i0, j0, k0))
          .cast<float>()
          .array();
  const auto voxel_m = static_cast<float>(occupancy.grid.voxel_m);
  ParallelFor(vertex_threads, vertex_threads, [&](int t) {
    const auto [v_begin, v_end] = PartOf(vertex_count, vertex_threads, t);
    for (std::size_t id = v_begin; id < v_end; ++id) {
      mesh.vertices_in_world[id] = (offset + voxel_m * positions[id].head<3>()).matrix();
    }
    const auto [q_begin, q_end] = PartOf(quads.size(), vertex_threads, t);
    std::array<std::uint32_t, 3>* face = mesh.faces.data() + 2 * q_begin;
    for (std::size_t n = q_begin; n < q_end; ++n) {
      const auto& q = quads[n];
      if ((positions[q[0]] - positions[q[2]]).matrix().squaredNorm() <=
          (positions[q[1]] - positions[q[3]]).matrix().squaredNorm()) {
        *face++ = {q[0], q[1], q[2]};
        *face++ = {q[0], q[2], q[3]};
      } else {
        *face++ = {q[0], q[1], q[3]};
        *face++ = {q[1], q[2], q[3]};
      }
      if (with_labels) mesh.face_labels[2 * n] = mesh.face_labels[2 * n + 1] = quad_labels[n];
    }
  });
  std::array<std::uint32_t, 3>* face = mesh.faces.data() + 2 * quads.size();
  for (std::size_t s = 0; s < specials.size(); ++s) {
    const std::uint32_t b = special_rim_start[s], e = special_rim_start[s + 1];
    for (std::uint32_t r = b; r < e; ++r) {
      if (with_labels) mesh.face_labels[face - mesh.faces.data()] = specials[s].label;
      *face++ = {special_centre[s], special_rim[r], special_rim[r + 1 < e ? r + 1 : b]};
    }
  }
  st.boundary_quads = static_cast<std::int64_t>(quads.size() + specials.size());
  st.split_vertices = parts.split_vertices;
  st.sweep_parts = static_cast<int>(swept.size());
  st.diagonal_edges = diagonal_edges;
  st.vertices = static_cast<std::int64_t>(vertex_count);
  st.triangles = static_cast<std::int64_t>(mesh.faces.size());
  st.total_s = SecondsSince(mesh_start);
  return mesh;
}

// ---- Checking a mesh ----------------------------------------------------------------------------

namespace {

struct UnionFind {
  explicit UnionFind(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0u); }
  std::uint32_t Find(std::uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void Unite(std::uint32_t a, std::uint32_t b) {
    a = Find(a);
    b = Find(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
  std::vector<std::uint32_t> parent;
};

double SignedTetraVolume(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                         const Eigen::Vector3d& c) {
  return a.dot(b.cross(c)) / 6.0;
}

}  // namespace

MeshTopology CheckMeshTopology(const TriangleMesh& mesh) {
  MeshTopology t;
  const std::size_t vertex_count = mesh.vertices_in_world.size();
  t.faces = static_cast<std::int64_t>(mesh.faces.size());
  for (const auto& f : mesh.faces) {
    ENSEMBLE_CHECK(f[0] < vertex_count && f[1] < vertex_count && f[2] < vertex_count,
                   "CheckMeshTopology: a face indexes past the vertices (Validate the mesh)");
  }
  // Edges: (min << 32 | max) << 1 | (traversed min → max).
  std::vector<std::uint64_t> directed;
  directed.reserve(3 * mesh.faces.size());
  std::vector<bool> referenced(vertex_count, false);
  UnionFind components(vertex_count);
  for (const auto& f : mesh.faces) {
    for (const std::uint32_t id : f) referenced[id] = true;
    if (f[0] == f[1] || f[1] == f[2] || f[0] == f[2]) {
      ++t.degenerate_faces;
      continue;
    }
    for (int e = 0; e < 3; ++e) {
      const std::uint32_t a = f[e], b = f[(e + 1) % 3];
      const std::uint64_t lo = std::min(a, b), hi = std::max(a, b);
      directed.push_back((((lo << 32) | hi) << 1) | (a < b ? 1u : 0u));
      components.Unite(a, b);
    }
  }
  std::sort(directed.begin(), directed.end());
  for (std::size_t n = 0; n < directed.size();) {
    std::size_t m = n;
    int forward = 0;
    while (m < directed.size() && (directed[m] >> 1) == (directed[n] >> 1)) {
      forward += static_cast<int>(directed[m] & 1);
      ++m;
    }
    const std::size_t count = m - n;
    ++t.edges;
    if (count == 1) {
      ++t.boundary_edges;
    } else if (count > 2) {
      ++t.non_manifold_edges;
    } else if (forward != 1) {
      ++t.misoriented_edges;
    }
    n = m;
  }
  for (std::size_t v = 0; v < vertex_count; ++v) {
    if (referenced[v]) {
      ++t.vertices;
    } else {
      ++t.unreferenced_vertices;
    }
  }
  t.euler_characteristic = t.vertices - t.edges + t.faces;

  // Fans: the faces round a vertex, linked through the edges they share at that vertex, form one
  // connected fan on a manifold. The link of v: for each face (v, b, c), the link edge b – c.
  std::vector<std::uint32_t> start(vertex_count + 1, 0);
  for (const auto& f : mesh.faces) {
    for (const std::uint32_t id : f) ++start[id + 1];
  }
  std::partial_sum(start.begin(), start.end(), start.begin());
  std::vector<std::array<std::uint32_t, 2>> link(start.back());
  {
    std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
    for (const auto& f : mesh.faces) {
      for (int c = 0; c < 3; ++c) link[fill[f[c]]++] = {f[(c + 1) % 3], f[(c + 2) % 3]};
    }
  }
  std::vector<std::uint32_t> ids, parent;
  for (std::size_t v = 0; v < vertex_count; ++v) {
    const std::uint32_t b = start[v], e = start[v + 1];
    if (e - b <= 1) continue;
    ids.clear();
    for (std::uint32_t n = b; n < e; ++n) {
      ids.push_back(link[n][0]);
      ids.push_back(link[n][1]);
    }
    std::sort(ids.begin(), ids.end());
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    parent.resize(ids.size());
    std::iota(parent.begin(), parent.end(), 0u);
    const auto find = [&parent](std::uint32_t x) {
      while (parent[x] != x) x = parent[x] = parent[parent[x]];
      return x;
    };
    std::size_t groups = ids.size();
    for (std::uint32_t n = b; n < e; ++n) {
      const auto x = static_cast<std::uint32_t>(
          std::lower_bound(ids.begin(), ids.end(), link[n][0]) - ids.begin());
      const auto y = static_cast<std::uint32_t>(
          std::lower_bound(ids.begin(), ids.end(), link[n][1]) - ids.begin());
      const std::uint32_t rx = find(x), ry = find(y);
      if (rx != ry) {
        parent[rx] = ry;
        --groups;
      }
    }
    if (groups > 1) ++t.non_manifold_vertices;
  }

  // Components and their volumes.
  std::vector<int> component_of(vertex_count, -1);
  int component_count = 0;
  for (std::size_t v = 0; v < vertex_count; ++v) {
    if (!referenced[v]) continue;
    const std::uint32_t root = components.Find(static_cast<std::uint32_t>(v));
    if (component_of[root] < 0) component_of[root] = component_count++;
    component_of[v] = component_of[root];
  }
  t.components = component_count;
  std::vector<double> volume(component_count, 0.0);
  Eigen::Vector3d reference = Eigen::Vector3d::Zero();
  if (vertex_count > 0) reference = mesh.vertices_in_world[0].cast<double>();
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3d a = mesh.vertices_in_world[f[0]].cast<double>() - reference;
    const Eigen::Vector3d b = mesh.vertices_in_world[f[1]].cast<double>() - reference;
    const Eigen::Vector3d c = mesh.vertices_in_world[f[2]].cast<double>() - reference;
    volume[component_of[f[0]]] += SignedTetraVolume(a, b, c);
  }
  for (const double v : volume) {
    t.volume_m3 += v;
    if (v <= 0) ++t.negative_volume_components;
  }
  return t;
}

double MeshVolume(const TriangleMesh& mesh) {
  if (mesh.vertices_in_world.empty()) return 0;
  const Eigen::Vector3d reference = mesh.vertices_in_world[0].cast<double>();
  double volume = 0;
  for (const auto& f : mesh.faces) {
    volume += SignedTetraVolume(mesh.vertices_in_world[f[0]].cast<double>() - reference,
                                mesh.vertices_in_world[f[1]].cast<double>() - reference,
                                mesh.vertices_in_world[f[2]].cast<double>() - reference);
  }
  return volume;
}

double MeshArea(const TriangleMesh& mesh) {
  double area = 0;
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3d a = mesh.vertices_in_world[f[0]].cast<double>();
    const Eigen::Vector3d b = mesh.vertices_in_world[f[1]].cast<double>();
    const Eigen::Vector3d c = mesh.vertices_in_world[f[2]].cast<double>();
    area += 0.5 * (b - a).cross(c - a).norm();
  }
  return area;
}

std::vector<Eigen::Vector3f> VertexNormals(const TriangleMesh& mesh) {
  std::vector<Eigen::Vector3f> normals(mesh.vertices_in_world.size(), Eigen::Vector3f::Zero());
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3f& a = mesh.vertices_in_world[f[0]];
    const Eigen::Vector3f n = (mesh.vertices_in_world[f[1]] - a)
                                  .cross(mesh.vertices_in_world[f[2]] - a);  // twice the area
    for (const std::uint32_t id : f) normals[id] += n;
  }
  for (Eigen::Vector3f& n : normals) {
    const float length = n.norm();
    n = length > 0 ? Eigen::Vector3f(n / length) : Eigen::Vector3f::Zero();
  }
  return normals;
}

// ---- Nearest points ---------------------------------------------------------------------------

namespace {

// The point of triangle abc nearest to p (Ericson, Real-Time Collision Detection, 5.1.5).
Eigen::Vector3f ClosestPointOnTriangle(const Eigen::Vector3f& p, const Eigen::Vector3f& a,
                                       const Eigen::Vector3f& b, const Eigen::Vector3f& c) {
  const Eigen::Vector3f ab = b - a, ac = c - a, ap = p - a;
  const float d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Eigen::Vector3f bp = p - b;
  const float d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const float vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + (d1 / (d1 - d3)) * ab;
  const Eigen::Vector3f cp = p - c;
  const float d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const float vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + (d2 / (d2 - d6)) * ac;
  const float va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    return b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b);
  }
  const float sum = va + vb + vc;
  if (!(sum > 0)) return a;  // degenerate: all three corners on a line
  const float denom = 1.0f / sum;
  return a + ab * (vb * denom) + ac * (vc * denom);
}

}  // namespace

Result<TriangleLocator> TriangleLocator::Create(const TriangleMesh& mesh) {
  ENSEMBLE_RETURN_IF_ERROR(mesh.Validate());
  if (mesh.faces.empty()) return InvalidArgument("nearest-point queries need a mesh with faces");
  TriangleLocator locator;
  locator.corners_.reserve(3 * mesh.faces.size());
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  Eigen::Vector3f hi = -lo;
  double extent_sum = 0;
  for (const auto& f : mesh.faces) {
    Eigen::Vector3f tlo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
    Eigen::Vector3f thi = -tlo;
    for (const std::uint32_t id : f) {
      const Eigen::Vector3f& p = mesh.vertices_in_world[id];
      locator.corners_.push_back(p);
      tlo = tlo.cwiseMin(p);
      thi = thi.cwiseMax(p);
    }
    lo = lo.cwiseMin(tlo);
    hi = hi.cwiseMax(thi);
    extent_sum += (thi - tlo).maxCoeff();
  }
  const Eigen::Vector3f size = (hi - lo).cwiseMax(1e-6f);
  // Buckets about twice the mean triangle size, at most 2^22 of them.
  float cell = std::max(2.0f * static_cast<float>(extent_sum / mesh.faces.size()), 1e-6f);
  const auto cells_at = [&size](float c) {
    double n = 1;
    for (int a = 0; a < 3; ++a) n *= std::floor(size[a] / c) + 1;
    return n;
  };
  while (cells_at(cell) > double{1 << 22}) cell *= 1.25f;
  locator.cell_m_ = cell;
  locator.origin_ = lo;
  for (int a = 0; a < 3; ++a) locator.dims_[a] = static_cast<int>(std::floor(size[a] / cell)) + 1;
  const auto cell_of = [&locator](const Eigen::Vector3f& p, int a) {
    const int i = static_cast<int>(std::floor((p[a] - locator.origin_[a]) / locator.cell_m_));
    return std::clamp(i, 0, locator.dims_[a] - 1);
  };
  const std::size_t cell_count =
      static_cast<std::size_t>(locator.dims_[0]) * locator.dims_[1] * locator.dims_[2];
  locator.cell_start_.assign(cell_count + 1, 0);
  const std::size_t triangles = mesh.faces.size();
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<std::uint32_t> fill;
    if (pass == 1) {
      std::partial_sum(locator.cell_start_.begin(), locator.cell_start_.end(),
                       locator.cell_start_.begin());
      locator.cell_triangles_.resize(locator.cell_start_.back());
      fill.assign(locator.cell_start_.begin(), locator.cell_start_.end() - 1);
    }
    for (std::size_t t = 0; t < triangles; ++t) {
      const Eigen::Vector3f* c = &locator.corners_[3 * t];
      const Eigen::Vector3f tlo = c[0].cwiseMin(c[1]).cwiseMin(c[2]);
      const Eigen::Vector3f thi = c[0].cwiseMax(c[1]).cwiseMax(c[2]);
      for (int z = cell_of(tlo, 2); z <= cell_of(thi, 2); ++z) {
        for (int y = cell_of(tlo, 1); y <= cell_of(thi, 1); ++y) {
          for (int x = cell_of(tlo, 0); x <= cell_of(thi, 0); ++x) {
            const std::size_t cell_index =
                (static_cast<std::size_t>(z) * locator.dims_[1] + y) * locator.dims_[0] + x;
            if (pass == 0) {
              ++locator.cell_start_[cell_index + 1];
            } else {
              locator.cell_triangles_[fill[cell_index]++] = static_cast<std::uint32_t>(t);
            }
          }
        }
      }
    }
  }
  return locator;
}

double TriangleLocator::Distance(const Eigen::Vector3f& p_in_world,
                                 Eigen::Vector3f* nearest) const {
  int centre[3];
  for (int a = 0; a < 3; ++a) {
    centre[a] = std::clamp(static_cast<int>(std::floor((p_in_world[a] - origin_[a]) / cell_m_)), 0,
                           dims_[a] - 1);
  }
  float best_sq = std::numeric_limits<float>::max();
  Eigen::Vector3f best_point = p_in_world;
  const int max_ring = std::max({dims_[0], dims_[1], dims_[2]});
  for (int ring = 0; ring <= max_ring; ++ring) {
    if (ring > 0) {
      // Every triangle not yet tested lies outside the cube of buckets within ring − 1 of the
      // centre bucket (beyond the grid there are none): stop when the best is nearer than that.
      float clearance = std::numeric_limits<float>::max();
      for (int a = 0; a < 3; ++a) {
        if (centre[a] - (ring - 1) > 0) {
          clearance =
              std::min(clearance, p_in_world[a] - (origin_[a] + (centre[a] - ring + 1) * cell_m_));
        }
        if (centre[a] + (ring - 1) < dims_[a] - 1) {
          clearance =
              std::min(clearance, origin_[a] + (centre[a] + ring) * cell_m_ - p_in_world[a]);
        }
      }
      if (clearance == std::numeric_limits<float>::max()) break;  // the whole grid is tested
      if (clearance > 0 && best_sq <= clearance * clearance) break;
    }
    const int z_lo = std::max(centre[2] - ring, 0), z_hi = std::min(centre[2] + ring, dims_[2] - 1);
    const int y_lo = std::max(centre[1] - ring, 0), y_hi = std::min(centre[1] + ring, dims_[1] - 1);
    const int x_lo = std::max(centre[0] - ring, 0), x_hi = std::min(centre[0] + ring, dims_[0] - 1);
    const auto visit = [&](int x, int y, int z) {
      const std::size_t cell = (static_cast<std::size_t>(z) * dims_[1] + y) * dims_[0] + x;
      for (std::uint32_t n = cell_start_[cell]; n < cell_start_[cell + 1]; ++n) {
        const Eigen::Vector3f* c = &corners_[3 * cell_triangles_[n]];
        const Eigen::Vector3f q = ClosestPointOnTriangle(p_in_world, c[0], c[1], c[2]);
        const float d_sq = (q - p_in_world).squaredNorm();
        if (d_sq < best_sq) {
          best_sq = d_sq;
          best_point = q;
        }
      }
    };
    for (int z = z_lo; z <= z_hi; ++z) {
      for (int y = y_lo; y <= y_hi; ++y) {
        if (std::abs(z - centre[2]) == ring || std::abs(y - centre[1]) == ring) {
          for (int x = x_lo; x <= x_hi; ++x) visit(x, y, z);
        } else {  // inside the shell's z and y range: only its two x faces
          if (centre[0] - ring >= 0) visit(centre[0] - ring, y, z);
          if (centre[0] + ring < dims_[0]) visit(centre[0] + ring, y, z);
        }
      }
    }
  }
  if (nearest != nullptr) *nearest = best_point;
  return std::sqrt(static_cast<double>(best_sq));
}

// ---- Chamfer distance ---------------------------------------------------------------------------

Status ChamferOptions::Validate() const {
  if (samples_per_mesh < 1) {
    return InvalidArgument("Chamfer samples_per_mesh is " + std::to_string(samples_per_mesh) +
                           "; it must be at least 1 (200000 is the default)");
  }
  if (threads < 0) {
    return InvalidArgument("Chamfer threads is " + std::to_string(threads) +
                           "; use 0 (one per core) or more");
  }
  return Status::Ok();
}

namespace {

Result<std::vector<Eigen::Vector3f>> SampleSurface(const TriangleMesh& mesh, int count,
                                                   std::uint64_t seed) {
  std::vector<double> cumulative(mesh.faces.size());
  double total = 0;
  for (std::size_t t = 0; t < mesh.faces.size(); ++t) {
    const auto& f = mesh.faces[t];
    const Eigen::Vector3d a = mesh.vertices_in_world[f[0]].cast<double>();
    total += 0.5 * (mesh.vertices_in_world[f[1]].cast<double>() - a)
                       .cross(mesh.vertices_in_world[f[2]].cast<double>() - a)
                       .norm();
    cumulative[t] = total;
  }
  if (!(total > 0)) return InvalidArgument("a mesh with no face of positive area has no surface");
  std::mt19937_64 random(seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::vector<Eigen::Vector3f> samples(count);
  for (Eigen::Vector3f& sample : samples) {
    const double at = uniform(random) * total;
    const std::size_t t = std::min<std::size_t>(
        std::upper_bound(cumulative.begin(), cumulative.end(), at) - cumulative.begin(),
        cumulative.size() - 1);
    const auto& f = mesh.faces[t];
    const double r1 = std::sqrt(uniform(random)), r2 = uniform(random);
    const Eigen::Vector3d a = mesh.vertices_in_world[f[0]].cast<double>();
    const Eigen::Vector3d b = mesh.vertices_in_world[f[1]].cast<double>();
    const Eigen::Vector3d c = mesh.vertices_in_world[f[2]].cast<double>();
    sample = ((1 - r1) * a + r1 * (1 - r2) * b + r1 * r2 * c).cast<float>();
  }
  return samples;
}

std::vector<double> Distances(const std::vector<Eigen::Vector3f>& samples,
                              const TriangleLocator& locator, int threads) {
  std::vector<double> distances(samples.size());
  const int n = ThreadsOrCores(threads);
  const auto work = [&](int part) {
    const std::size_t b = samples.size() * part / n, e = samples.size() * (part + 1) / n;
    for (std::size_t s = b; s < e; ++s) distances[s] = locator.Distance(samples[s]);
  };
  std::vector<std::thread> pool;
  for (int part = 1; part < n; ++part) pool.emplace_back(work, part);
  work(0);
  for (std::thread& thread : pool) thread.join();
  return distances;
}

SurfaceDistances Summarize(std::vector<double> distances) {
  SurfaceDistances s;
  if (distances.empty()) return s;
  double sum = 0, sum_sq = 0;
  for (const double d : distances) {
    sum += d;
    sum_sq += d * d;
    s.max_m = std::max(s.max_m, d);
  }
  s.mean_m = sum / distances.size();
  s.rms_m = std::sqrt(sum_sq / distances.size());
  const std::size_t k = std::min(
      distances.size() - 1,
      static_cast<std::size_t>(std::ceil(0.95 * static_cast<double>(distances.size()))) - 1);
  std::nth_element(distances.begin(), distances.begin() + k, distances.end());
  s.p95_m = distances[k];
  return s;
}

}  // namespace

Result<ChamferReport> ChamferDistance(const TriangleMesh& a, const TriangleMesh& b,
                                      const ChamferOptions& options) {
  ENSEMBLE_RETURN_IF_ERROR(options.Validate());
  Result<TriangleLocator> locator_a = TriangleLocator::Create(a);
  if (!locator_a.ok()) return locator_a.status().WithContext("Chamfer distance, mesh a");
  Result<TriangleLocator> locator_b = TriangleLocator::Create(b);
  if (!locator_b.ok()) return locator_b.status().WithContext("Chamfer distance, mesh b");
  Result<std::vector<Eigen::Vector3f>> samples_a =
      SampleSurface(a, options.samples_per_mesh, options.seed);
  if (!samples_a.ok()) return samples_a.status().WithContext("Chamfer distance, mesh a");
  Result<std::vector<Eigen::Vector3f>> samples_b =
      SampleSurface(b, options.samples_per_mesh, options.seed + 1);
  if (!samples_b.ok()) return samples_b.status().WithContext("Chamfer distance, mesh b");
  const std::vector<double> a_to_b = Distances(*samples_a, *locator_b, options.threads);
  const std::vector<double> b_to_a = Distances(*samples_b, *locator_a, options.threads);
  ChamferReport report;
  report.a_to_b = Summarize(a_to_b);
  report.b_to_a = Summarize(b_to_a);
  std::vector<double> both = a_to_b;
  both.insert(both.end(), b_to_a.begin(), b_to_a.end());
  report.symmetric = Summarize(std::move(both));
  return report;
}

}  // namespace ensemble::reconstruct
