// The options of a small rendered take for simulated cameras to play: images only (no
// silhouettes, occupancy or meshes), for the capture and sync tests.
#pragma once

#include <string>

#include "simulators/studio_sim.h"

namespace ensemble::testing {

inline sim::SimOptions PlayableTake(const std::string& scenario, int frames, int cameras,
                                    int width_px, int height_px) {
  sim::SimOptions o;
  o.scenario = scenario;
  o.frames = frames;
  o.rig.camera_count = cameras;
  o.rig.width_px = width_px;
  o.rig.height_px = height_px;
  o.write_silhouettes = o.write_occupancy = o.write_meshes = false;
  return o;
}

}  // namespace ensemble::testing
