# libFuzzer targets. Configure with the `fuzz` preset (clang); run with bench/fuzz/run.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "the fuzz targets need clang (cmake --preset fuzz)")
endif()
set(wire_sources
  ${ENSEMBLE_ROOT}/core/wire.cc ${ENSEMBLE_ROOT}/core/frame.cc ${ENSEMBLE_ROOT}/core/image.cc
  ${ENSEMBLE_ROOT}/core/status.cc)
set(wire_libs opencv_core opencv_imgproc nlohmann_json::nlohmann_json Eigen3::Eigen)

add_executable(wire_decode_fuzz wire_decode_fuzz.cc ${wire_sources})
target_include_directories(wire_decode_fuzz PRIVATE ${ENSEMBLE_ROOT})
target_compile_options(wire_decode_fuzz PRIVATE -fsanitize=fuzzer,address,undefined -g)
target_link_options(wire_decode_fuzz PRIVATE -fsanitize=fuzzer,address,undefined)
target_link_libraries(wire_decode_fuzz PRIVATE ${wire_libs})

add_executable(make_seeds make_seeds.cc ${wire_sources})
target_include_directories(make_seeds PRIVATE ${ENSEMBLE_ROOT})
target_link_libraries(make_seeds PRIVATE ${wire_libs})
