// Separately captured takes of the simulator's scenarios, rendered small (the editor reads the
// truth occupancy, gaze and meshes only), with the edit spec the simulator writes for them at a
// chosen baseline: for the editor's tests and benchmarks.
#pragma once

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "edit/placement.h"
#include "edit/spec.h"
#include "simulators/edit_spec_writer.h"
#include "simulators/studio_sim.h"

namespace ensemble::edit::testing {

namespace fs = std::filesystem;
inline constexpr double kDeg = std::numbers::pi / 180;

// Two takes of one scenario and seed, rendered once per test program: 2 small cameras (the
// editor reads the truth occupancy, gaze and meshes only), 2 cm voxels.
struct Takes {
  fs::path dir;
  std::vector<sim::TakePlan> plans;
  FloorTransform b_true;  // B's take into A's, about B's take origin
};

// The directory every rendered take of this process goes under (RemoveRenderedTakes clears it).
inline std::filesystem::path RenderedTakesRoot() {
  return std::filesystem::temp_directory_path() / ("ensemble-edit-" + std::to_string(::getpid()));
}

inline void RemoveRenderedTakes() {
  std::error_code ec;
  std::filesystem::remove_all(RenderedTakesRoot(), ec);
}

inline const Takes& Rendered(const std::string& scenario, std::uint32_t seed,
                             double voxel_m = 0.02) {
  static std::map<std::tuple<std::string, std::uint32_t, double>, Takes> cache;
  const auto key = std::make_tuple(scenario, seed, voxel_m);
  if (auto it = cache.find(key); it != cache.end()) return it->second;
  Takes t;
  t.dir = RenderedTakesRoot() / (scenario + "-" + std::to_string(seed) + "-" +
                                 std::to_string(std::lround(voxel_m * 1000)));
  sim::SimOptions o;
  o.scenario = scenario;
  o.actors = sim::ActorsMode::kSeparate;
  o.seed = seed;
  o.voxel_m = voxel_m;
  o.rig.camera_count = 2;
  o.rig.width_px = 64;
  o.rig.height_px = 48;
  o.write_silhouettes = false;
  const auto summary = sim::RenderTakes(o, t.dir.string(), nullptr);
  ENSEMBLE_CHECK(summary.ok(), summary.status().ToString());
  t.plans = sim::PlanTakes(*sim::FindScenario(scenario), o);
  const sim::EditSpecBaseline truth = sim::TrueEditSpecBaseline(t.plans);
  t.b_true.yaw_rad = truth.yaw_deg * kDeg;
  t.b_true.translation_m = truth.translation_m;
  return cache.emplace(key, std::move(t)).first->second;
}

// The simulator's spec with B's baseline at `baseline`.
inline EditSpec SpecAt(const std::string& scenario, const Takes& t,
                       const FloorTransform& baseline) {
  // The spec's baseline turns about B's take origin: R (p − c) + c + t = R p + (c − R c + t).
  sim::EditSpecBaseline b;
  b.yaw_deg = baseline.yaw_rad / kDeg;
  b.translation_m = baseline.Apply(Eigen::Vector3d::Zero()).head<2>();
  const auto yaml = sim::EditSpecYaml(*sim::FindScenario(scenario), t.plans, b);
  ENSEMBLE_CHECK(yaml.ok(), yaml.status().ToString());
  auto spec = ParseEditSpec(*yaml, scenario + "/edit.yaml", t.dir.string());
  ENSEMBLE_CHECK(spec.ok(), spec.status().ToString());
  return *spec;
}

// Where the truth puts B's root at the first key segment's first frame, in A's world.
inline Eigen::Vector2d TrueRootOfB(const Takes& t, const EditSpec& spec) {
  std::ifstream file(t.dir / "B" / "truth" / "truth.json");
  const nlohmann::json truth = nlohmann::json::parse(file);
  const nlohmann::json& root =
      truth.at("frames").at(spec.key_segments.at(0).frames_b.first).at("actors").at(0).at("root");
  return t.b_true.Apply({root.at(0).get<double>(), root.at(1).get<double>(), 0}).head<2>();
}

// The truth, then B turned by `yaw_deg` about its root and shifted by `shift_m` towards
// `direction_rad` (in A's world): an editor's guess that far off.
inline FloorTransform Off(const Takes& t, const EditSpec& spec, double shift_m, double yaw_deg,
                          double direction_rad = 0.7) {
  FloorTransform off;
  off.yaw_rad = yaw_deg * kDeg;
  off.pivot_on_floor = TrueRootOfB(t, spec);
  off.translation_m = shift_m * Eigen::Vector2d(std::cos(direction_rad), std::sin(direction_rad));
  return Compose(off, t.b_true);
}

// How far `got` is from `truth`, in finest sampling steps (the largest over the three axes).
inline double StepsFrom(const RelativePlacement& got, const RelativePlacement& truth,
                        const PlacementSpace& space) {
  return std::max(
      {std::abs(got.distance_m - truth.distance_m) / space.distance_m.step,
       std::abs(WrapAngle(got.theta_a_rad - truth.theta_a_rad)) / space.theta_a_rad.step,
       std::abs(WrapAngle(got.theta_b_rad - truth.theta_b_rad)) / space.theta_b_rad.step});
}

inline std::string Text(const RelativePlacement& p) {
  char text[96];
  std::snprintf(text, sizeof text, "(L %.3f m, θA %+.1f°, θB %+.1f°)", p.distance_m,
                p.theta_a_rad / kDeg, p.theta_b_rad / kDeg);
  return text;
}

}  // namespace ensemble::edit::testing
