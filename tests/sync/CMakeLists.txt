ensemble_test(sync_test SOURCES sync_test.cc LIBS ensemble_sync)
ensemble_test(trigger_box_test SOURCES trigger_box_test.cc LIBS ensemble_sync ensemble_simulators)
