# A scene spec for `ensemble sim render --scene docs/examples/scene.yaml`: every key is optional
# and shows the simulated studio's default, except `separate`, which fixes the offsets of the
# separately captured takes instead of drawing them from --seed.
rig:
  cameras: 16
  radius_m: 3.0
  heights_m: [1.0, 2.3]      # cycled around the ring
  look_at: [0, 0, 1.0]
  width: 1600
  height: 1200
  vertical_fov_deg: 60
  k1: -0.08                  # radial distortion of the nominal lens (each camera differs a little)
  seed: 1                    # per-camera lens and mounting spread
image:
  pixel_format: BayerGR8
  exposure: 1.0
  read_noise_dn: 1.0
  shot_noise: 0.015
  color_variation: false
studio:
  backdrop: uniform          # or green, for chroma keying
  backdrop_radius_m: 4.5
  backdrop_height_m: 3.5
lights:
  ambient: 0.5
  key: {direction: [0.2, 0.1, 1.0], intensity: 0.45}
  fill: {direction: [-0.3, -0.6, 0.4], intensity: 0.2}
separate:
  A: {translation_m: [0.4, -0.2], rotation_deg: 30, time_offset_s: 0.25, speed: 1.08}
  B: {translation_m: [-0.3, 0.5], rotation_deg: -75, time_offset_s: -0.4, speed: 0.9}
