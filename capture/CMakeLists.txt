find_package(PkgConfig REQUIRED)
pkg_check_modules(ARAVIS REQUIRED IMPORTED_TARGET aravis-0.8)

add_library(ensemble_capture
  aravis_camera.cc
  camera.cc
  health.cc
  pipeline.cc
)
ensemble_target_defaults(ensemble_capture)
target_link_libraries(ensemble_capture PUBLIC ensemble_core ensemble_sync PRIVATE PkgConfig::ARAVIS)
