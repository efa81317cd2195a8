// The simulated studio's scene spec (YAML): the rig, the image and noise, the backdrop, the
// lights and, optionally, the offsets of separately captured takes. Every key is optional; what
// is left out keeps the simulated studio's default. `ensemble sim render --scene FILE`.
//
//   rig:      {cameras, radius_m, heights_m: [..], look_at: [x, y, z], width, height,
//              vertical_fov_deg, k1, seed}
//   image:    {pixel_format, exposure, read_noise_dn, shot_noise, color_variation}
//   studio:   {backdrop: uniform|green, backdrop_radius_m, backdrop_height_m}
//   lights:   {ambient, key: {direction: [x, y, z], intensity}, fill: {...}}
//   separate: {A: {translation_m: [x, y], rotation_deg, time_offset_s, speed}, B: {...}}
// Unknown keys, wrong types and values out of range are refused with file:line:column.
#pragma once

#include <string>
#include <string_view>

#include "simulators/studio_sim.h"

namespace ensemble::sim {

Status ApplySceneSpec(std::string_view yaml_text, std::string_view source_name,
                      SimOptions* options);
Status LoadSceneSpec(const std::string& path, SimOptions* options);

}  // namespace ensemble::sim
