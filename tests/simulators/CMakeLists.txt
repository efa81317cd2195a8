ensemble_test(simulators_test
  SOURCES primitives_test.cc scenario_test.cc scene_spec_test.cc studio_rig_test.cc studio_sim_test.cc
  LIBS ensemble_simulators)

# Renders full UXGA studios: seconds in the default build, too slow for the sanitizer pass.
ensemble_test(simulators_realism_test SOURCES realism_test.cc LIBS ensemble_sim_checks LABELS slow)
target_compile_definitions(simulators_test PRIVATE ENSEMBLE_SOURCE_DIR="${ENSEMBLE_ROOT}")
