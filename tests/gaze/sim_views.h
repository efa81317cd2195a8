// The simulated studio's views of posed actors, rendered for the gaze tests and benchmarks.
#pragma once

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "core/calibration_io.h"
#include "core/mesh.h"
#include "reconstruct/gaze/face_area.h"
#include "simulators/actor.h"
#include "simulators/renderer.h"
#include "simulators/studio_rig.h"
#include "simulators/studio_sim.h"

namespace ensemble::gaze::testing {

struct RenderedScene {
  std::vector<sim::PosedActor> actors;
  TriangleMesh mesh;  // the actors' truth mesh (the reconstruction's stand-in)
  std::vector<GazeView> views;
};

// The 16-camera UXGA ring of the simulated studio.
inline const StudioCalibration& Ring() {
  static const StudioCalibration rig = sim::MakeRingRig(sim::RingRigOptions()).value();
  return rig;
}

// Renders posed actors in the cameras `camera_indices` of the ring; only the pixels around the
// actors' upper bodies (above 1 m) are rendered, the rest stay black: the gaze steps look only
// there, and a full UXGA frame takes ten times longer.
inline RenderedScene RenderActors(std::vector<sim::PosedActor> actors,
                                  const std::vector<int>& camera_indices,
                                  std::int64_t frame_index = 0) {
  static const sim::Renderer renderer(Ring(), sim::DrawColorResponses(16, 1, false),
                                      sim::LookOptions(), sim::LoadTextures().value());
  RenderedScene scene;
  scene.actors = std::move(actors);
  std::vector<sim::Primitive> primitives;
  for (const sim::PosedActor& actor : scene.actors) {
    primitives.insert(primitives.end(), actor.parts.begin(), actor.parts.end());
    scene.mesh.Append(sim::ActorMesh(actor));
  }
  scene.views.resize(camera_indices.size());
  sim::ParallelFor(static_cast<int>(camera_indices.size()), 0, [&](int i) {
    const Camera& camera = Ring().cameras[camera_indices[i]];
    const int width = camera.intrinsics.width_px, height = camera.intrinsics.height_px;
    sim::Renderer::PixelRect roi{width, height, 0, 0};
    for (const Eigen::Vector3f& v : scene.mesh.vertices_in_world) {
      if (v.z() < 1.0f) continue;
      const auto pixel = camera.PixelFromWorld(v.cast<double>());
      if (!pixel) continue;
      roi.x0 = std::min(roi.x0, static_cast<int>(pixel->x()) - 40);
      roi.y0 = std::min(roi.y0, static_cast<int>(pixel->y()) - 40);
      roi.x1 = std::max(roi.x1, static_cast<int>(pixel->x()) + 40);
      roi.y1 = std::max(roi.y1, static_cast<int>(pixel->y()) + 40);
    }
    roi = {std::max(roi.x0, 0), std::max(roi.y0, 0), std::min(roi.x1, width),
           std::min(roi.y1, height)};
    Image image;
    renderer.Render(camera_indices[i], primitives, frame_index, PixelFormat::kRGB8, &image, nullptr,
                    roi.x1 > roi.x0 && roi.y1 > roi.y0 ? &roi : nullptr);
    scene.views[i] = {camera, image.AsMat().clone()};
  });
  return scene;
}

inline RenderedScene RenderPoses(const std::vector<sim::ActorPose>& poses,
                                 const std::vector<int>& camera_indices) {
  std::vector<sim::PosedActor> actors;
  for (std::size_t a = 0; a < poses.size(); ++a) {
    actors.push_back(
        sim::PoseActor(poses[a], sim::ActorAppearance(), static_cast<std::uint8_t>(a)));
  }
  return RenderActors(std::move(actors), camera_indices);
}

// A neutral stance at (0.3, −0.2) facing `facing_deg`, looking at `target_in_body` (x forward,
// y left, z up) from a point at eye height: the simulator turns the head towards it.
inline sim::ActorPose Facing(double facing_deg, const Eigen::Vector3d& target_in_body) {
  const double facing = facing_deg * std::numbers::pi / 180;
  const Eigen::Vector2d root(0.3, -0.2);
  sim::ActorPose pose = sim::NeutralPose(root, facing);
  const Eigen::Vector3d forward(std::cos(facing), std::sin(facing), 0);
  const Eigen::Vector3d left(-std::sin(facing), std::cos(facing), 0);
  pose.gaze_target_in_world = Eigen::Vector3d(root.x(), root.y(), 1.6) +
                              target_in_body.x() * forward + target_in_body.y() * left +
                              Eigen::Vector3d(0, 0, target_in_body.z());
  return pose;
}

inline std::vector<int> AllCameras() {
  std::vector<int> all(Ring().cameras.size());
  for (std::size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  return all;
}

}  // namespace ensemble::gaze::testing
