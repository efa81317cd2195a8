add_library(ensemble_core
  calibration_io.cc
  checksum.cc
  camera_model.cc
  frame.cc
  geometry.cc
  html.cc
  image.cc
  log.cc
  memory.cc
  mesh.cc
  occupancy.cc
  parallel.cc
  status.cc
  take.cc
  studio_config.cc
  transport.cc
  wire.cc
  yaml_reader.cc
)
ensemble_target_defaults(ensemble_core)
target_link_libraries(ensemble_core
  PUBLIC Eigen3::Eigen opencv_core opencv_imgproc yaml-cpp spdlog::spdlog fmt::fmt
         nlohmann_json::nlohmann_json cppzmq Threads::Threads)
