execute_process(COMMAND git describe --always --dirty
                WORKING_DIRECTORY ${ENSEMBLE_ROOT}
                OUTPUT_VARIABLE ENSEMBLE_GIT_DESCRIBE OUTPUT_STRIP_TRAILING_WHITESPACE
                ERROR_QUIET)
if(NOT ENSEMBLE_GIT_DESCRIBE)
  set(ENSEMBLE_GIT_DESCRIBE "unknown")
endif()
configure_file(version.h.in ${CMAKE_CURRENT_BINARY_DIR}/generated/apps/version.h @ONLY)

add_executable(ensemble
  main.cc
  cmd_calib.cc
  cmd_calib_io.cc
  cmd_calib_color.cc
  cmd_cameras.cc
  cmd_capture.cc
  cmd_config.cc
  cmd_demo.cc
  cmd_edit.cc
  cmd_gaze.cc
  gaze_common.cc
  cmd_reconstruct.cc
  cmd_reconstruct_worker.cc
  cmd_sim.cc
  cmd_status.cc
  cmd_take.cc
)
ensemble_target_defaults(ensemble)
target_include_directories(ensemble PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(ensemble PRIVATE ensemble_core ensemble_calib ensemble_capture ensemble_reconstruct ensemble_edit ensemble_gaze ensemble_simulators CLI11::CLI11 opencv_imgcodecs)
