# One library; each .cc here is one stage of the reconstruction (see reconstruct/README.md).
file(GLOB ENSEMBLE_RECONSTRUCT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(ensemble_reconstruct ${ENSEMBLE_RECONSTRUCT_SOURCES})
ensemble_target_defaults(ensemble_reconstruct)
target_link_libraries(ensemble_reconstruct PUBLIC ensemble_core ensemble_calib opencv_core
                      PRIVATE opencv_imgproc opencv_video Threads::Threads TinyGLTF::TinyGLTF
                              draco::draco)
# popcount is the carver's inner loop: the instruction, not libgcc's loop, where the CPU has it.
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag(-mpopcnt ENSEMBLE_HAS_MPOPCNT)
if(ENSEMBLE_HAS_MPOPCNT)
  target_compile_options(ensemble_reconstruct PRIVATE -mpopcnt)
endif()
add_subdirectory(gaze)
