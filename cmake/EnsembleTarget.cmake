# Shared compile settings for every Ensemble target.
function(ensemble_target_defaults target)
  target_include_directories(${target} PUBLIC $<BUILD_INTERFACE:${ENSEMBLE_ROOT}>)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wno-unused-parameter)
  if(ENSEMBLE_SANITIZE)
    target_compile_options(${target} PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer
                                             -fno-sanitize-recover=undefined)
    target_link_options(${target} PRIVATE -fsanitize=address,undefined)
  endif()
endfunction()

# ensemble_test(NAME SOURCES files... LIBS libs... [LABELS labels...] [SERIAL])
# Label `slow` keeps a test out of the sanitizer pass (scripts/test): with
# ENSEMBLE_BUILD_SLOW_TESTS off (the asan preset) such a suite is neither built nor registered,
# unless its target is asked for by name. SERIAL: its cases run alone (a whole simulated studio
# loads both cores). ONE_PROCESS: the binary is one ctest test, not one per case, for suites whose
# cases share a fixture set up once per process (SetUpTestSuite rendering a take).
function(ensemble_test name)
  cmake_parse_arguments(ARG "SERIAL;ONE_PROCESS" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  ensemble_target_defaults(${name})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gmock GTest::gtest GTest::gtest_main)
  if("slow" IN_LIST ARG_LABELS AND NOT ENSEMBLE_BUILD_SLOW_TESTS)
    set_target_properties(${name} PROPERTIES EXCLUDE_FROM_ALL TRUE)
    return()
  endif()
  # An empty LABELS value would vanish from the list and make RUN_SERIAL a label instead.
  set(properties)
  if(ARG_LABELS)
    list(APPEND properties LABELS "${ARG_LABELS}")
  endif()
  if(ARG_SERIAL)
    list(APPEND properties RUN_SERIAL TRUE)
  endif()
  if(ARG_ONE_PROCESS)
    add_test(NAME ${name} COMMAND ${name})
    if(properties)
      set_tests_properties(${name} PROPERTIES ${properties})
    endif()
  elseif(properties)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES ${properties})
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
  endif()
endfunction()
