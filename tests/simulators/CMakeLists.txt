ensemble_test(simulators_test
  SOURCES primitives_test.cc scenario_test.cc studio_rig_test.cc studio_sim_test.cc
  LIBS ensemble_simulators)

# Renders full UXGA studios: seconds in the default build, too slow for the sanitizer pass.
ensemble_test(simulators_realism_test SOURCES realism_test.cc LIBS ensemble_sim_checks LABELS slow)
