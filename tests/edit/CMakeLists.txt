ensemble_test(ahv_test SOURCES ahv_test.cc LIBS ensemble_edit)
ensemble_test(interaction_test SOURCES interaction_test.cc LIBS ensemble_edit)
ensemble_test(placement_test SOURCES placement_test.cc LIBS ensemble_edit)
ensemble_test(key_segment_test SOURCES key_segment_test.cc LIBS ensemble_edit ensemble_simulators)
