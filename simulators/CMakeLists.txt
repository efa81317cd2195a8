add_library(ensemble_simulators
  actor.cc
  scenario.cc
  primitives.cc
  studio_rig.cc
)
ensemble_target_defaults(ensemble_simulators)
target_link_libraries(ensemble_simulators PUBLIC ensemble_core)
target_sources(ensemble_simulators PRIVATE edit_spec_writer.cc renderer.cc scene_spec.cc sim_camera.cc studio_sim.cc textures.cc
                                           trigger_box_sim.cc)
target_link_libraries(ensemble_simulators PUBLIC ensemble_capture)
target_link_libraries(ensemble_simulators PUBLIC opencv_aruco opencv_imgcodecs)
target_compile_definitions(ensemble_simulators PRIVATE ENSEMBLE_SOURCE_DIR="${ENSEMBLE_ROOT}")

# Realism checks of the simulator (OpenCV's detectors on rendered images), for tests and bench/.
add_library(ensemble_sim_checks realism_checks.cc)
ensemble_target_defaults(ensemble_sim_checks)
target_link_libraries(ensemble_sim_checks PUBLIC ensemble_simulators ensemble_calib opencv_objdetect opencv_aruco)
