add_library(ensemble_capture
  camera.cc
  pipeline.cc
)
ensemble_target_defaults(ensemble_capture)
target_link_libraries(ensemble_capture PUBLIC ensemble_core ensemble_sync)
