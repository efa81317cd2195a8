add_subdirectory(calib)
add_subdirectory(core)
add_subdirectory(edit)
add_subdirectory(gaze)
add_subdirectory(integration)
add_subdirectory(reconstruct)
add_subdirectory(simulators)

# Formatting is part of the suite: a diff from clang-format fails it.
find_program(CLANG_FORMAT clang-format)
if(CLANG_FORMAT)
  file(GLOB_RECURSE ENSEMBLE_SOURCES CONFIGURE_DEPENDS
       ${ENSEMBLE_ROOT}/core/*.h ${ENSEMBLE_ROOT}/core/*.cc ${ENSEMBLE_ROOT}/apps/*.h
       ${ENSEMBLE_ROOT}/apps/*.cc ${ENSEMBLE_ROOT}/simulators/*.h ${ENSEMBLE_ROOT}/simulators/*.cc
       ${ENSEMBLE_ROOT}/sync/*.h ${ENSEMBLE_ROOT}/sync/*.cc ${ENSEMBLE_ROOT}/capture/*.h
       ${ENSEMBLE_ROOT}/capture/*.cc ${ENSEMBLE_ROOT}/calib/*.h ${ENSEMBLE_ROOT}/calib/*.cc
       ${ENSEMBLE_ROOT}/reconstruct/*.h ${ENSEMBLE_ROOT}/reconstruct/*.cc
       ${ENSEMBLE_ROOT}/edit/*.h ${ENSEMBLE_ROOT}/edit/*.cc
       ${ENSEMBLE_ROOT}/tests/*.h ${ENSEMBLE_ROOT}/tests/*.cc ${ENSEMBLE_ROOT}/bench/*.h
       ${ENSEMBLE_ROOT}/bench/*.cc)
  add_test(NAME clang_format COMMAND ${CLANG_FORMAT} --dry-run --Werror ${ENSEMBLE_SOURCES})
endif()
add_subdirectory(sync)
add_subdirectory(capture)
