ensemble_test(sync_test SOURCES sync_test.cc LIBS ensemble_sync)
