cmake_minimum_required(VERSION 3.25)
project(ensemble VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(ENSEMBLE_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(ENSEMBLE_BUILD_TESTS "Build the GoogleTest suites" ON)
option(ENSEMBLE_BUILD_SLOW_TESTS
       "Build and register the suites labelled slow (off: they are built only when asked for)" ON)
option(ENSEMBLE_BUILD_BENCH "Build the benchmarks" ON)
option(ENSEMBLE_BUILD_FUZZ "Build the libFuzzer targets (needs clang)" OFF)

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(EnsembleTarget)

# Includes are rooted at the repository root: #include "core/status.h".
set(ENSEMBLE_ROOT "${CMAKE_CURRENT_SOURCE_DIR}")

find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs calib3d aruco objdetect mcc)
find_package(Ceres 2.1 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 2.1 REQUIRED)
find_package(cppzmq REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(draco REQUIRED)

if(ENSEMBLE_BUILD_FUZZ)
  # Fuzzing builds only the targets under bench/fuzz, with clang's libFuzzer.
  add_subdirectory(bench/fuzz)
  return()
endif()

add_subdirectory(core)
add_subdirectory(sync)
add_subdirectory(capture)
add_subdirectory(simulators)
add_subdirectory(calib)
add_subdirectory(reconstruct)
add_subdirectory(edit)
add_subdirectory(apps)

if(ENSEMBLE_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  include(GoogleTest)
  add_subdirectory(tests)
endif()

if(ENSEMBLE_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
